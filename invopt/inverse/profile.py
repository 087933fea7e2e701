"""The discount profiled, and the weights' confidence intervals over its set.

:math:`\\tau` enters the gain nonlinearly and is often weakly determined (never by one
gain of a single-input system: :math:`n` equations, :math:`n + 1` unknowns). It is
therefore profiled on a grid of :math:`\\kappa = 1/\\tau` that includes
:math:`\\kappa = 0` (:math:`\\tau = \\infty`, the undiscounted CARE) whenever the upper
bound of ``tau_bounds`` is infinite:

.. math::

    S_p(\\kappa) = \\min_\\theta S(\\theta, \\kappa) , \\qquad
    K_{1-\\alpha} = \\{\\kappa : S_p(\\kappa) - \\min S_p \\le c_\\kappa\\, t^2\\} ,

its ends refined by bisection. Each weight's interval is the profile interval over
:math:`(\\theta_{-j}, \\kappa)` jointly: the union over :math:`\\kappa \\in K_{1-\\alpha}`
of the conditional sets
:math:`\\{\\theta_j : S(\\theta, \\kappa) \\le \\min S + c_j t^2\\}`, each computed on the
Gauss-Newton quadratic at the conditional optimum with the remaining budget
:math:`c_j t^2 - (S_p(\\kappa) - \\min S_p)`
(:func:`invopt.inverse.confidence.quadratic_intervals`).
A weight moved by an exact-solution direction at some :math:`\\kappa` of the set gets
the bounds of the reward class.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from invopt.errors import InfeasibleFitError
from invopt.inverse.confidence import Quadratic, quadratic_intervals
from invopt.inverse.solve import FitPoint, fit_point

__all__ = [
    "Profile", "find_best", "kappa_grid", "level_set", "polish", "walk", "weight_intervals",
]

N_GRID = 21
DECADES = 5.0
QUICK_NFEV = 15  # candidate fits: far from the minimum an upper bound of the profile will do
N_QUICK = 8  # candidates (the lowest output errors at their start) given a quick fit


def kappa_grid(tau_bounds: tuple[float, float], n: int = N_GRID) -> np.ndarray:
    """:math:`\\kappa` values of the profile: ``n`` log-spaced over
    :math:`[1/\\tau_{hi}, 1/\\tau_{lo}]` (at most :data:`DECADES` decades below the top
    when :math:`\\tau_{hi} = \\infty`), and 0 when :math:`\\tau_{hi} = \\infty`."""
    lo, hi = float(tau_bounds[0]), float(tau_bounds[1])
    k_hi = 1.0 / lo
    k_lo = 0.0 if math.isinf(hi) else 1.0 / hi
    start = max(k_lo, k_hi * 10.0**-DECADES)
    pos = np.geomspace(start, k_hi, n) if start < k_hi else np.array([k_hi])
    return np.concatenate([[0.0], pos]) if k_lo == 0.0 else pos


@dataclasses.dataclass(eq=False)
class Profile:
    """Fitted points of the discount profile, sorted by :math:`\\kappa`."""

    points: list[FitPoint]
    bounds: tuple[float, float]

    @property
    def best(self) -> FitPoint:
        return min(self.points, key=lambda p: p.ssr)

    def kappas(self) -> np.ndarray:
        return np.array([p.kappa for p in self.points])

    def ssrs(self) -> np.ndarray:
        return np.array([p.ssr for p in self.points])

    def add(self, point: FitPoint) -> None:
        self.points.append(point)
        self.points.sort(key=lambda p: p.kappa)


def _try(obj, fam, theta, kappa, extra, kb=None, max_nfev: int = 200,
         tight: bool = False, stop_ssr: float | None = None) -> FitPoint | None:
    try:
        return fit_point(obj, fam, theta, kappa, extra, kb, getattr(obj, "norm", None),
                         max_nfev=max_nfev, tight=tight, stop_ssr=stop_ssr)
    except InfeasibleFitError:
        return None


def _value(obj, fam, theta, kappa, extra) -> float:
    """The output error at a start point, without a fit (``inf`` where undefined)."""
    try:
        P, K = fam.value(theta, kappa)
        v = obj.value(P, K, theta, extra, fam.structure)
    except (InfeasibleFitError, np.linalg.LinAlgError, ValueError):
        return math.inf
    return v if math.isfinite(v) else math.inf


def value(obj, fam, theta, kappa, extra) -> float:
    """Public name of :func:`_value`."""
    return _value(obj, fam, theta, kappa, extra)


def find_best(obj, fam, candidates: list[tuple[float, np.ndarray]], extra0: np.ndarray,
              kappa_bounds: tuple[float, float] | None, n_polish: int = 3) -> Profile:
    """The estimate: a short fit from every candidate ``(kappa, theta)`` (at its
    discount), then full fits of the ``n_polish`` best with the discount free within
    ``kappa_bounds`` (None: fixed), in order of their short fits' output error; once two
    full fits from different starts end at one minimum (:func:`_same_minimum`) the
    search is taken to have one basin there and the remaining starts are not polished
    (their short fits stay in the profile). Every fit joins the returned profile."""
    scored = sorted(((_value(obj, fam, th, k, extra0), i) for i, (k, th) in
                     enumerate(candidates)), key=lambda v: v[0])
    picked = [candidates[i] for v, i in scored[:N_QUICK] if np.isfinite(v)]
    quick = [fp for k, th in picked
             if (fp := _try(obj, fam, th, k, extra0, max_nfev=QUICK_NFEV)) is not None]
    if not quick:
        raise InfeasibleFitError(
            "no reward of the class gives a stabilising gain at any discount of the "
            "search; check that the model (A, B) is stabilisable and its units"
        )
    bounds = kappa_bounds if kappa_bounds is not None else (0.0, 0.0)
    prof = Profile(sorted(quick, key=lambda p: p.kappa), bounds)
    seen: list[float] = []
    polished: list[FitPoint] = []
    for fp in sorted(quick, key=lambda p: p.ssr):
        if len(seen) >= n_polish:
            break
        if any(abs(fp.kappa - k) <= 1e-9 * max(k, 1.0) for k in seen):
            continue
        seen.append(fp.kappa)
        kb = kappa_bounds if kappa_bounds is not None and kappa_bounds[1] > kappa_bounds[0] \
            else None
        full = _try(obj, fam, fp.theta, fp.kappa, fp.extra, kb)
        if full is not None:
            prof.add(full)
            if any(_same_minimum(full, q) for q in polished):
                break  # two starts ended in one minimum: the quick fits share its basin
            polished.append(full)
    best = prof.best  # the estimate at round-off accuracy (exact data need it)
    kb = kappa_bounds if kappa_bounds is not None and kappa_bounds[1] > kappa_bounds[0] \
        else None
    tight = _try(obj, fam, best.theta, best.kappa, best.extra, kb, max_nfev=400, tight=True)
    if tight is not None and tight.ssr <= best.ssr:
        prof.add(tight)
    return prof


def _same_minimum(a: FitPoint, b: FitPoint) -> bool:
    """Two converged full fits at one point: discount, weights and output error equal to
    round-off of the fits' tolerances (1e-6 relative; a family of exact solutions has
    distinct points of equal output error, so the weights are compared too)."""
    if not (a.converged and b.converged):
        return False
    if abs(a.kappa - b.kappa) > 1e-6 * max(abs(a.kappa), abs(b.kappa), 1e-12):
        return False
    if abs(a.ssr - b.ssr) > 1e-9 * max(abs(a.ssr), abs(b.ssr), 1e-300):
        return False
    scale = max(float(np.abs(a.theta).max()), 1e-300)
    return float(np.abs(a.theta - b.theta).max()) <= 1e-6 * scale


def polish(obj, fam, prof: Profile, pt: FitPoint) -> FitPoint | None:
    """A full fit at ``pt``'s discount from ``pt`` (a quick fit that stopped early)."""
    if pt.converged:
        return pt
    full = _try(obj, fam, pt.theta, pt.kappa, pt.extra)
    if full is not None:
        prof.add(full)
    return full


