"""The stance-reduced condensed QP of MIT's convex MPC, and its solvers.

With :math:`X = A_{qp} x_0 + B_{qp} U`, state weights
:math:`S = \\mathrm{blkdiag}(\\mathrm{diag}(Q, 0), \\dots)` (no weight on the gravity
state) and force weight :math:`\\alpha`, the MPC solves

.. math::

    \\min_U \\; (X - X_{ref})^T S (X - X_{ref}) + \\alpha \\lVert U \\rVert^2
    \\quad \\text{s.t.} \\quad |f_x|, |f_y| \\le \\mu f_z ,\\; 0 \\le f_z \\le f_{max}

over the force variables of the feet in stance at each step only (swing-foot
forces are zero and their columns are removed). In the solver's form
:math:`\\min \\tfrac12 U^T H U + g^T U`:

.. math::

    H = 2 (B_{qp}^T S B_{qp} + \\alpha I) ,\\qquad
    g = 2 B_{qp}^T S (A_{qp} x_0 - X_{ref}) ,

constant :math:`c = (A_{qp} x_0 - X_{ref})^T S (A_{qp} x_0 - X_{ref})`, so the
cost equals :math:`\\tfrac12 U^T H U + g^T U + c`. Constraints: simple bounds
:math:`0 \\le f_z \\le f_{max}` and four pyramid rows :math:`C U \\le 0` per foot.
KKT (DAQP's sign convention, one multiplier per bound and row):
:math:`H U + g + \\lambda_b + C^T \\lambda_C = 0`, :math:`\\lambda \\ge 0` on active
upper bounds and rows, :math:`\\le 0` on active lower bounds.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import numpy as np

from controllers.mpc.srb import N_STATE, condensed, discrete_srb

__all__ = ["SOLVERS", "QPSolution", "StanceQP", "build_qp", "solve_qp"]

SOLVERS = ("daqp", "osqp", "clarabel")
Solver = Literal["daqp", "osqp", "clarabel"]
_INF = 1e30


@dataclasses.dataclass
class StanceQP:
    """One MPC problem in condensed, stance-reduced form.

    Attributes
    ----------
    H, g, c : ndarray (n, n), ndarray (n,), float
        Cost :math:`\\tfrac12 U^T H U + g^T U + c`.
    C : ndarray (4 n_f, n)
        Friction-pyramid rows, :math:`C U \\le 0`.
    lb, ub : ndarray (n,)
        Variable bounds (:math:`\\pm 10^{30}` on tangential components).
    columns : ndarray (n,) of int
        Index of each variable in the full force vector ``(N, 4, 3)`` flattened.
    A_qp, B_qp : ndarray
        Condensed prediction matrices (full, 12 N columns).
    x0, X_ref : ndarray (13,), (N, 12)
        Initial state and reference.
    horizon : int
    """

    H: np.ndarray
    g: np.ndarray
    c: float
    C: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    columns: np.ndarray
    A_qp: np.ndarray
    B_qp: np.ndarray
    x0: np.ndarray
    X_ref: np.ndarray
    horizon: int

    @property
    def n(self) -> int:
        """Number of force variables."""
        return self.columns.size

    def expand(self, u: np.ndarray) -> np.ndarray:
        """Full plan ``(N, 4, 3)`` from the reduced variables (zeros on swing feet)."""
        full = np.zeros(self.horizon * 12)
        full[self.columns] = u
        return full.reshape(self.horizon, 4, 3)

    def predict(self, u: np.ndarray) -> np.ndarray:
        """Predicted states :math:`X`, shape ``(N, 13)``."""
        X = self.A_qp @ self.x0 + self.B_qp[:, self.columns] @ u
        return X.reshape(self.horizon, N_STATE)

    def objective(self, u: np.ndarray) -> float:
        """Cost :math:`\\tfrac12 u^T H u + g^T u + c` (the MPC's full objective)."""
        return float(0.5 * u @ self.H @ u + self.g @ u + self.c)


@dataclasses.dataclass
class QPSolution:
    """Result of :func:`solve_qp`: ``u`` (n,), ``status`` (1 solved, < 0 failed), multipliers."""

    u: np.ndarray
    status: int
    message: str
    lam: np.ndarray | None = None


def build_qp(
    x0: np.ndarray,
    X_ref: np.ndarray,
    contacts: np.ndarray,
    mass: float,
    inertia_w: np.ndarray,
    r: np.ndarray,
    yaw: float,
    dt: float,
    weights: np.ndarray,
    alpha: float,
    mu: float,
    f_max: float,
) -> StanceQP:
    """Build the condensed stance-reduced QP (see the module docstring).

    Parameters
    ----------
    x0 : ndarray (13,)
        Initial state (MIT order, last entry the gravity state).
    X_ref : ndarray (N, 12)
        Reference of steps 1..N (without the gravity state).
    contacts : ndarray (N, 4) of bool
        Stance schedule.
    mass, inertia_w, r, yaw, dt
        SRB model pieces (:func:`controllers.mpc.srb.discrete_srb`).
    weights : ndarray (12,)
        Diagonal state weights :math:`Q`.
    alpha, mu, f_max : float
        Force weight, friction coefficient, normal-force limit (N).
    """
    N = X_ref.shape[0]
    Ad, Bd = discrete_srb(mass, inertia_w, r, yaw, dt)
    A_qp, B_qp = condensed(Ad, Bd, N)
    cols = np.flatnonzero(np.repeat(np.asarray(contacts, bool).reshape(-1), 3))
    sw = np.sqrt(np.tile(np.append(weights, 0.0), N))
    Bs = sw[:, None] * B_qp[:, cols]
    ref = np.hstack([X_ref, np.zeros((N, 1))]).reshape(-1)
    e = sw * (A_qp @ x0 - ref)
    n = cols.size
    H = 2.0 * (Bs.T @ Bs)
    H[np.diag_indices(n)] += 2.0 * alpha
    g = 2.0 * Bs.T @ e
    C, lb, ub = _constraints(n // 3, float(mu), float(f_max))
    return StanceQP(H, g, float(e @ e), C, lb, ub, cols, A_qp, B_qp, np.asarray(x0, float),
                    np.asarray(X_ref, float), N)


@functools.lru_cache(maxsize=256)
def _constraints(n_f: int, mu: float, f_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pyramid = np.array([[1.0, 0, -mu], [-1.0, 0, -mu], [0, 1.0, -mu], [0, -1.0, -mu]])
    out = (np.kron(np.eye(n_f), pyramid), np.tile([-_INF, -_INF, 0.0], n_f),
           np.tile([_INF, _INF, f_max], n_f))
    return out  # shared between calls: never modified in place


def solve_qp(qp: StanceQP, solver: Solver = "daqp", tol: float = 1e-10) -> QPSolution:
    """Solve ``qp`` with DAQP (dense dual active set), OSQP (ADMM) or Clarabel (IPM).

    A problem without stance feet has the trivial solution ``u = []`` (status 1).
    """
    if qp.n == 0:
        return QPSolution(np.zeros(0), 1, "no stance foot", np.zeros(0))
    if solver == "daqp":
        return _solve_daqp(qp, tol)
    if solver == "osqp":
        return _solve_osqp(qp, tol)
    if solver == "clarabel":
        return _solve_clarabel(qp, tol)
    from invopt.errors import UnknownNameError

    raise UnknownNameError("QP solver", solver, SOLVERS)


def _solve_daqp(qp: StanceQP, tol: float) -> QPSolution:
    import daqp

    m = qp.C.shape[0]
    bu = np.concatenate([qp.ub, np.zeros(m)])
    bl = np.concatenate([qp.lb, np.full(m, -_INF)])
    x, _, flag, info = daqp.solve(qp.H, qp.g, qp.C.copy(), bu, bl, primal_tol=tol)
    status = 1 if flag in (1, 2) else int(flag) if flag < 0 else -100 - int(flag)
    return QPSolution(np.asarray(x, float), status, f"daqp exitflag {flag}", info.get("lam"))


def _stacked(qp: StanceQP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    z = np.arange(2, qp.n, 3)
    Ab = np.zeros((z.size, qp.n))
    Ab[np.arange(z.size), z] = 1.0
    A = np.vstack([qp.C, Ab])
    lo = np.concatenate([np.full(qp.C.shape[0], -np.inf), np.zeros(z.size)])
    hi = np.concatenate([np.zeros(qp.C.shape[0]), qp.ub[z]])
    return A, lo, hi


def _solve_osqp(qp: StanceQP, tol: float) -> QPSolution:
    import osqp
    import scipy.sparse as sp

    A, lo, hi = _stacked(qp)
    prob = osqp.OSQP()
    prob.setup(sp.csc_matrix(np.triu(qp.H)), qp.g, sp.csc_matrix(A), lo, hi, verbose=False,
               eps_abs=tol, eps_rel=tol, polishing=True, max_iter=20000)
    res = prob.solve(raise_error=False)  # status mapped below
    ok = res.info.status_val in (1, 2)
    return QPSolution(np.asarray(res.x, float), 1 if ok else -abs(int(res.info.status_val)),
                      f"osqp {res.info.status}", None)


def _solve_clarabel(qp: StanceQP, tol: float) -> QPSolution:
    import clarabel
    import scipy.sparse as sp

    A, lo, hi = _stacked(qp)
    # Clarabel form: A x + s = b, s >= 0  <=>  A x <= hi and -A x <= -lo (finite rows only).
    fin = np.isfinite(lo)
    Acl = sp.csc_matrix(np.vstack([A, -A[fin]]))
    b = np.concatenate([hi, -lo[fin]])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    solver = clarabel.DefaultSolver(sp.csc_matrix(np.triu(qp.H)), qp.g, Acl, b,
                                    [clarabel.NonnegativeConeT(b.size)], settings)
    sol = solver.solve()
    ok = str(sol.status) in ("Solved", "AlmostSolved")
    return QPSolution(np.asarray(sol.x, float), 1 if ok else -1, f"clarabel {sol.status}", None)
