"""Output-error fit of the weights inside the reward class (bounded Gauss-Newton).

The weights stay in the class :math:`H_X \\succeq 0`, :math:`H_F \\succ 0` by their
parametrisation (:class:`Parametrisation`):

* **diagonal** structures: shifted logarithms :math:`x = \\log(\\theta + \\epsilon)`,
  :math:`\\epsilon` a millionth of each weight's start: steps are multiplicative for
  weights spanning decades, the gradient :math:`\\partial\\theta/\\partial x =
  \\theta + \\epsilon` never vanishes (a plain logarithm's does, and a weight that
  reaches ~0 sticks there), and :math:`\\theta = 0` is reached exactly at the bound
  :math:`x = \\log\\epsilon` (force weights at :math:`10^{-9}`);
* **block / full** structures: one Cholesky factor per symmetric block,
  :math:`H_b = L_b L_b^T`, which is positive semidefinite for every value.

:math:`\\kappa = 1/\\tau` is bounded by the ``tau_bounds`` (:math:`\\kappa = 0` is the
undiscounted problem). The scale of the weights does not change the gain, so a
residual row :math:`\\rho (a^T \\theta - a^T \\theta_0)` holds the normalisation.
The solver is :func:`scipy.optimize.least_squares` (trust-region reflective, Jacobian
scaling) with the analytic Jacobians of :mod:`invopt.inverse.objective`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from invopt.errors import InfeasibleFitError, ShapeError
from invopt.inverse.objective import Evaluation, GainFamily
from invopt.rewards import RewardStructure

__all__ = ["FitPoint", "Parametrisation", "fit_point"]

FORCE_FLOOR = 1e-9
SHIFT = 1e-6  # the log shift, relative to each weight's start
LSMR_PARAMS = 400  # n = 48 full (1313): an SVD of the augmented Jacobian 2.3 s, LSMR ~0.1 s


class Parametrisation:
    """Unconstrained (or simply bounded) coordinates ``x`` of the weights ``theta``."""

    def __init__(self, structure: RewardStructure, theta0: np.ndarray | None = None) -> None:
        self.s = structure
        self.diagonal = structure.nonnegative
        p = structure.n_params
        self.pX = len(structure.state_terms)
        if not self.diagonal:
            self.blocks = list(structure.blocks)
            self.tri = [np.tril_indices(len(b)) for b in self.blocks]
            self.nx = sum(len(i[0]) for i in self.tri)
            # per block: the upper entries (a, b) of L L^T and the lower ones (c, d) of L,
            # and their masks delta_ac, delta_bc for d(L L^T)_ab / dL_cd
            self._idx = []
            for b, (i, j) in zip(self.blocks, self.tri, strict=True):
                ua, ub = np.triu_indices(len(b))
                self._idx.append((ua, ub, i, j, ua[:, None] == i[None, :],
                                  ub[:, None] == i[None, :], b[ua, ub]))
        else:
            self.nx = p
            # shifted logarithms x = log(theta + eps): multiplicative steps for weights
            # spanning decades, a gradient that never vanishes (a weight at zero can
            # come back) and zero itself at the bound x = log(eps)
            t0 = np.ones(p) if theta0 is None else np.abs(np.asarray(theta0, float))
            self.eps = SHIFT * np.maximum(t0, 1e-6 * max(float(t0.max()), 1e-300))
            self.floor = np.zeros(p)
            self.floor[self.pX :] = FORCE_FLOOR

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.full(self.nx, -np.inf)
        if self.diagonal:
            lo = np.log(self.floor + self.eps)
        return lo, np.full(self.nx, np.inf)

    def to_x(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, float)
        if self.diagonal:
            return np.log(np.maximum(theta, self.floor) + self.eps)
        out = []
        for b, (i, j) in zip(self.blocks, self.tri, strict=True):
            H = theta[b]
            lam, V = np.linalg.eigh(0.5 * (H + H.T))
            floor = 1e-6 * max(lam.max(), 1e-300)  # room to move off a singular block
            L = np.linalg.cholesky((V * np.maximum(lam, floor)) @ V.T)
            out.append(L[i, j])
        return np.concatenate(out)

    def to_theta(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``theta`` and :math:`\\partial\\theta/\\partial x` (p, nx)."""
        p = self.s.n_params
        if self.diagonal:
            ex = np.exp(np.asarray(x, float))
            return np.maximum(ex - self.eps, 0.0), np.diag(ex)
        theta = np.zeros(p)
        D = np.zeros((p, self.nx))
        start = 0
        for b, (ua, ub, i, j, ac, bc, terms) in zip(self.blocks, self._idx, strict=True):
            k, nl = len(b), len(i)
            L = np.zeros((k, k))
            L[i, j] = x[start : start + nl]
            H = L @ L.T
            theta[terms] = H[ua, ub]
            # d(L L^T)_ab / dL_cd = delta_ac L_bd + delta_bc L_ad
            D[terms, start : start + nl] = ac * L[ub][:, j] + bc * L[ua][:, j]
            start += nl
        return theta, D


