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
from protocol.scene import Cuboid  # noqa: E402

LEADER, FOLLOWER = "tab:blue", "tab:red"


def draw_plan(ax, plan: Plan, cuboids: tuple[Cuboid, ...], cones: bool = True, paths: bool = True) -> None:
    """Buildings, visible segments, camera poses with view cones, both paths, the start.

    Map view: east to the right, north up.
    """
    aperture = math.radians(plan.camera.aperture_deg if plan.camera else 60.0)
    outlines = [c.corners() for c in cuboids] + [np.asarray(f.points) for f in plan.polygons]
    for ne in outlines:
        ax.add_patch(Polygon(ne[:, ::-1], closed=True, facecolor="#f4d0c8", edgecolor="#b22222", lw=1.2))
    for s in plan.segments:
        ax.plot([s.start[1], s.end[1]], [s.start[0], s.end[0]], color="#8b0000", lw=2.5,
                solid_capstyle="butt")
    steps = plan.steps()
    for k, c in enumerate(steps):
        for p, colour in zip(c.poses, (LEADER, FOLLOWER)):
            if cones:
                reach = c.distance_m / math.cos(aperture / 2)
                yaw = math.radians(p.yaw_deg)
                pts = [(p.east_m, p.north_m)]
                for a in (yaw - aperture / 2, yaw + aperture / 2):
                    pts.append((p.east_m + reach * math.sin(a), p.north_m + reach * math.cos(a)))
                ax.add_patch(Polygon(pts, closed=True, facecolor=colour, alpha=0.07, edgecolor="none"))
            ax.plot(p.east_m, p.north_m, marker=(3, 0, -p.yaw_deg), color=colour, ms=8, ls="none")
        lead = c.poses[0]
        ax.annotate(str(k + 1), (lead.east_m, lead.north_m), textcoords="offset points", xytext=(-9, 4),
                    fontsize=8, color="black")
    for idx, (colour, name) in enumerate(((LEADER, "leader"), (FOLLOWER, "follower")) if paths else ()):
        pts = np.array([plan.start[idx]] + [[c.poses[idx].north_m, c.poses[idx].east_m] for c in steps])
        ax.plot(pts[:, 1], pts[:, 0], color="c" if idx == 0 else colour, lw=1.4 if idx == 0 else 0.9,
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
    ax.set_title(f"{plan.scene}: {len(plan.constellations)} constellations, leader path "
                 f"{plan.leader_path_m or 0:.0f} m, tour cost {plan.cost_m or 0:.0f} m")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_run(run_dir: str | Path, plan: Plan, verdicts: list) -> list[Path]:
    """positions.png (Fig. 10), formation_error.png (Fig. 11), xy.png (Fig. 12), from the
    run's truth and the capture verdicts of :func:`run_report.summarize`."""
    from .run_report import active_offsets, read_csv, recorded_formation, tracks
    run = Path(run_dir)
    lead, fol = tracks(read_csv(run / "truth.csv"))
    offsets, steps = active_offsets(plan, lead.t, verdicts, recorded_formation(run))
    order = [plan.by_id[i] for i in plan.order]
    lead_ref = np.array([[order[s].poses[0].north_m, order[s].poses[0].east_m, order[s].poses[0].yaw_deg]
                         for s in steps])
    fol_ref = lead.pos[:, :2] + offsets
    cap_t = [v.t_s for v in verdicts if not math.isnan(v.t_s)]
    t = lead.t
    out = []

    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True, dpi=110)
    for ax, k, name in ((axes[0], 0, "north [m]"), (axes[1], 1, "east [m]")):
        ax.plot(t, lead.pos[:, k], color=LEADER, lw=1.4, label="leader")
        ax.plot(t, fol.pos[:, k], "--", color=FOLLOWER, lw=1.3, label="follower")
        ax.plot(t, lead_ref[:, k], ":", color=LEADER, lw=1.2, label="leader target (its constellation pose)")
        ax.plot(t, fol_ref[:, k], ":", color=FOLLOWER, lw=1.2, label="follower reference")
        ax.set_ylabel(name)
    axes[2].plot(t, -lead.pos[:, 2], color=LEADER, lw=1.4)
    axes[2].plot(t, -fol.pos[:, 2], "--", color=FOLLOWER, lw=1.3)
    axes[2].axhline(plan.flight_altitude_m, color="0.5", ls=":", lw=1)
    axes[2].set_ylabel("height [m]")
    unwrap = lambda deg: np.degrees(np.unwrap(np.radians(deg)))
    axes[3].plot(t, unwrap(lead.att_deg[:, 2]), color=LEADER, lw=1.4)
    axes[3].plot(t, unwrap(fol.att_deg[:, 2]), "--", color=FOLLOWER, lw=1.3)
    axes[3].plot(t, unwrap(lead_ref[:, 2]), ":", color="0.3", lw=1.0, label="reference yaw")
    axes[3].set_ylabel("yaw [deg]")
    axes[3].set_xlabel("time [s]")
    axes[0].legend(loc="upper left", fontsize=8, ncol=4)
    for ax in axes:
        ax.grid(alpha=0.3)
        for ct in cap_t:
            ax.axvline(ct, color="green", lw=0.6, alpha=0.5)
    axes[0].set_title("Fig. 10: positions, height and heading (green: synchronized captures)")
    fig.tight_layout()
    out.append(run / "positions.png")
    fig.savefig(out[-1])
    plt.close(fig)

    at_alt = np.flatnonzero(np.abs(lead.pos[:, 2] + plan.flight_altitude_m) < 1.0)
    w = slice(at_alt[0] if len(at_alt) else 0, None)          # from the leader at altitude on
    err = fol.pos[:, :2] - fol_ref
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True, dpi=110)
    axes[0].plot(t[w], err[w, 0], color="tab:purple", lw=1.2)
    axes[0].set_ylabel("north error [m]")
    axes[1].plot(t[w], err[w, 1], color="tab:purple", lw=1.2)
    axes[1].set_ylabel("east error [m]")
    axes[2].plot(t[w], np.linalg.norm(err[w], axis=1), color="black", lw=1.2)
    axes[2].axhline(0.2, color="green", ls="--", lw=1, label="capture tolerance 0.2 m")
    axes[2].set_ylabel("|formation error| [m]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
        for ct in cap_t:
            ax.axvline(ct, color="green", lw=0.6, alpha=0.5)
    mode = plan.transitions
    axes[0].set_title(f"Fig. 11: formation error, {mode} transitions (follower against leader + reference offset; "
                      "ground truth)", fontsize=10)
    fig.tight_layout()
    out.append(run / "formation_error.png")
    fig.savefig(out[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)
    draw_plan(ax, plan, plan.cuboids, cones=False, paths=False)
    ax.plot(lead.pos[:, 1], lead.pos[:, 0], color=LEADER, lw=1.4, label="leader")
    ax.plot(fol.pos[:, 1], fol.pos[:, 0], "--", color=FOLLOWER, lw=1.2, label="follower")
    ax.plot(fol_ref[:, 1], fol_ref[:, 0], ":", color=FOLLOWER, lw=1.0, alpha=0.8, label="follower reference")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Fig. 12: flown paths in the horizontal plane")
    fig.tight_layout()
    out.append(run / "xy.png")
    fig.savefig(out[-1])
    plt.close(fig)
    return out
