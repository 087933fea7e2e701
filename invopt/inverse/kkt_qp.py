"""The small convex problems of the inverse KKT fit (:mod:`invopt.inverse.kkt`).

Given the sufficient statistic :math:`\\Sigma` (13 x 13, or its excited block), the
weights minimise :math:`\\theta^T \\Sigma \\theta` over :math:`\\theta \\ge 0` with the
state weights summing to one, and each weight's interval is its minimum and maximum
over the near-optimal set. All in the scaled variable :math:`\\phi = d \\odot \\theta`
(:math:`\\Sigma` with a unit diagonal), with cvxpy + Clarabel.
"""

from __future__ import annotations

import numpy as np

from invopt.errors import InfeasibleFitError

__all__ = ["factor", "intervals", "min_quadratic", "scaling"]


def scaling(sigma: np.ndarray) -> np.ndarray:
    """Column scales :math:`d_j = \\sqrt{\\Sigma_{jj}}` (1 for unexcited terms)."""
    d = np.sqrt(np.maximum(np.diag(sigma), 0.0))
    d[d <= 1e-300] = 1.0
    return d


def min_quadratic(sigma: np.ndarray, is_w: np.ndarray) -> tuple[np.ndarray, float]:
    """Minimise :math:`\\theta^T \\Sigma \\theta`, :math:`\\theta \\ge 0`, state weights sum 1.

    Solved in the scaled variable :math:`\\phi = d \\odot \\theta` (unit diagonal).
    When the smallest eigenvector of the scaled matrix is sign-definite it is the
    exact minimiser (the noise-free case); otherwise a QP (cvxpy + Clarabel).
    """
    d = scaling(sigma)
    S = sigma / np.outer(d, d)
    _, vecs = np.linalg.eigh(0.5 * (S + S.T))
    v = vecs[:, 0] / d
    v = v * np.sign(v[np.argmax(np.abs(v))])
    if v[is_w].sum() > 0 and v.min() >= -1e-9 * np.abs(v).max():
        th = np.maximum(v, 0.0) / np.maximum(v, 0.0)[is_w].sum()
        return th, float(th @ sigma @ th)
    import cvxpy as cp

    L = factor(S)
    phi = cp.Variable(sigma.shape[0], nonneg=True)
    norm = (is_w / d) @ phi == 1
    prob = cp.Problem(cp.Minimize(cp.sum_squares(L @ phi)), [norm])
    prob.solve(solver=cp.CLARABEL)
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or phi.value is None:
        raise InfeasibleFitError(
            f"the inverse KKT QP ended with status {prob.status}; check the logged plans "
            "(are there solves with stance feet and nonzero tracking error?)"
        )
    th = np.maximum(phi.value, 0.0) / d
    th /= th[is_w].sum()
    return th, float(th @ sigma @ th)


def factor(sigma: np.ndarray) -> np.ndarray:
    """A square root :math:`L` with :math:`L^T L = \\Sigma` (eigen-decomposition)."""
    vals, vecs = np.linalg.eigh(0.5 * (sigma + sigma.T))
    return (vecs * np.sqrt(np.maximum(vals, 0.0))).T


def intervals(
    sigma: np.ndarray, fstar: float, tol: float, floor: float, is_w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of each normalised weight over the near-optimal set (2 x 13 SOCPs).

    The set is :math:`\\{\\theta \\ge 0 : \\sum_{j<12} \\theta_j = 1,\\;
    \\theta^T \\Sigma \\theta \\le (1 + \\epsilon) f^\\star + f_0\\}`, built once
    with a cvxpy parameter for the objective and re-solved, in scaled variables.
    """
    import cvxpy as cp

    d = scaling(sigma)
    S = sigma / np.outer(d, d)
    L = factor(S)
    bound = np.sqrt((1.0 + tol) * max(fstar, 0.0) + floor)
    n = sigma.shape[0]
    phi = cp.Variable(n, nonneg=True)
    c = cp.Parameter(n)
    prob = cp.Problem(cp.Maximize(c @ phi), [(is_w / d) @ phi == 1, cp.norm(L @ phi) <= bound])
    low, high = np.empty(n), np.empty(n)
    for j in range(n):
        for sign, out in ((1.0, high), (-1.0, low)):
            c.value = sign * np.eye(n)[j]
            prob.solve(solver=cp.CLARABEL)
            if phi.value is None:
                raise InfeasibleFitError(
                    f"interval problem for term {j} ended with status {prob.status}"
                )
            out[j] = phi.value[j] / d[j]
    return np.maximum(low, 0.0), high

