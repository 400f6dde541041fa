"""The mission executor (paper IV-C, V-B): pure logic, one step per telemetry.

For each constellation in plan order: fly there in formation; when both UAVs have
been within T_pos and T_vel of their poses (and on heading) for the hold time, the
leader orders a synchronized capture a little ahead in time; both capture; go on.

The executor neither talks MAVLink nor zenoh: it reads an :class:`Observation` and
returns a :class:`Decision` the agent carries out.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from protocol.config import MissionSettings, Settings
from protocol.messages import CaptureOrder, EventKind, Phase, PredictedTrajectory, UavState
from protocol.plan import Plan, TransitionLimits
from protocol.transition import Transition, wrap_rad

from . import trajectory

AGE_WINDOW_S = 5.0             # the follower state's recent ages, for the capture lead
FRESH_S = 0.5                  # the follower is holding only on a state younger than this (or
                               # twice its worst recent age, on a slower link)
LEAD_MAX_S = 3.0               # the capture lead's bound (ages above half of it are an outage)
LEG_ACK_TIMEOUT_S = 2.0        # start a leg without the follower's word after this long

ARM, TAKEOFF, OFFBOARD, LAND = "arm", "takeoff", "offboard", "land"


@dataclass
class Observation:
    t_s: float
    state: np.ndarray               # KF state: p, v, a north; p, v, a east
    down_m: float
    yaw_rad: float
    armed: bool
    offboard: bool
    in_air: bool
    peer_alive: bool = True
    leader_prediction: PredictedTrajectory | None = None     # follower
    leader_state: UavState | None = None                     # follower
    follower_state: UavState | None = None                   # leader
    capture_order: CaptureOrder | None = None                # follower
    commands: list[str] = field(default_factory=list)
    vd_m_s: float = 0.0                                      # filtered vertical speed
    above_home_m: float = 0.0                                # height above its own home (its take-off spot)
    home_ne: np.ndarray | None = None                        # its home in the mission frame (the fence's centre)

    @property
    def speed_m_s(self) -> float:
        return float(math.sqrt(self.state[1] ** 2 + self.state[4] ** 2 + self.vd_m_s ** 2))


@dataclass
class Decision:
    phase: str
    step: int
    ref_pos: np.ndarray | None = None       # (h, 2); None: hold still (zero velocity)
    ref_vel: np.ndarray | None = None
    yaw_rad: float = 0.0
    down_m: float | None = None
    actions: list[str] = field(default_factory=list)
    capture_sequence: int | None = None
    capture_order: CaptureOrder | None = None
    events: list[tuple[str, int, str]] = field(default_factory=list)   # (kind, constellation, detail)
    pose_error_m: float = 0.0
    formation: np.ndarray | None = None     # leader: (h, 3) offset north, east, follower yaw (deg)


@dataclass(frozen=True)
class ExecutorSettings:
    horizon: int
    period_s: float
    mission: MissionSettings
    transitions: str                      # paper: straight line and jumps; smooth: planned transitions
    transition: TransitionLimits          # the legs' speed, acceleration and turn rate
    stale_prediction_s: float = 0.15
    leg_announce_s: float = 0.15          # a leg starts at least this long after the leader plans it
    brake_accel_m_s2: float = 1.5         # the vehicle's limit, for the stopping point of a hold
    takeoff_tol_m: float = 1.0
    offboard_after_s: float = 1.2         # setpoints must stream >1 s before OFFBOARD
    leader_wait_s: float = 60.0           # how long the leader waits for the follower to be up

    @classmethod
    def of(cls, settings: Settings, plan: Plan) -> "ExecutorSettings":
        """The process settings and what the plan says of its legs."""
        c = settings.control
        return cls(horizon=c.horizon, period_s=c.period_s, mission=settings.mission, transitions=plan.transitions,
                   transition=plan.transition, stale_prediction_s=c.stale_prediction_periods * c.period_s)


class MissionExecutor:
    def __init__(self, role: str, plan: Plan, mission_id: str, cfg: ExecutorSettings) -> None:
        self.role, self.plan, self.mission_id, self.cfg = role, plan, mission_id, cfg
        self.index = 0 if role == "leader" else 1
        self.steps = plan.steps()
        self.phase = Phase.PLANNED
        self.after_landing = Phase.DONE       # or ABORTED: the phase once on the ground, disarmed
        self.step = 0
        self.paused_from: str | None = None
        self.hold_since: float | None = None
        self.capture_at: float | None = None
        self.capture_done: set[int] = set()
        self.streaming_since: float | None = None
        self.hold_pos: np.ndarray | None = None
        self.ready_since: float | None = None
        self.last_order: CaptureOrder | None = None
        self._asked: dict[str, float] = {}
        self.altitude_m = plan.flight_altitude_m
        self.hold_reason: str | None = None
        self.fence_hold: np.ndarray | None = None   # where it holds at the fence
        self.leg: Transition | None = None
        self.leg_step = -1
        self.follower_ages: deque[tuple[float, float]] = deque()
        self.step_started_s: float | None = None   # when the leader moved on to its current step
        self.prediction_steps = [0, 0]    # follower steps on a fresh, on a stale leader prediction

    @property
    def phase(self) -> Phase:
        return self._phase

    @phase.setter
    def phase(self, value: Phase | str) -> None:
        self._phase = Phase(value)

    def resume(self, captured_constellations: set[int]) -> None:
        """Continue a mission of which these constellations are already captured (an
        agent restarted mid-mission): from the first one that is not."""
        self.capture_done = {i for i, c in enumerate(self.steps) if c.id in captured_constellations}
        remaining = [i for i in range(len(self.steps)) if i not in self.capture_done]
        self.step = remaining[0] if remaining else len(self.steps) - 1

    # ------------------------------------------------------------ helpers
    def pose(self, step: int | None = None) -> tuple[np.ndarray, float]:
        c = self.steps[self.step if step is None else step]
        p = c.poses[self.index]
        return np.array([p.north_m, p.east_m]), math.radians(p.yaw_deg)

    def offset(self, step: int) -> np.ndarray:
        return self.plan.offset(self.steps[step].id)

    def _once(self, action: str, t_s: float, every_s: float = 3.0) -> bool:
        last = self._asked.get(action)
        if last is None or t_s - last > every_s:
            self._asked[action] = t_s
            return True
        return False

    # ------------------------------------------------------------ the step
    def decide(self, ob: Observation) -> Decision:
        d = Decision(self.phase, self.step, down_m=-self.altitude_m, yaw_rad=ob.yaw_rad)
        for cmd in ob.commands:
            self._command(cmd, ob, d)
        if self.phase in (Phase.PLANNED, Phase.DONE, Phase.ABORTED, Phase.LANDING):
            if self.phase == Phase.LANDING and ob.offboard and self._once(LAND, ob.t_s):
                d.actions.append(LAND)
            if self.phase == Phase.LANDING and not ob.armed and not ob.in_air:
                self.phase = self.after_landing
            d.ref_pos = None
            return self._finish(d)
        if self.phase != Phase.TAKEOFF and ob.armed and ob.in_air and not ob.offboard:
            # after a failsafe (a frozen process, a lost link): streaming again, ask again
            if self._once(OFFBOARD, ob.t_s, 1.5):
                d.actions.append(OFFBOARD)
        if self.phase == Phase.TAKEOFF:
            self._takeoff(ob, d)
        elif self.phase == Phase.PAUSED:
            self._hold_here(ob, d, "paused")
        elif not ob.peer_alive:
            self._hold_here(ob, d, "peer lost")
            self.hold_since = None                     # the capture rule starts again
        else:
            if self.hold_reason in ("paused", "peer lost"):
                self.hold_reason = None
            if self.role == "leader":
                self._leader(ob, d)
            else:
                self._follower(ob, d)
            self._keep_inside_the_fence(ob, d)
        return self._finish(d)

    def _keep_inside_the_fence(self, ob: Observation, d: Decision) -> None:
        """A reference that would take the UAV beyond the plan's fence from its home (a bad
        estimate, a bad plan): hold where it is instead, and say so once per hold."""
        fence = self.plan.fence_m
        if fence is None or ob.home_ne is None or d.ref_pos is None:
            return
        if float(np.linalg.norm(d.ref_pos - ob.home_ne, axis=1).max()) <= fence:
            self.fence_hold = None
            return
        if self.fence_hold is None:
            self.fence_hold = self._stopping_point(ob)
            d.events.append((EventKind.GEOFENCE_HOLD, self.steps[self.step].id,
                             f"a reference beyond the fence of {fence:.0f} m from home: holding"))
        d.ref_pos, d.ref_vel = trajectory.hold_reference(self.fence_hold, self.cfg.horizon)
        self.hold_since = None                             # no capture while fenced

    def _finish(self, d: Decision) -> Decision:
        d.phase, d.step = self.phase, self.step
        return d

    def _command(self, cmd: str, ob: Observation, d: Decision) -> None:
        if cmd == "start" and self.phase == Phase.PLANNED:
            self.phase = Phase.TAKEOFF
            d.events.append((EventKind.STARTED, -1, f"{self.role} starting"))
        elif cmd == "pause" and (self.phase.flying_mission or self.phase == Phase.TAKEOFF):
            self.paused_from, self.phase = self.phase, Phase.PAUSED
            self.hold_pos = ob.state[[0, 3]].copy()
            d.events.append((EventKind.PAUSED, -1, ""))
        elif cmd == "resume" and self.phase == Phase.PAUSED:
            self.phase, self.paused_from = self.paused_from or Phase.TRANSIT, None
            self.hold_since = None
            d.events.append((EventKind.RESUMED, -1, ""))
        elif cmd == "abort" and self.phase not in (Phase.DONE, Phase.ABORTED):
            self.phase, self.after_landing = Phase.LANDING, Phase.ABORTED
            d.events.append((EventKind.ABORTED, -1, "abort commanded: landing"))

    def _takeoff(self, ob: Observation, d: Decision) -> None:
        self.streaming_since = self.streaming_since if self.streaming_since is not None else ob.t_s
        _, yaw = self.pose(0)
        d.yaw_rad = ob.yaw_rad
        if not ob.armed and not ob.in_air:
            if self._once(ARM, ob.t_s, 1.0):
                d.actions.append(ARM)
            return
        if not ob.in_air or ob.down_m > -self.altitude_m + self.cfg.takeoff_tol_m:
            if not ob.offboard and ob.above_home_m < 1.0 and self._once(TAKEOFF, ob.t_s, 5.0):
                d.actions.append(TAKEOFF)
            return
        if not ob.offboard:
            if ob.t_s - self.streaming_since > self.cfg.offboard_after_s and self._once(OFFBOARD, ob.t_s, 1.0):
                d.actions.append(OFFBOARD)
            return
        self.phase, self.ready_since, self.hold_since = Phase.TRANSIT, ob.t_s, None
        self.hold_pos = ob.state[[0, 3]].copy()

    def _hold_here(self, ob: Observation, d: Decision, reason: str = "waiting") -> None:
        """Hold still where the UAV was when the reason to hold began."""
        if self.hold_pos is None or self.hold_reason != reason:
            self.hold_pos, self.hold_reason = self._stopping_point(ob), reason
        d.ref_pos, d.ref_vel = trajectory.hold_reference(self.hold_pos, self.cfg.horizon)

    def _stopping_point(self, ob: Observation) -> np.ndarray:
        """Where the UAV comes to rest braking at the vehicle's limit."""
        vel = ob.state[[1, 4]]
        return ob.state[[0, 3]] + vel * np.linalg.norm(vel) / (2 * self.cfg.brake_accel_m_s2)

    # ------------------------------------------------------------ leader
    def _leader(self, ob: Observation, d: Decision) -> None:
        fol = ob.follower_state
        self._note_follower_age(ob)
        follower_up = fol is not None and fol.phase.flying_mission
        if not follower_up and self.step == 0 and ob.t_s - (self.ready_since or ob.t_s) < self.cfg.leader_wait_s:
            self._hold_here(ob, d, "waiting for the follower")
            return
        target, yaw = self.pose()
        pos = ob.state[[0, 3]]
        if self.cfg.transitions == "smooth":
            self._smooth_reference(ob, d, pos)
        else:
            follower_yaw = math.radians(self.steps[self.step].poses[1].yaw_deg)
            d.ref_pos, d.ref_vel = trajectory.straight_line(pos, target, self.cfg.transition.speed_m_s,
                                                            self.cfg.period_s, self.cfg.horizon)
            d.yaw_rad = yaw
            d.formation = np.tile([*self.offset(self.step), math.degrees(follower_yaw)], (self.cfg.horizon, 1))
        err = float(np.linalg.norm(pos - target))
        d.pose_error_m = err
        m = self.cfg.mission
        speed = ob.speed_m_s
        mine = self._still_on_pose(err, speed) and abs(
            wrap_rad(ob.yaw_rad - yaw)) < math.radians(m.heading_tol_deg)
        theirs = (fol is not None and fol.step == self.step and fol.phase.on_pose
                  and ob.t_s - fol.t_s < self._fresh_s())
        if self.phase == Phase.CAPTURING:
            if ob.t_s + 1e-9 >= self.capture_at:
                c = self.steps[self.step]
                d.capture_sequence = c.id + 1
                d.events.append((EventKind.CAPTURE, c.id, f"step {self.step + 1} of {len(self.steps)}"))
                self.capture_done.add(self.step)
                self._advance(d)
            return
        self.phase = Phase.HOLDING if err < 2.0 else Phase.TRANSIT
        if mine and theirs:
            self.hold_since = self.hold_since if self.hold_since is not None else ob.t_s
            if ob.t_s - self.hold_since + 1e-9 >= m.capture_hold_s:
                self.capture_at = ob.t_s + self._capture_lead_s()
                self.phase = Phase.CAPTURING
                c = self.steps[self.step]
                d.capture_order = CaptureOrder(mission_id=self.mission_id, step=self.step, constellation=c.id,
                                               capture_t_s=self.capture_at)
        else:
            self.hold_since = None

    def _note_follower_age(self, ob: Observation) -> None:
        """How old the follower's state is on arrival: its delay plus its period."""
        fol = ob.follower_state
        if fol is not None and ob.t_s - fol.t_s < LEAD_MAX_S / 2:
            self.follower_ages.append((ob.t_s, ob.t_s - fol.t_s))
        while self.follower_ages and ob.t_s - self.follower_ages[0][0] > AGE_WINDOW_S:
            self.follower_ages.popleft()

    def _capture_lead_s(self) -> float:
        """Agree the capture moment far enough ahead for the order to reach the
        follower in time over a slow or lossy link (twice the follower state's worst
        recent age: a lost packet's retransmission delays the order as much)."""
        return max(self.cfg.mission.capture_lead_s, 2.0 * self._worst_follower_age_s())

    def _worst_follower_age_s(self) -> float:
        return max((age for _, age in self.follower_ages), default=0.0)

    def _fresh_s(self) -> float:
        """How old the follower's state may be and still count: a lost packet on a
        slow link stalls its stream for a while, which must not restart the hold."""
        return min(LEAD_MAX_S / 2, max(FRESH_S, 2.0 * self._worst_follower_age_s()))

    def _smooth_reference(self, ob: Observation, d: Decision, pos: np.ndarray) -> None:
        leg = self._transition(ob, pos)
        if leg is None:                                # the follower has not heard of the step yet
            off0, fyaw0 = self._leg_start(ob, pos)
            self._hold_here(ob, d, "announcing the leg")
            d.formation = np.tile([*off0, math.degrees(fyaw0)], (self.cfg.horizon, 1))
            return
        ref = leg.sample(ob.t_s + self.cfg.period_s * np.arange(self.cfg.horizon + 1))   # now, then the horizon
        d.ref_pos, d.ref_vel = ref["pos"][1:], ref["vel"][1:]
        d.yaw_rad = float(ref["leader_yaw"][0])
        d.formation = np.column_stack([ref["offset"][1:], np.degrees(ref["follower_yaw"][1:])])

    def _leg_start(self, ob: Observation, pos: np.ndarray) -> tuple[np.ndarray, float]:
        """The formation offset and follower heading a leg starts from."""
        fol = ob.follower_state
        if self.step == 0:
            return ((np.array([fol.north_m, fol.east_m]) - pos) if fol else self.offset(0),
                    math.radians(fol.yaw_deg) if fol else ob.yaw_rad)
        return self.offset(self.step - 1), math.radians(self.steps[self.step - 1].poses[1].yaw_deg)

    def _transition(self, ob: Observation, pos: np.ndarray) -> Transition | None:
        """The planned motion of the formation to the current step's constellation,
        planned once the follower's state shows it has the step (the leader's
        prediction reached it), to start twice the round trip that took later: the
        prediction that shows the start then reaches the follower before the start,
        even as the delay varies, and both UAVs start together. None while waiting."""
        if self.leg is not None and self.leg_step == self.step:
            return self.leg
        if self.step_started_s is None:
            self.step_started_s = ob.t_s
        waited = ob.t_s - self.step_started_s
        fol = ob.follower_state
        heard = fol is not None and fol.step == self.step and ob.t_s - fol.t_s < self._fresh_s()
        if not heard and waited < LEG_ACK_TIMEOUT_S:
            return None
        target, yaw = self.pose()
        off0, fyaw0 = self._leg_start(ob, pos)
        fyaw1 = math.radians(self.steps[self.step].poses[1].yaw_deg)
        self.leg = Transition.plan(
            ob.t_s + max(self.cfg.leg_announce_s, 2.0 * waited), pos, target, off0, self.offset(self.step),
            (ob.yaw_rad, fyaw0), (yaw, fyaw1), self.cfg.transition.speed_m_s, self.cfg.transition.accel_m_s2,
            self.cfg.transition.yaw_rate_rad_s, self.plan.baseline_dip(self.steps[self.step].id))
        self.leg_step, self.hold_reason = self.step, None
        return self.leg

    def _still_on_pose(self, error_m: float, speed_m_s: float) -> bool:
        """The capture rule on this UAV's estimates, inside the tolerances by the margins."""
        m = self.cfg.mission
        return (error_m < m.capture_position_tol_m - m.capture_position_margin_m
                and speed_m_s < m.capture_speed_tol_m_s - m.capture_speed_margin_m_s)

    def _advance(self, d: Decision) -> None:
        self.hold_since, self.capture_at = None, None
        if self.step + 1 >= len(self.steps):
            self.phase = Phase.DONE
            d.events.append((EventKind.MISSION_COMPLETE, -1, f"{len(self.steps)} constellations captured"))
            if self.cfg.mission.on_complete == "land":
                self.phase = Phase.LANDING
            return
        self.step += 1
        self.step_started_s = None
        self.phase = Phase.TRANSIT
        d.events.append((EventKind.LEG_STARTED, self.steps[self.step].id, f"step {self.step + 1}"))

    # ------------------------------------------------------------ follower
    def _follower(self, ob: Observation, d: Decision) -> None:
        pred, lead = ob.leader_prediction, ob.leader_state
        order = ob.capture_order
        if order is not None and order.mission_id == self.mission_id and order.step not in self.capture_done:
            self.last_order = order
        if self.last_order is not None and ob.t_s + 1e-9 >= self.last_order.capture_t_s:
            o = self.last_order
            d.capture_sequence = o.constellation + 1
            d.events.append((EventKind.CAPTURE, o.constellation, "follower"))
            self.capture_done.add(o.step)
            self.last_order = None
        if pred is None:
            self._hold_here(ob, d, "no prediction")
            return
        self.step = max(0, min(pred.step, len(self.steps) - 1))
        offset = self.offset(self.step)
        stale = ob.t_s - pred.t0_s > self.cfg.stale_prediction_s
        self.prediction_steps[stale] += 1
        rows = pred.formation if len(pred.formation) == len(pred.states) else None
        if stale and lead is not None:
            # keep the formation relative to the last known leader state
            now_offset = rows[0, :2] if rows is not None else offset
            target = np.array([lead.north_m, lead.east_m]) + now_offset
            d.ref_pos, d.ref_vel = trajectory.hold_reference(target, self.cfg.horizon)
        else:
            d.ref_pos, d.ref_vel = trajectory.shifted_prediction(
                pred.t0_s, pred.dt_s, pred.states, ob.t_s, self.cfg.period_s, self.cfg.horizon,
                rows[:, :2] if rows is not None else offset)
        if rows is not None:
            t_rows = pred.t0_s + pred.dt_s * np.arange(1, len(rows) + 1)
            d.yaw_rad = wrap_rad(float(np.interp(ob.t_s, t_rows, np.unwrap(np.radians(rows[:, 2])))))
        else:
            _, d.yaw_rad = self.pose()
        if lead is not None:
            formation_target = np.array([lead.north_m, lead.east_m]) + offset
            d.pose_error_m = float(np.linalg.norm(ob.state[[0, 3]] - formation_target))
        m = self.cfg.mission
        speed = ob.speed_m_s
        on_pose = (self._still_on_pose(d.pose_error_m, speed)
                   and abs(wrap_rad(ob.yaw_rad - d.yaw_rad)) < math.radians(m.heading_tol_deg))
        if lead is not None and lead.phase in (Phase.DONE, Phase.LANDING) and pred.step >= len(self.steps) - 1 \
                and len(self.steps) - 1 in self.capture_done:
            self.phase = Phase.LANDING if m.on_complete == "land" else Phase.DONE
            return
        self.phase = Phase.CAPTURING if self.last_order else (Phase.HOLDING if on_pose else Phase.TRANSIT)
