"""ground_station/assessment/distributed_assessment.py: the assessment's constellations as
tasks of a real Dask cluster (worker processes on loopback), the same answers as in one
process; a scheduler that does not answer is named."""
import socket
import time

import numpy as np
import pytest

from ground_station.assessment.assess import assess, assess_run
from ground_station.assessment.distributed_assessment import DaskCluster, InProcess, engine_for
from ground_station.assessment.point_cloud import read_ply_xyz
from protocol.errors import RunError

from test_capture_quality import PLAN, SCENE, _run

pytestmark = pytest.mark.process


def _same(a, b):
    assert a.to_doc() | {"time_s": 0} == b.to_doc() | {"time_s": 0}
    assert np.array_equal(a.cloud.ned_m, b.cloud.ned_m) and np.array_equal(a.covered, b.covered, equal_nan=True)


@pytest.mark.timeout(180)
def test_a_local_cluster_assesses_each_constellation_as_one_process_does(tmp_path):
    run = _run(tmp_path, PLAN, SCENE, [0, 1, 2])
    here = assess(run, engine=InProcess())
    seen = []
    with DaskCluster(workers=2) as engine:
        assert engine.workers == 2
        there = assess(run, progress=seen.append, engine=engine)
    assert [w.constellation for w in there] == [0, 1, 2] == [w.constellation for w in seen]
    for a, b in zip(here, there):
        _same(a, b)


@pytest.mark.timeout(240)
def test_the_scene_models_buildings_judged_on_a_cluster_score_as_in_one_process(tmp_path):
    """The paper-like scene's two buildings (a wall of each), each one task."""
    from ground_station.planning.planner import make_plan
    from protocol.scene import load_scene
    scene = load_scene("scenes/paper.yaml")
    plan = make_plan(scene)
    here_run, there_run = (_run(tmp_path / side, plan, scene, [0, 4]) for side in ("here", "there"))
    here = assess_run(here_run, engine=InProcess())
    with DaskCluster(workers=2) as engine:
        there = assess_run(there_run, engine=engine)
    assert here.model.to_doc() == there.model.to_doc()
    assert len(set(here.model.building.tolist())) == 2, "both buildings judged"
    ply = lambda run: np.sort(read_ply_xyz(run / "model" / "scene.ply"), axis=0)
    assert np.array_equal(ply(here_run), ply(there_run))


@pytest.mark.timeout(120)
def test_a_corrupt_image_is_named_from_the_worker_that_read_it(tmp_path):
    run = _run(tmp_path, PLAN, SCENE, [0])
    (run / "captures" / "c0_uav2.png").write_bytes(b"not a png")
    with DaskCluster(workers=1) as engine, pytest.raises(RunError, match=r"c0_uav2\.png: not a readable image"):
        assess(run, engine=engine)


@pytest.mark.timeout(60)
def test_a_scheduler_that_does_not_answer_is_a_clear_error_within_the_timeout():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(RunError, match=rf"scheduler tcp://127.0.0.1:{port} did not answer within 2 s"):
        DaskCluster(f"tcp://127.0.0.1:{port}", timeout_s=2.0)
    assert time.monotonic() - t0 < 10


def test_auto_works_here_for_a_few_constellations_or_on_two_cores():
    assert isinstance(engine_for("auto", 3), InProcess) and not isinstance(engine_for("auto", 3), DaskCluster)
    assert type(engine_for("auto", 100, workers=2)) is InProcess
    assert type(engine_for("none", 1000)) is InProcess
