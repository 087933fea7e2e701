"""A straightforward cvxpy + Clarabel formulation of the MPC problem (test and bench oracle).

Independent of the condensed, stance-reduced form of :mod:`invopt.mpc_qp`:
states are decision variables tied by the dynamics as equality constraints,
all twelve force components of every step are variables, and a swing foot's
normal-force bound is zero (which, with the pyramid, zeroes its force):

.. math::

    \\min_{x, f} \\sum_{k=1}^{N} \\lVert x_k - x_{ref,k} \\rVert_Q^2 + \\alpha \\sum_{k=0}^{N-1}
    \\lVert f_k \\rVert^2 \\quad \\text{s.t.}\\quad x_0 \\text{ given},\\;
    x_{k+1} = A_d x_k + B_d f_k ,\\;
    |f_{x}|, |f_{y}| \\le \\mu f_{z} ,\\; 0 \\le f_{z} \\le c_{ik} f_{max} .

The problem is built once with ``cvxpy.Parameter`` s (DPP) and re-solved.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ReferenceMPC"]


class ReferenceMPC:
    """cvxpy model of the MPC problem, built once for a horizon and weights.

    Parameters
    ----------
    horizon : int
    weights : ndarray (12,)
        Diagonal state weights :math:`Q`.
    alpha, mu : float
        Force weight and friction coefficient.
    """

    def __init__(self, horizon: int, weights: np.ndarray, alpha: float, mu: float) -> None:
        import cvxpy as cp

        N = horizon
        self.N = N
        self.x0 = cp.Parameter(13)
        self.ref = cp.Parameter((N, 13))
        self.Ad = cp.Parameter((13, 13))
        self.Bd = cp.Parameter((13, 12))
        self.fz_max = cp.Parameter((N, 4), nonneg=True)
        x = cp.Variable((N + 1, 13))
        self.f = cp.Variable((N, 12))
        q = np.sqrt(np.append(np.asarray(weights, float), 0.0))
        cost = 0
        cons = [x[0] == self.x0]
        for k in range(N):
            fk = self.f[k]
            cons.append(x[k + 1] == self.Ad @ x[k] + self.Bd @ fk)
            cost += cp.sum_squares(cp.multiply(q, x[k + 1] - self.ref[k]))
            cost += alpha * cp.sum_squares(fk)
            fx, fy, fz = fk[0::3], fk[1::3], fk[2::3]
            cons += [cp.abs(fx) <= mu * fz, cp.abs(fy) <= mu * fz, fz >= 0,
                     fz <= self.fz_max[k]]
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        self._cp = cp

    def solve(self, x0: np.ndarray, X_ref: np.ndarray, contacts: np.ndarray, Ad: np.ndarray,
              Bd: np.ndarray, f_max: float, tol: float = 1e-10) -> tuple[np.ndarray, float]:
        """Solve with Clarabel; return the forces ``(N, 4, 3)`` and the optimal cost.

        Raises
        ------
        InfeasibleFitError
            If Clarabel does not return a solution.
        """
        self.x0.value = np.asarray(x0, float)
        self.ref.value = np.hstack([X_ref, np.zeros((self.N, 1))])
        self.Ad.value, self.Bd.value = Ad, Bd
        self.fz_max.value = np.asarray(contacts, float) * f_max
        self.problem.solve(solver=self._cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol,
                           tol_feas=tol)
        if self.f.value is None:
            from invopt.errors import InfeasibleFitError

            raise InfeasibleFitError(
                f"reference MPC problem not solved: cvxpy status {self.problem.status}; "
                "check the inputs for NaN or a non-positive f_max")
        return np.asarray(self.f.value).reshape(self.N, 4, 3), float(self.problem.value)
