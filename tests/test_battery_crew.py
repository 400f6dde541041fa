"""ground_station/operations/battery_crew.py: swaps and starts from events, and from the
agents' statuses when the events were missed (a crew started after them)."""
from dataclasses import replace

import pytest
from conftest import DATA
from test_live_view import _event, _status

from ground_station.operations.battery_crew import BatteryCrew
from ground_station.planning.planner import make_plan
from protocol.messages import Phase
from protocol.scene import load_scene

pytestmark = pytest.mark.unit
PLAN = make_plan(load_scene(DATA / "one_building_sorties.yaml"))      # two sorties, a 10 s swap


class Ground:
    """The ground station's two calls, noted."""

    def __init__(self) -> None:
        self.calls = []

    def swap_batteries(self, uavs) -> None:
        self.calls.append(("swap", tuple(uavs)))

    def command(self, name, mission, uavs) -> None:
        self.calls.append((name, tuple(uavs)))


def _landed(uav: int, t: float):
    return replace(_status(uav), phase=Phase.LANDED, t_s=t)


def test_a_team_home_is_swapped_after_swap_s_and_started_once():
    gs = Ground()
    crew = BatteryCrew(gs, PLAN, "m1", say=lambda *a, **k: None)
    first = PLAN.teams[0].sorties[0]
    crew.on_event(replace(_event("capture", 1, first[0]), mission_id="m1"))
    for uav in (1, 2):
        crew.on_event(_event("sortie_complete", uav, t=100.0))
    crew.on_status(_landed(1, 105.0))
    crew.work()
    assert gs.calls == [], "not before the swap time"
    crew.on_status(_landed(1, 110.5))
    crew.work()
    assert gs.calls == [("swap", (1, 2)), ("start", (1, 2))]
    for t in (111.0, 113.0):                       # statuses from before the take-off still say landed
        crew.on_status(_landed(1, t))
        crew.on_status(_landed(2, t))
    crew.on_status(replace(_status(1), t_s=140.0))
    crew.work()
    assert len(gs.calls) == 2, "started once"


def test_a_crew_that_missed_the_landing_swaps_from_the_statuses_and_the_record():
    gs = Ground()
    crew = BatteryCrew(gs, PLAN, "m1", say=lambda *a, **k: None)
    crew.restore(PLAN.teams[0].sorties[0])
    crew.on_status(_landed(1, 200.0))
    crew.on_status(_landed(2, 200.5))
    crew.on_status(_landed(1, 211.0))
    crew.work()
    assert gs.calls == [("swap", (1, 2)), ("start", (1, 2))]
    done = BatteryCrew(Ground(), PLAN, "m1", say=lambda *a, **k: None)
    done.restore(PLAN.teams[0].order)
    for uav in (1, 2):
        done.on_status(_landed(uav, 300.0))
    done.on_status(_landed(1, 400.0))
    done.work()
    assert done.gs.calls == [], "nothing left to fly"


def test_a_team_seen_flying_again_is_not_swapped():
    gs = Ground()
    crew = BatteryCrew(gs, PLAN, "m1", say=lambda *a, **k: None)
    for uav in (1, 2):
        crew.on_status(_landed(uav, 50.0))               # a crew that came up while the team was still down
        crew.on_status(replace(_status(uav), t_s=58.0))  # ... and then took off (another crew started it)
    crew.on_status(replace(_status(1), t_s=90.0))
    crew.work()
    assert gs.calls == []


def test_a_team_whose_sorties_capture_nothing_is_given_up_after_two():
    """Sorties that go home before their first capture (out of a pack's reach in the wind):
    the first is followed by another, the second such in a row is not, and the crew says why."""
    gs, said = Ground(), []
    crew = BatteryCrew(gs, PLAN, "m1", say=lambda *a, **k: said.append(a[0]))
    first = PLAN.teams[0].order[0]
    for t in (100.0, 200.0, 300.0):
        for uav in (1, 2):
            crew.on_event(_event("sortie_complete", uav, t=t))
        crew.on_status(_landed(1, t + 20.0))
        crew.work()
        assert len(gs.calls) == 2, "started again after the first, not after the second"
    assert list(crew.given_up) == [0] and crew.done()
    assert f"constellation {first} is out of a pack's reach" in crew.given_up[0] and crew.given_up[0] in said[-1]


def test_a_sortie_that_captures_something_resets_the_count():
    gs = Ground()
    crew = BatteryCrew(gs, PLAN, "m1", say=lambda *a, **k: None)
    order = PLAN.teams[0].order
    for t, capture in ((100.0, None), (200.0, order[0]), (300.0, None)):
        if capture is not None:
            crew.on_event(replace(_event("capture", 1, capture), mission_id="m1"))
        for uav in (1, 2):
            crew.on_event(_event("sortie_complete", uav, t=t))
        crew.on_status(_landed(1, t + 20.0))
        crew.work()
    assert len(gs.calls) == 6 and not crew.given_up and not crew.done()


def test_the_lowest_pack_is_the_lowest_in_flight_not_on_the_ground_waiting_for_its_swap():
    """Two flights with a minute on the ground between them: the pack drains on (the
    avionics) until its swap, below the reserve, but it flies no more; the report's
    lowest is the lowest from each take-off to just after each touchdown."""
    import numpy as np
    from ground_station.reports.run_report import Track
    from ground_station.reports.sortie_report import battery_summary
    t = np.arange(0.0, 300.0, 0.5)
    up = ((t > 10) & (t < 120)) | ((t > 200) & (t < 290))
    pos = np.zeros((len(t), 3))
    pos[up, 2] = -30.0
    every = {u: Track(t, pos, np.zeros_like(pos), np.zeros_like(pos)) for u in PLAN.uavs}
    first = 100.0 - 0.6 * np.minimum(t, 125.0) - 0.1 * np.clip(t - 125.0, 0.0, None)   # 25 % 5 s after touchdown
    pct = np.where(t < 195, first, 100.0 - 0.6 * np.clip(t - 200.0, 0.0, None))      # 18 % at the swap
    battery = {"t_s": np.tile(t, 2), "uav": np.repeat([1.0, 2.0], len(t)), "remaining_pct": np.tile(pct, 2)}
    summary = battery_summary(PLAN, battery, [], every)
    assert summary["battery_min_pct"] == {"1": 25.0, "2": 25.0}
    assert summary["battery_above_reserve"]


def test_a_flights_charge_used_counts_its_drain_not_the_swap_just_before_its_take_off():
    """Sampled every 2 s, a pack swapped 0.4 s before the take-off: interpolating the
    charge at the take-off would take 8 points off what the flight drew."""
    import numpy as np
    from ground_station.reports.sortie_report import drained_pct
    t = np.arange(0.0, 300.0, 2.0)
    pct = np.where(t < 207.0, 100.0 - 0.3 * t, 100.0 - 0.3 * (t - 207.0))       # swapped at 207 s
    battery = {"t_s": t, "uav": np.ones(len(t)), "remaining_pct": pct}
    assert drained_pct(battery, 1, 207.4 - 15.0, 280.0) == pytest.approx(0.3 * (280.0 - 207.0) + 0.3 * (207.0 - 192.4),
                                                                        abs=0.7)
    assert drained_pct(battery, 1, 210.0, 280.0) == pytest.approx(0.3 * 70.0)
    assert np.isnan(drained_pct(battery, 2, 0.0, 10.0))
