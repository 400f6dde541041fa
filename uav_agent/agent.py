"""The UAV agent process: its parts wired together. One control step per
LOCAL_POSITION_NED received, on the main thread; the bus thread only stores and
queues (:mod:`bus_wiring`).

Parts: the bus wiring, the plan desk (:mod:`plan_handover`), the lockstep gate, the
position source, the control step; this module carries their results out on the
autopilot link and the bus.
"""
from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from protocol import codec, px4
from protocol.errors import ProtocolError
from protocol.geodesy import PX4_SITL_HOME
from protocol.keys import Keys
from protocol.messages import (AgentStatus, CaptureOrder, CommandAck, EventKind, Localization, MissionCommand,
                               MissionEvent, Phase, PredictedTrajectory, Role, UavState)
from protocol.mavlink_signing import load_signing_key
from protocol.model import load_model
from protocol.run_log import RunFiles
from protocol.shell import ProcessContext

from .autopilot_client import AutopilotClient, airborne, mav
from .bus_wiring import Publishers, wire
from .control_step import ControlStep, PeerInputs, StepResult, VehicleFlags
from .executor import ARM, LAND, OFFBOARD, RETURN, TAKEOFF, ExecutorSettings, MissionExecutor
from .lockstep_gate import LockstepGate
from .plan_handover import AcceptedPlan, PlanDesk
from .position_source import PositionSource
from .relative_localization import FollowerLocalizer, SilentLeader
from .step_timing import StepTimes
from .vehicle_frame import VehicleClock, VehicleFrame
from .vision import start_vision
from .vision_process import VisionProcess

log = logging.getLogger(__name__)
HISTORY_EVENTS = 5000
FORMATION_COLUMNS = ["t_s", "step", "follower", "offset_north_m", "offset_east_m", "follower_yaw_deg"]
# the navigation solution as the autopilot reported it (mission frame): a leader's georeferences the images
NAVIGATION_COLUMNS = ["t_s", "north_m", "east_m", "down_m", "vn_m_s", "ve_m_s", "vd_m_s", "yaw_deg", "gnss_h_acc_m"]
NAVIGATION_PERIOD_S = 0.1                  # between two rows (10 Hz, by time: a late step does not thin it)
FRESH_OTHER_S = 1.0            # another team's UAV state counts for the separation this long
RECENT_PREDICTIONS = 4         # a team mate's last predictions kept, for lockstep's choice of one
AUTOPILOT_FENCE_MARGIN_M = 20.0   # the autopilot's own geofence (GF_MAX_HOR_DIST): the plan's fence and this
VISION_START_WAIT_S = 15.0     # an agent waits this long for its vision process before it announces itself
ASK_EVERY_S = 1.0              # wall time between requests for the vehicle's origin, home and clock
VEHICLE_FACTS = ("SYSTEM_TIME", "GPS_GLOBAL_ORIGIN", "HOME_POSITION")


@dataclass
class Peer:
    """What this agent knows of a team mate (written by the bus thread)."""
    prediction: PredictedTrajectory | None = None
    state: UavState | None = None
    alive: bool = False
    seen: bool = False
    recent: deque = field(default_factory=lambda: deque(maxlen=RECENT_PREDICTIONS))

    def prediction_until(self, t_s: float) -> PredictedTrajectory | None:
        """The newest prediction made at ``t_s`` or before (else the newest)."""
        for p in reversed(list(self.recent)):
            if p.t0_s <= t_s + 1e-6:
                return p
        return self.prediction


