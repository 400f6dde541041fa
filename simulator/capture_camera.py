"""The capture camera: images of the scene's buildings from a pose, by ray casting.

Every pixel's ray is cast against the ground (the downward camera's seeded texture),
each building's walls (a seeded texture per wall, different on each) and roofs (plain);
what no ray hits is sky. Walls are planes, so a ray's hit is one division per wall; the
nearest hit wins. The image is grey, ``camera.resolution_px`` wide and ``rows_px`` high.

The gimbal (docs/planning.md, "3D"): it levels the camera in roll and holds the
commanded pitch against the autopilot's attitude estimate, so the camera's true
attitude is the commanded one plus the estimate's roll and pitch errors, and its
heading is the airframe's true heading. :func:`camera_attitudes` gives both the true
and the believed (commanded pitch, estimated heading) rotations.
"""
from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from protocol.downward_camera import rotation_from_euler
from protocol.scene import Camera, Scene, building_outlines

from .camera import ground_texture

WALL_M_PER_TEXEL = 0.04
WALL_TEXTURE_PX = 512
TILE_ROWS_MAX = 1 << 20        # a tile (i, j) keyed as i * TILE_ROWS_MAX + j
GROUND_M_PER_PX = 0.1
MAX_RANGE_M = 250.0
SKY_GREY = 215
BLUR_STEP_PX = 0.5           # an exposure is rendered once per this much motion blur ...
MAX_EXPOSURE_RENDERS = 16    # ... up to this many times

