"""Inverse KKT on random condensed MPC QPs solved by an independent solver (Clarabel)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from invopt.errors import InfeasibleFitError, NotFittedError, ShapeError
from invopt.inverse.kkt import KKT_TERMS, InverseKKT, KKTStatistics, kkt_matrix

MIT_WEIGHTS = np.array([0.25, 0.25, 10, 2, 2, 50, 0, 0, 0.3, 0.2, 0.2, 0.1])
ALPHA = 4e-5


@dataclasses.dataclass
class Plan:
    A_qp: np.ndarray
    B_qp: np.ndarray
    x0: np.ndarray
    X_ref: np.ndarray
    columns: np.ndarray
    C: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    horizon: int


def random_plan(rng: np.random.Generator, N: int = 4, mu: float = 0.4, f_max: float = 150.0):
    """A random SRB-like condensed problem: 13 states, 4 feet, random stance pattern."""
    dt = 0.026
    A = np.eye(13)
    A[0:3, 6:9] = dt * np.eye(3)
    A[3:6, 9:12] = dt * np.eye(3)
    A[11, 12] = dt
    B = np.zeros((13, 12))
    for i in range(4):
        r = rng.normal(scale=0.2, size=3)
        B[6:9, 3 * i : 3 * i + 3] = dt * 5.0 * np.cross(np.eye(3), r).T
        B[9:12, 3 * i : 3 * i + 3] = dt / 15.0 * np.eye(3)
    A_qp = np.vstack([np.linalg.matrix_power(A, k + 1) for k in range(N)])
    B_qp = np.zeros((13 * N, 12 * N))
    for k in range(N):
        for j in range(k + 1):
            B_qp[13 * k : 13 * k + 13, 12 * j : 12 * j + 12] = np.linalg.matrix_power(A, k - j) @ B
    contacts = rng.random((N, 4)) < 0.6
    contacts[:, 0] = True
    cols = np.flatnonzero(np.repeat(contacts.reshape(-1), 3))
    n_f = cols.size // 3
    pyramid = np.array([[1.0, 0, -mu], [-1.0, 0, -mu], [0, 1.0, -mu], [0, -1.0, -mu]])
    x0 = np.append(rng.normal(scale=0.1, size=12), -9.81)
    x0[5] += 0.3
    X_ref = np.tile(np.r_[0, 0, 0, 0, 0, 0.3, 0, 0, 0, 0.5, 0, 0], (N, 1))
    X_ref += rng.normal(scale=0.05, size=X_ref.shape)
    return Plan(
        A_qp,
        B_qp,
        x0,
        X_ref,
        cols,
        np.kron(np.eye(n_f), pyramid),
        np.tile([-1e30, -1e30, 0.0], n_f),
        np.tile([1e30, 1e30, f_max], n_f),
        N,
    )


def solve(plan: Plan, w: np.ndarray, alpha: float) -> np.ndarray:
    """The QP solved by cvxpy + Clarabel at tight tolerance (the oracle)."""
    import cvxpy as cp

    N = plan.horizon
    u = cp.Variable(plan.columns.size)
    X = plan.A_qp @ plan.x0 + plan.B_qp[:, plan.columns] @ u
    ref = np.hstack([plan.X_ref, np.zeros((N, 1))]).reshape(-1)
    s = np.sqrt(np.tile(np.append(w, 0.0), N))
    z = u[2::3]
    prob = cp.Problem(
        cp.Minimize(cp.sum_squares(cp.multiply(s, X - ref)) + alpha * cp.sum_squares(u)),
        [plan.C @ u <= 0, z >= 0, z <= plan.ub[2::3]],
    )
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == "optimal"
    return u.value


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(7)
    plans = [random_plan(rng) for _ in range(40)]
    return plans, [solve(p, MIT_WEIGHTS, ALPHA) for p in plans]


def test_recovers_mit_weights_from_exact_plans(data):
    plans, forces = data
    est = InverseKKT(active_tol=1e-6).fit_plans(plans, forces)
    truth = np.append(MIT_WEIGHTS, ALPHA) / MIT_WEIGHTS.sum()
    got = np.array([est.weights_[k] for k in KKT_TERMS])
    nz = truth > 0
    np.testing.assert_allclose(got[nz], truth[nz], rtol=1e-4)
    assert np.all(got[~nz] < 1e-6)
    for k, t in zip(KKT_TERMS, truth, strict=True):
        lo, hi = est.intervals_[k]
        assert lo - 1e-9 <= t <= hi + 1e-9, k
        assert est.identified_[k], k
    assert est.explained_ and np.median(est.residual_) < 1e-6
    assert est.family_dimension_ == 0
    assert {type(v) for v in est.intervals_.values()} == {tuple}  # as InverseLQR's
    assert all(type(x) is float for v in est.intervals_.values() for x in v)


def test_statistics_add_up_across_files(data):
    plans, forces = data
    est = InverseKKT()
    s1, s2 = KKTStatistics(), KKTStatistics()
    for i, (p, u) in enumerate(zip(plans, forces, strict=True)):
        (s1 if i % 2 else s2).add(*kkt_matrix(p, u, est.active_tol))
    whole = InverseKKT().fit_plans(plans, forces)
    split = InverseKKT().fit_stats(s1 + s2)
    np.testing.assert_allclose(split.theta_, whole.theta_, rtol=1e-9, atol=1e-15)


def test_unexcited_state_is_not_identified(data):
    plans, _ = data
    # The yaw never deviates from its reference: its weight cannot be identified.
    flat = []
    for p in plans:
        q = dataclasses.replace(p, A_qp=p.A_qp.copy(), B_qp=p.B_qp.copy(), X_ref=p.X_ref.copy())
        q.A_qp.reshape(p.horizon, 13, 13)[:, 2, :] = 0.0
        q.B_qp.reshape(p.horizon, 13, -1)[:, 2, :] = 0.0
        q.X_ref[:, 2] = 0.0
        flat.append(q)
    forces = [solve(p, MIT_WEIGHTS, ALPHA) for p in flat[:20]]
    est = InverseKKT().fit_plans(flat[:20], forces)
    assert not est.identified_["yaw"]
    assert est.unexcited_ == ["yaw"]
    assert est.intervals_["yaw"] == (0.0, np.inf)
    assert est.family_dimension_ == 1
    # The others are still identified, normalised over the excited weights.
    truth = np.delete(np.append(MIT_WEIGHTS, ALPHA), 2)
    truth = truth / truth[:11].sum()
    got = np.delete(est.theta_, 2)
    np.testing.assert_allclose(got[truth > 0], truth[truth > 0], rtol=1e-4)
    assert est.identified_["z"] and est.identified_["force"]


def test_plans_of_another_controller_are_not_explained(data):
    plans, _ = data
    rng = np.random.default_rng(3)
    # Forces from a PD law on the first step, not the solution of any QP of this form.
    forces = [np.abs(rng.normal(20.0, 5.0, size=p.columns.size)) for p in plans]
    est = InverseKKT().fit_plans(plans, forces)
    assert not est.explained_
    assert np.median(est.residual_) > 0.05


def test_errors():
    with pytest.raises(NotFittedError, match="not fitted"):
        InverseKKT().state_weights()
    with pytest.raises(InfeasibleFitError, match="no MPC solves"):
        InverseKKT().fit_plans([], [])
    rng = np.random.default_rng(0)
    p = random_plan(rng)
    with pytest.raises(
        ShapeError, match=r"expected \(\d+,\) for the plan's forces U, found \(3,\)"
    ):
        InverseKKT().fit_plans([p], [np.zeros(3)])
    with pytest.raises(ShapeError, match="one force vector per plan"):
        InverseKKT().fit_plans([p], [])


def test_fit_stats_resets_what_an_earlier_fit_left(data):
    """Like fit: a refit from statistics keeps nothing of the previous fit (per-solve
    residuals, the method), and residual_ is one float (the median) after fit_plans."""
    plans, forces = data
    est = InverseKKT().fit_plans(plans, forces)
    assert isinstance(est.residual_, float)
    assert est.residual_ == float(np.median(est.residuals_))
    stats = KKTStatistics()
    for p, u in zip(plans, forces, strict=True):
        stats.add(*kkt_matrix(p, u, est.active_tol))
    est.fit_stats(stats)
    assert not hasattr(est, "method_") and est.residuals_ is None and est.residual_ is None
    np.testing.assert_allclose(est.theta_, InverseKKT().fit_stats(stats).theta_)


def test_resolve_by_daqp_agrees_with_clarabel_and_the_cvxpy_oracle(data):
    """The re-solve behind r2_ and predict (DAQP) against the interior-point fallback
    (Clarabel) and the independent cvxpy formulation: the same forces to 1e-6 of their
    scale on plans with active friction and normal-force limits."""
    from invopt.inverse.kkt_refine import resolve, resolve_clarabel

    plans, forces = data
    theta = np.append(MIT_WEIGHTS, ALPHA)
    scale = max(np.abs(np.concatenate(forces)).max(), 1.0)
    for plan, oracle in zip(plans, forces, strict=True):
        u = resolve(plan, theta)
        np.testing.assert_allclose(u, oracle, atol=1e-6 * scale)
        np.testing.assert_allclose(u, resolve_clarabel(plan, theta), atol=1e-6 * scale)
    # some plans have an active bound or pyramid face: the check is not of free QPs only
    tight = [np.any(np.abs(p.C @ u) < 1e-6 * scale) or np.any(u[2::3] < 1e-6 * scale)
             for p, u in zip(plans, forces, strict=True)]
    assert sum(tight) >= 5


def test_a_point_estimate_fit_skips_the_intervals_only(data):
    """intervals=False (the held-out refits): the same weights, residuals and verdict;
    every interval [0, inf) and nothing identified."""
    plans, forces = data
    full = InverseKKT().fit_plans(plans, forces)
    point = InverseKKT(intervals=False).fit_plans(plans, forces)
    np.testing.assert_array_equal(point.theta_, full.theta_)
    np.testing.assert_array_equal(point.residuals_, full.residuals_)
    assert point.explained_ == full.explained_
    assert all(iv == (0.0, math.inf) for iv in point.intervals_.values())
    assert not any(point.identified_.values())
    assert any(full.identified_.values())


def _cvxpy_intervals(sigma, fstar, tol, floor, is_w):
    """The intervals' SOCPs stated in cvxpy (the independent formulation), solved to tight
    tolerances."""
    import cvxpy as cp

    from invopt.inverse.kkt_qp import factor, scaling

    d = scaling(sigma)
    L = factor(sigma / np.outer(d, d))
    bound = np.sqrt((1.0 + tol) * max(fstar, 0.0) + floor)
    n = sigma.shape[0]
    low, high = np.empty(n), np.empty(n)
    for j in range(n):
        for sign, out in ((1.0, high), (-1.0, low)):
            phi = cp.Variable(n, nonneg=True)
            cp.Problem(cp.Maximize(sign * phi[j]),
                       [(is_w / d) @ phi == 1, cp.norm(L @ phi) <= bound]).solve(
                solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
            out[j] = phi.value[j] / d[j]
    return np.maximum(low, 0.0), high


def test_interval_and_weight_problems_agree_with_their_cvxpy_statements():
    """kkt_qp states its SOCPs and QP for Clarabel directly; the same problems in cvxpy
    give the same intervals and minimiser (noisy statistics: the QP path, not the
    eigenvector shortcut)."""
    import cvxpy as cp

    from invopt.inverse.kkt_qp import intervals, min_quadratic, scaling

    rng = np.random.default_rng(11)
    plans = [random_plan(rng) for _ in range(25)]
    forces = [solve(p, MIT_WEIGHTS, ALPHA) + rng.normal(scale=0.5, size=p.columns.size)
              for p in plans]
    stats = KKTStatistics()
    for p, u in zip(plans, forces, strict=True):
        stats.add(*kkt_matrix(p, u, 1e-6))
    sigma, is_w = stats.sigma, np.arange(13) < 12
    th, fstar = min_quadratic(sigma, is_w)
    d = scaling(sigma)
    phi = cp.Variable(13, nonneg=True)
    S = sigma / np.outer(d, d)
    cp.Problem(cp.Minimize(cp.quad_form(phi, 0.5 * (S + S.T))),
               [(is_w / d) @ phi == 1]).solve(solver=cp.CLARABEL)
    ref = np.maximum(phi.value, 0) / d
    ref /= ref[is_w].sum()
    assert fstar == pytest.approx(float(ref @ sigma @ ref), rel=1e-6)
    # a flat objective: the minimiser agrees to the solvers' tolerance, the value tightly
    np.testing.assert_allclose(th, ref, atol=1e-4 * th.max())
    low, high = intervals(sigma, fstar, 1e-3, 0.0, is_w)
    ref_low, ref_high = _cvxpy_intervals(sigma, fstar, 1e-3, 0.0, is_w)
    scale = high.max()
    # to Clarabel's default tolerances (cvxpy's defaults were 5x farther from these)
    np.testing.assert_allclose(low, ref_low, atol=2e-6 * scale)
    np.testing.assert_allclose(high, ref_high, atol=2e-6 * scale)
    assert np.all(low <= th + 1e-9) and np.all(th <= high + 1e-9)
