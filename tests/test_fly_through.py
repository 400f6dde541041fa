"""ground_station/planning/fly_through.py: where a team passes at speed, and how fast."""
import math
from dataclasses import replace

import pytest
from conftest import DATA

from ground_station.planning import fly_through
from ground_station.planning.planner import make_plan
from protocol.errors import PlanError
from protocol.plan import parse_plan
from protocol.scene import load_scene

pytestmark = pytest.mark.unit

LONG_WALL = load_scene(DATA / "long_wall.yaml")


def test_the_middle_constellations_of_a_long_wall_are_passed_at_speed_and_the_corners_at_rest():
    plan = make_plan(LONG_WALL)
    speeds = {leg.to: leg.pass_speed_m_s for leg in plan.legs}
    order = plan.teams[0].order
    fast = [c for c in order if speeds[c] > 0]
    assert len(fast) == 2 and all(0 < order.index(c) < len(order) - 1 for c in fast)
    for c in fast:                                     # in line with the ones before and after it
        i = order.index(c)
        a, b, n = (plan.constellation(order[j]).poses[0].ne for j in (i - 1, i, i + 1))
        cross = (b - a)[0] * (n - b)[1] - (b - a)[1] * (n - b)[0]
        assert abs(cross) < 1e-6 * max(1.0, abs((b - a) @ (n - b)))
    assert speeds[order[-1]] == 0.0, "the last one: the team stops (and goes home)"
    again = parse_plan(plan.to_doc())
    assert again.capture == plan.capture and [leg.pass_speed_m_s for leg in again.legs] == list(speeds.values())


def test_the_pass_is_no_faster_than_the_exposure_blurs_half_a_pixel():
    plan = make_plan(LONG_WALL)
    limit = fly_through.pass_speed_limit_m_s(plan)
    blur_bound = fly_through.BLUR_MAX_PX / fly_through.blur_px(1.0, plan.capture.exposure_ms, plan.camera,
                                                               plan.limits.d_min_m)
    assert limit == pytest.approx(min(plan.capture.pass_speed_m_s, plan.transition.speed_m_s, blur_bound))
    assert fly_through.blur_px(limit, plan.capture.exposure_ms, plan.camera, plan.limits.d_min_m) \
        <= fly_through.BLUR_MAX_PX + 1e-9
    slow = make_plan(replace(LONG_WALL, capture=replace(LONG_WALL.capture, exposure_ms=10.0)))
    assert 0 < fly_through.pass_speed_limit_m_s(slow) < limit / 5
    assert max(leg.pass_speed_m_s for leg in slow.legs) == pytest.approx(fly_through.pass_speed_limit_m_s(slow),
                                                                         abs=1e-3)


def test_a_hold_plan_has_no_pass_and_a_fly_through_needs_smooth_transitions():
    held = make_plan(LONG_WALL.with_capture_mode("hold"))
    assert all(leg.pass_speed_m_s == 0.0 for leg in held.legs) and "capture" not in held.to_doc()
    with pytest.raises(PlanError, match="fly_through needs smooth transitions"):
        make_plan(LONG_WALL, transitions="paper")


def test_a_blur_is_speed_times_exposure_over_the_ground_sample():
    plan = make_plan(LONG_WALL)
    cam = plan.camera
    focal_px = cam.resolution_px / (2 * math.tan(math.radians(cam.aperture_deg) / 2))
    assert fly_through.blur_px(3.0, 1.0, cam, 20.0) == pytest.approx(3.0 * 1e-3 * focal_px / 20.0)


def test_a_passing_team_is_judged_on_moving_together_and_its_images_within_2_ms():
    from ground_station.reports.run_report import CaptureVerdict, _tolerance_problems
    v = CaptureVerdict(0, 0, 10.0, 0.0, 0.05, 0.3, 0.3, (3.0, 3.02), (1.0, 1.0), True, velocity_spread_m_s=0.04)
    assert _tolerance_problems(v, fly_through=True) == []
    assert _tolerance_problems(v) == ["moving at 3.02 m/s"], "holding: the team must be still"
    late = replace(v, sync_s=0.004, velocity_spread_m_s=0.15)
    assert _tolerance_problems(late, fly_through=True) == ["captures 4 ms apart", "velocities 0.15 m/s apart"]
    assert _tolerance_problems(replace(v, speeds_m_s=(0.0, 0.0), sync_s=0.004)) == [], "holding: 0.1 s of sync"
