"""ground_station/operations/cli.py: `mc-gs plan` and `mc-gs identify` as a user runs them."""
import json
import subprocess
import sys

import pytest
import yaml

from protocol.model import AxisModel, load_model
from protocol.model_fit import write_flight_log

from test_model import _synthetic_log
from test_scene import BASE

pytestmark = pytest.mark.process


def test_mc_gs_identify_fits_a_log_and_names_a_bad_one(tmp_path):
    import subprocess
    import sys
    log = tmp_path / "flight.csv"
    write_flight_log(log, _synthetic_log(AxisModel(0.0, -9.0, -6.0, 9.0)))
    run = lambda *a: subprocess.run([sys.executable, "-m", "ground_station.operations.cli", "identify", *a], capture_output=True,
                                    text=True, timeout=60)
    r = run(str(log), "--out", str(tmp_path / "m.json"), "--plot", str(tmp_path / "fig9.png"))
    assert r.returncode == 0, r.stderr
    assert load_model(tmp_path / "m.json").north.a2 == pytest.approx(-9.0, rel=0.02)
    assert (tmp_path / "fig9.png").stat().st_size > 10_000
    (tmp_path / "bad.csv").write_text("t_s,x\n1,2\n")
    r = run(str(tmp_path / "bad.csv"), "--out", str(tmp_path / "n.json"))
    assert r.returncode == 2 and "missing columns" in r.stderr and not (tmp_path / "n.json").exists()


def test_mc_gs_plan_cli(tmp_path):
    out, png = tmp_path / "p.json", tmp_path / "p.png"
    r = subprocess.run([sys.executable, "-m", "ground_station.operations.cli", "plan", "scenes/paper.yaml",
                        "--out", str(out), "--plot", str(png)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["version"] == 1 and png.stat().st_size > 10_000
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**BASE, "cuboids": "none"}))
    r = subprocess.run([sys.executable, "-m", "ground_station.operations.cli", "plan", str(bad), "--out",
                        str(tmp_path / "x.json")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "cuboids: expected a list" in r.stderr
    assert not (tmp_path / "x.json").exists()


def test_mc_gs_export_writes_qgroundcontrol_plans(tmp_path):
    plan = tmp_path / "p.json"
    run = lambda *a: subprocess.run([sys.executable, "-m", "ground_station.operations.cli", *a], capture_output=True, text=True,
                                    timeout=60)
    assert run("plan", "scenes/paper.yaml", "--out", str(plan)).returncode == 0
    r = run("export", str(plan), "--qgc-plan", str(tmp_path / "m.plan"), "--uav", "all")
    assert r.returncode == 0, r.stderr
    for uav in (1, 2):
        doc = json.loads((tmp_path / f"m_uav{uav}.plan").read_text())
        assert doc["fileType"] == "Plan" and doc["mission"]["items"][0]["command"] == 22
    r = run("export", str(plan), "--qgc-plan", str(tmp_path / "x.plan"), "--uav", "7")
    assert r.returncode == 2 and "--uav '7': the plan's UAVs are 1, 2" in r.stderr
    r = run("export", str(plan), "--qgc-plan", str(tmp_path / "x.plan"), "--origin", "95,8,0")
    assert r.returncode == 2 and "out of range" in r.stderr and not (tmp_path / "x.plan").exists()


def test_mc_gs_export_writes_map_data_and_refuses_a_too_large_scene(tmp_path):
    plan, out = tmp_path / "p.json", tmp_path / "m.geojson"
    run = lambda *a: subprocess.run([sys.executable, "-m", "ground_station.operations.cli", *a], capture_output=True, text=True,
                                    timeout=60)
    assert run("plan", "scenes/geo_block.yaml", "--out", str(plan)).returncode == 0
    r = run("export", str(plan), "--geojson", str(out))
    assert r.returncode == 0, r.stderr
    kinds = [f["properties"]["kind"] for f in json.loads(out.read_text())["features"]]
    assert {"wall", "pose", "path", "fence"} == set(kinds) and kinds.count("path") == 2
    huge = tmp_path / "huge.yaml"
    huge.write_text(yaml.safe_dump({**BASE, "cuboids": [{"center": [100000, 0], "size": [20, 12], "height_m": 10}]}))
    r = run("plan", str(huge), "--out", str(tmp_path / "x.json"))
    assert r.returncode == 2 and "more than the 5 km" in r.stderr and not (tmp_path / "x.json").exists()


def test_mc_gs_plan_plans_teams_with_the_uavs_given(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "ground_station.operations.cli", *a], capture_output=True, text=True,
                                    timeout=60)
    out = tmp_path / "teams.json"
    r = run("plan", "scenes/two_teams.yaml", "--out", str(out), "--uavs", "11", "12", "13", "14")
    assert r.returncode == 0, r.stderr
    assert "2 teams, makespan" in r.stdout and "team 1 (UAVs 13, 14)" in r.stdout
    assert [t["uavs"] for t in json.loads(out.read_text())["teams"]] == [[11, 12], [13, 14]]
    r = run("plan", "scenes/two_teams.yaml", "--out", str(tmp_path / "x.json"), "--uavs", "1", "2")
    assert r.returncode == 2 and "uavs: 2 ids for the scene's 4 starts" in r.stderr
