"""First-step output error of the MPC class: re-solved first-step forces and their Jacobian.

For state weights :math:`w \\in \\mathbb{R}^{12}_{\\ge 0}` and the force weight fixed at
one (the QP's solution depends on :math:`(w, \\alpha)` only through :math:`w / \\alpha`),
each solve :math:`i` of :class:`~invopt.inverse.mpc_inputs.MPCInputs` is rebuilt as the
condensed stance-reduced QP of :mod:`invopt.mpc_qp` and solved by DAQP (the controller's
solver); its first-step forces :math:`u^\\star_{0,i}(w)` are compared with the applied
ones, :math:`\\rho_i(w) = f_i - u^\\star_{0,i}(w)` on the feet in stance at the solve.

Jacobian by the implicit function theorem on DAQP's active set :math:`G_a` (the rows
with non-zero multipliers), :math:`Z` a basis of its null space:

.. math::

    \\frac{\\partial U^\\star}{\\partial w_j} = -Z (Z^T H Z)^{-1} Z^T
    \\frac{\\partial (H U + g)}{\\partial w_j}\\Big|_{U^\\star} ,\\qquad
    \\frac{\\partial (H U + g)}{\\partial w_j} = 2 \\sum_k B_{kj}^T e_{kj} ,

with :math:`e = A_{qp} x_0 + B_{qp} U^\\star - X_{ref}` and :math:`B_{kj}` the row of
state :math:`j` at step :math:`k` of the stance columns of :math:`B_{qp}` (the same
matrix :math:`D` as in the inverse KKT fit, :mod:`invopt.inverse.kkt`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from invopt.inverse.mpc_inputs import MPCInputs
from invopt.mpc_qp import _INF, StanceQP, build_qp

__all__ = ["FirstStep", "Solution", "daqp_solve", "solve_stance_qp"]

N_W = 12


@dataclasses.dataclass
class Solution:
    """One re-solved QP: the problem, its solution, the multipliers (DAQP's convention;
    zeros when the unconstrained minimiser is feasible) and the Cholesky factor of H."""

    qp: StanceQP
    u: np.ndarray
    lam: np.ndarray
    status: int
    chol: np.ndarray | None = None


def solve_stance_qp(qp: StanceQP, tol: float = 1e-10,
                    feasibility_tol: float = 1e-9) -> Solution:
    """The QP's solution: the unconstrained minimiser :math:`-H^{-1} g` when it satisfies
    every bound and pyramid row (to ``feasibility_tol`` N; most MPC solves), else DAQP."""
    from scipy.linalg import solve_triangular

    L = np.linalg.cholesky(qp.H)
    u = -solve_triangular(L, solve_triangular(L, qp.g, lower=True), lower=True, trans="T")
    ok = (np.all(qp.C @ u <= feasibility_tol) and np.all(u <= qp.ub + feasibility_tol)
          and np.all(u >= qp.lb - feasibility_tol))
    if ok:
        return Solution(qp, u, np.zeros(qp.n + qp.C.shape[0]), 1, L)
    u, lam, status = daqp_solve(qp, tol)
    return Solution(qp, u, lam, status, L)


def daqp_solve(qp: StanceQP, tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray, int]:
    """Solve ``qp`` with DAQP (bounds, then the pyramid rows); ``(u, lam, status)``.

    ``lam`` has one multiplier per bound and row (DAQP's sign convention); status 1
    solved, < 0 a DAQP failure.
    """
    import daqp

    m = qp.C.shape[0]
    bu = np.concatenate([qp.ub, np.zeros(m)])
    bl = np.concatenate([qp.lb, np.full(m, -_INF)])
    x, _, flag, info = daqp.solve(qp.H, qp.g, np.array(qp.C), bu, bl, primal_tol=tol)
    status = 1 if flag in (1, 2) else (int(flag) if flag < 0 else -100 - int(flag))
    lam = np.asarray(info.get("lam", np.zeros(qp.n + m)), float)
    return np.asarray(x, float), lam, status


class FirstStep:
    """The first-step output-error problem of a set of MPC solves.

    The solves whose unconstrained minimiser is feasible (most) are done in one compiled
    call (:func:`invopt.inverse.mpc_kernel.first_step_batch`), the others by DAQP with the
    active-set sensitivity.

    Parameters
    ----------
    inputs : MPCInputs
    tol : float
        DAQP's primal tolerance.

    Attributes
    ----------
    y : ndarray (m,)
        Applied forces on the stance feet of every solve, concatenated.
    blocks : ndarray (m,) of int
        Solve index of each entry of ``y``.
    n_solves : int
        QPs solved so far; ``n_daqp`` of them by DAQP.
    """

    def __init__(self, inputs: MPCInputs, tol: float = 1e-10) -> None:
        from invopt.mpc_qp import _stance_columns

        self.inputs, self.tol = inputs, tol
        S = len(inputs)
        self.mask = np.repeat(inputs.contacts[:, 0, :], 3, axis=1)  # (S, 12)
        self.y = inputs.targets.reshape(S, 12)[self.mask]
        self.blocks = np.nonzero(self.mask)[0]
        cols = [_stance_columns(np.ascontiguousarray(c, bool).tobytes())
                for c in inputs.contacts]
        self.counts = np.array([c.size for c in cols], np.int64)
        self.cols = np.zeros((S, max(int(self.counts.max(initial=0)), 1)), np.int64)
        for i, c in enumerate(cols):
            self.cols[i, :c.size] = c
        self.cols.flags.writeable = False  # as the forward MPC's columns (see _batch)
        self._cache: dict[bool, tuple[bytes, np.ndarray, np.ndarray]] = {}
        self.n_solves = 0
        self.n_daqp = 0

    @property
    def m(self) -> int:
        """Number of residuals."""
        return int(self.y.size)

    def build(self, i: int, w: np.ndarray, alpha: float = 1.0) -> StanceQP:
        """The QP of solve ``i`` for state weights ``w`` and force weight ``alpha``."""
        s = self.inputs
        return build_qp(s.x0[i], s.X_ref[i], s.contacts[i], s.mass, s.inertia_w[i], s.r[i],
                        float(s.yaw[i]), s.dt, w, alpha, s.mu, s.f_max, full=False)

    def _batch(self, w: np.ndarray, jac: bool) -> tuple[np.ndarray, np.ndarray]:
        """First-step forces (S, 12) and, with ``jac``, their sensitivities (S, 12, 12)."""
        from invopt.inverse.mpc_kernel import first_step_batch

        w = np.ascontiguousarray(np.maximum(w, 0.0), float)
        key = w.tobytes()
        hit = self._cache.get(jac) or (self._cache.get(True) if not jac else None)
        if hit is not None and hit[0] == key:
            return hit[1], hit[2]
        s = self.inputs
        sw = np.sqrt(np.append(w, 0.0))
        sw.flags.writeable = False  # the forward MPC's argument types: the kernel it calls
        # (mpc_qp_kernel.stance_qp) then compiles once for both, not once for each
        u0, ok, du0 = first_step_batch(s.x0, s.X_ref, self.cols, self.counts, float(s.mass),
                                       s.inertia_w, s.r, s.yaw, float(s.dt), sw, float(s.mu),
                                       float(s.f_max), 1e-9, jac)
        for i in np.flatnonzero(~ok & (self.counts > 0)):
            qp = self.build(i, w)
            sol = Solution(qp, *daqp_solve(qp, self.tol))
            first = sol.qp.columns < 12
            u0[i] = 0.0
            u0[i, sol.qp.columns[first]] = sol.u[first]
            if jac:
                du0[i] = 0.0
                du0[i, sol.qp.columns[first]] = _sensitivity(sol)[first]
            self.n_daqp += 1
        self.n_solves += len(s)
        self._cache[jac] = (key, u0, du0)
        return u0, du0

    def first_step(self, w: np.ndarray) -> np.ndarray:
        """Re-solved first-step forces on the stance feet, concatenated like ``y``."""
        return self._batch(w, False)[0][self.mask]

    def solved(self, w: np.ndarray) -> np.ndarray:
        """:meth:`first_step` one QP at a time (:func:`solve_stance_qp`: the forward MPC's
        compiled QP builder, then the unconstrained minimiser or DAQP): the same forces to
        round-off, without compiling the batch kernel, for a single evaluation (the
        held-out check of a fit that did not need the kernel)."""
        s = self.inputs
        u0 = np.zeros((len(s), 12))
        for i in np.flatnonzero(self.counts > 0):
            sol = solve_stance_qp(self.build(i, w), self.tol)
            first = sol.qp.columns < 12
            u0[i, sol.qp.columns[first]] = sol.u[first]
        self.n_solves += len(s)
        return u0[self.mask]

    def residuals(self, w: np.ndarray) -> np.ndarray:
        """:math:`\\rho(w) = y - u_0^\\star(w)`."""
        return self.y - self.first_step(w)

    def jacobian(self, w: np.ndarray) -> np.ndarray:
        """:math:`\\partial \\rho / \\partial w`, (m, 12) (module docstring)."""
        return -self._batch(w, True)[1][self.mask]

    def predict(self, w: np.ndarray) -> np.ndarray:
        """Re-solved first-step forces of every solve, (S, 4, 3) (zero on swing feet)."""
        return self._batch(w, False)[0].reshape(-1, 4, 3).copy()

    def lag_correlation(self, r: np.ndarray) -> float:
        """Correlation of the residuals ``r`` of consecutive solves (components in stance at
        both): about 0 for measurement noise, near 1 for a systematic misfit."""
        R = np.zeros(self.mask.shape)
        R[self.mask] = r
        both = self.mask[1:] & self.mask[:-1]
        a, b = R[1:][both], R[:-1][both]
        den = float(np.sqrt(np.sum(a * a) * np.sum(b * b)))
        return float(np.sum(a * b) / den) if den > 0 else 0.0


def cost_gradient(qp: StanceQP, u: np.ndarray) -> np.ndarray:
    """:math:`D = \\partial (H U + g) / \\partial w`, (n, 12), at ``u`` (module docstring)."""
    N, n = qp.horizon, qp.n
    ref = np.zeros((N, 13))
    ref[:, :12] = qp.X_ref
    e = (qp._free + qp._B_c @ u - ref.reshape(-1)).reshape(N, 13)[:, :N_W]
    Bw = qp._B_c.reshape(N, 13, n)[:, :N_W, :]
    return 2.0 * np.einsum("kjn,kj->nj", Bw, e)


def _active_rows(qp: StanceQP, lam: np.ndarray) -> np.ndarray:
    """Normals of the rows DAQP holds active (non-zero multipliers), (a, n)."""
    n = qp.n
    act = np.flatnonzero(lam != 0.0)
    rows = np.zeros((act.size, n))
    bound = act < n
    rows[np.flatnonzero(bound), act[bound]] = 1.0
    rows[~bound] = qp.C[act[~bound] - n]
    return rows


def _sensitivity(sol: Solution) -> np.ndarray:
    """:math:`\\partial U^\\star / \\partial w`, (n, 12), on the active set of ``sol``.

    Range-space form of the module docstring's null-space formula (DAQP's working set is
    linearly independent): with :math:`Y = H^{-1} D` and :math:`W = H^{-1} G_a^T`,
    :math:`\\partial U = -Y + W (G_a W)^{-1} G_a Y`.
    """
    from scipy.linalg import cho_solve

    qp = sol.qp
    D = cost_gradient(qp, sol.u)
    factor = (np.linalg.cholesky(qp.H) if sol.chol is None else sol.chol, True)
    Y = cho_solve(factor, D, check_finite=False)
    G = _active_rows(qp, sol.lam)
    if G.shape[0] == 0:
        return -Y
    W = cho_solve(factor, G.T, check_finite=False)
    return -Y + W @ np.linalg.solve(G @ W, G @ Y)
