"""The mission executor (paper IV-C, V-B): pure logic, one step per telemetry.

For each constellation in its team's order: fly there in formation; when every UAV
of the team has been within T_pos and T_vel of its pose (and on heading) for the hold
time, the leader orders a synchronized capture a little ahead in time; all capture; go
on. A team is a leader and k - 1 followers; each follower flies the leader's
prediction shifted by its own offset. Near a UAV of another team, a UAV that would
come closer holds (``separation_hold``).

The executor neither talks MAVLink nor zenoh: it reads an :class:`Observation` and
returns a :class:`Decision` the agent carries out.
"""
from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from protocol.config import MissionSettings, Settings
from protocol.flight_energy import HOME_ENERGY_FACTOR, HOME_MARGIN_PCT, Conditions
from protocol.messages import CaptureOrder, EventKind, Phase, PredictedTrajectory, UavState
from protocol.plan import DESCENT_RADIUS_M, DESCENT_RUN, Plan, TransitionLimits
from protocol.transition import Transition, wrap_rad

from . import mission_phases, trajectory

log = logging.getLogger(__name__)

AGE_WINDOW_S = 20.0            # the peers' recent message ages, for the capture lead and an order's margin
FRESH_S = 0.5                  # the follower is holding only on a state younger than this (or
                               # twice its worst recent age, on a slower link)
LEAD_MAX_S = 3.0               # the capture lead's bound (ages above half of it are an outage)
LEG_ACK_TIMEOUT_S = 2.0        # start a leg without the follower's word after this long
MAX_CAPTURE_ORDERS = 6         # orders for one capture before the leader captures regardless
TAKEOFF_BELOW_M = 1.0          # PX4's take-off is sent to a UAV less high than this above its home
COMMIT_MARGIN_PERIODS = 2      # a timed camera is set this many control periods before the instant, at least
REORDER_S = 0.5                # a pass's order is sent again this often until every follower holds it

ARM, TAKEOFF, OFFBOARD, LAND, RETURN = "arm", "takeoff", "offboard", "land", "return"
RETURN_OVER_MATE_M = 5.0       # a UAV going home alone climbs this far above its mate and the way home first
RTL_RETURN_ALT_MAX_M = 150.0   # PX4's range of RTL_RETURN_ALT
AIRBORNE_ABOVE_HOME_M = 5.0    # in the air this high and not climbing: up already (a restarted agent), not taking off
CLIMBING_M_S = 0.3             # ... climbing: PX4's take-off rises faster than this
CLIMB_TOL_M = 1.0              # a leg starts once every member is this close to its cruise altitude
MAX_HEIGHT_BIAS_M = 3.0        # the most a follower corrects its height by its relative measurement
ALTITUDE_TOL_M = 0.3           # the capture rule's altitude tolerance (the vertical is the autopilot's hold)
ALTITUDE_GAIN_1_S = 0.5        # the vertical: a commanded rate toward the target height (control_step) ...
CLIMB_MAX_M_S, SINK_MAX_M_S = 2.0, 1.0     # ... within these
HOME_REACHED_M = 1.0           # a team is home when each UAV is this close to its start, and slow
HOME_WAIT_S = 20.0             # the leader lands without a follower's word after this long at home
LANDING_SPEED_M_S, LANDING_SETTLE_S = 1.0, 5.0      # PX4's MPC_LAND_SPEED, and touching down
BATTERY_CHECK_S = 0.5          # the energy rule for going home is judged this often (BATTERY_STATUS: 1 Hz)
GROUNDED_BELOW_M = 2.0         # a UAV done this low (over the mission's origin) is on the ground
LEG_AGAIN_M = 1.0              # a hold this far from the pose plans the rest of the leg again
NO_FIX_CAPTURE_S = 20.0        # a follower at its pose without a fresh relative fix this long holds it on GNSS
LOST_MATE_ROOM_M = 2.0         # a team holds this much beyond the plan's separation from a lost mate's stop
TEAM_WAIT_MAX_S = 120.0        # a planned wait is stretched for a late team this long at most
HOME_FACTOR, HOME_MARGIN_S = 1.25, 15.0             # go home while the battery has this over what it takes
RIGHT_OF_WAY_MARGIN_M = 0.5    # a team with the right of way holds only this far inside the separation
STEP_ASIDE_MARGIN_M = 2.0      # a team that yields steps this far beyond the separation
PADS_LOOKAHEAD_S = 5.0         # a team stays on its pads while another's UAV would be over them this soon
STEP_ASIDE_LOOKAHEAD_S = 3.0   # ... from the path of a UAV with the right of way that would pass closer this soon
HOMEWARD_RANK = {Phase.LANDING: 0, Phase.RETURNING: 1}   # the right of way: landing, going home, then at work
AT_WORK_RANK = 2


def right_of_way(phase: Phase, team_id: int) -> tuple[int, int]:
    """A team's place in the right of way (lower goes first): by what it does, then by id."""
    return HOMEWARD_RANK.get(phase, AT_WORK_RANK), team_id


class RecentAges:
    """The worst age of a peer's messages on arrival over the last AGE_WINDOW_S: its
    delay plus its period, and the stalls of a lossy link (a lost packet's
    retransmission holds up all behind it). Ages of LEAD_MAX_S / 2 and more are an
    outage, not a delay."""

    def __init__(self) -> None:
        self._ages: deque[tuple[float, float]] = deque()

    def note(self, t_s: float, age_s: float | None) -> None:
        """An age heard at t_s (None: none heard); the window moves on either way."""
        if age_s is not None and age_s < LEAD_MAX_S / 2:
            self._ages.append((t_s, age_s))
        while self._ages and t_s - self._ages[0][0] > AGE_WINDOW_S:
            self._ages.popleft()

    def worst_s(self) -> float:
        return max((age for _, age in self._ages), default=0.0)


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
    follower_states: dict[int, UavState] = field(default_factory=dict)   # leader: by UAV id
    others: tuple[UavState, ...] = ()                        # fresh states of other teams' UAVs
    capture_order: CaptureOrder | None = None                # follower
    commands: list[str] = field(default_factory=list)
    vd_m_s: float = 0.0                                      # filtered vertical speed
    above_home_m: float = 0.0                                # height above its own home (its take-off spot)
    home_ne: np.ndarray | None = None                        # its home in the mission frame (the fence's centre)
    battery_low: bool = False                                # the autopilot's battery warning
    battery_failsafe: bool = False                           # critical: the autopilot flies it home or down
    battery_left_s: float = -1.0                             # flight time left at the present power (-1: unknown)
    battery_pct: float = -1.0                                # the pack's charge (BATTERY_STATUS; -1: unknown)
    height_bias_m: float | None = None                       # follower: its altitude's bias against its leader's
    capture_ready: bool = True                               # follower: on a fresh relative fix (or GNSS alone)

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
    capture_sequence: int | None = None     # the camera's command: this image number ...
    capture_at_s: float | None = None       # ... at this instant (common clock; None: now)
    cancel_captures: bool = False           # the camera's timed captures called off
    capture_order: CaptureOrder | None = None
    events: list[tuple[str, int, str]] = field(default_factory=list)   # (kind, constellation, detail)
    pose_error_m: float = 0.0
    formation: np.ndarray | None = None     # leader: (h, 3 m) per follower: offset north, east, its yaw (deg)
    gimbal_pitch_deg: float | None = None   # the capture camera's pitch for the step (None: leave it)


@dataclass(frozen=True)
class ExecutorSettings:
    horizon: int
    period_s: float
    mission: MissionSettings
    transitions: str                      # paper: straight line and jumps; smooth: planned transitions
    transition: TransitionLimits          # the legs' speed, acceleration and turn rate
    stale_prediction_s: float = 0.15
    leg_announce_s: float = 0.15          # a leg starts at least this long after the leader plans it
    brake_accel_m_s2: float = trajectory.BRAKE_ACCEL_M_S2
    offboard_loss_s: float = trajectory.OFFBOARD_LOSS_S
    silent_mate_s: float = 1.0            # a team mate not heard this long: the team stops as it will
    takeoff_tol_m: float = 1.0
    offboard_after_s: float = 1.2         # setpoints must stream >1 s before OFFBOARD
    leader_wait_s: float = 60.0           # how long the leader waits for the follower to be up
    fly_through: bool = False             # the plan's capture: each constellation captured as the team passes
    pass_settle_s: float = 1.0            # ... where it passes at rest, it holds still this long

    @classmethod
    def of(cls, settings: Settings, plan: Plan) -> "ExecutorSettings":
        """The process settings and what the plan says of its legs."""
        c = settings.control
        return cls(horizon=c.horizon, period_s=c.period_s, mission=settings.mission, transitions=plan.transitions,
                   transition=plan.transition, stale_prediction_s=c.stale_prediction_periods * c.period_s,
                   silent_mate_s=c.stale_prediction_periods * c.period_s,
                   fly_through=plan.capture.fly_through, pass_settle_s=plan.capture.settle_s)


