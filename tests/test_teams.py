"""Whole missions of k views and of several teams: the real processes over zenoh and
MAVLink on loopback, judged from the simulator's ground truth (design.md: each
follower against its team's leader, each constellation for the team that flies it, no
two UAVs of different teams closer than the separation less 1 m)."""
import csv
import json
import math
import subprocess
import threading
import time

import numpy as np
import pytest
from conftest import DATA, exe, succeeds, wait_for

from ground_station.operations.commands import GroundStation, new_mission_id
from ground_station.planning.planner import make_plan
from protocol.keys import Keys
from protocol.plan import load_plan
from protocol.scene import load_scene

pytestmark = pytest.mark.mission

TRINOCULAR = str(DATA / "trinocular_building.yaml")
TWO_TEAMS = str(DATA / "two_teams_small.yaml")


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def truth_by_uav(run) -> dict[int, np.ndarray]:
    """Every UAV's truth as an array: t, north, east, down, vn, ve, vd, yaw."""
    out: dict[int, list] = {}
    for r in rows(run / "truth.csv"):
        out.setdefault(int(r["uav"]), []).append([float(r[k]) for k in ("t_s", "north_m", "east_m", "down_m",
                                                                       "vn_m_s", "ve_m_s", "vd_m_s", "yaw_deg")])
    return {u: np.array(v) for u, v in out.items()}


def check_teams_by_truth(run, leader_tol_m: float, separation_slack_m: float = 1.0) -> None:
    """Recomputed here from truth.csv and captures.csv: each team's constellations
    captured once by every member, in its order, all k images within 0.1 s, every
    follower within 0.2 m of its planned offset from its leader, all still and on heading;
    no two of a team closer than its legs' planned separation less ``separation_slack_m``."""
    plan = load_plan(run / "plan.json")
    truth, caps = truth_by_uav(run), rows(run / "captures.csv")
    for team in plan.teams:
        for u in team.uavs:
            assert [int(c["constellation"]) for c in caps if int(c["uav"]) == u] == list(team.order), \
                f"UAV {u}: each of its team's constellations once, in order"
        for cid in team.order:
            at = {int(c["uav"]): float(c["t_s"]) for c in caps if int(c["constellation"]) == cid}
            assert max(at.values()) - min(at.values()) <= 0.1, f"constellation {cid}: images {at}"
            state = {u: truth[u][np.argmin(np.abs(truth[u][:, 0] - at[u]))] for u in team.uavs}
            poses = plan.by_id[cid].poses
            lead = state[team.uavs[0]]
            for j, u in enumerate(team.uavs):
                s = state[u]
                assert np.linalg.norm(s[4:7]) < 0.1, f"constellation {cid}: UAV {u} moving"
                assert abs((s[7] - poses[j].yaw_deg + 180) % 360 - 180) < 5.0
                if j:
                    err = np.linalg.norm(s[1:3] - lead[1:3] - plan.offset(cid, j))
                    assert err <= 0.2, f"constellation {cid}: follower {u} {err:.3f} m off its offset"
            assert math.dist(lead[1:3], poses[0].ne) <= leader_tol_m
        closest = closest_in_team(truth, team.uavs)
        assert closest >= (plan.min_leg_separation_m or 2.0) - separation_slack_m, \
            f"team {team.uavs}: two of its UAVs {closest:.2f} m apart by truth"


def closest_in_team(truth: dict[int, np.ndarray], uavs) -> float:
    """The least 3D distance (m) between two UAVs of a team, by truth, at every tick."""
    least = math.inf
    for i, a in enumerate(uavs):
        for b in uavs[i + 1:]:
            ta, tb = truth[a], truth[b]
            other = np.column_stack([np.interp(ta[:, 0], tb[:, 0], tb[:, k]) for k in (1, 2, 3)])
            least = min(least, float(np.linalg.norm(ta[:, 1:4] - other, axis=1).min()))
    return least


