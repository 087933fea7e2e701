"""Confidence intervals of the MPC class's normalised weights from an output-error fit.

The fits (:mod:`invopt.inverse.mpc`, the plan refinement of
:mod:`invopt.inverse.kkt_refine`) estimate the state weights over the force weight,
:math:`w`, and report :math:`\\theta = (w, 1) / \\sum_j w_j` (state weights sum to one).
Their intervals come from the toolkit's one interval code path,
:mod:`invopt.inverse.confidence` (profile intervals on the Gauss-Newton quadratic with a
sandwich-adjusted threshold, Jacobi-scaled, the normalisation and :math:`\\theta \\ge 0`
kept exactly), on the Jacobian in :math:`\\theta`,

.. math::

    J_\\theta = J_w \\frac{\\partial w}{\\partial \\theta} ,\\qquad
    \\frac{\\partial w_j}{\\partial \\theta_k} = \\frac{\\delta_{jk}}{\\theta_{12}} ,\\quad
    \\frac{\\partial w_j}{\\partial \\theta_{12}} = -\\frac{\\theta_j}{\\theta_{12}^2} ,

with the residuals whitened by the noise level estimated from them,
:math:`\\hat\\sigma^2 = \\max(S / (m - 12), \\sigma_{floor}^2)` (the floor: the
numerical resolution of a re-solved force, so a noise-free fit does not claim more than
the solvers resolve), and one score block per MPC solve, in time order. A weight a
direction of the data leaves undetermined gets the bounds of the class,
:math:`[0, 1]` for a state weight, :math:`[0, \\infty)` for the force weight.
"""

from __future__ import annotations

import numpy as np

from invopt.inverse.confidence import (
    LEVEL,
    Quadratic,
    identified,
    quadratic_intervals,
    sandwich_factors,
    threshold,
)

__all__ = ["normalised_intervals"]

N_W = 12


def normalised_intervals(J_w: np.ndarray, r: np.ndarray, w: np.ndarray, blocks: np.ndarray,
                         level: float = LEVEL, floor: float = 0.0,
                         factor: float = 1.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised weights, their intervals and identified flags (module docstring).

    Parameters
    ----------
    J_w : ndarray (m, 12)
        Jacobian of the residuals in the state weights over the force weight.
    r : ndarray (m,)
        Residuals at the estimate ``w``.
    w : ndarray (12,)
    blocks : ndarray (m,) of int
        Solve of each residual, non-decreasing (time order).
    level : float
    floor : float
        Noise floor of a residual (same units).
    factor : float
        Identified: the interval within ``factor`` of the estimate on both sides
        (:func:`invopt.inverse.confidence.identified`).

    Returns
    -------
    theta : ndarray (13,)
    intervals : ndarray (13, 2)
    ident : ndarray (13,) of bool
    """
    w = np.asarray(w, float)
    total = float(w.sum())
    theta = np.append(w, 1.0) / total
    M = np.zeros((N_W, N_W + 1))
    M[:, :N_W] = np.eye(N_W) / theta[N_W]
    M[:, N_W] = -theta[:N_W] / theta[N_W] ** 2
    m = r.size
    sigma2 = max(float(r @ r) / max(m - N_W, 1), floor ** 2, 1e-300)
    J = (np.asarray(J_w, float) @ M) / np.sqrt(sigma2)
    rt = np.asarray(r, float) / np.sqrt(sigma2)
    a = np.append(np.ones(N_W), 0.0)
    # Jacobi scaling for every parameter (n_weights=0): scaled by their magnitudes, the
    # weights an MPC fit puts at zero (exactly zero in truth) become "inert", and the null
    # direction that leaves, spread by the normalisation over every weight, would turn all
    # intervals into the class bounds (measured: an exact fit with four zero weights)
    quad = Quadratic(theta, J.T @ J, a, n_weights=0)
    _, idx = np.unique(np.asarray(blocks), return_inverse=True)
    scores = np.zeros((int(idx.max()) + 1 if idx.size else 0, N_W + 1))
    np.add.at(scores, idx, J * rt[:, None])
    factors, dof = sandwich_factors(quad, scores)
    out = quadratic_intervals(quad, factors * threshold(level, dof), lower=np.zeros(N_W + 1))
    upper = np.append(np.ones(N_W), np.inf)
    free = ~np.isfinite(out[:, 0]) | ~np.isfinite(out[:, 1])
    out[free, 0] = 0.0
    out[:, 1] = np.where(np.isfinite(out[:, 1]), np.minimum(out[:, 1], upper), upper)
    # a lower end within the cone solver's resolution of zero (1e-9 of the largest weight)
    # is zero: the data bound such a weight above only
    out[:, 0] = np.where(out[:, 0] <= 1e-9 * theta.max(), 0.0, out[:, 0])
    out[:, 0] = np.minimum(out[:, 0], theta)
    out[:, 1] = np.maximum(out[:, 1], theta)
    ident = np.array([identified(float(v), float(lo), float(hi), factor)
                      for v, (lo, hi) in zip(theta, out, strict=True)])
    return theta, out, ident
