"""The run's images, their believed poses and the scene model's points as a COLMAP text
model (``colmap/``: cameras.txt, images.txt, points3D.txt). COLMAP's world frame is the
mission frame (north, east, down). Each model point is observed where it projects in
the images of the constellation that made it (at most ``POINTS_PER_CONSTELLATION`` per
constellation, evenly spread), so that COLMAP's ``point_triangulator`` or
``bundle_adjuster`` can carry on from a consistent model; with no model, points3D.txt
is empty and ``colmap feature_extractor`` with ``--image_path RUN/captures`` starts it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .capture_poses import Cameras, load_cameras
from .point_cloud import Cloud

POINTS_PER_CONSTELLATION = 5000


def export_colmap(run: Path, cams: Cameras | None = None, cloud: Cloud | None = None) -> Path:
    run = Path(run)
    cams = cams or load_cameras(run)
    out = run / "colmap"
    out.mkdir(exist_ok=True)
    k = cams.K
    (out / "cameras.txt").write_text(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        f"1 PINHOLE {cams.width_px} {cams.height_px} {k[0, 0]:.6f} {k[1, 1]:.6f} {k[0, 2]:.6f} {k[1, 2]:.6f}\n")
    images = sorted(cams.images, key=lambda i: (i.constellation, i.uav))
    observed, tracks = _observations(cams, images, cloud if cloud is not None else Cloud.empty())
    _write_images(out / "images.txt", images, observed)
    _write_points(out / "points3D.txt", tracks)
    return out


def _write_images(path: Path, images: list, observed: dict[int, tuple]) -> None:
    from scipy.spatial.transform import Rotation
    lines = ["# Image list with two lines of data per image:",
             "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME", "#   POINTS2D[] as (X, Y, POINT3D_ID)"]
    for n, img in enumerate(images, start=1):
        r_cw = img.believed.r_world_from_camera.T
        t = -r_cw @ img.believed.position_ned_m
        qx, qy, qz, qw = Rotation.from_matrix(r_cw).as_quat()
        uv, pids = observed.get(n, (np.zeros((0, 2)), np.zeros(0, int)))
        lines += [f"{n} {qw:.9f} {qx:.9f} {qy:.9f} {qz:.9f} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} 1 {img.file.name}",
                  " ".join(f"{x:.2f} {y:.2f} {pid}" for (x, y), pid in zip(uv.tolist(), pids.tolist()))]
    path.write_text("\n".join(lines) + "\n")


def _write_points(path: Path, tracks: list["Tracks"]) -> None:
    rows = ["# 3D point list with one line of data per point:",
            "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)"]
    for t in tracks:
        rows += [f"{pid} {x:.4f} {y:.4f} {z:.4f} {g} {g} {g} 1.0 " + " ".join(
                 f"{n} {i}" for n, i in zip(t.image_ids, seen) if i >= 0)
                 for pid, (x, y, z), g, seen in zip(t.pids.tolist(), t.xyz.tolist(), t.grey.tolist(),
                                                    t.index.T.tolist())]
    path.write_text("\n".join(rows) + "\n")


@dataclass(frozen=True)
class Tracks:
    """One constellation's points seen by at least two of its images: their ids, where
    they are, their grey, and each one's index in each image's observations (-1: not seen)."""
    image_ids: list[int]
    pids: np.ndarray
    xyz: np.ndarray
    grey: np.ndarray
    index: np.ndarray                   # (images, points)


def _observations(cams: Cameras, images: list, cloud: Cloud) -> tuple[dict[int, tuple], list[Tracks]]:
    """Per image id (from 1) its observations (x, y, point id), and per constellation
    the points seen by at least two of its images."""
    observed: dict[int, tuple] = {}
    tracks, count = [], 0
    for cid in np.unique(cloud.constellation):
        idx = np.flatnonzero(cloud.constellation == cid)
        idx = idx[np.linspace(0, len(idx) - 1, min(len(idx), POINTS_PER_CONSTELLATION)).astype(int)]
        xyz = cloud.ned_m[idx]
        ids = [n for n, img in enumerate(images, start=1) if img.constellation == cid]
        seen = [_project(cams, images[n - 1], xyz) for n in ids]
        keep = np.flatnonzero(np.sum([ok for _, ok in seen], axis=0) >= 2)
        pids = count + 1 + np.arange(len(keep))
        count += len(keep)
        index = np.full((len(ids), len(keep)), -1)
        for row, (n, (uv, ok)) in enumerate(zip(ids, seen)):
            mine = ok[keep]
            observed[n] = (uv[keep[mine]], pids[mine])
            index[row, mine] = np.arange(mine.sum())
        tracks.append(Tracks(ids, pids, xyz[keep], cloud.intensity[idx[keep]].astype(int), index))
    return observed, tracks


def _project(cams: Cameras, img, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cam = (xyz - img.believed.position_ned_m) @ img.believed.r_world_from_camera
    z = np.maximum(cam[:, 2], 1e-9)
    uv = (cam[:, :2] / z[:, None]) @ cams.K[:2, :2].T + cams.K[:2, 2]
    ok = (cam[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cams.width_px) & (uv[:, 1] >= 0) & (uv[:, 1] < cams.height_px)
    return uv, ok
