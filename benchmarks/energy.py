"""Sorties by energy: the plan's predicted energy per sortie against the flown (the
simulator's packs, battery.csv), the lowest pack against the reserve, and the mission
time against the plan by time (the baseline, planned in the same run).

Scenes: the shipped scene with a battery (scenes/sorties.yaml), two test scenes, and
scenes generated here with a seed (buildings placed at random, a battery sized for
about two sorties), each in still air and in wind (6 m/s with 1.5 m/s gusts, from a
random direction). Every energy plan is flown in lockstep (mc-demo, no capture images).

Run: .venv/bin/python benchmarks/energy.py [--generated N] [--seed S] [--quick]
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ground_station.planning.planner import make_plan  # noqa: E402
from protocol.errors import PlanningError  # noqa: E402
from protocol.plan import load_plan  # noqa: E402
from protocol.scene import Wind, load_scene  # noqa: E402

SHIPPED = ("scenes/sorties.yaml", "tests/data/one_building_sorties.yaml", "tests/data/far_building_wind.yaml")
WIND_M_S, GUST_M_S = 6.0, 1.5


def generated(rng: np.random.Generator, out: Path, index: int) -> Path:
    """A scene of 1-3 buildings 40-160 m from the starts, its battery for about two sorties."""
    cuboids = []
    while len(cuboids) < rng.integers(1, 4):
        c = rng.uniform([40.0, -60.0], [160.0, 120.0])
        if all(np.linalg.norm(c - np.array(o["center"])) > 40.0 for o in cuboids):
            cuboids.append({"center": [round(float(v), 1) for v in c],
                            "size": [round(float(v), 1) for v in rng.uniform(10.0, 20.0, 2)],
                            "yaw_deg": round(float(rng.uniform(0, 90)), 1),
                            "height_m": round(float(rng.uniform(10.0, 25.0)), 1)})
    doc = {"name": f"generated-{index}", "flight_altitude_m": 40,
           "camera": {"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 1024},
           "min_resolution_px_per_m": 25, "start": [[0.0, 0.0], [0.0, 8.0]], "cuboids": cuboids,
           "battery": {"endurance_s": 3600, "reserve": 0.2, "swap_s": 20}}
    path = out / f"generated_{index}.yaml"
    path.write_text(yaml.safe_dump(doc))
    whole = make_plan(load_scene(path)).teams[0].sortie_energy_pct[0] / 100 * 3600     # hover-seconds for all
    endurance = whole / 0.8 / 1.6
    for _ in range(8):                              # ... and enough for the farthest constellation alone
        doc["battery"]["endurance_s"] = round(endurance)
        path.write_text(yaml.safe_dump(doc))
        try:
            make_plan(load_scene(path))
            doc["battery"]["endurance_s"] = round(endurance * 1.3)       # room for the wind
            path.write_text(yaml.safe_dump(doc))
            return path
        except PlanningError:
            endurance *= 1.15
    return path


def with_wind(path: Path, wind: Wind | None, out: Path) -> Path:
    doc = yaml.safe_load(path.read_text())
    doc.pop("wind", None)
    if wind is not None:
        doc["wind"] = wind.to_doc()
    if "geojson" in doc:
        doc["geojson"] = str((path.parent / doc["geojson"]).resolve())
    dest = out / f"{path.stem}_{'wind' if wind else 'still'}.yaml"
    dest.write_text(yaml.safe_dump(doc))
    return dest


def fly(scene_path: Path, out: Path, seed: int) -> dict:
    cmd = [str(ROOT / ".venv/bin/mc-demo"), "--scene", str(scene_path), "--lockstep", "--capture-images", "off",
           "--out", str(out), "--seed", str(seed), "--timeout", "1500"]
    t0 = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.monotonic() - t0
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    return {"exit": done.returncode, "wall_s": wall, "summary": summary}


def run_case(name: str, scene_path: Path, work: Path, seed: int) -> dict:
    scene = load_scene(scene_path)
    make_plan(scene)                                                    # a PlanningError before any flight
    by_time = make_plan(scene, sortie_energy_model=False)
    out = work / f"run_{scene_path.stem}"
    run = fly(scene_path, out, seed)
    plan = load_plan(out / "plan.json")                                # the plan mc-demo flew
    team = plan.teams[0]
    s = run["summary"]
    rows = []
    for f in s.get("flights", []):
        i = f["flight"] - 1
        planned = team.sorties[i] if i < len(team.sorties) else ()
        as_planned = tuple(sorted(f["captures"])) == tuple(sorted(planned))
        flown = f["battery_used_pct"]
        rows.append({"sortie": f["flight"], "planned_pct": team.sortie_energy_pct[i] if as_planned else None,
                     "flown_pct": round(flown, 2), "as_planned": as_planned})
    lowest = min((v for v in s.get("battery_min_pct", {}).values() if v is not None), default=math.nan)
    return {"case": name, "sorties": len(team.sorties), "sorties_by_time": len(by_time.teams[0].sorties),
            "plan_s": team.cost_s, "plan_by_time_s": by_time.teams[0].cost_s, "flown_s": _flown_s(s),
            "lowest_pct": lowest, "reserve_pct": 100 * scene.battery.reserve, "rows": rows,
            "complete": run["exit"] == 0, "wall_s": round(run["wall_s"], 1)}


def _flown_s(summary: dict) -> float:
    flights = summary.get("flights", [])
    return round(flights[-1]["landing_s"] - flights[0]["takeoff_s"], 1) if flights else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generated", type=int, default=3, help="generated scenes (default 3)")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--quick", action="store_true", help="the test scenes only, in still air and in wind")
    ap.add_argument("--generated-only", action="store_true", help="the generated scenes alone")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    results = []
    with tempfile.TemporaryDirectory(prefix="mc-energy-") as tmp:
        work = Path(tmp)
        sources = [] if args.generated_only else [ROOT / p for p in (SHIPPED[1:] if args.quick else SHIPPED)]
        sources += [] if args.quick else [generated(rng, work, i) for i in range(args.generated)]
        for src in sources:
            winds = [None] if "wind" in src.stem else [None, Wind(WIND_M_S, float(rng.uniform(0, 360)), GUST_M_S)]
            if "wind" in src.stem:
                winds = [load_scene(src).wind]
            for wind in winds:
                label = f"{src.stem} {'%.0f m/s from %.0f deg' % (wind.speed_m_s, wind.from_deg) if wind else 'still'}"
                try:
                    results.append(run_case(label, with_wind(src, wind, work), work, args.seed))
                except PlanningError as exc:
                    print(f"{label}: not planned: {exc}")
                    continue
                _print(results[-1])
                sys.stdout.flush()
    _summary(results)


def _print(r: dict) -> None:
    ratio = r["plan_s"] / r["plan_by_time_s"] if r["plan_by_time_s"] else math.nan
    print(f"{r['case']}: {r['sorties']} sorties (by time {r['sorties_by_time']}), mission planned {r['plan_s']:.0f} s "
          f"({ratio:.3f}x the plan by time, {r['plan_by_time_s']:.0f} s), flown {r['flown_s']} s, lowest pack "
          f"{r['lowest_pct']:.1f} % (reserve {r['reserve_pct']:.0f} %), "
          f"{'complete' if r['complete'] else 'NOT COMPLETE'}, wall {r['wall_s']} s")
    for row in r["rows"]:
        if row["planned_pct"] is None:
            print(f"    sortie {row['sortie']}: flown {row['flown_pct']:.1f} % (ended early: not as planned)")
        else:
            err = (row["planned_pct"] - row["flown_pct"]) / row["flown_pct"]
            print(f"    sortie {row['sortie']}: planned {row['planned_pct']:.1f} %, flown {row['flown_pct']:.1f} % "
                  f"({err:+.1%})")


def _summary(results: list[dict]) -> None:
    errs = [abs(row["planned_pct"] - row["flown_pct"]) / row["flown_pct"] for r in results for row in r["rows"]
            if row["planned_pct"] is not None]
    early = sum(1 for r in results for row in r["rows"] if row["planned_pct"] is None)
    below = [r["case"] for r in results if not r["lowest_pct"] >= r["reserve_pct"]]
    ratios = [r["plan_s"] / r["plan_by_time_s"] for r in results if r["plan_by_time_s"]]
    print(f"\n{len(results)} missions: {len(errs)} sorties as planned, predicted energy within "
          f"{max(errs, default=math.nan):.1%} of the flown (median {np.median(errs) if errs else math.nan:.1%}); "
          f"{early} flights ended early; packs below the reserve: {', '.join(below) or 'none'}; "
          f"mission time against the plan by time: median {np.median(ratios):.3f}x, worst {max(ratios):.3f}x")


if __name__ == "__main__":
    main()
