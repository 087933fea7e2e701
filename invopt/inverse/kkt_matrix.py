"""The KKT matrix of one logged MPC solve and its additive sufficient statistics.

The pieces of :mod:`invopt.inverse.kkt` that its refinement
(:mod:`invopt.inverse.kkt_refine`) and the MPC fit's start point
(:func:`invopt.inverse.mpc_fit.kkt_start`) share, in a module of their own so that none of
the three imports another in a cycle. The theory is in :mod:`invopt.inverse.kkt`.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from invopt.errors import ShapeError
from invopt.robot_data import MPC_STATE_NAMES

__all__ = ["KKT_TERMS", "N_STATE", "N_W", "KKTPlan", "KKTStatistics", "kkt_matrix"]

#: Term names of the MPC weights, in MIT's state order, then the force weight.
KKT_TERMS = (*MPC_STATE_NAMES, "force")
N_W = 12
N_STATE = 13


class KKTPlan(Protocol):
    """What one logged MPC solve must provide (e.g. a rebuilt ``StanceQP``).

    ``A_qp`` (13 N, 13), ``B_qp`` (13 N, 12 N), ``x0`` (13,), ``X_ref`` (N, 12),
    ``columns`` (n,) indices of the decision variables in the full force
    vector, ``C`` (r, n) inequality rows :math:`C U \\le 0`, ``lb``, ``ub`` (n,)
    bounds (infinite or :math:`\\pm 10^{30}` where there is none), ``horizon``.
    """

    A_qp: np.ndarray
    B_qp: np.ndarray
    x0: np.ndarray
    X_ref: np.ndarray
    columns: np.ndarray
    C: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    horizon: int


_BIG = 1e20


def kkt_matrix(plan: KKTPlan, u: np.ndarray, active_tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The linear map :math:`D_i` and the active constraint normals :math:`G_a`.

    Parameters
    ----------
    plan : KKTPlan
        The QP data of one solve.
    u : ndarray (n,)
        The logged solution (stance-reduced variables).
    active_tol : float
        A row is active when its slack is at most ``active_tol`` (in the units
        of the constraint, N).

    Returns
    -------
    D : ndarray (n, 13)
        Gradient of the Lagrangian's cost part with respect to :math:`\\theta`.
    Ga : ndarray (a, n)
        Outward normals of the active rows (multipliers :math:`\\ge 0`).
    """
    u = np.asarray(u, float)
    n = plan.columns.size
    if u.shape != (n,):
        raise ShapeError(f"expected ({n},) for the plan's forces U, found {u.shape}")
    N = plan.horizon
    B = plan.B_qp[:, plan.columns]
    X = plan.A_qp @ plan.x0 + B @ u
    ref = np.hstack([plan.X_ref, np.zeros((N, 1))]).reshape(-1)
    e = (X - ref).reshape(N, N_STATE)[:, :N_W]  # (N, 12)
    Bw = B.reshape(N, N_STATE, n)[:, :N_W, :]  # (N, 12, n)
    D = np.empty((n, N_W + 1))
    D[:, :N_W] = 2.0 * np.einsum("kjn,kj->nj", Bw, e)
    D[:, N_W] = 2.0 * u
    rows = []
    if plan.C.size:
        slack = -(plan.C @ u)
        rows.append(plan.C[slack <= active_tol])
    eye = np.eye(n)
    up = (plan.ub < _BIG) & (plan.ub - u <= active_tol)
    lo = (plan.lb > -_BIG) & (u - plan.lb <= active_tol)
    rows += [eye[up], -eye[lo]]
    return D, np.vstack(rows) if rows else np.zeros((0, n))


def _project_out(D: np.ndarray, Ga: np.ndarray) -> np.ndarray:
    """:math:`P D` with :math:`P` the projector onto the complement of ``range(Ga.T)``."""
    if Ga.shape[0] == 0:
        return D
    Q, s, _ = np.linalg.svd(Ga.T, full_matrices=False)
    Q = Q[:, s > 1e-12 * max(s.max(), 1.0)]
    return D - Q @ (Q.T @ D)


@dataclasses.dataclass
class KKTStatistics:
    """Additive sufficient statistics of the inverse KKT fit.

    Attributes
    ----------
    sigma : ndarray (13, 13)
        :math:`\\sum_i D_i^T P_i D_i`.
    gram : ndarray (13, 13)
        :math:`\\sum_i D_i^T D_i` (scale of the residual, for relative figures).
    n_solves : int
        Number of solves accumulated.
    n_active : int
        Number of active rows found.
    """

    sigma: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((13, 13)))
    gram: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((13, 13)))
    n_solves: int = 0
    n_active: int = 0

    def add(self, D: np.ndarray, Ga: np.ndarray) -> None:
        """Accumulate one solve."""
        PD = _project_out(D, Ga)
        self.sigma += PD.T @ PD
        self.gram += D.T @ D
        self.n_solves += 1
        self.n_active += Ga.shape[0]

    def __add__(self, other: KKTStatistics) -> KKTStatistics:
        return KKTStatistics(
            self.sigma + other.sigma,
            self.gram + other.gram,
            self.n_solves + other.n_solves,
            self.n_active + other.n_active,
        )