class MissionExecutor:
    def __init__(self, role: str, plan: Plan, mission_id: str, cfg: ExecutorSettings,
                 uav_id: int | None = None) -> None:
        """``uav_id``: this UAV (default: the first team's leader or first follower, by role)."""
        self.role, self.plan, self.mission_id, self.cfg = role, plan, mission_id, cfg
        uav_id = uav_id if uav_id is not None else plan.teams[0].uavs[0 if role == "leader" else 1]
        team, self.index = plan.team_of(uav_id)
        self.team_index = plan.teams.index(team)
        self.team = team
        self.followers = team.uavs[1:]
        self.steps = plan.steps(self.team_index)
        self.other_team_uavs = frozenset(plan.uavs) - frozenset(team.uavs)
        self.separation_hold: np.ndarray | None = None
        self.undeclared_transitions = 0            # changes of phase the table does not have (a bug)
        self.phase = Phase.PLANNED
        self.after_landing = Phase.DONE       # or ABORTED: the phase once on the ground, disarmed
        self.step = 0
        self.paused_from: str | None = None
        self.paused_down_m: float | None = None
        self.hold_since: float | None = None
        self.capture_at: float | None = None
        self.capture_lead = 0.0
        self.orders_sent = 0
        self.seen_armed: set[int] = set()
        self.capture_done: set[int] = set()
        self.streaming_since: float | None = None
        self.hold_pos: np.ndarray | None = None
        self.ready_since: float | None = None
        self.last_order: CaptureOrder | None = None
        self.camera_at: float | None = None        # the instant this UAV's camera is set to fire at ...
        self.camera_cid = -1                       # ... for this constellation
        self._asked: dict[str, float] = {}
        self.altitude_m = plan.flight_altitude_m
        self.hold_reason: str | None = None
        self.hold_like: tuple | None = None   # a hold moving as a lost mate: its last heard t, start, velocity
        self.formation_row: np.ndarray | None = None   # the leader's last: per follower offset north, east, yaw
        self.fence_hold: np.ndarray | None = None   # where it holds at the fence
        self.leg: Transition | None = None
        self.leg_resumed = False          # the leg is planned again from where the team is (after a hold)
        self.leg_step = -1
        self.follower_ages = RecentAges()             # leader: its followers' states
        self.leader_ages = RecentAges()               # follower: its leader's predictions
        self.step_started_s: float | None = None   # when the leader moved on to its current step
        self.team_wait_since: float | None = None  # ... and began to wait there for a late team
        self.wait_reason: str | None = None
        self.ground_wait_said = False
        self.pads_since: float | None = None       # on the ground since, for another team over the pads
        self.unfixed_since: float | None = None    # follower: at its pose without a fresh relative fix since
        self.unfixed_said = False
        self.home_cid: int | None = None           # the leg the team went home from
        self._short_at: tuple[float, bool] | None = None   # when the energy rule was last judged, and its verdict
        self.team_ids = {u: t.id for t in plan.teams for u in t.uavs}
        self.takeoff_step = 0                      # the step the team took off for (its first leg starts
                                                   # from where the UAVs are)
        self.sortie_ends = {i for i, c in enumerate(self.steps) if c.id in team.sortie_ends}   # then home, land
        self.home_leg: Transition | None = None
        self.sorties_flown: set[int] = set()       # the sorties started (one cut short is flown again)
        self.home_since: float | None = None
        self.battery_short = False                 # its battery has just enough left to get home and land
        self.return_above_home_m: float | None = None  # the climb of a return home alone (RTL_RETURN_ALT)
        self.prediction_steps = [0, 0]    # follower steps on a fresh, on a stale leader prediction
        self.height_bias: float | None = None      # follower: the altitude correction it flies with
        self.passing = False                       # leader: the current step's capture is a pass, ordered
        self.next_leg: Transition | None = None    # ... and the leg after it, flown on without a stop
        self.hold_steps: set[int] = set()          # steps whose pass was missed: captured holding
        self.order_sent_s = -math.inf

    @property
    def phase(self) -> Phase:
        return self._phase

    @phase.setter
    def phase(self, value: Phase | str) -> None:
        new = Phase(value)
        old = getattr(self, "_phase", None)
        if old is not None and not mission_phases.allowed(old, new):
            self.undeclared_transitions += 1
            log.error("executor: %s -> %s is not in the phase table (uav_agent/mission_phases.py)", old, new)
        self._phase = new

    def resume(self, captured_constellations: set[int]) -> None:
        """Continue a mission of which these constellations are already captured (an
        agent restarted mid-mission): from the first one that is not."""
        self.capture_done = {i for i, c in enumerate(self.steps) if c.id in captured_constellations}
        remaining = [i for i in range(len(self.steps)) if i not in self.capture_done]
        self.step = remaining[0] if remaining else len(self.steps) - 1

    @property
    def captured_constellations(self) -> set[int]:
        return {self.steps[i].id for i in self.capture_done}

    @property
    def sortie(self) -> int:
        """The team's sortie under way (or next, on the ground)."""
        return self.team.sortie_of(self.steps[self.step].id)

    @property
    def remaining(self) -> int:
        return len(self.steps) - len(self.capture_done)

    # ------------------------------------------------------------ helpers
    def pose(self, step: int | None = None) -> tuple[np.ndarray, float]:
        c = self.steps[self.step if step is None else step]
        p = c.poses[self.index]
        return np.array([p.north_m, p.east_m]), math.radians(p.yaw_deg)

    def offset(self, step: int) -> np.ndarray:
        """This UAV's offset from its leader at ``step`` (north, east)."""
        return self.plan.offset(self.steps[step].id, self.index)

    def offsets(self, step: int) -> np.ndarray:
        """Every follower's offset at ``step`` (m, 2)."""
        return np.array([self.plan.offset(self.steps[step].id, j) for j in range(1, len(self.team.uavs))])

    def follower_yaws(self, step: int) -> list[float]:
        return [math.radians(p.yaw_deg) for p in self.steps[step].poses[1:]]

    def formation_rows(self, offsets: np.ndarray, yaws_rad) -> np.ndarray:
        """One formation row: per follower its offset and heading (deg)."""
        return np.concatenate([[*o, math.degrees(y)] for o, y in zip(offsets, yaws_rad)])

    @property
    def takeoff_altitude_m(self) -> float:
        """The take-off's: the cruise altitude of the sortie's first leg."""
        return self.plan.cruise_altitude_m(self.steps[self.takeoff_step].id)

    def capture_altitude_m(self, step: int | None = None) -> float:
        return self.plan.altitude_m(self.steps[self.step if step is None else step].poses[self.index])

    def _altitude_for(self, ob: Observation) -> float:
        """The step's capture altitude near this UAV's pose (:meth:`_near_pose`), its leg's
        cruise altitude elsewhere (climbed before the leg, docs/captures.md)."""
        return self.capture_altitude_m() if self._near_pose(ob) else self.plan.cruise_altitude_m(self._cid())

    def _near_pose(self, ob: Observation) -> bool:
        """Within the leg's descent radius of the step's pose (DESCENT_RADIUS_M, and
        DESCENT_RUN more per metre to descend, but never over the leg's first half)."""
        target, _ = self.pose()
        capture, cruise = self.capture_altitude_m(), self.plan.cruise_altitude_m(self._cid())
        came_from = self.home_ne if self.step == self.takeoff_step else self.pose(self.step - 1)[0]
        planned = self.plan.leg_to(self._cid()).descent_radius_m
        near = min(DESCENT_RADIUS_M + DESCENT_RUN * max(cruise - capture, 0.0) if planned is None else planned,
                   max(DESCENT_RADIUS_M, 0.5 * float(np.linalg.norm(target - came_from))))
        return float(np.linalg.norm(ob.state[[0, 3]] - target)) <= near

    def _height_bias(self, ob: Observation) -> float:
        """A follower on relative localization flies at its leader's true height: its altitude
        target moved by its estimate's bias against the leader's, which the measured height
        difference shows (each GNSS receiver's vertical error is its own; the pair must be
        level). Held while the follower holds its pose: a capture is taken still."""
        if self.phase in (Phase.HOLDING, Phase.CAPTURING) and self.height_bias is not None:
            return self.height_bias
        b = ob.height_bias_m
        self.height_bias = 0.0 if b is None or not math.isfinite(b) else float(
            np.clip(b, -MAX_HEIGHT_BIAS_M, MAX_HEIGHT_BIAS_M))
        return self.height_bias

    def _climbed(self, ob: Observation) -> bool:
        """Every member of the team at the leg's cruise altitude (or above it), or the
        leader near its pose already, where the leg is flown at the capture altitude (a
        team that waited there for the climb descended meanwhile, and waited for ever)."""
        if self._near_pose(ob):
            return True
        need = self.plan.cruise_altitude_m(self._cid()) - CLIMB_TOL_M
        return min([-ob.down_m] + [-f.down_m for f in self._followers(ob) if f is not None]) >= need

    def _at_altitude(self, ob: Observation, target_down_m: float | None = None) -> bool:
        target = -self.capture_altitude_m() if target_down_m is None else target_down_m
        return abs(ob.down_m - target) < ALTITUDE_TOL_M

    def _once(self, action: str, t_s: float, every_s: float = 3.0) -> bool:
        last = self._asked.get(action)
        if last is None or t_s - last > every_s:
            self._asked[action] = t_s
            return True
        return False

    # ------------------------------------------------------------ the step
    def decide(self, ob: Observation) -> Decision:
        """One step: the operator's commands, the battery, then the phase's handler."""
        d = Decision(self.phase, self.step, down_m=self._planned_down_m(ob), yaw_rad=ob.yaw_rad)
        if self.camera_at is not None and ob.t_s + 1e-9 >= self.camera_at:      # it went off: that first
            if self.role == "leader":
                self._captured(d)
            else:
                self._follower_captured(d, self.last_order)
        for cmd in ob.commands:
            self._command(cmd, ob, d)
        if self.phase == Phase.PAUSED and self.paused_down_m is not None:
            d.down_m = self.paused_down_m              # a pause holds the height too, mid-climb or mid-descent
        self.battery_short = self._battery_short(ob)
        if ob.battery_failsafe and ob.in_air and self.phase not in (Phase.FAILSAFE, Phase.LANDING):
            self.phase, self.after_landing = Phase.FAILSAFE, self._after_landing()
            d.events.append((EventKind.BATTERY_LOW, self._cid(), "battery critical: the autopilot's failsafe "
                                                                "takes the vehicle home"))
        getattr(self, HANDLERS[self.phase])(ob, d)
        return self._finish(d)

    def _planned_down_m(self, ob: Observation) -> float:
        """The height the phase flies at, before the step's commands."""
        if self.phase in (Phase.TRANSIT, Phase.HOLDING, Phase.CAPTURING, Phase.PAUSED):
            return -self._altitude_for(ob)
        if self.phase == Phase.RETURNING:
            return -self.home_altitude_m
        return -(self.takeoff_altitude_m if self.phase == Phase.TAKEOFF else self.altitude_m)

    @property
    def home_altitude_m(self) -> float:
        """The way home's, as planned from the leg it left on (the leader knows it; a
        follower takes the higher of the leg it is on and the one before)."""
        if self.home_cid is not None:
            return self.plan.home_altitude_m(self.home_cid)
        return max(self.plan.home_altitude_m(self.steps[i].id) for i in (self.step - 1, self.step) if i >= 0)

    # ------------------------------------------------------------ the phases' handlers
    def _on_the_ground(self, ob: Observation, d: Decision) -> None:
        """Planned, landed between sorties, done or aborted: nothing to fly. An agent
        restarted on the ground after its team captured every constellation is done."""
        d.ref_pos = None
        if self.phase == Phase.PLANNED and self.steps and not self.remaining and not ob.in_air:
            self.phase = Phase.DONE
            d.events.append((EventKind.WARNING, -1, f"resumed done: {len(self.steps)} constellations already captured"))

    def _landing(self, ob: Observation, d: Decision) -> None:
        """Landing (PX4's land mode) or in the autopilot's failsafe: until it is down and disarmed."""
        if self.phase == Phase.LANDING and ob.offboard and self._once(LAND, ob.t_s):
            d.actions.append(LAND)
        if not ob.armed and not ob.in_air:
            self._landed(d)
        d.ref_pos = None

    def _paused(self, ob: Observation, d: Decision) -> None:
        self._offboard_again(ob, d)
        self._hold_here(ob, d, "paused")

    def _returning(self, ob: Observation, d: Decision) -> None:
        self._offboard_again(ob, d)
        self._return_home(ob, d)
        if self.phase == Phase.RETURNING:
            self._keep_apart(ob, d)

    def _on_the_mission(self, ob: Observation, d: Decision) -> None:
        """In transit, holding or capturing: the leader's or the follower's step, kept
        apart from other teams and inside the fence; holding while the peer is lost."""
        self._offboard_again(ob, d)
        mate = self._lost_mate(ob)
        silent = mate is not None and ob.t_s - mate.t_s > self.cfg.silent_mate_s   # a link cut, or not yet lost
        if not ob.peer_alive or silent:
            if not self._home_alone(ob, d, mate):
                self._hold_here(ob, d, "peer lost" if not ob.peer_alive else "mate silent", mate,
                                room=not ob.peer_alive)
                self._hold_without_mate(ob, d, call_off=not ob.peer_alive)
            return
        held = self._mate_held(ob)
        if held is not None:                           # back from a failsafe, its autopilot holding it still
            if not self._home_alone(ob, d, held):
                self._hold_here(ob, d, "mate held", held, room=True)
                self._hold_without_mate(ob, d, call_off=False)
            return
        if self.hold_reason in ("paused", "peer lost", "mate silent", "mate held"):
            self.hold_reason = None
            self._leg_again(ob)
        if self.role == "leader":
            self._leader(ob, d)
        else:
            self._follower(ob, d)
        self._keep_apart(ob, d)
        self._keep_inside_the_fence(ob, d)

    def _home_alone(self, ob: Observation, d: Decision, mate: UavState | None) -> bool:
        """Its battery short or low while it waits for a mate lost, silent or held: the
        team cannot fly home together, and the wait would end at the autopilot's critical
        level below the reserve. The autopilot's return takes this UAV home alone: it
        climbs first, to ``return_above_home_m`` (``RETURN_OVER_MATE_M`` over its mate and
        the way home), then flies home and lands. True when it went."""
        if not (self.battery_short or ob.battery_low):
            return False
        mate_up_m = -mate.down_m if mate is not None else 0.0
        home_up_m = -ob.down_m - ob.above_home_m                  # its home's height in the mission frame
        top_m = max(self.plan.home_altitude_m(self._cid()), -ob.down_m, mate_up_m) + RETURN_OVER_MATE_M
        self.return_above_home_m = min(top_m - home_up_m, RTL_RETURN_ALT_MAX_M)
        self._drop_pass(ob, d)
        self.phase, self.after_landing = Phase.FAILSAFE, self._after_landing()
        self.last_order, self.capture_at = None, None          # no camera fires alone: the timed one is called off
        d.actions.append(RETURN)
        who = f"its mate {mate.uav_id}" if mate is not None else "its mate"
        why = self._short_why(ob) if self.battery_short else "its own battery low"
        said = f"{why}; {who} lost, silent or held: the autopilot's return takes it home alone at " \
               f"{self.return_above_home_m:.0f} m"
        d.events.append((EventKind.BATTERY_LOW, self._cid(), said))
        return True

    def _hold_without_mate(self, ob: Observation, d: Decision, call_off: bool) -> None:
        """Holding for a mate lost, silent or held by its autopilot: the capture rule
        starts again. With ``call_off`` (the mate's liveliness lost, which both sides
        lose alike, unlike a one-sided silence on a lossy link), a capture agreed for an
        instant still ahead is called off, so that no one captures alone."""
        self.hold_since = None
        self._drop_pass(ob, d)
        if not call_off:
            return
        if self.role == "leader" and self.phase == Phase.CAPTURING and self.capture_at is not None \
                and ob.t_s + 1e-9 < self.capture_at:
            self.phase, self.capture_at = Phase.HOLDING, None
        elif self.role != "leader" and self.last_order is not None and ob.t_s + 1e-9 < self.last_order.capture_t_s:
            self.last_order = None
            self.phase = Phase.HOLDING

    def _mate_held(self, ob: Observation) -> UavState | None:
        """A team mate in the air on the mission whose autopilot does not fly its agent's
        setpoints (back from a frozen agent or a lost link, in the autopilot's hold)."""
        mates = ob.follower_states.values() if self.role == "leader" else [ob.leader_state]
        return next((s for s in mates if s is not None and not s.offboard and s.phase.flying_mission), None)

    def _offboard_again(self, ob: Observation, d: Decision) -> None:
        """After a failsafe (a frozen process, a lost link): streaming again, ask again."""
        if ob.armed and ob.in_air and not ob.offboard and self._once(OFFBOARD, ob.t_s, 1.5):
            d.actions.append(OFFBOARD)

    # ------------------------------------------------------------ sorties
    def _cid(self) -> int:
        return self.steps[self.step].id

    def _after_landing(self) -> Phase:
        """Home with constellations left: landed between sorties; else done."""
        return Phase.LANDED if self.remaining else Phase.DONE

    def _landed(self, d: Decision) -> None:
        self.phase, self.home_leg = self.after_landing, None
        if self.phase == Phase.LANDED:
            d.events.append((EventKind.SORTIE_COMPLETE, -1, f"home, {self.remaining} constellations left: swap "
                                                            "the batteries, then start the next sortie"))
        elif self.team.sorties and self.phase == Phase.DONE:
            d.events.append((EventKind.SORTIE_COMPLETE, -1, "home: the mission is complete"))

    def home_need_s(self, ob: Observation) -> float:
        """The time to fly home from here and land, by the plan's leg limits and PX4's landing."""
        lim = self.cfg.transition
        dist = float(np.linalg.norm(ob.state[[0, 3]] - self.home_ne))
        return dist / lim.speed_m_s + lim.speed_m_s / lim.accel_m_s2 + ob.above_home_m / LANDING_SPEED_M_S \
            + LANDING_SETTLE_S

    def home_need_pct(self, ob: Observation) -> float:
        """The share of a full pack (%) the way home and the landing take from here, by
        the plan's power model in its wind (protocol.flight_energy): as the planner counts."""
        b, lim = self.plan.battery, self.cfg.transition
        conditions = Conditions.of(b, self.plan.wind)
        to_home = self.home_ne - ob.state[[0, 3]]
        fly_s = float(np.linalg.norm(to_home)) / lim.speed_m_s + lim.speed_m_s / lim.accel_m_s2
        home_m = self.home_altitude_m if self.phase == Phase.RETURNING else self.plan.home_altitude_m(self._cid())
        _, joules = conditions.way_home(to_home[None], fly_s, np.array([ob.above_home_m]), home_m)
        return 100.0 * (joules + LANDING_SETTLE_S * conditions.hover_w()) / b.capacity_j

    def _battery_short(self, ob: Observation) -> bool:
        """Its battery lasts little more than the way home: go now. With the plan's battery,
        by energy, down to the reserve; without, by the autopilot's time left at the power drawn now."""
        if not (ob.in_air and self.phase.flying_mission):
            return False
        if self.plan.battery is not None and ob.battery_pct >= 0:
            if self._short_at is None or ob.t_s - self._short_at[0] >= BATTERY_CHECK_S:   # the pack reports at 1 Hz
                need = self._reserve_pct + HOME_ENERGY_FACTOR * self.home_need_pct(ob) + HOME_MARGIN_PCT
                self._short_at = (ob.t_s, ob.battery_pct < need)
            return self._short_at[1]
        return 0 < ob.battery_left_s < HOME_FACTOR * self.home_need_s(ob) + HOME_MARGIN_S

    def _short_why(self, ob: Observation) -> str:
        if self.plan.battery is not None and ob.battery_pct >= 0:
            return (f"its own battery: {ob.battery_pct:.0f} % left, {self.home_need_pct(ob):.0f} % to get home above "
                    f"the {self._reserve_pct:.0f} % reserve")
        return f"its own battery: {ob.battery_left_s:.0f} s left, {self.home_need_s(ob):.0f} s to get home"

    @property
    def _reserve_pct(self) -> float:
        return 100.0 * self.plan.battery.reserve

    def _go_home(self, d: Decision, reason: str, cid: int) -> None:
        """End the sortie from the leg to constellation ``cid`` or from it: the team flies
        home (the leader plans the leg, followers follow it)."""
        self.phase, self.home_leg, self.home_since, self.hold_since = Phase.RETURNING, None, None, None
        self.home_cid = cid
        d.events.append((EventKind.LEG_STARTED, -1, f"home: {reason}"))

    @property
    def home_ne(self) -> np.ndarray:
        """This UAV's start in the plan: where its sorties begin and end."""
        return np.asarray(self.team.start[self.index], float)

    def _return_home(self, ob: Observation, d: Decision) -> None:
        if self.role == "leader":
            self._lead_home(ob, d)
        else:
            self._follower(ob, d)

    def _lead_home(self, ob: Observation, d: Decision) -> None:
        pos = ob.state[[0, 3]]
        starts = np.asarray(self.team.start, float)
        fols = self._followers(ob)
        if self.home_leg is None:
            offs = np.array([[f.north_m, f.east_m] if f else pos + o for f, o in
                             zip(fols, starts[1:] - starts[0])]) - pos
            yaws = (ob.yaw_rad, *[math.radians(f.yaw_deg) if f else ob.yaw_rad for f in fols])
            self.home_leg = Transition.plan(ob.t_s + self.cfg.leg_announce_s, pos, starts[0], offs,
                                            starts[1:] - starts[0], yaws, yaws, self.cfg.transition.speed_m_s,
                                            self.cfg.transition.accel_m_s2, self.cfg.transition.yaw_rate_rad_s)
        self._fly_leg(ob, d, self.home_leg)
        there = lambda p, home: float(np.linalg.norm(np.asarray(p) - home)) < HOME_REACHED_M
        mine = there(pos, starts[0]) and ob.speed_m_s < 0.3
        theirs = all(f is not None and there((f.north_m, f.east_m), home) for f, home in zip(fols, starts[1:]))
        if not mine:
            return
        self.home_since = self.home_since if self.home_since is not None else ob.t_s
        if theirs or ob.t_s - self.home_since > HOME_WAIT_S:
            self.phase, self.after_landing = Phase.LANDING, self._after_landing()

    def _fly_leg(self, ob: Observation, d: Decision, leg: Transition) -> None:
        """The reference and the followers' rows along a planned leg, from now over the horizon."""
        t = ob.t_s + self.cfg.period_s * np.arange(self.cfg.horizon + 1)
        ref = leg.sample(t)
        beyond = t > leg.end_s
        after = self._leg_after(leg) if leg is self.leg and beyond.any() else None
        if after is not None:                         # a pass: the reference flies on through the poses
            more = after.sample(t[beyond])
            for key, value in ref.items():
                value[beyond] = more[key]
        d.ref_pos, d.ref_vel = ref["pos"][1:], ref["vel"][1:]
        d.yaw_rad = float(ref["leader_yaw"][0])
        rows = np.concatenate([ref["offsets"][1:], np.degrees(ref["follower_yaws"][1:])[..., None]], axis=2)
        d.formation = rows.reshape(len(rows), -1)             # per follower: offset north, east, yaw

    def _follower_home(self, ob: Observation, d: Decision, lead: UavState | None) -> bool:
        """A follower ends its sortie with its leader: it lands when the leader does and it is
        home; it flies home alone when the leader's autopilot took over (battery failsafe).
        True when it decided."""
        if lead is None:
            return False
        home = self.home_ne
        at_home = float(np.linalg.norm(ob.state[[0, 3]] - home)) < HOME_REACHED_M
        if lead.phase == Phase.LANDING and at_home and self.phase == Phase.RETURNING:
            self.phase, self.after_landing = Phase.LANDING, self._after_landing()
            return True
        if lead.phase in (Phase.FAILSAFE, Phase.LANDED) and self.phase != Phase.LANDING:
            self.phase = Phase.RETURNING
            d.ref_pos, d.ref_vel = trajectory.straight_line(ob.state[[0, 3]], home, self.cfg.transition.speed_m_s,
                                                            self.cfg.period_s, self.cfg.horizon)
            if at_home and ob.speed_m_s < 0.3:
                self.phase, self.after_landing = Phase.LANDING, self._after_landing()
            return True
        if lead.phase == Phase.RETURNING:
            self.phase = Phase.RETURNING
        return False

    def _keep_apart(self, ob: Observation, d: Decision) -> None:
        """Teams keep the plan's separation by right of way: a team landing goes first, then
        a team going home, then the teams at work; among these the one with the lower id.
        A UAV of a team that yields holds where its reference (a leader's: any of its
        team's) would take it closer to a UAV with the right of way within the separation,
        and its team steps aside when one comes at it. A team with the right of way holds
        only when the other is still within the separation less ``RIGHT_OF_WAY_MARGIN_M``.
        Each hold is said once; no capture while it lasts. No two teams wait for each
        other: the ranks are one order at any instant. UAVs on the ground are no one's
        concern. Once a hold ends the leg, or the way home, is planned again from where
        the team is."""
        sep = self.plan.min_team_separation_m
        others = [o for o in ob.others if not _on_the_ground(o)]
        if d.ref_pos is None or not others:
            self._separation_over(ob)
            return
        own = [d.ref_pos]
        if self.role == "leader" and d.formation is not None:
            own += [d.ref_pos + d.formation[:, 3 * j:3 * j + 2] for j in range(len(self.followers))]
        here = ob.state[[0, 3]]
        now = [here] + ([here + o for o in self.offsets(self.step)] if self.role == "leader" else [])
        ranks, mine = self._ranks(others), right_of_way(self.phase, self.team.id)
        rank = lambda o: ranks[self._team_id_of(o.uav_id)]
        first = [o for o in others if rank(o) < mine and self.role == "leader"]    # the leader yields for all
        after = [o for o in others if rank(o) > mine]
        step_aside = self._step_aside(own, now, first, sep) if self.role == "leader" else None
        near = (step_aside is not None and first) or self._closing(own, now, first, sep) or \
            self._closing(own, now, after, sep - RIGHT_OF_WAY_MARGIN_M)
        if not near:
            self._separation_over(ob)
            return
        if self.separation_hold is None:
            self.separation_hold = self._stopping_point(ob)
            o = min(others, key=lambda o: math.hypot(o.north_m - here[0], o.east_m - here[1]))
            yields = rank(o) < mine
            d.events.append((EventKind.SEPARATION_HOLD, self.steps[self.step].id,
                             f"UAV {o.uav_id} of another team within {sep:g} m: "
                             + ("it has the right of way, holding" if yields else "holding until it yields")))
        if step_aside is not None:
            self.separation_hold = here + step_aside
        d.ref_pos, d.ref_vel = trajectory.hold_reference(self.separation_hold, self.cfg.horizon)
        self.hold_since = None
        self._drop_pass(ob, d)

    def _separation_over(self, ob: Observation) -> None:
        if self.separation_hold is not None:
            self.separation_hold = None
            self._leg_again(ob)
            if self.phase == Phase.RETURNING:
                self.home_leg = None              # the way home planned again from here (the leader)

    def _ranks(self, others: list[UavState]) -> dict[int, tuple[int, int]]:
        """Each other team's place in the right of way, by the most homeward of its UAVs heard."""
        ranks: dict[int, tuple[int, int]] = {}
        for o in others:
            team = self._team_id_of(o.uav_id)
            ranks[team] = min(ranks.get(team, (AT_WORK_RANK, team)), right_of_way(o.phase, team))
        return ranks

    def _other_team_progress(self, ob: Observation, leg) -> int | None:
        """How far the team this leg's planned wait is for is past the constellation it
        waits for, by its leader's fresh state: its steps beyond it (0: at it, negative:
        on its way there; once done, its whole order); None if not heard or not on its
        way there now (the planned wait alone)."""
        if leg.wait_for is None:
            return None
        team_id, cid = leg.wait_for
        team = next((t for t in self.plan.teams if t.id == team_id), None)
        lead = next((o for o in ob.others if team is not None and o.uav_id == team.uavs[0]), None)
        if lead is None or cid not in team.order:
            return None
        if lead.phase in (Phase.DONE, Phase.ABORTED):
            return len(team.order)
        progress = lead.step - team.order.index(cid)
        if progress <= 0 and lead.phase in (Phase.RETURNING, Phase.LANDING, Phase.LANDED):
            return None                                 # not on its way to it now
        return progress

    def _team_id_of(self, uav_id: int) -> int:
        """Its team's id; a stranger's is this team's + 1: it yields, this team still holds for it."""
        return self.team_ids.get(uav_id, self.team.id + 1)

    @staticmethod
    def _closing(own: list[np.ndarray], now: list[np.ndarray], others: list[UavState], within_m: float) -> bool:
        """Some member's reference comes within ``within_m`` of one of ``others``, and closer than it is now."""
        if not others:
            return False
        pts = np.array([[o.north_m, o.east_m] for o in others])
        least = lambda p: float(np.linalg.norm(np.atleast_2d(p)[:, None] - pts[None], axis=-1).min())
        return any((ahead := least(r)) < within_m and ahead < least(p) - 0.05 for r, p in zip(own, now))

    @staticmethod
    def _step_aside(own: list[np.ndarray], now: list[np.ndarray], first: list[UavState],
                    sep: float) -> np.ndarray | None:
        """The team's move out of the way of a UAV with the right of way that will pass
        within the separation of one of its members in the next ``STEP_ASIDE_LOOKAHEAD_S``:
        across its path, to the side the member is on, until its path passes the
        separation and a margin away; or straight away from a slow one within the
        separation, unless the member's reference takes it away already."""
        best = None
        for ref, member in zip(own, now):
            for o in first:
                gap = member - np.array([o.north_m, o.east_m])
                vel = np.array([o.vn_m_s, o.ve_m_s])
                speed = float(np.linalg.norm(vel))
                if speed > 0.3:
                    t = float(np.clip(gap @ vel / speed ** 2, 0.0, STEP_ASIDE_LOOKAHEAD_S))
                    if float(np.linalg.norm(gap - vel * t)) >= sep:
                        continue                                  # it passes far enough away
                    across = np.array([-vel[1], vel[0]]) / speed
                    away = across * (np.sign(gap @ across) or 1.0)
                else:
                    dist = float(np.linalg.norm(gap))
                    leaving = float(np.linalg.norm(ref[-1] - member + gap)) > dist + 0.05
                    if dist >= sep or leaving:
                        continue
                    away = gap / max(dist, 1e-9)
                need = sep + STEP_ASIDE_MARGIN_M - abs(float(gap @ away))
                if need > 0 and (best is None or need > best[0]):
                    best = (need, away * need)
        return None if best is None else best[1]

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
        self._drop_pass(ob, d)

    def _finish(self, d: Decision) -> Decision:
        d.phase, d.step = self.phase, self.step
        if self._camera_abandoned():
            d.cancel_captures, self.camera_at = True, None
        if self.role == "leader" and self.followers and self.steps:
            d.formation = self._formation_kept(d)
        cid = d.capture_sequence - 1 if d.capture_sequence is not None else \
            self.camera_cid if self.camera_at is not None else None
        if cid is not None:                            # the constellation's pitch until its image, not the next step's
            d.gimbal_pitch_deg = self.plan.constellation(cid).poses[self.index].gimbal_pitch_deg
        return d

    def _formation_kept(self, d: Decision) -> np.ndarray:
        """The leader's formation rows: as decided; else, holding, as last decided, so
        that the followers hold where they were about the leader (never on it)."""
        if d.formation is not None:
            self.formation_row = d.formation[0].copy()
            return d.formation
        if self.formation_row is None:
            self.formation_row = self.formation_rows(self.offsets(self.step), self.follower_yaws(self.step))
        return np.tile(self.formation_row, (self.cfg.horizon, 1))

    def _starting(self) -> str:
        """The start's words: the sortie, or the rest of one cut short."""
        if not self.team.sorties:
            return f"{self.role} starting"
        n = self.sortie
        if n not in self.sorties_flown:
            self.sorties_flown.add(n)
            return f"{self.role} starting sortie {n + 1}"
        left = sum(1 for i, c in enumerate(self.steps) if c.id in self.team.sorties[n] and i not in self.capture_done)
        return f"{self.role} flying the rest of sortie {n + 1} ({left} constellations)"

    def _command(self, cmd: str, ob: Observation, d: Decision) -> None:
        if cmd == "start" and self.phase in (Phase.PLANNED, Phase.LANDED):
            self.phase, self.takeoff_step = Phase.TAKEOFF, self.step
            self.streaming_since, self.ready_since, self.leg, self.leg_step = None, None, None, -1
            self.step_started_s, self.ground_wait_said = None, False
            d.events.append((EventKind.STARTED, -1, self._starting()))
        elif cmd == "pause" and (self.phase.flying_mission or self.phase == Phase.TAKEOFF):
            self._drop_pass(ob, d)
            self.paused_from, self.phase = self.phase, Phase.PAUSED
            self.hold_pos = ob.state[[0, 3]].copy()
            self.paused_down_m = ob.down_m + ob.vd_m_s * abs(ob.vd_m_s) / (2 * self.cfg.brake_accel_m_s2)
            d.events.append((EventKind.PAUSED, -1, ""))
        elif cmd == "resume" and self.phase == Phase.PAUSED:
            self.phase, self.paused_from = self.paused_from or Phase.TRANSIT, None
            self.hold_since = None
            d.events.append((EventKind.RESUMED, -1, ""))
        elif cmd == "abort" and self.phase not in (Phase.DONE, Phase.ABORTED):
            self.phase, self.after_landing = Phase.LANDING, Phase.ABORTED
            d.events.append((EventKind.ABORTED, -1, "abort commanded: landing"))

    def _takeoff(self, ob: Observation, d: Decision) -> None:
        """Arm, PX4's take-off to the take-off altitude, then offboard: in transit. A UAV
        found hovering in the air (an agent restarted in flight, its autopilot holding
        wherever the failsafe left it) goes offboard at once, at whatever height."""
        self.streaming_since = self.streaming_since if self.streaming_since is not None else ob.t_s
        _, yaw = self.pose(0)
        d.yaw_rad = ob.yaw_rad
        if not ob.armed and not ob.in_air:
            if self._waited(ob) is None:           # a wait before the sortie's first leg: on the ground
                if not self.ground_wait_said:
                    self.ground_wait_said = True
                    why = self.wait_reason or f"the plan's wait of {self.plan.leg_to(self._cid()).wait_s:.0f} s"
                    d.events.append((EventKind.WARNING, self._cid(), f"{why}: on the ground until then"))
                return
            if self._pads_in_the_way(ob, d):
                return
            if self._once(ARM, ob.t_s, 1.0):
                d.actions.append(ARM)
            return
        below = ob.down_m > -self.takeoff_altitude_m + self.cfg.takeoff_tol_m
        up_already = ob.above_home_m > AIRBORNE_ABOVE_HOME_M and ob.vd_m_s > -CLIMBING_M_S   # the MPC climbs
        if not ob.in_air or (below and not up_already):
            on_its_pad = not ob.in_air or ob.above_home_m < TAKEOFF_BELOW_M
            if not ob.offboard and on_its_pad and self._once(TAKEOFF, ob.t_s, 5.0):
                d.actions.append(TAKEOFF)
            return
        if not ob.offboard:
            if ob.t_s - self.streaming_since > self.cfg.offboard_after_s and self._once(OFFBOARD, ob.t_s, 1.0):
                d.actions.append(OFFBOARD)
            return
        self.phase, self.ready_since, self.hold_since = Phase.TRANSIT, ob.t_s, None
        self.hold_pos = ob.state[[0, 3]].copy()
        if self.step_started_s is not None:            # waited on the ground: the leg's wait is over
            self.step_started_s = ob.t_s - self.plan.leg_to(self._cid()).wait_s

    def _pads_in_the_way(self, ob: Observation, d: Decision) -> bool:
        """Another team's UAV in the air over this team's pads, or on its way over them in
        the next ``PADS_LOOKAHEAD_S``: the team stays on the ground until it has passed (it
        would climb through it; in the soak a team going home held 110 s over the pads of
        one that had just climbed under it, to its battery's failsafe). Said once; for
        ``TEAM_WAIT_MAX_S`` at most (a team done, holding in the air over them)."""
        pads, ahead = np.array(self.team.start, float), np.linspace(0.0, PADS_LOOKAHEAD_S, 11)[:, None]
        path = lambda o: np.array([o.north_m, o.east_m]) + ahead * np.array([o.vn_m_s, o.ve_m_s])
        near = next((o for o in ob.others if not _on_the_ground(o) and np.linalg.norm(
            path(o)[:, None] - pads[None], axis=-1).min() < self.plan.min_team_separation_m + STEP_ASIDE_MARGIN_M),
            None)
        if near is None:
            self.pads_since = None
            return False
        if self.pads_since is None:
            self.pads_since = ob.t_s
            d.events.append((EventKind.WARNING, self._cid(), f"UAV {near.uav_id} of another team over this "
                                                             "team's pads: on the ground until it has passed"))
        return ob.t_s - self.pads_since < TEAM_WAIT_MAX_S

    def _hold_here(self, ob: Observation, d: Decision, reason: str = "waiting",
                   like: UavState | None = None, room: bool = False) -> None:
        """Hold still where the UAV comes to rest from when the reason to hold began:
        braking at once at its limit; or, ``like`` a team mate not heard, whose autopilot
        flies on at its last velocity then brakes (if its agent is gone) or which stops
        so too (if it is the link: the same rule on its side), moving as it does; with
        ``room``, clear of where it stops."""
        if self.hold_pos is None or self.hold_reason != reason:
            self.hold_reason, self.hold_like = reason, None
            self.hold_pos = self._stopping_point(ob)
            if like is not None:
                vel, lost_s = np.array([like.vn_m_s, like.ve_m_s]), ob.t_s - like.t_s
                start = ob.state[[0, 3]] - self._lost_motion(vel, [lost_s])[0][0]
                rest = start + self._lost_motion(vel, [math.inf])[0][0]
                shift = self._room_from(like, rest) if room else np.zeros(2)
                self.hold_like, self.hold_pos = (like.t_s, start + shift, vel), rest + shift
        if self.hold_like is None:
            d.ref_pos, d.ref_vel = trajectory.hold_reference(self.hold_pos, self.cfg.horizon)
            return
        t0, start, vel = self.hold_like
        moved, d.ref_vel = self._lost_motion(vel, ob.t_s - t0 + self.cfg.period_s * np.arange(1, self.cfg.horizon + 1))
        d.ref_pos = start + moved

    def _lost_motion(self, vel: np.ndarray, t_s) -> tuple[np.ndarray, np.ndarray]:
        return trajectory.coast_and_brake(vel, self.cfg.offboard_loss_s, self.cfg.brake_accel_m_s2, np.asarray(t_s))

    def _stopping_point(self, ob: Observation) -> np.ndarray:
        """Where the UAV comes to rest braking at the vehicle's limit."""
        vel = ob.state[[1, 4]]
        return ob.state[[0, 3]] + vel * np.linalg.norm(vel) / (2 * self.cfg.brake_accel_m_s2)

    def _room_from(self, lost: UavState, rest_ne: np.ndarray) -> np.ndarray:
        """How far to move the team's rest (this UAV's at ``rest_ne``, a leader's
        followers about it) away from where the lost mate comes to rest, so that none is
        within the plan's separation and ``LOST_MATE_ROOM_M`` of it (its autopilot's
        braking and GNSS drift are not ours)."""
        lost_rest = np.array([lost.north_m, lost.east_m]) + self._lost_motion(
            np.array([lost.vn_m_s, lost.ve_m_s]), [math.inf])[0][0]
        rests = [rest_ne]
        if self.role == "leader" and self.formation_row is not None:
            rests += [rest_ne + self.formation_row[3 * j:3 * j + 2] for j, u in enumerate(self.followers)
                      if u != lost.uav_id]
        want = (self.plan.min_leg_separation_m or 2.0) + LOST_MATE_ROOM_M
        closest = min((r - lost_rest for r in rests), key=np.linalg.norm)
        dist = float(np.linalg.norm(closest))
        need = max(want - dist, 0.0)
        return closest / dist * need if dist > 1e-6 else np.array([need, 0.0])

    def _lost_mate(self, ob: Observation) -> UavState | None:
        """The team mate lost or silent: the one heard last the longest ago."""
        heard = [s for s in (ob.follower_states.values() if self.role == "leader" else [ob.leader_state]) if s]
        return min(heard, key=lambda s: s.t_s, default=None)

    # ------------------------------------------------------------ leader
    def _followers(self, ob: Observation) -> list[UavState | None]:
        return [ob.follower_states.get(u) for u in self.followers]

    def _leader(self, ob: Observation, d: Decision) -> None:
        fols = self._followers(ob)
        self._note_follower_age(ob)
        followers_up = all(f is not None and f.phase.flying_mission for f in fols)
        if not followers_up and self.step == self.takeoff_step and \
                ob.t_s - (self.ready_since or ob.t_s) < self.cfg.leader_wait_s:
            self._hold_here(ob, d, "waiting for the followers")
            return
        low = [u for u, f in zip(self.followers, fols)
               if f is not None and (f.battery_low or f.phase == Phase.FAILSAFE)]
        if (ob.battery_low or self.battery_short or low) and self.phase != Phase.CAPTURING:
            why = (f"UAV {low[0]}'s battery low" if low else "its own battery low" if ob.battery_low else
                   self._short_why(ob))
            d.events.append((EventKind.BATTERY_LOW, self._cid(), f"{why}: the team goes home"))
            self._go_home(d, "battery low", self._cid())
            self._lead_home(ob, d)
            return
        target, yaw = self.pose()
        pos = ob.state[[0, 3]]
        if self.cfg.transitions == "smooth":
            self._smooth_reference(ob, d, pos)
        else:
            d.ref_pos, d.ref_vel = trajectory.straight_line(pos, target, self.cfg.transition.speed_m_s,
                                                            self.cfg.period_s, self.cfg.horizon)
            d.yaw_rad = yaw
            d.formation = np.tile(self.formation_rows(self.offsets(self.step), self.follower_yaws(self.step)),
                                  (self.cfg.horizon, 1))
        err = float(np.linalg.norm(pos - target))
        d.pose_error_m = err
        m = self.cfg.mission
        speed = ob.speed_m_s
        mine = self._still_on_pose(err, speed) and abs(
            wrap_rad(ob.yaw_rad - yaw)) < math.radians(m.heading_tol_deg) and self._at_altitude(ob)
        d.gimbal_pitch_deg = self.steps[self.step].poses[self.index].gimbal_pitch_deg
        theirs = all(f is not None and f.step == self.step and f.phase.on_pose and ob.t_s - f.t_s < self._fresh_s()
                     for f in fols)
        if self.phase == Phase.CAPTURING:
            self._capture_when_armed(ob, d, fols)
            return
        self.phase = Phase.HOLDING if err < 2.0 else Phase.TRANSIT
        if mine and theirs:
            self.hold_since = self.hold_since if self.hold_since is not None else ob.t_s
            if ob.t_s - self.hold_since + 1e-9 >= self._hold_s():
                self.phase, self.orders_sent, self.seen_armed = Phase.CAPTURING, 0, set()
                self._order_capture(ob, d, self._capture_lead_s())
        else:
            self.hold_since = None

    def _hold_s(self) -> float:
        """How long the team holds still before a capture: the plan's settle where it passes
        a constellation at rest, the hold (which averages more relative fixes) elsewhere."""
        return self.cfg.pass_settle_s if self._passes(self.step) else self.cfg.mission.capture_hold_s

    def _order_capture(self, ob: Observation, d: Decision, lead_s: float) -> None:
        self.capture_at, self.capture_lead = ob.t_s + lead_s, lead_s
        self.orders_sent, self.order_sent_s = self.orders_sent + 1, ob.t_s
        c = self.steps[self.step]
        d.capture_order = CaptureOrder(mission_id=self.mission_id, step=self.step, constellation=c.id,
                                       capture_t_s=self.capture_at)

    def _capture_when_armed(self, ob: Observation, d: Decision, fols: list[UavState | None]) -> None:
        """Capture at the agreed moment if every follower has shown it holds the order
        (its state CAPTURING this step); else order again further ahead: an order that
        came late is not taken, so no one captures alone. A follower seen armed that
        shows it no more has captured: then capture at once (the acknowledgement was late)."""
        armed = {u for u, f in zip(self.followers, fols)
                 if f is not None and f.step == self.step and f.phase == Phase.CAPTURING}
        self.seen_armed |= armed
        if self.passing and len(self.seen_armed) < len(self.followers) and ob.t_s - self.order_sent_s >= REORDER_S \
                and ob.t_s + 1e-9 < self.capture_at:
            self._order_capture(ob, d, self.capture_at - ob.t_s)        # the same instant, once more
        if ob.t_s + 1e-9 < self.capture_at:
            if len(self.seen_armed) == len(self.followers) and self.camera_at != self.capture_at:
                self._set_camera(d, self.steps[self.step].id, self.capture_at)   # every follower holds it
            return
        if self.passing and len(self.seen_armed) < len(self.followers):
            self._missed_pass(d, "a follower does not hold the order")
            return
        if len(armed) < len(self.followers) and (len(self.seen_armed) < len(self.followers)) \
                and self.orders_sent < MAX_CAPTURE_ORDERS:
            self._order_capture(ob, d, min(2.0 * self.capture_lead, LEAD_MAX_S))
            return
        self._captured(d)

    def _captured(self, d: Decision) -> None:
        c = self.steps[self.step]
        self._camera_fired(d, c.id)
        d.events.append((EventKind.CAPTURE, c.id, f"step {self.step + 1} of {len(self.steps)}"))
        self.capture_done.add(self.step)
        self._advance(d)

    def _note_follower_age(self, ob: Observation) -> None:
        """How old the followers' states are on arrival: their delay plus their period."""
        ages = [ob.t_s - f.t_s for f in self._followers(ob) if f is not None and ob.t_s - f.t_s < LEAD_MAX_S / 2]
        self.follower_ages.note(ob.t_s, max(ages, default=None))

    def _capture_lead_s(self) -> float:
        """Agree the capture moment far enough ahead for the order to reach the
        follower in time over a slow or lossy link (twice the follower state's worst
        recent age: a lost packet's retransmission delays the order as much), and, with
        a timed camera, for the leader to set its own a margin ahead of the instant."""
        margin = COMMIT_MARGIN_PERIODS * self.cfg.period_s if self.cfg.mission.timed_capture else 0.0
        return max(self.cfg.mission.capture_lead_s, 2.0 * self.follower_ages.worst_s() + margin)

    def _set_camera(self, d: Decision, constellation: int, at_s: float) -> None:
        """With a timed camera, its command goes out as soon as this UAV is committed to
        the instant: a step that comes late (the agent descheduled a while) no longer
        moves the image."""
        if self.cfg.mission.timed_capture:
            d.cancel_captures = self.camera_at is not None          # an instant moved: the old one off
            d.capture_sequence, d.capture_at_s, self.camera_at = constellation + 1, at_s, at_s
            self.camera_cid = constellation

    def _camera_fired(self, d: Decision, constellation: int) -> None:
        """The instant is here: the camera fired by itself if it was set, else it is told now."""
        if self.camera_at is None:
            d.capture_sequence = constellation + 1
        self.camera_at = None

    def _camera_abandoned(self) -> bool:
        """The camera is set for an instant this UAV is no longer committed to (a pass
        dropped, an order replaced, a pause, the way home)."""
        if self.camera_at is None:
            return False
        if self.role == "leader":
            return self.phase != Phase.CAPTURING or self.capture_at != self.camera_at
        return self.last_order is None or self.last_order.capture_t_s != self.camera_at

    def _fresh_s(self) -> float:
        """How old the follower's state may be and still count: a lost packet on a
        slow link stalls its stream for a while, which must not restart the hold."""
        return min(LEAD_MAX_S / 2, max(FRESH_S, 2.0 * self.follower_ages.worst_s()))

    def _smooth_reference(self, ob: Observation, d: Decision, pos: np.ndarray) -> None:
        if (self.leg is None or self.leg_step != self.step) and not self._climbed(ob):
            offs0, fyaws0 = self._leg_start(ob, pos)
            self._hold_here(ob, d, "climbing")
            d.formation = np.tile(self.formation_rows(offs0, fyaws0), (self.cfg.horizon, 1))
            return
        leg = self._transition(ob, pos)
        if leg is None:                                # a planned wait, or a follower has not heard of the step yet
            offs0, fyaws0 = self._leg_start(ob, pos)
            self._hold_here(ob, d, self.wait_reason or "announcing the leg")
            d.formation = np.tile(self.formation_rows(offs0, fyaws0), (self.cfg.horizon, 1))
            return
        if leg.end_speed_m_s > 0.0 and not self.passing:
            self._order_pass(ob, d, leg)
        self._fly_leg(ob, d, leg)

    def _leg_again(self, ob: Observation) -> None:
        """After a hold that stopped the team short of the leg's end (a pause, a lost
        mate): the leader plans the rest of it from where the team is, as at a take-off
        (the old leg's clock ran on: it would have jumped to its end)."""
        if self.role == "leader" and self.leg is not None and self.leg_step == self.step and \
                float(np.linalg.norm(ob.state[[0, 3]] - self.pose()[0])) > LEG_AGAIN_M:
            self.leg, self.leg_resumed = None, True

    def _leg_start(self, ob: Observation, pos: np.ndarray) -> tuple[np.ndarray, list[float]]:
        """Every follower's offset and heading a leg starts from: the plan's, or where
        they are (a take-off, a leg planned again)."""
        if self.step == self.takeoff_step or self.leg_resumed:
            offs, yaws = [], []
            for f, planned in zip(self._followers(ob), self.offsets(0)):
                offs.append(np.array([f.north_m, f.east_m]) - pos if f else planned)
                yaws.append(math.radians(f.yaw_deg) if f else ob.yaw_rad)
            return np.array(offs), yaws
        return self.offsets(self.step - 1), self.follower_yaws(self.step - 1)

    def _transition(self, ob: Observation, pos: np.ndarray) -> Transition | None:
        """The planned motion of the formation to the current step's constellation,
        planned once the follower's state shows it has the step (the leader's
        prediction reached it), to start twice the round trip that took later: the
        prediction that shows the start then reaches the follower before the start,
        even as the delay varies, and both UAVs start together. None while waiting."""
        if self.leg is not None and self.leg_step == self.step:
            return self.leg
        if self.next_leg is not None and self.leg_step == self.step - 1 and self.step - 1 in self.capture_done \
                and ob.t_s - self.next_leg.t0_s <= 2 * self.cfg.period_s + 1e-6:   # not after a climb
            self.leg, self.leg_step, self.next_leg = self.next_leg, self.step, None    # flown on from the pass
            return self.leg
        waited = self._waited(ob)
        if waited is None:
            return None
        leg = self.plan.leg_to(self.steps[self.step].id)
        heard = all(f is not None and f.step == self.step and ob.t_s - f.t_s < self._fresh_s()
                    for f in self._followers(ob))
        if not heard and waited < LEG_ACK_TIMEOUT_S:
            return None
        target, yaw = self.pose()
        offs0, fyaws0 = self._leg_start(ob, pos)
        start_s = self.cfg.leg_announce_s if self.leg_resumed else max(self.cfg.leg_announce_s, 2.0 * waited)
        self.leg = Transition.plan(
            ob.t_s + start_s, pos, target, offs0, self.offsets(self.step),
            (ob.yaw_rad, *fyaws0), (yaw, *self.follower_yaws(self.step)), self.cfg.transition.speed_m_s,
            self.cfg.transition.accel_m_s2, self.cfg.transition.yaw_rate_rad_s, leg.baseline_dip,
            (0.0, self._pass_speed(self.step)))
        self.leg_step, self.hold_reason, self.next_leg, self.leg_resumed = self.step, None, None, False
        return self.leg

    def _waited(self, ob: Observation) -> float | None:
        """How long ago the planned wait before this step's leg ended; None while it lasts.
        The plan's wait keeps the teams apart, cut short once the team it is for is past
        its constellation, stretched while that team is late (``TEAM_WAIT_MAX_S`` at most)."""
        if self.step_started_s is None:
            self.step_started_s, self.team_wait_since = ob.t_s, None
        leg = self.plan.leg_to(self.steps[self.step].id)
        waited = ob.t_s - self.step_started_s - leg.wait_s
        progress = self._other_team_progress(ob, leg)
        if waited < 0 and progress is not None and progress > 0:
            self.step_started_s, waited = ob.t_s - leg.wait_s, 0.0
        if waited < 0:
            return None
        if progress is not None and progress <= 0:
            self.team_wait_since = self.team_wait_since if self.team_wait_since is not None else ob.t_s
            if ob.t_s - self.team_wait_since < TEAM_WAIT_MAX_S:
                self.step_started_s = ob.t_s - leg.wait_s
                self.wait_reason = f"waiting for team {leg.wait_for[0]} to pass constellation {leg.wait_for[1]}"
                return None
        self.wait_reason = None
        return waited

    # ------------------------------------------------------------ fly-through
    def _passes(self, step: int) -> bool:
        """Whether this step is captured as the team passes (not holding)."""
        return self.cfg.fly_through and step not in self.hold_steps

    def _at_speed(self, step: int) -> bool:
        """Whether this step's constellation is passed at speed (its order comes a leg ahead)."""
        return self.cfg.fly_through and self._pass_speed(step) > 0

    def _pass_speed(self, step: int) -> float:
        """The team's planned speed through this step's poses (0: it passes at rest)."""
        last = step + 1 >= len(self.steps) or step in self.sortie_ends
        return 0.0 if last or not self._passes(step) else self.plan.leg_to(self.steps[step].id).pass_speed_m_s

    def _leg_after(self, leg: Transition) -> Transition | None:
        """The next step's leg, flown on from the end of ``leg`` (the current step's, a pass
        at speed) at once; None where the team stops there (it is captured by the hold
        rule), goes home after it or the next leg waits for another team (its own rules:
        :meth:`_transition`)."""
        nxt = self.step + 1
        if leg.end_speed_m_s <= 0.0 or nxt >= len(self.steps) or self.step in self.sortie_ends:
            return None
        planned = self.plan.leg_to(self.steps[nxt].id)
        if planned.wait_s > 0 or planned.wait_for is not None:
            return None
        if self.next_leg is None:
            _, yaw = self.pose(self.step)
            target, yaw_to = self.pose(nxt)
            self.next_leg = Transition.plan(
                leg.end_s, leg.end_ne, target, self.offsets(self.step), self.offsets(nxt),
                (yaw, *self.follower_yaws(self.step)), (yaw_to, *self.follower_yaws(nxt)),
                self.cfg.transition.speed_m_s, self.cfg.transition.accel_m_s2, self.cfg.transition.yaw_rate_rad_s,
                self.plan.baseline_dip(self.steps[nxt].id), (leg.end_speed_m_s, self._pass_speed(nxt)))
        return self.next_leg

    def _order_pass(self, ob: Observation, d: Decision, leg: Transition) -> None:
        """Agree the pass's capture instant with the followers as soon as the leg (one that
        ends at speed) is planned: the first control step at or after the leg's end."""
        period = self.cfg.period_s
        self.phase, self.orders_sent, self.seen_armed, self.passing = Phase.CAPTURING, 0, set(), True
        self._order_capture(ob, d, max(math.ceil((leg.end_s - ob.t_s) / period - 1e-6), 1) * period)

    def _drop_pass(self, ob: Observation, d: Decision) -> None:
        """The team stops short of its pass (a team mate lost, a pause, another team in
        the way, the fence): the leader captures the step holding once it goes on; a
        follower forgets a pass order not yet due."""
        if self.passing:
            self._missed_pass(d, "the team stopped short of it")
        o = self.last_order
        if o is not None and ob.t_s + 1e-9 < o.capture_t_s and self._at_speed(o.step):
            self.last_order = None

    def _missed_pass(self, d: Decision, why: str) -> None:
        """No camera fired (a follower did not hold the order at the instant, the team
        was not there): the team comes back to this constellation and captures it holding."""
        self.hold_steps.add(self.step)
        self.leg, self.next_leg, self.passing, self.capture_at = None, None, False, None
        self.step_started_s, self.phase = None, Phase.TRANSIT
        d.events.append((EventKind.WARNING, self.steps[self.step].id, f"pass missed ({why}): captured holding"))

    def _still_on_pose(self, error_m: float, speed_m_s: float) -> bool:
        """The capture rule on this UAV's estimates, inside the tolerances by the margins."""
        m = self.cfg.mission
        return (error_m < m.capture_position_tol_m - m.capture_position_margin_m
                and speed_m_s < m.capture_speed_tol_m_s - m.capture_speed_margin_m_s)

    def _in_time(self, order: CaptureOrder, ob: Observation) -> bool:
        """An order is taken only with time left for the word that it is (this UAV's
        state) to reach the leader before the moment: the leader's worst recent delay
        to here, stalls included."""
        return order.capture_t_s - ob.t_s > self.leader_ages.worst_s() - 1e-9

    def _may_take(self, order: CaptureOrder) -> bool:
        """A pass's order is taken on the way to it; any other only while this follower holds
        its pose (its step before: still, at its altitude, on a fresh fix). One whose fix went
        stale since the leader heard it holding waits for the next order instead: over the
        lossy link a follower took one just after its height target moved, and was captured
        sinking at 0.19 m/s by truth."""
        return self.phase in (Phase.HOLDING, Phase.CAPTURING) or self._at_speed(order.step)

    def _for_this_team(self, order: CaptureOrder) -> bool:
        """An order of this mission for a step of this team (teams share the capture key)."""
        return (order.mission_id == self.mission_id and 0 <= order.step < len(self.steps)
                and self.steps[order.step].id == order.constellation)

    def _advance(self, d: Decision) -> None:
        self.hold_since, self.capture_at, self.passing = None, None, False
        ends_sortie = self.step in self.sortie_ends
        if self.step + 1 >= len(self.steps) or not self.remaining:
            d.events.append((EventKind.MISSION_COMPLETE, -1, f"{len(self.steps)} constellations captured"))
            if ends_sortie:
                self._go_home(d, "the mission is complete", self._cid())
            else:
                self.phase = Phase.LANDING if self.cfg.mission.on_complete == "land" else Phase.DONE
            return
        self.step = next((i for i in range(self.step + 1, len(self.steps)) if i not in self.capture_done),
                         self.step + 1)
        self.step_started_s = None
        if ends_sortie:
            self._go_home(d, f"sortie {self.team.sortie_of(self.steps[self.step - 1].id) + 1} complete",
                          self.steps[self.step - 1].id)
            return
        self.phase = Phase.TRANSIT
        d.events.append((EventKind.LEG_STARTED, self.steps[self.step].id, f"step {self.step + 1}"))

    # ------------------------------------------------------------ follower
    def _follower(self, ob: Observation, d: Decision) -> None:
        pred, lead = ob.leader_prediction, ob.leader_state
        order = ob.capture_order
        self.leader_ages.note(ob.t_s, max(ob.t_s - pred.t0_s, 0.0) if pred is not None else None)
        if order is not None and self._for_this_team(order) and order.step not in self.capture_done \
                and self._in_time(order, ob) and self._may_take(order):
            self.last_order = order
        o = self.last_order
        if o is not None and ob.t_s + 1e-9 < o.capture_t_s and self.camera_at != o.capture_t_s:
            self._set_camera(d, o.constellation, o.capture_t_s)
        if o is not None and ob.t_s + 1e-9 >= o.capture_t_s:
            self._follower_captured(d, o)
        if self._follower_home(ob, d, lead):
            return
        if pred is None:
            self._hold_here(ob, d, "no prediction")
            return
        self.step = max(0, min(pred.step, len(self.steps) - 1))
        offset = self.offset(self.step)
        stale = ob.t_s - pred.t0_s > self.cfg.stale_prediction_s
        self.prediction_steps[stale] += 1
        cols = slice(3 * (self.index - 1), 3 * self.index)        # this follower's columns
        rows = pred.formation[:, cols] if len(pred.formation) == len(pred.states) and \
            pred.formation.shape[1] >= 3 * self.index else None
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
            d.yaw_rad = trajectory.heading_at(pred.t0_s, pred.dt_s, rows[:, 2], ob.t_s)
        else:
            _, d.yaw_rad = self.pose()
        if lead is not None:
            formation_target = np.array([lead.north_m, lead.east_m]) + offset
            d.pose_error_m = float(np.linalg.norm(ob.state[[0, 3]] - formation_target))
        m = self.cfg.mission
        speed = ob.speed_m_s
        bias = self._height_bias(ob)
        d.down_m = -self._altitude_for(ob) + bias
        d.gimbal_pitch_deg = self.steps[self.step].poses[self.index].gimbal_pitch_deg
        on_pose = (self._still_on_pose(d.pose_error_m, speed)
                   and self._at_altitude(ob, -self.capture_altitude_m() + bias)
                   and abs(wrap_rad(ob.yaw_rad - d.yaw_rad)) < math.radians(m.heading_tol_deg))
        on_pose = self._fixed(ob, d, on_pose)
        if lead is not None and lead.phase in (Phase.DONE, Phase.LANDING) and pred.step >= len(self.steps) - 1 \
                and len(self.steps) - 1 in self.capture_done and not self.team.sorties:
            self.phase = Phase.LANDING if m.on_complete == "land" else Phase.DONE
            return
        if self.phase != Phase.RETURNING:
            self.phase = Phase.CAPTURING if self.last_order else (Phase.HOLDING if on_pose else Phase.TRANSIT)


    def _follower_captured(self, d: Decision, o: CaptureOrder) -> None:
        self._camera_fired(d, o.constellation)
        d.events.append((EventKind.CAPTURE, o.constellation, "follower"))
        self.capture_done.add(o.step)
        self.last_order = None

    def _fixed(self, ob: Observation, d: Decision, on_pose: bool) -> bool:
        """A follower on its pose counts as holding it only on a fresh relative fix (its
        GNSS alone would put the pair metres off: a capture 1.9 m off by truth in the
        soak, 0.9 s after a link cut); without one for ``NO_FIX_CAPTURE_S`` at the pose,
        on what it has, said once."""
        if not on_pose or ob.capture_ready:
            self.unfixed_since = None
            return on_pose
        if self.unfixed_since is None:
            self.unfixed_since, self.unfixed_said = ob.t_s, False
        if ob.t_s - self.unfixed_since < NO_FIX_CAPTURE_S:
            return False
        if not self.unfixed_said:
            self.unfixed_said = True
            d.events.append((EventKind.WARNING, self._cid(), f"no relative fix for {NO_FIX_CAPTURE_S:.0f} s "
                                                             "at the pose: holding it on GNSS"))
        return True


def _on_the_ground(s: UavState) -> bool:
    """Whether another UAV is down by its state: before a take-off, between sorties, done
    after landing (a team done in the air holds where it is), aborted, or still on its
    pad in the take-off (a wait before a sortie's first leg is waited there)."""
    return s.phase in (Phase.IDLE, Phase.PLANNED, Phase.LANDED, Phase.ABORTED) or \
        (s.phase in (Phase.DONE, Phase.TAKEOFF) and -s.down_m < GROUNDED_BELOW_M)


HANDLERS: dict[Phase, str] = {                 # each phase's handler (its transitions: mission_phases)
    Phase.PLANNED: "_on_the_ground", Phase.LANDED: "_on_the_ground", Phase.DONE: "_on_the_ground",
    Phase.ABORTED: "_on_the_ground", Phase.IDLE: "_on_the_ground",
    Phase.LANDING: "_landing", Phase.FAILSAFE: "_landing",
    Phase.TAKEOFF: "_takeoff", Phase.PAUSED: "_paused", Phase.RETURNING: "_returning",
    Phase.TRANSIT: "_on_the_mission", Phase.HOLDING: "_on_the_mission", Phase.CAPTURING: "_on_the_mission",
}
