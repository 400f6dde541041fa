"""The plan file (design.md, fixed): typed, validated, with every default stated once.

One parser (:func:`parse_plan`) reads versions 1 and 2 and one writer
(:meth:`Plan.to_doc`) writes them back; the rest of the code reads typed fields.
Version 1 is one team of two UAVs; version 2 adds k views, several teams and the
geodetic origin. A plan round-trips: ``parse_plan(plan.to_doc()) == plan``.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .document import Reader
from .downward_camera import DownwardCamera
from .errors import PlanError
from .scene import (Battery, Camera, Capture, Cuboid, ErrorBudget, Footprint, Origin, Wind, battery, capture,
                    error_budget, wind)

VERSIONS = (1, 2)
DEFAULT_UAVS = (1, 2)
DEFAULT_VIEWS = 2
TRANSITION_MODES = ("paper", "smooth")
DEFAULT_TRANSITIONS = "smooth"
DEFAULT_MIN_TEAM_SEPARATION_M = 10.0
MAX_BASELINE_DIP = 0.9

_read = Reader(PlanError)


@dataclass(frozen=True)
class TransitionLimits:
    """How the formation flies a smooth leg: the planner's leg times and the agents'
    transitions both use these."""
    speed_m_s: float = 4.5
    accel_m_s2: float = 1.2          # below the vehicle's 1.5 m/s^2, a margin for tracking
    yaw_rate_deg_s: float = 30.0

    @property
    def yaw_rate_rad_s(self) -> float:
        return math.radians(self.yaw_rate_deg_s)


@dataclass(frozen=True)
class Pose:
    north_m: float
    east_m: float
    yaw_deg: float
    altitude_m: float | None = None        # above the origin's ground; None: the plan's flight altitude
    gimbal_pitch_deg: float = 0.0          # the capture camera's pitch: 0 level, negative down
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None

    @property
    def ne(self) -> np.ndarray:
        return np.array([self.north_m, self.east_m])


@dataclass(frozen=True)
class Segment:
    """A straight visible piece of wall; its normal points away from the building."""
    id: int
    start: tuple[float, float]
    end: tuple[float, float]
    cuboid: int
    face: int
    bottom_m: float = 0.0              # the wall row this segment is: its height range above the ground
    top_m: float | None = None         # None: the whole wall (the 2D plan)

    @property
    def length_m(self) -> float:
        return math.dist(self.start, self.end)

    @property
    def direction(self) -> np.ndarray:
        d = np.subtract(self.end, self.start)
        return d / np.linalg.norm(d)

    @property
    def normal(self) -> np.ndarray:
        """Outward unit normal: footprints run counter-clockwise in (north, east)."""
        dx, dy = self.direction
        return np.array([dy, -dx])


@dataclass(frozen=True)
class Constellation:
    id: int
    segment: int
    poses: tuple[Pose, ...]        # leader first
    baseline_m: float
    distance_m: float
    cost_depth: float
    cost_match: float
    cost_total: float


@dataclass(frozen=True)
class Limits:
    d_max_m: float
    l_max_m: float
    b_max_m: float
    d_min_m: float
    b_min_m: float


DESCENT_RADIUS_M = 3.0     # a UAV this close to its pose flies the capture altitude, else its leg's cruise,
DESCENT_RUN = 2.0          # and this many metres farther out per metre it has to descend (unless the plan's leg
                           # says less: roofs near the pose)


@dataclass(frozen=True)
class Leg:
    """The planner's check of a smooth leg to constellation ``to``."""
    to: int
    duration_s: float
    min_overlap: float
    min_separation_m: float
    baseline_dip: float = 0.0      # the intermediate formation's shortening (0: the direct blend)
    wait_s: float = 0.0            # the team waits this long before the leg (keeps teams apart)
    cruise_altitude_m: float | None = None   # flown between the two constellations (clears the roofs)
    descent_radius_m: float | None = None    # the descent to the capture altitude begins this close to the pose
    home_altitude_m: float | None = None     # the way home from anywhere on the leg: clears the roofs
    wait_for: tuple[int, int] | None = None  # the wait is for (this team, to have finished this constellation)
    pass_speed_m_s: float = 0.0              # fly-through: the team's speed through the poses that end it


