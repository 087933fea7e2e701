"""The Q-gradient controller: its QP against closed forms and cvxpy, and closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.qgradient import (
    QFunction,
    QGradientController,
    care_q_function,
    qgradient_forces,
)
from invopt.errors import NotFittedError, ShapeError

R_FEET = np.array([[0.2, -0.15, -0.3], [0.2, 0.15, -0.3], [-0.2, -0.15, -0.3],
                   [-0.2, 0.15, -0.3]])


def _qf(G=None, g=None, H3=None) -> QFunction:
    rng = np.random.default_rng(0)
    return QFunction(rng.normal(size=(6, 12)) if G is None else G,
                     np.array([0.0, 0.0, 0.0, 0.0, 0.0, 40.0]) if g is None else g,
                     np.diag([1.0, 2.0, 0.5]) if H3 is None else H3, 16.0, np.diag([0.1, 0.3,
                                                                                   0.3]))


def _bt_w(qf, e):
    w = qf.momentum_gradient(e)
    return np.array([np.cross(w[:3], r) + w[3:] for r in R_FEET])


def test_interior_solution_is_the_unconstrained_policy():
    qf = _qf(G=np.zeros((6, 12)))
    contact = np.array([True, False, False, True])
    F, status = qgradient_forces(qf, np.zeros(12), R_FEET, contact, mu=0.6, f_max=500.0)
    expected = _bt_w(qf, np.zeros(12)) @ np.linalg.inv(qf.H3).T
    assert status == 1
    np.testing.assert_allclose(F[contact], expected[contact], atol=1e-9)
    assert np.all(F[~contact] == 0)
    assert F[0, 2] == pytest.approx(40.0 / 0.5)  # f_z = g_z / h_z


def test_constrained_solution_matches_cvxpy():
    import cvxpy as cp
    qf = _qf()
    rng = np.random.default_rng(3)
    mu, f_max = 0.4, 60.0
    for _ in range(5):
        e = rng.normal(scale=2.0, size=12)
        contact = rng.random(4) < 0.7
        contact[0] = True
        F, status = qgradient_forces(qf, e, R_FEET, contact, mu, f_max)
        assert status == 1
        b = _bt_w(qf, e)
        for i in np.flatnonzero(contact):
            f = cp.Variable(3)
            cons = [cp.abs(f[0]) <= mu * f[2], cp.abs(f[1]) <= mu * f[2], f[2] >= 0,
                    f[2] <= f_max]
            cp.Problem(cp.Minimize(cp.quad_form(f, qf.H3) - 2 * b[i] @ f), cons).solve(
                solver="CLARABEL")
            np.testing.assert_allclose(F[i], f.value, atol=1e-5 * max(1.0, f_max))
        fz = F[contact, 2]
        assert np.all(fz >= -1e-9) and np.all(fz <= f_max + 1e-9)
        assert np.all(np.abs(F[contact, :2]) <= mu * fz[:, None] + 1e-7)


def test_no_stance_foot():
    F, status = qgradient_forces(_qf(), np.zeros(12), R_FEET, np.zeros(4, bool), 0.4, 100.0)
    assert status == 0 and np.all(F == 0)


def test_q_function_errors():
    with pytest.raises(ShapeError, match=r"expected \(6, 12\), found \(6, 11\) for G"):
        _qf(G=np.zeros((6, 11)))
    with pytest.raises(ShapeError, match="non-finite"):
        _qf(g=np.array([0, 0, 0, 0, 0, np.nan]))
    with pytest.raises(ShapeError, match="positive definite"):
        _qf(H3=np.diag([1.0, 0.0, 1.0]))
    from invopt.inverse.estimator import InverseLQR

    with pytest.raises(NotFittedError, match="model='srb'"):
        QFunction.from_estimator(InverseLQR())


def test_controller_type_error(go2):
    with pytest.raises(ShapeError, match="expected a QFunction"):
        QGradientController(go2, None, q_function=None)


def test_lqr_q_function_trots_like_the_mpc(go2):
    """Closed loop: the Q-gradient controller of the CARE's Q function (MIT weights) trots
    4 s at 1 m/s without falling, velocity error at most 1.5x the MPC's, same scenario."""
    from controllers.experiments.evaluation import trial_metrics
    from controllers.experiments.registry import get_entry
    from controllers.sim import SimConfig, Simulator

    entry = get_entry("mpc")
    config = entry.apply_command(entry.default_config(go2), vx=1.0)
    sim = SimConfig(duration=4.0, initial="stand")
    ctrl = QGradientController(go2, config, care_q_function(go2, config.mpc))
    q = Simulator(go2, sim).run(ctrl)
    m = Simulator(go2, sim).run(entry.make(go2, config))
    assert not q.fell and not m.fell
    eq = trial_metrics(q.log, go2, config, None, 1.0)[0]
    em = trial_metrics(m.log, go2, config, None, 1.0)[0]
    assert eq <= 1.5 * em, (eq, em)
    assert q.log.meta.controller == "qgradient"
    assert np.all(q.log.frame["ctrl.qg.status"].to_numpy() >= 0)
    assert q.log.frame["ctrl.mpc.ref.0.vx"].iloc[-1] == pytest.approx(1.0, abs=1e-3)
