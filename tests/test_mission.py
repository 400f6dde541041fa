"""Whole missions: the real processes over zenoh and MAVLink on loopback, judged
from the simulator's ground truth (never from what the agents claim)."""
import csv
import json
import math
import os
import re
import signal
import sqlite3
import subprocess
import time

import numpy as np
import pytest
from conftest import DATA, exe, wait_for

pytestmark = pytest.mark.mission

SCENE = str(DATA / "one_building.yaml")


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def truth_at(truth, uav, t):
    mine = [r for r in truth if int(r["uav"]) == uav]
    return min(mine, key=lambda r: abs(float(r["t_s"]) - t))


def check_run_by_truth(run, gnss_error_m=0.0):
    """Every constellation captured once, in plan order, synchronized, in formation,
    still and on heading; recomputed here from truth.csv and captures.csv."""
    plan = json.loads((run / "plan.json").read_text())
    truth, caps = rows(run / "truth.csv"), rows(run / "captures.csv")
    consts = {c["id"]: c for c in plan["constellations"]}
    seen = [int(c["constellation"]) for c in caps if int(c["uav"]) == 1]
    assert seen == plan["order"], "each constellation captured once, in plan order"
    worst = 0.0
    for cid in plan["order"]:
        mine = {int(c["uav"]): c for c in caps if int(c["constellation"]) == cid}
        assert set(mine) == {1, 2}
        t1, t2 = float(mine[1]["t_s"]), float(mine[2]["t_s"])
        assert abs(t1 - t2) < 1e-6, f"constellation {cid}: images {t2 - t1:+.2f} s apart (lockstep: the same instant)"
        lead, fol = truth_at(truth, 1, t1), truth_at(truth, 2, t2)
        p = consts[cid]["poses"]
        planned = np.array([p[1]["x"] - p[0]["x"], p[1]["y"] - p[0]["y"]])
        rel = np.array([float(fol["north_m"]) - float(lead["north_m"]), float(fol["east_m"]) - float(lead["east_m"])])
        err = float(np.linalg.norm(rel - planned))
        worst = max(worst, err)
        assert err <= 0.2, f"constellation {cid}: formation error {err:.3f} m"
        for r, pose in ((lead, p[0]), (fol, p[1])):
            assert math.dist((float(r["vn_m_s"]), float(r["ve_m_s"]), float(r["vd_m_s"])), (0, 0, 0)) < 0.1
            assert abs((float(r["yaw_deg"]) - pose["yaw_deg"] + 180) % 360 - 180) < 5.0
        lead_err = math.dist((float(lead["north_m"]), float(lead["east_m"])), (p[0]["x"], p[0]["y"]))
        assert lead_err <= max(0.2, gnss_error_m)
        if gnss_error_m == 0.0:
            assert math.dist((float(fol["north_m"]), float(fol["east_m"])), (p[1]["x"], p[1]["y"])) <= 0.2
    return plan, worst


def _check_capture_images(run, plan):
    """The capture camera's images of a flown mission, their poses and their assessment."""
    cams = json.loads((run / "captures" / "cameras.json").read_text())
    assert len(cams["images"]) == 2 * len(plan["order"]), "one image per UAV per constellation"
    for e in cams["images"]:
        assert (run / "captures" / e["file"]).stat().st_size > 100_000, e["file"]
        assert {"true", "believed", "autopilot"} <= e.keys()
        if e["uav"] == 2:
            assert e["believed"]["position_ned_m"] != e["autopilot"]["position_ned_m"], "the relative estimate"
            assert abs(e["believed"]["uwb_range_m"] - np.linalg.norm(np.subtract(
                e["true"]["position_ned_m"], cams["images"][cams["images"].index(e) - 1]["true"]["position_ned_m"]))) \
                < 0.1, "the UWB range to the leader"
    walls = json.loads((run / "quality.json").read_text())["walls"]
    assert sorted(w["constellation"] for w in walls) == sorted(plan["order"])
    for w in walls:
        assert w["coverage"] >= 0.9, f"constellation {w['constellation']}: {w['coverage']:.1%} covered"
        assert 0 < w["depth_error_m"]["median"] <= w["depth_error_m"]["p95"] < 5.0
    assert (run / "quality.png").exists() and (run / "colmap" / "images.txt").exists()