@dataclass(frozen=True)
class Team:
    id: int
    uavs: tuple[int, ...]          # uavs[j] flies poses[j]; uavs[0] leads
    start: tuple[tuple[float, float], ...]
    order: tuple[int, ...]
    cost_s: float | None = None
    sorties: tuple[tuple[int, ...], ...] = ()      # the order cut into flights on one battery each
    sortie_times_s: tuple[float, ...] = ()         # each sortie's planned time, take-off to landing
    sortie_energy_pct: tuple[float, ...] = ()      # each sortie's planned energy, as a share of a full pack

    def sortie_of(self, cid: int) -> int:
        """The index of the sortie that flies constellation ``cid`` (0 without sorties)."""
        return next((i for i, s in enumerate(self.sorties) if cid in s), 0)

    @property
    def sortie_ends(self) -> frozenset[int]:
        """The constellations after which the team flies home and lands."""
        return frozenset(s[-1] for s in self.sorties if s)


@dataclass(frozen=True)
class PlannerInfo:
    tour: str = ""
    optimal: bool = False
    objective: str = ""
    objective_value: float | None = None
    lower_bound: float | None = None
    time_s: float | None = None


@dataclass(frozen=True)
class Plan:
    scene: str
    flight_altitude_m: float
    constellations: tuple[Constellation, ...]
    teams: tuple[Team, ...]
    segments: tuple[Segment, ...] = ()
    views: int = DEFAULT_VIEWS
    camera: Camera | None = None
    min_resolution_px_per_m: float | None = None
    limits: Limits | None = None
    transitions: str = DEFAULT_TRANSITIONS
    transition: TransitionLimits = field(default_factory=TransitionLimits)
    legs: tuple[Leg, ...] = ()
    cuboids: tuple[Cuboid, ...] = ()
    polygons: tuple[Footprint, ...] = ()           # footprints of any shape (map data)
    downward_camera: DownwardCamera = field(default_factory=DownwardCamera)
    leader_path_m: float | None = None
    cost_m: float | None = None
    planner: PlannerInfo = field(default_factory=PlannerInfo)
    origin: Origin | None = None
    makespan_s: float | None = None
    min_team_separation_m: float = DEFAULT_MIN_TEAM_SEPARATION_M
    fence_m: float | None = None        # no UAV may be farther than this from its home (horizontally)
    battery: Battery | None = None      # the scene's: its teams fly sorties
    wind: Wind | None = None            # the scene's: planned for
    error_budget: ErrorBudget = field(default_factory=ErrorBudget)   # the scene's: what the depths are expected off by
    capture: Capture = field(default_factory=Capture)                 # the scene's: hold or fly through

    # ------------------------------------------------------------ the whole fleet
    @property
    def version(self) -> int:
        return 1 if self.views == 2 and len(self.teams) == 1 and self.origin is None and self.battery is None else 2

    @property
    def uavs(self) -> tuple[int, ...]:
        return tuple(u for t in self.teams for u in t.uavs)

    @property
    def start(self) -> tuple[tuple[float, float], ...]:
        return tuple(p for t in self.teams for p in t.start)

    @property
    def min_leg_separation_m(self) -> float | None:
        """The closest any two UAVs of a team come on the planned legs (None: no legs planned)."""
        return min((leg.min_separation_m for leg in self.legs), default=None)

    @property
    def order(self) -> tuple[int, ...]:
        """The first team's visiting order (the whole order of a version-1 plan)."""
        return self.teams[0].order

    def team_of(self, uav_id: int) -> tuple[Team, int]:
        """The team that ``uav_id`` flies in and its place in it (0: the leader)."""
        for t in self.teams:
            if uav_id in t.uavs:
                return t, t.uavs.index(uav_id)
        raise PlanError(f"uavs: the plan has no UAV {uav_id} (it has {list(self.uavs)})")

    def team_index_of(self, cid: int) -> int:
        """The index in ``teams`` of the team that flies constellation ``cid``."""
        return self._team_of_constellation[cid]

    @cached_property
    def _team_of_constellation(self) -> dict[int, int]:
        return {c: i for i, t in enumerate(self.teams) for c in t.order}

    # ------------------------------------------------------------ constellations
    @cached_property
    def by_id(self) -> dict[int, Constellation]:
        return {c.id: c for c in self.constellations}

    def constellation(self, cid: int) -> Constellation:
        return self.by_id[cid]

    def steps(self, team: int = 0) -> list[Constellation]:
        """A team's constellations in visiting order."""
        return [self.by_id[i] for i in self.teams[team].order]

    def offset(self, cid: int, member: int = 1) -> np.ndarray:
        """The formation offset of constellation ``cid``: member minus leader (north, east)."""
        poses = self.by_id[cid].poses
        return poses[member].ne - poses[0].ne

    def altitude_m(self, pose: Pose) -> float:
        return self.flight_altitude_m if pose.altitude_m is None else pose.altitude_m

    def farthest_from_start(self, uav_id: int, home_ne: np.ndarray | None = None) -> tuple[float, int]:
        """(distance, constellation) of the UAV's pose farthest from ``home_ne`` (default:
        its start in the plan)."""
        team, member = self.team_of(uav_id)
        home = np.asarray(team.start[member] if home_ne is None else home_ne, float)
        return max(((float(np.linalg.norm(self.constellation(c).poses[member].ne - home)), c) for c in team.order),
                   default=(0.0, -1))

    def leg_to(self, cid: int) -> Leg:
        """The planner's leg to constellation ``cid`` (a direct one without a wait if it has none)."""
        return self._legs.get(cid) or Leg(cid, 0.0, 0.0, 0.0)

    def cruise_altitude_m(self, cid: int) -> float:
        """The altitude the team flies its leg to constellation ``cid`` at."""
        leg = self.leg_to(cid)
        return self.flight_altitude_m if leg.cruise_altitude_m is None else leg.cruise_altitude_m

    def home_altitude_m(self, cid: int) -> float:
        """The altitude of the way home from the leg to constellation ``cid`` or from it."""
        leg = self.leg_to(cid)
        return self.flight_altitude_m if leg.home_altitude_m is None else leg.home_altitude_m

    def baseline_dip(self, cid: int) -> float:
        """The intermediate formation of the leg to constellation ``cid`` (0: the direct blend)."""
        return self.leg_to(cid).baseline_dip

    @cached_property
    def _legs(self) -> dict[int, Leg]:
        return {leg.to: leg for leg in self.legs}

    # ------------------------------------------------------------ the document
    def to_doc(self) -> dict:
        return _plan_doc(self)

    def to_json(self) -> str:
        return json.dumps(self.to_doc(), indent=1)


