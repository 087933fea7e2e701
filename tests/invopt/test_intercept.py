"""The policy intercept ``k_`` of constant-B fits (:math:`F = -K x + k`), against an
independent least-squares regression on logs whose states are offset from zero.

Through the public estimator API only (``InverseLQR(...).fit`` / ``fit_stats``, ``K_``,
``k_``, ``score``): the defining property of the intercept is that, given the fitted gain,
it is the least-squares constant of the forces, :math:`k = \\arg\\min_k \\sum_t
\\|F_t + K x_t - k\\|^2`, and on noise-free data of an affine LQR policy it is the
policy's own constant, which ``numpy.linalg.lstsq`` of the forces on :math:`[x, 1]`
recovers independently. The states' non-zero mean makes :math:`K \\bar x` large, so a
sign or a dropped term shows.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from invopt.errors import InfeasibleFitError
from invopt.inverse import InverseLQR
from invopt.log import Log, LogMeta
from invopt.lqr import care
from invopt.models import JointModel, LinearModel
from invopt.stats import AffineStats

TAU = 0.5


def _offset_joint_log(n_samples: int = 3000, seed: int = 0):
    """A joint-space log of the sample manipulator under a known discounted-LQR policy
    :math:`\\tau = k - K e`, :math:`e = (q - q_0, M(q_0) \\dot q)`, whose joint velocities
    carry a constant offset (the angles average exactly to the linearisation point
    :math:`q_0`, which the estimator takes as their mean). Returns the log, the states
    ``e`` (computed here with Pinocchio's CRBA), the torques, ``k`` and ``K``."""
    model = pin.buildSampleModelManipulator()
    rng = np.random.default_rng(seed)
    q0 = np.full(model.nq, 0.3)
    jm = JointModel.from_pinocchio(model, q0)
    lm = jm.linearise()
    n, m = lm.n, lm.m
    w = 10.0 ** rng.uniform(-1.0, 1.0, n + m)
    _, K = care(lm.A, lm.B, lm.T.T @ np.diag(w[:n]) @ lm.T, np.diag(w[n:]), TAU)
    q = 0.05 * rng.standard_normal((n_samples, m))
    q = q - q.mean(0) + q0
    dq = rng.uniform(0.5, 1.5, m) * rng.choice([-1.0, 1.0], m) + 0.3 * rng.standard_normal(
        (n_samples, m))
    M = pin.crba(model, model.createData(), q0)
    M = np.triu(M) + np.triu(M, 1).T
    e = np.hstack([q - q0, dq @ M.T])
    k = rng.normal(0.0, 2.0, m)
    torque = k - e @ K.T
    meta = LogMeta(robot="synthetic", joint_names=jm.joint_names, feet=(),
                   controller="synthetic-joint-lqr", seed=seed, source_format="synthetic")
    N = n_samples
    fields = {
        "t": np.arange(N) * 0.002, "base_pos": np.zeros((N, 3)),
        "base_quat": np.tile([1.0, 0.0, 0.0, 0.0], (N, 1)), "base_lin_vel": np.zeros((N, 3)),
        "base_ang_vel": np.zeros((N, 3)), "q": q, "dq": dq, "tau": torque,
        "foot_pos": np.zeros((N, 0, 3)), "contact": np.zeros((N, 0), bool),
        "grf": np.zeros((N, 0, 3)),
    }  # fmt: skip
    return Log.from_arrays(meta, fields), model, e, torque, k, K


def _lstsq_intercept(x: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gain and constant of :math:`F = -K x + k` by least squares on :math:`[x, 1]`."""
    beta = np.linalg.lstsq(np.hstack([x, np.ones((len(x), 1))]), F, rcond=None)[0]
    return -beta[:-1].T, beta[-1]


def test_joint_space_intercept_with_a_state_offset_equals_the_regression_intercept():
    log, model, e, F, k_true, K_true = _offset_joint_log()
    # not a degenerate log: the offset's share of the forces exceeds their constant
    assert np.linalg.norm(K_true @ e.mean(0)) > np.linalg.norm(k_true)
    est = InverseLQR(model="joint", pin_model=model, tau=TAU).fit(log)
    K_ls, k_ls = _lstsq_intercept(e, F)
    np.testing.assert_allclose(k_ls, k_true, rtol=1e-8, atol=1e-8)  # the oracle is exact
    np.testing.assert_allclose(K_ls, K_true, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(est.K_, K_true, rtol=1e-5, atol=1e-6 * np.abs(K_true).max())
    np.testing.assert_allclose(est.k_, k_ls, rtol=1e-5, atol=1e-5 * np.abs(k_ls).max())
    # the defining property, at the fitted gain: the least-squares constant of F + K_ x
    k_def = np.linalg.lstsq(np.ones((len(e), 1)), F + e @ est.K_.T, rcond=None)[0][0]
    np.testing.assert_allclose(est.k_, k_def, rtol=1e-10, atol=1e-10 * np.abs(k_def).max())
    assert est.score(log) == pytest.approx(1.0, abs=1e-8)


def test_subspace_fit_intercept_reproduces_the_forces_of_a_constant_offset_state():
    """A state held at a non-zero constant is not excited (the subspace fit): its share of
    the forces, :math:`K_{:,c}\\, x_c`, cannot be told from the constant, so the intercept
    absorbs it and the fitted affine policy still reproduces every force."""
    rng = np.random.default_rng(3)
    n, m, N = 6, 2, 4000
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.diag([1.0, 2.0, 0.5]), -0.1 * np.eye(3)]])
    B = np.vstack([np.zeros((3, m)), rng.standard_normal((3, m))])
    _, K = care(A, B, np.diag(10.0 ** rng.uniform(-1, 1, n)), np.diag([0.5, 2.0]), TAU)
    x = rng.standard_normal((N, n)) + rng.uniform(1.0, 2.0, n)  # offset states
    x[:, 2] = 0.7  # held still, away from zero
    k_true = rng.normal(0.0, 1.0, m)
    F = k_true - x @ K.T
    model = LinearModel(A, B, np.eye(n), tuple(f"x{i}" for i in range(n)), ("u0", "u1"))
    stats = AffineStats.from_arrays(x, F)
    with pytest.raises(InfeasibleFitError, match="does not excite the states x2: they are const"):
        InverseLQR(tau=TAU).fit_stats(stats, model)  # strict for linear models
    est = InverseLQR(tau=TAU, excitation="subspace").fit_stats(stats, model)
    assert est.unexcited_ == ["x2"]  # not excited although its sums' variance is 1.7e-16
    excited = [0, 1, 3, 4, 5]
    K_ls, k_ls = _lstsq_intercept(x[:, excited], F)  # regression on the excited states
    np.testing.assert_allclose(k_ls, k_true - 0.7 * K[:, 2], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(K_ls, K[:, excited], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(est.K_[:, excited], K_ls, rtol=1e-5, atol=1e-6)
    k_def = (F + x @ est.K_.T).mean(0)  # the defining property at the fitted gain
    np.testing.assert_allclose(est.k_, k_def, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(est.k_ - x @ est.K_.T, F, rtol=0, atol=1e-6 * np.abs(F).max())
    np.testing.assert_allclose(est.k_ - 0.7 * est.K_[:, 2], k_ls, rtol=1e-6, atol=1e-6)
