"""The live view in process: the fleet's frames, the access rules and the actions'
answers (ground_station/operations/fleet_view.py, live_access.py, live_view.py), with
the fleet replaced by a recording stand-in; the real fleet in a real browser is
tests/test_live_view_browser.py."""
from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
from aiohttp.test_utils import TestClient, TestServer

from ground_station.operations.fleet_view import FleetView, time_left_s
from ground_station.operations.live_access import (Access, Token, check_listen, load_tokens, parse_http,
                                                   write_tokens)
from ground_station.operations.live_view import LiveView, Operator
from ground_station.operations.record import MissionRecord, record_in
from protocol.errors import ConfigError, LinkError
from protocol.messages import (AgentStatus, CommandAck, Localization, MissionEvent, Phase, PlanAck, Role,
                               UavState)
from protocol.plan import load_plan

pytestmark = pytest.mark.unit
DATA = Path(__file__).resolve().parent / "data"
PLAN = DATA / "plan_k2_paper.json"


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class FleetStandIn:
    """A GroundStation's calls, recorded; ``refuse``: the agents' answer to a command."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self.refuse = ""

    def command(self, command, mission_id, agents, timeout_s=3.0):
        self.calls.append(("command", command, mission_id, tuple(agents)))
        if self.refuse:
            raise LinkError(f"{command} failed: agent 2 refused {command}: {self.refuse}")
        return {u: CommandAck(uav_id=u, command=command, accepted=True, reason="") for u in agents}

    def upload(self, plan, mission_id, timeout_s=5.0, captured=frozenset()):
        self.calls.append(("upload", mission_id, tuple(plan.uavs)))
        return {u: PlanAck(uav_id=u, mission_id=mission_id, accepted=True, reason="", role="leader",
                           software_version="test") for u in plan.uavs}

    def swap_batteries(self, uavs, timeout_s=3.0):
        self.calls.append(("swap", tuple(uavs)))


def _state(uav: int, t: float, north: float, east: float) -> UavState:
    return UavState(uav_id=uav, t_s=t, north_m=north, east_m=east, down_m=-12.0, vn_m_s=3.0, ve_m_s=4.0, vd_m_s=0.0,
                    yaw_deg=-90.0, step=1, phase=Phase.TRANSIT, pose_error_m=0.1, localization=Localization.GNSS,
                    battery_pct=87.5)


def _status(uav: int) -> AgentStatus:
    return AgentStatus(uav_id=uav, role=Role.LEADER if uav == 1 else Role.FOLLOWER, mission_id="m1", t_s=1.0,
                       phase=Phase.TRANSIT, autopilot_mode="OFFBOARD", step=1, steps_total=8, north_m=0.0,
                       east_m=0.0, down_m=-12.0, speed_m_s=5.0, formation_error_m=0.05, link_ok=True, peer_ok=True,
                       localization=Localization.RELATIVE, dropped_messages=0, battery_pct=87.5)


def _event(kind: str, uav: int = 1, constellation: int = -1, t: float = 5.0) -> MissionEvent:
    return MissionEvent(mission_id="m1", kind=kind, t_s=t, uav_id=uav, step=0, constellation=constellation,
                        detail=f"{kind} here")


@pytest.fixture
def record(tmp_path):
    rec = MissionRecord(tmp_path / "missions.sqlite")
    rec.new_mission("m1", "paper", 8, PLAN.read_text())
    yield rec
    rec.close()


def test_a_frame_holds_every_uav_the_mission_and_its_new_events(record):
    clock = Clock()
    view = FleetView(record, clock)
    view.on_state(_state(1, 10.0, 5.0, -3.0))
    view.on_status(_status(1))
    for uav in (1, 2):
        view.on_event(_event("capture", uav, constellation=3))
    frame = view.snapshot()
    one, two = frame["uavs"]
    assert (one["id"], one["north_m"], one["east_m"], one["phase"], one["battery_pct"]) == (1, 5.0, -3.0,
                                                                                             "transit", 87.5)
    assert one["heading_deg"] == 270.0 and one["speed_m_s"] == 5.0 and one["alt_m"] == 12.0 and one["age_s"] == 0
    assert two["id"] == 2 and "north_m" not in two and two["age_s"] is None, "a UAV of the plan never heard"
    assert frame["link"] == "ok"
    m = frame["mission"]
    assert m["id"] == "m1" and m["captured"] == [3] and m["constellations"] == 8
    assert 0 < m["teams"][0]["time_left_s"] == m["time_left_s"]
    assert [e["kind"] for e in frame["events"]] == ["capture", "capture"]
    assert view.snapshot(after_event=frame["events"][-1]["seq"])["events"] == []
    clock.t += 1.5
    late = view.snapshot()
    assert late["link"] == "stale" and late["uavs"][0]["age_s"] == 1.5
    assert record.held("m1") == {3}, "the view records what it hears"


def test_time_left_counts_the_legs_waits_and_holds_of_what_is_not_captured():
    plan = load_plan(PLAN)
    everything = time_left_s(plan, frozenset())[0]
    assert everything == pytest.approx(sum(leg.duration_s + leg.wait_s for leg in plan.legs) + 3.0 * 8)
    first = plan.teams[0].order[0]
    assert time_left_s(plan, frozenset({first}))[0] < everything
    assert time_left_s(plan, frozenset(plan.teams[0].order))[0] == 0.0


def test_a_page_opened_mid_mission_gets_the_recorded_events(record):
    record.add_event(_event("started"))
    record.add_action("m1", 4.0, "alice", "pause team 0")
    frame = FleetView(record).snapshot()
    assert [(e["kind"], e["detail"]) for e in frame["events"]] == [("started", "started here"),
                                                                   ("operator", "pause team 0 (by alice)")]


def test_tokens_name_who_acts_and_a_wrong_one_is_nobody(tmp_path):
    path = tmp_path / "tokens.json"
    secret = write_tokens(path, {"alice": "operator", "bob": "viewer"})
    assert path.stat().st_mode & 0o777 == 0o600
    access = load_tokens(path)
    assert access.who(secret["alice"]) == Token("alice", "operator") and access.who(secret["alice"]).may_act
    assert access.who(secret["bob"]) == Token("bob", "viewer") and not access.who(secret["bob"]).may_act
    assert access.who("x" * 32) is None and access.who(None) is None
    assert Access().who(None).may_act, "no tokens: the local operator's page"


@pytest.mark.parametrize("text, problem", [
    ('{"tokens": [{"name": "a", "role": "admin", "token": "' + "x" * 20 + '"}]}', "role must be one of"),
    ('{"tokens": [{"name": "a", "role": "viewer", "token": "short"}]}', "16 characters"),
    ('{"tokens": []}', "no tokens"),
    ("not json", "tokens file"),
])
def test_a_malformed_tokens_file_is_named(tmp_path, text, problem):
    path = tmp_path / "t.json"
    path.write_text(text)
    with pytest.raises(ConfigError, match=problem):
        load_tokens(path)


def test_beyond_loopback_only_with_tls_and_tokens():
    tokens = Access((("s" * 20, Token("a", "operator")),))
    check_listen("127.0.0.1", False, Access())
    check_listen("::1", False, Access())
    with pytest.raises(ConfigError, match="TLS .* and tokens"):
        check_listen("0.0.0.0", False, Access())
    with pytest.raises(ConfigError, match="tokens"):
        check_listen("192.168.1.5", True, Access())
    check_listen("0.0.0.0", True, tokens)
    assert parse_http("[::1]:8470") == ("::1", 8470)
    for bad in ("8470", "host:", "host:70000"):
        with pytest.raises(ConfigError, match="HOST:PORT"):
            parse_http(bad)


def test_a_run_folders_record_is_found_as_well_as_a_data_folders(tmp_path):
    assert record_in(tmp_path) == tmp_path / "missions.sqlite"
    (tmp_path / "record.sqlite").touch()
    assert record_in(tmp_path) == tmp_path / "record.sqlite"
    (tmp_path / "missions.sqlite").touch()
    assert record_in(tmp_path) == tmp_path / "missions.sqlite"


def _serve(record, access: Access, body):
    """Run ``body(client, fleet)`` against the live view's application on loopback."""
    fleet = FleetStandIn()
    view = FleetView(record)
    live = LiveView(view, Operator(fleet, view), access)

    async def run():
        async with TestClient(TestServer(live.app())) as client:
            await body(client, fleet)
    asyncio.run(run())
    live.actions.shutdown()
    return fleet