# ---------------------------------------------------------------- reading
def load_plan(path: str | Path) -> Plan:
    return parse_plan_text(_read.read_text(path), str(path))


def parse_plan_text(text: str, where: str = "plan") -> Plan:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(f"{where}: not valid JSON ({exc})") from None
    return _read.within(where, parse_plan, doc)


def parse_plan(doc: Any) -> Plan:
    """Validate a plan document; raise PlanError naming the first bad field."""
    d = _read.obj(doc, "plan")
    version = d.get("version")
    if version not in VERSIONS or isinstance(version, bool):
        _read.fail("version", f"expected one of {list(VERSIONS)}, got {version!r}")
    for key in ("scene", "flight_altitude_m", "constellations"):
        if key not in d:
            _read.fail(key, "missing key")
    views = _read.integer(d.get("views", DEFAULT_VIEWS), "views", 2, 4) if version == 2 else DEFAULT_VIEWS
    consts = tuple(_constellation(c, f"constellations[{i}]", views)
                   for i, c in enumerate(_read.list(d["constellations"], "constellations")))
    ids = [c.id for c in consts]
    if len(set(ids)) != len(ids):
        _read.fail("constellations", "duplicate ids")
    teams = _teams_v2(d, views) if version == 2 and "teams" in d else (_team_v1(d, views),)
    _check_orders(teams, set(ids))
    transitions = _read.choice(d.get("transitions", DEFAULT_TRANSITIONS), "transitions", TRANSITION_MODES)
    return Plan(
        scene=_read.string(d["scene"], "scene"),
        flight_altitude_m=_read.number(d["flight_altitude_m"], "flight_altitude_m", positive=True),
        constellations=consts, teams=teams,
        segments=tuple(_segment(s, f"segments[{i}]") for i, s in enumerate(_read.list(d.get("segments", []),
                                                                                       "segments"))),
        views=views,
        camera=_camera(d["camera"]) if "camera" in d else None,
        min_resolution_px_per_m=(_read.number(d["min_resolution_px_per_m"], "min_resolution_px_per_m",
                                              positive=True) if "min_resolution_px_per_m" in d else None),
        limits=_limits(d["limits"]) if "limits" in d else None,
        transitions=transitions,
        transition=_transition(d.get("transition", {})),
        legs=tuple(_leg(leg, f"legs[{i}]") for i, leg in enumerate(_read.list(d.get("legs", []), "legs"))),
        cuboids=tuple(_cuboid(c, f"cuboids[{i}]") for i, c in enumerate(_read.list(d.get("cuboids", []),
                                                                                     "cuboids"))),
        polygons=tuple(_polygon(p, f"polygons[{i}]") for i, p in enumerate(_read.list(d.get("polygons", []),
                                                                                        "polygons"))),
        downward_camera=_downward_camera(d.get("downward_camera", {})),
        leader_path_m=_optional_number(d, "leader_path_m"),
        cost_m=_optional_number(d, "cost_m"),
        planner=_planner(d.get("planner", {})),
        origin=_origin(d["origin"]) if "origin" in d else None,
        makespan_s=_optional_number(d, "makespan_s"),
        min_team_separation_m=_read.number(d.get("min_team_separation_m", DEFAULT_MIN_TEAM_SEPARATION_M),
                                           "min_team_separation_m", lo=0.0),
        fence_m=_fence(d["fence"]) if "fence" in d else None,
        battery=battery(d["battery"], _read) if "battery" in d else None,
        wind=wind(d["wind"], _read) if "wind" in d else None,
        error_budget=error_budget(d.get("error_budget", {}), _read, strict=False),
        capture=capture(d.get("capture", {}), _read))


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _uav_ids(value: Any, key: str, count: int | None = None) -> tuple[int, ...]:
    ids = _read.list(value, key)
    if not all(_is_int(u) and 1 <= u <= 255 for u in ids) or len(set(ids)) != len(ids) \
            or (count is not None and len(ids) != count):
        want = f"{count} different" if count is not None else "different"
        _read.fail(key, f"expected {want} MAVLink ids 1..255 (leader first), got {value!r}")
    return tuple(ids)