def walk(obj, fam, prof: Profile, start: FitPoint, thr: float, dk: float,
         bisect: int = 4, max_steps: int = 40, restart=None) -> tuple[float, float]:
    """The range of the discount's confidence set around ``start``: continuation in
    :math:`\\log\\kappa` from ``start`` in both directions (each point warm-started
    from the previous one; steps grow by 1.6 while inside, at most a factor 1.5, or 3
    where the profile is within a quarter of the threshold),
    the ends bisected between the last point inside and the first outside. Returns
    the ends; every fitted point joins the profile.

    ``restart(kappa, stop)``, when given, is a fit at ``kappa`` from fresh start points (the
    weight SDP's): a warm start that lands outside the set is retried from it before
    the point counts as outside. Where the weights have exact-solution directions
    (block and full structures) the warm-started local fit can stall on the cone's
    boundary although a reward of the class reaches the level; the SDP, convex at each
    discount, finds it."""
    s0 = prof.best.ssr
    lo_b, hi_b = prof.bounds
    # with exact-solution directions (restart given) a point far inside stops early
    stop = s0 + 1e-3 * thr if restart is not None else None
    ends = []
    for sign in (-1.0, 1.0):
        prev, end = start, None
        base = max(start.kappa, lo_b if lo_b > 0 else hi_b * 10.0**-DECADES)
        step = min(max(dk / base, 0.01), 0.4) if dk > 0 else 0.05
        for _ in range(max_steps):
            if (prev.kappa <= 0 and sign < 0) or (prev.kappa >= hi_b and sign > 0):
                end = prev.kappa
                break
            u = math.log(max(prev.kappa, base * 1e-12)) + sign * step
            k = min(math.exp(u), hi_b)
            if sign < 0 and lo_b <= 0 and k < hi_b * 10.0**-DECADES:
                k = 0.0  # past the smallest positive discount: tau = inf
            elif sign < 0:
                k = max(k, lo_b)
            fp = _probe(obj, fam, prof, prev, k, s0 + thr, restart, stop)
            if fp is None:
                end = prev.kappa
                break
            if fp.ssr - s0 <= thr:
                prev = fp  # deep inside (a flat profile): longer steps, bisected at the end
                cap = math.log(3.0) if fp.ssr - s0 <= 0.25 * thr else math.log(1.5)
                step = min(step * 1.6, cap)
                continue
            end = _end(obj, fam, prof, prev, fp, s0, thr, bisect, restart, stop)
            break
        ends.append(prev.kappa if end is None else end)
    return min(ends), max(ends)


