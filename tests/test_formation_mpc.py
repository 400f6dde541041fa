"""uav_agent/formation_mpc.py: the MPC against its limits and an exact QP solver."""
import numpy as np
import pytest
import scipy.sparse as sp

from protocol.model import load_model
from uav_agent import trajectory
from uav_agent.formation_mpc import OCTAGON, OCTAGON_SCALE, FormationMpc, MpcSettings

MODEL = load_model()
pytestmark = pytest.mark.unit


def rollout(mpc, x, target, steps, speed=4.5):
    h = mpc.s.horizon
    xs, us = [], []
    for _ in range(steps):
        rp, rv = trajectory.straight_line(x[[0, 3]], target, speed, mpc.s.period_s, h)
        r = mpc.solve(x, rp, rv)
        x = mpc.Ad @ x + mpc.Bd @ r.input_m_s
        xs.append(x.copy())
        us.append(r.input_m_s)
    return np.array(xs), np.array(us)


def test_reaches_the_target_without_steady_state_error_and_within_limits():
    mpc = FormationMpc(MODEL)
    x0 = np.zeros(6)
    x0[0], x0[3] = 1000.0, -2000.0                  # far from the origin: positions are made relative
    xs, us = rollout(mpc, x0, np.array([1040.0, -1970.0]), 500)
    # no steady-state error beyond the solver's tolerance
    assert np.linalg.norm(xs[-1, [0, 3]] - [1040.0, -1970.0]) < 5e-3
    assert np.abs(xs[-1, [1, 4]]).max() < 5e-3
    speed_lim = 5.0
    assert (np.abs(us @ OCTAGON.T) <= speed_lim * OCTAGON_SCALE + 1e-3).all()
    assert np.hypot(xs[:, 1], xs[:, 4]).max() <= speed_lim + 1e-2
    assert np.hypot(xs[:, 2], xs[:, 5]).max() <= 1.5 + 0.02     # soft bound, exact penalty


def test_follower_tracks_a_moving_reference():
    lead, fol = FormationMpc(MODEL), FormationMpc(MODEL)
    xl, xf = np.zeros(6), np.zeros(6)
    xf[3] = 4.0
    offset = np.array([0.0, 3.0])
    errors, speeds = [], []
    for k in range(900):
        rp, rv = trajectory.straight_line(xl[[0, 3]], np.array([100.0, 50.0]), 4.0, 0.05, lead.s.horizon)
        rl = lead.solve(xl, rp, rv)
        states = rl.states[:, [0, 3, 1, 4, 2, 5]]
        frp, frv = trajectory.shifted_prediction(k * 0.05, 0.05, states, k * 0.05, 0.05, fol.s.horizon, offset)
        rf = fol.solve(xf, frp, frv)
        xl = lead.Ad @ xl + lead.Bd @ rl.input_m_s
        xf = fol.Ad @ xf + fol.Bd @ rf.input_m_s
        errors.append(np.linalg.norm(xf[[0, 3]] - xl[[0, 3]] - offset))
        speeds.append(np.hypot(xl[1], xl[4]))
    errors, speeds = np.array(errors), np.array(speeds)
    assert speeds[200:400].min() > 3.5
    assert errors[200:400].max() < 0.05, "in formation while the leader moves"
    assert errors[-1] < 5e-3


def _exact_first_input(mpc):
    """The QP the MPC just solved, solved again by the active-set solver daqp."""
    daqp = pytest.importorskip("daqp")
    P, A, _, _ = mpc.qp()
    q, (lo, hi) = mpc.last_qp()
    H = (P + sp.triu(P, 1).T).toarray()
    lo, hi = np.maximum(lo, -1e9), np.minimum(hi, 1e9)
    sense = np.where(np.isclose(lo, hi), 5, 0).astype(np.int32)     # 5: an equality row
    x, _, exitflag, _ = daqp.solve(H, q, A.toarray(), hi, lo, sense)
    assert exitflag >= 1
    h = mpc.s.horizon
    return x[h * 6:h * 6 + 2]


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
@pytest.mark.heavy
def test_first_inputs_match_an_exact_solver_along_a_mission(solver):
    h = 20
    mpc = FormationMpc(MODEL, MpcSettings(horizon=h, solver=solver, time_limit_s=10.0))   # the solver, not the
    x, worst = np.zeros(6), 0.0                                                       # machine's load
    for target in (np.array([40.0, 30.0]), np.array([10.0, -5.0])):
        for k in range(250):
            rp, rv = trajectory.straight_line(x[[0, 3]], target, 4.5, 0.05, h)
            r = mpc.solve(x, rp, rv)
            if k % 5 == 0 or k < 20:                   # the exact solver is slow: the start, then every 5th
                worst = max(worst, float(np.abs(r.input_m_s - _exact_first_input(mpc)).max()))
            x = mpc.Ad @ x + mpc.Bd @ r.input_m_s
    assert worst < 1e-3




def test_both_solvers_predict_the_same_trajectory_and_an_unknown_one_is_refused():
    from protocol.errors import ConfigError
    fast, sparse = (FormationMpc(MODEL, MpcSettings(horizon=30, solver=n, time_limit_s=1.0)) for n in ("daqp", "osqp"))
    x = np.array([0.0, 2.0, 0.0, 0.0, -1.0, 0.0])
    rp, rv = trajectory.straight_line(x[[0, 3]], np.array([30.0, 20.0]), 4.5, 0.05, 30)
    a, b = fast.solve(x, rp, rv), sparse.solve(x, rp, rv)
    assert a.success and b.success and a.status.startswith("daqp")
    assert np.abs(a.states - b.states).max() < 1e-2 and np.abs(a.inputs - b.inputs).max() < 1e-2
    with pytest.raises(ConfigError, match="control.solver"):
        FormationMpc(MODEL, MpcSettings(solver="cvxpy"))
