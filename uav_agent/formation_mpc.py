"""The linear MPC of paper IV-C on the identified model (Eqs. 9-10).

Decision variables are the predicted states x_1..x_h (6 each: north p, v, a, east
p, v, a) and inputs u_0..u_{h-1} (reference velocity north, east). The problem is
built once; each step only the linear cost and the initial-state bounds change.
Two solvers (``solver`` in the settings): ``daqp``, the default, on the problem
condensed onto its inputs (:mod:`condensed_mpc`), and ``osqp`` on this sparse form,
warm-started with the previous solution shifted by one step. docs/benchmarks.md
compares them on the same problems.

Positions are expressed relative to the current position before each solve: OSQP's
relative tolerance would otherwise grow with the absolute position.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from osqp import SolverStatus

from protocol.config import MPC_SOLVERS, ControlSettings
from protocol.errors import ConfigError
from protocol.model import UavModel

from .condensed_mpc import CondensedQp

NX, NU = 6, 2
POS, VEL, ACC = (0, 3), (1, 4), (2, 5)
OCTAGON = np.array([[1.0, 0.0], [0.0, 1.0], [math.sqrt(0.5), math.sqrt(0.5)], [math.sqrt(0.5), -math.sqrt(0.5)]])
OCTAGON_SCALE = math.cos(math.pi / 8)   # faces of the octagon inscribed in the circle
SOLVED = (SolverStatus.OSQP_SOLVED, SolverStatus.OSQP_SOLVED_INACCURATE)
CUT_SHORT = (SolverStatus.OSQP_MAX_ITER_REACHED, SolverStatus.OSQP_TIME_LIMIT_REACHED)   # usable if close enough


@dataclass(frozen=True)
class MpcSettings:
    horizon: int = ControlSettings.horizon          # the tunables' defaults are the settings file's
    period_s: float = ControlSettings.period_s
    speed_max_m_s: float = ControlSettings.speed_max_m_s
    accel_max_m_s2: float = ControlSettings.accel_max_m_s2
    weight_position: float = ControlSettings.weight_position
    weight_terminal: float = 50.0
    weight_velocity: float = 1.0
    weight_input: float = ControlSettings.weight_input
    weight_input_rate: float = ControlSettings.weight_input_rate
    weight_slack: float = 1000.0          # soft speed and acceleration bounds
    weight_slack_linear: float = 1000.0
    eps_abs: float = 1e-4
    max_iter: int = 4000
    time_limit_s: float = 0.03           # stay well inside the 50 ms control period
    accept_residual: float = 1e-2        # an iterate cut by max_iter is used if this close
    solver: str = ControlSettings.solver

    @classmethod
    def of(cls, control: ControlSettings) -> "MpcSettings":
        """The MPC of the process settings' control section (its tunables live there)."""
        return cls(horizon=control.horizon, period_s=control.period_s, speed_max_m_s=control.speed_max_m_s,
                   accel_max_m_s2=control.accel_max_m_s2, weight_position=control.weight_position,
                   weight_input=control.weight_input, weight_input_rate=control.weight_input_rate,
                   solver=control.solver)


@dataclass(frozen=True)
class MpcResult:
    """One solve: the first input and the whole predicted trajectory (absolute)."""
    input_m_s: np.ndarray            # (2,) reference velocity north, east
    states: np.ndarray               # (h, 6) predicted x_1..x_h: p, v, a per axis (north, east)
    inputs: np.ndarray               # (h, 2)
    success: bool
    status: str
    iterations: int
    solve_time_s: float


