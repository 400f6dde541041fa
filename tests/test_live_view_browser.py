"""The live view in a real browser (headless Chromium) against the real fleet: router,
simulator in lockstep, two agents and ``mc-gs serve`` on loopback, judged from the
simulator's ground truth."""
from __future__ import annotations

import bisect
import csv
import sqlite3
import subprocess
import time

import pytest
from browser import act, chromium, need_chromium, uavs
from conftest import DATA, exe, wait_for

from ground_station.operations.launcher import free_tcp_port
from ground_station.operations.live_access import write_tokens

pytestmark = pytest.mark.process
SCENE = str(DATA / "one_building.yaml")
GNSS_ERROR_M = 3.0          # the simulator's GNSS: about 1 m of bias per UAV, drifting, and its noise


def _truth(path) -> dict[int, tuple[list[float], list[dict]]]:
    by: dict[int, tuple[list[float], list[dict]]] = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            times, rows = by.setdefault(int(r["uav"]), ([], []))
            times.append(float(r["t_s"]))
            rows.append({k: float(v) for k, v in r.items()})
    return by


def _at(truth, uav: int, t: float) -> dict:
    times, rows = truth[uav]
    i = min(bisect.bisect_left(times, t), len(times) - 1)
    return rows[i if abs(times[i] - t) <= abs(times[i - 1] - t) else i - 1]


def _serve(stack, data, port, tokens):
    stack.start("serve", "mc-gs", ["serve", "--data", str(data), "--http", f"127.0.0.1:{port}", "--tokens",
                                   str(tokens), *stack.common()])


def _event_t(db_path, kind: str) -> float:
    with sqlite3.connect(db_path) as db:
        return db.execute("SELECT MAX(t_s) FROM events WHERE kind = ? AND uav = 1", (kind,)).fetchone()[0]


