"""A run judged from the simulator's ground truth (design.md, "How a run is judged"):
summary.json's figures and the per-capture verdicts, never from what agents believe."""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from protocol.downward_camera import footprints, overlaps
from protocol.messages import LOCALIZATION
from protocol.plan import Plan, load_plan
from protocol.scene import building_outlines

from .sortie_report import battery_summary, flights, working_mask


SYNC_TOL_S = 0.1
PASS_SYNC_TOL_S = 0.002       # a fly-through's images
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
    step: int                      # within its team's order
    constellation: int
    t_s: float
    sync_s: float
    formation_error_m: float       # the worst follower's
    leader_error_m: float
    follower_error_m: float        # the worst follower's
    speeds_m_s: tuple[float, ...]  # the team's, leader first
    heading_errors_deg: tuple[float, ...]
    ok: bool
    problems: list[str] = field(default_factory=list)
    team: int = 0
    formation_errors_m: tuple[float, ...] = ()     # per follower
    velocity_spread_m_s: float = 0.0               # the worst follower's velocity against the leader's


def fleet_tracks(truth: dict[str, np.ndarray]) -> dict[int, Track]:
    """Every UAV's truth, cut to the common length."""
    out = {}
    for uav in sorted({int(u) for u in truth["uav"]}):
        sel = truth["uav"] == uav
        g = lambda *k: np.column_stack([truth[c][sel] for c in k])
        out[uav] = Track(truth["t_s"][sel], g("north_m", "east_m", "down_m"), g("vn_m_s", "ve_m_s", "vd_m_s"),
                         g("roll_deg", "pitch_deg", "yaw_deg"))
    n = min(len(tr.t) for tr in out.values())
    return {u: Track(tr.t[:n], tr.pos[:n], tr.vel[:n], tr.att_deg[:n]) for u, tr in out.items()}


def tracks(truth: dict[str, np.ndarray]) -> tuple[Track, Track]:
    """The pair's truth: UAVs 1 and 2."""
    every = fleet_tracks(truth)
    return every[1], every[2]


def angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


NAV_SMOOTHING_TOL_M = 0.5     # beyond the GNSS bias: the agent's estimator lags its drift


def judge_captures(plan: Plan, caps: dict[str, np.ndarray], every: dict[int, Track], abs_tol_m: float,
                   team: int = 0) -> list[CaptureVerdict]:
    """One verdict per constellation of team ``team``, in its order (design.md: each
    follower judged against its team's leader)."""
    uavs = plan.teams[team].uavs
    verdicts = []
    for step, cid in enumerate(plan.teams[team].order):
        rows = [(caps["t_s"][i], int(caps["uav"][i]), i) for i in range(len(caps.get("t_s", [])))
                if int(caps["constellation"][i]) == cid]
        times = {u: t for t, u, _ in rows}
        if not all(u in times for u in uavs):
            nan = (math.nan,) * len(uavs)
            verdicts.append(CaptureVerdict(step, cid, math.nan, math.nan, math.nan, math.nan, math.nan, nan, nan,
                                           False, ["not captured"], team))
            continue
        v = _verdict(plan, cid, step, team, times, every)
        if any(sum(1 for r in rows if r[1] == u) > 1 for u in uavs):
            v.problems.append("captured more than once")
        v.problems += _tolerance_problems(v, plan.capture.fly_through)
        tol = abs_tol_m
        if "nav_error_m" in caps and abs_tol_m > POS_TOL_M:      # its GNSS error at that moment, as simulated
            tol = float(caps["nav_error_m"][[i for _, u, i in rows if u == uavs[0]][0]]) + NAV_SMOOTHING_TOL_M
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