class Agent:
    def __init__(self, ctx: ProcessContext, uav_id: int, role: str, peer_ids: tuple[int, ...], mavlink_url: str,
                 relloc: bool = True, out_dir: str | None = None, lockstep: bool = False,
                 per_uav_files: bool = False, vision: str = "process", append_logs: bool = False) -> None:
        """``peer_ids``: a leader's followers, or a follower's leader. ``per_uav_files``: run
        files named per UAV (``relloc_uav<N>.csv``), for teams other than one pair;
        ``append_logs``: they go on after an earlier agent's (a restart).
        ``vision``: relative localization's image work in a process of its own, or on
        threads of this one (``thread``)."""
        self.ctx, self.id, self.role, self.peer_ids = ctx, uav_id, Role(role), tuple(peer_ids)
        self.lockstep = LockstepGate() if lockstep and self.role == Role.FOLLOWER else None
        self.relloc, self.out_dir, self.vision_mode = relloc, out_dir, vision
        self.vision = None                      # the image work: a VisionProcess, or its parts on threads here
        self.files = RunFiles(Path(out_dir) if out_dir else None, f"_uav{uav_id}" if per_uav_files else "",
                              append_logs)
        self.formation_log = self.files.log("formation", FORMATION_COLUMNS) if self.role == Role.LEADER else None
        self.navigation_log = replace(self.files, suffix=f"_uav{uav_id}").log("navigation", NAVIGATION_COLUMNS)
        self._navigation_t_s = -math.inf
        self.localizer = None
        self.position_source = PositionSource()
        self.localization = Localization.GNSS
        self.gimbal_pitch_deg: float | None = None
        c = ctx.settings.control
        self.period_s = c.period_s
        self.control = ControlStep(load_model(c.model_file or None), c)
        key_file = ctx.settings.mavlink.signing_key_file
        self.client = AutopilotClient(mavlink_url, uav_id, link_timeout_s=ctx.settings.mission.link_timeout_s,
                                      signing_key=load_signing_key(key_file) if key_file else None)
        self.peers = {p: Peer() for p in self.peer_ids}
        self.others: dict[int, UavState] = {}    # every other UAV's latest state (the separation)
        self.inbox: queue.Queue = queue.Queue()
        self.executor: MissionExecutor | None = None
        self.mission_id = ""
        self.plan_desk: PlanDesk | None = None
        self.last_status_t = -1e9
        self.step_times = StepTimes()            # telemetry in to setpoint out
        self.setpoint_sent = 0.0
        self.bus = None
        self.pubs: Publishers | None = None
        self.history: deque[MissionEvent] = deque(maxlen=HISTORY_EVENTS)
        self.mission_origin = PX4_SITL_HOME      # the plan's origin, once a plan has one
        self.frame: VehicleFrame | None = None
        self.clock: VehicleClock | None = None
        self.tel = None                          # the latest telemetry in the mission frame, common clock
        self._asked_wall = -1e9

    @property
    def solve_times(self) -> StepTimes:
        return self.control.solve_times

    def write_timing(self) -> None:
        """``timing_uav<N>.json`` in the run folder: the control step's and the MPC's durations."""
        if self.out_dir and self.step_times.count:
            doc = {"control_step_ms": self.step_times.to_doc(), "mpc_solve_ms": self.solve_times.to_doc()}
            (Path(self.out_dir) / f"timing_uav{self.id}.json").write_text(json.dumps(doc))

    # ------------------------------------------------------------ bus side (bus thread)
    def attach(self, bus) -> None:
        k = self.ctx.keys
        self.bus = bus
        self.plan_desk = PlanDesk(self.id, self.role, self.peer_ids, k, bus.request, self._home_ne)
        self.pubs = wire(bus, k, self.id, self.role, self.peer_ids, self)
        if self.relloc:
            leader = self.peer_ids[0] if self.role == Role.FOLLOWER else None
            self.vision = (VisionProcess.of(self.ctx.args, self.id, self.role, leader)
                           if self.vision_mode == "process" else start_vision(bus, k, self.id, self.role, leader))
            if self.role == Role.FOLLOWER:
                c = self.ctx.settings.control
                silent = SilentLeader(silent_s=c.stale_prediction_periods * c.period_s)
                self.localizer = FollowerLocalizer(bus, k, self.id, leader, self.files, silent=silent)
                self.position_source = PositionSource(self.localizer)
        self._announce_when_ready(bus)

    def _announce_when_ready(self, bus) -> None:
        """Declare the agent's liveliness token, which uploads wait for: at once, or with
        its vision in a process of its own once that process is up (at most
        VISION_START_WAIT_S), so that a mission never starts before the fixes can come."""
        if not isinstance(self.vision, VisionProcess):
            self.ctx.announce(bus)
            return
        up = threading.Event()
        unwatch = bus.watch_liveliness(self.ctx.keys.alive("vision", self.id), lambda _key, alive: alive and up.set())

        def announce() -> None:
            deadline = time.monotonic() + VISION_START_WAIT_S
            while not up.wait(0.1):
                if self.ctx.stop.is_set():
                    return
                if time.monotonic() > deadline:
                    log.warning("vision process not up after %.0f s: announcing the agent without it",
                                VISION_START_WAIT_S)
                    break
            unwatch()
            self.ctx.announce(bus)
        threading.Thread(target=announce, name="announce", daemon=True).start()

    def _home_ne(self, origin) -> np.ndarray | None:
        frame = self.frame
        return None if frame is None else frame.for_mission(origin or PX4_SITL_HOME).home_ned_m[:2]

    def on_prediction(self, msg: PredictedTrajectory) -> None:
        self.peers[msg.uav_id].prediction = msg
        self.peers[msg.uav_id].recent.append(msg)
        if self.lockstep is not None:
            self.lockstep.note_prediction(msg.t0_s)
        if isinstance(self.localizer, FollowerLocalizer):
            self.localizer.note_leader_prediction(msg)

    def on_state(self, msg: UavState) -> None:
        self.others[msg.uav_id] = msg
        peer = self.peers.get(msg.uav_id)
        if peer is None:
            return
        peer.state = msg
        if isinstance(self.localizer, FollowerLocalizer):
            self.localizer.note_leader_state(msg)

    def on_peer_alive(self, key: str, alive: bool) -> None:
        uav = int(Keys.alive_id(key)[1])
        peer = self.peers[uav]
        peer.alive, peer.seen = alive, peer.seen or alive
        log.info("team mate %d %s", uav, "is alive" if alive else "is gone")
        self.inbox.put(("peer", (uav, alive)))

    def on_capture_order(self, msg: CaptureOrder) -> None:
        self.inbox.put(("capture", msg))

    def on_plan(self, payload: bytes) -> bytes:
        ack, accepted = self.plan_desk.take(payload, self.executor.phase if self.executor else None)
        if accepted is not None:
            self.inbox.put(("plan", accepted))
        return ack

    def on_command(self, payload: bytes) -> bytes:
        try:
            msg = codec.decode(MissionCommand, payload)
        except ProtocolError as exc:
            return codec.encode(CommandAck(uav_id=self.id, command="abort", accepted=False, reason=str(exc)))
        known = self.plan_desk.accepted_mission
        ok = known is not None and msg.mission_id in (known, "")
        reason = "" if ok else ("no plan uploaded" if known is None else f"unknown mission {msg.mission_id}")
        if ok:
            self.inbox.put(("command", msg.command))
        return codec.encode(CommandAck(uav_id=self.id, command=msg.command, accepted=ok, reason=reason))

    def history_replies(self, payload: bytes) -> list[bytes]:
        return [codec.encode(e) for e in list(self.history)]

    # ------------------------------------------------------------ main loop (main thread)
    def run(self) -> int:
        c = self.client
        c.wait_heartbeat(30.0, self.ctx.stop)
        for msg_id in (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_ATTITUDE):
            c.set_interval(msg_id, self.period_s)
        c.set_interval(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0.5)
        c.set_interval(mav.MAVLINK_MSG_ID_SYSTEM_TIME, 1.0)
        c.cancel_captures()                             # what an agent before this one set is not this one's
        log.info("agent %d (%s) connected to its autopilot", self.id, self.role)
        link_was_ok = True
        while not self.ctx.stop.is_set():
            msg = c.poll(0.1)
            if c.link_ok != link_was_ok:
                link_was_ok = c.link_ok
                log.warning("autopilot link %s", "back" if link_was_ok else "lost: not commanding")
                self._event(EventKind.WARNING, -1, "autopilot link " + ("back" if link_was_ok else "lost"))
            self._ask_the_vehicle()
            if msg is not None and msg.get_type() in VEHICLE_FACTS:
                self._learn_the_vehicle()
            if self.frame is None or self.clock is None:
                continue                                # nothing flies before its frame and clock are known
            if msg is not None and msg.get_type() == "LOCAL_POSITION_NED" and c.link_ok:
                if c.drain():
                    self._learn_the_vehicle()           # what the backlog held
                self.tel = self.frame.telemetry(c.position, self.clock)
                if self.lockstep is not None and self._flying_with_peer():
                    self.lockstep.wait_for(self.tel.t_s - self.period_s)
                t0 = self.setpoint_sent = time.perf_counter()
                self.control_step()
                if self.setpoint_sent > t0:                 # telemetry in to setpoint out (design.md)
                    self.step_times.add(self.setpoint_sent - t0)
        return 0

    def _learn_the_vehicle(self) -> None:
        """The vehicle's clock (SYSTEM_TIME), EKF origin and home, as they arrive."""
        c = self.client
        if c.system_time is not None:
            self.clock = VehicleClock.from_system_time(*c.system_time)
        if c.ekf_origin is None or c.home_local_ned_m is None:
            return
        if self.frame is None or self.frame.ekf_origin != c.ekf_origin or \
                tuple(self.frame.home_local_ned_m) != tuple(c.home_local_ned_m):
            self.frame = VehicleFrame.of(c.ekf_origin, c.home_local_ned_m, self.mission_origin)
            log.info("vehicle %d: EKF origin %.7f, %.7f, %.2f m; home %.2f m AMSL, at %s m in the mission frame",
                     self.id, c.ekf_origin.lat_deg, c.ekf_origin.lon_deg, c.ekf_origin.alt_amsl_m,
                     c.home.alt_amsl_m, np.round(self.frame.home_ned_m, 2).tolist())

    def _ask_the_vehicle(self) -> None:
        """Once a second: TIMESYNC (the link's round trip), and a request for what is not known yet."""
        c = self.client
        if time.monotonic() - self._asked_wall <= ASK_EVERY_S:
            return
        self._asked_wall = time.monotonic()
        self._check_vision()
        c.timesync()
        missing = [m for m, have in ((mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, c.ekf_origin),
                                     (mav.MAVLINK_MSG_ID_HOME_POSITION, c.home),
                                     (mav.MAVLINK_MSG_ID_SYSTEM_TIME, c.system_time)) if have is None]
        if missing:
            c.request_message(missing[0])

    def _check_vision(self) -> None:
        news = self.vision.check() if isinstance(self.vision, VisionProcess) else None
        if news:
            log.error("%s", news)
            self._event(EventKind.WARNING, -1, news)

    def _flying_with_peer(self) -> bool:
        return self.executor is not None and self.executor.phase.flying_mission and self.peers[self.peer_ids[0]].alive

    def _drain_inbox(self) -> tuple[list[str], CaptureOrder | None]:
        commands, order = [], None
        while True:
            try:
                kind, value = self.inbox.get_nowait()
            except queue.Empty:
                return commands, order
            if kind == "plan":
                self._take_plan(value)
            elif kind == "command":
                commands.append(value)
            elif kind == "capture":
                order = value
            elif kind == "peer":
                uav, alive = value
                self._event(EventKind.PEER_BACK if alive else EventKind.PEER_LOST, -1, f"agent {uav}")
                if alive and self.executor is not None and self.executor.phase.flying_mission:
                    threading.Thread(target=self._hand_over, args=(uav,), name="rejoin", daemon=True).start()

    def _take_plan(self, accepted: AcceptedPlan) -> None:
        self.mission_id, plan = accepted.mission_id, accepted.plan
        if (plan.origin or PX4_SITL_HOME) != self.mission_origin:
            self.mission_origin = plan.origin or PX4_SITL_HOME
            self.frame = self.frame.for_mission(self.mission_origin)
            self.tel = self.frame.telemetry(self.client.position, self.clock)     # this step's, in the new frame
            self.control.restart_estimate()
            log.info("mission origin %s", self.mission_origin)
        self.executor = MissionExecutor(self.role, plan, self.mission_id, ExecutorSettings.of(self.ctx.settings, plan),
                                        self.id)
        self._event(EventKind.PLAN_ACCEPTED, -1, f"{len(plan.constellations)} constellations")
        if plan.fence_m is not None:           # the autopilot's fence behind the agent's (PX4 holds at it)
            self.client.set_param("GF_MAX_HOR_DIST", plan.fence_m + AUTOPILOT_FENCE_MARGIN_M)
        if accepted.captured:
            self.executor.resume(set(accepted.captured))
            self._event(EventKind.WARNING, -1, f"resuming: {len(accepted.captured)} constellations already captured")

    def _hand_over(self, peer: int) -> None:
        ex = self.executor
        if self.plan_desk.hand_over(peer, self.mission_id, ex.plan, ex.captured_constellations, self.ctx.stop):
            self._event(EventKind.WARNING, -1, f"agent {peer} rejoined")

    def control_step(self) -> None:
        commands, order = self._drain_inbox()              # a plan may move the frame: telemetry after it
        c, tel = self.client, self.tel
        holding = self.executor is not None and self.executor.phase.holds_still
        meas = self.position_source.measure(np.array([tel.north_m, tel.east_m]), np.array([tel.vn_m_s, tel.ve_m_s]),
                                            tel.t_s, holding)
        if meas.localization != self.localization:
            log.info("localization: %s -> %s", self.localization, meas.localization)
            self._event(EventKind.WARNING, -1, f"localization {meas.localization}")
        self.localization = meas.localization
        yaw = self.frame.heading_to_mission(c.attitude_rad[2])
        above_home_m = float(self.frame.home_local_ned_m[2]) - c.position.down_m
        vehicle = VehicleFlags(c.armed, c.mode == px4.OFFBOARD, airborne(c.landed_state, above_home_m),
                               above_home_m, self.frame.home_ned_m[:2], c.battery_low,
                               c.battery_critical and c.mode in (px4.RTL, px4.LAND), c.battery_left_s,
                               c.battery_pct)
        leader = self.peers[self.peer_ids[0]]
        bias = None
        if isinstance(self.localizer, FollowerLocalizer):
            self.localizer.note_own_height(tel.t_s, tel.down_m)
            bias = self.localizer.height_bias_m if self.localization != Localization.GNSS else None
        peer = PeerInputs(all(p.alive or not p.seen for p in self.peers.values()),
                          self._leader_prediction(leader, tel.t_s) if self.role == Role.FOLLOWER else None,
                          {u: p.state for u, p in self.peers.items() if p.state is not None}, order, tuple(commands),
                          self._other_teams(tel.t_s), bias)
        r = self.control.step(tel, meas, yaw, vehicle, peer, self.executor)
        if r.decision is None:
            self._publish_state(tel, r.state, yaw, Phase.IDLE, -1, 0.0)
        else:
            self._carry_out(r, tel, yaw)
        if isinstance(self.localizer, FollowerLocalizer):   # after the setpoint: it waits for no fix and no log
            self.localizer.fold_fixes()
            self.localizer.record_fused(tel.t_s, r.state[[0, 3]], self.localization)
        if self.navigation_log is not None and tel.t_s - self._navigation_t_s >= 0.75 * NAVIGATION_PERIOD_S:
            self._navigation_t_s = tel.t_s
            self.navigation_log.row(tel.t_s, tel.north_m, tel.east_m, tel.down_m, tel.vn_m_s, tel.ve_m_s, tel.vd_m_s,
                                    math.degrees(yaw), self.client.gnss_h_acc_m)

    def _other_teams(self, t_s: float) -> tuple[UavState, ...]:
        """Fresh states of the UAVs of other teams (none before a plan names them)."""
        others = self.executor.other_team_uavs if self.executor is not None else frozenset()
        return tuple(s for u, s in list(self.others.items()) if u in others and t_s - s.t_s < FRESH_OTHER_S)

    def _carry_out(self, r: StepResult, tel, yaw: float) -> None:
        d, sp, c = r.decision, r.setpoint, self.client
        self._act(d.actions)
        if d.gimbal_pitch_deg is not None and (d.gimbal_pitch_deg != self.gimbal_pitch_deg
                                               or d.capture_sequence is not None):
            c.point_gimbal(d.gimbal_pitch_deg)
            self.gimbal_pitch_deg = d.gimbal_pitch_deg
        if d.cancel_captures:
            c.cancel_captures()
        if d.capture_sequence is not None:            # before the setpoint that lets a lockstep simulator go on
            c.capture(d.capture_sequence, None if d.capture_at_s is None else self.clock.boot_s(d.capture_at_s))
        c.send_velocity(self.clock.boot_s(tel.t_s), *self.frame.setpoint_to_local(sp.vn_m_s, sp.ve_m_s, sp.vd_m_s,
                                                                                 sp.yaw_rad))
        self.setpoint_sent = time.perf_counter()
        if d.capture_order is not None:
            self.pubs.capture.put(d.capture_order)        # before the prediction a follower in lockstep awaits
        if self.role == Role.LEADER and r.predicted is not None:
            formation = d.formation if d.formation is not None else \
                np.zeros((len(r.predicted), 3 * len(self.peer_ids)))
            self.pubs.prediction.put(PredictedTrajectory(uav_id=self.id, t0_s=tel.t_s, dt_s=self.period_s,
                                                         step=d.step, down_m=tel.down_m,
                                                         yaw_deg=math.degrees(sp.yaw_rad), states=r.predicted,
                                                         formation=formation))
        if self.formation_log is not None and d.formation is not None:
            for j, follower in enumerate(self.peer_ids):
                self.formation_log.row(f"{tel.t_s + self.period_s:.3f}", d.step, follower,
                                       *map(float, d.formation[0, 3 * j:3 * j + 3]))
        for kind, constellation, detail in d.events:
            self._event(kind, constellation, detail, step=d.step)
        self._publish_state(tel, r.state, yaw, d.phase, d.step, d.pose_error_m)

    def _act(self, actions: list[str]) -> None:
        c = self.client
        for action in actions:
            log.info("agent %d: %s", self.id, action)
            if action == ARM:
                c.arm()
            elif action == TAKEOFF:
                c.takeoff(self.frame.takeoff_amsl_m(self.executor.takeoff_altitude_m))
            elif action == OFFBOARD:
                c.set_mode(px4.OFFBOARD)
            elif action == LAND:
                c.land()
            elif action == RETURN:                     # PX4's RTL, climbing first to where it is clear
                c.set_param("RTL_RETURN_ALT", self.executor.return_above_home_m)
                c.set_mode(px4.RTL)

    def _leader_prediction(self, leader: Peer, t_s: float) -> PredictedTrajectory | None:
        """The leader's prediction a follower steps on: the newest, or in lockstep the one
        of the period before (both agents then step at once, as in real time)."""
        return leader.prediction if self.lockstep is None else leader.prediction_until(t_s - self.period_s)

    def _publish_state(self, tel, x, yaw, phase: Phase, step: int, err: float) -> None:
        if self.pubs is None:
            return
        ex = self.executor
        # the velocity as the autopilot measured it: a follower's relative filter moves with it, and the
        # estimate's own (drawn by its position's corrections) integrates into twice the drift
        self.pubs.state.put(UavState(uav_id=self.id, t_s=tel.t_s, north_m=float(x[0]), east_m=float(x[3]),
                                     down_m=tel.down_m, vn_m_s=tel.vn_m_s, ve_m_s=tel.ve_m_s,
                                     vd_m_s=tel.vd_m_s, yaw_deg=math.degrees(yaw), step=step, phase=phase,
                                     pose_error_m=float(err), localization=self.localization,
                                     battery_pct=self.client.battery_pct,
                                     battery_low=self.client.battery_low or bool(ex and ex.battery_short),
                                     offboard=self.client.mode == px4.OFFBOARD))
        if tel.t_s - self.last_status_t >= self.ctx.settings.mission.status_period_s:
            self.last_status_t = tel.t_s
            self.pubs.status.put(AgentStatus(
                uav_id=self.id, role=self.role, mission_id=self.mission_id, t_s=tel.t_s, phase=phase,
                autopilot_mode=px4.mode_name(self.client.mode), step=step,
                steps_total=len(ex.steps) if ex else 0, north_m=float(x[0]), east_m=float(x[3]),
                down_m=tel.down_m, speed_m_s=float(math.hypot(x[1], x[4])), formation_error_m=float(err),
                link_ok=self.client.link_ok, peer_ok=all(p.alive for p in self.peers.values()),
                localization=self.localization,
                dropped_messages=self.bus.dropped_total, battery_pct=self.client.battery_pct,
                sortie=ex.sortie if ex else 0))

    def _event(self, kind: EventKind, constellation: int, detail: str, step: int | None = None) -> None:
        if self.pubs is None:
            return
        t = self.tel.t_s if self.tel is not None else 0.0
        event = MissionEvent(mission_id=self.mission_id, kind=kind, t_s=t, uav_id=self.id,
                             step=-1 if step is None else step, constellation=constellation, detail=detail)
        if kind == EventKind.PLAN_ACCEPTED:
            self.history.clear()                 # the history is the current mission's
        self.history.append(event)
        self.pubs.events.put(event)
