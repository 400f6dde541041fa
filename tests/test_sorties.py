"""Missions longer than a battery: sorties with a swap between them, a low battery in
flight, and missions that go on from the ground station's record after restarts.
Lockstep, judged from the simulator's ground truth."""
import contextlib
import json
import math
import subprocess
import time

import pytest
from conftest import DATA, exe, succeeds, wait_for

from ground_station.operations.commands import GroundStation, new_mission_id
from ground_station.planning.planner import make_plan
from ground_station.operations.record import MissionRecord
from ground_station.reports.run_report import summarize
from protocol.bus import Bus, ZenohOptions, zenoh_config
from protocol.keys import Keys
from protocol.messages import MissionEvent
from protocol.scene import load_scene
from test_faults import rows
from test_sortie_plan import priced_by_time_in_the_wind

pytestmark = pytest.mark.mission

SORTIES = str(DATA / "one_building_sorties.yaml")     # endurance 120 s: two sorties
ONE = str(DATA / "one_building.yaml")
AGENT_OPTIONS = ["--relloc", "off"]


class Station:
    """A ground station: its own bus, its record, the events it hears."""

    def __init__(self, stack, record_path):
        self.bus = Bus(zenoh_config(ZenohOptions(connect=(stack.endpoint,))))
        self.gs = GroundStation(self.bus, Keys(stack.fleet))
        self.record = MissionRecord(record_path)
        self.events: list[MissionEvent] = []
        self.closed = False
        self.sim_t_s = 0.0                       # the simulated time the agents last reported
        self.gs.follow(self._on_event, lambda st: setattr(self, "sim_t_s", max(self.sim_t_s, st.t_s)))

    def _on_event(self, e: MissionEvent) -> None:
        self.events.append(e)
        self.record.add_event(e)

    def fly(self, plan, mission: str, uavs=(1, 2)) -> None:
        """Upload (with what the record holds of this mission) and start."""
        held = self.record.held(mission)
        assert wait_for(lambda: succeeds(lambda: self.gs.upload(plan, mission, timeout_s=2.0, captured=held)),
                        60.0, 0.5)
        self.record.new_mission(mission, plan.scene, len(plan.constellations), plan.to_json())
        self.gs.command("start", mission, list(uavs))

    def seen(self, kind: str, uavs=(1, 2), after_s: float = -1.0) -> bool:
        return {e.uav_id for e in self.events if e.kind == kind and e.t_s > after_s} >= set(uavs)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.bus.close()
            self.record.close()


@pytest.fixture
def station(stack, tmp_path):
    """Opens ground stations on the stack's record; those still open at the end are
    closed (an open zenoh session would keep the test process from exiting)."""
    opened: list[Station] = []

    def open_one() -> Station:
        opened.append(Station(stack, tmp_path / "record.sqlite"))
        return opened[-1]
    yield open_one
    for s in opened:
        with contextlib.suppress(Exception):
            s.close()


def _flying(stack, scene: str, sim_args=()) -> tuple:
    """Router, lockstep simulator and a pair's agents (exact GNSS, no relative
    localization: the sorties are the question here, tests/test_faults.py kills agents
    that localise); the plan of ``scene`` in the run folder and a new mission id."""
    stack.start_router()
    stack.start_sim(scene, ["--no-capture-images", "--lockstep", "--no-gnss-error", *sim_args])
    stack.start_agent(1, "leader", AGENT_OPTIONS)
    stack.start_agent(2, "follower", AGENT_OPTIONS)
    plan = make_plan(load_scene(scene))
    (stack.out_dir / "plan.json").write_text(plan.to_json())
    return plan, new_mission_id(plan)


def _captured_once_each(stack, plan) -> None:
    caps = rows(stack.out_dir / "captures.csv")
    for uav in ("1", "2"):
        assert sorted(int(c["constellation"]) for c in caps if c["uav"] == uav) == sorted(plan.order), \
            "every constellation captured once by each UAV"


