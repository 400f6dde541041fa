"""``mission.mcap``: a run folder as a recording that Foxglove opens with no plugin
(design.md, "Mission recording"), in Foxglove's well-known schemas (protobuf, written
by foxglove-sdk), on the simulator's clock:

- ``/scene``: a SceneUpdate with the buildings, the walls and the constellations' poses;
- ``/uav/<id>/truth`` (FrameTransform ``enu`` -> ``uav<id>``, 20 Hz) and
  ``/uav/<id>/believed`` (PoseInFrame, 10 Hz: a leader's navigation solution, a
  follower's its leader's plus its relative estimate while it flew on it);
- ``/uav/<id>/gnss``: LocationFix of the navigation solution, 10 Hz;
- ``/uav/<id>/camera/image`` and ``/uav/<id>/camera/calibration``: every capture image
  (PNG) with its camera's calibration;
- ``/uav/<id>/battery``: its charge (x, %), voltage (y, V) and current (z, A), 1 Hz;
- ``/events``: the mission record's events as Log messages.

Positions are east, north, up (``enu``) from the plan's origin, as the 3D panel expects;
``mission.layout.json`` beside the file opens a 3D view, the map, the images and the log.
"""
from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import numpy as np

from protocol.geodesy import PX4_SITL_HOME, to_geodetic
from protocol.plan import Plan
from protocol.scene import building_outlines

from .run_report import read_csv, run_file

FRAME = "enu"
TRUTH_HZ = 20.0
BATTERY_HZ = 1.0


def timestamp(m, t_s: float):
    sec = math.floor(t_s)
    return m.Timestamp(sec=int(sec), nsec=int(round((t_s - sec) * 1e9)) % 1_000_000_000)


def nanoseconds(t_s: float) -> int:
    return int(round(t_s * 1e9))


def enu_vector(m, ned) -> object:
    return m.Vector3(x=float(ned[1]), y=float(ned[0]), z=float(-ned[2]))


def enu_quaternions(yaw_rad, pitch_rad, roll_rad) -> np.ndarray:
    """Attitudes (NED yaw, pitch, roll; arrays) as ENU quaternions (x, y, z, w per row)
    of a body x forward, z up."""
    from scipy.spatial.transform import Rotation
    ned_from_body = Rotation.from_euler("ZYX", np.column_stack([yaw_rad, pitch_rad, roll_rad]))
    enu_from_ned = Rotation.from_matrix([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    flu_from_frd = Rotation.from_matrix([[1, 0, 0], [0, -1, 0], [0, 0, -1]])
    return (enu_from_ned * ned_from_body * flu_from_frd.inv()).as_quat()


def quaternion(m, xyzw) -> object:
    x, y, z, w = map(float, xyzw)
    return m.Quaternion(x=x, y=y, z=z, w=w)


def enu_attitude(m, yaw_rad: float, pitch_rad: float = 0.0, roll_rad: float = 0.0):
    """One attitude (NED yaw, pitch, roll) as an ENU quaternion of a body x forward, z up."""
    return quaternion(m, enu_quaternions([yaw_rad], [pitch_rad], [roll_rad])[0])


def scene_update(m, plan: Plan, t_s: float):
    grey, wall_c, pose_c = (m.Color(r=0.6, g=0.6, b=0.65, a=0.5), m.Color(r=0.9, g=0.4, b=0.1, a=1.0),
                            m.Color(r=0.1, g=0.5, b=0.9, a=1.0))
    entities = []
    for i, (ring, height) in enumerate(building_outlines(plan.cuboids, plan.polygons)):
        pts = [m.Point3(x=float(e), y=float(n), z=z) for z in (0.0, float(height)) for n, e in [*ring, ring[0]]]
        half = len(ring) + 1
        lines = [m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, thickness=0.2, scale_invariant=False,
                                 points=pts[:half], color=grey),
                 m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, thickness=0.2, scale_invariant=False,
                                 points=pts[half:], color=grey)]
        lines += [m.LinePrimitive(type=m.LinePrimitiveLineType.LineList, thickness=0.2, scale_invariant=False,
                                  points=[pts[k], pts[half + k]], color=grey) for k in range(len(ring))]
        entities.append(m.SceneEntity(timestamp=timestamp(m, t_s), frame_id=FRAME, id=f"building-{i}", lines=lines))
    walls = [m.LinePrimitive(type=m.LinePrimitiveLineType.LineList, thickness=0.4, scale_invariant=False,
                             points=[m.Point3(x=float(s.start[1]), y=float(s.start[0]), z=float(s.bottom_m)),
                                     m.Point3(x=float(s.end[1]), y=float(s.end[0]), z=float(s.bottom_m))],
                             color=wall_c) for s in plan.segments]
    entities.append(m.SceneEntity(timestamp=timestamp(m, t_s), frame_id=FRAME, id="walls", lines=walls))
    for c in plan.constellations:
        arrows = [m.ArrowPrimitive(pose=m.Pose(position=enu_vector(m, (p.north_m, p.east_m, -plan.altitude_m(p))),
                                               orientation=enu_attitude(m, math.radians(p.yaw_deg),
                                                                     math.radians(p.gimbal_pitch_deg))),
                                   shaft_length=1.5, shaft_diameter=0.15, head_length=0.5, head_diameter=0.4,
                                   color=pose_c) for p in c.poses]
        entities.append(m.SceneEntity(timestamp=timestamp(m, t_s), frame_id=FRAME, id=f"constellation-{c.id}",
                                      arrows=arrows))
    return m.SceneUpdate(entities=entities)