def _starts(value: Any, key: str, count: int) -> tuple[tuple[float, float], ...]:
    pts = tuple(_read.pair(p, f"{key}[{i}]") for i, p in enumerate(_read.list(value, key)))
    if len(pts) < count:
        _read.fail(key, f"needs the start of each of its {count} UAVs (leader first), got {len(pts)}")
    return pts[:count]


def _order(value: Any, key: str) -> tuple[int, ...]:
    order = _read.list(value, key)
    if not all(_is_int(i) for i in order):
        _read.fail(key, "expected constellation ids")
    return tuple(order)


def _team_v1(d: dict, views: int) -> Team:
    """The one team of a plan without ``teams``: ``uavs``, ``start`` and ``order`` at the top."""
    for key in ("start", "order"):
        if key not in d:
            _read.fail(key, "missing key")
    default = list(DEFAULT_UAVS) if views == 2 else list(range(1, views + 1))
    return Team(0, _uav_ids(d.get("uavs", default), "uavs", views), _starts(d["start"], "start", views),
                _order(d["order"], "order"))


def _teams_v2(d: dict, views: int) -> tuple[Team, ...]:
    teams = []
    for i, t in enumerate(_read.list(d["teams"], "teams", 1)):
        key = f"teams[{i}]"
        t = _read.mapping(t, key, {"id", "uavs", "start", "order", "cost_s", "sorties", "sortie_times_s",
                                   "sortie_energy_pct"}, {"uavs", "start", "order"})
        order = _order(t["order"], f"{key}.order")
        sorties = _sorties(t.get("sorties", []), f"{key}.sorties", order)
        times = tuple(_read.number(v, f"{key}.sortie_times_s[{j}]", lo=0.0)
                      for j, v in enumerate(_read.list(t.get("sortie_times_s", []), f"{key}.sortie_times_s")))
        energy = tuple(_read.number(v, f"{key}.sortie_energy_pct[{j}]", lo=0.0) for j, v in
                       enumerate(_read.list(t.get("sortie_energy_pct", []), f"{key}.sortie_energy_pct")))
        for name, values in (("sortie_times_s", times), ("sortie_energy_pct", energy)):
            if values and len(values) != len(sorties):
                _read.fail(f"{key}.{name}", f"{len(values)} values for {len(sorties)} sorties")
        teams.append(Team(_read.integer(t.get("id", i), f"{key}.id", 0), _uav_ids(t["uavs"], f"{key}.uavs", views),
                          _starts(t["start"], f"{key}.start", views), order,
                          _read.number(t["cost_s"], f"{key}.cost_s", lo=0.0) if "cost_s" in t else None,
                          sorties, times, energy))
    every = [u for t in teams for u in t.uavs]
    if len(set(every)) != len(every):
        _read.fail("teams", "a UAV is in more than one team")
    if "uavs" in d and sorted(_uav_ids(d["uavs"], "uavs")) != sorted(every):
        _read.fail("uavs", f"{d['uavs']!r} are not the teams' UAVs {every}")
    return tuple(teams)


