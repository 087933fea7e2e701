"""A known gain in a block or full class: its exact rewards at each discount from one margin
SDP in the stationarity null space.

For a gain :math:`K` of :math:`(A, B)` and a discount :math:`\\kappa`, the rewards of the
class whose LQR gain is exactly :math:`K` form the convex set (:mod:`invopt.inverse.sdp`)

.. math::

    \\mathcal{F}(\\kappa) = \\{\\theta :\\ \\mathcal{L}(K, \\kappa)\\,\\theta = 0,\\
    H_X(\\theta) \\succeq 0,\\ H_F(\\theta) \\succ 0,\\ c^T\\theta = \\textstyle\\sum c\\} ,

provided :math:`A - BK - \\kappa I/2` is stable: then the closed-loop Lyapunov solution
:math:`P(\\theta)` is the stabilising solution of the discounted CARE of :math:`\\theta`,
whose gain :math:`H_F^{-1} B^T P = K` by stationarity. With :math:`N` an orthonormal
basis of the null space of :math:`\\mathcal{L}` (an SVD of the row-scaled matrix),
:math:`\\theta = N y` is stationary for *every* :math:`y`, to round-off, and membership is
the sign of the margin

.. math::

    t^*(\\kappa) = \\max_{t, y}\\ t \\quad\\text{s.t.}\\quad H_F(Ny) \\succeq t I ,\\
    H_X(Ny) \\succeq \\beta\\, t I ,\\ c^T N y = \\textstyle\\sum c ,\\
    \\mathrm{tr}\\, H_X(Ny) \\le U ,

with :math:`\\beta = 1` (an interior reward, the estimate) or :math:`\\beta = 0`
(:math:`H_X \\succeq 0` only: the class's own boundary, for membership).
:math:`\\mathcal{F}(\\kappa) \\neq \\emptyset` iff :math:`t^*_{\\beta=0} > 0`. The exact family
is unbounded along :math:`H_X`, so without the bound :math:`U` the dual has no interior
point and the interior-point solver stalls; where the bound binds, the SDP is solved again
with :math:`100\\,U`. The programme has :math:`\\dim\\mathcal{N} + 1` variables (545 at
n = 48, m = 16, against 1313 weights and 768 stationarity rows in the weight SDP), stated
for Clarabel directly.

The discount's set is then the set of :math:`\\kappa` with a member, found on the profile's
grid and bisected at each change of sign; each member is checked by the CARE of its
reward (:func:`invopt.inverse.solve.point_at`). The set of an exact gain is this set to
the gain's stated precision (outside it the output error rises from zero). No local fit is
run: the general path's Cholesky-parametrised fits crawl on the cone's boundary at this
size (:mod:`invopt.inverse.pipeline`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from invopt.inverse import profile as prof_mod
from invopt.inverse.solve import FitPoint, point_at

__all__ = ["ExactSet", "MarginSDP", "Member", "exact_members", "solve_exact"]

MARGIN_TOL = 1e-7  # a margin below this (H_F's eigenvalues are ~1 on the normalisation): none
NULL_RTOL = 1e-11  # singular values below this (relative): the null space
BISECT = 5
U0 = 1e4  # first bound of tr H_X, per state (H_F's trace is m)


@dataclasses.dataclass(eq=False)
class Member:
    """The margin SDP at one discount: the margin and its reward (None: no solution)."""

    kappa: float
    margin: float
    theta: np.ndarray | None


def _svec(basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k(k+1)/2, p) map of the weights to Clarabel's scaled upper triangle (column-major,
    off-diagonal entries times sqrt 2) of :math:`\\sum_j \\theta_j E_j`, and the mask of
    its diagonal entries."""
    k = basis.shape[1]
    jj = np.repeat(np.arange(k), np.arange(1, k + 1))  # column j holds rows 0..j
    ii = np.concatenate([np.arange(j + 1) for j in range(k)])
    diag = ii == jj
    w = np.where(diag, 1.0, math.sqrt(2.0))
    return (basis[:, ii, jj] * w).T, diag.astype(float)


