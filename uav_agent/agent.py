"""The UAV agent process: its autopilot link, estimator, MPC and mission executor
wired to the zenoh bus. One control step per LOCAL_POSITION_NED received."""
from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ground_station.plan import Plan, parse_plan_text
from protocol import codec, px4
from protocol.errors import PlanError, ProtocolError
from protocol.messages import (AgentStatus, CaptureOrder, CommandAck, MissionCommand, MissionEvent, MissionPlan,
                               PlanAck, PredictedTrajectory, UavState)
from protocol.mavlink_signing import load_signing_key
from protocol.run_log import CsvLog
from protocol.shell import VERSION, ProcessContext

from .autopilot_client import AutopilotClient, mav
from .estimator import HorizontalKalman, VerticalFilter
from .executor import ARM, LAND, OFFBOARD, TAKEOFF, ExecutorSettings, MissionExecutor, Observation
from .formation_mpc import FormationMpc, MpcSettings
from .model import load_model
from .relative_localization import FollowerLocalizer, LeaderFeatures
from .step_timing import StepTimes

log = logging.getLogger(__name__)
ALTITUDE_GAIN_1_S = 0.5
RELATIVE_POSITION_NOISE_M = 0.05
HOLDING_GNSS_NOISE_M = 5.0     # holding for a capture, a UAV on GNSS leans on its velocity: chasing the
                               # position's drifting bias would move it (by up to 0.05 m/s)
HISTORY_EVENTS = 5000
LOCKSTEP_WAIT_S = 0.25         # wall time a follower in lockstep waits for the leader's prediction
FORMATION_COLUMNS = ["t_s", "step", "offset_north_m", "offset_east_m", "follower_yaw_deg"]


@dataclass
class Peer:
    """What this agent knows of the other UAV (written by the bus thread)."""
    prediction: PredictedTrajectory | None = None
    state: UavState | None = None
    alive: bool = False
    seen: bool = False


