"""3D captures: walls in rows at altitudes with a gimbal pitch, rendered capture images,
and ``mc-gs assess`` measuring each wall's depth error and coverage against truth."""
import atexit
import json
import math
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from ground_station.assessment.assess import assess, assess_run, summary_line
from ground_station.assessment.colmap_export import export_colmap
from ground_station.assessment.point_cloud import read_ply_xyz
from ground_station.planning.camera_model import depth_error
from ground_station.planning.planner import make_plan
from ground_station.planning.wall_rows import depth_cost
from protocol.errors import RunError
from protocol.scene import parse_scene
from simulator.capture_camera import CaptureWriter, camera_rotation, intrinsics

from test_scene import BASE

pytestmark = pytest.mark.unit

SCENE = parse_scene(BASE)
PLAN = make_plan(SCENE)


def _camera_rotation(pose):
    return camera_rotation(0.0, math.radians(pose.gimbal_pitch_deg), math.radians(pose.yaw_deg))


_RENDERED: dict[tuple, Path] = {}


def _run(tmp_path, plan, scene, cids, shift_follower_m=np.zeros(3)):
    """A run folder with each constellation's images rendered from its planned poses
    (the truth), the follower believed ``shift_follower_m`` off. The images of one
    scene and set of constellations are rendered once per test process."""
    key = (id(scene), id(plan.constellations), tuple(cids))
    if key not in _RENDERED:
        folder = Path(tempfile.mkdtemp(prefix="mc-rendered-"))
        atexit.register(shutil.rmtree, folder, True)
        writer = CaptureWriter(folder, scene)
        for cid in cids:
            c = plan.constellation(cid)
            for uav, pose in zip(plan.teams[0].uavs, c.poses):
                pos = np.array([pose.north_m, pose.east_m, -plan.altitude_m(pose)])
                euler = np.array([0.0, 0.0, math.radians(pose.yaw_deg)])
                writer.add(cid, uav, 10.0 * cid, pos, euler, pos, euler, pose.gimbal_pitch_deg)
        writer.close()
        _RENDERED[key] = folder
    shutil.copytree(_RENDERED[key], tmp_path, dirs_exist_ok=True)
    (tmp_path / "plan.json").write_text(plan.to_json())
    cams_path = tmp_path / "captures" / "cameras.json"
    cams = json.loads(cams_path.read_text())
    for e in cams["images"]:
        if e["uav"] != plan.teams[0].uavs[0]:
            for side in ("believed", "autopilot"):
                e[side]["position_ned_m"] = list(np.add(e[side]["position_ned_m"], shift_follower_m))
    cams_path.write_text(json.dumps(cams))
    return tmp_path


@pytest.mark.heavy
def test_a_rendered_pair_with_known_poses_reconstructs_its_wall_within_the_quantisation_bound(tmp_path):
    run = _run(tmp_path, PLAN, SCENE, [0, 1])
    for w in assess(run):
        assert w.coverage >= 0.9, f"constellation {w.constellation}: {w.coverage:.1%} of the wall"
        assert w.median_m <= w.predicted_m and w.as_believed.median_m <= w.predicted_m, \
            f"constellation {w.constellation}: {w.median_m:.3f} m against E_max {w.predicted_m:.3f} m"
        assert w.points > 1000


@pytest.mark.heavy
def test_a_half_metre_relative_pose_error_is_reported_and_grows_as_predicted(tmp_path):
    c = PLAN.constellation(0)
    along = np.subtract(c.poses[1].ne, c.poses[0].ne)
    along /= np.linalg.norm(along)
    run = _run(tmp_path, PLAN, SCENE, [0], np.array([*(0.5 * along), 0.0]))
    w = assess(run)[0]
    # the believed baseline 0.5 m longer: every depth scaled by (b + 0.5) / b
    expected = 0.5 / c.baseline_m * c.distance_m
    assert w.as_believed.median_m == pytest.approx(expected, rel=0.2), \
        f"{w.as_believed.median_m:.2f} m, the scale error predicts {expected:.2f} m"
    assert w.as_believed.median_m > 5 * w.predicted_m, "reported as far outside the quantisation bound"


