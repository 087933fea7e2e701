"""The weight SDP of theory.md sec. 4 for a given gain, its tau search and intervals.

Given a gain :math:`K` of the linear model :math:`(A, B)` (in model coordinates),
the optimality conditions

.. math::

    H_F K = B^T P , \\qquad
    A^T P + P A - P/\\tau - K^T H_F K + H_X = 0

are linear in :math:`(P, H_X, H_F)`. Substituting the first into the second
(:math:`K^T H_F K = P B K`) gives the closed-loop (policy-evaluation) form
:math:`A_{cl}^T P + P A_{cl} + H_X + K^T H_F K = 0` with
:math:`A_{cl} = A - I/(2\\tau) - B K`, which has the same exact solutions and
determines :math:`P` uniquely and linearly from the weights:
:math:`P(\\theta) = \\sum_j \\theta_j P_j`, :math:`P_j` the Lyapunov solution of
basis term :math:`j` (state terms :math:`T^T E_j T`, force terms
:math:`K^T E_j K`). What remains is the stationarity residual, linear in the
weights :math:`\\theta`,

.. math::

    \\mathcal{L}(K, \\tau)\\, \\theta = \\mathrm{vec}\\big(H_F(\\theta) K - B^T P(\\theta)\\big) ,

and the SDP

.. math::

    \\min_\\theta \\|\\mathcal{L}\\theta\\|_2^2 \\quad \\text{s.t.} \\quad
    H_X(\\theta) \\succeq 0 ,\\; H_F(\\theta) \\succeq 0 ,\\;
    \\mathrm{trace}\\, H_F(\\theta) = m .

It is built once in cvxpy with :math:`\\mathcal{L}` a ``cp.Parameter`` (DPP) and
re-solved with Clarabel for every tau of the 1-D search and for the two
SDPs per weight of the identifiability intervals
(:math:`\\min / \\max\\, \\theta_j` s.t. :math:`\\|\\mathcal{L}\\theta\\| \\le \\epsilon`).
"""

from __future__ import annotations

import warnings

import numpy as np

from invopt.errors import InfeasibleFitError
from invopt.lqr import lyap_batch
from invopt.models import LinearModel
from invopt.rewards import RewardStructure

__all__ = [
    "NonnegativeWeights", "WeightSDP", "family_dimension", "model_basis", "stationarity_matrix",
]


def model_basis(model: LinearModel, structure: RewardStructure) -> tuple[np.ndarray, np.ndarray]:
    """State basis :math:`T^T E_j T` (model coordinates) and force basis."""
    T = model.T
    return T.T @ structure.state_basis @ T, structure.force_basis


def lyapunov_terms(
    model: LinearModel, structure: RewardStructure, K: np.ndarray, tau: float | None
) -> np.ndarray:
    """:math:`P_j` (p, n, n) of every basis term for the closed loop of ``K``."""
    EX, EF = model_basis(model, structure)
    n = model.n
    Acl = model.A - model.B @ K
    if tau is not None:
        Acl = Acl - np.eye(n) / (2.0 * tau)
    C = np.concatenate([EX, K.T @ EF @ K])
    return lyap_batch(Acl, C)


def stationarity_matrix(
    model: LinearModel,
    structure: RewardStructure,
    K: np.ndarray,
    tau: float | None,
    W: np.ndarray | None = None,
) -> np.ndarray:
    """:math:`\\mathcal{L}(K, \\tau)`, shape (m n, p): column j is
    :math:`\\mathrm{vec}(E^F_j K - B^T P_j)` (:math:`E^F_j = 0` for state terms).

    With a basis ``W`` (n, r) of the excited state directions, only the stationarity
    along them is kept: column j is :math:`\\mathrm{vec}((E^F_j K - B^T P_j) W)`,
    shape (m r, p) (the gain is known from the data only on :math:`W`)."""
    P = lyapunov_terms(model, structure, K, tau)
    pX = len(structure.state_terms)
    cols = -(model.B.T @ P)
    cols[pX:] += structure.force_basis @ K
    if W is not None:
        cols = cols @ W
    return cols.reshape(len(cols), -1).T


def family_dimension(L: np.ndarray, rtol: float = 1e-7) -> int:
    """Dimension of the exact-solution family :math:`\\{\\theta: \\mathcal{L}\\theta = 0\\}`
    (scale included), from the singular values of the column-scaled matrix."""
    norms = np.linalg.norm(L, axis=0)
    live = norms > 1e-9 * max(float(norms.max(initial=0.0)), 1e-300)  # else a null column
    Ls = np.where(live[None, :], L / np.where(live, norms, 1.0), 0.0)
    s = np.linalg.svd(Ls, compute_uv=False)
    full = np.zeros(L.shape[1])
    full[: len(s)] = s
    return int((full <= rtol * max(s.max(), 1e-300)).sum())


