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
that hold at least one point. Writes ``quality.json`` (design.md), ``quality.png``,
the scene model (``model/``, :mod:`scene_model`) and a COLMAP text model in ``colmap/``.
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

from ..planning.depth_budget import predicted_error_m

from .capture_poses import CameraPose, CaptureImage, Cameras, load_cameras
from .distributed_assessment import InProcess
from .model_quality import ModelQuality
from .point_cloud import Cloud, cell_index, cell_means, voxel_keys
from .true_surface import WallRow

CELL_M = 0.25
BLOCK_PX = 5
DISPARITY_MARGIN = 0.15         # the disparity search beyond the wall's corners' (a share of theirs)
REFINE_FEATURES = 2500
MIN_REFINE_INLIERS = 30
MODEL_VOXEL_M = 0.04            # the scene model's spacing: a pair's cells on its wall, the fusion's voxels
EXTENT_MARGIN_M = 1.5           # a pair's points kept this far past its row's ends (georeferencing)
WALL_BAND_M = 0.6               # ... and this near the pair's own median wall plane
SUPPORT_CELL_M = 0.18           # the outlier filter (:func:`supported`)
MIN_SUPPORT = 4
ACROSS_PRIOR_M = 0.03           # the relative position's error across the baseline (rms): the refinement's prior
ACROSS_PRIOR_WEIGHT = 0.05      # ... weighed as this share of the matches (a weak prior: the images decide)
BUDGET_SPACING_M = 0.5          # the wall points the error budget is evaluated at


@dataclass(frozen=True)
class PairPoints:
    """The wall points of one pair: where each truly is on the wall (s, height) and its
    depth error along the wall's normal; and the pair's points as the team believed
    them (:func:`wall_cloud`), for the scene model."""
    s_m: np.ndarray
    z_m: np.ndarray
    error_m: np.ndarray
    cloud: Cloud = Cloud.empty()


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
    cloud: Cloud = Cloud.empty()  # the wall's points as believed, for the scene model
    reason: str = ""              # why a wall has few or no points, when it is known
    motion_blur_px: float = 0.0   # the most any of its images moved during the exposure

    def to_doc(self) -> dict:
        doc = {"segment": self.segment, "constellation": self.constellation, "coverage": round(self.coverage, 4),
               "depth_error_m": {"median": _r(self.median_m), "p95": _r(self.p95_m)},
               "predicted_depth_error_m": _r(self.predicted_m), "points": self.points,
               "time_s": round(self.time_s, 3)}
        if self.reason:
            doc["reason"] = self.reason
        if self.motion_blur_px:
            doc["motion_blur_px"] = round(self.motion_blur_px, 3)
        if self.as_believed is not None:
            b = self.as_believed
            doc["as_believed"] = {"coverage": round(b.coverage, 4), "points": b.points,
                                  "depth_error_m": {"median": _r(b.median_m), "p95": _r(b.p95_m)}}
        return doc


def _r(v: float) -> float | None:
    return round(float(v), 5) if np.isfinite(v) else None


def read_image_bytes(path: Path) -> bytes:
    """An image file's bytes (decoded where the work runs: :func:`decode_image`)."""
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise RunError(f"{path}: missing (cameras.json names it)") from None
    except OSError as exc:
        raise RunError(f"{path}: {exc.strerror}") from None


def decode_image(path: Path, data: bytes, shape: tuple[int, int]) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE) if data else None
    if image is None:
        raise RunError(f"{path}: not a readable image")
    if image.shape != shape:
        raise RunError(f"{path}: {image.shape[1]}x{image.shape[0]} px, cameras.json says {shape[1]}x{shape[0]}")
    return image


def read_image(path: Path, shape: tuple[int, int]) -> np.ndarray:
    return decode_image(path, read_image_bytes(path), shape)