def test_an_operator_acts_for_a_team_and_every_action_is_recorded_with_its_name(record):
    async def body(client, fleet):
        r = await client.post("/api/command", json={"command": "pause", "team": 0})
        assert r.status == 200 and (await r.json())["ok"]
        r = await client.post("/api/command", json={"command": "abort", "team": None})
        assert (await r.json())["message"].startswith("abort: accepted by UAVs 1, 2")
        fleet.refuse = "not flying"
        r = await client.post("/api/command", json={"command": "resume"})
        assert r.status == 502 and "agent 2 refused resume: not flying" in (await r.json())["message"]
    fleet = _serve(record, Access(), body)
    assert fleet.calls == [("command", "pause", "m1", (1, 2)), ("command", "abort", "m1", (1, 2)),
                           ("command", "resume", "m1", (1, 2))]
    actions = [d for *_, kind, _s, _c, d in record.events("m1") if kind == "operator"]
    assert actions[0] == "pause team 0 (by local operator)" and actions[1] == "abort the team (by local operator)"
    assert "failed" in actions[2]
    assert record.mission("m1").state == "aborted"


def test_a_viewer_sees_but_its_actions_are_refused_and_no_token_is_401(record):
    access = Access((("o" * 20, Token("op", "operator")), ("v" * 20, Token("watcher", "viewer"))))

    async def body(client, fleet):
        assert (await client.get("/api/map")).status == 401
        assert (await client.post("/api/command", json={"command": "pause"})).status == 401
        assert (await client.get("/api/map", headers={"Authorization": "Bearer " + "x" * 20})).status == 401
        viewer = {"Authorization": "Bearer " + "v" * 20}
        r = await client.get("/api/map", headers=viewer)
        assert r.status == 200 and not (await r.json())["may_act"]
        r = await client.post("/api/command", json={"command": "pause"}, headers=viewer)
        assert r.status == 403 and "watcher" in (await r.json())["message"]
        r = await client.get("/?token=" + "o" * 20, allow_redirects=False)
        assert r.status == 302 and r.cookies["mc_token"].value == "o" * 20
        r = await client.post("/api/command", json={"command": "pause"})          # the cookie, now
        assert r.status == 200
    fleet = _serve(record, access, body)
    assert fleet.calls == [("command", "pause", "m1", (1, 2))]
    assert [d for *_, kind, _s, _c, d in record.events("m1") if kind == "operator"] == ["pause the team (by op)"]


