"""Confidence intervals of output-error fits: Jacobi-scaled sandwich covariance, Wald intervals.

For a least-squares fit :math:`\\hat\\phi = \\arg\\min \\sum_b \\lVert \\rho_b(\\phi) \\rVert^2`
over blocks :math:`b` (e.g. one MPC solve) with Jacobian :math:`J`, the covariance of
:math:`\\hat\\phi` is estimated by the sandwich

.. math::

    \\hat V = \\frac{m}{m - p}\\, D^{-1} A^{-1} \\Big(\\sum_b g_b g_b^T\\Big) A^{-1} D^{-1} ,
    \\qquad A = \\tilde J^T \\tilde J ,\\quad g_b = \\tilde J_b^T \\rho_b ,
    \\quad \\tilde J = J D^{-1} ,\\quad D = \\mathrm{diag}\\,\\lVert J_{:j} \\rVert ,

with the noise level taken from the residuals themselves (no assumed :math:`\\sigma`), any
variance that changes with the force (multiplicative noise) and any correlation within a
block allowed for. :math:`A` is inverted after the Jacobi scaling :math:`D` (the columns
of an MPC's weight Jacobian differ by up to :math:`10^7`: ``pinv`` of the unscaled
:math:`J^T J`, condition :math:`\\sim 10^{15}`, drops the least-determined direction and
shrinks the intervals); a direction with no information left after scaling (eigenvalue
below :math:`10^{-12}` of the largest) makes every parameter it touches unbounded.

Intervals: Wald, :math:`\\hat\\theta \\pm z_{(1+\\ell)/2}\\, \\hat\\sigma_\\theta` at level
:math:`\\ell` (95 % by default), cut at zero for non-negative weights, so the estimate
always lies inside its interval. A weight is *identified* when its interval is bounded,
excludes zero and is narrower than a stated fraction of the estimate. This module is the
one place the MPC fits make their intervals (``invopt.inverse.kkt_refine`` and
``invopt.inverse.mpc``); its coverage is measured by ``bench/coverage_mpc.py``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["delta_method", "identified", "sandwich_covariance", "wald_intervals"]


def sandwich_covariance(J: np.ndarray, r: np.ndarray, blocks: np.ndarray | None = None,
                        floor: float = 0.0, rcond: float = 1e-12) -> np.ndarray:
    """Covariance (p, p) of an output-error estimate (module docstring).

    Parameters
    ----------
    J : ndarray (m, p)
        Jacobian of the residuals at the estimate.
    r : ndarray (m,)
        Residuals at the estimate.
    blocks : ndarray (m,) of int, optional
        Block of each residual (default: each residual its own block).
    floor : float
        Resolution of the residuals (their numerical noise: solver tolerances), added as
        independent noise of this standard deviation, :math:`+\\,\\text{floor}^2 A` in
        the middle term (keeps the intervals of a noise-free fit from shrinking below what
        the solver resolves).
    rcond : float
        Scaled eigenvalues below ``rcond`` times the largest carry no information.

    Returns
    -------
    ndarray (p, p)
        Rows and columns of parameters in an uninformative direction are ``inf``.
    """
    J = np.asarray(J, float)
    r = np.asarray(r, float)
    m, p = J.shape
    d = np.linalg.norm(J, axis=0)
    dead = d <= 1e-300
    d[dead] = 1.0
    Js = J / d
    A = Js.T @ Js
    vals, vecs = np.linalg.eigh(A)
    flat = vals <= rcond * max(vals.max(), 1e-300)
    unbounded = dead | (np.abs(vecs[:, flat]) > 1e-8).any(axis=1)
    inv = (vecs[:, ~flat] / vals[~flat]) @ vecs[:, ~flat].T
    scores = Js * r[:, None]
    if blocks is not None:
        _, idx = np.unique(np.asarray(blocks), return_inverse=True)
        summed = np.zeros((int(idx.max()) + 1 if idx.size else 0, p))
        np.add.at(summed, idx, scores)
        scores = summed
    meat = scores.T @ scores * (m / max(m - p, 1)) + floor ** 2 * A
    cov = inv @ meat @ inv / np.outer(d, d)
    cov[unbounded, :] = np.inf
    cov[:, unbounded] = np.inf
    return cov


def delta_method(cov: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Covariance of :math:`g(\\phi)` with Jacobian ``T`` (k, p): :math:`T V T^T`, ``inf``
    where :math:`g` depends on an unbounded parameter."""
    cov = np.asarray(cov, float)
    bad = ~np.isfinite(np.diag(cov))
    finite = np.where(np.isfinite(cov), cov, 0.0)
    out = T @ finite @ T.T
    touched = (np.abs(T[:, bad]) > 0).any(axis=1)
    out[touched, :] = np.inf
    out[:, touched] = np.inf
    return out


def wald_intervals(estimate: np.ndarray, variance: np.ndarray, level: float = 0.95,
                   lower: float | None = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """:math:`\\hat\\theta \\pm z \\hat\\sigma` at ``level``, cut at ``lower``; ``inf`` where
    the variance is."""
    from scipy.stats import norm

    est = np.asarray(estimate, float)
    sd = np.sqrt(np.maximum(np.asarray(variance, float), 0.0))
    z = float(norm.ppf(0.5 + 0.5 * level))
    low, high = est - z * sd, est + z * sd
    if lower is not None:
        low = np.maximum(low, lower)
    low = np.where(np.isfinite(sd), np.minimum(low, est), lower if lower is not None else -np.inf)
    high = np.where(np.isfinite(sd), np.maximum(high, est), np.inf)
    return low, high


def identified(estimate: np.ndarray, low: np.ndarray, high: np.ndarray,
               width: float = 0.1) -> np.ndarray:
    """Bounded, above zero and no wider than ``width`` times the estimate."""
    est = np.asarray(estimate, float)
    return (np.isfinite(high) & (low > 0) & (high - low <= width * np.abs(est)))
