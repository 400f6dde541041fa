"""ground_station/assessment/model_quality.py: a scene model judged as ETH3D judges one,
on synthetic models of the true walls."""
from pathlib import Path

import numpy as np
import pytest

from ground_station.assessment.model_quality import align_rigid, judge_model
from ground_station.assessment.point_cloud import Cloud, cell_means, read_ply_xyz, voxel_thin, write_ply
from ground_station.assessment.true_surface import TrueSurface, visible_wall_samples
from ground_station.planning.planner import make_plan
from protocol.errors import RunError
from protocol.scene import load_scene

pytestmark = pytest.mark.unit

DATA = Path(__file__).parent / "data"
PLAN = make_plan(load_scene(DATA / "one_building.yaml"))


def _walls_model(plan, noise_m=0.01, spacing_m=0.04, seed=0):
    pts, seg = visible_wall_samples(plan, spacing_m)
    rng = np.random.default_rng(seed)
    normals = np.array([[*s.normal, 0.0] for s in plan.segments])[np.searchsorted([s.id for s in plan.segments],
                                                                                  seg)]
    return pts + normals * rng.normal(0.0, noise_m, (len(pts), 1)), seg


MODEL, SEGMENT_OF = _walls_model(PLAN)


@pytest.mark.heavy
def test_the_true_walls_sampled_with_noise_score_f1_near_one():
    q = judge_model(MODEL, PLAN)
    for s in (q.absolute, q.aligned):
        assert s.f1[0.05] > 0.99 and s.f1[0.1] > 0.99
        assert s.recall[0.1] > 0.99
    assert q.absolute.accuracy_median_m == pytest.approx(0.0067, abs=0.002)    # |N(0, 1 cm)| median


def test_a_building_not_captured_counts_in_the_models_recall(tmp_path):
    """The paper-like scene's two buildings, the walls of the first alone captured: the
    scene model's recall is that building's share of the walls, each building judged on
    its own (scene_model.build_model)."""
    from ground_station.assessment.model_quality import segment_buildings, walls_of
    from ground_station.assessment.scene_model import build_model
    plan = make_plan(load_scene("scenes/paper.yaml"))
    pts, seg = _walls_model(plan, spacing_m=0.06)
    owner = segment_buildings(plan)
    assert sorted(set(owner.values())) == [0, 1]
    walls = [(s, Cloud(pts[seg == s], np.zeros((seg == s).sum(), np.uint8), np.zeros((seg == s).sum(), np.int32)))
             for s in owner if owner[s] == 0]
    cloud, q = build_model(tmp_path, plan, walls, 0.04)
    samples = lambda b: len(visible_wall_samples(plan, 0.05, set(walls_of(owner, b)))[0])
    assert q.absolute.recall[0.1] == pytest.approx(samples(0) / (samples(0) + samples(1)), abs=0.02)
    assert q.absolute.precision[0.1] > 0.99 and set(q.building.tolist()) == {0}
    assert len(read_ply_xyz(tmp_path / "model" / "scene.ply")) == len(cloud)


@pytest.mark.heavy
def test_a_model_shifted_half_a_metre_scores_low_absolute_and_high_aligned():
    q = judge_model(MODEL + np.array([0.5, -0.3, 0.1]), PLAN)
    assert q.absolute.f1[0.1] < 0.2
    assert q.aligned.f1[0.05] > 0.98
    R, t = q.motions[0]
    assert np.allclose(R, np.eye(3), atol=1e-3)
    assert np.allclose(t[:2], [-0.5, 0.3], atol=0.01)      # walls alone do not hold the height


def test_a_rotated_building_is_aligned_back():
    model, _ = _walls_model(PLAN, noise_m=0.0)
    angle = np.radians(1.0)
    Rz = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    centre = model.mean(axis=0)
    R, t = align_rigid((model - centre) @ Rz.T + centre, TrueSurface(PLAN))
    assert np.allclose(R @ Rz, np.eye(3), atol=1e-4)