@pytest.mark.parametrize("body, problem", [
    ("{not json", "uploaded plan"),
    (json.dumps({"scene": "x"}), "uploaded plan"),
])
def test_a_malformed_plan_upload_is_refused_with_the_planners_message_and_nothing_changes(record, body, problem):
    async def run(client, fleet):
        r = await client.post("/api/plan", data=body)
        doc = await r.json()
        assert r.status == 400 and not doc["ok"] and problem in doc["message"]
    fleet = _serve(record, Access(), run)
    assert fleet.calls == [] and record.latest_mission().id == "m1"


def test_a_plan_upload_gives_the_agents_answers_and_a_new_mission(record):
    async def run(client, fleet):
        r = await client.post("/api/plan?mission=again", data=PLAN.read_text())
        doc = await r.json()
        assert doc["ok"] and "UAV 1 accepted as leader; UAV 2 accepted as leader" in doc["message"]
        r = await client.post("/api/command", json={"command": "fly"})
        assert r.status == 400 and "one of start, pause" in (await r.json())["message"]
        r = await client.post("/api/command", json={"command": "start", "team": 7})
        assert r.status == 400 and "the plan's teams are 0" in (await r.json())["message"]
        r = await client.post("/api/command", data="[1]")
        assert r.status == 400
    fleet = _serve(record, Access(), run)
    assert fleet.calls == [("upload", "again", (1, 2))] and record.latest_mission().id == "again"


def test_the_page_and_its_files_come_from_the_package(record):
    async def body(client, fleet):
        page = await (await client.get("/")).text()
        for hook in ("data-mission-state", "data-link", 'data-action="pause"', "data-confirm"):
            assert hook in page
        assert not any(f'{a}="{s}' in page for a in ("src", "href") for s in ("http", "//")), "nothing from a CDN"
        assert (await client.get("/static/app.js")).status == 200
        assert (await client.get("/static/../live_view.py")).status == 404
        doc = await (await client.get("/api/map")).json()
        assert doc["mission"] == "m1" and {f["properties"]["kind"] for f in doc["features"]} >= {
            "building", "wall", "pose", "path"}
        async with client.ws_connect("/api/live") as ws:
            frame = json.loads((await ws.receive()).data)
            assert frame["mission"]["id"] == "m1"
    _serve(record, Access(), body)


def test_the_map_is_in_wgs84_when_the_plan_has_an_origin_and_in_metres_otherwise():
    from dataclasses import replace

    from ground_station.reports.map_export import live_map
    from protocol.geodesy import PX4_SITL_HOME
    plan = load_plan(PLAN)
    local = live_map(plan)
    assert local["crs"] == "local" and local["origin"] is None
    geo = live_map(replace(plan, origin=PX4_SITL_HOME))
    assert geo["crs"] == "wgs84" and geo["origin"]["lat_deg"] == PX4_SITL_HOME.lat_deg
    for a, b in zip(local["features"], geo["features"]):
        assert a["properties"] == b["properties"]
    east, north = next(f for f in local["features"] if f["properties"]["kind"] == "pose")["geometry"]["coordinates"]
    lon, lat = next(f for f in geo["features"] if f["properties"]["kind"] == "pose")["geometry"]["coordinates"]
    assert (lat - PX4_SITL_HOME.lat_deg) * 111_132 == pytest.approx(north, abs=0.5)
    assert {f["properties"]["kind"] for f in geo["features"]} >= {"building", "wall", "pose", "path", "fence"}


def test_walls_the_assessment_could_not_make_are_failed_on_the_map(record, tmp_path):
    (tmp_path / "quality.json").write_text(json.dumps({"walls": [
        {"constellation": 3, "coverage": 0.0, "reason": "the images do not match"},
        {"constellation": 4, "coverage": 0.3}, {"constellation": 5, "coverage": 0.97}]}))
    assert FleetView(record).snapshot()["mission"]["failed"] == [3, 4]
    (tmp_path / "quality.json").write_text("{not json")
    assert FleetView(record).snapshot()["mission"]["failed"] == []
