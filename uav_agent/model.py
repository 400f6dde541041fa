"""The identified linear model of the UAV (paper Eqs. 9-10) and its exact
discretisation.

Per horizontal axis the state is (position, velocity, acceleration) and the input
the reference velocity:  d/dt [p v a] = [[0 1 0] [0 0 1] [a1 a2 a3]] [p v a] + [0 0 b3] u.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from protocol.errors import ConfigError

DEFAULT_MODEL = Path(__file__).with_name("models") / "quad_1p5kg.json"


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
        return json.dumps({"model": "third-order-velocity-tracking", "axes": axes, **self.meta}, indent=1)


def load_model(path: str | Path | None = None) -> UavModel:
    path = Path(path) if path else DEFAULT_MODEL
    try:
        doc = json.loads(path.read_text())
        axes = doc["axes"]
        north, east = (AxisModel(**{k: float(axes[a][k]) for k in ("a1", "a2", "a3", "b3")})
                       for a in ("north", "east"))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"model file {path}: {exc}") from None
    meta = {k: v for k, v in doc.items() if k not in ("axes", "model")}
    return UavModel(north, east, meta)