def test_a_40_m_tall_wall_is_covered_in_rows_each_whole_in_every_view():
    scene = parse_scene({**BASE, "camera": {**BASE["camera"], "height_px": 768},
                         "cuboids": [{"center": [40, 30], "size": [20, 12], "height_m": 40}]})
    plan = make_plan(scene)
    rows = [s for s in plan.segments if (s.start, s.end) == (plan.segments[0].start, plan.segments[0].end)]
    assert len(rows) >= 2 and rows[0].bottom_m == 0.0 and rows[-1].top_m == pytest.approx(40.0)
    assert all(a.top_m == pytest.approx(b.bottom_m) for a, b in zip(rows, rows[1:])), "rows meet"
    k = np.array([[intrinsics(scene.camera)[n] for n in ("fx_px", "cx_px")], [0, 0]])
    width, height = scene.camera.resolution_px, scene.camera.rows_px
    f, c = k[0]
    for seg in rows:
        cst = next(x for x in plan.constellations if x.segment == seg.id)
        corners = np.array([[*p, -z] for p in (seg.start, seg.end) for z in (seg.bottom_m, seg.top_m)])
        for pose in cst.poses:
            r = _camera_rotation(pose)
            cam = (corners - [pose.north_m, pose.east_m, -plan.altitude_m(pose)]) @ r
            u, v = f * cam[:, 0] / cam[:, 2] + c, f * cam[:, 1] / cam[:, 2] + height / 2
            assert (cam[:, 2] > 0).all() and (u >= -0.05).all() and (u <= width + 0.05).all(), "the ends in view"
            assert (v >= -0.05).all() and (v <= height + 0.05).all(), f"row {seg.bottom_m}-{seg.top_m} m whole in the view"
            assert cam[:, 2].max() <= plan.limits.d_max_m + 1e-6, "at the required resolution"
    assert rows[0].id != rows[1].id and len({plan.altitude_m(next(
        x for x in plan.constellations if x.segment == s.id).poses[0]) for s in rows}) == len(rows), \
        "each row at its own altitude"


@pytest.mark.parametrize("model", ["paper", "budget"])
def test_level_the_depth_model_in_3d_is_the_2d_one_at_every_height(model):
    from ground_station.planning.constellation import views_cost
    scene = SCENE.with_depth_model(model)
    xs = np.array([[8.0, 12.0]])
    flat = views_cost(scene, 20.0, (8.0, 12.0), 21.0)[0]
    if model == "paper":
        assert flat == pytest.approx(depth_error(SCENE.camera, 8.0, 12.0, 21.0, np.linspace(0.0, 20.0, 21)).mean())
    level = depth_cost(scene, xs, 20.0, np.array([21.0]), np.array([12.0]), np.array([0.0]), 0.0, 25.0)
    assert level[0] == pytest.approx(flat, rel=1e-9)
    pitched = depth_cost(scene, xs, 20.0, np.array([21.0]), np.array([30.0]), np.array([0.4]), 0.0, 25.0)
    assert pitched[0] > flat, "pitched down, the wall is farther along the optical axis"


@pytest.mark.heavy
def test_a_missing_or_corrupt_image_or_camera_file_is_named(tmp_path):
    run = _run(tmp_path, PLAN, SCENE, [0])
    (run / "captures" / "c0_uav2.png").unlink()
    with pytest.raises(RunError, match=r"c0_uav2\.png: missing"):
        assess(run)
    (run / "captures" / "c0_uav2.png").write_bytes(b"not a png")
    with pytest.raises(RunError, match=r"c0_uav2\.png: not a readable image"):
        assess(run)
    (run / "captures" / "cameras.json").write_text("{\"images\": [")
    with pytest.raises(RunError, match=r"cameras\.json: not valid JSON"):
        assess(run)
    doc = {"intrinsics": intrinsics(SCENE.camera), "images": [{"file": "c0_uav1.png", "constellation": 0}]}
    (run / "captures" / "cameras.json").write_text(json.dumps(doc))
    with pytest.raises(RunError, match=r"images\[0\]: needs file, constellation, uav, t_s, true and believed"):
        assess(run)


