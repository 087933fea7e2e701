"""Policy regression of the SRB Q-gradient policy from :class:`~invopt.stats.SRBStats`.

Forces are the dependent variable (no errors-in-variables bias): for per-axis
force weights :math:`h` (:math:`D = \\mathrm{diag}(h)^{-1}`, shared by the feet)
the least-squares :math:`M = [-G, g]` of

.. math::

    F_{ifa} \\approx \\sum_b D_{ab}\\, b_{ifb}^T M z_i

is linear; the two free ratios of :math:`h` (its scale is the normalisation
:math:`\\mathrm{mean}(h) = 1`) are found by a 2-D Nelder-Mead search of the
profiled residual (a 15 x 15 grid over +-7 in log ratio, then refined).
"""

from __future__ import annotations

import numpy as np

from invopt.inverse.refine import SRBResidual

__all__ = ["regress_srb"]


def _design(res: SRBResidual) -> np.ndarray:
    """:math:`\\Phi_b = L_R^T (I \\otimes J_b)^T`, shape (3, rank, 6k)."""
    return np.einsum("ri,bji->brj", res.LR.T, res.IJ, optimize=True)


def _solve(Phi: np.ndarray, Omega: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, float]:
    A = np.concatenate([np.tensordot(D[a], Phi, axes=1) for a in range(3)])
    y = Omega.T.ravel()
    m, *_ = np.linalg.lstsq(A, y, rcond=None)
    return m, float(np.sum((A @ m - y) ** 2))


def regress_srb(res: SRBResidual, search_h: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Least-squares Q-gradient policy.

    Returns
    -------
    G : ndarray (6, n)
        Momentum rows of :math:`P` (gradient of Q with respect to the momentum).
    g : ndarray (6,)
        Affine term.
    h : ndarray (3,)
        Per-axis force weights, mean 1.
    ssr : float
        Residual sum of squares of the stance forces.
    """
    from scipy.optimize import minimize

    Phi = _design(res)

    def h_of(u: np.ndarray) -> np.ndarray:
        h = np.exp(np.concatenate([[0.0], u]))
        return h * 3.0 / h.sum()

    def cost(u: np.ndarray) -> float:
        return _solve(Phi, res.Omega, np.diag(1.0 / h_of(u)))[1]

    u = np.zeros(2)
    if search_h:  # coarse grid over three decades each way, then Nelder-Mead
        grid = np.linspace(-7.0, 7.0, 15)
        u = min(([a, b] for a in grid for b in grid), key=lambda g: cost(np.asarray(g)))
        u = np.asarray(u, dtype=float)
        opt = minimize(cost, u, method="Nelder-Mead",
                       options={"xatol": 1e-10, "fatol": 1e-14 * max(cost(u), 1e-300),
                                "maxiter": 2000})
        u = opt.x
    h = h_of(u)
    m, ssr = _solve(Phi, res.Omega, np.diag(1.0 / h))
    k = res.k
    M = m.reshape(6, k, order="F")
    return -M[:, : k - 1], M[:, k - 1], h, ssr + res.const