class FormationMpc:
    """The MPC of one UAV; leader and follower differ only in their reference."""

    def __init__(self, model: UavModel, settings: MpcSettings = MpcSettings()) -> None:
        if settings.solver not in MPC_SOLVERS:
            raise ConfigError(f"control.solver: {settings.solver!r} is not one of {', '.join(MPC_SOLVERS)}")
        self.model, self.s = model, settings
        self.Ad, self.Bd = model.discrete(settings.period_s)
        self._build()
        self.condensed = self._condensed() if settings.solver == "daqp" else None
        self._solver = self._osqp() if self.condensed is None else None
        self._prev: np.ndarray | None = None
        self._prev_y: np.ndarray | None = None
        self._u_prev = np.zeros(NU)

    # ------------------------------------------------------------ set-up
    def _build(self) -> None:
        """Variables: states (h x 6), inputs (h x 2), then one slack per octagon face and
        step for the speed and for the acceleration bounds: the state bounds are soft
        (an exact penalty), so the problem stays feasible from any initial state."""
        s, h = self.s, self.s.horizon
        n_x, n_u, n_s = h * NX, h * NU, 8 * h
        nz = n_x + n_u + n_s
        self._nz = nz
        wp = np.zeros(NX)
        wp[list(POS)] = s.weight_position
        wv = np.zeros(NX)
        wv[list(VEL)] = s.weight_velocity
        q_state = np.tile(wp + wv, h)
        q_state[(h - 1) * NX + np.array(POS)] = s.weight_terminal
        self._q_state = q_state
        d = sp.diags([np.ones(n_u), -np.ones(n_u - NU)], [0, -NU], shape=(n_u, n_u))
        P_u = s.weight_input * sp.eye(n_u) + s.weight_input_rate * (d.T @ d)
        self._P_u = P_u.toarray()
        P_s = s.weight_slack * sp.eye(n_s)
        self._P = 2 * sp.triu(sp.block_diag([sp.diags(q_state), P_u, P_s]), format="csc")
        self._q_slack = np.full(n_s, s.weight_slack_linear)
        # dynamics: -x_{k+1} + A x_k + B u_k = 0 (x_0 enters the bounds)
        Ax = sp.kron(sp.eye(h), -sp.eye(NX)) + sp.kron(sp.eye(h, k=-1), self.Ad)
        A_eq = sp.hstack([Ax, sp.kron(sp.eye(h), self.Bd), sp.csr_matrix((n_x, n_s))])
        octo = sp.csr_matrix(OCTAGON)
        sel_v = sp.csr_matrix(([1.0, 1.0], ([0, 1], [VEL[0], VEL[1]])), shape=(2, NX))
        sel_a = sp.csr_matrix(([1.0, 1.0], ([0, 1], [ACC[0], ACC[1]])), shape=(2, NX))
        blocks = []
        for sel, first in ((sel_v, True), (sel_a, False)):
            rows_x = sp.kron(sp.eye(h), octo @ sel)
            mine, zero = sp.eye(4 * h), sp.csr_matrix((4 * h, 4 * h))
            cols = [mine, zero] if first else [zero, mine]
            blocks.append(sp.hstack([rows_x, sp.csr_matrix((4 * h, n_u)), -cols[0], -cols[1]]))
            blocks.append(sp.hstack([rows_x, sp.csr_matrix((4 * h, n_u)), cols[0], cols[1]]))
        A_in = sp.hstack([sp.csr_matrix((4 * h, n_x)), sp.kron(sp.eye(h), octo), sp.csr_matrix((4 * h, n_s))])
        A_slack = sp.hstack([sp.csr_matrix((n_s, n_x + n_u)), sp.eye(n_s)])
        self._A = sp.vstack([A_eq, *blocks, A_in, A_slack], format="csc")
        self._dual_blocks = (NX, 4, 4, 4, 4, 4, 4, 4)
        vlim = s.speed_max_m_s * OCTAGON_SCALE
        alim = s.accel_max_m_s2 * OCTAGON_SCALE
        inf = np.inf
        self._l = np.concatenate([np.zeros(n_x), np.full(4 * h, -inf), np.full(4 * h, -vlim),
                                  np.full(4 * h, -inf), np.full(4 * h, -alim), np.full(4 * h, -vlim),
                                  np.zeros(8 * h)])
        self._u = np.concatenate([np.zeros(n_x), np.full(4 * h, vlim), np.full(4 * h, inf),
                                  np.full(4 * h, alim), np.full(4 * h, inf), np.full(4 * h, vlim),
                                  np.full(8 * h, inf)])

    def _osqp(self) -> osqp.OSQP:
        s = self.s
        solver = osqp.OSQP()
        solver.setup(self._P, np.zeros(self._nz), self._A, self._l, self._u, verbose=False,
                     eps_abs=s.eps_abs, eps_rel=0.0, check_dualgap=False, warm_starting=True,
                     polishing=False, max_iter=s.max_iter, adaptive_rho=True, time_limit=s.time_limit_s)
        return solver

    def _condensed(self) -> CondensedQp:
        s = self.s
        faces = lambda axes: OCTAGON @ np.eye(NX)[list(axes)]
        return CondensedQp(self.Ad, self.Bd, s.horizon, self._q_state, self._P_u, faces(VEL), faces(ACC), OCTAGON,
                           (s.speed_max_m_s * OCTAGON_SCALE, s.accel_max_m_s2 * OCTAGON_SCALE),
                           (s.weight_slack, s.weight_slack_linear), s.time_limit_s,
                           (s.weight_input, s.weight_input_rate))

    # ------------------------------------------------------------ per step
    def solve(self, x0: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray) -> MpcResult:
        """Track ``ref_pos`` / ``ref_vel`` ((h, 2) each: north, east at steps 1..h)
        from the current state ``x0`` (6: p, v, a north; p, v, a east)."""
        origin = np.array([x0[POS[0]], x0[POS[1]]])
        rel0 = x0.copy()
        rel0[list(POS)] = 0.0
        self._last = (rel0, ref_pos - origin, ref_vel, self._u_prev.copy())
        if self.condensed is not None:
            return self._solve_condensed(x0, origin, *self._last)
        q, (l, u) = self.last_qp()
        self._solver.update(q=q, l=l, u=u)
        if self._prev is not None:
            self._solver.warm_start(x=self._prev, y=self._prev_y)
        t0 = time.perf_counter()
        res = self._solver.solve(raise_error=False)
        elapsed = time.perf_counter() - t0
        status = str(res.info.status)
        ok = res.x is not None and np.isfinite(res.x).all() and (
            res.info.status_val in SOLVED or (res.info.status_val in CUT_SHORT and res.info.prim_res < self.s.accept_residual))
        if not ok:
            return self._fallback(x0, origin, ref_vel, status, int(res.info.iter), elapsed)
        h, z = self.s.horizon, res.x
        self._prev = self._shift(z)
        self._prev_y = self._shift_duals(res.y)
        states = z[:h * NX].reshape(h, NX).copy()
        states[:, list(POS)] += origin
        inputs = z[h * NX:h * (NX + NU)].reshape(h, NU).copy()
        self._u_prev = inputs[0].copy()
        return MpcResult(inputs[0].copy(), states, inputs, True, status, int(res.info.iter), elapsed)

    def last_qp(self) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """The last solve's problem in the sparse form: its linear cost and bounds (with
        :meth:`qp`'s matrices, what either solver answered)."""
        s, h = self.s, self.s.horizon
        rel0, rp, ref_vel, u_prev = self._last
        target = np.zeros((h, NX))
        target[:, list(POS)] = rp
        target[:, list(VEL)] = ref_vel
        q_u = -2 * s.weight_input * ref_vel.ravel()
        q_u[:NU] += -2 * s.weight_input_rate * u_prev
        q = np.concatenate([-2 * self._q_state * target.ravel(), q_u, self._q_slack])
        b0 = -self.Ad @ rel0
        l, u = self._l.copy(), self._u.copy()
        l[:NX], u[:NX] = b0, b0
        return q, (l, u)

    def _solve_condensed(self, x0, origin, rel0, rp, ref_vel, u_prev) -> MpcResult:
        r = self.condensed.solve(rel0, rp, ref_vel, u_prev)
        if not r.ok:
            return self._fallback(x0, origin, ref_vel, r.status, r.iterations, r.solve_time_s)
        states = r.states.copy()
        states[:, list(POS)] += origin
        self._u_prev = r.inputs[0].copy()
        return MpcResult(r.inputs[0].copy(), states, r.inputs, True, r.status, r.iterations, r.solve_time_s)

    def _shift(self, z: np.ndarray) -> np.ndarray:
        h = self.s.horizon
        xs, us = z[:h * NX].reshape(h, NX), z[h * NX:h * (NX + NU)].reshape(h, NU)
        sl = z[h * (NX + NU):].reshape(2, h, 4)
        xs = np.vstack([xs[1:], xs[-1:]])
        us = np.vstack([us[1:], us[-1:]])
        sl = np.concatenate([sl[:, 1:], sl[:, -1:]], axis=1)
        return np.concatenate([xs.ravel(), us.ravel(), sl.ravel()])

    def _shift_duals(self, y: np.ndarray) -> np.ndarray:
        """Shift each block of constraint duals by one step (blocks of 6 or 4 rows per step)."""
        h, out, row = self.s.horizon, [], 0
        for width in self._dual_blocks:
            block = y[row:row + width * h].reshape(h, width)
            out.append(np.vstack([block[1:], block[-1:]]).ravel())
            row += width * h
        return np.concatenate(out)

    def _fallback(self, x0, origin, ref_vel, status, iters, elapsed) -> MpcResult:
        """Solver failure: the reference velocity, clipped to the limits, held."""
        u0 = ref_vel[0].copy()
        n = np.linalg.norm(u0)
        if n > self.s.speed_max_m_s * OCTAGON_SCALE:
            u0 *= self.s.speed_max_m_s * OCTAGON_SCALE / n
        self._prev = None
        self._u_prev = u0
        states = np.tile(x0, (self.s.horizon, 1))
        return MpcResult(u0, states, np.tile(u0, (self.s.horizon, 1)), False, status, iters, elapsed)

    def qp(self) -> tuple[sp.csc_matrix, sp.csc_matrix, np.ndarray, np.ndarray]:
        """The problem's constant matrices and bounds (for checks against other solvers)."""
        return self._P, self._A, self._l, self._u
