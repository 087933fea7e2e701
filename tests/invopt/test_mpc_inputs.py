"""The data-only pieces of the inverse MPC: solve period, contacts, value function, errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from invopt.errors import (
    ConfigError,
    InfeasibleFitError,
    NotFittedError,
    ShapeError,
    UnknownNameError,
)
from invopt.inverse.mpc_inputs import (
    applied_forces,
    future_contacts,
    scheduled_contacts,
    solve_period,
)


def held_forces(rng, T=2000, period=13, phase=5):
    """Forces of a sampled controller: a new value every ``period`` ticks from ``phase``,
    each foot in swing (zero) for alternate blocks of 65 ticks."""
    n = (T - phase) // period + 2
    values = rng.normal(0.0, 30.0, (n, 4, 3)) + np.array([0.0, 0.0, 80.0])
    block = np.maximum((np.arange(T) - phase) // period + 1, 0)
    F = values[block]
    swing = ((np.arange(T)[:, None] // 65 + np.array([0, 1, 1, 0])) % 2).astype(bool)
    F[swing] = 0.0
    return F


def test_solve_period_of_held_forces_exact_and_noisy():
    rng = np.random.default_rng(0)
    F = held_forces(rng)
    found = solve_period(F)
    assert (found["period"], found["phase"]) == (13, 5)
    assert found["sigma2"] < 1e-20 and found["held_share"] < 1e-20
    noisy = F * (1.0 + 0.02 * rng.standard_normal(F.shape))
    found = solve_period(noisy)
    assert (found["period"], found["phase"]) == (13, 5)
    # the off-grid change estimates the noise variance (2 % of ~80 N forces)
    on = F != 0
    truth = float(np.mean((0.02 * F[on]) ** 2))
    assert 0.8 * truth < found["sigma2"] < 1.25 * truth


def test_forces_that_change_every_tick_have_no_period():
    rng = np.random.default_rng(1)
    F = rng.normal(0.0, 10.0, (1000, 4, 3)) + 60.0
    found = solve_period(F)
    assert found["period"] == 1 and np.isnan(found["sigma2"])


def test_contacts_from_non_zero_forces_and_their_future():
    F = np.zeros((6, 4, 3))
    F[:, 0, 2] = 50.0
    F[3:, 1, 2] = 40.0
    c = scheduled_contacts(F)
    assert c[:, 0].all() and not c[:3, 1].any() and c[3:, 1].all() and not c[:, 2:].any()
    fut = future_contacts(c, np.array([0, 1]), horizon=3, dt_ticks=2)
    assert fut.shape == (2, 3, 4)
    np.testing.assert_array_equal(fut[0, :, 1], [False, False, True])  # ticks 0, 2, 4
    np.testing.assert_array_equal(fut[1, :, 1], [False, True, True])  # ticks 1, 3, 5


def test_a_log_without_applied_forces_is_refused():
    from invopt.log import Log
    from invopt.testing.trot import synthetic_trot

    log = synthetic_trot(n=40)
    frame = log.frame[[c for c in log.frame.columns if not c.startswith("contact_force")]]
    bare = Log(frame, dataclasses.replace(log.meta, commands_grf=False))
    with pytest.raises(InfeasibleFitError, match="no applied forces"):
        applied_forces(bare)


def test_estimator_errors():
    from invopt.inverse.mpc import InverseMPC
    from invopt.testing.trot import synthetic_trot

    est = InverseMPC()
    with pytest.raises(NotFittedError, match="not fitted"):
        est.predict("missing.parquet")
    with pytest.raises(UnknownNameError, match="unknown InverseMPC parameter 'horizon'; "
                                               "valid names: replay, horizons"):
        est.set_params(horizon=3)
    assert est.set_params(n_random=0).get_params()["n_random"] == 0
    with pytest.raises(ConfigError, match="replay="):
        InverseMPC().fit(synthetic_trot(n=40))  # no plans and no replay


def test_with_targets_checks_the_shape():
    from invopt.inverse.mpc_inputs import MPCInputs

    S, N = 3, 2
    inp = MPCInputs(np.arange(S), np.zeros((S, 13)), np.zeros((S, N, 12)),
                    np.ones((S, N, 4), bool), np.zeros((S, 4, 3)), np.zeros(S),
                    np.tile(np.eye(3), (S, 1, 1)), np.zeros((S, 4, 3)),
                    np.zeros((S, N, 4, 3)), 10.0, 0.4, 100.0, 0.02, N, 10, 10, 500.0, "test")
    assert len(inp.with_targets(np.ones((S, 4, 3)))) == S
    with pytest.raises(ShapeError, match=r"expected targets of shape \(3, 4, 3\)"):
        inp.with_targets(np.ones((S, 12)))


def test_riccati_value_approaches_the_discrete_are():
    """Oracles: the N-step recursion converges to scipy's DARE; one step is the closed
    form; the exact zero-order hold of a double integrator."""
    from scipy.linalg import solve_discrete_are

    from invopt.inverse.mpc_value import riccati_steps, zoh

    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    dt = 0.1
    Ad, Bd = zoh(A, B, dt)
    np.testing.assert_allclose(Ad, [[1.0, dt], [0.0, 1.0]], atol=1e-14)
    np.testing.assert_allclose(Bd, [[dt * dt / 2], [dt]], atol=1e-14)
    H, alpha = np.diag([2.0, 0.5]), 0.3
    P1, K1 = riccati_steps(Ad, Bd, H, alpha, 1)
    R = alpha + Bd.T @ H @ Bd
    np.testing.assert_allclose(K1, np.linalg.solve(R, Bd.T @ H @ Ad), rtol=1e-12)
    np.testing.assert_allclose(P1, Ad.T @ H @ Ad - Ad.T @ H @ Bd @ K1, rtol=1e-12)
    P, _ = riccati_steps(Ad, Bd, H, alpha, 400)
    # costs on x_1..x_N: the infinite-horizon value is the DARE's less the stage cost at x_0
    dare = solve_discrete_are(Ad, Bd, H, alpha * np.eye(1))
    np.testing.assert_allclose(P, dare - H, rtol=1e-9)