@pytest.mark.timeout(420)
def test_two_sorties_a_battery_swap_a_ground_station_restart_and_both_agents_killed_mid_leg(stack, station):
    """The first sortie flown and landed; the ground station goes down between the
    sorties and a new one goes on from the record after the swap. In the second sortie
    both agents are killed mid-leg and restarted: uploaded again with what the record
    holds, they capture nothing twice (and if the restart's hover took what the last leg
    needed, the team comes home early and flies the rest as a third sortie)."""
    plan, mission = _flying(stack, SORTIES)
    assert len(plan.teams[0].sorties) == 2
    first = station()
    first.fly(plan, mission)
    assert wait_for(lambda: first.seen("sortie_complete"), 150.0, 0.2), "both home and landed"
    held = first.record.held(mission)
    assert held == set(plan.teams[0].sorties[0]), "the record holds the first sortie's captures"
    first.close()                                     # the ground station goes down between the sorties
    second = station()
    assert second.record.mission(mission).state == "landed"
    second.gs.swap_batteries([1, 2])
    second.fly(plan, mission)
    third = lambda: [e for e in second.events if e.kind == "capture" and e.uav_id == 2
                     and e.constellation in plan.teams[0].sorties[1]][:1]
    assert wait_for(third, 150.0, 0.05)
    assert wait_for(lambda: second.sim_t_s >= third()[0].t_s + 2.0, 30.0, 0.02)   # mid-leg to the last
    stack.kill("agent1")
    stack.kill("agent2")
    assert len(second.record.held(mission)) == 3
    time.sleep(2.0)
    stack.start_agent(1, "leader", AGENT_OPTIONS)
    stack.start_agent(2, "follower", AGENT_OPTIONS)
    second.fly(plan, mission)
    killed_t = third()[0].t_s
    complete = lambda: second.seen("mission_complete", (1,))
    assert wait_for(lambda: second.seen("sortie_complete", after_s=killed_t), 200.0, 0.2), \
        [(e.uav_id, e.kind, e.detail) for e in second.events]
    if not complete():
        # the hover while the agents restarted took what the last leg needed: home early, as
        # the leader's battery rule says, and the rest is a third sortie
        assert any(e.kind == "battery_low" and e.t_s > killed_t for e in second.events)
        landed_t = max(e.t_s for e in second.events if e.kind == "sortie_complete")
        second.gs.swap_batteries([1, 2])
        second.fly(plan, mission)
        assert wait_for(lambda: complete() and second.seen("sortie_complete", after_s=landed_t), 200.0, 0.2), \
            [(e.uav_id, e.kind, e.detail) for e in second.events]
    time.sleep(1.0)
    stack.stop("sim")
    second.close()
    _captured_once_each(stack, plan)
    summary, verdicts = summarize(stack.out_dir, gnss_error=False)
    assert summary["captures_within_tolerance"] == len(plan.constellations), [v.problems for v in verdicts]
    flights = [f["captures"] for f in summary["flights"]]
    planned = [list(s) for s in plan.teams[0].sorties]
    assert flights[0] == planned[0] and sum(flights, []) == sum(planned, []), \
        f"a landing between the sorties, and the second flown in order: {flights}"
    assert summary["battery_above_reserve"], summary["battery_min_pct"]


@pytest.mark.timeout(300)
def test_a_low_battery_in_flight_sends_the_team_home_and_the_record_stays_whole(stack, station):
    """The mission was planned for one flight, but the packs were 80 % charged: the leader
    sees its battery will only just last the way home and ends the sortie early (going on
    from the record after it: the test above)."""
    plan, mission = _flying(stack, ONE, ["--battery-endurance", "150", "--battery-charge", "0.8"])
    station = station()
    station.fly(plan, mission)
    assert wait_for(lambda: station.seen("sortie_complete"), 150.0, 0.2), "home and landed on the warning"
    assert any(e.kind == "battery_low" for e in station.events)
    held = station.record.held(mission)
    assert 0 < len(held) < 4 and station.record.integrity() == "ok"
    assert station.record.mission(mission).state == "landed"
    time.sleep(1.0)
    stack.stop("sim")
    station.close()
    summary, _ = summarize(stack.out_dir, gnss_error=False)
    assert [f["captures"] for f in summary["flights"]] == [sorted(held, key=plan.order.index)], "landed once"
    assert min(summary["battery_min_pct"].values()) > 7.0, "home before the autopilot's critical level"



WINDY = DATA / "upwind_building.yaml"        # 140 m out into 8 m/s of wind, a 225 s pack


