"""The message catalogue: every payload that travels over zenoh.

Units are in field names; the world frame is local NED (design.md). Each class is a
frozen, slotted dataclass encoded by :mod:`protocol.codec`.
"""
from __future__ import annotations

from dataclasses import field
from enum import StrEnum

import numpy as np

from .codec import message


class Role(StrEnum):
    LEADER = "leader"
    FOLLOWER = "follower"


class Command(StrEnum):
    START = "start"
    PAUSE = "pause"
    RESUME = "resume"
    ABORT = "abort"


class Phase(StrEnum):
    """Where an agent is in its mission."""
    IDLE = "idle"                  # no plan
    PLANNED = "planned"            # a plan, not started
    TAKEOFF = "takeoff"
    TRANSIT = "transit"            # flying a leg
    HOLDING = "holding"            # on its pose, waiting out the capture rule
    CAPTURING = "capturing"        # a capture ordered, not yet taken
    PAUSED = "paused"
    DONE = "done"
    ABORTED = "aborted"
    LANDING = "landing"
    FAILSAFE = "failsafe"
    RETURNING = "returning"        # a sortie's end, or a low battery: the team flies home
    LANDED = "landed"              # home between two sorties: the batteries to swap, then start

    @property
    def flying_mission(self) -> bool:
        """In the air and working through the plan."""
        return self in (Phase.TRANSIT, Phase.HOLDING, Phase.CAPTURING, Phase.RETURNING)

    @property
    def on_pose(self) -> bool:
        return self in (Phase.HOLDING, Phase.CAPTURING)

    @property
    def holds_still(self) -> bool:
        """Holding a place in the air: on its pose, or paused by the operator."""
        return self.on_pose or self == Phase.PAUSED


class EventKind(StrEnum):
    PLAN_ACCEPTED = "plan_accepted"
    STARTED = "started"
    PAUSED = "paused"
    RESUMED = "resumed"
    ABORTED = "aborted"
    CAPTURE = "capture"
    LEG_STARTED = "leg_started"
    MISSION_COMPLETE = "mission_complete"
    PEER_LOST = "peer_lost"
    PEER_BACK = "peer_back"
    WARNING = "warning"
    GEOFENCE_HOLD = "geofence_hold"            # a reference beyond the plan's fence: holding instead
    SEPARATION_HOLD = "separation_hold"        # a UAV of another team too close: holding instead
    SORTIE_COMPLETE = "sortie_complete"        # the team is home and landed: swap the batteries, start
    BATTERY_LOW = "battery_low"                # a team member's battery warning: the team goes home


class Localization(StrEnum):
    """Where a follower's position comes from."""
    GNSS = "gnss"
    RELATIVE = "relative"
    RELATIVE_DEGRADED = "relative_degraded"


ROLES = tuple(Role)
COMMANDS = tuple(Command)
PHASES = tuple(Phase)
EVENT_KINDS = tuple(EventKind)
LOCALIZATION = tuple(Localization)     # localization.csv's ``state`` is the index in this tuple

_ID = {"min": 1, "max": 255}


@message("uav_state")
class UavState:
    """A UAV's own estimate of its state, published every control step; the horizontal
    velocity is the autopilot's measured one (what a follower's relative filter moves
    with), the position the agent's estimate."""
    uav_id: int = field(metadata=_ID)
    t_s: float
    north_m: float
    east_m: float
    down_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    yaw_deg: float
    step: int = field(metadata={"min": -1})
    phase: Phase
    pose_error_m: float = field(metadata={"min": 0.0})
    localization: Localization
    battery_pct: float = field(default=-1.0, metadata={"min": -1.0, "max": 100.0})   # -1: not known
    battery_low: bool = False               # the autopilot's battery warning (low or worse)
    offboard: bool = True                   # its autopilot flies the agent's setpoints (False: a failsafe's hold)


@message("prediction")
class PredictedTrajectory:
    """The leader's predicted trajectory: row k is the state at ``t0_s + k * dt_s``.

    Columns of ``states``: north_m, east_m, vn_m_s, ve_m_s, an_m_s2, ae_m_s2. Row k of
    ``formation`` is what the leader wants of its followers at the same time: for
    each follower in the team's order, three columns: the offset north_m, east_m
    (follower minus leader) and the follower's yaw_deg.
    """
    uav_id: int = field(metadata=_ID)
    t0_s: float
    dt_s: float = field(metadata={"min": 1e-4, "max": 10.0})
    step: int = field(metadata={"min": -1})
    down_m: float
    yaw_deg: float
    states: np.ndarray = field(metadata={"shape": (None, 6)})
    formation: np.ndarray = field(metadata={"shape": (None, None), "columns_multiple_of": 3})


