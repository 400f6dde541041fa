"""The capture images' poses (the run folder's ``captures/cameras.json``, design.md).

The simulator writes each image's true pose and the autopilot's (its EKF position,
the gimbal's commanded pitch on the estimated heading). What the team believed is the
leader's own estimate (its navigation log dead-reckoned on its GNSS, where it kept one),
and for a follower the leader's plus the follower's relative estimate
(``localization*.csv``: horizontal and height difference) while it flew on relative
localization, its autopilot's otherwise: :func:`compose_believed`.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from protocol.errors import RunError
from protocol.messages import LOCALIZATION
from protocol.plan import Plan

CAMERAS = "cameras.json"


@dataclass(frozen=True)
class CameraPose:
    position_ned_m: np.ndarray          # (3,)
    r_world_from_camera: np.ndarray     # (3, 3), camera axes as OpenCV's


@dataclass(frozen=True)
class CaptureImage:
    file: Path
    constellation: int
    uav: int
    t_s: float
    true: CameraPose
    believed: CameraPose
    uwb_range_m: float = math.nan       # a follower's mean UWB range to its leader before the capture
    motion_blur_px: float = 0.0         # how far the image moved during the exposure (the simulator's)


@dataclass(frozen=True)
class Cameras:
    K: np.ndarray
    width_px: int
    height_px: int
    images: tuple[CaptureImage, ...]

    def of(self, constellation: int) -> list[CaptureImage]:
        return [i for i in self.images if i.constellation == constellation]


def read_cameras_doc(run: Path) -> dict:
    path = Path(run) / "captures" / CAMERAS
    if not path.exists():
        raise RunError(f"{path}: missing (the simulator writes it when it has the scene and a run folder)")
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("images"), list) or not isinstance(
            doc.get("intrinsics"), dict):
        raise RunError(f"{path}: needs `intrinsics` (an object) and `images` (a list)")
    return doc


def _pose(v, where: str) -> CameraPose:
    try:
        p = np.asarray(v["position_ned_m"], float).reshape(3)
        r = np.asarray(v["R_world_from_camera"], float).reshape(3, 3)
    except (KeyError, TypeError, ValueError):
        raise RunError(f"{where}: needs position_ned_m [3] and R_world_from_camera [[3], [3], [3]]") from None
    if not (np.isfinite(p).all() and np.isfinite(r).all()) or abs(np.linalg.det(r) - 1.0) > 1e-3:
        raise RunError(f"{where}: not a finite position and a rotation")
    return CameraPose(p, r)


def load_cameras(run: Path) -> Cameras:
    """cameras.json, checked: every image's file exists and each pose is a rotation."""
    run = Path(run)
    doc = read_cameras_doc(run)
    where = str(run / "captures" / CAMERAS)
    try:
        i = doc["intrinsics"]
        w, h = int(i["width_px"]), int(i["height_px"])
        k = np.array([[float(i["fx_px"]), 0.0, float(i["cx_px"])], [0.0, float(i["fy_px"]), float(i["cy_px"])],
                      [0.0, 0.0, 1.0]])
    except (KeyError, TypeError, ValueError):
        raise RunError(f"{where}: intrinsics need width_px, height_px, fx_px, fy_px, cx_px, cy_px") from None
    images = []
    for n, e in enumerate(doc["images"]):
        at = f"{where}: images[{n}]"
        try:
            file = run / "captures" / str(e["file"])
            images.append(CaptureImage(file, int(e["constellation"]), int(e["uav"]), float(e["t_s"]),
                                       _pose(e["true"], f"{at}.true"), _pose(e["believed"], f"{at}.believed"),
                                       float(e["believed"].get("uwb_range_m", math.nan)),
                                       float(e.get("motion_blur_px", 0.0))))
        except (KeyError, TypeError, ValueError):
            raise RunError(f"{at}: needs file, constellation, uav, t_s, true and believed") from None
    return Cameras(k, w, h, tuple(images))


