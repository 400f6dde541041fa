"""A run judged from the simulator's ground truth (design.md, "How a run is judged"):
summary.json's figures and the per-capture verdicts, never from what agents believe."""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from protocol.downward_camera import footprint, polygon_overlap
from protocol.messages import LOCALIZATION
from protocol.plan import Plan, load_plan


SYNC_TOL_S = 0.1
POS_TOL_M = 0.2
GNSS_TOL_M = 3.0       # the leader's absolute error with GNSS error on, where captures.csv has no nav_error_m
SPEED_TOL_M_S = 0.1
HEADING_TOL_DEG = 5.0


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    data = np.array(body, dtype=float) if body else np.zeros((0, len(header)))
    return {name: data[:, i] for i, name in enumerate(header)}


@dataclass
class Track:
    """One UAV's truth, resampled on the common time base."""
    t: np.ndarray
    pos: np.ndarray        # (T, 3)
    vel: np.ndarray
    att_deg: np.ndarray    # (T, 3) roll, pitch, yaw


@dataclass
class CaptureVerdict:
    step: int
    constellation: int
    t_s: float
    sync_s: float
    formation_error_m: float
    leader_error_m: float
    follower_error_m: float
    speeds_m_s: tuple[float, float]
    heading_errors_deg: tuple[float, float]
    ok: bool
    problems: list[str] = field(default_factory=list)


def tracks(truth: dict[str, np.ndarray]) -> tuple[Track, Track]:
    out = []
    for uav in (1, 2):
        sel = truth["uav"] == uav
        g = lambda *k: np.column_stack([truth[c][sel] for c in k])
        out.append(Track(truth["t_s"][sel], g("north_m", "east_m", "down_m"), g("vn_m_s", "ve_m_s", "vd_m_s"),
                         g("roll_deg", "pitch_deg", "yaw_deg")))
    lead, fol = out
    n = min(len(lead.t), len(fol.t))
    return (Track(lead.t[:n], lead.pos[:n], lead.vel[:n], lead.att_deg[:n]),
            Track(fol.t[:n], fol.pos[:n], fol.vel[:n], fol.att_deg[:n]))


def angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


NAV_SMOOTHING_TOL_M = 0.5     # beyond the GNSS bias: the agent's estimator lags its drift


def judge_captures(plan: Plan, caps: dict[str, np.ndarray], lead: Track, fol: Track,
                   abs_tol_m: float) -> list[CaptureVerdict]:
    verdicts = []
    order = list(plan.order)
    for step, cid in enumerate(order):
        rows = [(caps["t_s"][i], int(caps["uav"][i]), i) for i in range(len(caps.get("t_s", [])))
                if int(caps["constellation"][i]) == cid]
        c = plan.by_id[cid]
        times = {u: t for t, u, _ in rows}
        if 1 not in times or 2 not in times:
            verdicts.append(CaptureVerdict(step, cid, math.nan, math.nan, math.nan, math.nan, math.nan,
                                           (math.nan, math.nan), (math.nan, math.nan), False, ["not captured"]))
            continue
        k1, k2 = (int(np.argmin(np.abs(tr.t - times[u]))) for tr, u in ((lead, 1), (fol, 2)))
        offset = plan.offset(cid)
        rel = fol.pos[k2, :2] - lead.pos[k1, :2]
        lp = np.array([c.poses[0].north_m, c.poses[0].east_m])
        fp = np.array([c.poses[1].north_m, c.poses[1].east_m])
        v = CaptureVerdict(
            step, cid, float(times[1]), abs(times[1] - times[2]), float(np.linalg.norm(rel - offset)),
            float(np.linalg.norm(lead.pos[k1, :2] - lp)), float(np.linalg.norm(fol.pos[k2, :2] - fp)),
            (float(np.linalg.norm(lead.vel[k1])), float(np.linalg.norm(fol.vel[k2]))),
            (angle_diff_deg(lead.att_deg[k1, 2], c.poses[0].yaw_deg),
             angle_diff_deg(fol.att_deg[k2, 2], c.poses[1].yaw_deg)), True)
        if len([r for r in rows if r[1] == 1]) > 1 or len([r for r in rows if r[1] == 2]) > 1:
            v.problems.append("captured more than once")
        if v.sync_s > SYNC_TOL_S:
            v.problems.append(f"captures {v.sync_s:.2f} s apart")
        if v.formation_error_m > POS_TOL_M:
            v.problems.append(f"formation error {v.formation_error_m:.2f} m")
        if max(v.speeds_m_s) > SPEED_TOL_M_S:
            v.problems.append(f"moving at {max(v.speeds_m_s):.2f} m/s")
        if max(v.heading_errors_deg) > HEADING_TOL_DEG:
            v.problems.append(f"heading off by {max(v.heading_errors_deg):.1f} deg")
        tol = abs_tol_m
        if "nav_error_m" in caps and abs_tol_m > POS_TOL_M:      # its GNSS error at that moment, as simulated
            tol = float(caps["nav_error_m"][[i for _, u, i in rows if u == 1][0]]) + NAV_SMOOTHING_TOL_M
        if v.leader_error_m > tol:
            v.problems.append(f"leader {v.leader_error_m:.2f} m from its pose (tolerance {tol:.2f} m)")
        v.ok = not v.problems
        verdicts.append(v)
    times = [v.t_s for v in verdicts if not math.isnan(v.t_s)]
    if times != sorted(times):
        for v in verdicts:
            v.problems.append("captures out of plan order")
            v.ok = False
    return verdicts


