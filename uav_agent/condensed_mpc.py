"""The MPC's QP condensed onto its inputs and solved by the active-set solver DAQP.

The states of :mod:`formation_mpc`'s problem are eliminated through the dynamics,
x = Phi x_0 + Gamma u: what remains are the 2h inputs. Its soft speed and
acceleration bounds (one slack per octagon face and step, penalised by
w2 s^2 + w1 s) become DAQP's soft constraints with the same penalty, so the problem
and its answer are the sparse form's, to the solver's tolerance. The Hessian and
the constraint rows are fixed and factorised once; each step only the linear cost
and the bounds (both linear in x_0) change, and DAQP starts from the previous step's
working set (shifting that by a step measured slower: it resets the factorisation).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import daqp
import numpy as np

from protocol.errors import ConfigError

NX, NU = 6, 2
SOFT = 8                         # DAQP's sense flag of a soft constraint


@dataclass(frozen=True)
class CondensedSolve:
    inputs: np.ndarray           # (h, 2)
    states: np.ndarray           # (h, 6), relative to the initial position
    ok: bool
    status: str
    iterations: int
    solve_time_s: float


class CondensedQp:
    """Rows: the speed faces and the acceleration faces (soft), then the input faces (hard), 4 per step each."""

    def __init__(self, Ad: np.ndarray, Bd: np.ndarray, horizon: int, q_state: np.ndarray, P_u: np.ndarray,
                 faces_v: np.ndarray, faces_a: np.ndarray, faces_u: np.ndarray, limits: tuple[float, float],
                 slack_weights: tuple[float, float], time_limit_s: float) -> None:
        h = self.h = horizon
        self.Phi = np.vstack([np.linalg.matrix_power(Ad, k + 1) for k in range(h)])
        powers = [np.linalg.matrix_power(Ad, k) @ Bd for k in range(h)]
        self.Gamma = np.zeros((h * NX, h * NU))
        for k in range(h):
            for j in range(k + 1):
                self.Gamma[k * NX:(k + 1) * NX, j * NU:(j + 1) * NU] = powers[k - j]
        self.q_state, self.limits = q_state, limits
        H = 2 * (self.Gamma.T @ (q_state[:, None] * self.Gamma) + P_u)
        eye = np.eye(h)
        rows_v, rows_a = np.kron(eye, faces_v), np.kron(eye, faces_a)
        self.Cv, self.Ca = rows_v @ self.Phi, rows_a @ self.Phi
        A = np.vstack([rows_v @ self.Gamma, rows_a @ self.Gamma, np.kron(eye, faces_u)])
        sense = np.concatenate([np.full(8 * h, SOFT), np.zeros(4 * h)]).astype(np.int32)
        up, lo = self.bounds(np.zeros(NX))
        self._model = daqp.Model()
        flag, _ = self._model.setup(H, np.zeros(h * NU), A, up, lo, sense)
        if flag < 0:
            raise ConfigError(f"control: the MPC's condensed problem is not positive definite (DAQP set-up {flag})")
        quadratic, linear = slack_weights
        rho, w = np.full(len(up), 0.5 / quadratic), np.full(len(up), linear)    # DAQP: s^2 / (2 rho) + w s
        self._model.soft_weights(rho_l=rho, rho_u=rho, w_l=w, w_u=w)
        settings = self._model.settings
        settings["time_limit"] = time_limit_s
        self._model.settings = settings

    def bounds(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        (v, a), h = self.limits, self.h
        cv, ca = self.Cv @ x0, self.Ca @ x0
        return (np.concatenate([v - cv, a - ca, np.full(4 * h, v)]),
                np.concatenate([-v - cv, -a - ca, np.full(4 * h, -v)]))

    def cost(self, x0: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The condensed linear cost from the sparse form's ``q`` (states, inputs, then slacks)."""
        h = self.h
        q_x, q_u = q[:h * NX], q[h * NX:h * (NX + NU)]
        return self.Gamma.T @ (2 * self.q_state * (self.Phi @ x0) + q_x) + q_u

    def solve(self, x0: np.ndarray, q: np.ndarray) -> CondensedSolve:
        up, lo = self.bounds(x0)
        f = self.cost(x0, q)
        t0 = time.perf_counter()
        self._model.update(f=f, bupper=up, blower=lo)
        u, _, flag, info = self._model.solve()
        elapsed = time.perf_counter() - t0
        ok = flag >= 0 and bool(np.isfinite(u).all())
        u = u if ok else np.zeros(self.h * NU)
        states = (self.Phi @ x0 + self.Gamma @ u).reshape(self.h, NX)
        return CondensedSolve(u.reshape(self.h, NU), states, ok, f"daqp {flag}", int(info["iterations"]), elapsed)
