"""Policy regression of the SRB Q-gradient policy from :class:`~invopt.stats.SRBStats`.

Forces are the dependent variable (no errors-in-variables bias): for per-axis
force weights :math:`h` (:math:`D = \\mathrm{diag}(h)^{-1}`, shared by the feet)
the least-squares :math:`M = [-G, g]` of

.. math::

    F_{ifa} \\approx \\sum_b D_{ab}\\, b_{ifb}^T M z_i

is linear; the two free ratios of :math:`h` (its scale is the normalisation
:math:`\\mathrm{mean}(h) = 1`) are found by a 2-D search of the
profiled residual (a 9 x 9 grid over +-6 in log ratio, then bounded quasi-Newton,
L-BFGS-B, within +-7, three decades each way: beyond that an axis decouples from
the others and its ratio is not identified by the regression). The profiled
residual :math:`s(d) = \\min_m \\|\\Omega\\|^2 - 2 m^T q(d) + m^T N(d) m` has, by the
envelope theorem, the exact gradient
:math:`\\partial s / \\partial d_a = -2 m^T c_{aa} + 2 d_a m^T G_{aa} m` in the
diagonal of :math:`D` (:class:`_Normal`), so the search costs tens of residual
evaluations instead of Nelder-Mead's ~1500.
"""

from __future__ import annotations

import numpy as np

from invopt.inverse.refine import SRBResidual

__all__ = ["complete_gain", "regress_srb", "subspace_identifiability"]


def _design(res: SRBResidual) -> np.ndarray:
    """:math:`\\Phi_b = L_R^T (I \\otimes J_b)^T`, shape (3, rank, 6k)."""
    return np.einsum("ri,bji->brj", res.LR.T, res.IJ, optimize=True)


class _Normal:
    """Normal equations of the regression for any D from per-axis Gram blocks:
    :math:`N(D) = \\sum_{bc} (D^T D)_{bc} \\Phi_b^T \\Phi_c`,
    :math:`q(D) = \\sum_{ab} D_{ab} \\Phi_b^T \\Omega_a`."""

    def __init__(self, Phi: np.ndarray, Omega: np.ndarray) -> None:
        self.G = np.einsum("bri,crj->bcij", Phi, Phi, optimize=True)
        self.c = np.einsum("bri,ra->abi", Phi, Omega, optimize=True)
        self.oo = float(np.sum(Omega**2))

    def solve(self, D: np.ndarray) -> tuple[np.ndarray, float]:
        N = np.einsum("bc,bcij->ij", D.T @ D, self.G)
        q = np.einsum("ab,abi->i", D, self.c)
        try:
            m = np.linalg.solve(N, q)
        except np.linalg.LinAlgError:
            m = np.linalg.lstsq(N, q, rcond=None)[0]
        return m, max(self.oo - 2 * m @ q + m @ N @ m, 0.0)

    def grad_diag(self, d: np.ndarray, m: np.ndarray) -> np.ndarray:
        """:math:`\\partial s / \\partial d_a` at :math:`D = \\mathrm{diag}(d)` and its
        minimiser ``m`` (module docstring)."""
        ii = np.arange(len(d))
        Gm = np.einsum("aij,j->ai", self.G[ii, ii], m)
        return -2.0 * self.c[ii, ii] @ m + 2.0 * d * (Gm @ m)


