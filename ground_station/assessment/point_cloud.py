"""Point clouds as PLY files (``model/scene.ply``, design.md) and their thinning.

A cloud is in the mission frame (north, east, down) in memory and east, north, up in
the file, so that any PLY viewer shows it upright. Written ``binary_little_endian``:
x, y, z as floats (a quarter of a millimetre at 2 km), then ``intensity`` (uchar, the image's grey) and ``constellation``
(int) per point.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.errors import RunError

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2", "ushort": "u2",
          "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4", "float": "f4",
          "float32": "f4", "double": "f8", "float64": "f8"}


@dataclass(frozen=True)
class Cloud:
    """Points in the mission frame with the grey they were seen with and the
    constellation whose images made them."""
    ned_m: np.ndarray                 # (N, 3)
    intensity: np.ndarray             # (N,) uint8
    constellation: np.ndarray         # (N,) int32

    @classmethod
    def empty(cls) -> "Cloud":
        return cls(np.zeros((0, 3)), np.zeros(0, np.uint8), np.zeros(0, np.int32))

    @classmethod
    def join(cls, clouds: list["Cloud"]) -> "Cloud":
        if not clouds:
            return cls.empty()
        return cls(np.concatenate([c.ned_m for c in clouds]), np.concatenate([c.intensity for c in clouds]),
                   np.concatenate([c.constellation for c in clouds]))

    def __len__(self) -> int:
        return len(self.ned_m)

    def take(self, keep: np.ndarray) -> "Cloud":
        return Cloud(self.ned_m[keep], self.intensity[keep], self.constellation[keep])


def voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One integer per point (N, D) naming its cell of side ``voxel_m`` (equal for equal cells)."""
    cells = np.floor(points / voxel_m).astype(np.int64)
    cells -= cells.min(axis=0)
    key = cells[:, 0]
    for d, span in enumerate(cells.max(axis=0)[1:] + 1, start=1):
        key = key * span + cells[:, d]
    return key


def voxel_thin(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """The index of one point per occupied voxel of side ``voxel_m`` (the first in each)."""
    if not len(points):
        return np.zeros(0, int)
    _, first = np.unique(voxel_keys(points, voxel_m), return_index=True)
    return np.sort(first)


def cell_index(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each key's index among the distinct keys, in their order, and how many each has
    (``np.unique``'s inverse and counts; by counting where the keys span little more than
    the points, which spares the sort)."""
    span = int(keys.max()) + 1
    if span > 4 * len(keys) + 1_000_000:
        _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
        return inverse.ravel(), counts
    counts = np.bincount(keys, minlength=span)
    rank = np.cumsum(counts > 0) - 1
    return rank[keys], counts[counts > 0]


def cell_means(coords: np.ndarray, cell_m: float, *values: np.ndarray) -> tuple[np.ndarray, ...]:
    """The mean of each of ``values`` (per point, any trailing shape) over the points of
    each occupied cell of side ``cell_m`` in ``coords`` (N, D), one row per cell."""
    if not len(coords):
        return tuple(v[:0] for v in values)
    inverse, counts = cell_index(voxel_keys(coords, cell_m))
    means = []
    for v in values:
        flat = v.reshape(len(v), -1)
        sums = np.column_stack([np.bincount(inverse, flat[:, j], len(counts)) for j in range(flat.shape[1])])
        means.append((sums / counts[:, None]).reshape((len(counts),) + v.shape[1:]))
    return tuple(means)


def write_ply(path: Path, cloud: Cloud) -> Path:
    path = Path(path)
    n = len(cloud)
    rows = np.empty(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "u1"),
                              ("constellation", "<i4")])
    rows["x"], rows["y"], rows["z"] = cloud.ned_m[:, 1], cloud.ned_m[:, 0], -cloud.ned_m[:, 2]
    rows["intensity"], rows["constellation"] = cloud.intensity, cloud.constellation
    header = ("ply\nformat binary_little_endian 1.0\ncomment multicover scene model: east, north, up in metres "
              f"from the plan's origin\nelement vertex {n}\nproperty float x\nproperty float y\n"
              "property float z\nproperty uchar intensity\nproperty int constellation\nend_header\n")
    tmp = path.with_suffix(".ply.tmp")
    with open(tmp, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(rows.tobytes())
    tmp.replace(path)
    return path


def read_ply_xyz(path: Path) -> np.ndarray:
    """The first element's x, y, z of a PLY file (ascii or binary_little_endian), as
    written: (N, 3) east, north, up."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RunError(f"{path}: {exc.strerror}") from None
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply") or end < 0:
        raise RunError(f"{path}: not a PLY file (no ply ... end_header)")
    lines = data[:end].decode("ascii", "replace").splitlines()
    fmt = next((ln.split()[1] for ln in lines if ln.startswith("format ")), "")
    element = next((ln.split() for ln in lines if ln.startswith("element ")), None)
    if element is None or element[1] != "vertex":
        raise RunError(f"{path}: the first element must be vertex")
    props = []
    for ln in lines[lines.index(" ".join(element)) + 1:]:
        if ln.startswith("element"):
            break
        if ln.startswith("property"):
            kind, name = ln.split()[1:3]
            if kind not in _TYPES:
                raise RunError(f"{path}: property {name} has type {kind}, which this reader does not take")
            props.append((name, _TYPES[kind]))
    names = [p[0] for p in props]
    if not {"x", "y", "z"} <= set(names):
        raise RunError(f"{path}: the vertex element needs x, y and z")
    count, body = int(element[2]), data[end + len(b"end_header\n"):]
    if fmt == "ascii":
        table = np.loadtxt(body.decode("ascii").splitlines()[:count], ndmin=2) if count else np.zeros((0, len(props)))
        return table[:, [names.index(k) for k in "xyz"]].astype(float)
    if fmt != "binary_little_endian":
        raise RunError(f"{path}: format {fmt!r} (ascii or binary_little_endian are read)")
    dtype = np.dtype([(n, "<" + t) for n, t in props])
    if len(body) < count * dtype.itemsize:
        raise RunError(f"{path}: {count} vertices announced, {len(body) // dtype.itemsize} present")
    rows = np.frombuffer(body, dtype, count)
    return np.column_stack([rows[k].astype(float) for k in "xyz"])