def _verdict(plan: Plan, cid: int, step: int, team: int, times: dict[int, float],
             every: dict[int, Track]) -> CaptureVerdict:
    uavs, c = plan.teams[team].uavs, plan.by_id[cid]
    at = {u: int(np.argmin(np.abs(every[u].t - times[u]))) for u in uavs}
    interp = lambda u, x: np.array([np.interp(times[u], every[u].t, x[:, i]) for i in range(x.shape[1])])
    pos = {u: interp(u, every[u].pos[:, :2]) for u in uavs}          # a moving team's capture instant
    vel = {u: interp(u, every[u].vel) for u in uavs}
    lead = uavs[0]
    formation = tuple(float(np.linalg.norm(pos[u] - pos[lead] - plan.offset(cid, j)))
                      for j, u in enumerate(uavs) if j)
    pose_err = [float(np.linalg.norm(pos[u] - c.poses[j].ne)) for j, u in enumerate(uavs)]
    return CaptureVerdict(
        step, cid, float(times[lead]), max(times.values()) - min(times.values()), max(formation), pose_err[0],
        max(pose_err[1:]), tuple(float(np.linalg.norm(vel[u])) for u in uavs),
        tuple(angle_diff_deg(every[u].att_deg[at[u], 2], c.poses[j].yaw_deg) for j, u in enumerate(uavs)), True,
        team=team, formation_errors_m=formation,
        velocity_spread_m_s=max(float(np.linalg.norm(vel[u] - vel[lead])) for u in uavs[1:]))


def _tolerance_problems(v: CaptureVerdict, fly_through: bool = False) -> list[str]:
    """design.md's capture rule; a fly-through's team moves, together, its images within 2 ms."""
    problems = []
    if v.sync_s > (PASS_SYNC_TOL_S if fly_through else SYNC_TOL_S):
        problems.append(f"captures {1000 * v.sync_s:.0f} ms apart")
    if v.formation_error_m > POS_TOL_M:
        problems.append(f"formation error {v.formation_error_m:.2f} m")
    if fly_through and v.velocity_spread_m_s > SPEED_TOL_M_S:
        problems.append(f"velocities {v.velocity_spread_m_s:.2f} m/s apart")
    if not fly_through and max(v.speeds_m_s) > SPEED_TOL_M_S:
        problems.append(f"moving at {max(v.speeds_m_s):.2f} m/s")
    if max(v.heading_errors_deg) > HEADING_TOL_DEG:
        problems.append(f"heading off by {max(v.heading_errors_deg):.1f} deg")
    return problems


def run_file(run: Path, plan: Plan, base: str, uav: int) -> Path:
    """A per-UAV run file: ``base.csv`` for one pair, ``base_uav<N>.csv`` otherwise (design.md)."""
    return run / (f"{base}.csv" if len(plan.uavs) == 2 else f"{base}_uav{uav}.csv")


def recorded_formation(run: Path, plan: Plan | None = None, team: int = 0) -> dict[int, dict] | None:
    """The leader's planned formation offsets per follower (formation.csv), if it wrote them."""
    path = run / "formation.csv" if plan is None else run_file(run, plan, "formation", plan.teams[team].uavs[0])
    if not path.exists():
        return None
    rows = read_csv(path)
    if "follower" not in rows:
        return {2: rows}
    return {int(f): {k: v[rows["follower"] == f] for k, v in rows.items()} for f in np.unique(rows["follower"])}


