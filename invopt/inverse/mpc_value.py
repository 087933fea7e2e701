"""The receding-horizon Q function of a fitted MPC: its N-step value function.

The MPC of weights :math:`(S, \\alpha)`, horizon :math:`N` and step :math:`\\Delta t`
minimises, from :math:`x_0`, :math:`\\sum_{k=0}^{N-1} \\alpha \\lVert f_k \\rVert^2 +
e_{k+1}^T S e_{k+1}` with no terminal cost. Unconstrained and on the SRB linearised
at the nominal stance (:meth:`invopt.models.SRBModel.linearise`, model coordinates
:math:`e = (\\Theta, r, L, P) - x_d`, stage weight :math:`H = T^T S T`), discretised
exactly (zero-order hold: :math:`A_d = e^{A \\Delta t}`, :math:`B_d = \\int_0^{\\Delta t}
e^{A s} ds\\, B`), its value is :math:`V_N(e) = e^T P_N e` from the backward recursion

.. math::

    P_0 = 0 ,\\qquad M_k = H + P_k ,\\qquad
    P_{k+1} = A_d^T M_k A_d - A_d^T M_k B_d (\\alpha I + B_d^T M_k B_d)^{-1}
    B_d^T M_k A_d .

As a Q function in the sense of theory.md (reward per unit time, :math:`Q = -V`): the
per-step costs are :math:`\\Delta t` times the rates :math:`S / \\Delta t`,
:math:`\\alpha / \\Delta t`, so :math:`Q(e) = -e^T P_N e` with the force weight
:math:`H_F = (\\alpha / \\Delta t) I`; its momentum-gradient maximiser
:math:`f = H_F^{-1} B^T (g - P_{N,p} e)` is the Q-gradient controller's
(:mod:`controllers.qgradient`). For :math:`N \\to \\infty`, :math:`\\Delta t \\to 0`
this is the undiscounted CARE of the same weights (``controllers.qgradient.care_q_function``
with ``tau=None``); a finite :math:`N` replaces that function's discount heuristic by the
MPC's own horizon. The affine term :math:`g_z = m g H_F / (4 c)` (:math:`c` the mean
stance fraction) makes the unconstrained maximiser carry the weight at zero error.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from invopt.models import SRBModel

__all__ = ["RecedingHorizonQ", "q_function_of", "receding_horizon_q", "riccati_steps", "zoh"]


@dataclasses.dataclass(frozen=True, eq=False)
class RecedingHorizonQ:
    """The N-step value function as a Q function (module docstring).

    Attributes
    ----------
    P : ndarray (12, 12)
        :math:`P_N`, model coordinates.
    g : ndarray (6,)
        Affine momentum term.
    H_F : ndarray (12, 12)
        Force weight per unit time, :math:`(\\alpha / \\Delta t) I`.
    K : ndarray (12, 12)
        The unconstrained first-step gain, :math:`f_0 = -K e`.
    model : SRBModel
    """

    P: np.ndarray
    g: np.ndarray
    H_F: np.ndarray
    K: np.ndarray
    model: SRBModel


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of :math:`\\dot x = A x + B u`."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def riccati_steps(Ad: np.ndarray, Bd: np.ndarray, H: np.ndarray, alpha: float,
                  steps: int) -> tuple[np.ndarray, np.ndarray]:
    """:math:`P_N` of the recursion of the module docstring and the first-step gain."""
    P = np.zeros_like(H)
    K = np.zeros((Bd.shape[1], Ad.shape[0]))
    R = alpha * np.eye(Bd.shape[1])
    for _ in range(steps):
        M = H + P
        BM = Bd.T @ M
        K = np.linalg.solve(R + BM @ Bd, BM @ Ad)
        P = Ad.T @ M @ Ad - (BM @ Ad).T @ K
        P = 0.5 * (P + P.T)
    return P, K


def receding_horizon_q(model: SRBModel, state_weights: np.ndarray, force_weight: float,
                       horizon: int, dt: float, r: np.ndarray,
                       stance: np.ndarray) -> RecedingHorizonQ:
    """The Q function of an MPC class member (module docstring).

    Parameters
    ----------
    model : SRBModel
    state_weights : ndarray (12,)
        Diagonal :math:`S`, MPC order.
    force_weight : float
        :math:`\\alpha` (on the same scale as ``state_weights``).
    horizon : int
    dt : float
        MPC step, s.
    r : ndarray (4, 3)
        Nominal lever arms foot - CoM, heading frame, m.
    stance : ndarray (4,)
        Mean stance fraction of each foot.
    """
    from invopt.rotations import GRAVITY

    lm = model.linearise(np.asarray(r, float), np.asarray(stance, float))
    H = lm.T.T @ np.diag(np.asarray(state_weights, float)) @ lm.T
    Ad, Bd = zoh(lm.A, lm.B, dt)
    P, K = riccati_steps(Ad, Bd, H, float(force_weight), int(horizon))
    h_f = float(force_weight) / dt
    g = np.zeros(6)
    c = float(np.mean(stance)) if np.mean(stance) > 0 else 1.0
    g[5] = model.mass * GRAVITY * h_f / (4.0 * c)
    return RecedingHorizonQ(P, g, h_f * np.eye(lm.B.shape[1]), K, model)


def q_function_of(inputs: Any, theta: np.ndarray, horizon: int, dt: float) -> RecedingHorizonQ:
    """:func:`receding_horizon_q` of fitted weights ``theta`` (13: state weights, force
    weight) on the nominal stance of ``inputs`` (:class:`invopt.inverse.mpc_inputs.MPCInputs`):
    lever arms and world inertia rotated into the heading frame and averaged over the
    solves, the mean stance fraction of each foot."""
    yaw = np.asarray(inputs.yaw, float)
    c, s = np.cos(yaw), np.sin(yaw)
    Rt = np.zeros((yaw.size, 3, 3))  # R_z(yaw)^T
    Rt[:, 0, 0], Rt[:, 0, 1], Rt[:, 1, 0], Rt[:, 1, 1], Rt[:, 2, 2] = c, s, -s, c, 1.0
    r = np.einsum("sij,sfj->sfi", Rt, inputs.r).mean(axis=0)
    I_b = np.einsum("sij,sjk,slk->sil", Rt, inputs.inertia_w, Rt).mean(axis=0)
    model = SRBModel(float(inputs.mass), 0.5 * (I_b + I_b.T), np.zeros(3))
    stance = np.asarray(inputs.contacts[:, 0, :], float).mean(axis=0)
    return receding_horizon_q(model, theta[:12], float(theta[12]), horizon, dt, r, stance)
