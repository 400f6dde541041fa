"""System identification (paper V-B, Fig. 9): fit the model of Eq. 9 to a flight log
of reference velocities and the vehicle's response.

The flight log is a CSV file with one row per sample and the columns of
:data:`LOG_COLUMNS` (docs/identification.md): the velocity reference sent
(``u_north_m_s``, ``u_east_m_s``) and the measured position and velocity, in any
local NED frame. The simulator writes one (``mc-sim identify --log``); a real
vehicle's log in these columns fits the same way (``mc-gs identify LOG.csv``).
Samples need not be evenly spaced: they are resampled to the median spacing.

The vehicle's velocity loop holds a steady velocity exactly, so the fit keeps a
unit steady-state gain (b3 = -a2, a1 = 0) and finds (a2, a3) by least squares on
the velocity, with a small weight on the position.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ConfigError
from .model import AxisModel, UavModel

LOG_COLUMNS = ("t_s", "u_north_m_s", "u_east_m_s", "north_m", "east_m", "vn_m_s", "ve_m_s")
POSITION_WEIGHT = 0.05


@dataclass(frozen=True)
class FlightLog:
    """Evenly sampled reference velocities and the response, per horizontal axis."""
    sample_s: float
    u: np.ndarray            # (T, 2) reference velocity north, east
    position: np.ndarray     # (T, 2)
    velocity: np.ndarray     # (T, 2)
    source: str = ""


def write_flight_log(path: str | Path, log: FlightLog) -> None:
    t = np.arange(len(log.u)) * log.sample_s
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(LOG_COLUMNS)
        for k in range(len(t)):
            w.writerow([f"{t[k]:.4f}", *(f"{v:.6f}" for v in (*log.u[k], *log.position[k], *log.velocity[k]))])


def read_flight_log(path: str | Path) -> FlightLog:
    """Read and validate a flight log; ConfigError names the file and the problem."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError(f"flight log {path}: {exc}") from None
    if not rows:
        raise ConfigError(f"flight log {path}: no samples")
    missing = [c for c in LOG_COLUMNS if c not in rows[0]]
    if missing:
        raise ConfigError(f"flight log {path}: missing columns {', '.join(missing)} (needs {', '.join(LOG_COLUMNS)})")
    try:
        data = np.array([[float(r[c]) for c in LOG_COLUMNS] for r in rows])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"flight log {path}: {exc}") from None
    if not np.all(np.isfinite(data)):
        raise ConfigError(f"flight log {path}: non-finite values in row {int(np.argmax(~np.isfinite(data).all(1))) + 2}")
    t = data[:, 0]
    if len(t) < 100 or np.any(np.diff(t) <= 0):
        raise ConfigError(f"flight log {path}: needs at least 100 samples in increasing time")
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1], dt)
    res = lambda cols: np.column_stack([np.interp(grid, t, data[:, c]) for c in cols])
    return FlightLog(dt, res((1, 2)), res((3, 4)), res((5, 6)), str(path))


def simulate_linear(ax: AxisModel, u: np.ndarray, sample_s: float) -> np.ndarray:
    """(T, 2) position and velocity of the linear model under zero-order-hold input ``u``."""
    from scipy.signal import StateSpace, lsim
    sys = StateSpace(ax.A, ax.B, np.eye(3)[:2], np.zeros((2, 1)))
    _, y, _ = lsim(sys, u, np.arange(len(u)) * sample_s, interp=False)
    return y


def fit_axis(runs: list[tuple[np.ndarray, np.ndarray, np.ndarray]], sample_s: float) -> AxisModel:
    """Least-squares fit of (a2, a3) with a1 = 0 (no position feedback inside the
    vehicle) and b3 = -a2 (unit steady-state gain) to runs of (input, position, velocity)."""
    from scipy.optimize import least_squares

    def residual(theta):
        ax = AxisModel(0.0, theta[0], theta[1], -theta[0])
        parts = []
        for u, pos, vel in runs:
            y = simulate_linear(ax, u, sample_s)
            parts += [y[:, 1] - vel, POSITION_WEIGHT * (y[:, 0] - (pos - pos[0]))]
        return np.concatenate(parts)
    res = least_squares(residual, x0=[-2.0, -2.5], bounds=([-200, -50], [-0.01, 0]))
    return AxisModel(0.0, float(res.x[0]), float(res.x[1]), -float(res.x[0]))


def fit_quality(ax: AxisModel, u: np.ndarray, vel: np.ndarray, sample_s: float) -> dict:
    y = simulate_linear(ax, u, sample_s)
    rmse = float(np.sqrt(np.mean((y[:, 1] - vel) ** 2)))
    return {"nrmse_velocity": round(rmse / float(np.std(vel)), 4), "rmse_velocity_m_s": round(rmse, 4)}


def fit_model(log: FlightLog, symmetric: bool = True) -> UavModel:
    """The model of Eq. 10 from a flight log. ``symmetric``: one axis model for both
    axes, fitted to both axes' data (a symmetric airframe)."""
    runs = [(log.u[:, i], log.position[:, i], log.velocity[:, i]) for i in range(2)]
    if symmetric:
        north = east = fit_axis(runs, log.sample_s)
    else:
        north, east = fit_axis(runs[:1], log.sample_s), fit_axis(runs[1:], log.sample_s)
    fit = {name: fit_quality(ax, log.u[:, i], log.velocity[:, i], log.sample_s)
           for i, (name, ax) in enumerate((("north", north), ("east", east)))}
    return UavModel(north, east, {"sample_s": log.sample_s, "fit": fit, "source": log.source})


def plot_fit(log: FlightLog, model: UavModel, path: str | Path, window_s: tuple[float, float] = (0.0, 60.0)) -> None:
    """Paper Fig. 9: the linear model's response against the logged one (north axis)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = np.arange(len(log.u)) * log.sample_s
    u, vel = log.u[:, 0], log.velocity[:, 0]
    lin = simulate_linear(model.north, u, log.sample_s)
    sel = (t >= window_s[0]) & (t <= window_s[1])
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True, dpi=110)
    axes[0].step(t[sel], u[sel], where="post", color="0.6", lw=1, label="reference velocity u")
    axes[0].plot(t[sel], vel[sel], color="tab:blue", lw=1.6, label="logged (nonlinear) response")
    axes[0].plot(t[sel], lin[sel, 1], "--", color="tab:red", lw=1.4, label="identified linear model")
    axes[0].set_ylabel("velocity north [m/s]")
    axes[0].legend(loc="upper right", fontsize=8)
    nrmse = model.meta["fit"]["north"]["nrmse_velocity"]
    axes[0].set_title(f"Fig. 9: linear vs nonlinear response (north axis), velocity NRMSE {nrmse:.3f}")
    axes[1].plot(t[sel], np.gradient(vel, log.sample_s)[sel], color="tab:blue", lw=1.2, label="logged response")
    axes[1].plot(t[sel], np.gradient(lin[:, 1], log.sample_s)[sel], "--", color="tab:red", lw=1.2,
                 label="identified linear model")
    for level in (1.5, -1.5):
        axes[1].axhline(level, color="0.5", ls=":", lw=1)
    axes[1].set_ylabel("acceleration north [m/s²]")
    axes[1].set_xlabel("time [s]")
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
