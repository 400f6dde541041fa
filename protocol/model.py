"""The identified linear model of the UAV (paper Eqs. 9-10): the model file's one
parser and writer, and the model's exact discretisation. The fit from a flight log
is :mod:`protocol.model_fit`.

Per horizontal axis the state is (position, velocity, acceleration) and the input
the reference velocity:  d/dt [p v a] = [[0 1 0] [0 0 1] [a1 a2 a3]] [p v a] + [0 0 b3] u.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from .document import Reader
from .errors import ConfigError

DEFAULT_MODEL = Path(__file__).with_name("models") / "quad_1p5kg.json"
MODEL_KIND = "third-order-velocity-tracking"
_read = Reader(ConfigError)


@dataclass(frozen=True)
class AxisModel:
    a1: float
    a2: float
    a3: float
    b3: float

    @property
    def A(self) -> np.ndarray:
        return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [self.a1, self.a2, self.a3]])

    @property
    def B(self) -> np.ndarray:
        return np.array([[0.0], [0.0], [self.b3]])

    @property
    def dc_gain(self) -> float:
        """Steady velocity per unit input (-b3 / a2 when a1 = 0)."""
        return -self.b3 / self.a2 if self.a2 else float("nan")


@dataclass(frozen=True)
class UavModel:
    """Eq. 10: the x (north) and y (east) axis models side by side."""
    north: AxisModel
    east: AxisModel
    meta: dict

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        A = np.zeros((6, 6))
        B = np.zeros((6, 2))
        A[:3, :3], A[3:, 3:] = self.north.A, self.east.A
        B[:3, :1], B[3:, 1:] = self.north.B, self.east.B
        return A, B

    def discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation at period ``dt``."""
        A, B = self.continuous()
        m = np.zeros((8, 8))
        m[:6, :6], m[:6, 6:] = A * dt, B * dt
        e = expm(m)
        return e[:6, :6], e[:6, 6:]

    def to_json(self) -> str:
        axes = {name: vars(ax) for name, ax in (("north", self.north), ("east", self.east))}
        return json.dumps({"model": MODEL_KIND, "axes": axes, **self.meta}, indent=1)


def load_model(path: str | Path | None = None) -> UavModel:
    """The model file at ``path`` (default: the shipped one); ConfigError names the problem."""
    path = Path(path) if path else DEFAULT_MODEL
    text = _read.read_text(path)
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"model file {path}: not valid JSON ({exc})") from None
    return _read.within(f"model file {path}", parse_model, doc)


def parse_model(doc: object) -> UavModel:
    """Validate a model document: both axes, finite coefficients, a stable model."""
    d = _read.obj(doc, "model")
    if d.get("model", MODEL_KIND) != MODEL_KIND:
        _read.fail("model", f"expected {MODEL_KIND!r}, got {d.get('model')!r}")
    axes = _read.mapping(d.get("axes"), "axes", {"north", "east"}, {"north", "east"})
    north, east = (_axis(axes[a], f"axes.{a}") for a in ("north", "east"))
    meta = {k: v for k, v in d.items() if k not in ("axes", "model")}
    return UavModel(north, east, meta)


def _axis(value: object, key: str) -> AxisModel:
    a = _read.mapping(value, key, {"a1", "a2", "a3", "b3"}, {"a1", "a2", "a3", "b3"})
    ax = AxisModel(*(_read.number(a[k], f"{key}.{k}") for k in ("a1", "a2", "a3", "b3")))
    if not np.all(np.linalg.eigvals(ax.A).real <= 1e-9) or ax.b3 == 0:
        _read.fail(key, f"not a stable velocity-tracking model (a1 {ax.a1:g}, a2 {ax.a2:g}, a3 {ax.a3:g}, "
                        f"b3 {ax.b3:g})")
    return ax
