"""Where a UAV's horizontal position measurement comes from, step by step: its own
navigation solution (GNSS), or, for a follower on relative localization, the
leader's estimate plus the filtered relative position while fixes come in."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from protocol.messages import Localization

RELATIVE_POSITION_NOISE_M = 0.05
HOLDING_GNSS_NOISE_M = 5.0     # holding for a capture or paused, a UAV on GNSS leans on its velocity: chasing
                               # the position's drifting bias would move it (by up to 0.1 m/s)


class RelativeSource(Protocol):
    """What the follower's relative localization offers (uav_agent.relative_localization)."""
    def update(self, t_s: float, own_velocity: np.ndarray) -> str: ...
    def position(self, t_s: float) -> np.ndarray | None: ...


@dataclass(frozen=True)
class Measurement:
    position_ne_m: np.ndarray
    noise_m: float | None            # None: the estimator's default for GNSS
    localization: Localization
    capture_ready: bool = True       # the geometry a capture needs: a fresh relative fix where there are fixes


class PositionSource:
    def __init__(self, relative: RelativeSource | None = None) -> None:
        self.relative = relative

    def measure(self, gnss_ne_m: np.ndarray, velocity_ne_m_s: np.ndarray, t_s: float,
                holding: bool) -> Measurement:
        gnss_noise = HOLDING_GNSS_NOISE_M if holding else None
        if self.relative is None:
            return Measurement(gnss_ne_m, gnss_noise, Localization.GNSS)
        state = Localization(self.relative.update(t_s, velocity_ne_m_s))
        fused = self.relative.position(t_s)
        if state == Localization.GNSS or fused is None:
            return Measurement(gnss_ne_m, gnss_noise, Localization.GNSS, capture_ready=False)
        return Measurement(fused, RELATIVE_POSITION_NOISE_M, state, state == Localization.RELATIVE)