def _sorties(value: Any, key: str, order: tuple[int, ...]) -> tuple[tuple[int, ...], ...]:
    """A team's sorties: lists of constellation ids that, in turn, make its order."""
    sorties = tuple(_order(s, f"{key}[{j}]") for j, s in enumerate(_read.list(value, key)))
    if sorties and (any(not s for s in sorties) or tuple(c for s in sorties for c in s) != order):
        _read.fail(key, "the sorties must be non-empty and together make the team's order, in order")
    return sorties


def _check_orders(teams: tuple[Team, ...], ids: set[int]) -> None:
    visited = [c for t in teams for c in t.order]
    key = "order" if len(teams) == 1 else "teams[].order"
    if sorted(visited) != sorted(ids):
        _read.fail(key, "every constellation id must be in exactly one order, once")


def _pose(p: Any, key: str) -> Pose:
    p = _read.obj(p, key)
    opt = {k: _read.number(p[k], f"{key}.{k}") for k in ("altitude_m", "lat_deg", "lon_deg", "alt_amsl_m")
           if k in p}
    if "altitude_m" in opt and opt["altitude_m"] <= 0:
        _read.fail(f"{key}.altitude_m", "must be positive")
    if "lat_deg" in opt and abs(opt["lat_deg"]) > 90:
        _read.fail(f"{key}.lat_deg", f"{opt['lat_deg']} is not a latitude")
    return Pose(_read.number(p.get("x"), f"{key}.x"), _read.number(p.get("y"), f"{key}.y"),
                _read.number(p.get("yaw_deg"), f"{key}.yaw_deg"),
                gimbal_pitch_deg=_read.number(p.get("gimbal_pitch_deg", 0.0), f"{key}.gimbal_pitch_deg", -90.0, 30.0),
                **opt)