def _believed_tracks(run: Path, plan: Plan) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Each UAV's believed positions (t, NED): its navigation solution, a follower's its
    leader's plus its relative estimate while it flew on it."""
    nav = {u: read_csv(run / f"navigation_uav{u}.csv") for u in plan.uavs if (run / f"navigation_uav{u}.csv").exists()}
    out = {}
    for u, n in nav.items():
        if len(n.get("t_s", ())):
            out[u] = (n["t_s"], np.column_stack([n["north_m"], n["east_m"], n["down_m"]]))
    for team in plan.teams:
        lead = out.get(team.uavs[0])
        for u in team.uavs[1:]:
            path = run_file(run, plan, "localization", u)
            if lead is None or u not in out or not path.exists():
                continue
            loc = read_csv(path)
            t, own = out[u]
            rel = np.column_stack([np.interp(t, loc["t_s"], loc[k]) for k in ("rel_north_m", "rel_east_m")])
            state = np.interp(t, loc["t_s"], loc["state"]) > 0.5          # 0: GNSS, else relative
            leader = np.column_stack([np.interp(t, lead[0], lead[1][:, i]) for i in range(2)])
            own = own.copy()
            own[state, :2] = leader[state] + rel[state]
            out[u] = (t, own)
    return out


def write_recording(run: Path, plan: Plan, path: Path | None = None) -> Path:
    import foxglove
    from foxglove import channels as ch
    from foxglove import messages as m
    run = Path(run)
    path = Path(path) if path else run / "mission.mcap"
    origin = plan.origin or PX4_SITL_HOME
    context = foxglove.Context()
    writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=context)
    try:
        truth = read_csv(run / "truth.csv")
        t0 = float(truth["t_s"][0]) if len(truth.get("t_s", ())) else 0.0
        ch.SceneUpdateChannel("/scene", context=context).log(scene_update(m, plan, t0), log_time=nanoseconds(t0))
        _truth(m, ch, context, truth)
        _believed(m, ch, context, _believed_tracks(run, plan), origin)
        _images(m, ch, context, run)
        _battery(m, ch, context, run)
        _events(m, ch, context, run)
    finally:
        writer.close()
    _layout(path.with_suffix(".layout.json"), plan)
    return path


def _truth(m, ch, context, truth: dict) -> None:
    for u in np.unique(truth.get("uav", np.zeros(0))).astype(int):
        rows = np.flatnonzero(truth["uav"] == u)
        channel = ch.FrameTransformChannel(f"/uav/{u}/truth", context=context)
        rows = rows[_every(truth["t_s"][rows], 1.0 / TRUTH_HZ)]
        quats = enu_quaternions(*np.radians([truth["yaw_deg"][rows], truth["pitch_deg"][rows],
                                             truth["roll_deg"][rows]]))
        for r, q in zip(rows, quats):
            t = float(truth["t_s"][r])
            ned = (truth["north_m"][r], truth["east_m"][r], truth["down_m"][r])
            channel.log(m.FrameTransform(timestamp=timestamp(m, t), parent_frame_id=FRAME, child_frame_id=f"uav{u}",
                                         translation=enu_vector(m, ned), rotation=quaternion(m, q)),
                        log_time=nanoseconds(t))


def _every(t_s: np.ndarray, period_s: float) -> list[int]:
    """The indices of the times (ascending) kept when a sample is taken at most once per period."""
    kept, last = [], -1e9
    for i, t in enumerate(t_s):
        if t - last >= period_s - 1e-6:
            kept.append(i)
            last = t
    return kept


def _believed(m, ch, context, tracks: dict, origin) -> None:
    for u, (t, ned) in tracks.items():
        pose_ch = ch.PoseInFrameChannel(f"/uav/{u}/believed", context=context)
        fix_ch = ch.LocationFixChannel(f"/uav/{u}/gnss", context=context)
        lat, lon, alt = to_geodetic(origin, ned[:, 0], ned[:, 1], ned[:, 2])
        identity = m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        for k in range(len(t)):
            ts = float(t[k])
            pose_ch.log(m.PoseInFrame(timestamp=timestamp(m, ts), frame_id=FRAME,
                                      pose=m.Pose(position=enu_vector(m, ned[k]), orientation=identity)), log_time=nanoseconds(ts))
            fix_ch.log(m.LocationFix(timestamp=timestamp(m, ts), frame_id=f"uav{u}", latitude=float(lat[k]),
                                     longitude=float(lon[k]), altitude=float(alt[k])), log_time=nanoseconds(ts))