def regress_srb(
    res: SRBResidual, search_h: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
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

    normal = _Normal(_design(res), res.Omega)

    def h_of(u: np.ndarray) -> np.ndarray:
        h = np.exp(np.concatenate([[0.0], u]))
        return h * 3.0 / h.sum()

    def cost(u: np.ndarray) -> float:
        return normal.solve(np.diag(1.0 / h_of(u)))[1]

    def cost_grad(u: np.ndarray) -> tuple[float, np.ndarray]:
        d = 1.0 / h_of(u)
        m, val = normal.solve(np.diag(d))
        # d_a = 1 / h_a, log h = (0, u) - logsumexp + const: d(d_a)/du_j = -d_a (e_aj - s_j)
        soft = np.exp(np.concatenate([[0.0], u]))
        soft /= soft.sum()
        jac = -d[:, None] * (np.eye(3)[:, 1:] - soft[None, 1:])
        return val, normal.grad_diag(d, m) @ jac

    u = np.zeros(2)
    if search_h:  # coarse grid over three decades each way, then quasi-Newton
        grid = np.linspace(-6.0, 6.0, 9)
        u = min(([a, b] for a in grid for b in grid), key=lambda g: cost(np.asarray(g)))
        u = np.asarray(u, dtype=float)
        opt = minimize(
            cost_grad,
            u,
            jac=True,
            method="L-BFGS-B",
            bounds=[(-7.0, 7.0)] * 2,
            options={"ftol": 1e-15, "gtol": 1e-12 * max(cost(u), 1e-300), "maxiter": 200},
        )
        u = opt.x
    h = h_of(u)
    m, ssr = normal.solve(np.diag(1.0 / h))
    k = res.k
    M = m.reshape(6, k, order="F")
    return -M[:, : k - 1], M[:, k - 1], h, ssr + res.const


def complete_gain(model, K_sub: np.ndarray, sub) -> np.ndarray:
    """An initial full gain from a gain identified on the excited subspace only.

    :math:`K_0 = K_{sub} \\Pi + K_1 (I - \\Pi)`, :math:`\\Pi = W V^T`, with
    :math:`K_1` the CARE gain of unit weights (:math:`H_X = T^T T`, :math:`H_F = I`,
    undiscounted): the log says nothing about the gain along the unexcited
    directions, so they get a stabilising placeholder. It only seeds the weight SDP;
    the output-error refinement then fits :math:`K(H) W` to the data alone.
    """
    from invopt.lqr import care

    _, K1 = care(model.A, model.B, model.T.T @ model.T, np.eye(model.m), None)
    Pi = sub.W @ sub.V.T
    return K_sub @ Pi + K1 @ (np.eye(model.n) - Pi)


def subspace_identifiability(gm, res_fun, theta: np.ndarray, tau, sigma2: float, rtol: float):
    """Linearised identifiability of the weights from a subspace output error.

    With :math:`r(\\theta) = \\mathrm{vec}(L_z^T (K(\\theta) W - K_z)^T)` and its Jacobian
    :math:`J` at the estimate (:class:`~invopt.inverse.refine.AffineResidual`), the
    gain is invariant to the scale of the weights, so :math:`J \\hat\\theta = 0` and
    the sublevel set :math:`\\{\\|r\\|^2 \\le (1 + \\rho)^2 \\|\\hat r\\|^2 + \\sigma^2 p\\}`
    is, to first order, :math:`\\|J \\theta\\| \\le \\epsilon`,
    :math:`\\epsilon^2 = ((1+\\rho)^2 - 1)\\|\\hat r\\|^2 + \\sigma^2 p` (tau held at its
    estimate). Weights whose column :math:`J_j \\theta_j` vanishes (below 1e-9 of the
    largest) do not touch the gain on the excited directions at all: they are *inert*,
    their column is zeroed (interval :math:`[0, \\infty)` for diagonal weights) and
    they are left out of the normalisation.

    Returns
    -------
    L : ndarray (rows, p)
    eps : float
    inert : ndarray of bool (p,)
    """
    _, K, dK, _, _, _ = gm.gain(theta, tau)
    r, J, _ = res_fun(K, dK, np.zeros(0))
    col = np.linalg.norm(J * theta[None, :], axis=0)
    inert = col <= 1e-9 * max(col.max(), 1e-300)
    J = np.where(inert[None, :], 0.0, J)
    eps = float(np.sqrt(((1 + rtol) ** 2 - 1) * (r @ r) + sigma2 * len(theta)))
    return J, eps, inert
