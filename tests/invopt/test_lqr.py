"""Forward oracles: CARE vs Kleinman vs python-control, closed forms, error paths."""

import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla

from invopt.errors import ConfigError, InfeasibleFitError, ShapeError
from invopt.lqr import (
    care,
    check_shape,
    controllability_rank,
    kleinman,
    lyap_batch,
    stabilising_gain,
)
from invopt.testing.synthetic import random_system


@pytest.mark.parametrize("n", [4, 12])
@pytest.mark.parametrize("tau", [None, 0.5])
def test_care_kleinman_and_python_control_agree(n, tau):
    s = random_system(n, seed=n)
    P1, K1 = care(s.A, s.B, s.H_X, s.H_F, tau)
    P2, _ = kleinman(s.A, s.B, s.H_X, s.H_F, tau)
    shift = 0.0 if tau is None else 1.0 / (2 * tau)
    K3, P3, _ = control.lqr(s.A - shift * np.eye(n), s.B, s.H_X, s.H_F)
    scale = np.abs(P1).max()
    assert np.abs(P1 - P2).max() <= 1e-9 * scale
    assert np.abs(P1 - np.asarray(P3)).max() <= 1e-8 * scale
    assert np.abs(K1 - np.asarray(K3)).max() <= 1e-8 * np.abs(K1).max()
    # the discounted Riccati residual is zero
    At = s.A - shift * np.eye(n)
    R = At.T @ P1 + P1 @ At - P1 @ s.B @ np.linalg.solve(s.H_F, s.B.T @ P1) + s.H_X
    assert np.abs(R).max() <= 1e-9 * scale


def test_scalar_closed_form():
    # x' = a x + b u, cost q x^2 + r u^2 discounted by tau:
    # P = r (a_t + sqrt(a_t^2 + b^2 q / r)) / b^2 with a_t = a - 1 / (2 tau)
    a, b, q, r, tau = 0.7, 2.0, 3.0, 0.5, 0.8
    at = a - 1 / (2 * tau)
    P_exact = r * (at + np.sqrt(at**2 + b**2 * q / r)) / b**2
    P, K = care([[a]], [[b]], [[q]], [[r]], tau)
    assert P[0, 0] == pytest.approx(P_exact, rel=1e-12)
    assert K[0, 0] == pytest.approx(b * P_exact / r, rel=1e-12)


def test_stabilising_gain_and_lyap_batch():
    s = random_system(8, seed=2)
    K = stabilising_gain(s.A, s.B)
    assert np.linalg.eigvals(s.A - s.B @ K).real.max() < 0
    Acl = s.A - s.B @ s.K
    C = np.stack([np.eye(8), s.H_X])
    X = lyap_batch(Acl, C)
    for Xk, Ck in zip(X, C, strict=True):
        ref = sla.solve_continuous_lyapunov(Acl.T, -Ck)
        assert np.abs(Xk - ref).max() <= 1e-10 * np.abs(ref).max()
    assert controllability_rank(s.A, s.B) == 8
    assert controllability_rank(s.A, np.zeros((8, 4))) == 0


def test_shape_errors_name_matrix_and_both_shapes():
    s = random_system(4, seed=0)
    with pytest.raises(ShapeError, match=r"expected \(4, 4\), found \(4, 5\) for H_X"):
        care(s.A, s.B, np.eye(4, 5), s.H_F)
    with pytest.raises(ShapeError, match=r"expected \(2, 2\), found \(3, 3\) for H_F"):
        care(s.A, s.B, s.H_X, np.eye(3))
    with pytest.raises(ShapeError, match=r"expected \(4, m\), found \(3, 2\) for B"):
        care(s.A, np.ones((3, 2)), s.H_X, s.H_F)
    with pytest.raises(ShapeError, match="square"):
        care(np.ones((4, 3)), s.B, s.H_X, s.H_F)
    with pytest.raises(ShapeError, match="non-finite"):
        check_shape("K", np.full((2, 2), np.nan), (2, 2))
    with pytest.raises(ConfigError, match="tau must be a positive"):
        care(s.A, s.B, s.H_X, s.H_F, tau=-1.0)


def test_infeasible_riccati_and_bad_initial_gain():
    A = np.diag([1.0, 2.0])  # unstable and uncontrollable by B = 0
    with pytest.raises(InfeasibleFitError, match="stabilising solution"):
        care(A, np.zeros((2, 1)), np.eye(2), np.eye(1))
    with pytest.raises(InfeasibleFitError, match="stabilising initial gain"):
        kleinman(A, np.eye(2), np.eye(2), np.eye(2), K0=np.zeros((2, 2)))
    # weights spanning 600 decades overflow: an error, not LAPACK's RuntimeWarning
    A2, B2 = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InfeasibleFitError, match="overflows"):
            care(A2, B2, np.diag([1e300, 1e300]), np.eye(1) * 1e-300)