def _constellation(c: Any, key: str, views: int) -> Constellation:
    c = _read.obj(c, key)
    poses = _read.list(c.get("poses"), f"{key}.poses")
    if len(poses) != views:
        _read.fail(f"{key}.poses", f"expected {views} poses (leader first), got {len(poses)}")
    ps = tuple(_pose(p, f"{key}.poses[{j}]") for j, p in enumerate(poses))
    cost = c.get("cost", {}) if isinstance(c.get("cost", {}), dict) else {}
    base = math.dist((ps[0].north_m, ps[0].east_m), (ps[1].north_m, ps[1].east_m))
    return Constellation(_read.integer(c.get("id"), f"{key}.id", 0),
                         _read.integer(c.get("segment", -1), f"{key}.segment", -1), ps,
                         _read.number(c.get("baseline_m", base), f"{key}.baseline_m"),
                         _read.number(c.get("distance_m", 0.0), f"{key}.distance_m"),
                         *(_read.number(cost.get(k, 0.0), f"{key}.cost.{k}") for k in ("depth", "match", "total")))


def _segment(s: Any, key: str) -> Segment:
    s = _read.obj(s, key)
    seg = Segment(_read.integer(s.get("id"), f"{key}.id"), _read.pair(s.get("start"), f"{key}.start"),
                   _read.pair(s.get("end"), f"{key}.end"), _read.integer(s.get("cuboid", -1), f"{key}.cuboid"),
                   _read.integer(s.get("face", -1), f"{key}.face"),
                   _read.number(s.get("bottom_m", 0.0), f"{key}.bottom_m", lo=0.0),
                   _optional_number(s, "top_m", f"{key}."))
    if seg.top_m is not None and seg.top_m <= seg.bottom_m:
        _read.fail(f"{key}.top_m", f"{seg.top_m} must be above bottom_m ({seg.bottom_m})")
    return seg


def _camera(v: Any) -> Camera:
    c = _read.obj(v, "camera")
    return Camera(_read.number(c.get("focal_length_mm"), "camera.focal_length_mm", positive=True),
                  _read.number(c.get("aperture_deg"), "camera.aperture_deg", positive=True, hi=179.0),
                  _read.integer(c.get("resolution_px"), "camera.resolution_px", 1),
                  _read.integer(c["height_px"], "camera.height_px", 1) if c.get("height_px") is not None else None)


def _limits(v: Any) -> Limits:
    lim = _read.obj(v, "limits")
    get = lambda k, default=None: _read.number(lim.get(k, default), f"limits.{k}", lo=0.0)
    return Limits(get("d_max_m"), get("l_max_m"), get("b_max_m"), get("d_min_m", 0.0), get("b_min_m", 0.0))


def _transition(v: Any) -> TransitionLimits:
    t = _read.obj(v, "transition")
    d = TransitionLimits()
    return TransitionLimits(
        _read.number(t.get("speed_m_s", d.speed_m_s), "transition.speed_m_s", positive=True, hi=30.0),
        _read.number(t.get("accel_m_s2", d.accel_m_s2), "transition.accel_m_s2", positive=True, hi=10.0),
        _read.number(t.get("yaw_rate_deg_s", d.yaw_rate_deg_s), "transition.yaw_rate_deg_s", positive=True,
                     hi=360.0))


def _leg(v: Any, key: str) -> Leg:
    leg = _read.obj(v, key)
    return Leg(_read.integer(leg.get("to", -1), f"{key}.to"),
               _read.number(leg.get("duration_s", 0.0), f"{key}.duration_s", lo=0.0),
               _read.number(leg.get("min_overlap", 0.0), f"{key}.min_overlap", lo=0.0, hi=1.0),
               _read.number(leg.get("min_separation_m", 0.0), f"{key}.min_separation_m", lo=0.0),
               _read.number(leg.get("baseline_dip", 0.0), f"{key}.baseline_dip", lo=0.0, hi=MAX_BASELINE_DIP),
               _read.number(leg.get("wait_s", 0.0), f"{key}.wait_s", lo=0.0, hi=3600.0),
               _optional_number(leg, "cruise_altitude_m", f"{key}."),
               _optional_number(leg, "descent_radius_m", f"{key}."),
               _optional_number(leg, "home_altitude_m", f"{key}."),
               _wait_for(leg.get("wait_for"), f"{key}.wait_for"),
               _read.number(leg.get("pass_speed_m_s", 0.0), f"{key}.pass_speed_m_s", lo=0.0, hi=15.0))


