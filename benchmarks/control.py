"""Control: the MPC solve time at h = 20 and h = 50 along closed-loop legs, the two
solvers side by side on the same QPs (daqp on the condensed problem, the default;
OSQP warm-started on the sparse one), each first input against the exact solution
of the same QP (daqp from scratch on the sparse form); one control step inside the agent (telemetry
received -> setpoint sent) from a real lockstep mission; and that mission's time
against the lower bound of the same legs at 5 m/s and 1.5 m/s^2 plus the holds.

Run: .venv/bin/python benchmarks/control.py
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from protocol.plan import load_plan  # noqa: E402
from ground_station.reports.run_report import mission_time_lower_bound_s  # noqa: E402
from uav_agent import trajectory  # noqa: E402
from uav_agent.formation_mpc import FormationMpc, MpcSettings  # noqa: E402
from protocol.model import load_model  # noqa: E402


def _exact_first_input(h: int, H: np.ndarray, A: np.ndarray, q: np.ndarray, bounds) -> np.ndarray:
    """A QP of the MPC (its sparse form) solved from scratch by daqp."""
    import daqp
    lo, hi = np.maximum(bounds[0], -1e9), np.minimum(bounds[1], 1e9)
    sense = np.where(np.isclose(lo, hi), 5, 0).astype(np.int32)
    z, _, flag, _ = daqp.solve(H, q, A, hi, lo, sense)
    assert flag >= 1, flag
    return z[h * 6:h * 6 + 2]


def solve_times(h: int, steps: int = 600) -> dict:
    """Both solvers on the same QPs: the closed loop flown on the default solver's inputs
    and recorded, OSQP then run along the same states (each solver timed on its own),
    and every first input compared with the exact solution of its QP afterwards."""
    model = load_model()
    default, sparse = (FormationMpc(model, MpcSettings(horizon=h, solver=n)) for n in ("daqp", "osqp"))
    x, loop = np.zeros(6), []
    for target in (np.array([40.0, 30.0]), np.array([5.0, -20.0]), np.array([-30.0, 10.0])):
        for _ in range(steps // 3):
            rp, rv = trajectory.straight_line(x[[0, 3]], target, 4.5, 0.05, h)
            r = default.solve(x, rp, rv)
            loop.append((x, rp, rv, r, *default.last_qp()))
            x = default.Ad @ x + default.Bd @ r.input_m_s
    others = [sparse.solve(x0, rp, rv) for x0, rp, rv, *_ in loop]
    P, A, _, _ = sparse.qp()
    H, Ad = (P + sp.triu(P, 1).T).toarray(), A.toarray()
    exact = [_exact_first_input(h, H, Ad, q, bounds) for *_, q, bounds in loop]
    out = {"h": h}
    for name, results in (("daqp", [step[3] for step in loop]), ("osqp", others)):
        t = np.array([r.solve_time_s for r in results]) * 1e3
        e = np.array([np.abs(r.input_m_s - u).max() for r, u in zip(results, exact)])
        out[name] = {"median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99)),
                     "max_ms": float(t.max()), "max_input_error_m_s": float(e.max()),
                     "share_within_1e-3": float((e <= 1e-3).mean())}
    return out


def mission(config: Path | None = None) -> tuple[dict, dict, float]:
    out = Path(tempfile.mkdtemp(prefix="mc-bench-")) / "run"
    extra = ["--config", str(config)] if config else []
    subprocess.run([str(Path(sys.executable).with_name("mc-demo")), "--lockstep", "--out", str(out), "--gnss-error",
                    "off", "--relloc", "off", "--capture-images", "off", "--fleet", "benchcontrol", *extra],
                   capture_output=True, timeout=600)
    summary = json.loads((out / "summary.json").read_text())
    return summary, summary["control_step_ms"], mission_time_lower_bound_s(load_plan(out / "plan.json"))


def main() -> None:
    print("MPC solve along closed-loop legs: daqp on the condensed problem (default) and OSQP on the sparse one,"
          " the same QPs, each against the exact solution")
    for h in (20, 50):
        r = solve_times(h)
        for name in ("daqp", "osqp"):
            v = r[name]
            print(f"  h={h} {name}: median {v['median_ms']:.3f} ms p99 {v['p99_ms']:.3f} ms max {v['max_ms']:.2f} ms |"
                  f" first input vs exact: max {v['max_input_error_m_s']:.1e} m/s,"
                  f" {v['share_within_1e-3'] * 100:.1f} % within 1e-3")
        print(f"  h={h} ratio OSQP/daqp: median {r['osqp']['median_ms'] / r['daqp']['median_ms']:.1f},"
              f" p99 {r['osqp']['p99_ms'] / r['daqp']['p99_ms']:.1f} (targets at h=50, default: median <= 0.5 ms,"
              " p99 <= 2 ms)")
    osqp = Path(tempfile.mkdtemp(prefix="mc-bench-")) / "osqp.yaml"
    osqp.write_text("control: {solver: osqp}\n")
    for name, config in (("daqp", None), ("osqp", osqp)):
        summary, steps, bound = mission(config)
        for uav, s in sorted(steps.items()):
            mpc = summary["mpc_solve_ms"][uav]
            print(f"  {name} mission, agent {uav} (h=40): control step median {s['median']:.2f} ms, p99 {s['p99']:.2f}"
                  f" ms, max {s['max']:.2f} ms; MPC solve median {mpc['median']:.2f} ms, p99 {mpc['p99']:.2f} ms")
        fe = summary["formation_error_transit_m"]
        print(f"  {name} paper-like mission (lockstep, GNSS error off): mission time {summary['mission_time_s']:.1f} s,"
              f" lower bound {bound:.1f} s, ratio {summary['mission_time_s'] / bound:.2f}; formation error in transit"
              f" rms {fe['rms']} m, max {fe['max']} m; captures within tolerance"
              f" {summary['captures_within_tolerance']}/{summary['constellations']}")


if __name__ == "__main__":
    main()
