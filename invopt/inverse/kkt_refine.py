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

solved by bounded Gauss-Newton (:func:`invopt.inverse.mpc_fit.gauss_newton`) from the
KKT estimate, in the state weights over the force weight (the scale of
:math:`\\theta` does not change :math:`U^\\star`, so the force weight is held at one
and the result normalised), the QPs re-solved by DAQP. With the active set :math:`G_a` of
:math:`U^\\star` fixed and :math:`Z` a basis of its null space, implicit differentiation
of the KKT system gives the Jacobian

.. math::

    \\frac{\\partial U^\\star}{\\partial \\theta} = -Z (Z^T H Z)^{-1} Z^T D(U^\\star) ,

with :math:`D` the same matrix as in the KKT fit (evaluated at :math:`U^\\star`;
computed in its range-space form by :mod:`invopt.inverse.mpc_output`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from invopt.inverse.kkt_matrix import _BIG, N_W, KKTPlan
from invopt.mpc_qp import _INF

__all__ = ["refine_weights", "resolve", "resolve_clarabel", "resolve_r2"]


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
    """The QP's solution for weights ``theta``: DAQP (the forward MPC's solver, an active-set
    method exact to round-off on these small dense QPs, ~0.1 ms), Clarabel with tight
    tolerances (:func:`resolve_clarabel`, ~5 ms) where DAQP does not report a solution."""
    import daqp

    H, g, _, _ = _qp_data(plan, theta)
    n, m = H.shape[0], plan.C.shape[0]
    bu = np.concatenate([np.where(plan.ub < _BIG, plan.ub, _INF), np.zeros(m)])
    bl = np.concatenate([np.where(plan.lb > -_BIG, plan.lb, -_INF), np.full(m, -_INF)])
    C = np.array(plan.C, float).reshape(m, n)  # a copy: DAQP takes writable buffers
    x, _, flag, _ = daqp.solve(H, g, C, bu, bl, primal_tol=1e-10)
    x = np.asarray(x, float)
    if flag in (1, 2) and np.all(np.isfinite(x)):
        return x
    return resolve_clarabel(plan, theta)


def resolve_clarabel(plan: KKTPlan, theta: np.ndarray) -> np.ndarray:
    """The QP's solution for weights ``theta`` by Clarabel (interior point, tight
    tolerances): the fallback of :func:`resolve`, and its independent check in the tests."""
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


class _PlanProblem:
    """Output error of whole plans for state weights :math:`w` over the force weight (one):
    residuals :math:`(U^\\star(w) - U) / s` of every plan, concatenated, and their
    Jacobian (the re-solve and the active-set sensitivity of
    :mod:`invopt.inverse.mpc_output`; DAQP where a constraint is active)."""

    def __init__(self, plans: Sequence[KKTPlan], forces: Sequence[np.ndarray]) -> None:
        self.U = [np.asarray(u, float) for u in forces]
        self.scale = max(float(np.std(np.concatenate(self.U))), 1e-12)
        self.plans, self.parts = list(plans), []
        for p in self.plans:
            N = p.horizon
            B = np.ascontiguousarray(p.B_qp[:, p.columns])
            free = p.A_qp @ p.x0
            ref = np.hstack([p.X_ref, np.zeros((N, 1))]).reshape(-1)
            self.parts.append((B, free, free - ref))
        self.blocks = np.repeat(np.arange(len(self.U)), [u.size for u in self.U])
        self.m = int(self.blocks.size)
        self._cache: tuple[bytes, list] | None = None

    def solve(self, w: np.ndarray) -> list:
        from invopt.inverse.mpc_output import solve_stance_qp
        from invopt.mpc_qp import StanceQP

        key = np.asarray(w, float).tobytes()
        if self._cache is None or self._cache[0] != key:
            s_w = np.append(w, 0.0)
            sols = []
            for p, (B, free, e0) in zip(self.plans, self.parts, strict=True):
                s = np.tile(s_w, p.horizon)
                Bs = B * np.sqrt(s)[:, None]
                H = 2.0 * (Bs.T @ Bs + np.eye(B.shape[1]))
                g = 2.0 * B.T @ (s * e0)
                lb = np.where(np.asarray(p.lb) > -_BIG, p.lb, -_INF)
                ub = np.where(np.asarray(p.ub) < _BIG, p.ub, _INF)
                qp = StanceQP(H, g, 0.0, np.asarray(p.C, float), lb, ub, np.asarray(p.columns),
                              p.A_qp, p.B_qp, p.x0, p.X_ref, p.horizon, free, B)
                sols.append(solve_stance_qp(qp))
            self._cache = (key, sols)
        return self._cache[1]

    def residuals(self, w: np.ndarray) -> np.ndarray:
        return np.concatenate([(s.u - u) / self.scale
                               for s, u in zip(self.solve(w), self.U, strict=True)])

    def jacobian(self, w: np.ndarray) -> np.ndarray:
        from invopt.inverse.mpc_output import _sensitivity

        return np.vstack([_sensitivity(s) / self.scale for s in self.solve(w)])


def refine_weights(
    plans: Sequence[KKTPlan],
    forces: Sequence[np.ndarray],
    theta0: np.ndarray,
    max_solves: int = 400,
    max_nfev: int = 30,
    level: float = 0.95,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Output-error fit of the normalised weights; returns ``(theta, r2, intervals)``.

    ``intervals`` (13, 2) are confidence intervals at ``level``
    (:func:`invopt.inverse.mpc_intervals.normalised_intervals`: the toolkit's profile
    intervals with a sandwich-adjusted threshold, noise level from the residuals, one
    score block per plan).

    Parameters
    ----------
    plans, forces : sequences
        QP data and logged (possibly noisy) solutions.
    theta0 : ndarray (13,)
        Start (the KKT estimate), state weights summing to one.
    max_solves : int
        Evenly spaced solves used (each iteration re-solves them all).
    max_nfev : int
        Gauss-Newton iterations.
    level : float
        Confidence level of the intervals.
    """
    from invopt.inverse.mpc_fit import gauss_newton, scale_scan
    from invopt.inverse.mpc_intervals import normalised_intervals

    pick = np.unique(np.linspace(0, len(plans) - 1, min(max_solves, len(plans))).astype(int))
    problem = _PlanProblem([plans[i] for i in pick], [forces[i] for i in pick])
    theta0 = np.asarray(theta0, float)
    if theta0[N_W] > 0 and np.all(np.isfinite(theta0)):
        w0 = np.maximum(theta0[:N_W], 0.0) / theta0[N_W]
    else:
        w0 = np.full(N_W, scale_scan(problem, np.ones(N_W)))
    w, _, _ = gauss_newton(problem, w0, max_nfev=max_nfev)
    r = problem.residuals(w)
    theta, intervals, _ = normalised_intervals(problem.jacobian(w), r, w, problem.blocks,
                                               level)
    f = np.concatenate(problem.U)
    sst = float(np.sum((f - f.mean()) ** 2))
    r2 = float(1.0 - np.sum((r * problem.scale) ** 2) / sst) if sst > 0 else float("nan")
    return theta, r2, intervals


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