def _wait_for(v: Any, key: str) -> tuple[int, int] | None:
    if v is None:
        return None
    w = _read.mapping(v, key, {"team", "constellation"}, {"team", "constellation"})
    return _read.integer(w["team"], f"{key}.team", 0), _read.integer(w["constellation"], f"{key}.constellation", 0)


def _cuboid(v: Any, key: str) -> Cuboid:
    c = _read.obj(v, key)
    return Cuboid(_read.pair(c.get("center"), f"{key}.center"), _read.pair(c.get("size"), f"{key}.size", True),
                  _read.number(c.get("yaw_deg", 0.0), f"{key}.yaw_deg"),
                  _read.number(c.get("height_m", 1.0), f"{key}.height_m", positive=True))


def _polygon(v: Any, key: str) -> Footprint:
    p = _read.obj(v, key)
    pts = tuple(_read.pair(q, f"{key}.points[{i}]") for i, q in enumerate(_read.list(p.get("points"), f"{key}.points", 3)))
    return Footprint(pts, _read.number(p.get("height_m", 1.0), f"{key}.height_m", positive=True))


def _downward_camera(v: Any) -> DownwardCamera:
    c = _read.obj(v, "downward_camera")
    d = DownwardCamera()
    return DownwardCamera(_read.integer(c.get("width_px", d.width_px), "downward_camera.width_px", 1, 4096),
                          _read.integer(c.get("height_px", d.height_px), "downward_camera.height_px", 1, 4096),
                          _read.number(c.get("hfov_deg", d.hfov_deg), "downward_camera.hfov_deg", 1.0, 170.0))


def _planner(v: Any) -> PlannerInfo:
    p = _read.obj(v, "planner")
    num = lambda k: _optional_number(p, k, "planner.")
    return PlannerInfo(str(p.get("tour", "")), bool(p.get("optimal", False)), str(p.get("objective", "")),
                       num("objective_value"), num("lower_bound"), num("time_s"))


def _origin(v: Any) -> Origin:
    o = _read.obj(v, "origin")
    return Origin(_read.number(o.get("lat_deg"), "origin.lat_deg", -90.0, 90.0),
                  _read.number(o.get("lon_deg"), "origin.lon_deg", -180.0, 180.0),
                  _read.number(o.get("alt_amsl_m", 0.0), "origin.alt_amsl_m", -500.0, 9000.0))


def _fence(v: Any) -> float:
    f = _read.obj(v, "fence")
    return _read.number(f.get("max_distance_from_home_m"), "fence.max_distance_from_home_m", positive=True)


def _optional_number(d: dict, key: str, prefix: str = "") -> float | None:
    return _read.number(d[key], prefix + key) if d.get(key) is not None else None


# ---------------------------------------------------------------- writing
def _pose_doc(p: Pose) -> dict:
    doc = {"x": round(p.north_m, 4), "y": round(p.east_m, 4), "yaw_deg": round(p.yaw_deg, 4)}
    if p.altitude_m is not None:
        doc["altitude_m"] = round(p.altitude_m, 4)
    if p.gimbal_pitch_deg:
        doc["gimbal_pitch_deg"] = round(p.gimbal_pitch_deg, 4)
    for k in ("lat_deg", "lon_deg"):
        if getattr(p, k) is not None:
            doc[k] = round(getattr(p, k), 9)
    if p.alt_amsl_m is not None:
        doc["alt_amsl_m"] = round(p.alt_amsl_m, 3)
    return doc


def _constellation_doc(c: Constellation) -> dict:
    return {"id": c.id, "segment": c.segment, "poses": [_pose_doc(p) for p in c.poses],
            "baseline_m": round(c.baseline_m, 4), "distance_m": round(c.distance_m, 4),
            "cost": {"depth": round(c.cost_depth, 5), "match": round(c.cost_match, 5),
                     "total": round(c.cost_total, 5)}}


