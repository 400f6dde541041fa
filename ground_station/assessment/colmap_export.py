"""The run's images, their believed poses and the scene model's points as a COLMAP text
model (``colmap/``: cameras.txt, images.txt, points3D.txt). COLMAP's world frame is the
mission frame (north, east, down). Each model point is observed where it projects in
the images of the constellation that made it (at most ``POINTS_PER_CONSTELLATION`` per
constellation, evenly spread), so that COLMAP's ``point_triangulator`` or
``bundle_adjuster`` can carry on from a consistent model; with no model, points3D.txt
is empty and ``colmap feature_extractor`` with ``--image_path RUN/captures`` starts it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .capture_poses import Cameras, load_cameras
from .point_cloud import Cloud

POINTS_PER_CONSTELLATION = 5000


def export_colmap(run: Path, cams: Cameras | None = None, cloud: Cloud | None = None) -> Path:
    from scipy.spatial.transform import Rotation
    run = Path(run)
    cams = cams or load_cameras(run)
    out = run / "colmap"
    out.mkdir(exist_ok=True)
    k = cams.K
    (out / "cameras.txt").write_text(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        f"1 PINHOLE {cams.width_px} {cams.height_px} {k[0, 0]:.6f} {k[1, 1]:.6f} {k[0, 2]:.6f} {k[1, 2]:.6f}\n")
    images = sorted(cams.images, key=lambda i: (i.constellation, i.uav))
    observed, points = _observations(cams, images, cloud if cloud is not None else Cloud.empty())
    lines = ["# Image list with two lines of data per image:",
             "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME", "#   POINTS2D[] as (X, Y, POINT3D_ID)"]
    for n, img in enumerate(images, start=1):
        r_cw = img.believed.r_world_from_camera.T
        t = -r_cw @ img.believed.position_ned_m
        qx, qy, qz, qw = Rotation.from_matrix(r_cw).as_quat()
        lines += [f"{n} {qw:.9f} {qx:.9f} {qy:.9f} {qz:.9f} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} 1 {img.file.name}",
                  " ".join(f"{x:.2f} {y:.2f} {pid}" for x, y, pid in observed[n])]
    (out / "images.txt").write_text("\n".join(lines) + "\n")
    rows = ["# 3D point list with one line of data per point:",
            "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)"]
    rows += [f"{pid} {x:.4f} {y:.4f} {z:.4f} {g} {g} {g} 1.0 " + " ".join(f"{i} {j}" for i, j in track)
             for pid, (x, y, z), g, track in points]
    (out / "points3D.txt").write_text("\n".join(rows) + "\n")
    return out


def _observations(cams: Cameras, images: list, cloud: Cloud):
    """Per image id (from 1) its (x, y, point id) list, and the points (id, xyz, grey,
    track) seen by at least two images of their constellation."""
    observed: dict[int, list] = {n: [] for n in range(1, len(images) + 1)}
    points = []
    for cid in np.unique(cloud.constellation):
        idx = np.flatnonzero(cloud.constellation == cid)
        idx = idx[np.linspace(0, len(idx) - 1, min(len(idx), POINTS_PER_CONSTELLATION)).astype(int)]
        xyz = cloud.ned_m[idx]
        seen = [(n, *_project(cams, img, xyz)) for n, img in enumerate(images, start=1) if img.constellation == cid]
        for j in np.flatnonzero(np.sum([ok for _, _, ok in seen], axis=0) >= 2):
            pid = len(points) + 1
            track = []
            for n, uv, ok in seen:
                if ok[j]:
                    track.append((n, len(observed[n])))
                    observed[n].append((uv[j, 0], uv[j, 1], pid))
            points.append((pid, xyz[j], int(cloud.intensity[idx[j]]), track))
    return observed, points


def _project(cams: Cameras, img, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cam = (xyz - img.believed.position_ned_m) @ img.believed.r_world_from_camera
    z = np.maximum(cam[:, 2], 1e-9)
    uv = (cam[:, :2] / z[:, None]) @ cams.K[:2, :2].T + cams.K[:2, 2]
    ok = (cam[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cams.width_px) & (uv[:, 1] >= 0) & (uv[:, 1] < cams.height_px)
    return uv, ok