def level_set(prof: Profile, thr: float) -> list[tuple[float, float]]:
    """Maximal ranges of the profiled discounts with :math:`S_p - \\min S_p \\le`
    ``thr``, their ends interpolated linearly (in :math:`\\log \\kappa` where both
    points are positive) between the last point inside and the first outside."""
    pts = [p for p in prof.points if p.converged] or prof.points
    s0 = prof.best.ssr
    rise = np.array([p.ssr - s0 for p in pts])
    ks = np.array([p.kappa for p in pts])
    inside = rise <= thr
    out, i = [], 0

    def cross(a: int, b: int) -> float:
        t = (thr - rise[a]) / max(rise[b] - rise[a], 1e-300)
        t = min(max(t, 0.0), 1.0)
        if ks[a] > 0 and ks[b] > 0:
            return float(math.exp(math.log(ks[a]) + t * (math.log(ks[b]) - math.log(ks[a]))))
        return float(ks[a] + t * (ks[b] - ks[a]))

    while i < len(pts):
        if not inside[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(pts) and inside[j + 1]:
            j += 1
        lo = ks[i] if i == 0 else cross(i, i - 1)
        hi = ks[j] if j + 1 == len(pts) else cross(j, j + 1)
        out.append((lo, hi))
        i = j + 1
    return out or [(prof.best.kappa, prof.best.kappa)]


def _probe(obj, fam, prof: Profile, near: FitPoint, kappa: float, level: float, restart,
           stop: float | None) -> FitPoint | None:
    """The profile at ``kappa``: an SDP solution already below ``stop`` (with
    ``restart``), else a fit warm-started from ``near``; one above ``level`` is retried
    from ``restart``'s fresh starts and the lower kept. Every point joins the profile."""
    fp = restart(kappa, stop, fit=False) if restart is not None else None
    if fp is None:
        fp = _try(obj, fam, near.theta, kappa, near.extra, stop_ssr=stop)
    if fp is not None:
        prof.add(fp)
    if (fp is None or fp.ssr > level) and restart is not None:
        other = restart(kappa, stop)
        if other is not None:
            prof.add(other)
            if fp is None or other.ssr < fp.ssr:
                fp = other
    return fp


def _end(obj, fam, prof: Profile, a: FitPoint, b: FitPoint, s0: float, thr: float,
         bisect: int, restart=None, stop: float | None = None) -> float:
    """Bisection of the set's end between ``a`` (inside) and ``b`` (outside)."""
    for _ in range(bisect):
        km = math.sqrt(a.kappa * b.kappa) if a.kappa > 0 and b.kappa > 0 else 0.5 * (
            a.kappa + b.kappa)
        fp = _probe(obj, fam, prof, a, km, s0 + thr, restart, stop)
        if fp is None:
            break
        if fp.ssr - s0 <= thr:
            a = fp
        else:
            b = fp
    return a.kappa


def weight_intervals(
    obj,
    prof: Profile,
    thr: np.ndarray,
    lower: np.ndarray,
    norm: np.ndarray,
    class_bounds: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(p, 2) intervals: the hull over the profile points of the conditional quadratic
    intervals with the budget left at each (module docstring), and the mask of weights
    moved by an exact-solution direction somewhere in the set (class bounds)."""
    s0 = prof.best.ssr
    p = len(prof.best.theta)
    out = np.column_stack([np.full(p, np.inf), np.full(p, -np.inf)])
    family = np.zeros(p, bool)
    for pt in prof.points:
        if not pt.converged:  # a quadratic about a point that is not a minimum
            continue
        rise = pt.ssr - s0
        if np.all(thr - rise < 0):
            continue
        _, J, Jx = obj.residual(pt.ev, pt.extra)
        Jf = np.hstack([J[:, :p], Jx])
        ne = Jx.shape[1]
        a = np.concatenate([np.zeros(p - len(norm)), norm, np.zeros(ne)])
        quad = Quadratic(np.concatenate([pt.theta, pt.extra]), Jf.T @ Jf, a, p)
        iv = quadratic_intervals(quad, np.concatenate([thr - rise, np.full(ne, np.max(thr))]),
                                 np.concatenate([lower, np.full(ne, -np.inf)]))[:p]
        null = ~np.isfinite(iv).all(1) & ~np.isnan(iv).any(1)
        family |= null
        ok = ~np.isnan(iv[:, 0])
        out[ok, 0] = np.minimum(out[ok, 0], iv[ok, 0])
        out[ok, 1] = np.maximum(out[ok, 1], iv[ok, 1])
    # a weight no converged point bounds (every fit stopped at its evaluation budget) is
    # not measured: its interval is the class's, not the estimate's zero width
    unbounded = np.isinf(out[:, 0]) & (out[:, 0] > 0)
    out[unbounded, 0] = np.maximum(lower[unbounded], class_bounds[unbounded, 0])
    out[unbounded, 1] = class_bounds[unbounded, 1]
    best = prof.best.theta
    out[:, 0] = np.minimum(out[:, 0], best)  # the estimate lies in its own interval
    out[:, 1] = np.maximum(out[:, 1], best)
    out[family] = class_bounds[family]
    return out, family
