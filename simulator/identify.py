"""System identification as in the paper (V-B, Fig. 9): drive the nonlinear
quadrotor with steps and chirps of reference velocity, fit a1, a2, a3, b3 of Eq. 9
per axis by least squares, write the model file the agents' MPC reads, and plot
the linear against the nonlinear response.

The steps ramp at the MPC's acceleration bound (1.5 m/s^2): the MPC never asks for
sharper changes, and a model fitted to tilt-saturated full steps is twice as slow as
the vehicle where it flies. The vehicle's velocity loop holds a steady velocity
exactly, so the fit keeps a unit steady-state gain (b3 = -a2, a1 = 0).

Run: ``mc-sim identify [--out MODEL.json] [--plot FIG9.png]``
"""
from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lsim, StateSpace

from uav_agent.model import DEFAULT_MODEL, AxisModel, UavModel

from .quadrotor import QuadParams, QuadState, Quadrotors

SAMPLE_S = 0.05
PHYSICS_HZ = 500.0
ALTITUDE_M = 50.0


STEP_RATE_M_S2 = 1.5


def excitation(seed: int = 3, duration_s: float = 160.0) -> np.ndarray:
    """Reference velocity for one axis: random steps (to 4.5 m/s, ramping at
    STEP_RATE_M_S2) and a chirp (its amplitude shrinking so that its acceleration
    stays within the same bound)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, SAMPLE_S)
    u = np.zeros_like(t)
    half = len(t) // 2
    k = 0
    while k < half:
        hold = int(rng.uniform(2.0, 8.0) / SAMPLE_S)
        u[k:k + hold] = rng.uniform(-4.5, 4.5) * (rng.random() > 0.15)
        k += hold
    tc = t[half:] - t[half]
    f = 0.02 + (0.6 - 0.02) * tc / tc[-1]
    prev = 0.0
    for k in range(half):
        u[k] = prev = prev + np.clip(u[k] - prev, -STEP_RATE_M_S2 * SAMPLE_S, STEP_RATE_M_S2 * SAMPLE_S)
    amplitude = np.minimum(2.0, STEP_RATE_M_S2 / (2 * np.pi * f))      # its acceleration within the bound too
    u[half:] = amplitude * np.sin(2 * np.pi * np.cumsum(f) * SAMPLE_S)
    return u


def fly(u_north: np.ndarray, u_east: np.ndarray, params: QuadParams = QuadParams()) -> np.ndarray:
    """Fly the nonlinear model at constant altitude; (T, 4): north, east, vn, ve."""
    quads = Quadrotors(params, QuadState.at_rest(np.zeros((1, 2))))
    s = quads.state
    s.pos[0, 2] = -ALTITUDE_M
    s.on_ground[0] = False
    s.motor[:] = np.sqrt(params.mass_kg * 9.81 / 4 / params.thrust_coeff_n_s2)
    substeps = int(round(SAMPLE_S * PHYSICS_HZ))
    out = np.zeros((len(u_north), 4))
    armed = np.ones(1, bool)
    for k in range(len(u_north)):
        out[k] = (s.pos[0, 0], s.pos[0, 1], s.vel[0, 0], s.vel[0, 1])
        vz = np.clip(1.0 * (-ALTITUDE_M - s.pos[0, 2]), -3.0, 1.5)
        quads.step(1.0 / PHYSICS_HZ, np.array([[u_north[k], u_east[k], vz]]), np.zeros(1), armed, substeps)
    return out


def simulate_linear(ax: AxisModel, u: np.ndarray) -> np.ndarray:
    """(T, 2) position and velocity of the linear model under ZOH input ``u``."""
    sys = StateSpace(ax.A, ax.B, np.eye(3)[:2], np.zeros((2, 1)))
    t = np.arange(len(u)) * SAMPLE_S
    _, y, _ = lsim(sys, u, t, interp=False)
    return y


def fit_axis(runs: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> AxisModel:
    """Least-squares fit of (a2, a3) with a1 = 0 (no position feedback inside the
    vehicle) and b3 = -a2 (unit steady-state gain) to runs of (input, position, velocity)."""
    def residual(theta):
        ax = AxisModel(0.0, theta[0], theta[1], -theta[0])
        parts = []
        for u, pos, vel in runs:
            y = simulate_linear(ax, u)
            parts += [y[:, 1] - vel, 0.05 * (y[:, 0] - (pos - pos[0]))]
        return np.concatenate(parts)
    res = least_squares(residual, x0=[-2.0, -2.5], bounds=([-200, -50], [-0.01, 0]))
    return AxisModel(0.0, float(res.x[0]), float(res.x[1]), -float(res.x[0]))


def fit_quality(ax: AxisModel, u: np.ndarray, vel: np.ndarray) -> dict:
    y = simulate_linear(ax, u)
    rmse = float(np.sqrt(np.mean((y[:, 1] - vel) ** 2)))
    return {"nrmse_velocity": round(rmse / float(np.std(vel)), 4), "rmse_velocity_m_s": round(rmse, 4)}


@dataclass
class Identification:
    model: UavModel
    u: np.ndarray
    flight: np.ndarray


def identify(seed: int = 3) -> Identification:
    u_n, u_e = excitation(seed), excitation(seed + 1)
    flight = fly(u_n, u_e)
    # the airframe is symmetric: one model for both axes, fitted to both axes' data
    axis = fit_axis([(u_n, flight[:, 0], flight[:, 2]), (u_e, flight[:, 1], flight[:, 3])])
    north = east = axis
    fit_n, fit_e = fit_quality(axis, u_n, flight[:, 2]), fit_quality(axis, u_e, flight[:, 3])
    meta = {"sample_s": SAMPLE_S, "fit": {"north": fit_n, "east": fit_e},
            "source": "mc-sim identify: ramped steps and chirp on the nonlinear quadrotor (simulator/quadrotor.py)"}
    return Identification(UavModel(north, east, meta), u_n, flight)


def plot(ident: Identification, path: str | Path, window_s: tuple[float, float] = (0.0, 60.0)) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = np.arange(len(ident.u)) * SAMPLE_S
    lin = simulate_linear(ident.model.north, ident.u)
    sel = (t >= window_s[0]) & (t <= window_s[1])
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True, dpi=110)
    axes[0].step(t[sel], ident.u[sel], where="post", color="0.6", lw=1, label="reference velocity u")
    axes[0].plot(t[sel], ident.flight[sel, 2], color="tab:blue", lw=1.6, label="nonlinear model")
    axes[0].plot(t[sel], lin[sel, 1], "--", color="tab:red", lw=1.4, label="identified linear model")
    axes[0].set_ylabel("velocity north [m/s]")
    axes[0].legend(loc="upper right", fontsize=8)
    fit = ident.model.meta["fit"]["north"]
    axes[0].set_title(f"Fig. 9: linear vs nonlinear response (north axis), velocity NRMSE {fit['nrmse_velocity']:.3f}")
    acc_nl = np.gradient(ident.flight[:, 2], SAMPLE_S)
    acc_lin = np.gradient(lin[:, 1], SAMPLE_S)
    axes[1].plot(t[sel], acc_nl[sel], color="tab:blue", lw=1.2, label="nonlinear model")
    axes[1].plot(t[sel], acc_lin[sel], "--", color="tab:red", lw=1.2, label="identified linear model")
    axes[1].axhline(1.5, color="0.5", ls=":", lw=1)
    axes[1].axhline(-1.5, color="0.5", ls=":", lw=1)
    axes[1].set_ylabel("acceleration north [m/s²]")
    axes[1].set_xlabel("time [s]")
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mc-sim identify", description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(DEFAULT_MODEL), help=f"model file to write (default {DEFAULT_MODEL})")
    p.add_argument("--plot", help="draw the Fig. 9 comparison to this PNG")
    p.add_argument("--seed", type=int, default=3)
    args = p.parse_args(argv)
    ident = identify(args.seed)
    Path(args.out).write_text(ident.model.to_json())
    if args.plot:
        plot(ident, args.plot)
    m = ident.model
    print(f"north: a1={m.north.a1:.3f} a2={m.north.a2:.3f} a3={m.north.a3:.3f} b3={m.north.b3:.3f}  "
          f"east: a2={m.east.a2:.3f} a3={m.east.a3:.3f} b3={m.east.b3:.3f}")
    print(f"fit: {json.dumps(m.meta['fit'])} -> {args.out}")
    return 0
