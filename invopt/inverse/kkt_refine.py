"""Output-error refinement of MPC weights: re-solve the QPs, match the logged plans.

The inverse KKT fit (:mod:`invopt.inverse.kkt`) is exact on exact plans but,
like every fit of optimality conditions with measured decisions, it is biased
when the logged plans are noisy (errors in variables: the noise enters the
tracking error :math:`e` through :math:`B_{qp} U`). The consistent estimator
treats the plan as an *output*:

.. math::

    \\min_{\\theta \\ge 0} \\sum_i \\lVert U_i^\\star(\\theta) - U_i \\rVert^2 ,
    \\qquad U_i^\\star(\\theta) = \\arg\\min_{G U \\le h}
    \\tfrac12 U^T H_i(\\theta) U + g_i(\\theta)^T U ,

solved by bounded Gauss-Newton (``scipy.optimize.least_squares``) from the KKT
estimate. With the active set :math:`G_a` of :math:`U^\\star` fixed and
:math:`Z` a basis of its null space, implicit differentiation of the KKT system
gives the Jacobian

.. math::

    \\frac{\\partial U^\\star}{\\partial \\theta} = -Z (Z^T H Z)^{-1} Z^T D(U^\\star) ,

with :math:`D` the same matrix as in the KKT fit (evaluated at :math:`U^\\star`).
The scale of :math:`\\theta` does not change :math:`U^\\star`; a residual row
holds the state weights' sum at one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from invopt.inverse.kkt import _BIG, N_W, KKTPlan, kkt_matrix

__all__ = ["refine_weights", "resolve", "resolve_r2"]


def _qp_data(plan: KKTPlan, theta: np.ndarray):
    N, n = plan.horizon, plan.columns.size
    B = plan.B_qp[:, plan.columns]
    s = np.tile(np.append(theta[:N_W], 0.0), N)
    ref = np.hstack([plan.X_ref, np.zeros((N, 1))]).reshape(-1)
    e0 = plan.A_qp @ plan.x0 - ref
    H = 2.0 * (B.T @ (s[:, None] * B) + theta[N_W] * np.eye(n))
    g = 2.0 * B.T @ (s * e0)
    fin_u, fin_l = plan.ub < _BIG, plan.lb > -_BIG
    rows = [plan.C] if plan.C.size else []
    rows += [np.eye(n)[fin_u], -np.eye(n)[fin_l]]
    A = np.vstack(rows)
    b = np.concatenate([np.zeros(plan.C.shape[0]), plan.ub[fin_u], -plan.lb[fin_l]])
    return H, g, A, b


def resolve(plan: KKTPlan, theta: np.ndarray) -> np.ndarray:
    """The QP's solution for weights ``theta`` (Clarabel, tight tolerances)."""
    import clarabel
    import scipy.sparse as sp

    H, g, A, b = _qp_data(plan, theta)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(
        sp.csc_matrix(np.triu(H)),
        g,
        sp.csc_matrix(A),
        b,
        [clarabel.NonnegativeConeT(b.size)],
        settings,
    )
    return np.asarray(solver.solve().x, float)


def _sensitivity(plan: KKTPlan, theta: np.ndarray, u: np.ndarray, tol: float) -> np.ndarray:
    """:math:`\\partial U^\\star / \\partial \\theta` with the active set of ``u`` fixed."""
    H, _, _, _ = _qp_data(plan, theta)
    D, Ga = kkt_matrix(plan, u, tol)
    if Ga.shape[0]:
        _, s, vt = np.linalg.svd(Ga)
        rank = int(np.sum(s > 1e-10 * max(s.max(), 1.0)))
        Z = vt[rank:].T
    else:
        Z = np.eye(u.size)
    if Z.shape[1] == 0:
        return np.zeros((u.size, theta.size))
    return -Z @ np.linalg.solve(Z.T @ H @ Z, Z.T @ D)