@pytest.mark.timeout(280)
def test_the_page_follows_the_fleet_and_its_controls_fly_it(stack, tmp_path):
    need_chromium()
    data, plan = tmp_path / "gs", tmp_path / "plan.json"
    subprocess.run([exe("mc-gs"), "plan", SCENE, "--out", str(plan)], check=True, timeout=60, capture_output=True)
    stack.start_router()
    stack.start_sim(SCENE, ["--no-capture-images", "--lockstep"])
    stack.start_agent(1, "leader", ["--relloc", "off"])      # the page is the question here
    stack.start_agent(2, "follower", ["--relloc", "off"])
    common = ["--data", str(data), *stack.common()]
    assert wait_for(lambda: subprocess.run([exe("mc-gs"), "upload", str(plan), "--timeout", "2", *common],
                                           capture_output=True, timeout=30).returncode == 0, 60.0, 0.5)
    tokens = write_tokens(tmp_path / "tokens.json", {"alice": "operator", "guest": "viewer"})
    port = free_tcp_port()
    url = f"http://127.0.0.1:{port}/"
    _serve(stack, data, port, tmp_path / "tokens.json")
    live_mcap = tmp_path / "live.mcap"
    stack.start("record", "mc-gs", ["record", "--out", str(live_mcap), *common])
    seen: list[tuple[int, float, float, float]] = []
    with chromium() as browser:
        page = browser.new_page()
        assert wait_for(lambda: _loads(page, url + f"?token={tokens['alice']}"), 20.0, 0.5)
        page.wait_for_selector('[data-link="ok"]', timeout=10_000)
        assert page.locator("[data-constellation]").count() == 4
        assert page.locator('[data-captured="false"]').count() == 4
        assert page.locator("[data-mission-state]").get_attribute("data-mission-state") == "uploaded"

        bad = tmp_path / "bad_plan.json"
        bad.write_text('{"scene": "x", "constellations": 3}')
        page.set_input_files("#plan-file", str(bad))
        answer = act(page, "upload")
        assert answer.startswith("refused") and "uploaded plan" in answer, answer
        mission = page.locator("#mission").inner_text().split()[0]
        page.set_input_files("#plan-file", str(plan))
        page.fill("#mission-id", mission)
        answer = act(page, "upload")
        assert answer.startswith("ok") and "UAV 1 accepted as leader; UAV 2 accepted as follower" in answer, answer
        assert page.locator("#mission").inner_text().split()[0] == mission, "the same mission, uploaded again"
        assert "ok" in act(page, "start")
        start = uavs(page)
        assert wait_for(lambda: all(abs(u["north_m"] - start[u["id"]]["north_m"]) +
                                    abs(u["east_m"] - start[u["id"]]["east_m"]) > 3.0
                                    for u in uavs(page).values()), 60.0, 0.1), "both UAVs move on the page"
        for _ in range(20):
            seen += [(u["id"], u["t_s"], u["north_m"], u["east_m"]) for u in uavs(page).values()]
            time.sleep(0.1)
        assert page.locator("[data-mission-state]").get_attribute("data-mission-state") == "flying"

        assert act(page, "pause").startswith("ok")
        db = data / "missions.sqlite"
        assert wait_for(lambda: _event_t(db, "paused") is not None, 10.0)
        paused_t = _event_t(db, "paused")
        assert wait_for(lambda: min(u["t_s"] for u in uavs(page).values()) > paused_t + 6.0, 60.0, 0.1)
        assert {u["phase"] for u in uavs(page).values()} == {"paused"}
        assert page.locator("[data-mission-state]").get_attribute("data-mission-state") == "paused"
        assert act(page, "resume").startswith("ok")
        assert wait_for(lambda: _event_t(db, "resumed") is not None, 10.0)
        resumed_t = _event_t(db, "resumed")
        assert wait_for(lambda: "transit" in {u["phase"] for u in uavs(page).values()}, 20.0, 0.1), "it goes on"
        time.sleep(2.0)
        assert act(page, "abort").startswith("ok")
        assert wait_for(lambda: all(u["alt_m"] < 0.3 for u in uavs(page).values()), 120.0, 0.2), "abort lands"
        assert page.locator("[data-mission-state]").get_attribute("data-mission-state") == "aborted"

        stack.stop("serve")
        page.wait_for_selector('[data-link="stale"]', timeout=5_000)
        _serve(stack, data, port, tmp_path / "tokens.json")
        page.wait_for_selector('[data-link="ok"]', timeout=30_000)        # the page reconnects by itself

        viewer = browser.new_page()
        viewer.context.clear_cookies()
        viewer.goto(url + f"?token={tokens['guest']}")
        viewer.wait_for_selector('[data-link="ok"]', timeout=10_000)
        assert act(viewer, "pause").startswith("refused") and "may only watch" in viewer.inner_text("#message")

        assert stack.stop("record")["record"] == 0
        stopped = time.monotonic()
        stack.stop("router")
        page.wait_for_selector('[data-link="stale"]', timeout=5_000)
        assert time.monotonic() - stopped < 2.5, "stale within 2 s of the router's end"
    stack.stop("sim")
    truth = _truth(stack.out_dir / "truth.csv")
    for uav, t, north, east in seen:
        at = _at(truth, uav, t)
        assert abs(at["t_s"] - t) < 0.06
        assert ((north - at["north_m"]) ** 2 + (east - at["east_m"]) ** 2) ** 0.5 < GNSS_ERROR_M, (uav, t)
    for uav in (1, 2):
        times, rows = truth[uav]
        held = [r for r in rows if paused_t + 5.0 <= r["t_s"] <= resumed_t]
        assert held and max((r["vn_m_s"] ** 2 + r["ve_m_s"] ** 2 + r["vd_m_s"] ** 2) ** 0.5 for r in held) < 0.1
        assert -rows[-1]["down_m"] < 0.3, "landed, by truth"
    _check_live_recording(live_mcap, truth)
    with sqlite3.connect(data / "missions.sqlite") as d:
        actions = [r[0] for r in d.execute("SELECT detail FROM events WHERE kind = 'operator' ORDER BY id")]
    assert actions == ["upload of one-building (4 constellations) (by alice)", "start the team (by alice)", "pause the team (by alice)", "resume the team (by alice)",
                       "abort the team (by alice)"], "the viewer's refused pause changed nothing"


def _check_live_recording(path, truth) -> None:
    """mc-gs record's file: Foxglove's schemas only, each UAV's belief at 10 Hz over the
    flight, its battery and the mission's events."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert all(s.name.startswith("foxglove.") and s.encoding == "protobuf"
                   for s in reader.get_summary().schemas.values())
        times: dict[str, list[float]] = {}
        for _, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, []).append(message.log_time / 1e9)
    assert {"/scene", "/events", "/uav/1/battery"} <= times.keys()
    for uav in (1, 2):
        t = times[f"/uav/{uav}/believed"]
        flown = [r["t_s"] for r in truth[uav][1] if -r["down_m"] > 0.5]
        span = max(t) - min(t)
        assert span >= flown[-1] - flown[0] - 1.0 and len(t) / span >= 9.5, uav
        assert len(times[f"/uav/{uav}/gnss"]) == len(t)


def _loads(page, url: str) -> bool:
    try:
        page.goto(url, timeout=5_000)
        return True
    except Exception:
        return False
