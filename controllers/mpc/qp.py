"""Solvers of the convex MPC's QP (:class:`invopt.mpc_qp.StanceQP`): DAQP, OSQP, Clarabel.

DAQP is the default, chosen by measurement (``bench/mpc.py``). See
:mod:`invopt.mpc_qp` for the problem and the KKT sign convention.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from invopt.mpc_qp import _INF, StanceQP

__all__ = ["SOLVERS", "QPSolution", "solve_qp"]

SOLVERS = ("daqp", "osqp", "clarabel")
Solver = Literal["daqp", "osqp", "clarabel"]


@dataclasses.dataclass
class QPSolution:
    """Result of :func:`solve_qp`: ``u`` (n,), ``status`` (1 solved, < 0 failed), multipliers."""

    u: np.ndarray
    status: int
    message: str
    lam: np.ndarray | None = None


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


_DAQP_BOUNDS: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}


def _daqp_bounds(qp: StanceQP) -> tuple[np.ndarray, np.ndarray]:
    """DAQP's stacked upper and lower bounds (variables, then the rows of ``C``); kept per
    bound arrays when they are :func:`invopt.mpc_qp.build_qp`'s shared read-only ones."""
    entry = _DAQP_BOUNDS.get(id(qp.ub))
    if entry is not None and entry[0] is qp.ub and entry[1] is qp.lb:
        return entry[2], entry[3]
    m = qp.C.shape[0]
    bu = np.concatenate([qp.ub, np.zeros(m)])
    bl = np.concatenate([qp.lb, np.full(m, -_INF)])
    if not (qp.ub.flags.writeable or qp.lb.flags.writeable):
        if len(_DAQP_BOUNDS) > 256:
            _DAQP_BOUNDS.clear()
        _DAQP_BOUNDS[id(qp.ub)] = (qp.ub, qp.lb, bu, bl)
    return bu, bl


def _solve_daqp(qp: StanceQP, tol: float) -> QPSolution:
    import daqp

    bu, bl = _daqp_bounds(qp)
    x, _, flag, info = daqp.solve(qp.H, qp.g, qp.C.copy(), bu.copy(), bl.copy(),
                                  primal_tol=tol)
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