def active_offsets(plan: Plan, t: np.ndarray, verdicts: list[CaptureVerdict],
                   formation: dict[int, dict] | None = None, team: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Every follower's reference offset (len(t), m, 2) and the team's step index at
    every time: step i from the capture of step i-1 to its own capture, with
    constellation i's offsets; where the leader recorded the offsets it planned
    (formation.csv: smooth transitions blend them along each leg), those."""
    order, uavs = plan.teams[team].order, plan.teams[team].uavs
    steps = np.zeros(len(t), int)
    for v in verdicts:
        if not math.isnan(v.t_s):
            steps[t > v.t_s + 1e-6] = v.step + 1
    steps = np.minimum(steps, len(order) - 1)
    offsets = np.array([[plan.offset(cid, j) for j in range(1, len(uavs))] for cid in order])
    out = offsets[steps]
    for j, follower in enumerate(uavs[1:]):
        rows = (formation or {}).get(follower)
        if rows and len(rows.get("t_s", [])) > 1:
            ft = rows["t_s"]
            inside = t <= ft[-1]                       # before the first row: its offset
            for c, name in enumerate(("offset_north_m", "offset_east_m")):
                out[inside, j, c] = np.interp(t[inside], ft, rows[name])
    return out, steps


def stats(x: np.ndarray) -> dict:
    if len(x) == 0:
        return {"rms": None, "p95": None, "max": None}
    return {"rms": round(float(np.sqrt(np.mean(x ** 2))), 4), "p95": round(float(np.percentile(x, 95)), 4),
            "max": round(float(np.max(x)), 4)}


@dataclass
class TeamRun:
    """One team's flight against its plan, from truth."""
    team: int
    uavs: tuple[int, ...]
    verdicts: list[CaptureVerdict]
    offsets: np.ndarray            # (T, m, 2) each follower's reference offset
    steps: np.ndarray              # (T,) the team's step
    holding: np.ndarray            # (T,) the leader on its pose, slow
    error_vec: np.ndarray          # (T, m, 2) each follower's formation error

    @property
    def errors(self) -> np.ndarray:
        return np.linalg.norm(self.error_vec, axis=-1)


def team_runs(run: Path, plan: Plan, every: dict[int, Track], caps: dict, abs_tol_m: float,
              verdicts: list[CaptureVerdict] | None = None) -> list[TeamRun]:
    """Each team's run; ``verdicts``: the captures already judged (default: judged here)."""
    out = []
    for ti, team in enumerate(plan.teams):
        verdicts_ti = ([v for v in verdicts if v.team == ti] if verdicts is not None
                       else judge_captures(plan, caps, every, abs_tol_m, ti))
        lead = every[team.uavs[0]]
        offsets, steps = active_offsets(plan, lead.t, verdicts_ti, recorded_formation(run, plan, ti), ti)
        targets = np.array([plan.by_id[team.order[s]].poses[0].ne for s in steps])
        holding = (np.linalg.norm(lead.pos[:, :2] - targets, axis=1) < 1.0 + abs_tol_m) & (
            np.linalg.norm(lead.vel[:, :2], axis=1) < 0.3)
        err = np.stack([every[u].pos[:, :2] - lead.pos[:, :2] - offsets[:, j] for j, u in enumerate(team.uavs[1:])],
                       axis=1)
        out.append(TeamRun(ti, team.uavs, verdicts_ti, offsets, steps, holding, err))
    return out


def summarize(run_dir: str | Path, gnss_error: bool = True) -> tuple[dict, list[CaptureVerdict]]:
    run = Path(run_dir)
    plan = load_plan(run / "plan.json")
    every = fleet_tracks(read_csv(run / "truth.csv"))
    caps = read_csv(run / "captures.csv")
    abs_tol = GNSS_TOL_M if gnss_error else POS_TOL_M
    teams = team_runs(run, plan, every, caps, abs_tol)
    verdicts = [v for tr in teams for v in tr.verdicts]
    t = every[plan.uavs[0]].t
    window = _mission_window(plan, every, verdicts)
    win = (t >= window[0]) & (t <= window[1])
    working = {tr.team: win & working_mask(plan, tr.team, every[tr.uavs[0]], verdicts) for tr in teams}
    pooled = lambda f: np.concatenate([f(tr) for tr in teams]) if teams else np.zeros(0)
    err = pooled(lambda tr: tr.errors[working[tr.team]].ravel())
    err_hold = pooled(lambda tr: tr.errors[working[tr.team] & tr.holding].ravel())
    err_transit = pooled(lambda tr: tr.errors[working[tr.team] & ~tr.holding].ravel())
    overlap = _least_overlap(plan, every, working)
    lead0 = every[plan.uavs[0]]
    flown = float(np.linalg.norm(np.diff(lead0.pos[win, :2], axis=0), axis=1).sum()) if win.sum() > 1 else 0.0
    followers = [(tr, j, u) for tr in teams for j, u in enumerate(tr.uavs[1:])]
    cam = plan.downward_camera
    summary = {
        "mission_time_s": round(window[1] - window[0], 2),
        "flight_time_s": round(window[1], 2),
        "constellations": len(plan.constellations),
        "captured": sum(1 for v in verdicts if not math.isnan(v.t_s)),
        "captures_within_tolerance": sum(1 for v in verdicts if v.ok),
        "formation_error_m": stats(err),
        "formation_error_transit_m": stats(err_transit),
        "formation_error_holding_m": stats(err_hold),
        "relloc_error_m": _relloc_error([run_file(run, plan, "relloc", u) for _, _, u in followers],
                                        [(every[tr.uavs[0]], every[u]) for tr, _, u in followers]),
        "relloc_fused_error_m": _fused_error(run, plan, every, teams, window),
        "downward_overlap_min": round(float(overlap.min()), 4) if len(overlap) else None,
        "downward_overlap_below_50pct_s": round(float((overlap < 0.5).sum() * np.median(np.diff(t))), 2)
        if len(overlap) > 1 else None,
        "leader_path_m": plan.leader_path_m,
        "flown_leader_path_m": round(flown, 2),
        "downward_camera": {"hfov_deg": cam.hfov_deg, "vfov_deg": round(cam.vfov_deg, 3), "width_px": cam.width_px,
                            "height_px": cam.height_px},
        "capture_verdicts": [{"team": v.team, "step": v.step, "constellation": v.constellation, "t_s": v.t_s,
                              "sync_s": _r(v.sync_s), "formation_error_m": _r(v.formation_error_m),
                              "leader_error_m": _r(v.leader_error_m), "follower_error_m": _r(v.follower_error_m),
                              "speeds_m_s": [_r(s) for s in v.speeds_m_s], "ok": v.ok, "problems": v.problems}
                             for v in verdicts],
        "judged_from": "simulator ground truth (truth.csv, captures.csv)",
        **agent_timing(run, plan),
    }
    summary["min_roof_clearance_m"] = roof_clearance_m(plan, every)
    summary["min_building_distance_m"] = building_distance_m(plan, every)
    battery = read_csv(run / "battery.csv") if (run / "battery.csv").exists() else {}
    if len(battery.get("t_s", [])):
        summary.update(battery_summary(plan, battery, flights(plan, every, verdicts, battery), every))
    if len(plan.uavs) > 2:
        summary["views"] = plan.views
        summary["formation_error_by_uav_m"] = {str(u): stats(tr.errors[working[tr.team], j])
                                              for tr, j, u in followers}
        summary["captures_by_team"] = {str(plan.teams[tr.team].id): {
            "constellations": len(tr.verdicts), "captured": sum(1 for v in tr.verdicts if not math.isnan(v.t_s)),
            "within_tolerance": sum(1 for v in tr.verdicts if v.ok)} for tr in teams}
    if any(len(t.uavs) > 1 for t in plan.teams):
        least = float(mate_distance(plan, every)[win].min()) if win.any() else math.inf
        planned = plan.min_leg_separation_m or 0.0
        summary["min_mate_distance_m"] = round(least, 3)
        summary["mates_apart"] = bool(least >= planned - TEAM_SEPARATION_SLACK_M)
    if len(plan.teams) > 1:
        _, gap = team_distance(plan, every)
        least = float(gap[win].min()) if win.any() else float(gap.min())
        summary["min_team_distance_m"] = round(least, 3)
        summary["teams_apart"] = bool(least >= plan.min_team_separation_m - TEAM_SEPARATION_SLACK_M)
    return summary, verdicts


def roof_clearance_m(plan: Plan, every: dict[int, Track]) -> float | None:
    """The least height of any UAV over a roof it flew above, by truth (negative: it
    was inside the building); None if no UAV flew over a roof."""
    import shapely
    shapes = building_outlines(plan.cuboids, plan.polygons)
    least = None
    for tr in every.values():
        for ring, height in shapes:
            over = shapely.contains_xy(shapely.polygons(ring), tr.pos[:, 0], tr.pos[:, 1])
            if over.any():
                gap = float((-tr.pos[over, 2]).min()) - height
                least = gap if least is None else min(least, gap)
    return None if least is None else round(least, 3)


NEAR_BUILDING_M = 20.0      # farther from every building than this: min_building_distance_m is None
AIRBORNE_M = 1.0
MIN_BUILDING_DISTANCE_M = 1.0  # mc-demo fails a run that came nearer a building


def building_distance_m(plan: Plan, every: dict[int, Track], hz: float = 10.0) -> float | None:
    """The least distance from an airborne UAV to a building, by truth (every 1/hz s):
    to its walls below the roof, to its roof's edge or top above it (0 inside; the roof
    clearance says how deep). None if no UAV came within NEAR_BUILDING_M of one."""
    import shapely
    least = math.inf
    for tr in every.values():
        step = max(1, int(round(1.0 / (hz * np.median(np.diff(tr.t))))) if len(tr.t) > 1 else 1)
        pos = tr.pos[::step]
        pos = pos[-pos[:, 2] > AIRBORNE_M]
        for ring, height in building_outlines(plan.cuboids, plan.polygons):
            lo, hi = ring.min(axis=0) - NEAR_BUILDING_M, ring.max(axis=0) + NEAR_BUILDING_M
            near = pos[np.all((pos[:, :2] >= lo) & (pos[:, :2] <= hi), axis=1)]
            if len(near):
                across = shapely.distance(shapely.Polygon(ring), shapely.points(near[:, :2]))
                least = min(least, float(np.hypot(across, np.maximum(-near[:, 2] - height, 0.0)).min()))
    return round(least, 3) if least <= NEAR_BUILDING_M else None


def agent_timing(run: Path, plan: Plan) -> dict:
    """``control_step_ms`` and ``mpc_solve_ms`` per UAV id, from each agent's timing_uav<N>.json."""
    out: dict[str, dict] = {"control_step_ms": {}, "mpc_solve_ms": {}}
    for u in plan.uavs:
        path = run / f"timing_uav{u}.json"
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        for key in out:
            if isinstance(doc.get(key), dict):
                out[key][str(u)] = doc[key]
    return out


TEAM_SEPARATION_SLACK_M = 1.0      # design.md: never closer than the plan's separation less 1 m


def team_distance(plan: Plan, every: dict[int, Track]) -> tuple[np.ndarray, np.ndarray]:
    """The least true distance between UAVs of different teams at every time (3D)."""
    t = every[plan.uavs[0]].t
    gap = np.full(len(t), np.inf)
    for a, ta in enumerate(plan.teams):
        for tb in plan.teams[a + 1:]:
            for u in ta.uavs:
                for w in tb.uavs:
                    gap = np.minimum(gap, np.linalg.norm(every[u].pos - every[w].pos, axis=1))
    return t, gap


def mate_distance(plan: Plan, every: dict[int, Track]) -> np.ndarray:
    """The least true distance between two UAVs of the same team at every time (3D)."""
    gap = np.full(len(every[plan.uavs[0]].t), np.inf)
    for team in plan.teams:
        for i, u in enumerate(team.uavs):
            for w in team.uavs[i + 1:]:
                gap = np.minimum(gap, np.linalg.norm(every[u].pos - every[w].pos, axis=1))
    return gap


def _mission_window(plan: Plan, every: dict[int, Track], verdicts: list[CaptureVerdict]) -> tuple[float, float]:
    """From the first leader at its take-off altitude to the last capture."""
    starts = []
    for team in plan.teams:
        lead = every[team.uavs[0]]
        at_alt = np.flatnonzero(np.abs(lead.pos[:, 2] + plan.cruise_altitude_m(team.order[0])) < 1.0)
        starts.append(float(lead.t[at_alt[0]]) if len(at_alt) else float(lead.t[0]))
    cap_times = [v.t_s for v in verdicts if not math.isnan(v.t_s)]
    return min(starts), max(cap_times) if cap_times else float(every[plan.uavs[0]].t[-1])


def _least_overlap(plan: Plan, every: dict[int, Track], working: dict[int, np.ndarray]) -> np.ndarray:
    """At each time a team works (``working[team]``), the least downward-camera overlap of
    any of its followers with its leader; every team's times one after the other."""
    cam = plan.downward_camera
    per_team = []
    for ti, team in enumerate(plan.teams):
        ks = np.flatnonzero(working[ti])
        if not len(ks):
            continue
        rings = {u: footprints(cam, every[u].pos[ks], np.radians(every[u].att_deg[ks])) for u in team.uavs}
        (lead, lead_ok) = rings[team.uavs[0]]
        per_team.append(np.min([np.where(lead_ok & ok, overlaps(lead, ring), 0.0)
                                for ring, ok in (rings[u] for u in team.uavs[1:])], axis=0))
    return np.concatenate(per_team) if per_team else np.zeros(0)


def _r(x: float) -> float | None:
    return None if math.isnan(x) else round(float(x), 4)


def _relloc_error(paths: list[Path], pairs: list[tuple[Track, Track]]) -> dict:
    """Every follower's relative fixes (relloc.csv) against truth, pooled, and how old
    they were when the filter took them."""
    errors, ages = [], []
    for path, (lead, fol) in zip(paths, pairs):
        r = read_csv(path) if path.exists() else {}
        if len(r.get("t_s", [])) == 0:
            continue
        valid = r["valid"] > 0.5
        if "age_s" in r:
            ages.append(r["age_s"])
        true_rel = np.column_stack([np.interp(r["t_s"], lead.t, fol.pos[:, i] - lead.pos[:, i]) for i in range(3)])
        est = np.column_stack([r["rel_north_m"], r["rel_east_m"], r["rel_down_m"]])
        errors.append(np.linalg.norm((est - true_rel)[valid, :2], axis=1))
    age = np.concatenate(ages) if ages else np.zeros(0)
    age_s = {"age_median_s": _r(np.median(age)) if len(age) else None,
             "age_p95_s": _r(np.percentile(age, 95)) if len(age) else None}
    if not errors:
        return {"rms": None, "p95": None, "max": None, "fixes": 0, **age_s}
    e = np.concatenate(errors)
    return {**stats(e), "fixes": int(len(e)), **age_s}


def _fused_error(run: Path, plan: Plan, every: dict[int, Track], teams: list[TeamRun],
                 window: tuple[float, float]) -> dict:
    """The relative position each follower flew on (localization.csv) against truth,
    while holding and in transit, over the mission's ``window`` (leader at altitude to
    the last capture) where it was on relative localization; pooled over followers."""
    hold_e, transit_e, on_n, inside_n = [], [], 0, 0
    for tr in teams:
        lead = every[tr.uavs[0]]
        for u in tr.uavs[1:]:
            path = run_file(run, plan, "localization", u)
            r = read_csv(path) if path.exists() else {}
            if len(r.get("t_s", [])) == 0:
                continue
            fol = every[u]
            inside = (r["t_s"] >= window[0]) & (r["t_s"] <= window[1])
            on = (r["state"] == LOCALIZATION.index("relative")) & inside
            true_rel = np.column_stack([np.interp(r["t_s"], lead.t, fol.pos[:, i] - lead.pos[:, i]) for i in range(2)])
            e = np.linalg.norm(np.column_stack([r["rel_north_m"], r["rel_east_m"]]) - true_rel, axis=1)
            hold = np.interp(r["t_s"], lead.t, tr.holding.astype(float)) > 0.5
            hold_e.append(e[on & hold])
            transit_e.append(e[on & ~hold])
            on_n, inside_n = on_n + int(on.sum()), inside_n + int(inside.sum())
    cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)
    return {"holding": stats(cat(hold_e)), "transit": stats(cat(transit_e)),
            "on_relative_fraction": round(float(on_n / max(inside_n, 1)), 4)}


