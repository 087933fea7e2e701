"""One fit of the inverse LQR: seeds, discount profile, confidence intervals.

Given an output-error objective (:mod:`invopt.inverse.objective`) on a linear model
and a reward structure:

1. **Seeds**: the weight SDP of :mod:`invopt.inverse.sdp` on the regressed gain at
   every few discounts of the grid (for very large structures, the diagonal
   structure's fit embedded instead: the SDP would need tens of GB);
2. **Profile** over :math:`\\kappa = 1/\\tau` (:mod:`invopt.inverse.profile`), or one
   fixed discount;
3. **Sandwich factors** from the per-block scores at the estimate
   (:mod:`invopt.inverse.confidence`);
4. **Intervals**: the discount's confidence set and every weight's interval over it.

A known gain in a block or full class takes :mod:`invopt.inverse.exact_set` instead: its
exact rewards at each discount from one margin SDP in the stationarity null space, with
no local fit (about 4 s instead of 45 s at n = 24, m = 8; the local fits crawl on the cone's
boundary and stop short of the discount set's ends). Where no discount has an exact
reward, the steps above decide.

:class:`Problem` holds the inputs, :class:`Solution` the outputs.
"""

from __future__ import annotations

import math

import numpy as np

from invopt.inverse import confidence as conf
from invopt.inverse import profile as prof_mod
from invopt.inverse import sdp as _sdp
from invopt.inverse.objective import GainFamily
from invopt.inverse.problem import (
    Problem,
    Solution,
    class_bounds,
    lower_bounds,
)
from invopt.inverse.problem import kappa_bounds as _kappa_bounds
from invopt.inverse.problem import norm_of as _norm
from invopt.inverse.solve import point_at
from invopt.inverse.stationarity import StationarityScan as _StationarityScan
from invopt.rewards import make_structure

__all__ = ["Problem", "Solution", "class_bounds", "solve"]

SDP_MAX_PARAMS = 400  # n = 24 full: 0.3 s a solve, 1.4 GB (n = 48 full would need far more)
EXACT_SET_PARAMS = 0  # more weights: a known gain's exact set (exact_set); tests raise it
SCAN_POINTS = 160
SWEEP_POINTS = 13
SCREEN = 100.0  # an SDP residual this many times the estimate's: no fit tried there
  # discounts tried from the SDP outside the ranges found (block, full)


def _unconstrained_seed(L: np.ndarray, norm: np.ndarray, pX: int) -> np.ndarray | None:
    """The stationarity least squares without the cones,
    :math:`\\min \\lVert \\mathcal{L}\\theta \\rVert` s.t. :math:`a^T\\theta = a^T 1`
    (Jacobi-scaled), its negative entries raised to a small positive value: the exact
    solution of a noisy gain where it is interior, which the cone-constrained SDP can
    miss by ending on the boundary."""
    a = np.concatenate([np.zeros(pX), norm])
    d = np.linalg.norm(L, axis=0)
    d = np.where(d > 0, d, 1.0)
    Ls = L / d
    M = Ls.T @ Ls
    M += 1e-12 * np.trace(M) / len(M) * np.eye(len(M))
    try:
        y = np.linalg.solve(M, a / d)
    except np.linalg.LinAlgError:
        return None
    theta = y / d
    scale = float(a @ theta)
    if not np.isfinite(scale) or scale == 0:
        return None
    theta = theta * (float(norm.sum()) / scale)
    if not np.all(np.isfinite(theta)) or theta[pX:].max() <= 0:
        return None
    return np.maximum(theta, 1e-6 * np.abs(theta).max())


