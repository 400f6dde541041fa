"""Relative position from rendered downward frames with known truth."""
import numpy as np
import pytest

from protocol.downward_camera import DownwardCamera
from simulator.camera import GroundRenderer
from uav_agent.relative_pose import _epipolar_cost, _epipolar_costs, _turned, extract, match, relative_position

pytestmark = pytest.mark.unit

CAM = DownwardCamera()


@pytest.fixture(scope="module")
def renderer():
    return GroundRenderer(CAM)


def fix_for(renderer, pl, off, el, ef, rng, att_noise_deg=0.05, range_noise_m=0.05):
    pf = pl + off
    a, b = match(extract(renderer.render(pl, el)), extract(renderer.render(pf, ef)))
    noisy = lambda e: e + np.radians(att_noise_deg) * rng.standard_normal(3)
    return relative_position(CAM, a, b, noisy(el), noisy(ef), float(np.linalg.norm(off)) +
                             range_noise_m * rng.standard_normal())


def test_relative_position_error_within_bound_across_baselines_and_attitudes(renderer):
    rng = np.random.default_rng(3)
    errors = []
    for baseline in (2.0, 5.0, 10.0, 15.0, 20.0):
        for _ in range(4):
            pl = np.array([*rng.uniform(-200, 200, 2), -50.0])
            ang = rng.uniform(0, 2 * np.pi)
            off = np.array([baseline * np.cos(ang), baseline * np.sin(ang), rng.uniform(-0.3, 0.3)])
            el = np.radians([*rng.uniform(-4, 4, 2), rng.uniform(0, 360)])
            ef = el + np.radians([*rng.uniform(-3, 3, 2), rng.uniform(-3, 3)])
            fix = fix_for(renderer, pl, off, el, ef, rng)
            assert fix.valid, fix.reason
            errors.append(np.linalg.norm(fix.rel_ned_m[:2] - off[:2]))
    errors = np.array(errors)
    assert np.sqrt(np.mean(errors ** 2)) < 0.15 and errors.max() < 0.35


def test_the_relative_heading_comes_from_the_images(renderer):
    """At a short baseline a heading error of 2 deg between the two autopilots tilts
    the direction by tens of degrees; the images show the error and the fix keeps
    its accuracy, up to 10 deg; beyond, the misfit rejects the fix."""
    pl, off = np.array([40.0, -30.0, -50.0]), np.array([-1.14, 2.02, -0.63])   # a hold of a mission
    el, ef = np.radians([0.2, 0.1, -150.0]), np.radians([-0.3, -0.1, -150.0])
    a, b = match(extract(renderer.render(pl, el)), extract(renderer.render(pl + off, ef)))
    turn = lambda e, deg: e + np.radians([0.0, 0.0, deg])      # the two headings err either way
    fix_with = lambda heading_deg, **kw: relative_position(CAM, a, b, turn(el, -heading_deg / 2),
                                                          turn(ef, heading_deg / 2), float(np.linalg.norm(off)), **kw)
    error = lambda fix: np.linalg.norm(fix.rel_ned_m[:2] - off[:2])
    given = fix_with(2.0, refine_yaw=False)
    assert not given.valid or error(given) > 0.5
    for heading_deg in (2.0, -8.0):
        fix = fix_with(heading_deg)
        assert fix.valid and abs(fix.yaw_correction_deg + heading_deg) < 0.1 and error(fix) < 0.1
    far_off = fix_with(25.0)
    assert not far_off.valid and "misfit" in far_off.reason


def test_degenerate_cases_are_rejected(renderer):
    rng = np.random.default_rng(4)
    pl, level = np.array([10.0, 20.0, -50.0]), np.zeros(3)
    blank = np.full((CAM.height_px, CAM.width_px), 128, np.uint8)
    a, b = match(extract(blank), extract(renderer.render(pl, level)))
    assert not relative_position(CAM, a, b, level, level, 5.0).valid          # too few matches
    far = fix_for(renderer, pl, np.array([120.0, 0.0, 0.0]), level, level, rng)
    assert not far.valid                                                       # no overlap
    near = fix_for(renderer, pl, np.array([0.2, 0.1, 0.0]), level, level, rng, range_noise_m=0.0)
    assert not near.valid and "baseline" in near.reason                        # near-zero baseline
    ok = fix_for(renderer, pl, np.array([6.0, 0.0, 0.0]), level, level, rng)
    assert ok.valid                          # jumps: tests/test_relative_fusion.py (the filter's gate)


def test_the_heading_search_costs_all_turns_at_once_as_one_at_a_time():
    rng = np.random.default_rng(4)
    unit = lambda v: v / np.linalg.norm(v, axis=1, keepdims=True)
    r1, r2 = unit(rng.normal(size=(200, 3)) + [0, 0, 3]), unit(rng.normal(size=(200, 3)) + [0, 0, 3])
    yaws = np.radians(np.arange(-10.0, 10.5, 1.0))
    one_by_one = [_epipolar_cost(np.cross(r1, _turned(r2, y))) for y in yaws]
    assert np.allclose(_epipolar_costs(r1, r2, yaws), one_by_one, rtol=1e-9, atol=1e-15)
