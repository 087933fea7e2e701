"""The optimality figures of the scorecard: discounted returns and the analytic gap.

The recovered reward is :math:`r(x, F) = -(x - x_d)^T H_X (x - x_d) - F^T H_F F`,
its discounted return along a run

.. math::

    J = \\int_0^T e^{-t/\\tau}\\, r(x(t), F(t))\\, dt \\approx
        \\sum_i e^{-(t_i - t_0)/\\tau}\\, r_i\\, \\Delta t_i ,

and for the linearised model :math:`\\dot x = A x + B F` a linear gain :math:`F = -K x`
has the value :math:`-x^T P_K x` with :math:`P_K` from the discounted Lyapunov equation

.. math::

    A_K^T P_K + P_K A_K + H_X + K^T H_F K = 0 ,\\qquad A_K = A - B K - I / (2\\tau) ,

while the optimal value is :math:`-x^T P^* x` (the discounted CARE). The analytic gap,
averaged over the logged states (second moment :math:`\\Sigma`), is
:math:`\\operatorname{tr}((P_K - P^*)\\Sigma) \\ge 0`, stated relative to
:math:`\\operatorname{tr}(P^*\\Sigma)`.
"""

from __future__ import annotations

import math

import numpy as np

from invopt.errors import ShapeError

__all__ = ["analytic_gap", "discounted_return"]


def discounted_return(t: np.ndarray, e: np.ndarray, F: np.ndarray, H_X: np.ndarray,
                      H_F: np.ndarray, tau: float | None) -> float:
    """:math:`\\sum_i e^{-(t_i - t_0)/\\tau} r_i \\Delta t_i` (module docstring), per unit time
    when ``tau`` is ``None`` (the mean reward).

    Parameters
    ----------
    t : ndarray (N,)
        Time, s.
    e, F : ndarray (N, n), (N, m)
        State errors and forces in the coordinates of ``H_X``, ``H_F``.
    H_X, H_F : ndarray (n, n), (m, m)
    tau : float or None
    """
    t, e, F = np.asarray(t, float), np.asarray(e, float), np.asarray(F, float)
    if e.ndim != 2 or F.ndim != 2 or not (len(t) == len(e) == len(F)) or len(t) < 2:
        raise ShapeError(f"expected t (N,), e (N, n), F (N, m) with N >= 2, found "
                         f"{t.shape}, {e.shape}, {F.shape}")
    if H_X.shape != (e.shape[1],) * 2 or H_F.shape != (F.shape[1],) * 2:
        raise ShapeError(f"expected H_X {(e.shape[1],) * 2} and H_F {(F.shape[1],) * 2}, "
                         f"found {H_X.shape} and {H_F.shape}")
    r = -np.einsum("ni,ij,nj->n", e, H_X, e) - np.einsum("ni,ij,nj->n", F, H_F, F)
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
    if tau is None:
        return float(np.sum(r * dt) / np.sum(dt))
    return float(np.sum(np.exp(-(t - t[0]) / tau) * r * dt))


def analytic_gap(A: np.ndarray, B: np.ndarray, H_X: np.ndarray, H_F: np.ndarray,
                 K: np.ndarray, tau: float | None, Sigma: np.ndarray) -> dict[str, float]:
    """Optimality gap of the gain ``K`` on the linear model (module docstring).

    Returns
    -------
    dict
        ``stable`` (whether :math:`A_K` is Hurwitz), ``value_K`` :math:`= \\mathrm{tr}(P_K
        \\Sigma)`, ``value_opt`` :math:`= \\mathrm{tr}(P^* \\Sigma)` (costs, >= 0), ``gap``
        and ``relative`` (``gap / value_opt``); NaN for the first three when unstable.
    """
    from scipy.linalg import solve_continuous_lyapunov

    from invopt.lqr import care, shifted

    P_opt, _ = care(A, B, H_X, H_F, tau)
    A_K = shifted(A - B @ K, tau)
    stable = bool(np.linalg.eigvals(A_K).real.max() < 0)
    v_opt = float(np.trace(P_opt @ Sigma))
    if not stable:
        return {"stable": False, "value_K": math.nan, "value_opt": v_opt, "gap": math.nan,
                "relative": math.nan}
    P_K = solve_continuous_lyapunov(A_K.T, -(H_X + K.T @ H_F @ K))
    v_K = float(np.trace(0.5 * (P_K + P_K.T) @ Sigma))
    return {"stable": True, "value_K": v_K, "value_opt": v_opt, "gap": v_K - v_opt,
            "relative": (v_K - v_opt) / v_opt if v_opt > 0 else math.nan}