def _drop_none(d: dict) -> dict:
    return {k: v for k, v in d.items() if v is not None}


def _plan_doc(p: Plan) -> dict:
    doc: dict[str, Any] = {"version": p.version, "scene": p.scene}
    if p.version == 2:
        doc["views"] = p.views
    if p.origin is not None:
        doc["origin"] = p.origin.to_doc()
    if p.camera is not None:
        doc["camera"] = {"focal_length_mm": p.camera.focal_length_mm, "aperture_deg": p.camera.aperture_deg,
                         "resolution_px": p.camera.resolution_px}
        if p.camera.height_px is not None:
            doc["camera"]["height_px"] = p.camera.height_px
    if p.min_resolution_px_per_m is not None:
        doc["min_resolution_px_per_m"] = p.min_resolution_px_per_m
    doc["flight_altitude_m"] = p.flight_altitude_m
    if p.limits is not None:
        doc["limits"] = {k: round(v, 4) for k, v in vars(p.limits).items()}
    doc["start"] = [list(s) for s in p.start]
    doc["uavs"] = list(p.uavs)
    if p.version == 2:
        doc["teams"] = [_drop_none({"id": t.id, "uavs": list(t.uavs), "start": [list(s) for s in t.start],
                                    "order": list(t.order), "cost_s": t.cost_s,
                                    "sorties": [list(s) for s in t.sorties] or None,
                                    "sortie_times_s": list(t.sortie_times_s) or None,
                                    "sortie_energy_pct": list(t.sortie_energy_pct) or None}) for t in p.teams]
        doc["makespan_s"] = p.makespan_s
        doc["min_team_separation_m"] = p.min_team_separation_m
    doc["cuboids"] = [c.to_doc() for c in p.cuboids]
    if p.polygons:
        doc["polygons"] = [{"points": [list(q) for q in f.points], "height_m": f.height_m} for f in p.polygons]
    doc["downward_camera"] = {"hfov_deg": p.downward_camera.hfov_deg, "width_px": p.downward_camera.width_px,
                              "height_px": p.downward_camera.height_px}
    doc["segments"] = [_drop_none({"id": s.id, "start": list(s.start), "end": list(s.end), "cuboid": s.cuboid,
                                   "face": s.face, "bottom_m": round(s.bottom_m, 4) if s.top_m is not None else None,
                                   "top_m": None if s.top_m is None else round(s.top_m, 4)}) for s in p.segments]
    doc["constellations"] = [_constellation_doc(c) for c in p.constellations]
    if len(p.teams) == 1:
        doc["order"] = list(p.order)          # the one team's, as in version 1
    doc["leader_path_m"] = p.leader_path_m
    doc["cost_m"] = p.cost_m
    doc["transitions"] = p.transitions
    doc["transition"] = vars(p.transition).copy()
    doc["legs"] = [_drop_none({"to": leg.to, "duration_s": leg.duration_s, "min_overlap": leg.min_overlap,
                               "min_separation_m": leg.min_separation_m,
                               "baseline_dip": leg.baseline_dip or None, "wait_s": leg.wait_s or None,
                               "cruise_altitude_m": leg.cruise_altitude_m,
                               "descent_radius_m": leg.descent_radius_m, "home_altitude_m": leg.home_altitude_m,
                               "wait_for": ({"team": leg.wait_for[0], "constellation": leg.wait_for[1]}
                                            if leg.wait_for else None),
                               "pass_speed_m_s": leg.pass_speed_m_s or None})
                   for leg in p.legs]
    if p.fence_m is not None:
        doc["fence"] = {"max_distance_from_home_m": p.fence_m}
    if p.battery is not None:
        doc["battery"] = p.battery.to_doc()
    if p.wind is not None:
        doc["wind"] = p.wind.to_doc()
    if p.error_budget != ErrorBudget():
        doc["error_budget"] = p.error_budget.to_doc()
    if p.capture != Capture():
        doc["capture"] = p.capture.to_doc()
    doc["planner"] = _drop_none(vars(p.planner).copy())
    return _drop_none(doc)