def recorded_formation(run: Path) -> dict[str, np.ndarray] | None:
    """The leader's planned formation offsets (formation.csv), if it wrote them."""
    path = run / "formation.csv"
    return read_csv(path) if path.exists() else None


def active_offsets(plan: Plan, t: np.ndarray, verdicts: list[CaptureVerdict],
                   formation: dict[str, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The reference formation offset and step index at every time: step i from the
    capture of step i-1 to its own capture, with constellation i's offset; where the
    leader recorded the offset it planned (formation.csv: smooth transitions blend
    it along each leg), that one."""
    steps = np.zeros(len(t), int)
    for v in verdicts:
        if not math.isnan(v.t_s):
            steps[t > v.t_s + 1e-6] = v.step + 1
    steps = np.minimum(steps, len(plan.order) - 1)
    offsets = np.array([plan.offset(plan.order[s]) for s in range(len(plan.order))])
    out = offsets[steps]
    if formation and len(formation.get("t_s", [])) > 1:
        ft = formation["t_s"]
        inside = t <= ft[-1]                       # before the first row: its offset
        for c, name in enumerate(("offset_north_m", "offset_east_m")):
            out[inside, c] = np.interp(t[inside], ft, formation[name])
    return out, steps


def stats(x: np.ndarray) -> dict:
    if len(x) == 0:
        return {"rms": None, "p95": None, "max": None}
    return {"rms": round(float(np.sqrt(np.mean(x ** 2))), 4), "p95": round(float(np.percentile(x, 95)), 4),
            "max": round(float(np.max(x)), 4)}


def summarize(run_dir: str | Path, gnss_error: bool = True) -> tuple[dict, list[CaptureVerdict]]:
    run = Path(run_dir)
    plan = load_plan(run / "plan.json")
    lead, fol = tracks(read_csv(run / "truth.csv"))
    caps = read_csv(run / "captures.csv")
    abs_tol = GNSS_TOL_M if gnss_error else POS_TOL_M
    verdicts = judge_captures(plan, caps, lead, fol, abs_tol)
    alt = plan.flight_altitude_m
    at_alt = np.flatnonzero(np.abs(lead.pos[:, 2] + alt) < 1.0)
    t_start = float(lead.t[at_alt[0]]) if len(at_alt) else float(lead.t[0])
    cap_times = [v.t_s for v in verdicts if not math.isnan(v.t_s)]
    t_end = max(cap_times) if cap_times else float(lead.t[-1])
    win = (lead.t >= t_start) & (lead.t <= t_end)
    offsets, steps = active_offsets(plan, lead.t, verdicts, recorded_formation(run))
    err_vec = fol.pos[:, :2] - lead.pos[:, :2] - offsets
    err = np.linalg.norm(err_vec, axis=1)
    lead_targets = np.array([[plan.by_id[plan.order[s]].poses[0].north_m, plan.by_id[plan.order[s]].poses[0].east_m]
                             for s in steps])
    holding = (np.linalg.norm(lead.pos[:, :2] - lead_targets, axis=1) < 1.0 + abs_tol) & (
        np.linalg.norm(lead.vel[:, :2], axis=1) < 0.3)
    cam = plan.downward_camera
    overlap = np.array([polygon_overlap(footprint(cam, lead.pos[k], np.radians(lead.att_deg[k])),
                                        footprint(cam, fol.pos[k], np.radians(fol.att_deg[k])))
                        for k in np.flatnonzero(win)])
    flown = float(np.linalg.norm(np.diff(lead.pos[win, :2], axis=0), axis=1).sum()) if win.sum() > 1 else 0.0
    relloc = _relloc_error(run, lead, fol)
    fused = _fused_error(run, lead, fol, holding, (t_start, t_end))
    summary = {
        "mission_time_s": round(t_end - t_start, 2),
        "flight_time_s": round(t_end, 2),
        "constellations": len(plan.order),
        "captured": sum(1 for v in verdicts if not math.isnan(v.t_s)),
        "captures_within_tolerance": sum(1 for v in verdicts if v.ok),
        "formation_error_m": stats(err[win]),
        "formation_error_transit_m": stats(err[win & ~holding]),
        "formation_error_holding_m": stats(err[win & holding]),
        "relloc_error_m": relloc,
        "relloc_fused_error_m": fused,
        "downward_overlap_min": round(float(overlap.min()), 4) if len(overlap) else None,
        "downward_overlap_below_50pct_s": round(float((overlap < 0.5).sum() * np.median(np.diff(lead.t))), 2)
        if len(overlap) > 1 else None,
        "leader_path_m": plan.leader_path_m,
        "flown_leader_path_m": round(flown, 2),
        "downward_camera": {"hfov_deg": cam.hfov_deg, "vfov_deg": round(cam.vfov_deg, 3), "width_px": cam.width_px,
                            "height_px": cam.height_px},
        "capture_verdicts": [{"step": v.step, "constellation": v.constellation, "t_s": v.t_s,
                              "sync_s": _r(v.sync_s), "formation_error_m": _r(v.formation_error_m),
                              "leader_error_m": _r(v.leader_error_m), "follower_error_m": _r(v.follower_error_m),
                              "speeds_m_s": [_r(s) for s in v.speeds_m_s], "ok": v.ok, "problems": v.problems}
                             for v in verdicts],
        "judged_from": "simulator ground truth (truth.csv, captures.csv)",
    }
    return summary, verdicts


def _r(x: float) -> float | None:
    return None if math.isnan(x) else round(float(x), 4)


def _relloc_error(run: Path, lead: Track, fol: Track) -> dict:
    path = run / "relloc.csv"
    if not path.exists():
        return {"rms": None, "p95": None, "max": None, "fixes": 0}
    r = read_csv(path)
    if not r or len(r.get("t_s", [])) == 0:
        return {"rms": None, "p95": None, "max": None, "fixes": 0}
    valid = r["valid"] > 0.5
    true_rel = np.column_stack([np.interp(r["t_s"], lead.t, fol.pos[:, i] - lead.pos[:, i]) for i in range(3)])
    est = np.column_stack([r["rel_north_m"], r["rel_east_m"], r["rel_down_m"]])
    e = np.linalg.norm((est - true_rel)[valid, :2], axis=1)
    return {**stats(e), "fixes": int(valid.sum())}


def _fused_error(run: Path, lead: Track, fol: Track, holding: np.ndarray, window: tuple[float, float]) -> dict:
    """The relative position the follower flew on (localization.csv) against truth,
    while holding and in transit, over the mission's ``window`` (leader at altitude to
    the last capture) where it was on relative localization."""
    path = run / "localization.csv"
    r = read_csv(path) if path.exists() else {}
    if len(r.get("t_s", [])) == 0:
        return {"holding": stats(np.zeros(0)), "transit": stats(np.zeros(0)), "on_relative_fraction": 0.0}
    on = (r["state"] == LOCALIZATION.index("relative")) & (r["t_s"] >= window[0]) & (r["t_s"] <= window[1])
    true_rel = np.column_stack([np.interp(r["t_s"], lead.t, fol.pos[:, i] - lead.pos[:, i]) for i in range(2)])
    e = np.linalg.norm(np.column_stack([r["rel_north_m"], r["rel_east_m"]]) - true_rel, axis=1)
    hold = np.interp(r["t_s"], lead.t, holding.astype(float)) > 0.5
    inside = (r["t_s"] >= window[0]) & (r["t_s"] <= window[1])
    return {"holding": stats(e[on & hold]), "transit": stats(e[on & ~hold]),
            "on_relative_fraction": round(float(on.sum() / max(inside.sum(), 1)), 4)}


def leg_time_lower_bound_s(distance_m: float, speed_m_s: float = 5.0, accel_m_s2: float = 1.5) -> float:
    """Rest-to-rest time over ``distance_m`` under speed and acceleration limits."""
    d_ramp = speed_m_s ** 2 / accel_m_s2
    if distance_m <= d_ramp:
        return 2.0 * math.sqrt(distance_m / accel_m_s2)
    return 2.0 * speed_m_s / accel_m_s2 + (distance_m - d_ramp) / speed_m_s


def mission_time_lower_bound_s(plan: Plan, hold_s: float = 2.0) -> float:
    """The plan's legs (each the longer UAV leg) flown at 5 m/s and 1.5 m/s^2, plus
    the hold before every capture; the first leg starts where the UAVs reached altitude."""
    pts = [np.array(plan.start[:2], float)]
    for c in plan.steps():
        pts.append(np.array([[p.north_m, p.east_m] for p in c.poses]))
    legs = [float(np.linalg.norm(b - a, axis=1).max()) for a, b in zip(pts[:-1], pts[1:])]
    return sum(leg_time_lower_bound_s(d) for d in legs) + hold_s * len(legs)
