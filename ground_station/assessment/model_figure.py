"""``model.png``: the scene model coloured by its distance to the true surface, seen from
above (as written: the georeferencing shows) and per building, unrolled along its
footprint (after its alignment: the model's own shape shows)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely

from protocol.plan import Plan

from .model_quality import ModelQuality
from .point_cloud import Cloud
from .true_surface import TrueSurface

SHOWN_POINTS = 30_000          # a panel of a few hundred pixels a side: more only costs the drawing
MAX_BUILDINGS = 4
ERROR_SCALE_M = 0.2


def model_figure(cloud: Cloud, quality: ModelQuality, plan: Plan, path: Path) -> Path:
    """The figure of the module docstring, of ``cloud`` as ``quality`` judged it."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rng = np.random.default_rng(0)
    n = len(quality.points_ned_m)
    pick = rng.choice(n, min(n, SHOWN_POINTS), replace=False)
    pts, err, owner = quality.points_ned_m[pick], quality.error_m[pick], quality.building[pick]
    aligned_err = quality.aligned_error_m[pick]
    truth = TrueSurface(plan)
    shown = [b for b in range(truth.buildings) if (owner == b).any()][:MAX_BUILDINGS]
    cols = max(1, len(shown))
    fig = plt.figure(figsize=(max(10, 3.6 * cols), 3.8 + 3.0 * len(shown)))
    grid = fig.add_gridspec(1 + len(shown), cols, height_ratios=[1.3] + [1] * len(shown))
    for col, b in enumerate(shown):
        _from_above(fig.add_subplot(grid[0, col]), truth, b, pts[owner == b], err[owner == b])
    for row, b in enumerate(shown, start=1):
        mine = owner == b
        _unrolled(fig.add_subplot(grid[row, :]), truth, b, pts[mine], aligned_err[mine], quality.motions[b])
    a = quality.absolute
    b = quality.aligned
    fig.suptitle(f"scene model, {len(cloud)} points: F1 at 5 / 10 cm {a.f1[0.05]:.2f} / {a.f1[0.1]:.2f} as written, "
                 f"{b.f1[0.05]:.2f} / {b.f1[0.1]:.2f} aligned per building (recall at 10 cm {b.recall[0.1]:.2f})",
                 fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.06, top=0.93, hspace=0.45, wspace=0.3)
    fig.savefig(path, dpi=90)                           # a fixed layout: tight_layout draws the figure once more
    plt.close(fig)
    return path


def _from_above(ax, truth: TrueSurface, building: int, pts: np.ndarray, err: np.ndarray) -> None:
    """A building's points as written, from above, over its true footprint (grey)."""
    x, y = truth.footprints[building].exterior.xy
    ax.fill(y, x, color="0.85", edgecolor="0.3", lw=0.8)
    order = np.argsort(err)
    sc = ax.scatter(pts[order, 1], pts[order, 0], c=err[order], s=0.5, cmap="turbo", vmin=0, vmax=ERROR_SCALE_M,
                    linewidths=0, rasterized=True)
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"building {building} from above, as written (grey: the true footprint)", fontsize=9)
    ax.figure.colorbar(sc, ax=ax, label="distance to the true surface [m]", shrink=0.8)


def _unrolled(ax, truth: TrueSurface, building: int, pts: np.ndarray, err: np.ndarray, motion) -> None:
    """A building's points after its alignment, along its footprint's outline (metres
    from its first corner) against height, coloured by their distance."""
    R, t = motion
    aligned = pts @ R.T + t
    ring = truth.footprints[building].exterior
    along = shapely.line_locate_point(ring, shapely.points(aligned[:, 0], aligned[:, 1]))
    order = np.argsort(err)
    sc = ax.scatter(along[order], -aligned[order, 2], c=err[order], s=0.8, cmap="turbo", vmin=0, vmax=ERROR_SCALE_M,
                    linewidths=0, rasterized=True)
    corners = np.cumsum([0.0] + [float(np.hypot(*np.subtract(p, q))) for p, q in zip(ring.coords, ring.coords[1:])])
    for c in corners:
        ax.axvline(c, color="0.5", lw=0.6)
    ax.set_xlim(0, ring.length)
    ax.set_ylim(0, float(truth.heights_m[building]) * 1.05)
    ax.set_xlabel(f"building {building}: along its outline from its first corner [m] (grey: corners)")
    ax.set_ylabel("height [m]")
    shift = np.linalg.norm((aligned - pts).mean(axis=0)[:2]) if len(pts) else 0.0
    turn = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))
    ax.set_title(f"building {building}, aligned (its points moved {shift:.2f} m horizontally, turned {turn:.2f} deg)",
                 fontsize=9)
    ax.figure.colorbar(sc, ax=ax, label="distance [m]", shrink=0.8)