@message("mission_plan")
class MissionPlan:
    """A mission plan for one fleet; ``plan_json`` is the design's plan file."""
    mission_id: str = field(metadata={"max_len": 128})
    fleet: str = field(metadata={"max_len": 128})
    plan_json: str
    captured: np.ndarray = field(default_factory=lambda: np.zeros(0), metadata={"shape": (None,)})
    # the constellations the ground station's record holds for this mission id: they are not flown again


@message("plan_ack")
class PlanAck:
    uav_id: int = field(metadata=_ID)
    mission_id: str = field(metadata={"max_len": 128})
    accepted: bool
    reason: str
    role: Role
    software_version: str = field(metadata={"max_len": 64})


@message("mission_command")
class MissionCommand:
    mission_id: str = field(metadata={"max_len": 128})
    command: Command


@message("command_ack")
class CommandAck:
    uav_id: int = field(metadata=_ID)
    command: Command
    accepted: bool
    reason: str


@message("capture_order")
class CaptureOrder:
    """The leader's order to capture constellation ``constellation`` at ``capture_t_s``."""
    mission_id: str = field(metadata={"max_len": 128})
    step: int = field(metadata={"min": 0})
    constellation: int = field(metadata={"min": 0})
    capture_t_s: float


@message("mission_event")
class MissionEvent:
    mission_id: str = field(metadata={"max_len": 128})
    kind: EventKind
    t_s: float
    uav_id: int = field(metadata=_ID)
    step: int = field(metadata={"min": -1})
    constellation: int = field(metadata={"min": -1})
    detail: str


@message("agent_status")
class AgentStatus:
    """A slower (about 2 Hz) summary of an agent for the ground station."""
    uav_id: int = field(metadata=_ID)
    role: Role
    mission_id: str = field(metadata={"max_len": 128})
    t_s: float
    phase: Phase
    autopilot_mode: str = field(metadata={"max_len": 32})
    step: int = field(metadata={"min": -1})
    steps_total: int = field(metadata={"min": 0})
    north_m: float
    east_m: float
    down_m: float
    speed_m_s: float = field(metadata={"min": 0.0})
    formation_error_m: float = field(metadata={"min": 0.0})
    link_ok: bool
    peer_ok: bool
    localization: Localization
    dropped_messages: int = field(metadata={"min": 0})
    battery_pct: float = field(default=-1.0, metadata={"min": -1.0, "max": 100.0})
    sortie: int = field(default=0, metadata={"min": 0})          # the team's sortie under way (0 the first)


@message("battery_swap_ack")
class BatterySwapAck:
    """The simulator's answer to an operator's battery swap (only on the ground, disarmed)."""
    uav_id: int = field(metadata=_ID)
    accepted: bool
    reason: str


@message("uwb_range")
class UwbRange:
    t_s: float
    uav_a: int = field(metadata=_ID)
    uav_b: int = field(metadata=_ID)
    range_m: float = field(metadata={"min": 0.0})


@message("downward_frame")
class DownwardFrame:
    """A grey-scale downward-camera image, row-major uint8 in ``image``."""
    uav_id: int = field(metadata=_ID)
    t_s: float
    width_px: int = field(metadata={"min": 1, "max": 4096})
    height_px: int = field(metadata={"min": 1, "max": 4096})
    hfov_deg: float = field(metadata={"min": 1.0, "max": 170.0})
    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    image: bytes = field(metadata={"max_len": 4096 * 4096})


@message("feature_set")
class FeatureSet:
    """Keypoints (pixel x, y per row) and binary descriptors of one downward frame.

    The attitude is the UAV's own estimate at the frame's time.
    """
    uav_id: int = field(metadata=_ID)
    t_s: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    keypoints_px: np.ndarray = field(metadata={"shape": (None, 2)})
    descriptor_bytes: int = field(metadata={"min": 1, "max": 256})
    descriptors: bytes = field(metadata={"max_len": 8 * 1024 * 1024})


@message("relative_fix")
class RelativeFixReport:
    """One relative-localization fix of a follower, from its and its leader's downward
    frames of time ``t_s`` and the UAVs' UWB range: follower minus leader, world frame.
    A rejected fix has ``valid`` False and says why in ``reason``."""
    uav_id: int = field(metadata=_ID)
    leader_id: int = field(metadata=_ID)
    t_s: float
    rel_north_m: float
    rel_east_m: float
    rel_down_m: float
    matches: int = field(metadata={"min": 0})
    inliers: int = field(metadata={"min": 0})
    valid: bool
    reason: str = ""
    yaw_correction_deg: float = 0.0


CATALOGUE = (UavState, PredictedTrajectory, MissionPlan, PlanAck, MissionCommand, CommandAck,
             CaptureOrder, MissionEvent, AgentStatus, BatterySwapAck, UwbRange, DownwardFrame, FeatureSet,
             RelativeFixReport)
