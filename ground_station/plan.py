"""The mission plan: build it from a scene (IV-A + IV-B) and read and write the
plan file of design.md (fixed format)."""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from protocol.downward_camera import DownwardCamera
from protocol.errors import PlanError

from . import tour
from .constellation import Constellation, Limits, Pose, plan_constellations
from .leg_check import check_legs
from .scene import Scene
from .surfaces import Segment, partition, visible_segments

PLAN_VERSION = 1


@dataclass(frozen=True)
class Plan:
    """A validated plan; ``raw`` keeps the document as read or written."""
    scene: str
    flight_altitude_m: float
    start: tuple[tuple[float, float], ...]
    segments: tuple[Segment, ...]
    constellations: tuple[Constellation, ...]
    order: tuple[int, ...]
    raw: dict

    def constellation(self, cid: int) -> Constellation:
        return self.by_id[cid]

    @cached_property
    def by_id(self) -> dict[int, Constellation]:
        return {c.id: c for c in self.constellations}

    def steps(self) -> list[Constellation]:
        """The constellations in visiting order."""
        by_id = self.by_id
        return [by_id[i] for i in self.order]

    def offset(self, cid: int) -> np.ndarray:
        """The formation offset of constellation ``cid``: follower minus leader (north, east)."""
        lead, fol = self.by_id[cid].poses
        return np.array([fol.north_m - lead.north_m, fol.east_m - lead.east_m])

    def baseline_dip(self, cid: int) -> float:
        """The intermediate formations of the leg to constellation ``cid`` (plan ``legs``;
        0: the direct blend)."""
        return self._dips.get(cid, 0.0)

    @cached_property
    def _dips(self) -> dict[int, float]:
        return {int(leg.get("to", -1)): float(leg.get("baseline_dip", 0.0)) for leg in self.raw.get("legs", [])}

    def to_json(self) -> str:
        return json.dumps(self.raw, indent=1)


TRANSITION = {"speed_m_s": 4.5, "accel_m_s2": 1.2, "yaw_rate_deg_s": 30.0}   # smooth legs, as agents fly them


def make_plan(scene: Scene, tour_method: str = "auto", time_budget_s: float = 1.0,
              transitions: str = "smooth", uavs: tuple[int, int] = (1, 2)) -> Plan:
    """Plan the constellations of every visible segment and their visiting order.

    ``paper``: the tour minimises distance (the longer UAV leg, paper IV-B);
    ``smooth``: it minimises the flight time of the planned transitions, turns included.
    """
    if transitions not in ("paper", "smooth"):
        raise PlanError(f"transitions: {transitions!r} is not paper or smooth")
    t0 = time.perf_counter()
    lim = Limits.of(scene)
    segments = partition(visible_segments(scene), lim.l_max_m)
    consts = plan_constellations(scene, segments)
    start = np.asarray(scene.start[:2], float)
    poses = np.array([[[p.north_m, p.east_m] for p in c.poses] for c in consts]).reshape(len(consts), 2, 2)
    dist = tour.leg_costs(start, poses)
    if transitions == "smooth":
        yaws = np.radians([[p.yaw_deg for p in c.poses] for c in consts]).reshape(len(consts), 2)
        cost = tour.leg_times(start, poses, np.zeros(2), yaws,   # the UAVs start facing north
                              TRANSITION["speed_m_s"], TRANSITION["accel_m_s2"],
                              np.radians(TRANSITION["yaw_rate_deg_s"]))
    else:
        cost = dist
    result = tour.solve(cost, tour_method, time_budget_s)
    dist_cost = tour.path_cost(dist, np.array(result.order, int))
    leader_pts = np.concatenate([start[:1], poses[list(result.order), 0]])
    leader_path = float(np.linalg.norm(np.diff(leader_pts, axis=0), axis=1).sum())
    doc = {
        "version": PLAN_VERSION, "scene": scene.name,
        "camera": {"focal_length_mm": scene.camera.focal_length_mm,
                   "aperture_deg": scene.camera.aperture_deg,
                   "resolution_px": scene.camera.resolution_px},
        "min_resolution_px_per_m": scene.min_resolution_px_per_m,
        "flight_altitude_m": scene.flight_altitude_m,
        "limits": {"d_max_m": round(lim.d_max_m, 4), "l_max_m": round(lim.l_max_m, 4),
                   "b_max_m": round(lim.b_max_m, 4), "d_min_m": lim.d_min_m, "b_min_m": lim.b_min_m},
        "start": [list(p) for p in scene.start[:2]],
        "uavs": _uavs(list(uavs)),
        "cuboids": [{"center": list(c.center), "size": list(c.size), "yaw_deg": c.yaw_deg,
                     "height_m": c.height_m} for c in scene.cuboids],
        "downward_camera": {"hfov_deg": scene.downward_camera.hfov_deg,
                            "width_px": scene.downward_camera.width_px,
                            "height_px": scene.downward_camera.height_px},
        "segments": [{"id": s.id, "start": list(s.start), "end": list(s.end), "cuboid": s.cuboid,
                      "face": s.face} for s in segments],
        "constellations": [_constellation_doc(c) for c in consts],
        "order": list(result.order),
        "leader_path_m": round(leader_path, 3), "cost_m": round(dist_cost, 3),
        "transitions": transitions,
        **({"transition": dict(TRANSITION)} if transitions == "smooth" else {}),
        **({"legs": _leg_checks(scene, consts, result.order)} if transitions == "smooth" else {}),
        "planner": {"tour": result.method, "optimal": result.optimal,
                    "objective": "flight time (s)" if transitions == "smooth" else "distance (m)",
                    "objective_value": round(result.cost_m, 3), "lower_bound": round(result.lower_bound_m, 3),
                    "time_s": round(time.perf_counter() - t0, 4)},
    }
    return parse_plan(doc)