class Agent:
    def __init__(self, ctx: ProcessContext, uav_id: int, role: str, peer_id: int, mavlink_url: str,
                 relloc: bool = True, out_dir: str | None = None, lockstep: bool = False) -> None:
        self.ctx, self.id, self.role, self.peer_id = ctx, uav_id, role, peer_id
        self.lockstep, self.predicted = lockstep, threading.Event()
        self.lockstep_waits = [0, 0]      # control steps that waited for the leader's prediction, of them missed
        self._missed_at: float | None = None
        self.relloc, self.out_dir = relloc, out_dir
        self.formation_log = (CsvLog(Path(out_dir) / "formation.csv", FORMATION_COLUMNS)
                              if out_dir and role == "leader" else None)
        self.localizer = None
        self.localization = "gnss"
        c = ctx.settings.control
        self.period_s = c.period_s
        self.model = load_model(c.model_file or None)
        self.mpc_settings = MpcSettings(horizon=c.horizon, period_s=c.period_s, speed_max_m_s=c.speed_max_m_s,
                                        accel_max_m_s2=c.accel_max_m_s2, weight_position=c.weight_position,
                                        weight_input=c.weight_input, weight_input_rate=c.weight_input_rate)
        self.mpc = FormationMpc(self.model, self.mpc_settings)
        self.kf = HorizontalKalman(self.model, c.period_s)
        self.vertical = VerticalFilter()
        key_file = ctx.settings.mavlink.signing_key_file
        self.client = AutopilotClient(mavlink_url, uav_id, link_timeout_s=ctx.settings.mission.link_timeout_s,
                                      signing_key=load_signing_key(key_file) if key_file else None)
        self.peer = Peer()
        self.inbox: queue.Queue = queue.Queue()
        self.executor: MissionExecutor | None = None
        self.mission_id = ""
        self.accepted_mission: str | None = None
        self.u_prev = np.zeros(2)
        self.yaw_cmd: float | None = None
        self.last_status_t = -1e9
        self.step_times, self.solve_times = StepTimes(), StepTimes()
        self.bus = None
        self.history: deque[MissionEvent] = deque(maxlen=HISTORY_EVENTS)

    # ------------------------------------------------------------ bus side (bus thread)
    def attach(self, bus) -> None:
        k = self.ctx.keys
        self.bus = bus
        self.pub_state = bus.publisher(k.state(self.id), UavState)
        self.pub_status = bus.publisher(k.status(self.id), AgentStatus)
        self.pub_events = bus.publisher(k.events, MissionEvent)
        if self.role == "leader":
            self.pub_prediction = bus.publisher(k.prediction(self.id), PredictedTrajectory)
            self.pub_capture = bus.publisher(k.capture, CaptureOrder)
        else:
            bus.subscribe(k.prediction(self.peer_id), PredictedTrajectory, self._on_prediction, inline=True)
            bus.subscribe(k.capture, CaptureOrder, lambda m: self.inbox.put(("capture", m)), inline=True)
        bus.subscribe(k.state(self.peer_id), UavState, self._on_peer_state, inline=True)
        if self.relloc and self.role == "leader":
            self.localizer = LeaderFeatures(bus, k, self.id)
        elif self.relloc:
            self.localizer = FollowerLocalizer(bus, k, self.id, self.peer_id, self.out_dir)
        bus.watch_liveliness(k.alive("agent", self.peer_id), self._on_peer_alive)
        bus.queryable(k.plan(self.id), self._on_plan)
        bus.queryable(k.command(self.id), self._on_command)
        bus.queryable(k.history(self.id), lambda _: [codec.encode(e) for e in list(self.history)], inline=True)

    def _on_prediction(self, msg: PredictedTrajectory) -> None:
        if msg.uav_id == self.peer_id:
            self.peer.prediction = msg
            self.predicted.set()
            if isinstance(self.localizer, FollowerLocalizer):
                self.localizer.note_leader_prediction(msg)

    def _on_peer_state(self, msg: UavState) -> None:
        if msg.uav_id == self.peer_id:
            self.peer.state = msg
            if isinstance(self.localizer, FollowerLocalizer):
                self.localizer.note_leader_state(msg)

    def _on_peer_alive(self, key: str, alive: bool) -> None:
        self.peer.alive = alive
        self.peer.seen = self.peer.seen or alive
        log.info("peer agent %d %s", self.peer_id, "is alive" if alive else "is gone")
        self.inbox.put(("peer", alive))

    def _on_plan(self, payload: bytes) -> bytes:
        try:
            msg = codec.decode(MissionPlan, payload)
            plan = parse_plan_text(msg.plan_json, "uploaded plan")
            self._check_named(plan)
            if msg.mission_id != self.accepted_mission:       # the same mission again: already have it
                if self.executor is not None and self.executor.phase not in ("planned", "done", "aborted"):
                    raise PlanError(f"mission {self.mission_id} is flying ({self.executor.phase})")
                self.accepted_mission = msg.mission_id
                self.inbox.put(("plan", (msg.mission_id, plan, self._peer_captures(msg.mission_id))))
            ack = PlanAck(uav_id=self.id, mission_id=msg.mission_id, accepted=True, reason="",
                          role=self.role, software_version=VERSION)
        except (ProtocolError, PlanError) as exc:
            log.warning("refused a plan: %s", exc)
            ack = PlanAck(uav_id=self.id, mission_id="", accepted=False, reason=str(exc)[:500], role=self.role,
                          software_version=VERSION)
        return codec.encode(ack)

    def _check_named(self, plan) -> None:
        leader, follower = plan.raw.get("uavs", [1, 2])
        mine, peer = (leader, follower) if self.role == "leader" else (follower, leader)
        if (mine, peer) != (self.id, self.peer_id):
            raise PlanError(f"uavs: the plan has {mine} as the {self.role} with {peer}, "
                            f"this is agent {self.id} with {self.peer_id}")

    def _on_command(self, payload: bytes) -> bytes:
        try:
            msg = codec.decode(MissionCommand, payload)
        except ProtocolError as exc:
            return codec.encode(CommandAck(uav_id=self.id, command="abort", accepted=False, reason=str(exc)))
        known = self.accepted_mission
        ok = known is not None and msg.mission_id in (known, "")
        reason = "" if ok else ("no plan uploaded" if known is None else f"unknown mission {msg.mission_id}")
        if ok:
            self.inbox.put(("command", msg.command))
        return codec.encode(CommandAck(uav_id=self.id, command=msg.command, accepted=ok, reason=reason))

    # ------------------------------------------------------------ main loop (main thread)
    def run(self) -> int:
        c = self.client
        c.wait_heartbeat(30.0, self.ctx.stop)
        for msg_id in (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_ATTITUDE):
            c.set_interval(msg_id, self.period_s)
        c.set_interval(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0.5)
        log.info("agent %d (%s) connected to its autopilot", self.id, self.role)
        link_was_ok = True
        while not self.ctx.stop.is_set():
            msg = c.poll(0.1)
            if c.link_ok != link_was_ok:
                link_was_ok = c.link_ok
                log.warning("autopilot link %s", "back" if link_was_ok else "lost: not commanding")
                self._event("warning", -1, "autopilot link " + ("back" if link_was_ok else "lost"))
            if msg is not None and msg.get_type() == "LOCAL_POSITION_NED" and c.link_ok:
                c.drain()
                self._await_leader(c.position.t_s)
                t0 = time.perf_counter()
                self.control_step()
                self.step_times.add(time.perf_counter() - t0)
        return 0

    def _drain_inbox(self) -> tuple[list[str], CaptureOrder | None]:
        commands, order = [], None
        while True:
            try:
                kind, value = self.inbox.get_nowait()
            except queue.Empty:
                return commands, order
            if kind == "plan":
                self.mission_id, plan, captured = value
                self.executor_plan = plan
                self.executor = MissionExecutor(self.role, plan, self.mission_id, self._executor_settings())
                self._event("plan_accepted", -1, f"{len(plan.constellations)} constellations")
                if captured:
                    self.executor.resume(captured)
                    self._event("warning", -1, f"resuming: {len(captured)} constellations already captured")
            elif kind == "command":
                commands.append(value)
            elif kind == "capture":
                order = value
            elif kind == "peer":
                self._event("peer_back" if value else "peer_lost", -1, f"agent {self.peer_id}")
                flying = self.executor is not None and self.executor.phase in ("transit", "holding", "capturing")
                if value and flying:
                    threading.Thread(target=self._hand_over_mission, name="rejoin", daemon=True).start()

    def _peer_captures(self, mission_id: str) -> set[int]:
        """Constellations the peer has captured in this mission (its event history):
        non-empty when this agent restarts mid-mission."""
        done = set()
        for payload in self.bus.request(self.ctx.keys.history(self.peer_id), b"", 1.0):
            try:
                e = codec.decode(MissionEvent, payload)
            except ProtocolError:
                continue
            if e.kind == "capture" and e.mission_id == mission_id:
                done.add(e.constellation)
        if done:
            log.info("agent %d has captured %s of mission %s", self.peer_id, sorted(done), mission_id)
        return done

    def _hand_over_mission(self) -> None:
        """The peer agent came (back) during the mission: hand it the plan and start
        it; it learns from this agent's history what is captured and joins in."""
        k = self.ctx.keys
        plan = codec.encode(MissionPlan(mission_id=self.mission_id, fleet=k.fleet,
                                        plan_json=self.executor_plan.to_json()))
        for _ in range(10):
            if self.ctx.stop.is_set():
                return
            acks = [codec.decode(PlanAck, r) for r in self.bus.request(k.plan(self.peer_id), plan, 2.0)]
            if acks and acks[0].accepted:
                start = codec.encode(MissionCommand(mission_id=self.mission_id, command="start"))
                self.bus.request(k.command(self.peer_id), start, 2.0)
                log.info("agent %d rejoined mission %s", self.peer_id, self.mission_id)
                self._event("warning", -1, f"agent {self.peer_id} rejoined")
                return
            time.sleep(0.5)
        log.warning("agent %d did not take the plan back", self.peer_id)

    def _executor_settings(self) -> ExecutorSettings:
        s = self.ctx.settings
        plan = self.executor_plan.raw
        leg = plan.get("transition", {})
        return ExecutorSettings(horizon=s.control.horizon, period_s=s.control.period_s,
                                cruise_speed_m_s=float(leg.get("speed_m_s", s.control.cruise_speed_m_s)),
                                mission=s.mission,
                                stale_prediction_s=s.control.stale_prediction_periods * s.control.period_s,
                                transitions=str(plan.get("transitions", "paper")),
                                transition_accel_m_s2=float(leg.get("accel_m_s2", 1.2)),
                                yaw_rate_deg_s=float(leg.get("yaw_rate_deg_s", 30.0)))

    def _await_leader(self, t_s: float) -> None:
        """Lockstep: the messages between the agents are part of the step. A follower
        in flight waits for the leader's prediction of this instant (bounded in wall
        time; after a miss, only once the leader is heard again)."""
        ex = self.executor
        flying = ex is not None and ex.phase in ("transit", "holding", "capturing") and self.peer.alive
        if not (self.lockstep and flying and self.role == "follower"):
            return
        pred = self.peer.prediction
        if pred is None or (self._missed_at is not None and pred.t0_s <= self._missed_at):
            return
        self.lockstep_waits[0] += 1
        deadline = time.monotonic() + LOCKSTEP_WAIT_S
        arrived = lambda: self.peer.prediction.t0_s >= t_s - 1e-6
        while not arrived():
            self.predicted.clear()
            if arrived():                              # between the test and the clear
                break
            if not self.predicted.wait(max(0.0, deadline - time.monotonic())):
                self.lockstep_waits[1] += 1
                self._missed_at = self.peer.prediction.t0_s
                return
        self._missed_at = None

    def control_step(self) -> None:
        c, tel = self.client, self.client.position
        commands, order = self._drain_inbox()
        pos, pos_noise_m = self._position(tel)
        x = self.kf.update(pos, np.array([tel.vn_m_s, tel.ve_m_s]), tel.t_s, self.u_prev, pos_noise_m)
        if isinstance(self.localizer, FollowerLocalizer):
            self.localizer.record_fused(tel.t_s, x[[0, 3]], self.localization)
        yaw = c.attitude_rad[2]
        if self.executor is None:
            self._publish_state(tel, x, yaw, "idle", -1, 0.0)
            return
        offboard = c.mode == px4.OFFBOARD
        in_air = c.landed_state in (mav.MAV_LANDED_STATE_IN_AIR, mav.MAV_LANDED_STATE_TAKEOFF,
                                    mav.MAV_LANDED_STATE_LANDING) or tel.down_m < -1.0
        peer_ok = self.peer.alive or not self.peer.seen
        down = self.vertical.update(tel.down_m, tel.vd_m_s, tel.t_s)
        ob = Observation(tel.t_s, x, down, yaw, c.armed, offboard, in_air, peer_alive=peer_ok,
                         vd_m_s=self.vertical.vd_m_s, leader_prediction=self.peer.prediction,
                         leader_state=self.peer.state, follower_state=self.peer.state, capture_order=order,
                         commands=commands)
        d = self.executor.decide(ob)
        self._act(d, tel)
        u, states = self._control(x, d)
        vd = float(np.clip(ALTITUDE_GAIN_1_S * ((d.down_m if d.down_m is not None else down) - down),
                           -2.0, 1.0)) if d.ref_pos is not None else 0.0
        yaw_sp = self._yaw_setpoint(d.yaw_rad, yaw)
        if d.capture_sequence is not None:
            c.capture(d.capture_sequence)             # before the setpoint that lets a lockstep simulator go on
        c.send_velocity(tel.t_s, float(u[0]), float(u[1]), vd, yaw_sp)
        self.u_prev = u
        if d.capture_order is not None:
            self.pub_capture.put(d.capture_order)        # before the prediction a follower in lockstep awaits
        if self.role == "leader" and states is not None:
            formation = d.formation if d.formation is not None else np.zeros((len(states), 3))
            self.pub_prediction.put(PredictedTrajectory(uav_id=self.id, t0_s=tel.t_s, dt_s=self.period_s,
                                                        step=d.step, down_m=tel.down_m,
                                                        yaw_deg=math.degrees(yaw_sp), states=states,
                                                        formation=formation))
        if self.formation_log is not None and d.formation is not None:
            self.formation_log.row(f"{tel.t_s + self.period_s:.3f}", d.step, *map(float, d.formation[0]))
        for kind, constellation, detail in d.events:
            self._event(kind, constellation, detail, step=d.step)
        self._publish_state(tel, x, yaw, d.phase, d.step, d.pose_error_m)

    def _position(self, tel) -> tuple[np.ndarray, float | None]:
        """The position measurement and its noise (None: the estimator's default for
        GNSS): for the follower, the leader's estimate plus the filtered relative
        position while fixes come in; its own navigation solution otherwise, weighed
        lightly while holding for a capture."""
        gnss = np.array([tel.north_m, tel.east_m])
        gnss_noise = HOLDING_GNSS_NOISE_M if self.executor and self.executor.phase in ("holding", "capturing") \
            else None
        if not isinstance(self.localizer, FollowerLocalizer):
            return gnss, gnss_noise
        state = self.localizer.update(tel.t_s, np.array([tel.vn_m_s, tel.ve_m_s]))
        if state != self.localization:
            log.info("localization: %s -> %s", self.localization, state)
            self._event("warning", -1, f"localization {state}")
            self.localization = state
        fused = self.localizer.position(tel.t_s)
        if state == "gnss" or fused is None:
            return gnss, gnss_noise
        return fused, RELATIVE_POSITION_NOISE_M

    def _control(self, x: np.ndarray, d) -> tuple[np.ndarray, np.ndarray | None]:
        if d.ref_pos is None:
            return np.zeros(2), None
        res = self.mpc.solve(x, d.ref_pos, d.ref_vel)
        self.solve_times.add(res.solve_time_s)
        if not res.success:
            log.debug("MPC %s after %d iterations: fallback input", res.status, res.iterations)
        states = res.states[:, [0, 3, 1, 4, 2, 5]]       # north, east, vn, ve, an, ae
        return res.input_m_s, states

    def _yaw_setpoint(self, target: float, current: float) -> float:
        if self.yaw_cmd is None:
            self.yaw_cmd = current
        step = math.radians(self.ctx.settings.control.yaw_rate_max_deg_s) * self.period_s
        err = (target - self.yaw_cmd + math.pi) % (2 * math.pi) - math.pi
        self.yaw_cmd = (self.yaw_cmd + float(np.clip(err, -step, step)) + math.pi) % (2 * math.pi) - math.pi
        return self.yaw_cmd

    def _act(self, d, tel) -> None:
        c = self.client
        for action in d.actions:
            log.info("agent %d: %s", self.id, action)
            if action == ARM:
                c.arm()
            elif action == TAKEOFF:
                c.takeoff(488.0 + self.executor.altitude_m)
            elif action == OFFBOARD:
                c.set_mode(px4.OFFBOARD)
            elif action == LAND:
                c.land()

    def _publish_state(self, tel, x, yaw, phase, step, err) -> None:
        if self.bus is None:
            return
        self.pub_state.put(UavState(uav_id=self.id, t_s=tel.t_s, north_m=float(x[0]), east_m=float(x[3]),
                                    down_m=tel.down_m, vn_m_s=float(x[1]), ve_m_s=float(x[4]), vd_m_s=tel.vd_m_s,
                                    yaw_deg=math.degrees(yaw), step=step, phase=phase, pose_error_m=float(err),
                                    localization=self.localization))
        if tel.t_s - self.last_status_t >= self.ctx.settings.mission.status_period_s:
            self.last_status_t = tel.t_s
            ex = self.executor
            self.pub_status.put(AgentStatus(
                uav_id=self.id, role=self.role, mission_id=self.mission_id, t_s=tel.t_s, phase=phase,
                autopilot_mode=px4.mode_name(self.client.mode), step=step,
                steps_total=len(ex.steps) if ex else 0, north_m=float(x[0]), east_m=float(x[3]),
                down_m=tel.down_m, speed_m_s=float(math.hypot(x[1], x[4])), formation_error_m=float(err),
                link_ok=self.client.link_ok, peer_ok=self.peer.alive, localization=self.localization,
                dropped_messages=self.bus.dropped_total))

    def _event(self, kind: str, constellation: int, detail: str, step: int | None = None) -> None:
        if self.bus is None:
            return
        t = self.client.position.t_s if self.client.position else 0.0
        event = MissionEvent(mission_id=self.mission_id, kind=kind, t_s=t, uav_id=self.id,
                             step=-1 if step is None else step, constellation=constellation, detail=detail)
        if kind == "plan_accepted":
            self.history.clear()                 # the history is the current mission's
        self.history.append(event)
        self.pub_events.put(event)