@pytest.mark.timeout(260)
def test_sorties_planned_by_energy_in_8_m_s_of_wind_land_above_the_reserve_as_planned(tmp_path):
    """The plan by time flies the building in one sortie that, priced in the wind, lands
    below the 20 % reserve; the plan by energy cuts two, and both are flown as planned
    (no early return), each within 10 % of its predicted energy, every pack above the reserve.
    Flown with exact GNSS and no relative localization: the energy is the question here."""
    scene = load_scene(WINDY)
    priced, by_time = priced_by_time_in_the_wind(scene)
    assert len(by_time.teams[0].sorties) == 1 and max(priced) > 80.0
    plan = make_plan(scene)
    team = plan.teams[0]
    assert len(team.sorties) == 2 and max(team.sortie_energy_pct) < 80.0
    run = tmp_path / "run"
    r = subprocess.run([exe("mc-demo"), "--scene", str(WINDY), "--out", str(run), "--lockstep", "--gnss-error", "off",
                        "--capture-images", "off", "--relloc", "off", "--fleet", f"wind{time.monotonic_ns() % 100000}",
                        "--timeout", "220"],
                       capture_output=True, text=True, timeout=250, start_new_session=True)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["battery_above_reserve"], summary["battery_min_pct"]
    flights = summary["flights"]
    assert [sorted(f["captures"]) for f in flights] == [sorted(s) for s in team.sorties], "flown as planned"
    for f, planned in zip(flights, team.sortie_energy_pct):
        assert planned == pytest.approx(f["battery_used_pct"], rel=0.10), f"sortie {f['flight']}"
    caps = rows(run / "captures.csv")
    for uav in ("1", "2"):
        assert sorted(int(c["constellation"]) for c in caps if c["uav"] == uav) == sorted(plan.order)


@pytest.mark.timeout(300)
def test_a_leader_whose_follower_is_lost_goes_home_alone_above_it_when_its_battery_runs_short(stack, station):
    """The follower's agent killed after the first capture and not restarted: its
    autopilot holds it where it stopped, and the leader holds for it, until its own
    battery only just lasts the way home. Then the autopilot's return (RTL) takes the
    leader home alone: it climbs over its follower first, flies home and lands, above
    the autopilot's critical level. Judged by truth."""
    plan, mission = _flying(stack, ONE, ["--battery-endurance", "150", "--battery-charge", "0.8"])
    station = station()
    station.fly(plan, mission)
    assert wait_for(lambda: station.seen("capture", (1, 2)), 150.0, 0.05)
    stack.kill("agent2")
    assert wait_for(lambda: station.seen("sortie_complete", (1,)), 150.0, 0.2), \
        [(e.uav_id, e.kind, e.detail) for e in station.events]
    alone = [e for e in station.events if e.kind == "battery_low" and "home alone" in e.detail]
    assert alone and alone[0].uav_id == 1, [(e.uav_id, e.kind, e.detail) for e in station.events]
    assert station.record.integrity() == "ok"
    time.sleep(1.0)
    stack.stop("sim")
    truth = [r for r in rows(stack.out_dir / "truth.csv") if float(r["t_s"]) >= alone[0].t_s]
    lead = [r for r in truth if r["uav"] == "1"]
    fol = {r["t_s"]: r for r in truth if r["uav"] == "2"}
    height = lambda r: -float(r["down_m"])
    held_at = height(fol[lead[0]["t_s"]])        # later its own autopilot may return it (its battery's failsafe)
    assert max(map(height, lead)) >= held_at + 4.0, "over its follower"
    gap = min(math.dist([float(r[k]) for k in ("north_m", "east_m", "down_m")],
                        [float(fol[r["t_s"]][k]) for k in ("north_m", "east_m", "down_m")])
              for r in lead if r["t_s"] in fol)
    assert gap > 3.0, f"{gap:.2f} m from its follower on the way"
    end = lead[-1]
    assert math.hypot(float(end["north_m"]), float(end["east_m"])) < 1.5 and height(end) < 0.3, "home and down"
    summary, _ = summarize(stack.out_dir, gnss_error=False)
    assert summary["battery_min_pct"]["1"] > 7.0, "home before the autopilot's critical level"
