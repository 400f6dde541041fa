"""``mc-gs assess RUN``: how well each constellation's images reconstruct its wall.

For every pair of a constellation (each follower with its leader), the images are
rectified with the believed poses and matched densely (OpenCV's semi-global block
matching): the walls are textured planes seen nearly head-on by a horizontal
baseline, so dense disparity gives a point for nearly every wall pixel, which the
coverage needs; sparse features would leave most of the wall without a point.

Each valid pixel of the left image is triangulated with the believed relative pose.
Truth is the true wall along the same pixel's ray from the true left camera: the
depth error is the difference of the two ranges, along the wall's normal (the
measure of Eqs. 3-4), so the leader's absolute GNSS error, which moves the whole
reconstruction and is judged elsewhere, does not count; the pair's relative pose,
attitude and pixel quantisation do. Coverage is the share of the wall's 0.25 m cells
that hold at least one point. Writes ``quality.json`` (design.md), ``quality.png``
and the images with their believed poses as a COLMAP text model in ``colmap/``.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from protocol.errors import RunError
from protocol.plan import Plan, Segment, load_plan

from .capture_poses import CameraPose, CaptureImage, Cameras, load_cameras

CELL_M = 0.25
BLOCK_PX = 5
REFINE_FEATURES = 2500
MIN_REFINE_INLIERS = 30


@dataclass(frozen=True)
class WallRow:
    """A wall row in the mission frame: from ``a`` along ``dir`` for ``length_m``,
    heights ``bottom_m``..``top_m`` above the ground, outward ``normal`` (north, east)."""
    a: np.ndarray
    dir: np.ndarray
    normal: np.ndarray
    length_m: float
    bottom_m: float
    top_m: float

    @classmethod
    def of(cls, seg: Segment, plan: Plan) -> "WallRow":
        top = seg.top_m if seg.top_m is not None else _building_height(plan, seg)
        return cls(np.asarray(seg.start, float), seg.direction, seg.normal, seg.length_m, seg.bottom_m, top)

    @property
    def cells(self) -> tuple[int, int]:
        return max(1, int(np.ceil(self.length_m / CELL_M))), max(1, int(np.ceil((self.top_m - self.bottom_m) / CELL_M)))


def _building_height(plan: Plan, seg: Segment) -> float:
    if 0 <= seg.cuboid < len(plan.cuboids) and not plan.polygons:
        return plan.cuboids[seg.cuboid].height_m
    return max([c.height_m for c in plan.cuboids] + [f.height_m for f in plan.polygons])


@dataclass(frozen=True)
class PairPoints:
    """The wall points of one pair: where each truly is on the wall (s, height) and its
    depth error along the wall's normal."""
    s_m: np.ndarray
    z_m: np.ndarray
    error_m: np.ndarray


@dataclass(frozen=True)
class WallQuality:
    segment: int
    constellation: int
    coverage: float
    median_m: float
    p95_m: float
    predicted_m: float
    points: int
    time_s: float
    covered: np.ndarray           # (rows, cols) mean |error| per cell, NaN where no point
    as_believed: "WallQuality | None" = None     # the same with the poses exactly as believed

    def to_doc(self) -> dict:
        doc = {"segment": self.segment, "constellation": self.constellation, "coverage": round(self.coverage, 4),
               "depth_error_m": {"median": _r(self.median_m), "p95": _r(self.p95_m)},
               "predicted_depth_error_m": _r(self.predicted_m), "points": self.points,
               "time_s": round(self.time_s, 3)}
        if self.as_believed is not None:
            b = self.as_believed
            doc["as_believed"] = {"coverage": round(b.coverage, 4), "points": b.points,
                                  "depth_error_m": {"median": _r(b.median_m), "p95": _r(b.p95_m)}}
        return doc


def _r(v: float) -> float | None:
    return round(float(v), 5) if np.isfinite(v) else None


def read_image(path: Path, shape: tuple[int, int]) -> np.ndarray:
    if not path.exists():
        raise RunError(f"{path}: missing (cameras.json names it)")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise RunError(f"{path}: not a readable image")
    if image.shape != shape:
        raise RunError(f"{path}: {image.shape[1]}x{image.shape[0]} px, cameras.json says {shape[1]}x{shape[0]}")
    return image