class _Seeds:
    """Start points at a discount: the weight SDP's (and the force-weight regression's)."""

    def __init__(self, problem: Problem) -> None:
        self.p = problem
        s, m = problem.structure, problem.model
        self.sdp = None
        self.diag = None
        self.status: dict[str, int] = {}
        self.last_value = math.inf  # the SDP's stationarity residual at the last discount
        self.last_zero = 0.0
        if s.n_params <= SDP_MAX_PARAMS:
            rows = m.m * (m.n if problem.W is None else problem.W.shape[1])
            # the nonnegative least squares on the full state only: on an excited subspace
            # its (exact) seeds led a stand controller's fit, which the class does not
            # explain, to an estimate its fits never converge at (tests/controllers/
            # test_scoring.py, the position stand): the conic solver's seeds there
            cls = _sdp.NonnegativeWeights if s.nonnegative and problem.W is None \
                else _sdp.WeightSDP
            self.sdp = cls(s, rows, _norm(problem))

    def __call__(self, kappa: float) -> list[np.ndarray]:
        s = self.p.structure
        # a known gain's SDP solution is exact where the class reaches the gain: the
        # embedded diagonal fit (a start for noisy data) would only add its cost
        exact = self.sdp is not None and callable(self.p.sigma2)
        embedded = [] if s.nonnegative or exact else [self._embedded(kappa)]
        return embedded + self.sdp_seeds(kappa)

    def sdp_seeds(self, kappa: float) -> list[np.ndarray]:
        """The weight SDP's solution at this discount (and, for a nonnegative structure,
        the unconstrained stationarity solution and the force-weight regression's)."""
        p, s = self.p, self.p.structure
        tau = None if kappa <= 0 else 1.0 / kappa
        seeds: list[np.ndarray] = []
        if self.sdp is None:
            return seeds
        L = _sdp.stationarity_matrix(p.model, s, p.K_seed, tau, p.W)
        try:
            theta, self.last_value = self.sdp.solve(L)
        except Exception:  # an SDP that fails here leaves the other starts
            self.last_value = math.inf
            return seeds
        # a residual below this is the solver's round-off: the class reaches the gain
        self.last_zero = 1e-8 * float(np.linalg.norm(L, 2) * np.linalg.norm(theta))
        self.status = dict(self.sdp.status_counts)
        seeds.append(theta)
        free = _unconstrained_seed(L, _norm(p), len(s.state_terms))
        if free is not None and s.nonnegative:
            seeds.append(free)
        h = p.force_seed
        if h is not None and s.nonnegative and len(s.force_terms) == len(h):
            pX = len(s.state_terms)
            f = theta[pX:] / max(theta[pX:].mean(), 1e-300)
            if not np.all((f > 0.1 * h) & (f < 10.0 * h)):
                from scipy.optimize import nnls

                theta_x, _ = nnls(L[:, :pX], -L[:, pX:] @ h)
                seeds.append(np.concatenate([theta_x, h]))
        if s.nonnegative:  # a seed on the boundary still has to move off it
            seeds = [np.maximum(th, 1e-6 * th.max()) for th in seeds]
        return seeds

    def scan(self, kappas: np.ndarray, obj, fam, extra0, tol: float, keep: int = 6):
        """Cheap starts on a fine grid: the unconstrained stationarity solution at each
        discount (no fit), scored by its output error; the local minima of that score
        (at most ``keep``: every range within ``tol`` of the best first, then the
        lowest) with their solutions."""
        p, s = self.p, self.p.structure
        vals, thetas = [], []
        stat = _StationarityScan(p.model, s, p.K_seed, p.W)
        for k in kappas:
            th, v = None, np.inf
            L = stat(k)
            if L is not None:
                th = _unconstrained_seed(L, _norm(p), len(s.state_terms))
            if th is not None:
                v = prof_mod.value(obj, fam, th, k, extra0)
            vals.append(v)
            thetas.append(th)
        vals = np.array(vals)
        if not np.isfinite(vals).any():
            return []
        flat = vals <= float(np.min(vals)) + tol  # ranges as good as the best: one each
        picks, i = [], 0
        while i < len(vals):
            if flat[i]:
                j = i
                while j + 1 < len(vals) and flat[j + 1]:
                    j += 1
                picks.append((i + j) // 2)
                i = j + 1
                continue
            if np.isfinite(vals[i]) and (i == 0 or vals[i] <= vals[i - 1]) and (
                    i + 1 == len(vals) or vals[i] <= vals[i + 1]):
                picks.append(i)
            i += 1
        picks = sorted(picks, key=lambda i: (not flat[i], vals[i]))[:keep]
        return [(kappas[i], thetas[i]) for i in picks]

    def _embedded(self, kappa: float) -> np.ndarray:
        """The diagonal structure's fit at this discount, as a start of a block or full
        one (at least as good as the diagonal fit, which the larger class contains)."""
        p, s = self.p, self.p.structure
        if self.diag is None:
            m = p.model
            self.diag = make_structure("diagonal", m.state_names, m.force_names,
                                       m.state_groups or None, m.force_groups or None)
        d = self.diag
        obj = p.objective
        saved = getattr(obj, "norm", None)
        obj.norm = None
        try:
            sub = Problem(p.model, d, obj, p.K_seed, p.extra0, p.W, p.sigma2, p.dof, False,
                          p.force_seed)
            cands = [(kappa, th) for th in _Seeds(sub)(kappa)]
            fam = GainFamily(p.model, d, getattr(obj, "p_rows", None))
            best = prof_mod.find_best(obj, fam, cands, p.extra0, None).best
        finally:
            obj.norm = saved
        return s.theta_from(d.H_X(best.theta), d.H_F(best.theta))


def _kappa_halfwidth(obj, best, norm: np.ndarray, thr: float) -> float:
    """Quadratic estimate of the half-width of the discount's set (the weights profiled
    out), the first trial of its ends."""
    _, J, Jx = obj.residual(best.ev, best.extra)
    Jf = np.hstack([J, Jx])
    p = len(best.theta)
    a = np.concatenate([np.zeros(p - len(norm)), norm, np.zeros(Jf.shape[1] - p)])
    C = conf.Quadratic(np.zeros(Jf.shape[1]), Jf.T @ Jf, a).covariance()
    v = float(C[p, p])
    return math.sqrt(thr * v) if v > 0 and math.isfinite(v) else 0.0


def _restart(seeds: _Seeds, obj, fam, prof, extra0):
    """For structures with exact-solution directions (block, full) and an SDP: a fit at a
    discount from the SDP's solution there (:func:`invopt.inverse.profile.walk`); else
    None. The SDP's stationarity residual screens the discounts first: where it exceeds
    :data:`SCREEN` times its value at the estimate (exact data: round-off against a
    finite misfit) no fit is tried."""
    if seeds.p.structure.nonnegative or seeds.sdp is None:
        return None

    ref = [math.inf]  # the lowest stationarity residual seen: the data's own level

    def restart(kappa: float, stop: float | None = None, fit: bool = True):
        starts = seeds.sdp_seeds(kappa)
        v = seeds.last_value
        if not starts or v > SCREEN * ref[0] + seeds.last_zero:
            ref[0] = min(ref[0], v)
            return None  # no reward of the class near stationarity here: not worth a fit
        ref[0] = min(ref[0], v)
        if stop is not None:  # an SDP solution already deep inside the set needs no fit
            for th in starts:
                pt = point_at(obj, fam, th, kappa, extra0)
                if pt is not None and pt.ssr <= stop:
                    return pt
        if not fit:
            return None
        fits = [fp for th in starts
                if (fp := prof_mod._try(obj, fam, th, kappa, extra0, stop_ssr=stop))
                is not None]
        return min(fits, key=lambda q: q.ssr) if fits else None

    seeds.sdp_seeds(prof.best.kappa)  # the reference level at the estimate
    ref[0] = seeds.last_value
    return restart


def solve(problem: Problem, tau: str | float, tau_bounds: tuple[float, float],
          level: float = conf.LEVEL) -> Solution:
    """Fit, profile the discount and compute the intervals (module docstring)."""
    s = problem.structure
    obj = problem.objective
    fam = GainFamily(problem.model, s, getattr(obj, "p_rows", None))
    p = s.n_params
    if callable(problem.sigma2) and not s.nonnegative and p > EXACT_SET_PARAMS \
            and problem.W is None:  # a known gain in a large class: its exact set directly
        from invopt.inverse import exact_set

        found = exact_set.solve_exact(problem, tau, tau_bounds, fam, obj, level)
        if found is not None:
            return exact_set.solution(problem, found, tau, tau_bounds, level, obj)
    seeds = _Seeds(problem)
    if tau == "auto":
        kb = _kappa_bounds(tau_bounds)
        n_seed = 7 if p <= 60 else (5 if p <= 400 else 3)
        cands = [(k, th) for k in prof_mod.kappa_grid(tau_bounds, n_seed) for th in seeds(k)]
        if seeds.sdp is not None:  # narrow ranges where the exact solution is in the cone
            tol = 1e-18 if callable(problem.sigma2) else conf.threshold()
            cands += seeds.scan(prof_mod.kappa_grid(tau_bounds, SCAN_POINTS), obj, fam,
                                problem.extra0, tol)
        prof = prof_mod.find_best(obj, fam, cands, problem.extra0, kb)
    else:
        kappa = 0.0 if math.isinf(float(tau)) else 1.0 / float(tau)
        prof = prof_mod.find_best(obj, fam, [(kappa, th) for th in seeds(kappa)],
                                  problem.extra0, None)
    best = prof.best
    norm = _norm(problem)
    sigma2, dof = problem.sigma2, problem.dof
    if callable(sigma2):  # a known gain: the misfit per degree of freedom
        sigma2, dof = sigma2(best.ssr)
    # sandwich factors (weights, kappa) at the estimate
    factors, kf = np.ones(p), 1.0
    if problem.blocks:
        H = obj.full_hessian(best.ev, best.extra)
        G = obj.scores(best.ev, best.extra)
        keep = np.ones(len(H), bool)
        keep[p] = tau == "auto"  # a fixed discount is not a parameter
        H, G = H[np.ix_(keep, keep)], G[:, keep]
        a = np.concatenate([np.zeros(len(s.state_terms)), norm, np.zeros(len(H) - p)])
        quad = conf.Quadratic(np.zeros(len(H)), H, a)
        c, dof = conf.sandwich_factors(quad, G, extra=len(H) - p - int(tau == "auto"))
        factors = c[:p]
        kf = float(c[p]) if tau == "auto" else 1.0
    t2 = conf.threshold(level, dof)
    thr_k = t2 * kf * sigma2
    thr = t2 * factors * sigma2
    if tau == "auto":  # walk to the widest threshold: the weights' profiles need it too
        thr_w = max(thr_k, float(thr.max()))
        restart = _restart(seeds, obj, fam, prof, problem.extra0)
        ranges = [prof_mod.walk(obj, fam, prof, best, thr_w,
                                _kappa_halfwidth(obj, best, norm, thr_k), restart=restart)]
        for pt in sorted(prof.points, key=lambda q: q.ssr):  # other ranges inside the set
            if pt.ssr - best.ssr <= thr_w and not any(a <= pt.kappa <= b for a, b in ranges):
                full = prof_mod.polish(obj, fam, prof, pt)
                if full is not None and full.ssr - best.ssr <= thr_w:
                    ranges.append(prof_mod.walk(obj, fam, prof, full, thr_w, 0.0,
                                                restart=restart))
        if restart is not None:  # the set may have parts the continuation cannot reach
            for k in prof_mod.kappa_grid(tau_bounds, SWEEP_POINTS):
                if any(a <= k <= b for a, b in ranges):
                    continue
                fp = restart(k)
                if fp is not None and fp.ssr - prof.best.ssr <= thr_w:
                    ranges.append(prof_mod.walk(obj, fam, prof, fp, thr_w, 0.0,
                                                restart=restart))
        islands = prof_mod.level_set(prof, thr_k)
        if not any(pt.converged for pt in prof.points):  # no minimum found: the discount is
            islands = [_kappa_bounds(tau_bounds)]  # not measured (its whole allowed range)
    else:
        islands = [(best.kappa, best.kappa)]
    kset = (min(a for a, _ in islands), max(b for _, b in islands))
    best = prof.best  # the walk may have found a lower point than the search
    cb = class_bounds(s, norm)
    iv, family = prof_mod.weight_intervals(obj, prof, thr, lower_bounds(s), norm, cb)
    return Solution(best.theta, best.kappa, best.extra, best.ssr, best.ev.P, best.ev.K, iv,
                    family, kset, factors, kf, dof, t2, prof, seeds.status, islands)