def _leg_checks(scene, consts: list[Constellation], order) -> list[dict]:
    cam = DownwardCamera(scene.downward_camera.width_px, scene.downward_camera.height_px,
                         scene.downward_camera.hfov_deg)
    checks = check_legs(np.asarray(scene.start[:2], float), [consts[i] for i in order], cam,
                        scene.flight_altitude_m, TRANSITION, scene.min_baseline_m)
    return [{"to": c.to_constellation, "duration_s": c.duration_s, "min_overlap": c.min_overlap,
             "min_separation_m": c.min_separation_m, **({"baseline_dip": c.baseline_dip} if c.baseline_dip else {})}
            for c in checks]


def _constellation_doc(c: Constellation) -> dict:
    return {"id": c.id, "segment": c.segment,
            "poses": [{"x": round(p.north_m, 4), "y": round(p.east_m, 4), "yaw_deg": round(p.yaw_deg, 4)}
                      for p in c.poses],
            "baseline_m": round(c.baseline_m, 4), "distance_m": round(c.distance_m, 4),
            "cost": {"depth": round(c.cost_depth, 5), "match": round(c.cost_match, 5),
                     "total": round(c.cost_total, 5)}}


def load_plan(path: str | Path) -> Plan:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise PlanError(f"{path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise PlanError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    return parse_plan_text(text, str(path))


def parse_plan_text(text: str, where: str = "plan") -> Plan:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(f"{where}: not valid JSON ({exc})") from None
    try:
        return parse_plan(doc)
    except PlanError as exc:
        raise PlanError(f"{where}: {exc}") from None


def _transition_keys(d: dict) -> None:
    """What the agents read of the smooth legs: their limits and each leg's dip."""
    if d.get("transitions", "paper") not in ("paper", "smooth"):
        raise PlanError(f"transitions: {d['transitions']!r} is not paper or smooth")
    t = _obj(d.get("transition", {}), "transition")
    for key, hi in (("speed_m_s", 30.0), ("accel_m_s2", 10.0), ("yaw_rate_deg_s", 360.0)):
        if key in t and not 0 < _num(t[key], f"transition.{key}") <= hi:
            raise PlanError(f"transition.{key}: {t[key]!r} outside (0, {hi}]")
    for i, leg in enumerate(_arr(d.get("legs", []), "legs")):
        leg = _obj(leg, f"legs[{i}]")
        _num(leg.get("to", -1), f"legs[{i}].to")
        if not 0 <= _num(leg.get("baseline_dip", 0.0), f"legs[{i}].baseline_dip") <= 0.9:
            raise PlanError(f"legs[{i}].baseline_dip: {leg['baseline_dip']!r} outside [0, 0.9]")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _uavs(value: Any) -> list[int]:
    ids = _arr(value, "uavs")
    if len(ids) != 2 or not all(_is_int(u) and 1 <= u <= 255 for u in ids) or ids[0] == ids[1]:
        raise PlanError(f"uavs: expected two different MAVLink ids 1..255 (leader, follower), got {value!r}")
    return ids


def parse_plan(doc: Any) -> Plan:
    """Validate a plan document; raise PlanError naming the first bad field."""
    d = _obj(doc, "plan")
    if d.get("version") != PLAN_VERSION:
        raise PlanError(f"version: expected {PLAN_VERSION}, got {d.get('version')!r}")
    for key in ("scene", "flight_altitude_m", "start", "constellations", "order"):
        if key not in d:
            raise PlanError(f"{key}: missing key")
    alt = _num(d["flight_altitude_m"], "flight_altitude_m")
    if alt <= 0:
        raise PlanError("flight_altitude_m: must be positive")
    start = tuple(_point(p, f"start[{i}]") for i, p in enumerate(_arr(d["start"], "start")))
    if len(start) < 2:
        raise PlanError("start: needs the leader's and the follower's start")
    segs = tuple(_segment(s, f"segments[{i}]") for i, s in enumerate(_arr(d.get("segments", []), "segments")))
    consts = tuple(_constellation(c, f"constellations[{i}]")
                   for i, c in enumerate(_arr(d["constellations"], "constellations")))
    ids = [c.id for c in consts]
    if len(set(ids)) != len(ids):
        raise PlanError("constellations: duplicate ids")
    _uavs(d.get("uavs", [1, 2]))
    _transition_keys(d)
    order = tuple(_arr(d["order"], "order"))
    if not all(_is_int(i) for i in order) or sorted(order) != sorted(ids):
        raise PlanError("order: must list every constellation id exactly once")
    return Plan(str(d["scene"]), alt, start, segs, consts, tuple(int(i) for i in order), d)


def _segment(s: Any, key: str) -> Segment:
    s = _obj(s, key)
    return Segment(int(_num(s.get("id"), f"{key}.id")), _point(s.get("start"), f"{key}.start"),
                   _point(s.get("end"), f"{key}.end"), int(_num(s.get("cuboid", -1), f"{key}.cuboid")),
                   int(_num(s.get("face", -1), f"{key}.face")))


def _constellation(c: Any, key: str) -> Constellation:
    c = _obj(c, key)
    poses = _arr(c.get("poses"), f"{key}.poses")
    if len(poses) != 2:
        raise PlanError(f"{key}.poses: expected 2 poses (leader, follower), got {len(poses)}")
    ps = []
    for j, p in enumerate(poses):
        p = _obj(p, f"{key}.poses[{j}]")
        ps.append(Pose(_num(p.get("x"), f"{key}.poses[{j}].x"), _num(p.get("y"), f"{key}.poses[{j}].y"),
                       _num(p.get("yaw_deg"), f"{key}.poses[{j}].yaw_deg")))
    cost = c.get("cost", {}) if isinstance(c.get("cost", {}), dict) else {}
    base = math.dist((ps[0].north_m, ps[0].east_m), (ps[1].north_m, ps[1].east_m))
    return Constellation(int(_num(c.get("id"), f"{key}.id")), int(_num(c.get("segment", -1), f"{key}.segment")),
                         (ps[0], ps[1]), _num(c.get("baseline_m", base), f"{key}.baseline_m"),
                         _num(c.get("distance_m", 0.0), f"{key}.distance_m"),
                         *(_num(cost.get(k, 0.0), f"{key}.cost.{k}") for k in ("depth", "match", "total")))


def _obj(v: Any, key: str) -> dict:
    if not isinstance(v, dict):
        raise PlanError(f"{key}: expected an object")
    return v


def _arr(v: Any, key: str) -> list:
    if not isinstance(v, list):
        raise PlanError(f"{key}: expected a list")
    return v


def _num(v: Any, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > 1e7:
        raise PlanError(f"{key}: expected a finite number, got {v!r}")
    return float(v)


def _point(v: Any, key: str) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise PlanError(f"{key}: expected [north, east]")
    return _num(v[0], f"{key}[0]"), _num(v[1], f"{key}[1]")
