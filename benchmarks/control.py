"""Control: the MPC solve time at h = 20 and h = 50 (OSQP, warm-started, along
closed-loop missions) beside the exact active-set solver daqp on the same problems
(time and first-input accuracy); one control step inside the agent (telemetry
received -> setpoint sent) from a real lockstep mission; and that mission's time
against the lower bound of the same legs at 5 m/s and 1.5 m/s^2 plus the holds.

Run: .venv/bin/python benchmarks/control.py
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from protocol.plan import load_plan  # noqa: E402
from ground_station.run_report import mission_time_lower_bound_s  # noqa: E402
from uav_agent import trajectory  # noqa: E402
from uav_agent.formation_mpc import FormationMpc, MpcSettings  # noqa: E402
from protocol.model import load_model  # noqa: E402


def solve_times(h: int, steps: int = 600) -> dict:
    import daqp
    model = load_model()
    mpc = FormationMpc(model, MpcSettings(horizon=h))
    P, A, _, _ = mpc.qp()
    H = (P + sp.triu(P, 1).T).toarray()
    Ad = A.toarray()
    x = np.zeros(6)
    osqp_t, daqp_t, err = [], [], []
    targets = [np.array([40.0, 30.0]), np.array([5.0, -20.0]), np.array([-30.0, 10.0])]
    for target in targets:
        for _ in range(steps // len(targets)):
            rp, rv = trajectory.straight_line(x[[0, 3]], target, 4.5, 0.05, h)
            r = mpc.solve(x, rp, rv)
            osqp_t.append(r.solve_time_s)
            lo, hi = mpc._last_bounds
            lo, hi = np.maximum(lo, -1e9), np.minimum(hi, 1e9)
            sense = np.where(np.isclose(lo, hi), 5, 0).astype(np.int32)
            t0 = time.perf_counter()
            z, _, flag, _ = daqp.solve(H, mpc._last_q, Ad, hi, lo, sense)
            daqp_t.append(time.perf_counter() - t0)
            err.append(float(np.abs(z[h * 6:h * 6 + 2] - r.input_m_s).max()))
            x = mpc.Ad @ x + mpc.Bd @ r.input_m_s
    o, d, e = np.array(osqp_t) * 1e3, np.array(daqp_t) * 1e3, np.array(err)
    return {"h": h, "osqp_median_ms": np.median(o), "osqp_p99_ms": np.percentile(o, 99),
            "daqp_median_ms": np.median(d), "daqp_p99_ms": np.percentile(d, 99), "max_input_error_m_s": e.max(),
            "share_within_1e-3": float((e <= 1e-3).mean())}


def mission() -> tuple[dict, dict, float]:
    out = Path(tempfile.mkdtemp(prefix="mc-bench-")) / "run"
    subprocess.run([str(Path(sys.executable).with_name("mc-demo")), "--lockstep", "--out", str(out), "--gnss-error",
                    "off", "--relloc", "off", "--fleet", "benchcontrol"], capture_output=True, timeout=600)
    summary = json.loads((out / "summary.json").read_text())
    steps = {}
    for uav in (1, 2):
        text = (out / "logs" / f"agent{uav}.log").read_text()
        m = re.search(r"control steps: (\d+), median ([\d.]+) ms, p99 ([\d.]+) ms", text)
        steps[uav] = tuple(float(g) for g in m.groups()) if m else None
    return summary, steps, mission_time_lower_bound_s(load_plan(out / "plan.json"))


def main() -> None:
    print("MPC solve along closed-loop legs (OSQP warm-started) and daqp on the same QPs")
    for h in (20, 50):
        r = solve_times(h)
        print(f"  h={h}: OSQP median {r['osqp_median_ms']:.2f} ms p99 {r['osqp_p99_ms']:.2f} ms | daqp median "
              f"{r['daqp_median_ms']:.2f} ms p99 {r['daqp_p99_ms']:.2f} ms | ratio OSQP/daqp "
              f"{r['osqp_median_ms'] / r['daqp_median_ms']:.2f} | first input vs exact: max "
              f"{r['max_input_error_m_s']:.1e} m/s, {r['share_within_1e-3'] * 100:.1f} % within 1e-3")
    summary, steps, bound = mission()
    for uav, s in steps.items():
        if s:
            print(f"  agent {uav} control step (telemetry -> setpoint, h=40): {int(s[0])} steps, median {s[1]:.2f} ms,"
                  f" p99 {s[2]:.2f} ms (target p99 <= 5 ms)")
    fe = summary["formation_error_transit_m"]
    print(f"  paper-like mission (lockstep, GNSS error off): mission time {summary['mission_time_s']:.1f} s, lower "
          f"bound {bound:.1f} s, ratio {summary['mission_time_s'] / bound:.2f} (target <= 1.2); formation error in "
          f"transit rms {fe['rms']} m, max {fe['max']} m; captures within tolerance "
          f"{summary['captures_within_tolerance']}/{summary['constellations']}")


if __name__ == "__main__":
    main()