@pytest.mark.heavy
def test_assess_writes_quality_json_its_figure_and_a_colmap_model(tmp_path):
    run = _run(tmp_path, PLAN, SCENE, [0])
    walls = assess_run(run)
    doc = json.loads((run / "quality.json").read_text())
    w = doc["walls"][0]
    assert {"segment", "constellation", "coverage", "depth_error_m", "predicted_depth_error_m", "points"} <= w.keys()
    assert w["depth_error_m"]["median"] <= w["depth_error_m"]["p95"]
    assert (run / "quality.png").stat().st_size > 10_000
    images = (run / "colmap" / "images.txt").read_text().splitlines()
    cams = json.loads((run / "captures" / "cameras.json").read_text())["images"]
    lines = [x for x in images if not x.startswith("#")][0::2]
    assert [x.split()[-1] for x in lines] == [e["file"] for e in cams]
    observations = [x.split() for x in images if not x.startswith("#")][1::2]
    points = [x.split() for x in (run / "colmap" / "points3D.txt").read_text().splitlines() if not x.startswith("#")]
    assert len(points) > 1000 and all(len(p) >= 8 + 4 for p in points), "points seen in both images"
    pid, xyz, track = int(points[0][0]), np.array(points[0][1:4], float), points[0][8:]
    image, index = int(track[0]), int(track[1])
    u, v, back = (float(x) for x in observations[image - 1][3 * index:3 * index + 3])
    assert back == pid
    r = np.array(cams[image - 1]["believed"]["R_world_from_camera"])
    cam = (xyz - cams[image - 1]["believed"]["position_ned_m"]) @ r
    k = json.loads((run / "captures" / "cameras.json").read_text())["intrinsics"]
    assert (u, v) == pytest.approx((k["fx_px"] * cam[0] / cam[2] + k["cx_px"], k["fy_px"] * cam[1] / cam[2]
                                    + k["cy_px"]), abs=0.01), "each observation is its point's projection"
    q = np.array(lines[0].split()[1:5], float)
    t = np.array(lines[0].split()[5:8], float)
    r_wc = np.array(cams[0]["believed"]["R_world_from_camera"])
    center = -r_wc @ t
    assert np.linalg.norm(q) == pytest.approx(1.0) and np.allclose(center, cams[0]["believed"]["position_ned_m"],
                                                                   atol=1e-3), "COLMAP's world-to-camera pose"
    assert "1 walls: coverage" in summary_line(walls)
    assert "scene model:" in summary_line(walls)
    scene = json.loads((run / "model" / "scene.json").read_text())
    assert scene["frame"] == "ENU" and scene["points"] == len(read_ply_xyz(run / "model" / "scene.ply"))
    assert set(doc["scene"]) == {"absolute", "aligned"} and doc["scene"]["aligned"]["f1"]["0.1"] > 0
    assert export_colmap(run).name == "colmap"


def test_the_autopilot_points_its_gimbal_and_each_capture_carries_the_pitch():
    from pymavlink.dialects.v20 import common as mav
    from test_parameters import Link, _from_gcs, _view

    from simulator.autopilot import Autopilot, AutopilotSettings
    shots = []
    ap = Autopilot(1, [], AutopilotSettings(), on_capture=shots.append)
    link = Link()

    def command(cmd, *p):
        ap.handle(_from_gcs(link.mav.command_long_encode(1, 1, cmd, 0, *p, *[0.0] * (7 - len(p)))), link, _view())
        return next(m.result for m in reversed(link.sent) if m.get_type() == "COMMAND_ACK")
    assert command(mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, -19.5, math.nan) == mav.MAV_RESULT_ACCEPTED
    assert command(mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, -120.0) == mav.MAV_RESULT_DENIED, "beyond the gimbal"
    assert command(mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, math.nan) == mav.MAV_RESULT_ACCEPTED, "NaN: unchanged"
    command(mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 3)
    assert shots[-1].sequence == 3 and shots[-1].gimbal_pitch_deg == -19.5


def test_a_timed_capture_fires_in_the_tick_of_its_instant_once_and_can_be_called_off():
    """IMAGE_START_CAPTURE with an instant (params 5, 6: seconds and milliseconds of
    time_boot_ms) fires at it, whenever the command came; a retry of one taken takes no
    second image; STOP_CAPTURE calls off what is not yet due."""
    from pymavlink.dialects.v20 import common as mav
    from test_parameters import Link, _from_gcs, _view

    from protocol import px4
    from simulator.autopilot import Autopilot, AutopilotSettings
    shots = []
    ap = Autopilot(1, [], AutopilotSettings(), on_capture=shots.append, boot_s=-2.0)   # booted 2 s before t = 0
    link = Link()

    def command(t, cmd, *p):
        ap.handle(_from_gcs(link.mav.command_long_encode(1, 1, cmd, 0, *p, *[0.0] * (7 - len(p)))), link, _view(t))
        return next(m.result for m in reversed(link.sent) if m.get_type() == "COMMAND_ACK")
    def tick(t, streaming=True):
        if streaming:                                 # the agent's setpoints: its commander is there
            ap.handle(_from_gcs(link.mav.set_position_target_local_ned_encode(
                0, 1, 1, 1, px4.VELOCITY_YAW, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)), link, _view(t))
        ap.control(_view(t), 0.01)
        ap.telemetry(_view(t))
    assert command(10.0, mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 4, 12, 250) == mav.MAV_RESULT_ACCEPTED
    for t in (10.1, 10.2, 10.24):
        tick(t)
    assert not shots, "not before its instant: boot 12.250 s is t = 10.25"
    tick(10.25)
    assert [(s.t_s, s.sequence) for s in shots] == [(10.25, 4)]
    assert any(m.get_type() == "CAMERA_IMAGE_CAPTURED" for m in link.sent), "reported as it fires"
    command(10.3, mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 4, 12, 250)
    assert len(shots) == 1, "a retry of one taken: no second image"
    command(10.3, mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 5, 13, 0)
    command(10.35, mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 5, 13, 100)
    assert command(10.4, mav.MAV_CMD_IMAGE_STOP_CAPTURE, 0) == mav.MAV_RESULT_ACCEPTED
    tick(11.5)
    assert len(shots) == 1, "moved, then called off"
    command(11.5, mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 6, 13, 400)
    assert [s.t_s for s in shots][-1] == 11.5, "an instant already past: at once"
    assert command(11.5, mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 7, 900, 0) == mav.MAV_RESULT_DENIED, \
        "a quarter of an hour ahead: a clock mixed up"
    command(11.5, mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 8, 14, 200)
    for t in (11.6, 12.1, 12.3):
        tick(t, streaming=False)
    assert len(shots) == 2, "its agent gone (no setpoints for 0.8 s): called off"