class MarginSDP:
    """The margin SDP of the module docstring for one structure and normalisation."""

    def __init__(self, structure, norm: np.ndarray) -> None:
        self.s = structure
        self.pX = len(structure.state_terms)
        self.a = np.concatenate([np.zeros(self.pX), np.asarray(norm, float)])
        self.rhs = float(np.sum(norm))
        self.SX, self.dX = _svec(structure.state_basis)
        self.SF, self.dF = _svec(structure.force_basis)
        self.trX = np.concatenate([np.trace(structure.state_basis, axis1=1, axis2=2),
                                   np.zeros(len(structure.force_terms))])
        self.solves = 0

    def null_space(self, L: np.ndarray) -> np.ndarray:
        """Orthonormal basis (p, r) of :math:`\\{\\theta : \\mathcal{L}\\theta = 0\\}`."""
        rows = np.linalg.norm(L, axis=1)
        Ls = L[rows > 0] / rows[rows > 0, None]
        _, sv, Vt = np.linalg.svd(Ls, full_matrices=True)
        rank = int((sv > NULL_RTOL * max(sv.max(initial=0.0), 1e-300)).sum())
        return Vt[rank:].T

    def solve(self, N: np.ndarray, beta: float) -> tuple[float, np.ndarray | None]:
        """The margin :math:`t^*` and its weights :math:`\\theta = N y` (None: no solution)."""
        import clarabel
        import scipy.sparse as sp

        n, m = self.s.n, self.s.m
        q = N.shape[1]
        Mx, Mf = self.SX @ N[: self.pX], self.SF @ N[self.pX :]
        aN, trN = self.a @ N, self.trX @ N
        n_x = len(self.dX)
        U = U0 * n
        # x = (t, y): the margin first (Clarabel fails at its first step on this
        # programme with the margin last); A x + s = b, s in the cones
        A = np.zeros((2 + n_x + len(self.dF), q + 1))
        A[0, 1:] = aN
        A[1, 1:] = trN
        A[2 : 2 + n_x, 0] = beta * self.dX
        A[2 : 2 + n_x, 1:] = -Mx
        A[2 + n_x :, 0] = self.dF
        A[2 + n_x :, 1:] = -Mf
        c = np.zeros(q + 1)
        c[0] = -1.0
        cones = [clarabel.ZeroConeT(1), clarabel.NonnegativeConeT(1),
                 clarabel.PSDTriangleConeT(n), clarabel.PSDTriangleConeT(m)]
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        # the default static regularisation (1e-8) fails on the dense null-space columns
        settings.static_regularization_constant = 1e-6
        Asp = sp.csc_matrix(A)
        P = sp.csc_matrix((q + 1, q + 1))
        for _ in range(3):
            b = np.zeros(len(A))
            b[0], b[1] = self.rhs, U
            self.solves += 1
            sol = clarabel.DefaultSolver(P, c, Asp, b, cones, settings).solve()
            if str(sol.status) not in ("Solved", "AlmostSolved"):
                return -math.inf, None
            x = np.asarray(sol.x)
            theta = N @ x[1:]
            if float(self.trX @ theta) < 0.99 * U:
                return float(x[0]), theta
            U *= 100.0  # the bound binds: the family reaches larger H_X
        return float(x[0]), theta


def exact_members(problem, kappas: np.ndarray, sdp: MarginSDP, beta: float = 0.0,
                  scan=None) -> list[Member]:
    """:class:`Member` at each discount (its closed loop unstable: no solution); ``scan``
    the gain's :class:`~invopt.inverse.stationarity.StationarityScan` (made when None)."""
    if scan is None:
        from invopt.inverse.stationarity import StationarityScan

        scan = StationarityScan(problem.model, problem.structure, problem.K_seed, None)
    out = []
    for k in kappas:
        L = scan(float(k))
        if L is None:
            out.append(Member(float(k), -math.inf, None))
            continue
        t, theta = sdp.solve(sdp.null_space(L), beta)
        out.append(Member(float(k), t, theta))
    return out


def _inside(m: Member) -> bool:
    return m.theta is not None and m.margin > MARGIN_TOL


