"""The small convex problems of the inverse KKT fit (:mod:`invopt.inverse.kkt`).

Given the sufficient statistic :math:`\\Sigma` (13 x 13, or its excited block), the
weights minimise :math:`\\theta^T \\Sigma \\theta` over :math:`\\theta \\ge 0` with the
state weights summing to one, and each weight's interval is its minimum and maximum
over the near-optimal set. All in the scaled variable :math:`\\phi = d \\odot \\theta`
(:math:`\\Sigma` with a unit diagonal), solved by Clarabel in its standard conic form
(:math:`\\min \\tfrac12 x^T P x + q^T x` s.t. :math:`A x + s = b`, :math:`s \\in K`),
stated here directly: these 13-variable problems are cheaper to state than to
canonicalise (cvxpy took some 2 ms a solve, and its import 0.6 s).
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
    exact minimiser (the noise-free case); otherwise a QP (Clarabel).
    """
    d = scaling(sigma)
    S = sigma / np.outer(d, d)
    _, vecs = np.linalg.eigh(0.5 * (S + S.T))
    v = vecs[:, 0] / d
    v = v * np.sign(v[np.argmax(np.abs(v))])
    if v[is_w].sum() > 0 and v.min() >= -1e-9 * np.abs(v).max():
        th = np.maximum(v, 0.0) / np.maximum(v, 0.0)[is_w].sum()
        return th, float(th @ sigma @ th)
    n = sigma.shape[0]
    x, status = _clarabel(2.0 * S, np.zeros(n), is_w / d, None)
    if x is None:
        raise InfeasibleFitError(
            f"the inverse KKT QP ended with status {status}; check the logged plans "
            "(are there solves with stance feet and nonzero tracking error?)"
        )
    th = np.maximum(x, 0.0) / d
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
    \\theta^T \\Sigma \\theta \\le (1 + \\epsilon) f^\\star + f_0\\}`, in scaled
    variables: :math:`\\max \\pm \\phi_j` over :math:`\\phi \\ge 0`, the normalisation,
    and :math:`\\lVert L \\phi \\rVert \\le r` with :math:`L^T L = S`.
    """
    d = scaling(sigma)
    S = sigma / np.outer(d, d)
    L = factor(S)
    bound = np.sqrt((1.0 + tol) * max(fstar, 0.0) + floor)
    n = sigma.shape[0]
    low, high = np.empty(n), np.empty(n)
    for j in range(n):
        for sign, out in ((1.0, high), (-1.0, low)):
            q = np.zeros(n)
            q[j] = -sign  # maximise sign * phi_j
            x, status = _clarabel(None, q, is_w / d, (L, bound))
            if x is None:
                raise InfeasibleFitError(
                    f"interval problem for term {j} ended with status {status}"
                )
            out[j] = x[j] / d[j]
    return np.maximum(low, 0.0), high


def _clarabel(P: np.ndarray | None, q: np.ndarray, a: np.ndarray,
              ball: tuple[np.ndarray, float] | None) -> tuple[np.ndarray | None, str]:
    """:math:`\\min \\tfrac12 x^T P x + q^T x` over :math:`x \\ge 0`, :math:`a^T x = 1` and,
    with ``ball = (L, r)``, :math:`\\lVert L x \\rVert \\le r`: Clarabel's solution (None
    unless solved, to its tolerances or the reduced ones) and status.

    Rows of :math:`A x + s = b`: the equality (zero cone), :math:`-x + s = 0` (nonnegative
    cone), and :math:`(r, L x)` as :math:`s = (r, 0) - (0, -L) x` (second-order cone).
    """
    import clarabel
    import scipy.sparse as sp

    n = q.size
    rows = [a[None, :], -np.eye(n)]
    b = [np.ones(1), np.zeros(n)]
    cones = [clarabel.ZeroConeT(1), clarabel.NonnegativeConeT(n)]
    if ball is not None:
        L, r = ball
        rows.append(np.vstack([np.zeros((1, n)), -L]))
        b.append(np.r_[r, np.zeros(L.shape[0])])
        cones.append(clarabel.SecondOrderConeT(L.shape[0] + 1))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    Pm = sp.csc_matrix(np.triu(P) if P is not None else (n, n))
    solver = clarabel.DefaultSolver(Pm, q, sp.csc_matrix(np.vstack(rows)), np.concatenate(b),
                                    cones, settings)
    sol = solver.solve()
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        return None, status
    return np.asarray(sol.x, float), status