def test_a_model_of_half_the_walls_has_about_half_the_recall():
    model, seg = MODEL, SEGMENT_OF
    areas = {s.id: s.length_m for s in PLAN.segments}
    keep_ids = [s.id for s in PLAN.segments][::2]
    share = sum(areas[i] for i in keep_ids) / sum(areas.values())
    q = judge_model(model[np.isin(seg, keep_ids)], PLAN)
    assert q.absolute.recall[0.1] == pytest.approx(share, abs=0.02)
    assert q.absolute.precision[0.1] > 0.99


@pytest.mark.heavy
def test_precision_counts_points_off_the_surface_once_per_centimetre_voxel():
    junk = np.tile([[30.0, 20.0, -5.0]], (100_000, 1))          # inside the building, 5 m below its roof
    q = judge_model(np.concatenate([MODEL, junk]), PLAN)
    assert q.absolute.precision[0.2] > 0.99
    assert voxel_thin(junk, 0.01).size == 1


def test_a_walls_cells_average_its_pixels_noise_away():
    """A pair's points in one cell of the wall's plane become their mean: 36 pixels a cell
    with 3 cm of noise across the wall give one point a cell with a sixth of it."""
    rng = np.random.default_rng(1)
    along, up = np.meshgrid(np.arange(0, 6, 0.01), np.arange(0, 3, 0.01), indexing="ij")
    plane = np.column_stack([along.ravel(), up.ravel()])
    depth = 0.03 * rng.standard_normal(len(plane))
    grey = rng.integers(0, 256, len(plane)).astype(float)
    points, mean_grey = cell_means(plane, 0.06, np.column_stack([plane, depth]), grey)
    assert len(points) == 100 * 50
    assert np.std(points[:, 2]) == pytest.approx(0.03 / 6, rel=0.1)
    assert abs(np.mean(mean_grey) - np.mean(grey)) < 0.5 and 0 <= mean_grey.min() <= mean_grey.max() <= 255
    assert all(len(v) == 0 for v in cell_means(np.zeros((0, 2)), 0.06, np.zeros((0, 3))))


def test_the_ground_and_roof_are_true_surface_too():
    truth = TrueSurface(PLAN)
    near = truth.nearest(np.array([[0.0, 0.0, -0.1], [30.0, 20.0, -20.3], [30.0, 20.0, -10.0]]))
    assert np.allclose(near.distance_m, [0.1, 0.3, 5.0])
    assert np.allclose(near.normal_ned[:2], [[0, 0, -1], [0, 0, -1]])


def test_the_distances_alone_are_the_distances_and_buildings_of_the_whole_answer():
    truth = TrueSurface(PLAN)
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(-10, 70, 20_000), rng.uniform(-10, 70, 20_000), -rng.uniform(-1, 35, 20_000)])
    whole, alone = truth.nearest(pts), truth.nearest(pts, closest=False)
    assert np.array_equal(whole.distance_m, alone.distance_m) and np.array_equal(whole.building, alone.building)
    assert alone.closest_ned_m is None and alone.normal_ned is None
    assert np.allclose(np.linalg.norm(whole.closest_ned_m - pts, axis=1), whole.distance_m)


def test_a_cloud_round_trips_through_ply_as_east_north_up(tmp_path):
    pts = np.array([[1.0, 2.0, -3.0], [4.5, -6.0, -0.25]])
    write_ply(tmp_path / "m.ply", Cloud(pts, np.array([10, 200], np.uint8), np.array([0, 3], np.int32)))
    assert np.allclose(read_ply_xyz(tmp_path / "m.ply"), [[2.0, 1.0, 3.0], [-6.0, 4.5, 0.25]])
    (tmp_path / "a.ply").write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                                    "property float z\nend_header\n1 2 3\n")
    assert np.allclose(read_ply_xyz(tmp_path / "a.ply"), [[1, 2, 3]])
    (tmp_path / "bad.ply").write_bytes((tmp_path / "m.ply").read_bytes()[:-10])
    with pytest.raises(RunError, match="2 vertices announced, 1 present"):
        read_ply_xyz(tmp_path / "bad.ply")
