"""ground_station/planning/team_timeline.py: every UAV's planned motion, and teams kept apart."""
import numpy as np
import pytest

from ground_station.planning.team_timeline import CAPTURE_S, closest_approach, separate, team_track
from protocol.errors import PlanningError
from protocol.plan import Constellation, Pose, TransitionLimits

pytestmark = pytest.mark.unit


def _pair(cid, north, east, baseline=4.0):
    return Constellation(cid, cid, (Pose(north, east, 0.0), Pose(north, east + baseline, 0.0)), baseline, 20.0,
                         0, 0, 0)


def test_a_team_track_flies_each_leg_then_holds_for_the_capture():
    tr = team_track([[0, 0], [0, 4]], [_pair(0, 40, 0)], TransitionLimits(), {})
    assert tr.leg_start_s == (0.0,)
    leg_s = tr.done_s[0] - CAPTURE_S
    assert np.allclose(tr.at(np.array([0.0]))[0], [[0, 0], [0, 4]])
    assert np.allclose(tr.at(np.array([leg_s, tr.end_s + 50]))[:, 0], [[40, 0], [40, 0]])
    waited = team_track([[0, 0], [0, 4]], [_pair(0, 40, 0)], TransitionLimits(), {0: 5.0})
    assert waited.leg_start_s == (5.0,) and waited.end_s == pytest.approx(tr.end_s + 5.0)


def test_crossing_teams_get_a_wait_that_keeps_them_apart():
    """Team 0 flies north along east = 0, team 1 crosses it flying east: without a wait they meet."""
    starts = [np.array([[0.0, 0.0], [0.0, 4.0]]), np.array([[40.0, -40.0], [40.0, -36.0]])]
    steps = [[_pair(0, 80, 0), _pair(1, 120, 0)], [_pair(2, 40, 40)]]
    plain = [team_track(s, st, TransitionLimits(), {}) for s, st in zip(starts, steps)]
    assert closest_approach(plain).distance_m < 10.0
    waits, tracks, waits_for = separate(starts, steps, TransitionLimits(), 10.0)
    assert sum(sum(w.values()) for w in waits) > 0
    assert closest_approach(tracks).distance_m >= 10.0
    for team, (w, why) in enumerate(zip(waits, waits_for)):
        ids = {c.id for c in steps[1 - team]}
        assert set(why) <= set(w) and all(other == 1 - team and cid in ids for other, cid in why.values()), \
            "each wait names the other team's constellation it is for"
    assert any(waits_for)


def test_teams_that_start_too_close_are_told_to_move_apart():
    starts = [np.array([[0.0, 0.0], [0.0, 4.0]]), np.array([[0.0, 8.0], [0.0, 12.0]])]
    with pytest.raises(PlanningError, match="teams 0 and 1 start 4.0 m apart"):
        separate(starts, [[_pair(0, 40, 0)], [_pair(1, 40, 60)]], TransitionLimits(), 10.0)


def test_a_team_on_its_pads_between_sorties_or_before_its_first_leg_is_no_ones_neighbour():
    """The soak's planner failed 1 run in 6 ("waiting does not part them"): a team flew
    past the other's pads while that one was down for its swap and its wait, and more
    waiting kept the one on its pads there all the longer. Down, it is no one's
    neighbour; in the air over them, it is."""
    from ground_station.planning.team_timeline import GroundTime, team_legs, track_of
    start = np.array([[0.0, 0.0], [0.0, 4.0]])
    steps = [_pair(0, 40, 0), _pair(1, 80, 0)]
    ground = GroundTime(landing_s=20.0, on_pads_s=30.0, takeoff_s=10.0)
    legs = team_legs(start, steps, TransitionLimits(), frozenset({1}), ground)
    tr = track_of(start, legs, {1: 25.0})
    (down, up), = tr.on_pads
    assert up - down == pytest.approx(30.0 + 25.0), "the swap and the wait on the pads"
    home_s = down - 20.0
    assert np.allclose(tr.at(np.array([home_s + 10.0]))[0], start), "landing: over its pads"
    assert np.isnan(tr.at(np.array([down + 1.0, up - 1.0]))).all(), "down: no one's neighbour"
    assert np.allclose(tr.at(np.array([up + 5.0]))[0], start), "taking off: over them again"
    first = track_of(start, legs[:1], {0: 12.0})
    assert first.on_pads == ((0.0, 12.0),) and np.isnan(first.at(np.array([6.0]))).all(), \
        "the mission's first wait, on the ground"


def test_a_team_in_the_way_of_one_flying_home_to_swap_waits_until_it_is_down_not_until_its_next_capture():
    """The soak: a team waited 3-4 minutes in the air, its battery spent hovering, for
    another to fly home, swap its packs, take off and capture its next constellation.
    It is out of the way once it is down."""
    from ground_station.planning.team_timeline import GroundTime, team_legs, track_of
    start = np.array([[0.0, 0.0], [0.0, 4.0]])
    ground = GroundTime(landing_s=20.0, on_pads_s=120.0, takeoff_s=10.0)
    legs = team_legs(start, [_pair(0, 40, 0), _pair(1, 80, 0)], TransitionLimits(), frozenset({1}), ground)
    tr = track_of(start, legs, {})
    (down, up), = tr.on_pads
    assert tr.clear_s(1, down - 30.0) == pytest.approx(down), "flying home: clear once down"
    assert tr.clear_s(1, up + 1.0) == pytest.approx(tr.done_s[1]), "flying out again: once its capture is done"
    assert tr.clear_s(0, 1.0) == pytest.approx(tr.done_s[0]) and tr.clear_s(-1, 0.0) == 0.0
