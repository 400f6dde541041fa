"""ground_station/planning/leg_check.py: every smooth leg checked as the agents fly it."""
import math

import numpy as np
import pytest

from protocol.transition import Transition

pytestmark = pytest.mark.unit


def _constellation(cid, lead, offset, yaw_deg):
    from types import SimpleNamespace as NS
    return NS(id=cid, poses=(NS(north_m=lead[0], east_m=lead[1], yaw_deg=yaw_deg),
                             NS(north_m=lead[0] + offset[0], east_m=lead[1] + offset[1], yaw_deg=yaw_deg)))


@pytest.mark.parametrize("baseline_m", [18.0, 20.0])
def test_a_long_turning_baseline_gets_intermediate_formations(baseline_m):
    """Near b_max, a baseline that turns 90 deg with the headings passes offsets
    diagonal to the cameras: the direct blend drops under the planned 55 %; the
    planner shortens the baseline mid-leg just enough, never under b_min, and the
    leg's ends stay the constellations'."""
    from ground_station.planning.leg_check import PLANNED_OVERLAP, check_legs
    from protocol.downward_camera import DownwardCamera
    from protocol.plan import TransitionLimits
    cam = DownwardCamera(640, 480, 60.0)
    steps = [_constellation(1, (0.0, 0.0), (0.0, baseline_m), 0.0),
             _constellation(2, (30.0, 30.0), (baseline_m, 0.0), 90.0)]
    start = np.array([[0.0, 0.0], [0.0, baseline_m]])
    direct = Transition.plan(0.0, (0, 0), (30, 30), (0, baseline_m), (baseline_m, 0), (0, 0),
                             (math.pi / 2, math.pi / 2), 4.5, 1.2, math.radians(30.0))
    from ground_station.planning.leg_check import _check
    assert _check(2, direct, cam, 50.0).min_overlap < PLANNED_OVERLAP
    leg = check_legs(start, steps, cam, 50.0, TransitionLimits(), min_separation_m=2.0)[1]
    assert leg.baseline_dip > 0 and leg.min_overlap >= PLANNED_OVERLAP and leg.min_separation_m >= 2.0
    dipped = Transition.plan(0.0, (0, 0), (30, 30), (0, baseline_m), (baseline_m, 0), (0, 0),
                             (math.pi / 2, math.pi / 2), 4.5, 1.2, math.radians(30.0), leg.baseline_dip)
    ends = dipped.sample(np.array([0.0, dipped.duration_s]))["offset"]
    assert np.allclose(ends, [[0.0, baseline_m], [baseline_m, 0.0]], atol=1e-9)
    assert dipped.duration_s >= direct.duration_s - 1e-9, "the follower's longer path paces the leg"


def test_planned_legs_keep_the_downward_cameras_overlapping():
    from conftest import DATA

    from ground_station.planning.planner import make_plan
    from protocol.scene import load_scene
    plan = make_plan(load_scene(str(DATA / "one_building.yaml")))
    assert [leg.to for leg in plan.legs] == list(plan.order)
    assert min(leg.min_overlap for leg in plan.legs) >= 0.5
    assert plan.min_leg_separation_m >= plan.limits.b_min_m - 1e-6