def _images(m, ch, context, run: Path) -> None:
    cams_path = run / "captures" / "cameras.json"
    if not cams_path.exists():
        return
    doc = json.loads(cams_path.read_text())
    k = doc["intrinsics"]
    K = [k["fx_px"], 0.0, k["cx_px"], 0.0, k["fy_px"], k["cy_px"], 0.0, 0.0, 1.0]
    P = [k["fx_px"], 0.0, k["cx_px"], 0.0, 0.0, k["fy_px"], k["cy_px"], 0.0, 0.0, 0.0, 1.0, 0.0]
    images, calibrations = {}, {}
    for e in sorted(doc["images"], key=lambda e: e["t_s"]):
        u, t = int(e["uav"]), float(e["t_s"])
        if u not in images:
            images[u] = ch.CompressedImageChannel(f"/uav/{u}/camera/image", context=context)
            calibrations[u] = ch.CameraCalibrationChannel(f"/uav/{u}/camera/calibration", context=context)
        frame = f"uav{u}_camera"
        data = (run / "captures" / e["file"]).read_bytes()
        images[u].log(m.CompressedImage(timestamp=timestamp(m, t), frame_id=frame, data=data, format="png"),
                      log_time=nanoseconds(t))
        calibrations[u].log(m.CameraCalibration(timestamp=timestamp(m, t), frame_id=frame, width=int(k["width_px"]),
                                                height=int(k["height_px"]), distortion_model="plumb_bob",
                                                D=[0.0] * 5, K=K, R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], P=P),
                            log_time=nanoseconds(t))


def battery_vector(m, pct: float, voltage_v: float = 0.0, current_a: float = 0.0):
    """The battery as a Vector3 (Foxglove has no battery schema): x its charge in %, y
    its voltage (V), z its current (A), for the Plot panel."""
    return m.Vector3(x=float(pct), y=float(voltage_v), z=float(current_a))


def _battery(m, ch, context, run: Path) -> None:
    if not (run / "battery.csv").exists():
        return
    b = read_csv(run / "battery.csv")
    for u in np.unique(b.get("uav", np.zeros(0))).astype(int):
        channel = ch.Vector3Channel(f"/uav/{u}/battery", context=context)
        rows = np.flatnonzero(b["uav"] == u)
        for r in rows[_every(b["t_s"][rows], 1.0 / BATTERY_HZ)]:
            channel.log(battery_vector(m, b["remaining_pct"][r], b["voltage_v"][r], b["current_a"][r]),
                        log_time=nanoseconds(float(b["t_s"][r])))


def _events(m, ch, context, run: Path) -> None:
    record = run / "record.sqlite"
    if not record.exists():
        return
    channel = ch.LogChannel("/events", context=context)
    with sqlite3.connect(f"file:{record}?mode=ro", uri=True) as db:
        rows = db.execute("SELECT t_s, uav, kind, step, constellation, detail FROM events ORDER BY id").fetchall()
    for t, uav, kind, step, cid, detail in rows:
        t = float(t or 0.0)
        level = m.LogLevel.Warning if kind in ("warning", "failsafe", "aborted") else m.LogLevel.Info
        text = f"{kind}: {detail}" + (f" (constellation {cid})" if cid is not None and cid >= 0 else "")
        channel.log(m.Log(timestamp=timestamp(m, t), level=level, message=text, name=f"uav{uav}" if uav else "gs"),
                    log_time=nanoseconds(t))


def _layout(path: Path, plan: Plan) -> None:
    """A Foxglove layout: the 3D scene, the map of the GNSS fixes, the leader's capture
    images and the mission's log."""
    leader = plan.teams[0].uavs[0]
    doc = {"configById": {
        "3D!scene": {"followTf": FRAME, "topics": {"/scene": {"visible": True}}},
        "map!fixes": {"topicColors": {}, "zoomLevel": 18},
        "Image!captures": {"imageMode": {"imageTopic": f"/uav/{leader}/camera/image",
                                         "calibrationTopic": f"/uav/{leader}/camera/calibration"}},
        "RosOut!events": {"searchTerms": [], "minLogLevel": 1},
        "Plot!battery": {"paths": [{"value": f"/uav/{u}/battery.x", "enabled": True, "timestampMethod": "receiveTime"}
                                   for u in plan.uavs], "title": "battery %"}},
        "globalVariables": {}, "userNodes": {},
        "layout": {"direction": "row", "first": "3D!scene",
                   "second": {"direction": "column", "first": "map!fixes",
                              "second": {"direction": "column", "first": "Image!captures",
                                         "second": {"direction": "column", "first": "Plot!battery",
                                                    "second": "RosOut!events"}}}, "splitPercentage": 55}}
    path.write_text(json.dumps(doc, indent=1))