@dataclasses.dataclass(frozen=True, eq=False)
class FitPoint:
    """One fitted point: weights, kappa, nuisance, whitened output error ``ssr`` and
    the gain family's evaluation there."""

    theta: np.ndarray
    kappa: float
    extra: np.ndarray
    ssr: float
    ev: Evaluation
    converged: bool = True


def normalised(s, theta, extra, norm: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """``theta`` and the nuisance ``extra`` (the affine term scales with :math:`P`) scaled
    onto the class's normalisation :math:`\\sum_k c_k \\theta_k = \\sum_k c_k` over the
    force terms (``norm``: the :math:`c_k`, default their traces).

    Raises
    ------
    ShapeError
        When :math:`\\sum_k c_k \\theta_k \\le 0` (no positive force weight).
    """
    if norm is None:
        norm = np.array([np.trace(E) for E in s.force_basis])
    theta = np.asarray(theta, float)
    rhs0 = float(np.concatenate([np.zeros(len(s.state_terms)), norm]) @ theta)
    if not rhs0 > 0:
        raise ShapeError(f"expected positive force weights at the start, found {theta}")
    c = float(np.sum(norm)) / rhs0
    return theta * c, np.asarray(extra, float) * c


def point_at(obj, fam: GainFamily, theta: np.ndarray, kappa: float, extra: np.ndarray
             ) -> FitPoint | None:
    """A profile point at a start, without a fit: the start on the normalisation (as
    :func:`fit_point` leaves it) and its output error; None where the gain is undefined."""
    try:
        theta, extra = normalised(fam.structure, theta, extra, getattr(obj, "norm", None))
        ev = fam(theta, kappa)
        r = obj.residual(ev, extra)[0]
    except (InfeasibleFitError, ShapeError, np.linalg.LinAlgError, ValueError):
        return None
    ssr = float(r @ r) + obj.const
    return FitPoint(theta, kappa, extra, ssr, ev) if math.isfinite(ssr) else None


def fit_point(
    obj,
    fam: GainFamily,
    theta0: np.ndarray,
    kappa0: float,
    extra0: np.ndarray,
    kappa_bounds: tuple[float, float] | None = None,
    norm: np.ndarray | None = None,
    max_nfev: int = 200,
    tight: bool = False,
    stop_ssr: float | None = None,
) -> FitPoint:
    """Minimise the objective over the weights (and :math:`\\kappa` within
    ``kappa_bounds`` when given; else it stays at ``kappa0``) from a start point.
    ``tight``: tolerances at round-off (the final estimate; else 1e-9, enough for the
    profile's points). ``stop_ssr``: stop (converged) as soon as the output error is
    below it (a profile point deep inside its confidence set need not be polished to
    round-off). ``norm`` (one coefficient per force term, default their traces)
    fixes the scale:
    :math:`\\sum_k c_k \\theta_k` keeps its value at the start.

    Raises
    ------
    InfeasibleFitError
        When the gain family is undefined at the start point.
    """
    from scipy.optimize import least_squares

    s = fam.structure
    if norm is None:
        norm = np.array([np.trace(E) for E in s.force_basis])
    a = np.concatenate([np.zeros(len(s.state_terms)), norm])
    rhs = float(norm.sum())  # the class's normalisation, sum_k c_k theta_k = sum_k c_k
    theta0, extra0 = normalised(s, theta0, extra0, norm)
    par = Parametrisation(s, theta0)
    free_k = kappa_bounds is not None
    ne = len(extra0)
    x0 = np.concatenate([par.to_x(theta0), [kappa0] if free_k else [], extra0])
    lo, hi = par.bounds()
    lo = np.concatenate([lo, [kappa_bounds[0]] if free_k else [], np.full(ne, -np.inf)])
    hi = np.concatenate([hi, [kappa_bounds[1]] if free_k else [], np.full(ne, np.inf)])
    x0 = np.clip(x0, lo, hi)
    nx = par.nx
    cache: dict[bytes, tuple] = {}

    def unpack(x):
        theta, D = par.to_theta(x[:nx])
        kappa = float(x[nx]) if free_k else kappa0
        return theta, D, kappa, x[nx + int(free_k) :]

    def evaluate(x, derivatives: bool = True):
        """The evaluation at ``x``, its residual and (``derivatives``) the Jacobians: the
        solver's rejected trial points are never differentiated."""
        key = x.tobytes()
        if key not in cache:
            theta, D, kappa, extra = unpack(x)
            ev = fam(theta, kappa, lazy=True)
            cache.clear()
            cache[key] = [ev, obj.vector(ev, extra), None, None, D]
        hit = cache[key]
        if derivatives and hit[2] is None:
            _, hit[2], hit[3] = obj.residual(hit[0], unpack(x)[3])
        return hit

    try:
        _, r0, J0, _, D0 = evaluate(x0)
    except (InfeasibleFitError, np.linalg.LinAlgError) as exc:
        raise InfeasibleFitError(
            f"the start point of the weight fit is not feasible: {exc}") from exc
    rho = 10.0 * max(float(np.linalg.norm(J0[:, : s.n_params] @ D0)), 1.0) / max(rhs, 1e-300)
    big = 1e6 * max(float(np.linalg.norm(r0)), 1.0)
    size = len(r0) + 1

    def fun(x):
        try:
            _, r, _, _, _ = evaluate(x, derivatives=False)
        except (InfeasibleFitError, np.linalg.LinAlgError, FloatingPointError, ShapeError):
            return np.full(size, big / np.sqrt(size))
        theta = par.to_theta(x[:nx])[0]
        return np.append(r, rho * (a @ theta - rhs))

    last_good = [x0]  # the last point differentiated: where the fit can end safely

    def jac(x):
        try:
            _, _, J, Jx, D = evaluate(x)
        except (InfeasibleFitError, np.linalg.LinAlgError, FloatingPointError, ShapeError):
            return np.zeros((size, len(x)))
        last_good[0] = x
        cols = [J[:, : s.n_params] @ D]
        if free_k:
            cols.append(J[:, s.n_params : s.n_params + 1])
        cols.append(Jx)
        top = np.hstack(cols)
        bottom = np.concatenate([rho * (a @ D), np.zeros(len(x) - nx)])
        return np.vstack([top, bottom])

    stopped = [False]

    def callback(intermediate_result):
        if stop_ssr is not None and 2.0 * intermediate_result.cost <= stop_ssr:
            stopped[0] = True
            raise StopIteration

    with np.errstate(all="ignore"):
        tol = 1e-15 if tight else 1e-9
        # above LSMR_PARAMS parameters the trust-region step is solved iteratively: the
        # exact solver's SVD of the bound-augmented Jacobian (p + rows, p) costs seconds
        res = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                            ftol=tol, xtol=tol, gtol=min(tol, 1e-10), max_nfev=max_nfev,
                            tr_solver="lsmr" if len(x0) > LSMR_PARAMS else "exact",
                            callback=callback if stop_ssr is not None else None)
    ok = bool((res.status > 0 or stopped[0]) and res.nfev < max_nfev)
    ends = [unpack(x) for x in (res.x, last_good[0])] + [(theta0, None, kappa0, extra0)]
    for theta, _, kappa, extra in ends:  # the last: the start itself, which evaluated
        c = rhs / float(a @ theta)
        theta, extra = theta * c, np.asarray(extra, float) * c  # exactly on the normalisation
        try:
            ev = fam(theta, kappa)
            break
        except InfeasibleFitError:
            # the end point is on the class's edge: its gain leaves a marginal mode (an
            # unweighted integrator at tau = inf), so the derivatives there do not exist;
            # the fit ends at the last point it differentiated (or its start: its
            # parametrisation rounds a weight of 1e-14 to 0), not a minimum
            ok = False
    else:
        raise InfeasibleFitError("the weight fit ended where the gain family is undefined")
    r = obj.residual(ev, extra)[0]
    return FitPoint(theta, kappa, np.asarray(extra, float), float(r @ r) + obj.const, ev, ok)
