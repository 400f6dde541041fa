"""Figures: the plan (paper Fig. 8) and a run's flight (Figs. 10-12)."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from .plan import Plan  # noqa: E402
from .scene import Cuboid  # noqa: E402

LEADER, FOLLOWER = "tab:blue", "tab:red"


def _cuboids_of(plan: Plan) -> list[Cuboid]:
    return [Cuboid(tuple(c["center"]), tuple(c["size"]), c.get("yaw_deg", 0.0), c["height_m"])
            for c in plan.raw.get("cuboids", [])]


def draw_plan(ax, plan: Plan, cuboids: list[Cuboid], cones: bool = True) -> None:
    """Buildings, visible segments, camera poses with view cones, both paths, the start.

    Map view: east to the right, north up.
    """
    aperture = math.radians(plan.raw.get("camera", {}).get("aperture_deg", 60.0))
    for c in cuboids:
        ne = c.corners()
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
    for idx, (colour, name) in enumerate(((LEADER, "leader"), (FOLLOWER, "follower"))):
        pts = np.array([plan.start[idx]] + [[c.poses[idx].north_m, c.poses[idx].east_m] for c in steps])
        ax.plot(pts[:, 1], pts[:, 0], color="c" if idx == 0 else colour, lw=1.4 if idx == 0 else 0.9,
                ls="-" if idx == 0 else "--", label=f"{name} path", zorder=1)
    st = np.array(plan.start)
    ax.plot(st[:, 1], st[:, 0], "kx", ms=10, mew=2, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(alpha=0.3)


def plot_plan(plan: Plan, cuboids: list[Cuboid], path: str | Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)
    draw_plan(ax, plan, cuboids, cones=len(plan.constellations) <= 60)
    ax.plot([], [], marker=(3, 0, 0), color=LEADER, ls="none", label="leader pose")
    ax.plot([], [], marker=(3, 0, 0), color=FOLLOWER, ls="none", label="follower pose")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{plan.scene}: {len(plan.constellations)} constellations, leader path "
                 f"{plan.raw.get('leader_path_m', 0):.0f} m, tour cost {plan.raw.get('cost_m', 0):.0f} m")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