def refine_weights(
    plans: Sequence[KKTPlan],
    forces: Sequence[np.ndarray],
    theta0: np.ndarray,
    max_solves: int = 120,
    active_tol: float = 1e-6,
    max_nfev: int = 30,
    z: float = 1.96,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Output-error fit of the normalised weights; returns ``(theta, r2, half_width)``.

    ``half_width`` is the profile interval half-width of each weight,
    :math:`z \\sqrt{\\hat\\sigma^2 [(J^T J)^{-1}]_{jj}}` with
    :math:`\\hat\\sigma^2 = f^\\star / (n_{res} - n_\\theta)`: the set where the
    residual exceeds its best by at most :math:`z^2 \\hat\\sigma^2` (95 % for
    :math:`z = 1.96`), to first order.

    Parameters
    ----------
    plans, forces : sequences
        QP data and logged (possibly noisy) solutions.
    theta0 : ndarray (13,)
        Start (the KKT estimate), state weights summing to one.
    max_solves : int
        Evenly spaced solves used (each iteration re-solves them all).
    active_tol : float
        Slack (N) below which a constraint is active at a re-solved plan.
    max_nfev : int
        Gauss-Newton iterations.
    """
    from scipy.optimize import least_squares

    pick = np.unique(np.linspace(0, len(plans) - 1, min(max_solves, len(plans))).astype(int))
    P = [plans[i] for i in pick]
    U = [np.asarray(forces[i], float) for i in pick]
    scale = max(float(np.std(np.concatenate(U))), 1e-12)
    weight_row = 10.0
    cache: dict[bytes, tuple[np.ndarray, list[np.ndarray]]] = {}

    def solve_all(theta: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        key = theta.tobytes()
        if key not in cache:
            cache.clear()
            sols = [resolve(p, theta) for p in P]
            r = np.concatenate([(s - u) / scale for s, u in zip(sols, U, strict=True)])
            cache[key] = (np.append(r, weight_row * (theta[:N_W].sum() - 1.0)), sols)
        return cache[key]

    def fun(theta: np.ndarray) -> np.ndarray:
        return solve_all(theta)[0]

    def jac(theta: np.ndarray) -> np.ndarray:
        sols = solve_all(theta)[1]
        J = np.vstack(
            [_sensitivity(p, theta, s, active_tol) / scale for p, s in zip(P, sols, strict=True)]
        )
        norm = np.zeros(theta.size)
        norm[:N_W] = weight_row
        return np.vstack([J, norm])

    x0 = np.maximum(np.asarray(theta0, float), 1e-12)
    res = least_squares(
        fun, x0, jac=jac, bounds=(0.0, np.inf), method="trf", x_scale="jac", max_nfev=max_nfev
    )
    theta = np.maximum(res.x, 0.0)
    theta /= theta[:N_W].sum()
    full = solve_all(theta)[0]
    J = jac(theta)
    dof = max(full.size - theta.size, 1)
    sigma2 = float(full[:-1] @ full[:-1]) / dof
    cov = np.linalg.pinv(J.T @ J)
    half = z * np.sqrt(np.maximum(np.diag(cov), 0.0) * sigma2)
    r = full[:-1] * scale
    f = np.concatenate(U)
    sst = float(np.sum((f - f.mean()) ** 2))
    r2 = float(1.0 - np.sum(r**2) / sst) if sst > 0 else float("nan")
    return theta, r2, half


def resolve_r2(
    plans: Sequence[KKTPlan],
    forces: Sequence[np.ndarray],
    theta: np.ndarray,
    max_solves: int = 100,
) -> float:
    """Share of the logged first-step force variance that re-solved QPs reproduce.

    The QPs of (up to ``max_solves`` evenly spaced) logged solves are solved again
    with the weights ``theta`` (:func:`resolve`) and their first-step forces compared
    with the logged ones: :math:`R^2 = 1 - \\sum (f - \\hat f)^2 / \\sum (f - \\bar f)^2`.
    """
    pick = np.unique(np.linspace(0, len(plans) - 1, min(max_solves, len(plans))).astype(int))
    logged, fitted = [], []
    for i in pick:
        plan, u = plans[i], np.asarray(forces[i], float)
        first = plan.columns < 12
        logged.append(u[first])
        fitted.append(resolve(plan, theta)[first])
    f, fh = np.concatenate(logged), np.concatenate(fitted)
    sst = float(np.sum((f - f.mean()) ** 2))
    return float(1.0 - np.sum((f - fh) ** 2) / sst) if sst > 0 else float("nan")