@pytest.mark.timeout(240)
def _check_recording(run, plan):
    """mission.mcap read back with the mcap reader: Foxglove's schemas only, each UAV's
    truth and belief over the whole mission at 10 Hz or more, one image per capture."""
    from mcap.reader import make_reader
    with open(run / "mission.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert all(s.name.startswith("foxglove.") and s.encoding == "protobuf" for s in summary.schemas.values())
        times = {}
        for _, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, []).append(message.log_time / 1e9)
    truth = rows(run / "truth.csv")
    # from the plan's acceptance: the world ticks before the agents are up, and under load one comes up late
    with sqlite3.connect(run / "record.sqlite") as db:
        start = db.execute("SELECT min(t_s) FROM events WHERE kind = 'plan_accepted'").fetchone()[0]
    span = float(truth[-1]["t_s"]) - start
    for uav in (1, 2):
        for kind in ("truth", "believed", "gnss"):
            t = [x for x in times[f"/uav/{uav}/{kind}"] if x >= start]
            assert max(t) - min(t) >= 0.95 * span and len(t) / span >= 9.5, (uav, kind, min(t), start, len(t), span)
        captures = [r for r in rows(run / "captures.csv") if int(r["uav"]) == uav]
        assert len(times[f"/uav/{uav}/camera/image"]) == len(captures) == len(times[f"/uav/{uav}/camera/calibration"])
    assert {"/scene", "/events", "/uav/1/battery", "/uav/2/battery"} <= times.keys()
    files = [e["file"] for e in json.loads((run / "captures" / "cameras.json").read_text())["images"]]
    images = sum((run / "captures" / name).stat().st_size for name in files)
    assert (run / "mission.mcap").stat().st_size <= 2 * images


