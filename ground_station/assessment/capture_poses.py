"""The capture images' poses (the run folder's ``captures/cameras.json``, design.md).

The simulator writes each image's true pose and the autopilot's (its EKF position,
the gimbal's commanded pitch on the estimated heading). What the team believed is the
leader's own estimate, and for a follower the leader's plus the follower's relative
estimate (``localization*.csv``: horizontal and height difference) while it flew on
relative localization, its autopilot's otherwise: :func:`compose_believed`.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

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
                                       float(e["believed"].get("uwb_range_m", math.nan))))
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


def compose_believed(run: Path, plan: Plan) -> int:
    """Put each follower's believed position (module docstring) into cameras.json;
    returns how many images took their leader's plus a relative estimate."""
    from ..reports.run_report import read_csv, run_file
    run = Path(run)
    logs: dict[Path, dict] = {}                  # each follower's localization log, read once
    doc = read_cameras_doc(run)
    by_key = {(e["constellation"], e["uav"]): e for e in doc["images"]}
    composed = 0
    for e in doc["images"]:
        team, member = plan.team_of(e["uav"])
        lead = by_key.get((e["constellation"], team.uavs[0]))
        own = e.get("autopilot", e["believed"])
        e["believed"] = dict(own)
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
        base = np.asarray(lead.get("autopilot", lead["believed"])["position_ned_m"], float)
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