def _relative_at(r: dict, t_s: float) -> tuple[np.ndarray | None, float]:
    """The follower's relative estimate (north, east, down) at ``t_s`` in its
    localization log ``r`` if it flew on relative localization then (else None), and
    its mean UWB range to the leader over the seconds before (NaN if not known)."""
    if not len(r.get("t_s", ())):
        return None, math.nan
    i = int(np.clip(np.searchsorted(r["t_s"], t_s), 0, len(r["t_s"]) - 1))
    if abs(r["t_s"][i] - t_s) > 0.5:
        return None, math.nan
    value = lambda key: float(r[key][i]) if key in r and math.isfinite(r[key][i]) else math.nan
    if LOCALIZATION[int(r["state"][i])] == "gnss":
        return None, value("uwb_range_m")
    return np.array([r["rel_north_m"][i], r["rel_east_m"][i], value("rel_down_m")]), value("uwb_range_m")


GAP_S = 0.5                    # a navigation log's rows farther apart than this start a new piece
DRIFT_M_PER_SQRT_S = 0.01      # the integrated velocity's random walk, per axis (the simulator's 3 cm/s of
                               # velocity noise at 10 Hz: 0.95 cm/sqrt(s); fit a vehicle's from its log)
ANCHOR_MIN_S = 1.0


def anchor_half_window_s(h_acc_m: float) -> float:
    """How far around a time the integrated velocity is placed on the reported positions:
    as long as it takes to drift as far as the receiver's stated accuracy (per axis), at
    least ANCHOR_MIN_S; without a stated accuracy, forever (the whole unbroken piece)."""
    if not math.isfinite(h_acc_m):
        return math.inf
    return max(ANCHOR_MIN_S, (h_acc_m / math.sqrt(2.0) / DRIFT_M_PER_SQRT_S) ** 2)


def dead_reckoned(nav: dict) -> Callable[[float], np.ndarray | None]:
    """The leader's position at any time of its navigation log (``navigation_uav<N>.csv``):
    its reported velocity integrated, placed on its reported positions by their median
    offset over the rows within :func:`anchor_half_window_s` of the time in its unbroken
    piece of the log. The velocity carries no GNSS bias but drifts when integrated
    (about a centimetre per root second); a metre-class receiver's bias wanders more than
    that over minutes, so with one the whole piece places the track and the captures of
    a mission stand where each other are to a few centimetres, all together where the
    mean bias puts them. A survey receiver (RTK, 2 cm) is better than the integral after
    two seconds, and places it within them. None outside the log."""
    t = np.asarray(nav.get("t_s", ()), float)
    if len(t) < 2:
        return lambda t_s: None
    p = np.column_stack([nav["north_m"], nav["east_m"], nav["down_m"]])
    v = np.column_stack([nav["vn_m_s"], nav["ve_m_s"], nav["vd_m_s"]])
    h_acc = np.asarray(nav.get("gnss_h_acc_m", np.full(len(t), np.nan)), float)
    dt = np.diff(t)
    step = 0.5 * (v[1:] + v[:-1]) * dt[:, None]
    step[dt > GAP_S] = 0.0
    d = np.vstack([np.zeros(3), np.cumsum(step, axis=0)])
    piece = np.concatenate([[0], np.cumsum(dt > GAP_S)])

    def at(t_s: float) -> np.ndarray | None:
        if not t[0] - GAP_S <= t_s <= t[-1] + GAP_S:
            return None
        i = int(np.clip(np.searchsorted(t, t_s), 0, len(t) - 1))
        mine = piece == piece[i]
        near = mine & (np.abs(t - t_s) <= anchor_half_window_s(h_acc[i]))
        rows = near if near.sum() >= 3 else mine
        offset = np.median(p[rows] - d[rows], axis=0)
        return np.array([np.interp(t_s, t[mine], d[mine, k]) for k in range(3)]) + offset
    return at