def test_the_gimbal_levels_the_camera_on_the_estimate_so_its_error_is_the_estimates():
    from simulator.capture_camera import camera_attitudes
    true, believed = camera_attitudes(np.radians([2.0, -3.0, 91.0]), np.radians([1.9, -3.1, 90.5]), -20.0)
    angle = math.degrees(math.acos((np.trace(true @ believed.T) - 1) / 2))
    assert angle == pytest.approx(math.hypot(0.1, 0.1, 0.5), abs=0.06), "roll, pitch and heading errors only"


def test_the_leaders_track_dead_reckoned_on_its_gnss_keeps_the_captures_where_they_are_to_each_other():
    from ground_station.assessment.capture_poses import dead_reckoned
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 200.0, 0.1)
    true = np.column_stack([3.0 * t, 20.0 * np.sin(t / 30.0), -20.0 + 0 * t])
    vel = np.gradient(true, t, axis=0)
    bias = np.cumsum(rng.normal(0.0, 0.03, (len(t), 3)), axis=0) + [0.8, -0.5, 0.3]       # a drifting GNSS bias
    nav = {"t_s": t, **{k: true[:, i] + bias[:, i] for i, k in enumerate(("north_m", "east_m", "down_m"))},
           **{k: vel[:, i] + rng.normal(0.0, 0.03, len(t)) for i, k in enumerate(("vn_m_s", "ve_m_s", "vd_m_s"))}}
    at = dead_reckoned(nav)
    a, b = 500, 1100                                                  # two captures a minute apart
    gnss_step = (bias[b] - bias[a])
    dr_step = (at(t[b]) - at(t[a])) - (true[b] - true[a])
    assert np.linalg.norm(dr_step) < 0.1 < np.linalg.norm(gnss_step), "the velocity carries no GNSS bias"
    assert np.allclose(at(t[a]) - true[a], np.median(bias, axis=0), atol=0.2), "together where the mean bias is"
    assert at(-5.0) is None and dead_reckoned({})(10.0) is None


def test_with_a_survey_receiver_the_track_is_placed_on_it_within_seconds():
    """An RTK receiver's 2 cm beat the integral's drift (a centimetre per root second)
    after two seconds: the track is placed on the positions near each time, not over
    the whole log, when the log says how good the receiver is."""
    from ground_station.assessment.capture_poses import anchor_half_window_s, dead_reckoned
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 200.0, 0.1)
    true = np.column_stack([3.0 * t, 20.0 * np.sin(t / 30.0), -20.0 + 0 * t])
    vel = np.gradient(true, t, axis=0)
    gnss = true + [0.014, -0.01, 0.02] + rng.normal(0.0, 0.005, true.shape)
    nav = {"t_s": t, **{k: gnss[:, i] for i, k in enumerate(("north_m", "east_m", "down_m"))},
           **{k: vel[:, i] + rng.normal(0.0, 0.03, len(t)) for i, k in enumerate(("vn_m_s", "ve_m_s", "vd_m_s"))}}
    bias = np.array([0.014, -0.01, 0.02])
    worst = lambda at: max(np.linalg.norm(at(t[i]) - true[i] - bias) for i in range(0, len(t), 50))
    assert worst(dead_reckoned(nav)) > 0.06, "over the whole log the integral drifts"
    assert worst(dead_reckoned({**nav, "gnss_h_acc_m": np.full(len(t), 0.021)})) < 0.025, "the receiver's bias only"
    assert 2.0 < anchor_half_window_s(0.021) < 2.5 and anchor_half_window_s(1.4) > 3600
    assert anchor_half_window_s(float("nan")) == float("inf")