def leg_time_lower_bound_s(distance_m: float, speed_m_s: float = 5.0, accel_m_s2: float = 1.5) -> float:
    """Rest-to-rest time over ``distance_m`` under speed and acceleration limits."""
    d_ramp = speed_m_s ** 2 / accel_m_s2
    if distance_m <= d_ramp:
        return 2.0 * math.sqrt(distance_m / accel_m_s2)
    return 2.0 * speed_m_s / accel_m_s2 + (distance_m - d_ramp) / speed_m_s


def _leg_lengths_m(plan: Plan) -> list[float]:
    """The first team's legs, each its longest UAV leg; the first from the starts."""
    pts = [np.array(plan.teams[0].start, float)]
    for c in plan.steps():
        pts.append(np.array([[p.north_m, p.east_m] for p in c.poses]))
    return [float(np.linalg.norm(b - a, axis=1).max()) for a, b in zip(pts[:-1], pts[1:])]


def mission_time_lower_bound_s(plan: Plan, hold_s: float = 2.0) -> float:
    """The plan's legs (each the longer UAV leg) flown at 5 m/s and 1.5 m/s^2, plus
    the hold before every capture; the first leg starts where the UAVs reached altitude."""
    legs = _leg_lengths_m(plan)
    return sum(leg_time_lower_bound_s(d) for d in legs) + hold_s * len(legs)


def capture_span_lower_bound_s(plan: Plan, hold_s: float = 2.0) -> float:
    """Stop and go from the first capture to the last, as :func:`mission_time_lower_bound_s`."""
    legs = _leg_lengths_m(plan)[1:]
    return sum(leg_time_lower_bound_s(d) for d in legs) + hold_s * len(legs)