def relative_pose(left: CameraPose, right: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """(R, T) with X_right = R X_left + T, camera axes."""
    R = right.r_world_from_camera.T @ left.r_world_from_camera
    return R, right.r_world_from_camera.T @ (left.position_ned_m - right.position_ned_m)


def _features(sift, image: np.ndarray) -> tuple[list, np.ndarray | None]:
    """SIFT on the image at half its resolution: OpenCV's SIFT doubles its input first, so
    this is the full resolution's detail at a quarter of the work, and as accurate
    (docs/benchmarks.md, "The assessment's time")."""
    return sift.detectAndCompute(cv2.pyrDown(image), None)


def _full_resolution(points_px: np.ndarray) -> np.ndarray:
    """Pixel coordinates in a :func:`_features` image, in the full image."""
    return 2.0 * points_px + 0.5


def _halved(shot: tuple[np.ndarray, CaptureImage]) -> tuple[np.ndarray, CaptureImage]:
    """An image at half its resolution (with :func:`_halved_camera`)."""
    return cv2.pyrDown(shot[0]), shot[1]


def _halved_camera(K: np.ndarray) -> np.ndarray:
    """The camera matrix of :func:`_halved` images (the inverse of :func:`_full_resolution`)."""
    return np.array([[0.5, 0.0, -0.25], [0.0, 0.5, -0.25], [0.0, 0.0, 1.0]]) @ K


def _matches(img_l: np.ndarray, img_r: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """SIFT matches of the pair that agree with one essential matrix (RANSAC, 1 px)."""
    sift = cv2.SIFT_create(nfeatures=REFINE_FEATURES)
    (kl, dl), (kr, dr) = _features(sift, img_l), _features(sift, img_r)
    if dl is None or dr is None or len(kl) < 8 or len(kr) < 8:
        return None
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(dl, dr, k=2)
    good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < 0.75 * n.distance]
    if len(good) < MIN_REFINE_INLIERS:
        return None
    pl = _full_resolution(np.float64([kl[m.queryIdx].pt for m in good]))
    pr = _full_resolution(np.float64([kr[m.trainIdx].pt for m in good]))
    _, mask = cv2.findEssentialMat(pl, pr, K, cv2.RANSAC, 0.9999, 1.0)
    if mask is None or mask.sum() < MIN_REFINE_INLIERS:
        return None
    keep = mask.ravel().astype(bool)
    return pl[keep], pr[keep]


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def image_relative_pose(img_l: np.ndarray, img_r: np.ndarray, K: np.ndarray, left: CameraPose,
                        right: CameraPose, range_m: float = math.nan) -> tuple[np.ndarray, np.ndarray] | None:
    """The pair's relative pose refined on its own images: the relative rotation, the
    height difference and the horizontal offset's direction are fitted to the SIFT
    matches (Sampson error, robust loss), the direction under a weak prior of the
    believed one (the relative localization's, ``ACROSS_PRIOR_M``); the offset's length
    makes the baseline ``range_m`` (the UWB range) if known, else the believed one.
    Not a free essential matrix: its scale is the range's, and a wall seen at a short
    baseline is nearly a plane, which leaves the direction weak without the prior; at
    the budget's baselines (4-6 m) the ground below the wall in the images holds it.
    None if too few matches agree."""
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

    across = np.array([-along[1], along[0]])
    base_m = float(np.linalg.norm(step[:2]))

    def pose(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        R = cv2.Rodrigues(p[:3])[0] @ R0
        dz = step[2] + p[3]
        length = math.sqrt(max(range_m ** 2 - dz ** 2, 0.0)) if math.isfinite(range_m) else base_m
        turn = p[4] / max(base_m, 1e-9)                            # the offset's direction, turned by its across
        horizontal = (along * math.cos(turn) + across * math.sin(turn)) * length
        return R, -R @ (to_left @ np.array([*horizontal, dz]))

    def residuals(p: np.ndarray) -> np.ndarray:
        R, T = pose(p)
        E = _skew(T) @ R
        ex, etx = xl @ E.T, xr @ E
        num = np.einsum("ij,ij->i", xr, ex)
        sampson = K[0, 0] * num / np.sqrt(ex[:, 0] ** 2 + ex[:, 1] ** 2 + etx[:, 0] ** 2 + etx[:, 1] ** 2)
        return np.append(sampson, ACROSS_PRIOR_WEIGHT * math.sqrt(len(xl)) * p[4] / ACROSS_PRIOR_M)

    fit = least_squares(residuals, np.zeros(5), loss="soft_l1", f_scale=0.5)
    return pose(fit.x)


def pair_points(left: tuple[np.ndarray, CaptureImage], right: tuple[np.ndarray, CaptureImage], K: np.ndarray,
                wall: WallRow, refine: bool = False, cloud: bool = True) -> PairPoints | None:
    """Triangulate the wall from two images (module docstring) with their believed
    relative pose, or with ``refine`` its orientation from the images (None if that
    fails); the points for the scene model too with ``cloud``."""
    (img_l, cap_l), (img_r, cap_r) = left, right
    bl = cap_l.believed
    R, T = relative_pose(bl, cap_r.believed)
    if T[0] > 0:                                        # OpenCV's right camera is at -x of its left
        return pair_points(right, left, K, wall, refine, cloud)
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
    disp = _disparity(rect[0], rect[1], lo, span, _wall_box(wall, bl, R1, P1, (w, h)))
    v, u = np.nonzero(disp >= lo)
    pts = _reprojected(u, v, disp[v, u], Q)
    ray_l = (np.linalg.inv(P1[:, :3]) @ np.stack([u + 0.0, v + 0.0, np.ones(len(u))])).T @ R1   # left camera axes
    measured = _against_truth(ray_l, np.linalg.norm(pts, axis=1), cap_l.true, wall)
    if not cloud:
        return measured
    world = (pts @ R1) @ bl.r_world_from_camera.T + bl.position_ned_m
    return replace(measured, cloud=wall_cloud(world, rect[0][v, u], wall, cap_l.constellation))


def wall_cloud(world_ned_m: np.ndarray, grey: np.ndarray, wall: WallRow, constellation: int) -> Cloud:
    """A pair's points on its wall row, as believed: those within the row's extent (a
    margin for the georeferencing) and within ``WALL_BAND_M`` of the pair's own median
    plane (sky, ground and speckles off it are dropped), one point per ``MODEL_VOXEL_M``
    cell of the wall's plane: the mean of the pixels seen there (their noise averaged)."""
    rel = world_ned_m[:, :2] - wall.a
    s, off, z = rel @ wall.dir, rel @ wall.normal, -world_ned_m[:, 2]
    m = EXTENT_MARGIN_M
    inside = (s >= -m) & (s <= wall.length_m + m) & (z >= wall.bottom_m - m) & (z <= wall.top_m + m)
    if not inside.any():
        return Cloud.empty()
    keep = inside & (np.abs(off - np.median(off[inside])) <= WALL_BAND_M)
    cells = np.column_stack([s[keep], z[keep]])
    pts, grey_mean = cell_means(cells, MODEL_VOXEL_M, world_ned_m[keep], grey[keep].astype(float))
    cloud = Cloud(pts, np.round(grey_mean).astype(np.uint8), np.full(len(pts), constellation, np.int32))
    return cloud.take(supported(cloud.ned_m))


def supported(points: np.ndarray) -> np.ndarray:
    """The points in a cell of ``SUPPORT_CELL_M`` that holds at least ``MIN_SUPPORT``
    points (an outlier filter: a cell on a wall holds about 20 of the model's points, a
    speckle's few)."""
    if not len(points):
        return np.zeros(0, bool)
    inverse, counts = cell_index(voxel_keys(points, SUPPORT_CELL_M))
    return counts[inverse] >= MIN_SUPPORT


def _disparity_range(wall: WallRow, believed: CameraPose, R1: np.ndarray, P1: np.ndarray,
                     baseline_m: float) -> tuple[int, int]:
    """The disparities the wall can have in the rectified pair (its corners, and ``DISPARITY_MARGIN``)."""
    z = _rectified(_corners(wall), believed, R1)[2]
    d = P1[0, 0] * baseline_m / np.clip(z, 1.0, None)
    lo = max(0, int(np.floor(d.min() * (1 - DISPARITY_MARGIN) / 16) * 16))
    return lo, max(16, int(np.ceil((d.max() * (1 + DISPARITY_MARGIN) - lo) / 16) * 16))


def _corners(wall: WallRow, margin_m: float = 0.0) -> np.ndarray:
    """The wall row's four corners (NED), ``margin_m`` beyond its ends, foot and top."""
    m = margin_m
    return np.array([[*(wall.a + s * wall.dir), -z] for s in (-m, wall.length_m + m)
                     for z in (wall.bottom_m - m, wall.top_m + m)])


def _rectified(points_ned_m: np.ndarray, believed: CameraPose, R1: np.ndarray) -> np.ndarray:
    """Points (N, 3) in the rectified left camera's axes, (3, N)."""
    return R1 @ believed.r_world_from_camera.T @ (points_ned_m - believed.position_ned_m).T


def _wall_box(wall: WallRow, believed: CameraPose, R1: np.ndarray, P1: np.ndarray,
              size: tuple[int, int]) -> tuple[int, int, int, int]:
    """The rows and columns (r0, r1, c0, c1) of the rectified left image that can hold
    the wall row's points the model keeps (its extent and ``EXTENT_MARGIN_M`` around it);
    the whole image if a corner is behind the camera."""
    w, h = size
    cam = _rectified(_corners(wall, EXTENT_MARGIN_M), believed, R1)
    if (cam[2] <= 0.5).any():
        return 0, h, 0, w
    px = (P1[:, :3] @ cam)[:2] / cam[2]
    (c0, r0), (c1, r1) = np.floor(px.min(axis=1)) - BLOCK_PX, np.ceil(px.max(axis=1)) + BLOCK_PX
    r0, r1, c0, c1 = (int(np.clip(x, 0, n)) for x, n in ((r0, h), (r1, h), (c0, w), (c1, w)))
    return (r0, r1, c0, c1) if r1 > r0 and c1 > c0 else (0, h, 0, w)


def _disparity(left: np.ndarray, right: np.ndarray, lo: int, span: int,
               box: tuple[int, int, int, int]) -> np.ndarray:
    """SGBM disparity (px) of the left image within ``box`` (:func:`_wall_box`), the
    right image's columns that far to the left included (zeros past its border) so that
    the wall's end near it is matched too. Invalid pixels are below ``lo``."""
    r0, r1, c0, c1 = box
    start = c0 - lo - span                                # the left crop's first column that can match
    pad = max(-start, 0)
    sgbm = cv2.StereoSGBM_create(minDisparity=lo, numDisparities=span, blockSize=BLOCK_PX,
                                 P1=8 * BLOCK_PX ** 2, P2=32 * BLOCK_PX ** 2, disp12MaxDiff=1, uniquenessRatio=10,
                                 speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    crops = [cv2.copyMakeBorder(np.ascontiguousarray(img[r0:r1, max(start, 0):c1]), 0, 0, pad, 0,
                                cv2.BORDER_CONSTANT, value=0) for img in (left, right)]
    disp = np.full(left.shape, lo - 1, np.float32)
    disp[r0:r1, c0:c1] = sgbm.compute(*crops)[:, lo + span:].astype(np.float32) / 16.0
    disp[left == 0] = lo - 1                              # outside the rectified image
    return disp


def _reprojected(u: np.ndarray, v: np.ndarray, d: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The camera-frame points of rectified pixels (u, v) at disparities ``d`` (as
    cv2.reprojectImageTo3D, for these pixels only)."""
    x = np.stack([u, v, d, np.ones(len(u))]).astype(np.float64)
    h = Q @ x
    return (h[:3] / h[3]).T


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
    cols, rows = wall.cells(CELL_M)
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


def _predicted(plan: Plan, c, wall: WallRow, believed: list[CameraPose]) -> float:
    """The planner's error budget for the constellation as flown (its believed camera
    poses, leader first); the quantisation bound where the plan has no camera."""
    if plan.camera is None:
        return c.cost_depth
    lead = believed[0]
    return predicted_error_m(plan.camera, plan.error_budget, (lead.position_ned_m, lead.r_world_from_camera),
                             [b.position_ned_m for b in believed[1:]], wall.samples(BUDGET_SPACING_M),
                             np.array([*wall.normal, 0.0]))


def constellation_images(plan: Plan, cams: Cameras, cid: int) -> dict[int, bytes]:
    """The bytes of each team member's image of constellation ``cid`` (by UAV id)."""
    team = next(t for t in plan.teams if cid in t.order)
    shots = {i.uav: i for i in cams.of(cid)}
    missing = [u for u in team.uavs if u not in shots]
    if missing:
        raise RunError(f"constellation {cid}: no image of UAV {', '.join(map(str, missing))} in cameras.json")
    return {u: read_image_bytes(shots[u].file) for u in team.uavs}


def assess_constellation(plan: Plan, cams: Cameras, cid: int, data: dict[int, bytes] | None = None) -> WallQuality:
    """One constellation's wall quality and cloud, from its images (``data``: their
    bytes by UAV id, as :func:`constellation_images` reads them; read here if None)."""
    t0 = time.perf_counter()
    data = data if data is not None else constellation_images(plan, cams, cid)
    c = plan.constellation(cid)
    seg = next(s for s in plan.segments if s.id == c.segment)
    wall = WallRow.of(seg, plan)
    team = next(t for t in plan.teams if cid in t.order)
    shots = {i.uav: i for i in cams.of(cid)}
    images = {u: (decode_image(shots[u].file, data[u], (cams.height_px, cams.width_px)), shots[u])
              for u in team.uavs}
    lead = images[team.uavs[0]]
    half_lead, half_K = _halved(lead), _halved_camera(cams.K)   # as believed: the poses' error, a quarter of the work
    plain = [pair_points(half_lead, _halved(images[u]), half_K, wall, cloud=False) for u in team.uavs[1:]]
    refined = [pair_points(lead, images[u], cams.K, wall, refine=True) for u in team.uavs[1:]]
    failed = [u for u, r in zip(team.uavs[1:], refined) if r is None]
    reason = "" if not failed else (f"too few image matches agree for the relative orientation of UAV "
                                    f"{', '.join(map(str, failed))} with its leader: that pair is left out")
    refined = [r for r in refined if r is not None]          # a pair whose images do not match makes no points
    predicted = _predicted(plan, c, wall, [images[u][1].believed for u in team.uavs])
    as_believed = _wall_quality(seg, cid, predicted, wall, plain, 0.0)
    q = _wall_quality(seg, cid, predicted, wall, refined, time.perf_counter() - t0)
    if not q.points and not reason:
        reason = "no point of the wall was matched between the images"
    return replace(q, as_believed=as_believed, cloud=Cloud.join([p.cloud for p in refined]), reason=reason,
                   motion_blur_px=max(shot.motion_blur_px for _, shot in images.values()))


def assess(run: Path, plan: Plan | None = None, progress=None, engine: InProcess | None = None) -> list[WallQuality]:
    """Every captured constellation's wall quality (those with images), each one task of
    ``engine`` (:mod:`distributed_assessment`; None: here, one after another)."""
    run = Path(run)
    plan = plan or _run_plan(run)
    cams = load_cameras(run)
    cids = sorted({i.constellation for i in cams.images})
    unknown = [c for c in cids if c not in {k.id for k in plan.constellations}]
    if unknown:
        raise RunError(f"{run / 'captures' / 'cameras.json'}: constellation {unknown[0]} is not in the plan")
    return (engine or InProcess()).map(assess_constellation, (plan, cams),
                                       ((cid, constellation_images(plan, cams, cid)) for cid in cids), progress)


def _run_plan(run: Path) -> Plan:
    if not (run / "plan.json").exists():
        raise RunError(f"{run / 'plan.json'}: missing (mc-demo writes it; else give the plan: --plan)")
    return load_plan(run / "plan.json")


def write_quality(run: Path, walls: list[WallQuality], model: "ModelQuality | None" = None) -> Path:
    path = Path(run) / "quality.json"
    tmp = path.with_suffix(".json.tmp")
    doc = {"walls": [w.to_doc() for w in walls]}
    if model is not None:
        doc["scene"] = model.to_doc()
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(path)
    return path


def summary_line(result: "RunAssessment") -> str:
    """One line for the walls, and one for the scene model when there is one."""
    walls = result.walls
    line = _walls_line(walls)
    if result.model is None:
        return line
    a, b = result.model.absolute, result.model.aligned
    return (f"{line}\n  scene model: {result.model_points} points; F1 at 5 / 10 cm {a.f1[0.05]:.2f} / "
            f"{a.f1[0.1]:.2f} absolute, {b.f1[0.05]:.2f} / {b.f1[0.1]:.2f} aligned per building (recall at 10 cm "
            f"{b.recall[0.1]:.2f}); {result.time_s / max(1, len(walls)):.2f} s per constellation in all")


def _walls_line(walls: list[WallQuality]) -> str:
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
    fig = plt.figure(figsize=(3.2 * max(cols, 3), 3.0 * rows))
    grid = fig.add_gridspec(rows, cols)
    ax = fig.add_subplot(grid[0, :])
    x = np.arange(len(walls))
    med = np.array([w.median_m for w in walls])
    p95 = np.array([w.p95_m for w in walls])
    ax.bar(x - 0.2, med, 0.4, color="tab:blue", label="measured median")
    ax.errorbar(x - 0.2, med, yerr=[np.zeros_like(med), np.nan_to_num(p95 - med)], fmt="none", ecolor="k",
                capsize=3, label="to p95")
    ax.bar(x + 0.2, [w.predicted_m for w in walls], 0.4, color="tab:orange", label="predicted (the error budget)")
    raw = [w.as_believed.median_m if w.as_believed else np.nan for w in walls]
    ax.plot(x - 0.2, raw, "rv", label="median with the poses as believed")
    ax.set_yscale("log")
    ax.set_ylim(top=6.0 * float(np.nanmax([1.0, *raw, *np.nan_to_num(p95)])))     # room for the legend above them
    ax.set_xticks(x, [f"c{w.constellation}" for w in walls], rotation=90 if len(walls) > 24 else 0)
    ax.set_ylabel("depth error [m]")
    ax.set_title("Depth error per wall: measured (rendered images, believed poses refined on them) and predicted")
    ax.legend(fontsize=8, ncol=4, loc="upper right")
    ax.grid(alpha=0.3, which="both")
    top = max(1.0, 100 * np.nanpercentile(np.concatenate([q.covered.ravel() for q in maps]), 95)) if maps else 1.0
    for i, w in enumerate(maps):
        a = fig.add_subplot(grid[1 + i // cols, i % cols])
        im = a.imshow(w.covered * 100, cmap="viridis", vmin=0, vmax=top, interpolation="nearest",
                      extent=(0, w.covered.shape[1] * CELL_M, 0, w.covered.shape[0] * CELL_M))
        a.set_facecolor("#d62728")
        a.set_title(f"c{w.constellation}: {100 * w.coverage:.1f} % covered", fontsize=9)
        a.set_xlabel("along the wall [m]", fontsize=8)
        a.set_ylabel("height in the row [m]", fontsize=8)
        if i % cols == cols - 1 or i == len(maps) - 1:          # one scale a row: they share it
            fig.colorbar(im, ax=a, label="|error| [cm]", shrink=0.8)
    if len(walls) > len(maps):
        fig.suptitle(f"coverage maps of the first {len(maps)} of {len(walls)} walls (red: no point)", fontsize=9)
    fig.subplots_adjust(left=0.06, right=0.97, bottom=0.07, top=0.92 if len(walls) > len(maps) else 0.95,
                        hspace=0.6, wspace=0.35)
    fig.savefig(path, dpi=90)                           # a fixed layout: tight_layout draws the figure once more
    plt.close(fig)
    return path


@dataclass(frozen=True)
class RunAssessment:
    walls: list[WallQuality]
    model: "ModelQuality | None"       # None without walls
    model_points: int
    time_s: float


def assess_run(run: Path, plan: Plan | None = None, progress=None, engine: InProcess | None = None) -> RunAssessment:
    """``mc-gs assess``: quality.json, quality.png, the scene model (``model/``) and the
    COLMAP model of a run folder (the followers' believed poses put in first,
    :func:`capture_poses.compose_believed`)."""
    from .capture_poses import compose_believed
    from .colmap_export import export_colmap
    from .model_figure import model_figure
    from .scene_model import build_model
    t0 = time.perf_counter()
    run = Path(run)
    plan = plan or _run_plan(run)
    compose_believed(run, plan)
    walls = assess(run, plan, progress, engine)
    cloud, model, points = None, None, 0
    if walls:
        cloud, model = build_model(run, plan, [(w.segment, w.cloud) for w in walls], MODEL_VOXEL_M, engine)
        points = len(cloud)
        quality_figure(walls, run / "quality.png")
        model_figure(cloud, model, plan, run / "model.png")
    write_quality(run, walls, model)
    export_colmap(run, cloud=cloud)
    return RunAssessment(walls, model, points, time.perf_counter() - t0)