def test_demo_flies_a_fleet_of_own_frames_clocks_and_homes_within_tolerance_by_truth(tmp_path):
    """mc-demo in lockstep with the live view beside it (--ui), which serves the mission
    while it flies. The fleet as PX4 multi-vehicle SITL: the vehicles boot 7 s apart,
    each reports its position around its own EKF origin, the follower stands on a 2.5 m
    pad, and the field lies 300 m above sea level; the mission is judged from truth in
    the mission frame."""
    import urllib.request

    import yaml

    from ground_station.operations.launcher import free_tcp_port
    scene = yaml.safe_load(open(SCENE))
    scene["origin"] = {"lat_deg": 46.95, "lon_deg": 7.45, "alt_amsl_m": 300.0}
    field = tmp_path / "field.yaml"
    field.write_text(yaml.safe_dump(scene))
    run, port = tmp_path / "run", free_tcp_port()
    demo = subprocess.Popen([exe("mc-demo"), "--scene", str(field), "--out", str(run), "--lockstep", "--gnss-error",
                             "off", "--relloc", "off", "--fleet", f"demo{time.monotonic_ns() % 100000}", "--timeout",
                             "200", "--capture-images", "off", "--ui", "--http", f"127.0.0.1:{port}",
                             "--boot-stagger", "7", "--pad-heights", "0,2.5"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    seen: list = []

    def served() -> bool:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/map", timeout=2) as resp:
                seen.append(json.loads(resp.read()))
            return bool(seen[-1]["mission"])
        except OSError:
            return demo.poll() is not None
    try:
        assert wait_for(served, 120.0, 0.5) and seen and seen[-1]["mission"], "the live view serves the mission"
        out, err = demo.communicate(timeout=230)
    finally:
        if demo.poll() is None:
            os.killpg(demo.pid, signal.SIGKILL)
    r = subprocess.CompletedProcess(demo.args, demo.returncode, out, err)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"live view: http://127.0.0.1:{port}/" in r.stdout
    assert len([f for f in seen[-1]["features"] if f["properties"]["kind"] == "pose"]) == 8
    for name in ("plan.json", "truth.csv", "captures.csv", "summary.json", "plan.png", "positions.png",
                 "formation_error.png", "xy.png", "record.sqlite"):
        assert (run / name).exists() and (run / name).stat().st_size > 0, name
    plan, worst = check_run_by_truth(run)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["constellations"] == summary["captured"] == len(plan["order"]) == 4
    assert summary["captures_within_tolerance"] == 4
    mine = max(v["formation_error_m"] for v in summary["capture_verdicts"])
    assert abs(mine - worst) < 0.02, "summary.json agrees with the truth recomputed here"
    truth = rows(run / "truth.csv")
    assert len({r["t_s"] for r in truth}) / float(truth[-1]["t_s"]) >= 19.0, "truth at 20 Hz or more"
    for key in ("mission_time_s", "formation_error_m", "relloc_error_m", "downward_overlap_min",
                "leader_path_m", "flown_leader_path_m", "downward_camera"):
        assert key in summary
    assert 0.0 < summary["downward_overlap_min"] <= 1.0
    for key in ("control_step_ms", "mpc_solve_ms"):
        assert set(summary[key]) == {"1", "2"} and all(0 < t["median"] <= t["p99"] <= t["max"]
                                                      for t in summary[key].values()), key
    assert "COMPLETE" in r.stdout
    db = sqlite3.connect(run / "record.sqlite")
    assert db.execute("SELECT state FROM missions").fetchone()[0] == "complete"
    assert db.execute("SELECT COUNT(*) FROM captures").fetchone()[0] == 8
    follower_log = (run / "logs" / "agent2.log").read_text()
    for name in ("agent1.log", "agent2.log"):
        assert "is not in the phase table" not in (run / "logs" / name).read_text(), name
    waited, missed = map(int, re.search(r"lockstep: waited for the leader's prediction (\d+) steps, missed it (\d+)",
                                        follower_log).groups())
    assert waited > 1000 and missed <= waited // 50, "in lockstep the follower steps on the leader's prediction"
    assert re.search(r"followed the leader's prediction \d+ steps, 0 of them on a stale one", follower_log)
    _check_own_frames(run, plan)


def _check_own_frames(run, plan):
    assert plan["version"] == 2 and plan["origin"]["alt_amsl_m"] == 300.0
    assert all("lat_deg" in p for c in plan["constellations"] for p in c["poses"]), "poses carry WGS84"
    truth, caps = rows(run / "truth.csv"), rows(run / "captures.csv")
    altitude = {c["id"]: c["poses"][0].get("altitude_m", plan["flight_altitude_m"]) for c in plan["constellations"]}
    for c in caps:
        down = float(truth_at(truth, int(c["uav"]), float(c["t_s"]))["down_m"])
        assert abs(down + altitude[int(c["constellation"])]) < 0.5, \
            "at the capture altitude above the ground (not above a constant home altitude)"
    assert float(truth_at(truth, 2, 0.0)["down_m"]) == pytest.approx(-2.5, abs=0.01), "the follower's pad"
    logs = {u: (run / "logs" / f"agent{u}.log").read_text() for u in (1, 2)}
    origins = {u: re.search(r"EKF origin ([\d.]+), ([\d.]+), ([\d.]+) m", logs[u]).groups() for u in (1, 2)}
    assert origins[1] != origins[2] and origins[1][2] == "300.00" and origins[2][2] == "302.50"


@pytest.mark.timeout(240)
def test_operator_commands_and_the_record_survive_a_killed_ground_station(stack, popen, tmp_path):
    data = tmp_path / "gs"
    plan_file = tmp_path / "plan.json"
    subprocess.run([exe("mc-gs"), "plan", SCENE, "--out", str(plan_file)], check=True, timeout=60)
    stack.start_router()
    stack.start_sim(SCENE, ["--no-capture-images", "--lockstep", "--no-gnss-error"])
    stack.start_agent(1, "leader", ["--relloc", "off"])      # the commands and the record are the question
    stack.start_agent(2, "follower", ["--relloc", "off"])
    common = ["--data", str(data), "--fleet", stack.fleet, "--connect", stack.endpoint]

    def gs(*args, timeout=60):
        return subprocess.run([exe("mc-gs"), *args, *common], capture_output=True, text=True, timeout=timeout)
    assert wait_for(lambda: gs("upload", str(plan_file), "--timeout", "2").returncode == 0, 60.0, 0.5)
    monitor = popen([exe("mc-gs"), "status", "--follow", *common], stdout=subprocess.DEVNULL)
    time.sleep(1.0)
    r = gs("start")
    assert r.returncode == 0, r.stderr
    db_path = data / "missions.sqlite"

    def captured(every_uav: bool = False):
        what = "COUNT(*)" if every_uav else "COUNT(DISTINCT constellation)"
        try:
            with sqlite3.connect(db_path, timeout=1) as db:
                return db.execute(f"SELECT {what} FROM captures").fetchone()[0]
        except sqlite3.Error:
            return 0
    assert wait_for(lambda: captured() >= 1, 150.0, 0.2)
    monitor.send_signal(signal.SIGKILL)
    monitor.wait(5)
    with sqlite3.connect(db_path) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    r = gs("status")
    assert r.returncode == 0 and "captured" in r.stdout
    popen([exe("mc-gs"), "status", "--follow", "--until-done", *common], stdout=subprocess.DEVNULL)
    assert wait_for(lambda: captured() == 4, 150.0, 0.5), "the restarted monitor records the captures"
    assert wait_for(lambda: captured(every_uav=True) == 8, 30.0, 0.5), "... each UAV's"
    time.sleep(1.0)                                   # the last capture command reaches the simulator
    with sqlite3.connect(db_path) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        dup = db.execute("SELECT constellation, uav, COUNT(*) FROM captures GROUP BY 1, 2 HAVING COUNT(*) > 1")
        assert dup.fetchall() == []
    stack.stop("sim")
    caps = rows(stack.out_dir / "captures.csv")
    assert len(caps) == 8
    r = gs("abort")
    assert r.returncode == 0, r.stderr
    with sqlite3.connect(db_path) as db:
        assert db.execute("SELECT state FROM missions").fetchone()[0] == "aborted"


@pytest.mark.timeout(300)
def test_follower_flies_on_relative_localization_with_gnss_error(tmp_path):
    """With the simulator's GNSS bias (about 1 m per UAV, drifting), a GNSS-only
    formation is off by the bias difference; on relative localization every capture
    must be within 0.2 m of the planned offset."""
    run = tmp_path / "run"
    r = subprocess.run([exe("mc-demo"), "--scene", SCENE, "--out", str(run), "--lockstep", "--gnss-error", "on",
                        "--relloc", "on", "--fleet", f"relloc{time.monotonic_ns() % 100000}", "--timeout", "260"],
                       capture_output=True, text=True, timeout=290, start_new_session=True)
    assert r.returncode == 0, r.stdout + r.stderr
    plan, _ = check_run_by_truth(run, gnss_error_m=3.0)
    _check_capture_images(run, plan)
    _check_recording(run, plan)
    fixes = rows(run / "relloc.csv")
    assert sum(int(f["valid"]) for f in fixes) >= 0.8 * len(fixes) > 100
    summary = json.loads((run / "summary.json").read_text())
    fused = summary["relloc_fused_error_m"]
    assert fused["on_relative_fraction"] > 0.95, "from the climb on: the mission starts once the visions are up"
    assert fused["holding"]["rms"] < 0.15
    assert 0.0 <= summary["relloc_error_m"]["age_median_s"] < 1.0     # fixes paired and taken as they come
    stated = {float(r["gnss_h_acc_m"]) for r in rows(run / "navigation_uav1.csv")[20:]}
    assert stated == {1.421}, "the receiver's accuracy as its autopilot states it (GPS_RAW_INT h_acc)"


@pytest.mark.timeout(300)
def test_a_fly_through_mission_captures_on_the_move_within_tolerance_by_truth(tmp_path):
    """A long wall (its scene says ``capture: {mode: fly_through}``): the team passes the
    middle constellations of each side at speed, every pair of images taken at one
    instant, the team's velocities together, its relative position on the planned one."""
    from ground_station.reports.run_report import summarize
    run = tmp_path / "run"
    r = subprocess.run([exe("mc-demo"), "--scene", str(DATA / "long_wall.yaml"), "--out", str(run), "--lockstep",
                        "--capture-images", "off", "--fleet", f"pass{time.monotonic_ns() % 100000}",
                        "--timeout", "260"], capture_output=True, text=True, timeout=290, start_new_session=True)
    assert r.returncode == 0, r.stdout + r.stderr
    summary, verdicts = summarize(run)
    assert summary["captures_within_tolerance"] == summary["constellations"] == 8, \
        [(v.constellation, v.problems) for v in verdicts if not v.ok]
    plan = json.loads((run / "plan.json").read_text())
    passes = {leg["to"] for leg in plan["legs"] if leg.get("pass_speed_m_s", 0) > 2.0}
    assert len(passes) == 2
    for v in verdicts:
        assert v.sync_s <= 0.002 and v.velocity_spread_m_s <= 0.1 and v.formation_error_m <= 0.2
        if v.constellation in passes:
            assert min(v.speeds_m_s) > 2.0, f"constellation {v.constellation} passed at {v.speeds_m_s} m/s"
