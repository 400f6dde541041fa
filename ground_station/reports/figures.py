"""Figures: the plan (paper Fig. 8) and a run's flight (Figs. 10-12)."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from protocol.plan import Plan  # noqa: E402
from protocol.scene import Cuboid, building_outlines  # noqa: E402

LEADER, FOLLOWER = "tab:blue", "tab:red"


def draw_plan(ax, plan: Plan, cuboids: tuple[Cuboid, ...], cones: bool = True, paths: bool = True) -> None:
    """Buildings, visible segments, camera poses with view cones, both paths, the start.

    Map view: east to the right, north up.
    """
    aperture = math.radians(plan.camera.aperture_deg if plan.camera else 60.0)
    for ne, _ in building_outlines(cuboids, plan.polygons):
        ax.add_patch(Polygon(ne[:, ::-1], closed=True, facecolor="#f4d0c8", edgecolor="#b22222", lw=1.2))
    for s in plan.segments:
        ax.plot([s.start[1], s.end[1]], [s.start[0], s.end[0]], color="#8b0000", lw=2.5,
                solid_capstyle="butt")
    steps = [c for ti in range(len(plan.teams)) for c in plan.steps(ti)]
    for k, c in enumerate(steps):
        for j, p in enumerate(c.poses):
            colour = LEADER if j == 0 else FOLLOWER
            if cones:
                reach = c.distance_m / math.cos(aperture / 2)
                yaw = math.radians(p.yaw_deg)
                pts = [(p.east_m, p.north_m)]
                for a in (yaw - aperture / 2, yaw + aperture / 2):
                    pts.append((p.east_m + reach * math.sin(a), p.north_m + reach * math.cos(a)))
                ax.add_patch(Polygon(pts, closed=True, facecolor=colour, alpha=0.07, edgecolor="none"))
            ax.plot(p.east_m, p.north_m, marker=(3, 0, -p.yaw_deg), color=colour, ms=8, ls="none")
        lead = c.poses[0]
        ax.annotate(str(plan.teams[plan.team_index_of(c.id)].order.index(c.id) + 1), (lead.east_m, lead.north_m), textcoords="offset points", xytext=(-9, 4),
                    fontsize=8, color="black")
    for ti, team in enumerate(plan.teams if paths else ()):
        for idx, u in enumerate(team.uavs):
            colour = ("c" if idx == 0 else FOLLOWER) if len(plan.teams) == 1 else TEAM_COLOURS[ti % len(TEAM_COLOURS)]
            pts = np.array([team.start[idx]] + [c.poses[idx].ne for c in plan.steps(ti)])
            name = ("leader" if idx == 0 else "follower") if len(plan.uavs) == 2 else f"team {team.id} UAV {u}"
            ax.plot(pts[:, 1], pts[:, 0], color=colour, lw=1.4 if idx == 0 else 0.9,
                    ls="-" if idx == 0 else "--", label=f"{name} path", zorder=1)
    st = np.array(plan.start)
    ax.plot(st[:, 1], st[:, 0], "kx", ms=10, mew=2, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(alpha=0.3)


def plot_plan(plan: Plan, path: str | Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)
    draw_plan(ax, plan, plan.cuboids, cones=len(plan.constellations) <= 60)
    ax.plot([], [], marker=(3, 0, 0), color=LEADER, ls="none", label="leader pose")
    ax.plot([], [], marker=(3, 0, 0), color=FOLLOWER, ls="none", label="follower pose")
    ax.legend(loc="best", fontsize=8)
    if len(plan.teams) == 1:
        ax.set_title(f"{plan.scene}: {len(plan.constellations)} constellations of {plan.views} views, leader path "
                     f"{plan.leader_path_m or 0:.0f} m, tour cost {plan.cost_m or 0:.0f} m")
    else:
        ax.set_title(f"{plan.scene}: {len(plan.constellations)} constellations, {len(plan.teams)} teams of "
                     f"{plan.views}, makespan {plan.makespan_s or 0:.0f} s")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


TEAM_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")
MEMBER_COLOURS = (LEADER, FOLLOWER, "tab:green", "tab:purple")


def _styles(plan: Plan) -> dict[int, dict]:
    """Each UAV's line style: one pair keeps the paper's leader and follower colours;
    teams get one colour each, the leader solid, the followers dashed."""
    out = {}
    for ti, team in enumerate(plan.teams):
        for j, u in enumerate(team.uavs):
            if len(plan.uavs) == 2:
                colour, name = (LEADER, "leader") if j == 0 else (FOLLOWER, "follower")
            elif len(plan.teams) == 1:
                colour, name = MEMBER_COLOURS[j % len(MEMBER_COLOURS)], ("leader" if j == 0 else "follower") + f" {u}"
            else:
                colour, name = TEAM_COLOURS[ti % len(TEAM_COLOURS)], f"team {team.id} UAV {u}"
            out[u] = {"color": colour, "ls": "-" if j == 0 else ("--", ":", "-.")[(j - 1) % 3],
                      "lw": 1.4 if j == 0 else 1.2, "label": name}
    return out


def _mark_captures(axes, cap_t) -> None:
    for ax in axes:
        ax.grid(alpha=0.3)
        for ct in cap_t:
            ax.axvline(ct, color="green", lw=0.6, alpha=0.5)


def _save(fig, path: Path, out: list[Path]) -> None:
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    out.append(path)


def plot_run(run_dir: str | Path, plan: Plan, verdicts: list) -> list[Path]:
    """positions.png (Fig. 10), formation_error.png (Fig. 11), xy.png (Fig. 12) and, for
    several teams, team_distance.png, from the run's truth and the capture verdicts of
    :func:`run_report.summarize`."""
    from .run_report import GNSS_TOL_M, fleet_tracks, read_csv, team_distance, team_runs
    run = Path(run_dir)
    every = fleet_tracks(read_csv(run / "truth.csv"))
    teams = team_runs(run, plan, every, {}, GNSS_TOL_M, verdicts)
    style = _styles(plan)
    cap_t = [v.t_s for v in verdicts if not math.isnan(v.t_s)]
    t = every[plan.uavs[0]].t
    out: list[Path] = []
    unwrap = lambda deg: np.degrees(np.unwrap(np.radians(deg)))

    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True, dpi=110)
    for tr in teams:
        lead = every[tr.uavs[0]]
        order = [plan.by_id[i] for i in plan.teams[tr.team].order]
        lead_ref = np.array([[*order[s].poses[0].ne, order[s].poses[0].yaw_deg, plan.altitude_m(order[s].poses[0])]
                             for s in tr.steps])
        for j, u in enumerate(tr.uavs):
            st = style[u]
            for ax, k in zip(axes[:2], (0, 1)):
                ax.plot(t, every[u].pos[:, k], **st)
                ref = lead_ref[:, k] if j == 0 else lead.pos[:, k] + tr.offsets[:, j - 1, k]
                ax.plot(t, ref, ":", color=st["color"], lw=1.0, alpha=0.8)
            axes[2].plot(t, -every[u].pos[:, 2], **{**st, "label": None})
            if j == 0:
                axes[2].plot(t, lead_ref[:, 3], ":", color=st["color"], lw=1.0, alpha=0.8)
            axes[3].plot(t, unwrap(every[u].att_deg[:, 2]), **{**st, "label": None})
        near = (lead_ref[:, 2] - lead.att_deg[:, 2] + 180.0) % 360.0 - 180.0      # the reference beside the flight
        axes[3].plot(t, unwrap(lead.att_deg[:, 2]) + near, ":", color="0.3", lw=1.0)
    axes[0].plot([], [], ":", color="0.3", label="references (leader: its pose; followers: leader + offset)")
    for ax, name in zip(axes, ("north [m]", "east [m]", "height [m]", "yaw [deg]")):
        ax.set_ylabel(name)
    axes[3].set_xlabel("time [s]")
    axes[0].legend(loc="upper left", fontsize=7, ncol=3)
    _mark_captures(axes, cap_t)
    axes[0].set_title("Fig. 10: positions, height and heading (green: synchronized captures)")
    _save(fig, run / "positions.png", out)

    lead0 = every[plan.uavs[0]]
    at_alt = np.flatnonzero(np.abs(lead0.pos[:, 2] + plan.cruise_altitude_m(plan.teams[0].order[0])) < 1.0)
    w = slice(at_alt[0] if len(at_alt) else 0, None)          # from the leader at its take-off altitude on
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True, dpi=110)
    for tr in teams:
        for j, u in enumerate(tr.uavs[1:]):
            st = {**style[u], "lw": 1.1}
            if len(plan.uavs) == 2:
                st["color"] = "tab:purple"
            axes[0].plot(t[w], tr.error_vec[w, j, 0], **{**st, "label": None})
            axes[1].plot(t[w], tr.error_vec[w, j, 1], **{**st, "label": None})
            axes[2].plot(t[w], tr.errors[w, j], **{**st, "color": "black" if len(plan.uavs) == 2 else st["color"]})
    axes[0].set_ylabel("north error [m]")
    axes[1].set_ylabel("east error [m]")
    axes[2].axhline(0.2, color="green", ls="--", lw=1, label="capture tolerance 0.2 m")
    axes[2].set_ylabel("|formation error| [m]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(loc="upper right", fontsize=8)
    _mark_captures(axes, cap_t)
    axes[0].set_title(f"Fig. 11: formation error per follower, {plan.transitions} transitions (follower against "
                      "its leader + reference offset; ground truth)", fontsize=10)
    _save(fig, run / "formation_error.png", out)

    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)
    draw_plan(ax, plan, plan.cuboids, cones=False, paths=False)
    for ti, team in enumerate(plan.teams):
        for j, u in enumerate(team.uavs):
            planned = np.array([team.start[j]] + [c.poses[j].ne for c in plan.steps(ti)])
            ax.plot(planned[:, 1], planned[:, 0], ":", color=style[u]["color"], lw=0.9, alpha=0.7)
            ax.plot(every[u].pos[:, 1], every[u].pos[:, 0], **style[u])
    ax.plot([], [], ":", color="0.3", label="planned (pose to pose)")
    ax.legend(loc="best", fontsize=7)
    ax.set_title("Fig. 12: planned and flown paths in the horizontal plane")
    _save(fig, run / "xy.png", out)

    if len(plan.teams) > 1:
        _, gap = team_distance(plan, every)
        fig, ax = plt.subplots(figsize=(10, 3.5), dpi=110)
        ax.plot(t, gap, color="black", lw=1.2, label="least distance between UAVs of different teams")
        ax.axhline(plan.min_team_separation_m, color="tab:red", ls="--", lw=1,
                   label=f"planned separation {plan.min_team_separation_m:g} m")
        ax.set_ylim(0, min(float(np.nanmax(gap)), 10 * plan.min_team_separation_m) * 1.05)
        _timeline(fig, ax, "distance [m] (up to 10x the separation)", "lower right", cap_t,
                  "The teams apart (ground truth)", run / "team_distance.png", out)
    if plan.battery is not None and (run / "battery.csv").exists():
        _plot_battery(run, plan, every, verdicts, style, cap_t, out)
    return out


def _plot_battery(run: Path, plan: Plan, every: dict, verdicts: list, style: dict, cap_t, out: list[Path]) -> None:
    """battery.png: every UAV's charge over the mission, its flights shaded, the reserve."""
    from .run_report import read_csv
    from .sortie_report import flights
    battery = read_csv(run / "battery.csv")
    fig, ax = plt.subplots(figsize=(10, 4), dpi=110)
    for u in plan.uavs:
        sel = battery["uav"] == u
        ax.plot(battery["t_s"][sel], battery["remaining_pct"][sel], **style[u])
    for f in flights(plan, every, verdicts, battery):
        ax.axvspan(f.takeoff_s, f.landing_s, color=TEAM_COLOURS[f.team % len(TEAM_COLOURS)], alpha=0.07)
        ax.text(0.5 * (f.takeoff_s + f.landing_s), 104 - 4 * (f.team % 2), f"sortie {f.index + 1}"
                if len(plan.teams) == 1 else f"team {f.team}: sortie {f.index + 1}", ha="center", fontsize=8)
    ax.axhline(100 * plan.battery.reserve, color="tab:red", ls="--", lw=1,
               label=f"reserve {100 * plan.battery.reserve:g} %")
    ax.set_ylim(0, 110)
    _timeline(fig, ax, "battery [%]", "lower left", cap_t, "Batteries (simulator truth): flights shaded, a swap "
              "between two", run / "battery.png", out)


def _timeline(fig, ax, ylabel: str, legend_at: str, cap_t, title: str, path: Path, out: list[Path]) -> None:
    """A one-axis figure over the mission's time: labels, legend, the captures, saved."""
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.legend(loc=legend_at, fontsize=8)
    _mark_captures([ax], cap_t)
    ax.set_title(title)
    _save(fig, path, out)
