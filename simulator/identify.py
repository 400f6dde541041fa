"""System identification as in the paper (V-B, Fig. 9): drive the nonlinear
quadrotor with steps and chirps of reference velocity and write the flight log; the
fit of a1, a2, a3, b3 of Eq. 9 and the Fig. 9 plot are the model's own
(:mod:`protocol.model_fit`), so that a real vehicle's log fits the same way.

The steps ramp at the MPC's acceleration bound (1.5 m/s^2): the MPC never asks for
sharper changes, and a model fitted to tilt-saturated full steps is twice as slow as
the vehicle where it flies. The vehicle's velocity loop holds a steady velocity
exactly, so the fit keeps a unit steady-state gain (b3 = -a2, a1 = 0).

Run: ``mc-sim identify [--out MODEL.json] [--log FLIGHT.csv] [--plot FIG9.png]``
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from protocol.model import DEFAULT_MODEL
from protocol.model_fit import FlightLog, fit_model, plot_fit, write_flight_log

from .quadrotor import GRAVITY_M_S2, QuadParams, QuadState, Quadrotors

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
    s.motor[:] = np.sqrt(params.mass_kg * GRAVITY_M_S2 / 4 / params.thrust_coeff_n_s2)
    substeps = int(round(SAMPLE_S * PHYSICS_HZ))
    out = np.zeros((len(u_north), 4))
    armed = np.ones(1, bool)
    for k in range(len(u_north)):
        out[k] = (s.pos[0, 0], s.pos[0, 1], s.vel[0, 0], s.vel[0, 1])
        vz = np.clip(1.0 * (-ALTITUDE_M - s.pos[0, 2]), -3.0, 1.5)
        quads.step(1.0 / PHYSICS_HZ, np.array([[u_north[k], u_east[k], vz]]), np.zeros(1), armed, substeps)
    return out


def identification_flight(seed: int = 3) -> FlightLog:
    """Both axes excited at once (different seeds), flown at constant altitude."""
    u_n, u_e = excitation(seed), excitation(seed + 1)
    flight = fly(u_n, u_e)
    return FlightLog(SAMPLE_S, np.column_stack([u_n, u_e]), flight[:, :2], flight[:, 2:],
                     "mc-sim identify: ramped steps and chirp on the nonlinear quadrotor (simulator/quadrotor.py)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mc-sim identify", description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(DEFAULT_MODEL), help=f"model file to write (default {DEFAULT_MODEL})")
    p.add_argument("--log", help="also write the flight log (docs/identification.md) to this CSV")
    p.add_argument("--plot", help="draw the Fig. 9 comparison to this PNG")
    p.add_argument("--seed", type=int, default=3)
    args = p.parse_args(argv)
    log = identification_flight(args.seed)
    if args.log:
        write_flight_log(args.log, log)
    m = fit_model(log)
    Path(args.out).write_text(m.to_json())
    if args.plot:
        plot_fit(log, m, args.plot)
    print(f"north: a1={m.north.a1:.3f} a2={m.north.a2:.3f} a3={m.north.a3:.3f} b3={m.north.b3:.3f}  "
          f"east: a2={m.east.a2:.3f} a3={m.east.a3:.3f} b3={m.east.b3:.3f}")
    print(f"fit: {json.dumps(m.meta['fit'])} -> {args.out}")
    return 0