_OK = ("optimal", "optimal_inaccurate")
FAR = 0.1  # inverse radius of the far box on exact-family directions (see intervals)


class WeightSDP:
    """The weight SDP and the interval SDPs, built once and re-solved.

    The variable is :math:`u` with :math:`\\theta = s \\odot u` for a per-weight
    scale :math:`s` (a parameter: ones for the fit, the estimate for the
    intervals), which keeps Clarabel's tolerances relative to each weight.

    Parameters
    ----------
    structure : RewardStructure
        Weight parameterisation (reported coordinates).
    n_rows : int
        Rows of :math:`\\mathcal{L}` (m n).
    norm : ndarray (p_F,), optional
        Normalisation :math:`\\sum_k c_k \\theta_k = \\sum_k c_k` over the force terms
        (default :math:`c_k = \\mathrm{trace}\\, E_k`, i.e. trace :math:`H_F = m`;
        a zero :math:`c_k` leaves a weight the data do not touch out of it).
    """

    def __init__(
        self, structure: RewardStructure, n_rows: int, norm: np.ndarray | None = None
    ) -> None:
        import cvxpy as cp

        self.structure = structure
        trace = np.array([np.trace(E) for E in structure.force_basis])
        self.norm = trace if norm is None else np.asarray(norm, dtype=float)
        self.norm_rhs = float(self.norm.sum())
        self.status_counts: dict[str, int] = {}  # accepted solves by cvxpy status
        p = structure.n_params
        self.L = cp.Parameter((n_rows, p), name="L")
        self.u = cp.Variable(p, name="u")
        self._scaled: list = []
        cons = self._cones(cp)
        self.fit = cp.Problem(cp.Minimize(cp.norm(self.L @ self.u, 2)), cons)
        self.box = self._box(cp, p)
        if not (self.fit.is_dcp(dpp=True) and self.box.is_dcp(dpp=True)):  # pragma: no cover
            raise InfeasibleFitError("internal: the weight SDP is not DPP")

    def _box(self, cp, p: int):
        """Interval SDP in coordinates :math:`\\theta = \\theta_c + Z v` (see :meth:`intervals`)."""
        s = self.structure
        pX = len(s.state_terms)
        v = cp.Variable(p, name="v")
        self.Z = cp.Parameter((p, p), name="Z")
        self.center = cp.Parameter(p, name="center")
        self.mask = cp.Parameter(p, nonneg=True, name="mask")
        self.cZ = cp.Parameter(p, name="cZ")
        self._trace_full = np.concatenate([np.zeros(pX), self.norm])
        self.trZ = cp.Parameter(p, name="trZ")
        self.tr_rhs = cp.Parameter(name="tr_rhs")
        cons = [self.trZ @ v == self.tr_rhs, cp.norm(cp.multiply(self.mask, v), 2) <= 1.0]
        self._flatZ = []
        if s.nonnegative:
            cons.append(self.Z @ v + self.center >= 0)
        else:
            for sl, basis in ((slice(0, pX), s.state_basis), (slice(pX, None), s.force_basis)):
                k = basis.shape[1]
                par, off = cp.Parameter((k * k, p)), cp.Parameter(k * k)
                full = np.zeros((k * k, p))
                full[:, sl] = basis.reshape(len(basis), -1).T
                self._flatZ.append((par, off, full))
                H = cp.reshape(par @ v + off, (k, k), order="C")
                cons.append(0.5 * (H + H.T) >> 0)
        self.v = v
        return cp.Problem(cp.Minimize(self.cZ @ v), cons)

    def _param(self, cp, base: np.ndarray, cols: slice):
        par = cp.Parameter(base.shape, name=f"scaled{len(self._scaled)}")
        self._scaled.append((par, base, cols))
        return par

    def _cones(self, cp) -> list:
        s = self.structure
        pX = len(s.state_terms)
        u = self.u
        cons = [self._param(cp, self.norm[None, :], slice(pX, None)) @ u[pX:] == self.norm_rhs]
        if s.nonnegative:
            return [*cons, u >= 0]
        for sl, basis in ((slice(0, pX), s.state_basis), (slice(pX, None), s.force_basis)):
            k = basis.shape[1]
            flat = basis.reshape(len(basis), -1).T  # column-major == row-major (symmetric)
            H = cp.reshape(self._param(cp, flat, sl) @ u[sl], (k, k), order="C")
            cons.append(0.5 * (H + H.T) >> 0)
        return cons

    def _set(self, L: np.ndarray, scale: np.ndarray) -> float:
        Ls = L * scale[None, :]
        norm = max(np.linalg.norm(Ls), 1e-300)
        self.L.value = Ls / norm
        for par, base, cols in self._scaled:
            par.value = base * scale[cols][None, :]
        return norm

    def _solve(self, problem, what: str) -> bool:
        """Solve with tight tolerances, then Clarabel's defaults; False when unbounded.

        ``optimal_inaccurate`` (Clarabel met only its reduced tolerances, typically
        under the tight ones) is accepted and counted in ``status_counts``: the output
        error refinement and the reported residual judge the weights, not the solver."""
        import cvxpy as cp

        tight = {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11, "tol_ktratio": 1e-9}
        error = None
        # Clarabel (tight, then default settings, then its faer backend); SCS as a last resort
        chain = [
            (cp.CLARABEL, tight),
            (cp.CLARABEL, {}),
            (cp.CLARABEL, {"direct_solve_method": "faer"}),
            (cp.SCS, {"eps": 1e-8, "max_iters": 4000}),
        ]
        for solver, opts in chain:
            try:
                with warnings.catch_warnings():  # an inaccurate solve is counted, not printed
                    warnings.filterwarnings("ignore", "Solution may be inaccurate")
                    problem.solve(solver=solver, **opts)
            except cp.error.SolverError as exc:
                error = exc
                continue
            if problem.status in _OK:
                self.status_counts[problem.status] = self.status_counts.get(problem.status, 0) + 1
                return True
            if problem.status in ("unbounded", "unbounded_inaccurate"):
                return False
            error = None
        if error is not None:
            raise InfeasibleFitError(
                f"Clarabel failed on the {what} ({error}); the gain may be far from any reward "
                "of this structure or badly scaled: check the model's units and dimensions"
            ) from error
        hint = (
            "no weights of this structure satisfy the cones and the normalisation"
            if "infeasible" in str(problem.status)
            else "the problem is ill-posed"
        )
        raise InfeasibleFitError(
            f"the {what} ended with status {problem.status!r}: {hint}; try another "
            "structure (block or full) or check that the gain stabilises the model"
        )

    def solve(self, L: np.ndarray, scale: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Best normalised weights and the residual :math:`\\|\\mathcal{L}\\theta\\|`."""
        scale = np.ones(L.shape[1]) if scale is None else scale
        self._set(L, scale)
        if not self._solve(self.fit, "weight SDP"):  # pragma: no cover (a norm is bounded below)
            raise InfeasibleFitError("the weight SDP is unbounded; check the structure")
        theta = np.asarray(self.u.value, dtype=float) * scale
        return theta, float(np.linalg.norm(L @ theta))

    def intervals(
        self, L: np.ndarray, eps: float, scale: np.ndarray, theta: np.ndarray
    ) -> np.ndarray:
        """(p, 2) min and max of each normalised weight over
        :math:`\\|\\mathcal{L}\\theta\\| \\le \\epsilon`.

        With the SVD :math:`\\mathcal{L}\\,\\mathrm{diag}(s) = U \\Sigma V^T` the sublevel
        set is :math:`\\theta = s \\odot V w`, :math:`\\|\\Sigma w\\| \\le \\epsilon`:
        directions with :math:`\\sigma_i \\approx 0` are the exact-solution family
        (free, bounded only by the cones and the normalisation; a far box of
        100 p times the weights' scale stands for infinity and ends on it are reported
        infinite); directions of width :math:`\\epsilon/\\sigma_i < 10^{-3}` are fixed
        at ``theta`` and their exact contribution :math:`\\|Z_{j,thin}\\|_2` is added to
        the ends afterwards (this keeps the conic problem well scaled however
        small epsilon is); the others are variables in the scaled ball.

        Parameters
        ----------
        L : ndarray (rows, p)
        eps : float
        scale : ndarray (p,)
            Positive typical magnitude of each weight.
        theta : ndarray (p,)
            A point of the set (the estimate).
        """
        _, sig, Vt = np.linalg.svd(L * scale[None, :], full_matrices=True)
        p = self.structure.n_params
        sv = np.zeros(p)
        sv[: len(sig)] = sig
        V = Vt.T
        free = sv <= 1e-13 * max(sv.max(), 1e-300)
        width = np.where(free, 10.0 * np.sqrt(p), eps / np.where(free, 1.0, sv))
        thin = ~free & (width < 1e-3)
        Zall = scale[:, None] * V * width[None, :]
        Z = np.where(thin[None, :], 0.0, Zall)
        w_c = V.T @ (theta / scale)
        center = scale * (V[:, thin] @ w_c[thin])
        slack = np.linalg.norm(Zall[:, thin], axis=1)
        self._fill(Z, center, np.where(free, FAR / np.sqrt(p), 1.0))
        out = np.zeros((p, 2))
        for j in range(p):
            for col, sign in ((0, 1.0), (1, -1.0)):
                self.cZ.value = sign * Z[j]
                ok = self._solve(self.box, f"interval SDP of weight {self.structure.terms[j]!r}")
                if ok and np.linalg.norm(self.v.value[free]) < 0.5 * np.sqrt(p) / FAR:
                    out[j, col] = float(Z[j] @ self.v.value + center[j]) - sign * slack[j]
                else:  # the exact-solution family is unbounded in this direction
                    out[j, col] = -np.inf if sign > 0 else np.inf
        return out

    def _fill(self, Z: np.ndarray, center: np.ndarray, mask: np.ndarray) -> None:
        self.Z.value, self.center.value, self.mask.value = Z, center, mask
        self.trZ.value = self._trace_full @ Z
        self.tr_rhs.value = self.norm_rhs - float(self._trace_full @ center)
        for par, off, full in self._flatZ:
            par.value, off.value = full @ Z, full @ center


class NonnegativeWeights:
    """The weight fit of a nonnegative (diagonal) structure without a conic solver.

    With diagonal :math:`H_X, H_F` the cones are :math:`\\theta \\ge 0`, and the weight
    SDP is the quadratic programme :math:`\\min \\lVert \\mathcal{L}\\theta \\rVert^2`
    s.t. :math:`a^T\\theta = r`, :math:`\\theta \\ge 0` (:math:`a` the normalisation).
    Its KKT conditions :math:`\\mathcal{L}^T\\mathcal{L}\\theta = \\mu a + \\nu`,
    :math:`\\nu \\ge 0`, :math:`\\nu^T\\theta = 0` are, for :math:`v = \\theta/\\mu`, those
    of :math:`\\min_{v \\ge 0} \\tfrac12 \\lVert \\mathcal{L} v \\rVert^2 - a^T v
    = \\tfrac12 \\lVert \\mathcal{L} v - b \\rVert^2 + \\text{const}` with
    :math:`b = \\mathcal{L} (\\mathcal{L}^T\\mathcal{L})^{-1} a`: one nonnegative least
    squares (Lawson-Hanson, :func:`scipy.optimize.nnls`, exact at its solution) and
    :math:`\\theta = v\\, r / a^T v`. Where :math:`\\mathcal{L}` is rank-deficient (an
    exact solution may exist) or the active set fails, the conic :class:`WeightSDP`
    solves it instead. Same interface as :class:`WeightSDP` (``solve``,
    ``status_counts``: the nonnegative least squares count as ``optimal``)."""

    def __init__(self, structure: RewardStructure, n_rows: int, norm: np.ndarray) -> None:
        self.structure, self.n_rows = structure, n_rows
        self.norm = np.asarray(norm, dtype=float)
        pX = len(structure.state_terms)
        self.a = np.concatenate([np.zeros(pX), self.norm])
        self.rhs = float(self.norm.sum())
        self.status_counts: dict[str, int] = {}
        self._sdp: WeightSDP | None = None

    def solve(self, L: np.ndarray) -> tuple[np.ndarray, float]:
        """Best normalised weights and the residual :math:`\\|\\mathcal{L}\\theta\\|`."""
        theta = self._nnls(L)
        if theta is None:
            if self._sdp is None:
                self._sdp = WeightSDP(self.structure, self.n_rows, self.norm)
            before = dict(self._sdp.status_counts)
            theta, value = self._sdp.solve(L)
            for k, v in self._sdp.status_counts.items():
                self.status_counts[k] = self.status_counts.get(k, 0) + v - before.get(k, 0)
            return theta, value
        self.status_counts["optimal"] = self.status_counts.get("optimal", 0) + 1
        return theta, float(np.linalg.norm(L @ theta))

    def _nnls(self, L: np.ndarray) -> np.ndarray | None:
        from scipy.optimize import nnls

        d = np.linalg.norm(L, axis=0)
        if not (len(L) >= L.shape[1] and np.all(d > 0) and np.all(np.isfinite(L))):
            return None
        Ls, a = L / d, self.a / d  # Jacobi-scaled columns: theta = w / d
        M = Ls.T @ Ls
        try:
            c = np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            return None
        if np.linalg.cond(c) ** 2 > 1e12:  # near rank-deficient: the conic solver decides
            return None
        y = np.linalg.solve(c.T, np.linalg.solve(c, a))
        try:
            w, _ = nnls(Ls, Ls @ y, maxiter=50 * L.shape[1])
        except RuntimeError:
            return None
        theta = w / d
        s = float(self.a @ theta)
        if not (np.isfinite(s) and s > 0):
            return None
        return theta * (self.rhs / s)