def solve_exact(problem, tau, tau_bounds: tuple[float, float], fam, obj,
                level: float = 0.95):
    """The profile of a known gain from :class:`MarginSDP` (module docstring): the points,
    the discount's ranges and the number of SDPs; None where no discount of the search has
    a member (the general path decides then). Every member is checked by the CARE of its
    reward: one whose gain misses ``K`` by more than the known gain's confidence threshold
    at ``level`` (the general path's, at the gain's stated floor) is not a member."""
    from invopt.inverse import confidence as conf
    from invopt.inverse.problem import kappa_bounds, norm_of

    floor, dof = problem.sigma2(0.0)
    reach = conf.threshold(level, dof) * floor

    def checked(m: Member) -> FitPoint | None:
        pt = point_at(obj, fam, m.theta, m.kappa, problem.extra0)
        return pt if pt is not None and pt.ssr <= reach else None

    from invopt.inverse.stationarity import StationarityScan

    sdp = MarginSDP(problem.structure, norm_of(problem))
    scan = StationarityScan(problem.model, problem.structure, problem.K_seed, None)
    if tau == "auto":
        grid = prof_mod.kappa_grid(tau_bounds, 13)
    else:
        grid = np.array([0.0 if math.isinf(float(tau)) else 1.0 / float(tau)])
    members = exact_members(problem, grid, sdp, scan=scan)
    if not any(_inside(m) for m in members):
        return None
    lo_b, hi_b = kappa_bounds(tau_bounds)
    # each change of membership between neighbours of the grid, bisected (in log kappa)
    for a, b in zip(list(members), list(members)[1:], strict=False):
        if _inside(a) == _inside(b):
            continue
        inn, out = (a, b) if _inside(a) else (b, a)
        for _ in range(BISECT):
            k1, k2 = inn.kappa, out.kappa
            km = math.sqrt(k1 * k2) if k1 > 0 and k2 > 0 else 0.5 * (k1 + k2)
            mid = exact_members(problem, np.array([km]), sdp, scan=scan)[0]
            members.append(mid)
            inn, out = (mid, out) if _inside(mid) else (inn, mid)
    members.sort(key=lambda m: m.kappa)
    points: list[FitPoint] = []
    for m in members:
        if _inside(m):
            pt = checked(m)
            if pt is None:  # its reward's gain is not K (round-off of the SDP): not a member
                m.margin = -math.inf
            else:
                points.append(pt)
    if not points:
        return None
    # the estimate: the most interior reward (H_X > 0 too, where the class allows it) at
    # the discount of the largest margin; else the boundary member there
    top = max((m for m in members if _inside(m)), key=lambda m: m.margin)
    inner = exact_members(problem, np.array([top.kappa]), sdp, beta=1.0, scan=scan)[0]
    best = checked(inner) if _inside(inner) else None
    if best is None:
        best = min(points, key=lambda q: abs(q.kappa - top.kappa))
    else:
        points.append(best)
    ranges = _ranges(members, lo_b, hi_b)
    return ExactSet(points, best, ranges, sdp.solves)


@dataclasses.dataclass(eq=False)
class ExactSet:
    """What :func:`solve_exact` found: the checked members, the estimate, the discount's
    ranges and the number of SDPs solved."""

    points: list[FitPoint]
    best: FitPoint
    ranges: list[tuple[float, float]]
    solves: int


def _ranges(members: list[Member], lo_b: float, hi_b: float) -> list[tuple[float, float]]:
    """Maximal runs of members (sorted by discount), each widened to the first non-member
    on either side (the bisection's resolution, outward: a confidence set errs wide)."""
    out, start = [], None
    for i, m in enumerate(members):
        if _inside(m) and start is None:
            start = members[i - 1].kappa if i > 0 else m.kappa
        if not _inside(m) and start is not None:
            out.append((start, m.kappa))
            start = None
    if start is not None:
        out.append((start, members[-1].kappa))
    return [(max(a, lo_b), min(b, hi_b)) for a, b in out]


def solution(problem, found: ExactSet, tau, tau_bounds, level: float, obj):
    """The :class:`invopt.inverse.problem.Solution` of an exact set: the estimate, the
    discount's ranges, and every weight's interval over the members (a weight moved by
    an exact-solution direction gets the class's bounds)."""
    from invopt.inverse import confidence as conf
    from invopt.inverse.problem import (
        Solution,
        class_bounds,
        kappa_bounds,
        lower_bounds,
        norm_of,
    )

    s = problem.structure
    p = s.n_params
    best = found.best
    kb = kappa_bounds(tau_bounds) if tau == "auto" else (best.kappa, best.kappa)
    # the first and last member of each range and the estimate carry the intervals (every
    # member is an exact solution: the others add no width the family's class bounds lack)
    keep = [best]
    for lo, hi in found.ranges:
        run = [q for q in found.points if lo <= q.kappa <= hi]
        keep += [q for q in (min(run, key=lambda q: q.kappa), max(run, key=lambda q: q.kappa))
                 if all(q is not k for k in keep)] if run else []
    prof = prof_mod.Profile(sorted(keep, key=lambda q: q.kappa), kb)
    sigma2, dof = problem.sigma2(prof.best.ssr)
    t2 = conf.threshold(level, dof)
    thr = t2 * np.ones(p) * sigma2
    norm = norm_of(problem)
    iv, family = prof_mod.weight_intervals(obj, prof, thr, lower_bounds(s), norm,
                                           class_bounds(s, norm))
    islands = found.ranges if tau == "auto" else [(best.kappa, best.kappa)]
    kset = (min(a for a, _ in islands), max(b for _, b in islands))
    return Solution(best.theta, best.kappa, best.extra, best.ssr, best.ev.P, best.ev.K, iv,
                    family, kset, np.ones(p), 1.0, dof, t2, prof,
                    {"margin SDP (exact set)": found.solves}, islands)
