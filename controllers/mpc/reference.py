"""A straightforward cvxpy + Clarabel formulation of the MPC problem (test and bench oracle).

Independent of the condensed, stance-reduced form of :mod:`controllers.mpc.qp`:
states are decision variables tied by the dynamics as equality constraints,
all twelve force components of every step are variables, and swing-foot forces
are constrained to zero:

.. math::

    \\min_{x, f} \\sum_{k=1}^{N} \\lVert x_k - x_{ref,k} \\rVert_Q^2 + \\alpha \\sum_{k=0}^{N-1}
    \\lVert f_k \\rVert^2 \\quad \\text{s.t.}\\quad x_{k+1} = A_d x_k + B_d f_k ,\\;
    |f_{x}|, |f_{y}| \\le \\mu f_{z} ,\\; 0 \\le f_{z} \\le c_{ik} f_{max} ,\\;
    f_{ik} = 0 \\text{ if } c_{ik} = 0 .
"""

from __future__ import annotations

import numpy as np

__all__ = ["solve_reference"]


def solve_reference(
    x0: np.ndarray,
    X_ref: np.ndarray,
    contacts: np.ndarray,
    Ad: np.ndarray,
    Bd: np.ndarray,
    weights: np.ndarray,
    alpha: float,
    mu: float,
    f_max: float,
) -> tuple[np.ndarray, float]:
    """Solve the MPC problem with cvxpy + Clarabel.

    Returns
    -------
    forces : ndarray (N, 4, 3)
        Optimal forces, N.
    objective : float
        Optimal cost (same definition as :meth:`StanceQP.objective`).
    """
    import cvxpy as cp

    N = X_ref.shape[0]
    x = cp.Variable((N + 1, 13))
    f = cp.Variable((N, 12))
    Q = np.append(np.asarray(weights, float), 0.0)
    ref = np.hstack([X_ref, np.full((N, 1), 0.0)])
    cons = [x[0] == x0]
    cost = 0
    for k in range(N):
        cons.append(x[k + 1] == Ad @ x[k] + Bd @ f[k])
        cost += cp.sum(cp.multiply(Q, cp.square(x[k + 1] - ref[k]))) + alpha * cp.sum_squares(f[k])
        for i in range(4):
            fx, fy, fz = f[k, 3 * i], f[k, 3 * i + 1], f[k, 3 * i + 2]
            if contacts[k, i]:
                cons += [cp.abs(fx) <= mu * fz, cp.abs(fy) <= mu * fz, fz >= 0, fz <= f_max]
            else:
                cons.append(f[k, 3 * i : 3 * i + 3] == 0)
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    if f.value is None:
        from invopt.errors import InfeasibleFitError

        raise InfeasibleFitError(f"reference MPC problem not solved: cvxpy status {prob.status}")
    return np.asarray(f.value).reshape(N, 4, 3), float(prob.value)