@pytest.mark.heavy
def test_a_wall_whose_images_do_not_match_is_reported_with_its_reason_and_the_rest_is_modelled(tmp_path):
    import cv2
    run = _run(tmp_path, PLAN, SCENE, [0, 1])
    blank = np.full((SCENE.camera.rows_px, SCENE.camera.resolution_px), 128, np.uint8)
    cv2.imwrite(str(run / "captures" / "c0_uav2.png"), blank)
    result = assess_run(run)
    bad, good = result.walls
    assert bad.coverage == 0.0 and bad.points == 0 and "match" in bad.reason
    assert good.coverage > 0.9 and not good.reason
    doc = json.loads((run / "quality.json").read_text())
    assert "match" in doc["walls"][0]["reason"]
    assert result.model_points == len(read_ply_xyz(run / "model" / "scene.ply")) > 10_000, "the other wall"


def test_the_heading_of_a_capture_is_its_autopilots_averaged_over_the_hold():
    from ground_station.assessment.capture_poses import held_heading_rad, on_heading
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 10.0, 0.1)
    nav = {"t_s": t, "yaw_deg": 359.9 + rng.normal(0.0, 0.5, len(t))}          # across north: a circular mean
    heading = held_heading_rad(nav, 9.0)
    assert abs(math.degrees(math.atan2(math.sin(heading), math.cos(heading))) + 0.1) < 0.25
    assert held_heading_rad({"t_s": t}, 9.0) is None and held_heading_rad(nav, 50.0) is None
    r = camera_rotation(0.0, math.radians(-15.0), math.radians(30.0))
    turned = on_heading(r, math.radians(31.0))
    assert math.degrees(math.atan2(turned[1, 2], turned[0, 2])) == pytest.approx(31.0)
    assert turned[2, 2] == pytest.approx(r[2, 2]), "the pitch stays"


def _moving_pair(folder: Path, exposure_ms: float, speed_m_s: float = 3.0) -> Path:
    """Constellation 0's pair rendered from its poses, both cameras moving along the wall."""
    scene = parse_scene({**BASE, "capture": {"mode": "fly_through", "exposure_ms": exposure_ms}})
    c = PLAN.constellation(0)
    along = np.subtract(c.poses[1].ne, c.poses[0].ne)
    vel = np.array([*(speed_m_s * along / np.linalg.norm(along)), 0.0])
    writer = CaptureWriter(folder, scene)
    for uav, pose in zip(PLAN.teams[0].uavs, c.poses):
        pos = np.array([pose.north_m, pose.east_m, -PLAN.altitude_m(pose)])
        euler = np.array([0.0, 0.0, math.radians(pose.yaw_deg)])
        writer.add(0, uav, 10.0, pos, euler, pos, euler, pose.gimbal_pitch_deg, vel)
    writer.close()
    (folder / "plan.json").write_text(PLAN.to_json())
    return folder


@pytest.mark.heavy
def test_the_exposure_blurs_a_moving_pair_and_the_assessment_reports_it(tmp_path):
    """At 3 m/s a 1 ms exposure moves the image a tenth of a pixel, 20 ms about two: the
    images are smeared along the motion. Both cameras move alike, along the baseline, so
    the smear lies along the epipolar lines and the depths barely change."""
    sharp = assess(_moving_pair(tmp_path / "1ms", 1.0))[0]
    smeared = assess(_moving_pair(tmp_path / "20ms", 20.0))[0]
    assert sharp.motion_blur_px < 0.5 and smeared.motion_blur_px == pytest.approx(20 * sharp.motion_blur_px, rel=0.02)
    assert smeared.motion_blur_px > 1.5
    assert smeared.to_doc()["motion_blur_px"] == round(smeared.motion_blur_px, 3)
    img = lambda run: cv2.imread(str(run / "captures" / "c0_uav1.png"), cv2.IMREAD_GRAYSCALE).astype(float)
    sharpness = lambda im: float(np.var(cv2.Laplacian(im, cv2.CV_64F)))
    assert sharpness(img(tmp_path / "20ms")) < 0.7 * sharpness(img(tmp_path / "1ms")), "the long exposure smears"
    assert smeared.coverage > 0.9 and abs(smeared.median_m - sharp.median_m) < 0.25 * sharp.median_m