def _demo(run, scene, *extra):
    r = subprocess.run([exe("mc-demo"), "--scene", scene, "--out", str(run), "--lockstep",
                        "--fleet", f"teams{time.monotonic_ns() % 100000}", "--timeout", "250",
                        "--capture-images", "off", *extra],
                       capture_output=True, text=True, timeout=280, start_new_session=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout, json.loads((run / "summary.json").read_text())


@pytest.mark.timeout(300)
def test_two_teams_fly_at_once_within_tolerance_and_never_meet(tmp_path):
    run = tmp_path / "run"
    out, summary = _demo(run, TWO_TEAMS, "--gnss-error", "off", "--relloc", "off")
    check_teams_by_truth(run, leader_tol_m=0.2)
    plan = load_plan(run / "plan.json")
    assert summary["captures_within_tolerance"] == len(plan.constellations) == 8
    assert set(summary["captures_by_team"]) == {"0", "1"}
    truth = truth_by_uav(run)
    n = min(len(v) for v in truth.values())
    gap = np.min([np.linalg.norm(truth[a][:n, 1:4] - truth[b][:n, 1:4], axis=1)
                  for a in plan.teams[0].uavs for b in plan.teams[1].uavs], axis=0)
    least = float(gap.min())          # the whole run, the pads included (the report's window is the mission's)
    assert least >= plan.min_team_separation_m - 1.0, f"teams {least:.1f} m apart"
    reported = summary["min_team_distance_m"]
    assert reported >= least - 1e-3 and np.abs(gap - reported).min() < 0.05, \
        f"the report's {reported} m is a true distance of the run (least {least:.3f} m)"
    first_caps = [min(float(c["t_s"]) for c in rows(run / "captures.csv") if int(c["uav"]) == t.uavs[0])
                  for t in plan.teams]
    assert abs(first_caps[0] - first_caps[1]) < 10.0, "both teams at work at once"
    assert (run / "team_distance.png").stat().st_size > 0 and "teams never closer than" in out


@pytest.mark.timeout(300)
def test_a_trinocular_team_flies_and_a_killed_follower_rejoins(stack, bus):
    """k = 3 with relative localization and GNSS error: a follower SIGKILLed mid-leg
    after the first capture and restarted; the team holds, then goes on; every
    constellation captured once by all three, judged from truth."""
    plan = make_plan(load_scene(TRINOCULAR))
    (stack.out_dir / "plan.json").write_text(plan.to_json())
    stack.vehicles = 3
    stack.start_sim(TRINOCULAR, ["--no-capture-images", "--lockstep"])
    stack.start_agents(plan)
    gs = GroundStation(bus, Keys(stack.fleet))
    events, done, leader_t = [], threading.Event(), [0.0]
    gs.follow(lambda e: (events.append(e), e.kind == "mission_complete" and done.set()),
              lambda s: s.uav_id == 1 and leader_t.__setitem__(0, s.t_s))
    mission = new_mission_id(plan)
    assert wait_for(lambda: succeeds(lambda: gs.upload(plan, mission, timeout_s=2.0)), 60.0, 0.5)
    gs.command("start", mission, list(plan.uavs))
    assert wait_for(lambda: any(e.kind == "capture" and e.uav_id == 1 for e in events), 150.0, 0.2)
    time.sleep(1.0)
    stack.kill("agent3")
    assert wait_for(lambda: any(e.kind == "peer_lost" and e.uav_id == 1 for e in events), 2.0, 0.05)
    lost_t = next(e.t_s for e in events if e.kind == "peer_lost" and e.uav_id == 1)
    assert wait_for(lambda: leader_t[0] > lost_t + 9.0, 60.0, 0.1), "the mission's clock goes on"
    stack.start_agent(3, "follower", ["--peer", "1", "--per-uav-files"])
    assert done.wait(200.0), f"the mission completes after the restart: {[(e.uav_id, e.kind) for e in events]}"
    time.sleep(1.0)
    stack.stop("sim")
    check_teams_by_truth(stack.out_dir, leader_tol_m=3.0, separation_slack_m=1.5)   # the lost one drifts on its GNSS
    lost = next(e for e in events if e.kind == "peer_lost" and e.uav_id == 1)
    back = next(e for e in events if e.kind == "peer_back" and e.uav_id == 1 and e.t_s > lost.t_s)
    truth = truth_by_uav(stack.out_dir)
    for u in (1, 2):
        held = truth[u][(truth[u][:, 0] >= lost.t_s + 7.0) & (truth[u][:, 0] <= back.t_s)]
        assert len(held) and np.hypot(held[:, 4], held[:, 5]).max() < 0.5, f"UAV {u} holds while 3 is gone"
    for u in (2, 3):
        assert (stack.out_dir / f"relloc_uav{u}.csv").exists(), "each follower localised against the leader"


@pytest.mark.timeout(300)
def test_two_teams_sent_head_on_resolve_it_by_right_of_way(tmp_path):
    """Each team sent to the other's building (the plan's orders swapped, no planned
    waits): their legs cross head-on at the same height. Team 0 has the right of way,
    team 1 steps aside; both finish, never closer than the separation less 1 m."""
    doc = make_plan(load_scene(TWO_TEAMS)).to_doc()
    a, b = doc["teams"][0]["order"], doc["teams"][1]["order"]
    doc["teams"][0]["order"], doc["teams"][1]["order"] = b, a
    for leg in doc["legs"]:
        leg["wait_s"] = 0.0
    for t in doc["teams"]:
        t.pop("cost_s", None)
    plan_file = tmp_path / "head_on.json"
    plan_file.write_text(json.dumps(doc))
    run = tmp_path / "run"
    out, summary = _demo(run, TWO_TEAMS, "--gnss-error", "off", "--relloc", "off", "--plan", str(plan_file))
    check_teams_by_truth(run, leader_tol_m=0.2)
    assert summary["captures_within_tolerance"] == 8
    assert summary["min_team_distance_m"] >= doc["min_team_separation_m"] - 1.0, summary["min_team_distance_m"]
    events = [r for r in _events(run) if r[0] == "separation_hold"]
    assert any(uav == 3 and "right of way" in detail for _, uav, detail in events), "team 1's leader yields"
    assert all(("right of way" in detail) == (uav in (3, 4)) for _, uav, detail in events), \
        "only team 1 yields; team 0 at most holds until it has"
    assert summary["mission_time_s"] < 200.0, "within a bounded delay"


def _events(run) -> list[tuple[str, int, str]]:
    import sqlite3
    with sqlite3.connect(run / "record.sqlite") as db:
        return db.execute("SELECT kind, uav, detail FROM events").fetchall()
