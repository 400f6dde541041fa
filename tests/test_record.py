"""ground_station/operations/record.py: the SQLite mission record, in process."""
import sqlite3

import pytest

from ground_station.operations.record import MissionRecord
from protocol.messages import MissionEvent

pytestmark = pytest.mark.unit


def _event(kind, t_s, uav=1, constellation=-1, step=-1):
    return MissionEvent(mission_id="m1", kind=kind, t_s=t_s, uav_id=uav, step=step, constellation=constellation,
                        detail="")


def test_events_move_the_state_and_captures_are_counted_once(tmp_path):
    rec = MissionRecord(tmp_path / "r.sqlite")
    rec.new_mission("m1", "paper", 3, "{}")
    assert rec.mission("m1").state == "uploaded"
    rec.add_event(_event("started", 1.0))
    for uav in (1, 2):
        rec.add_event(_event("capture", 10.0, uav, constellation=4, step=0))
    rec.add_event(_event("capture", 10.0, 1, constellation=4, step=0))      # again, from an agent's history
    rec.add_event(_event("paused", 11.0))
    assert rec.mission("m1").state == "paused" and rec.mission("m1").captured == 1
    assert rec.captures("m1") == [(4, 1, 10.0), (4, 2, 10.0)]
    assert [e[2] for e in rec.events("m1")] == ["started", "capture", "capture", "paused"]
    rec.add_event(_event("mission_complete", 30.0))
    assert rec.latest_mission().state == "complete" and rec.integrity() == "ok"
    rec.close()


def test_a_reopened_record_finds_the_mission_where_it_was(tmp_path):
    rec = MissionRecord(tmp_path / "r.sqlite")
    rec.new_mission("m1", "paper", 3, '{"plan": 1}')
    rec.add_event(_event("capture", 5.0, constellation=2, step=0))
    rec.close()
    again = MissionRecord(tmp_path / "r.sqlite")
    assert again.mission("m1").captured == 1 and again.plan_json("m1") == '{"plan": 1}'
    again.close()


def test_a_failed_transaction_leaves_nothing_half_written(tmp_path):
    rec = MissionRecord(tmp_path / "r.sqlite")
    rec.new_mission("m1", "paper", 3, "{}")
    with pytest.raises(sqlite3.Error):
        with rec._tx() as db:
            db.execute("INSERT INTO captures VALUES ('m1', 7, 1, 1.0, 0)")
            db.execute("INSERT INTO no_such_table VALUES (1)")
    assert rec.captures("m1") == [] and rec.integrity() == "ok"
    rec.close()


def test_a_mission_of_two_teams_is_complete_when_both_are_and_shows_each_teams_progress(tmp_path):
    from ground_station.planning.planner import make_plan
    from protocol.scene import load_scene
    plan = make_plan(load_scene("scenes/two_teams.yaml"), time_budget_s=0.2)
    rec = MissionRecord(tmp_path / "r.sqlite")
    rec.new_mission("m1", plan.scene, len(plan.constellations), plan.to_json())
    rec.add_event(_event("started", 1.0))
    first = plan.teams[0].order[0]
    for uav in plan.teams[0].uavs:
        rec.add_event(_event("capture", 10.0, uav, constellation=first, step=0))
    assert [(p.team, p.captured, p.constellations) for p in rec.team_progress("m1")] == [
        (0, 1, len(plan.teams[0].order)), (1, 0, len(plan.teams[1].order))]
    rec.add_event(_event("mission_complete", 50.0, uav=plan.teams[0].uavs[0]))
    assert rec.mission("m1").state == "flying", "one team done, the other still flying"
    rec.add_event(_event("mission_complete", 52.0, uav=plan.teams[1].uavs[0]))
    assert rec.mission("m1").state == "complete"
    rec.close()


def test_the_record_holds_a_constellation_once_every_uav_of_its_team_captured_it(tmp_path):
    from conftest import DATA

    from ground_station.planning.planner import make_plan
    from protocol.scene import load_scene
    plan = make_plan(load_scene(DATA / "one_building.yaml"))
    rec = MissionRecord(tmp_path / "r.sqlite")
    rec.new_mission("m1", plan.scene, len(plan.constellations), plan.to_json())
    a, b = plan.order[:2]
    rec.add_event(_event("capture", 10.0, 1, constellation=a, step=0))
    rec.add_event(_event("capture", 10.0, 2, constellation=a, step=0))
    rec.add_event(_event("capture", 20.0, 1, constellation=b, step=1))     # the follower's never came
    assert rec.held("m1") == {a}
    rec.add_event(_event("sortie_complete", 30.0))
    assert rec.mission("m1").state == "landed"
    rec.add_event(_event("started", 40.0))
    assert rec.mission("m1").state == "flying", "the next sortie"
    rec.close()
    old = sqlite3.connect(tmp_path / "old.sqlite")
    old.execute("CREATE TABLE agent_status (id INTEGER PRIMARY KEY, mission_id TEXT, uav INTEGER NOT NULL, t_s REAL, "
                "phase TEXT, mode TEXT, step INTEGER, steps_total INTEGER, north_m REAL, east_m REAL, down_m REAL, "
                "speed_m_s REAL, formation_error_m REAL, link_ok INTEGER, peer_ok INTEGER, localization TEXT, "
                "wall REAL NOT NULL)")
    old.close()
    MissionRecord(tmp_path / "old.sqlite").close()                   # a record from before batteries
    columns = {r[1] for r in sqlite3.connect(tmp_path / "old.sqlite").execute("PRAGMA table_info(agent_status)")}
    assert "battery_pct" in columns
