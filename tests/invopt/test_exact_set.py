"""The exact set of a known gain in a block or full class (invopt.inverse.exact_set)
against independent oracles: scipy's CARE for every member, cvxpy's own statement of the
margin SDP, and the general path of the inverse LQR on the same gain."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

import invopt.inverse.pipeline as pipeline
from invopt.inverse import InverseLQR
from invopt.inverse import exact_set as ex
from invopt.inverse import sdp as _sdp
from invopt.models import LinearModel
from invopt.rewards import make_structure
from invopt.testing.synthetic import random_system


def _model(s, n, m):
    return LinearModel(s.A, s.B, np.eye(n), tuple(f"x{i}" for i in range(n)),
                       tuple(f"u{i}" for i in range(m)))


def _scipy_gain(A, B, H_X, H_F, kappa):
    P = solve_continuous_are(A - 0.5 * kappa * np.eye(len(A)), B, H_X, H_F)
    return np.linalg.solve(H_F, B.T @ P)


def _cvxpy_margin(s, N, norm, U, beta):
    import cvxpy as cp

    pX = len(s.state_terms)
    y, t = cp.Variable(N.shape[1]), cp.Variable()
    th = N @ y
    HX = cp.Variable((s.n, s.n), symmetric=True)
    HF = cp.Variable((s.m, s.m), symmetric=True)
    BX = s.state_basis.reshape(pX, -1).T
    BF = s.force_basis.reshape(len(s.force_terms), -1).T
    cons = [cp.reshape(BX @ th[:pX], (s.n, s.n), order="C") == HX,
            cp.reshape(BF @ th[pX:], (s.m, s.m), order="C") == HF,
            HX - beta * t * np.eye(s.n) >> 0, HF - t * np.eye(s.m) >> 0,
            norm @ th[pX:] == norm.sum(), cp.trace(HX) <= U]
    cp.Problem(cp.Maximize(t), cons).solve(solver="CLARABEL")
    return float(t.value)


@pytest.mark.parametrize("beta", [0.0, 1.0])
def test_margin_sdp_agrees_with_cvxpy_and_its_null_space_is_exact(beta):
    n, m = 6, 2
    s = random_system(n, m, tau=0.5, seed=3)
    model = _model(s, n, m)
    st = make_structure("full", model.state_names, model.force_names)
    L = _sdp.stationarity_matrix(model, st, s.K, 0.5)
    norm = np.array([np.trace(E) for E in st.force_basis])
    sdp = ex.MarginSDP(st, norm)
    N = sdp.null_space(L)
    assert N.shape[1] == st.n_params - L.shape[0]
    assert np.abs(N.T @ N - np.eye(N.shape[1])).max() < 1e-12
    assert np.abs(L @ N).max() < 1e-12 * np.abs(L).max()
    t, theta = sdp.solve(N, beta)
    assert t > 0  # the truth (diagonal, positive) is an interior member
    assert t == pytest.approx(_cvxpy_margin(st, N, norm, ex.U0 * n, beta), rel=1e-6)
    # the reward it returns has the gain itself (scipy's CARE)
    K = _scipy_gain(s.A, s.B, st.H_X(theta), st.H_F(theta), 2.0)
    assert np.abs(K - s.K).max() < 1e-8 * np.abs(s.K).max()
    assert norm @ theta[len(st.state_terms):] == pytest.approx(norm.sum())


def test_exact_set_reproduces_the_gain_at_every_member_and_holds_the_truth(monkeypatch):
    monkeypatch.setattr(pipeline, "EXACT_SET_PARAMS", 0)
    n, m = 12, 4
    s = random_system(n, m, tau=0.5, seed=1)
    est = InverseLQR(structure="full").fit_gain(s.K, s.A, s.B)
    assert "margin SDP (exact set)" in est.sdp_solves_
    assert est.explained_ and est.residual_ < 1e-9
    lo, hi = est.tau_interval_
    assert lo <= 0.5 <= hi and 0.01 <= lo and hi <= math.inf
    assert lo <= est.tau_ <= hi
    assert not est.tau_identified_ or hi / lo < 4
    truth = est.structure_.normalise(est.structure_.theta_from(s.H_X, s.H_F))
    iv = np.array(list(est.intervals_.values()))
    assert np.all((iv[:, 0] <= truth) & (truth <= iv[:, 1]))
    w = np.array(list(est.weights_.values()))
    assert np.all((iv[:, 0] <= w) & (w <= iv[:, 1]))
    K = _scipy_gain(s.A, s.B, est.H_X_, est.H_F_, 1.0 / est.tau_)
    assert np.abs(K - s.K).max() < 1e-8 * np.abs(s.K).max()
    assert np.linalg.eigvalsh(est.H_X_).min() >= -1e-10
    assert np.linalg.eigvalsh(est.H_F_).min() > 0


def test_exact_set_holds_the_general_paths_discount_set(monkeypatch):
    """Two implementations: the local fits' profile (the general path) and the margin
    SDP's members. Every member is an exact solution, so the exact set may only be wider
    (the fits stall near its ends), and both hold the truth."""
    n, m = 8, 2
    s = random_system(n, m, tau=0.5, seed=2)
    monkeypatch.setattr(pipeline, "EXACT_SET_PARAMS", 10**9)
    general = InverseLQR(structure="full").fit_gain(s.K, s.A, s.B)
    assert "margin SDP (exact set)" not in general.sdp_solves_
    monkeypatch.setattr(pipeline, "EXACT_SET_PARAMS", 0)
    exact = InverseLQR(structure="full").fit_gain(s.K, s.A, s.B)
    g_lo, g_hi = general.tau_interval_
    e_lo, e_hi = exact.tau_interval_
    assert e_lo <= g_lo * 1.05 and e_hi >= g_hi / 1.05
    assert e_lo <= 0.5 <= e_hi and g_lo <= 0.5 <= g_hi
    assert exact.explained_ and general.explained_


def test_a_gain_no_reward_of_the_class_reaches_falls_back_to_the_general_path(monkeypatch):
    """A lightly damped pole placement of a double integrator (no Q >= 0 gives it): no
    discount has a member, so the general path decides, and it says not explained."""
    monkeypatch.setattr(pipeline, "EXACT_SET_PARAMS", 0)
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[100.0, 0.2]])  # s^2 + 0.2 s + 100: damping ratio 0.01
    est = InverseLQR(structure="full", tau=float("inf")).fit_gain(K, A, B)
    assert "margin SDP (exact set)" not in est.sdp_solves_
    assert not est.explained_


def test_members_of_an_unstable_shifted_loop_have_no_solution():
    n, m = 6, 2
    s = random_system(n, m, tau=0.5, seed=3)
    A = s.A + (abs(np.linalg.eigvals(s.A).real).max() + 1.0) * np.eye(n)  # unstable
    model = LinearModel(A, s.B, np.eye(n), tuple(f"x{i}" for i in range(n)),
                        tuple(f"u{i}" for i in range(m)))
    st = make_structure("full", model.state_names, model.force_names)
    problem = pipeline.Problem(model, st, None, np.zeros((m, n)), np.zeros(0))
    (member,) = ex.exact_members(problem, np.array([0.0]), ex.MarginSDP(st, np.ones(m)))
    assert member.theta is None and member.margin == -math.inf


def test_a_member_whose_reward_does_not_give_the_gain_is_not_a_member(monkeypatch):
    """The CARE check: rewards off the stationarity null space by 1e-4 (as an SDP solved
    badly would return) reproduce the gain only to ~1e-4, far outside a known gain's set;
    with every member so spoiled no discount has one and the general path decides."""
    n, m = 6, 2
    s = random_system(n, m, tau=0.5, seed=3)
    solve = ex.MarginSDP.solve
    rng = np.random.default_rng(0)

    def spoiled(self, N, beta):
        t, theta = solve(self, N, beta)
        if theta is not None:
            theta = theta * (1.0 + 1e-4 * rng.standard_normal(theta.shape))
        return t, theta

    monkeypatch.setattr(ex.MarginSDP, "solve", spoiled)
    est = InverseLQR(structure="full", tau=0.5).fit_gain(s.K, s.A, s.B)
    assert "margin SDP (exact set)" not in est.sdp_solves_
    assert est.explained_  # the general path's local fit reaches the exact gain