def relative_pose(left: CameraPose, right: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """(R, T) with X_right = R X_left + T, camera axes."""
    R = right.r_world_from_camera.T @ left.r_world_from_camera
    return R, right.r_world_from_camera.T @ (left.position_ned_m - right.position_ned_m)


def _matches(img_l: np.ndarray, img_r: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """SIFT matches of the pair that agree with one essential matrix (RANSAC, 1 px)."""
    sift = cv2.SIFT_create(nfeatures=REFINE_FEATURES)
    (kl, dl), (kr, dr) = sift.detectAndCompute(img_l, None), sift.detectAndCompute(img_r, None)
    if dl is None or dr is None or len(kl) < 8 or len(kr) < 8:
        return None
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(dl, dr, k=2)
    good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < 0.75 * n.distance]
    if len(good) < MIN_REFINE_INLIERS:
        return None
    pl = np.float64([kl[m.queryIdx].pt for m in good])
    pr = np.float64([kr[m.trainIdx].pt for m in good])
    _, mask = cv2.findEssentialMat(pl, pr, K, cv2.RANSAC, 0.9999, 1.0)
    if mask is None or mask.sum() < MIN_REFINE_INLIERS:
        return None
    keep = mask.ravel().astype(bool)
    return pl[keep], pr[keep]


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def image_relative_pose(img_l: np.ndarray, img_r: np.ndarray, K: np.ndarray, left: CameraPose,
                        right: CameraPose, range_m: float = math.nan) -> tuple[np.ndarray, np.ndarray] | None:
    """The pair's relative pose refined on its own images: the relative rotation and
    the height difference are fitted to the SIFT matches (Sampson error, robust loss);
    the horizontal offset's direction is the believed one (the relative localization's,
    which the formation flies on) and its length makes the baseline ``range_m`` (the
    UWB range) if known, else the believed one. A free essential matrix would not do:
    a wall seen at a small baseline is nearly a plane, which leaves the translation's
    direction weak. None if too few matches agree."""
    from scipy.optimize import least_squares
    found = _matches(img_l, img_r, K)
    if found is None:
        return None
    kinv = np.linalg.inv(K)
    xl = np.column_stack([found[0], np.ones(len(found[0]))]) @ kinv.T
    xr = np.column_stack([found[1], np.ones(len(found[1]))]) @ kinv.T
    R0, _ = relative_pose(left, right)
    step = right.position_ned_m - left.position_ned_m
    along = step[:2] / max(float(np.linalg.norm(step[:2])), 1e-9)
    to_left = left.r_world_from_camera.T

    def pose(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        R = cv2.Rodrigues(p[:3])[0] @ R0
        dz = step[2] + p[3]
        length = math.sqrt(max(range_m ** 2 - dz ** 2, 0.0)) if math.isfinite(range_m) else float(
            np.linalg.norm(step[:2]))
        return R, -R @ (to_left @ np.array([*(along * length), dz]))

    def sampson(p: np.ndarray) -> np.ndarray:
        R, T = pose(p)
        E = _skew(T) @ R
        ex, etx = xl @ E.T, xr @ E
        num = np.einsum("ij,ij->i", xr, ex)
        return K[0, 0] * num / np.sqrt(ex[:, 0] ** 2 + ex[:, 1] ** 2 + etx[:, 0] ** 2 + etx[:, 1] ** 2)

    fit = least_squares(sampson, np.zeros(4), loss="soft_l1", f_scale=0.5)
    return pose(fit.x)


def pair_points(left: tuple[np.ndarray, CaptureImage], right: tuple[np.ndarray, CaptureImage], K: np.ndarray,
                wall: WallRow, refine: bool = False) -> PairPoints | None:
    """Triangulate the wall from two images (module docstring) with their believed
    relative pose, or with ``refine`` its orientation from the images (None if that fails)."""
    (img_l, cap_l), (img_r, cap_r) = left, right
    bl = cap_l.believed
    R, T = relative_pose(bl, cap_r.believed)
    if T[0] > 0:                                        # OpenCV's right camera is at -x of its left
        return pair_points(right, left, K, wall, refine)
    if refine:
        uwb = cap_r.uwb_range_m if math.isfinite(cap_r.uwb_range_m) else cap_l.uwb_range_m
        found = image_relative_pose(img_l, img_r, K, bl, cap_r.believed, uwb)
        if found is None:
            return None
        R, T = found
    h, w = img_l.shape
    no_distortion = np.zeros(5)
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(K, no_distortion, K, no_distortion, (w, h), R, T.reshape(3, 1),
                                                flags=cv2.CALIB_ZERO_DISPARITY, alpha=1)
    rect = [cv2.remap(img, *cv2.initUndistortRectifyMap(K, no_distortion, Rn, Pn, (w, h), cv2.CV_32FC1),
                      cv2.INTER_LINEAR)
            for img, Rn, Pn in ((img_l, R1, P1), (img_r, R2, P2))]
    lo, span = _disparity_range(wall, bl, R1, P1, float(np.linalg.norm(T)))
    disp = _disparity(rect[0], rect[1], lo, span)
    v, u = np.nonzero(disp >= lo)
    pts = cv2.reprojectImageTo3D(disp, Q)[v, u]
    ray_l = (np.linalg.inv(P1[:, :3]) @ np.stack([u + 0.0, v + 0.0, np.ones(len(u))])).T @ R1   # left camera axes
    return _against_truth(ray_l, np.linalg.norm(pts, axis=1), cap_l.true, wall)


def _disparity_range(wall: WallRow, believed: CameraPose, R1: np.ndarray, P1: np.ndarray,
                     baseline_m: float) -> tuple[int, int]:
    """The disparities the wall can have in the rectified pair (its corners, 25 % margin)."""
    corners = np.array([[*(wall.a + s * wall.dir), -z] for s in (0.0, wall.length_m)
                        for z in (wall.bottom_m, wall.top_m)])
    z = (R1 @ believed.r_world_from_camera.T @ (corners - believed.position_ned_m).T)[2]
    d = P1[0, 0] * baseline_m / np.clip(z, 1.0, None)
    lo = max(0, int(np.floor(d.min() * 0.75 / 16) * 16))
    return lo, max(16, int(np.ceil((d.max() * 1.25 - lo) / 16) * 16))


def _disparity(left: np.ndarray, right: np.ndarray, lo: int, span: int) -> np.ndarray:
    """SGBM disparity (px) of the left image; the left border is padded so that the
    wall's end near it is matched too. Invalid pixels are below ``lo``."""
    pad = lo + span
    sgbm = cv2.StereoSGBM_create(minDisparity=lo, numDisparities=span, blockSize=BLOCK_PX,
                                 P1=8 * BLOCK_PX ** 2, P2=32 * BLOCK_PX ** 2, disp12MaxDiff=1, uniquenessRatio=10,
                                 speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    padded = [cv2.copyMakeBorder(img, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0) for img in (left, right)]
    disp = sgbm.compute(*padded)[:, pad:].astype(np.float32) / 16.0
    disp[left == 0] = lo - 1                              # outside the rectified image
    return disp


def _against_truth(ray_cam: np.ndarray, range_b: np.ndarray, true: CameraPose, wall: WallRow) -> PairPoints:
    """Where each pixel's ray from the true left camera meets the true wall row; the
    believed range against that one, along the normal."""
    ray = ray_cam @ true.r_world_from_camera.T
    unit = ray / np.linalg.norm(ray, axis=1, keepdims=True)
    n = np.array([*wall.normal, 0.0])
    a = np.array([*wall.a, 0.0])
    cosine = unit @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((a - true.position_ned_m) @ n) / cosine
    hit = true.position_ned_m + t[:, None] * unit
    s = (hit[:, :2] - wall.a) @ wall.dir
    z = -hit[:, 2]
    on = (cosine < -1e-3) & (t > 0) & (s >= 0) & (s <= wall.length_m) & (z >= wall.bottom_m) & (z <= wall.top_m)
    error = (range_b[on] - t[on]) * -cosine[on]
    return PairPoints(s[on], z[on], error)


def _wall_quality(seg: Segment, cid: int, predicted: float, wall: WallRow, pts: list[PairPoints],
                  seconds: float) -> WallQuality:
    s = np.concatenate([p.s_m for p in pts]) if pts else np.zeros(0)
    z = np.concatenate([p.z_m for p in pts]) if pts else np.zeros(0)
    e = np.abs(np.concatenate([p.error_m for p in pts])) if pts else np.zeros(0)
    cols, rows = wall.cells
    grid = np.full((rows, cols), np.nan)
    if len(e):
        ci = np.clip((s / CELL_M).astype(int), 0, cols - 1)
        ri = np.clip(((wall.top_m - z) / CELL_M).astype(int), 0, rows - 1)
        cell = ri * cols + ci
        count = np.bincount(cell, minlength=rows * cols)
        total = np.bincount(cell, weights=e, minlength=rows * cols)
        grid.flat[count > 0] = total[count > 0] / count[count > 0]
    coverage = float(np.isfinite(grid).mean())
    med, p95 = (float(np.median(e)), float(np.percentile(e, 95))) if len(e) else (np.nan, np.nan)
    return WallQuality(seg.id, cid, coverage, med, p95, predicted, int(len(e)), seconds, grid)


def assess_constellation(plan: Plan, cams: Cameras, cid: int) -> WallQuality:
    t0 = time.perf_counter()
    c = plan.constellation(cid)
    seg = next(s for s in plan.segments if s.id == c.segment)
    wall = WallRow.of(seg, plan)
    team = next(t for t in plan.teams if cid in t.order)
    shots = {i.uav: i for i in cams.of(cid)}
    missing = [u for u in team.uavs if u not in shots]
    if missing:
        raise RunError(f"constellation {cid}: no image of UAV {', '.join(map(str, missing))} in cameras.json")
    images = {u: (read_image(shots[u].file, (cams.height_px, cams.width_px)), shots[u]) for u in team.uavs}
    lead = images[team.uavs[0]]
    plain = [pair_points(lead, images[u], cams.K, wall) for u in team.uavs[1:]]
    refined = [pair_points(lead, images[u], cams.K, wall, refine=True) for u in team.uavs[1:]]
    refined = [r if r is not None else p for r, p in zip(refined, plain)]      # not refined: as believed
    as_believed = _wall_quality(seg, cid, c.cost_depth, wall, plain, 0.0)
    q = _wall_quality(seg, cid, c.cost_depth, wall, refined, time.perf_counter() - t0)
    return replace(q, as_believed=as_believed)


def assess(run: Path, plan: Plan | None = None, progress=None) -> list[WallQuality]:
    """Every captured constellation's wall quality (those with images)."""
    run = Path(run)
    plan = plan or _run_plan(run)
    cams = load_cameras(run)
    cids = sorted({i.constellation for i in cams.images})
    unknown = [c for c in cids if c not in {k.id for k in plan.constellations}]
    if unknown:
        raise RunError(f"{run / 'captures' / 'cameras.json'}: constellation {unknown[0]} is not in the plan")
    out = []
    for cid in cids:
        out.append(assess_constellation(plan, cams, cid))
        if progress:
            progress(out[-1])
    return out


def _run_plan(run: Path) -> Plan:
    if not (run / "plan.json").exists():
        raise RunError(f"{run / 'plan.json'}: missing (mc-demo writes it; else give the plan: --plan)")
    return load_plan(run / "plan.json")


def write_quality(run: Path, walls: list[WallQuality]) -> Path:
    path = Path(run) / "quality.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"walls": [w.to_doc() for w in walls]}, indent=1))
    tmp.replace(path)
    return path


def summary_line(walls: list[WallQuality]) -> str:
    if not walls:
        return "no capture images to assess"
    within = sum(1 for w in walls if np.isfinite(w.median_m) and w.median_m <= w.predicted_m)
    med = np.nanmedian([w.median_m for w in walls])
    pred = np.median([w.predicted_m for w in walls])
    plain = [w.as_believed for w in walls if w.as_believed is not None]
    raw = f"; as believed {100 * np.nanmedian([w.median_m for w in plain]):.0f} cm" if plain else ""
    return (f"{len(walls)} walls: coverage min {100 * min(w.coverage for w in walls):.1f} %, median depth error "
            f"{100 * med:.1f} cm (predicted {100 * pred:.1f} cm), {within}/{len(walls)} within the prediction{raw}; "
            f"{max(w.time_s for w in walls):.2f} s per constellation at most")


def quality_figure(walls: list[WallQuality], path: Path, max_maps: int = 8) -> Path:
    """Measured against predicted depth error per wall, and each wall's coverage map."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    maps = walls[:max_maps]
    cols = max(1, min(4, len(maps)))
    rows = 1 + int(np.ceil(len(maps) / cols))
    fig = plt.figure(figsize=(3.2 * max(cols, 3), 3.0 * rows), constrained_layout=True)
    grid = fig.add_gridspec(rows, cols)
    ax = fig.add_subplot(grid[0, :])
    x = np.arange(len(walls))
    med = np.array([w.median_m for w in walls])
    p95 = np.array([w.p95_m for w in walls])
    ax.bar(x - 0.2, med, 0.4, color="tab:blue", label="measured median")
    ax.errorbar(x - 0.2, med, yerr=[np.zeros_like(med), np.nan_to_num(p95 - med)], fmt="none", ecolor="k",
                capsize=3, label="to p95")
    ax.bar(x + 0.2, [w.predicted_m for w in walls], 0.4, color="tab:orange", label="predicted (J_depth, Eqs. 3-4)")
    raw = [w.as_believed.median_m if w.as_believed else np.nan for w in walls]
    ax.plot(x - 0.2, raw, "rv", label="median with the poses as believed")
    ax.set_yscale("log")
    ax.set_xticks(x, [f"c{w.constellation}" for w in walls], rotation=90 if len(walls) > 24 else 0)
    ax.set_ylabel("depth error [m]")
    ax.set_title("Depth error per wall: measured (rendered images, believed poses refined on them) and predicted")
    ax.legend(fontsize=8, ncol=4)
    ax.grid(alpha=0.3, which="both")
    for i, w in enumerate(maps):
        a = fig.add_subplot(grid[1 + i // cols, i % cols])
        im = a.imshow(w.covered * 100, cmap="viridis", vmin=0, vmax=max(1.0, 100 * np.nanpercentile(
            [v for q in maps for v in q.covered.ravel()], 95)), extent=(0, w.covered.shape[1] * CELL_M,
                                                                        0, w.covered.shape[0] * CELL_M))
        a.set_facecolor("#d62728")
        a.set_title(f"c{w.constellation}: {100 * w.coverage:.1f} % covered", fontsize=9)
        a.set_xlabel("along the wall [m]", fontsize=8)
        a.set_ylabel("height in the row [m]", fontsize=8)
        fig.colorbar(im, ax=a, label="|error| [cm]", shrink=0.8)
    if len(walls) > len(maps):
        fig.suptitle(f"coverage maps of the first {len(maps)} of {len(walls)} walls (red: no point)", fontsize=9)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def export_colmap(run: Path, cams: Cameras | None = None) -> Path:
    """The images with their believed poses as a COLMAP text model (``colmap/``:
    cameras.txt, images.txt, points3D.txt empty): feature extraction and
    ``colmap point_triangulator`` with ``--image_path RUN/captures`` carry on from it.
    COLMAP's world frame is the mission frame (north, east, down)."""
    from scipy.spatial.transform import Rotation
    run = Path(run)
    cams = cams or load_cameras(run)
    out = run / "colmap"
    out.mkdir(exist_ok=True)
    k = cams.K
    (out / "cameras.txt").write_text(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        f"1 PINHOLE {cams.width_px} {cams.height_px} {k[0, 0]:.6f} {k[1, 1]:.6f} {k[0, 2]:.6f} {k[1, 2]:.6f}\n")
    lines = ["# Image list with two lines of data per image:",
             "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME", "#   POINTS2D[] as (X, Y, POINT3D_ID)"]
    for n, img in enumerate(sorted(cams.images, key=lambda i: (i.constellation, i.uav)), start=1):
        r_cw = img.believed.r_world_from_camera.T
        t = -r_cw @ img.believed.position_ned_m
        qx, qy, qz, qw = Rotation.from_matrix(r_cw).as_quat()
        lines += [f"{n} {qw:.9f} {qx:.9f} {qy:.9f} {qz:.9f} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} 1 {img.file.name}", ""]
    (out / "images.txt").write_text("\n".join(lines) + "\n")
    (out / "points3D.txt").write_text("# 3D point list with one line of data per point:\n"
                                      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n")
    return out


def assess_run(run: Path, plan: Plan | None = None, progress=None) -> list[WallQuality]:
    """``mc-gs assess``: quality.json, quality.png and the COLMAP model of a run folder
    (the followers' believed poses put in first, :func:`capture_poses.compose_believed`)."""
    from .capture_poses import compose_believed
    run = Path(run)
    plan = plan or _run_plan(run)
    compose_believed(run, plan)
    walls = assess(run, plan, progress)
    write_quality(run, walls)
    if walls:
        quality_figure(walls, run / "quality.png")
    export_colmap(run)
    return walls