# camera axes (x right, y down, z forward) in the body frame (FRD)
BODY_FROM_FORWARD_CAMERA = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def camera_rotation(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """R_world_from_camera (NED) of a forward camera with this attitude."""
    return rotation_from_euler(roll_rad, pitch_rad, yaw_rad) @ BODY_FROM_FORWARD_CAMERA


def camera_attitudes(true_euler: np.ndarray, est_euler: np.ndarray, gimbal_pitch_deg: float):
    """(true, believed) R_world_from_camera of the gimbal camera (module docstring)."""
    pitch = math.radians(gimbal_pitch_deg)
    err = np.asarray(true_euler, float) - np.asarray(est_euler, float)
    true = camera_rotation(float(err[0]), pitch + float(err[1]), float(true_euler[2]))
    believed = camera_rotation(0.0, pitch, float(est_euler[2]))
    return true, believed


def intrinsics(cam: Camera) -> dict:
    f = cam.focal_px
    return {"width_px": cam.resolution_px, "height_px": cam.rows_px, "fx_px": f, "fy_px": f,
            "cx_px": cam.resolution_px / 2, "cy_px": cam.rows_px / 2}


def K(cam: Camera) -> np.ndarray:
    i = intrinsics(cam)
    return np.array([[i["fx_px"], 0.0, i["cx_px"]], [0.0, i["fy_px"], i["cy_px"]], [0.0, 0.0, 1.0]])


@lru_cache(maxsize=128)
def wall_texture(seed: int) -> np.ndarray:
    return ground_texture(seed, WALL_TEXTURE_PX)


class Wall:
    """One building wall: from ``a`` to ``b`` (north, east), ``height_m`` high, outward ``normal``."""

    def __init__(self, a: np.ndarray, b: np.ndarray, height_m: float, seed: int) -> None:
        self.a, self.b, self.height_m, self.seed = np.asarray(a, float), np.asarray(b, float), height_m, seed
        self.corners_ned = np.array([[*self.a, 0.0], [*self.a, -height_m], [*self.b, 0.0], [*self.b, -height_m]])
        d = self.b - self.a
        self.length_m = float(np.linalg.norm(d))
        self.dir = d / self.length_m
        self.normal = np.array([self.dir[1], -self.dir[0]])
        self.shade = 0.75 + 0.25 * abs(math.cos(math.atan2(self.normal[1], self.normal[0]) - 0.6))


def scene_walls(scene: Scene) -> tuple[list[Wall], list[tuple[np.ndarray, float]]]:
    """Every building's walls (counter-clockwise outlines: outward normals) and roofs."""
    outlines = building_outlines(scene.cuboids, scene.polygons)
    walls, roofs = [], []
    for bi, (ring, h) in enumerate(outlines):
        if _signed_area(ring) < 0:
            ring = ring[::-1]
        for fi in range(len(ring)):
            a, b = ring[fi], ring[(fi + 1) % len(ring)]
            if np.linalg.norm(b - a) > 1e-3:
                walls.append(Wall(a, b, h, 1000 + 64 * bi + fi))
        roofs.append((ring, h))
    return walls, roofs


def _signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


class SceneRenderer:
    """Renders the capture camera's images of one scene."""

    def __init__(self, scene: Scene, seed: int = 1) -> None:
        self.cam = scene.camera
        self.walls, self.roofs = scene_walls(scene)
        self.ground = ground_texture(seed, 2048, GROUND_M_PER_PX)
        w, h = self.cam.resolution_px, self.cam.rows_px
        u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        k = K(self.cam)
        self._rays_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)

    def render(self, pos_ned: np.ndarray, r_world_from_camera: np.ndarray) -> np.ndarray:
        """The (rows_px, resolution_px) uint8 image from ``pos_ned`` looking along R."""
        image, _ = self._render(pos_ned, r_world_from_camera)
        return np.clip(image, 0, 255).astype(np.uint8)

    def expose(self, pos_ned: np.ndarray, r_world_from_camera: np.ndarray, vel_ned_m_s: np.ndarray,
               exposure_s: float) -> tuple[np.ndarray, float]:
        """The image integrated over an exposure centred on the instant, the camera moving
        at ``vel_ned_m_s``, and its motion blur (pixels at the median depth): one render
        per ``BLUR_STEP_PX`` of blur, averaged (a still or slow camera: one)."""
        centre, depth = self._render(pos_ned, r_world_from_camera)
        v_cam = r_world_from_camera.T @ np.asarray(vel_ned_m_s, float)
        seen = np.isfinite(depth)
        blur = float(np.hypot(v_cam[0], v_cam[1]) * exposure_s * K(self.cam)[0, 0] / np.median(depth[seen])) \
            if seen.any() else 0.0
        n = min(int(math.ceil(blur / BLUR_STEP_PX)), MAX_EXPOSURE_RENDERS)
        if n <= 1:
            return np.clip(centre, 0, 255).astype(np.uint8), blur
        offsets = (np.arange(n) + 0.5) / n - 0.5
        frames = [self._render(np.asarray(pos_ned, float) + np.asarray(vel_ned_m_s, float) * exposure_s * f,
                               r_world_from_camera)[0] for f in offsets]
        return np.clip(np.mean(frames, axis=0), 0, 255).astype(np.uint8), blur

    def _render(self, pos_ned: np.ndarray, r_world_from_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The image (float) and each pixel's range (inf: sky)."""
        c = np.asarray(pos_ned, float)
        rays = (self._rays_cam @ r_world_from_camera.T).astype(np.float32)
        depth = np.full(rays.shape[:2], np.inf, np.float32)
        image = np.full(rays.shape[:2], SKY_GREY, np.float32)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            self._ground(c, rays, depth, image)
            for roof, h in self.roofs:
                self._roof(c, rays, roof, h, depth, image)
            for wall in self.walls:
                if self._in_view(c, r_world_from_camera, wall):
                    self._wall(c, rays, wall, depth, image)
        return image, depth

    def _ground(self, c, rays, depth, image) -> None:
        t = np.where(rays[..., 2] > 1e-6, -c[2] / rays[..., 2], np.inf).astype(np.float32)
        t[t > MAX_RANGE_M * 4] = np.inf
        hit = np.isfinite(t)
        north, east = c[0] + t * rays[..., 0], c[1] + t * rays[..., 1]
        size = self.ground.shape[0]
        mx = np.where(hit, east / GROUND_M_PER_PX, 0).astype(np.float32) % size
        my = np.where(hit, north / GROUND_M_PER_PX, 0).astype(np.float32) % size
        tex = cv2.remap(self.ground, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP).astype(np.float32)
        fade = np.clip(1.0 - t / (MAX_RANGE_M * 4), 0.0, 1.0)       # haze toward the horizon
        image[hit] = (tex * fade + SKY_GREY * (1 - fade))[hit]
        depth[hit] = t[hit]

    def _in_view(self, c: np.ndarray, r_world_from_camera: np.ndarray, wall: Wall) -> bool:
        """False if the wall is surely out of the image: behind the camera, or wholly to
        one side of it (a wall with a corner behind the camera is kept)."""
        cam = (wall.corners_ned - c) @ r_world_from_camera
        if (cam[:, 2] <= 0.1).all():
            return False
        if (cam[:, 2] <= 0.1).any():
            return True
        f = self.cam.focal_px
        u = f * cam[:, 0] / cam[:, 2] + self.cam.resolution_px / 2
        v = f * cam[:, 1] / cam[:, 2] + self.cam.rows_px / 2
        return not ((u < 0).all() or (u > self.cam.resolution_px).all() or (v < 0).all()
                    or (v > self.cam.rows_px).all())

    def _wall(self, c, rays, wall: Wall, depth, image) -> None:
        n = np.array([wall.normal[0], wall.normal[1], 0.0])
        ahead = float(n[:2] @ (c[:2] - wall.a))
        if ahead <= 0 or ahead > MAX_RANGE_M:
            return                                                   # the camera is behind the wall
        denom = rays @ n.astype(np.float32)
        t = np.where(denom < -1e-6, -ahead / denom, np.inf).astype(np.float32)
        pn, pe, pd = c[0] + t * rays[..., 0], c[1] + t * rays[..., 1], c[2] + t * rays[..., 2]
        s = (pn - wall.a[0]) * wall.dir[0] + (pe - wall.a[1]) * wall.dir[1]
        up = -pd
        hit = (t < depth) & (s >= 0) & (s <= wall.length_m) & (up >= 0) & (up <= wall.height_m)
        if not hit.any():
            return
        sampled = self._wall_texels(wall, np.where(hit, s, 0.0), np.where(hit, wall.height_m - up, 0.0), hit)
        image[hit] = sampled[hit] * wall.shade
        depth[hit] = t[hit]

    @staticmethod
    def _wall_texels(wall: Wall, along_m: np.ndarray, down_m: np.ndarray, hit: np.ndarray) -> np.ndarray:
        """The wall's texture at (along, down from its top) where ``hit``: tiles of
        WALL_TEXTURE_PX, each its own seed, so that no pattern repeats on a wall."""
        size = WALL_TEXTURE_PX
        u, v = along_m[hit] / WALL_M_PER_TEXEL, down_m[hit] / WALL_M_PER_TEXEL
        ti, tj = (u // size).astype(np.int64), (v // size).astype(np.int64)
        mx, my = (u - ti * size).astype(np.float32), (v - tj * size).astype(np.float32)
        tiles, which = np.unique(ti * TILE_ROWS_MAX + tj, return_inverse=True)
        order = np.argsort(which, kind="stable")
        bounds = np.searchsorted(which[order], np.arange(len(tiles) + 1))
        texels = np.empty(len(u), np.float32)
        for k, key in enumerate(tiles):
            idx = order[bounds[k]:bounds[k + 1]]
            i, j = divmod(int(key), TILE_ROWS_MAX)
            tex = wall_texture(wall.seed * 4099 + 97 * i + j)
            texels[idx] = _sample(tex, mx[idx], my[idx])
        out = np.zeros(hit.shape, np.float32)
        out[hit] = texels
        return out

    def _roof(self, c, rays, ring: np.ndarray, h: float, depth, image) -> None:
        if -c[2] <= h:
            return                                                   # below the roof: it is not seen
        t = np.where(rays[..., 2] > 1e-6, (-h - c[2]) / rays[..., 2], np.inf)
        cand = np.flatnonzero((t < depth).ravel())
        if not len(cand):
            return
        import shapely
        tt = t.ravel()[cand]
        north = c[0] + tt * rays[..., 0].ravel()[cand]
        east = c[1] + tt * rays[..., 1].ravel()[cand]
        inside = shapely.contains_xy(shapely.polygons(ring), north, east)
        idx = cand[inside]
        image.ravel()[idx] = 120.0
        depth.ravel()[idx] = tt[inside]


def _sample(tex: np.ndarray, x: np.ndarray, y: np.ndarray, row: int = 4096) -> np.ndarray:
    """``tex`` at the points (x, y), bilinear, mirrored at its edges (cv2.remap on maps
    folded into rows: its maps must be narrower than 32767)."""
    n = len(x)
    pad = -n % row
    fold = lambda a: np.concatenate([a, np.zeros(pad, np.float32)]).reshape(-1, row)
    return cv2.remap(tex, fold(x), fold(y), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT).ravel()[:n]


class CaptureWriter:
    """Renders each capture on its own thread (the world loop does not wait) and writes
    ``captures/c<constellation>_uav<N>.png`` and, at :meth:`close`, ``cameras.json``
    (design.md): the true pose and the autopilot's (``believed`` until the run report
    puts a follower's relative estimate in)."""

    def __init__(self, out_dir, scene: Scene, seed: int = 1) -> None:
        import queue
        import threading
        from pathlib import Path
        self.dir = Path(out_dir) / "captures"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.scene, self.seed = scene, seed
        self.images: list[dict] = []
        self._jobs: queue.Queue = queue.Queue()
        self._renderer: SceneRenderer | None = None
        self._thread = threading.Thread(target=self._run, name="capture-render", daemon=True)
        self._thread.start()

    def add(self, constellation: int, uav: int, t_s: float, true_pos: np.ndarray, true_euler: np.ndarray,
            est_pos: np.ndarray, est_euler: np.ndarray, gimbal_pitch_deg: float,
            true_vel: np.ndarray | None = None) -> None:
        r_true, r_believed = camera_attitudes(true_euler, est_euler, gimbal_pitch_deg)
        pose = lambda p, r: {"position_ned_m": [round(float(v), 4) for v in p],
                             "R_world_from_camera": [[round(float(v), 7) for v in row] for row in r]}
        entry = {"file": f"c{constellation}_uav{uav}.png", "constellation": constellation, "uav": uav,
                 "t_s": round(t_s, 3), "gimbal_pitch_deg": round(gimbal_pitch_deg, 3),
                 "true": pose(true_pos, r_true), "autopilot": pose(est_pos, r_believed)}
        entry["believed"] = entry["autopilot"]
        vel = np.zeros(3) if true_vel is None else np.asarray(true_vel, float)
        self._jobs.put((entry, np.asarray(true_pos, float), r_true, vel))

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            entry, pos, rot, vel = job
            if self._renderer is None:
                self._renderer = SceneRenderer(self.scene, self.seed)
            image, blur = self._renderer.expose(pos, rot, vel, self.scene.capture.exposure_ms * 1e-3)
            entry["motion_blur_px"] = round(blur, 3)
            tmp = self.dir / (entry["file"] + ".tmp.png")
            cv2.imwrite(str(tmp), image)
            tmp.replace(self.dir / entry["file"])
            self.images.append(entry)

    def close(self) -> None:
        """Finish the images queued and write cameras.json."""
        import json
        self._jobs.put(None)
        self._thread.join()
        doc = {"intrinsics": intrinsics(self.scene.camera),
               "images": sorted(self.images, key=lambda e: (e["constellation"], e["uav"]))}
        tmp = self.dir / "cameras.json.tmp"
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(self.dir / "cameras.json")
