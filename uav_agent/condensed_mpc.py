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
                 slack_weights: tuple[float, float], time_limit_s: float,
                 input_weights: tuple[float, float]) -> None:
        h = self.h = horizon
        self.Phi = np.vstack([np.linalg.matrix_power(Ad, k + 1) for k in range(h)])
        powers = [np.linalg.matrix_power(Ad, k) @ Bd for k in range(h)]
        self.Gamma = np.zeros((h * NX, h * NU))
        for k in range(h):
            for j in range(k + 1):
                self.Gamma[k * NX:(k + 1) * NX, j * NU:(j + 1) * NU] = powers[k - j]
        self._tracking = self._tracking_map(q_state, input_weights[0])
        self._rate_weight = 2 * input_weights[1]
        H = 2 * (self.Gamma.T @ (q_state[:, None] * self.Gamma) + P_u)
        eye = np.eye(h)
        rows_v, rows_a = np.kron(eye, faces_v), np.kron(eye, faces_a)
        v, a = limits
        self._faces = np.vstack([rows_v @ self.Phi, rows_a @ self.Phi])      # the soft rows' part in x_0
        self._upper = np.concatenate([np.full(4 * h, v), np.full(4 * h, a), np.full(4 * h, v)])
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
        moved = self._faces @ x0
        up, lo = self._upper.copy(), -self._upper
        up[:len(moved)] -= moved
        lo[:len(moved)] -= moved
        return up, lo

    def _tracking_map(self, q_state: np.ndarray, weight_input: float) -> np.ndarray:
        """The linear cost's map from (x_0, the reference positions and velocities): the
        states' weighted error Gamma^T 2 Q (Phi x_0 - x_ref) and the inputs' pull to the
        reference velocity -2 w_u v_ref, one matrix for the three."""
        h = self.h
        weighted = self.Gamma.T * (2 * q_state)
        by_step = weighted.reshape(h * NU, h, NX)
        rows = lambda axes: by_step[:, :, list(axes)].reshape(h * NU, 2 * h)
        return np.hstack([weighted @ self.Phi, -rows((0, 3)), -rows((1, 4)) - 2 * weight_input * np.eye(h * NU)])

    def cost(self, x0: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """The condensed linear cost: tracking ``ref_pos`` / ``ref_vel`` (h, 2) from ``x0``,
        the first input's change from ``u_prev`` penalised."""
        f = self._tracking @ np.concatenate([x0, ref_pos.ravel(), ref_vel.ravel()])
        f[:NU] -= self._rate_weight * u_prev
        return f

    def solve(self, x0: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray, u_prev: np.ndarray) -> CondensedSolve:
        up, lo = self.bounds(x0)
        f = self.cost(x0, ref_pos, ref_vel, u_prev)
        t0 = time.perf_counter()
        self._model.update(f=f, bupper=up, blower=lo)
        u, _, flag, info = self._model.solve()
        elapsed = time.perf_counter() - t0
        ok = flag >= 0 and bool(np.isfinite(u).all())
        u = u if ok else np.zeros(self.h * NU)
        states = (self.Phi @ x0 + self.Gamma @ u).reshape(self.h, NX)
        return CondensedSolve(u.reshape(self.h, NU), states, ok, f"daqp {flag}", int(info["iterations"]), elapsed)