HEADING_WINDOW_S = 2.0         # the hold before a capture, over which the heading estimate is averaged


def held_heading_rad(nav: dict, t_s: float) -> float | None:
    """The mean of the autopilot's heading estimates over the hold before ``t_s`` (its
    white noise averaged out; its slow bias stays), or None without them."""
    t = np.asarray(nav.get("t_s", ()), float)
    if "yaw_deg" not in nav or not len(t):
        return None
    mine = (t >= t_s - HEADING_WINDOW_S) & (t <= t_s + 1e-6)
    if mine.sum() < 3:
        return None
    yaw = np.radians(np.asarray(nav["yaw_deg"], float)[mine])
    return float(math.atan2(np.sin(yaw).mean(), np.cos(yaw).mean()))


def on_heading(r_world_from_camera: np.ndarray, heading_rad: float) -> np.ndarray:
    """The camera rotation turned about the vertical so that its optical axis points
    along ``heading_rad`` (the capture camera looks along the airframe's heading)."""
    axis = r_world_from_camera[:, 2]
    turn = heading_rad - math.atan2(axis[1], axis[0])
    c, s = math.cos(turn), math.sin(turn)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ r_world_from_camera


def compose_believed(run: Path, plan: Plan) -> int:
    """Put each image's believed pose (module docstring) into cameras.json: a leader's
    position from its dead-reckoned navigation log where it has one
    (:func:`dead_reckoned`), else its autopilot's; a follower's its leader's plus its
    relative estimate; every camera's heading the mean of its autopilot's over the hold
    (:func:`held_heading_rad`) where the log has it. Returns how many images took their
    leader's plus a relative estimate."""
    from ..reports.run_report import read_csv, run_file
    run = Path(run)
    logs: dict[Path, dict] = {}                  # each follower's localization log, read once
    doc = read_cameras_doc(run)
    by_key = {(e["constellation"], e["uav"]): e for e in doc["images"]}
    navs = {u: read_csv(run / f"navigation_uav{u}.csv") for u in plan.uavs
            if (run / f"navigation_uav{u}.csv").exists()}
    tracks = {t.uavs[0]: dead_reckoned(navs[t.uavs[0]]) for t in plan.teams if t.uavs[0] in navs}
    for e in doc["images"]:
        e["believed"] = dict(e.get("autopilot", e["believed"]))
        at = tracks[e["uav"]](e["t_s"]) if e["uav"] in tracks else None
        if at is not None:
            e["believed"]["position_ned_m"] = [round(float(x), 4) for x in at]
        heading = held_heading_rad(navs.get(e["uav"], {}), e["t_s"])
        if heading is not None:
            e["believed"]["R_world_from_camera"] = np.round(
                on_heading(np.asarray(e["believed"]["R_world_from_camera"], float), heading), 9).tolist()
    composed = 0
    for e in doc["images"]:
        team, member = plan.team_of(e["uav"])
        lead = by_key.get((e["constellation"], team.uavs[0]))
        own = e["believed"]
        if member == 0 or lead is None:
            continue
        log_path = run_file(run, plan, "localization", e["uav"])
        if log_path not in logs:
            logs[log_path] = read_csv(log_path) if log_path.exists() else {}
        rel, uwb = _relative_at(logs[log_path], e["t_s"])
        if math.isfinite(uwb):
            e["believed"]["uwb_range_m"] = round(uwb, 4)
        if rel is None:
            continue
        base = np.asarray(lead["believed"]["position_ned_m"], float)
        pos = base + np.nan_to_num(rel, nan=0.0)
        if math.isnan(rel[2]):
            pos[2] = own["position_ned_m"][2]
        e["believed"]["position_ned_m"] = [round(float(v), 4) for v in pos]
        composed += 1
    path = run / "captures" / CAMERAS
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(path)
    return composed
