"""Fitting the MPC class by first-step output error: start points, multi-start, structure search.

The output error :math:`\\tfrac12 \\lVert \\rho(w) \\rVert^2` of
:class:`~invopt.inverse.mpc_output.FirstStep` is not convex in the state weights
:math:`w` (:math:`w / \\alpha`, force weight one): from a poor start Gauss-Newton stops
in local minima whose residual is well above the noise. So:

* **start points** (:func:`start_points`): equal weights at the best common scale
  (a one-dimensional scan, :func:`scale_scan`), the inverse KKT fit of *pseudo-plans*
  (the applied forces of the solve's next :math:`N` steps taken as its plan; linear,
  :mod:`invopt.inverse.kkt`) and log-uniform random draws;
* **multi-start** (:func:`multi_start`): bounded Gauss-Newton
  (``scipy.optimize.least_squares``, trust-region reflective, :math:`w \\ge 0`: a weight
  can reach zero and leave it, which a log parametrisation cannot) from each start until
  one ends at the noise level measured between solves, then basin hops from the best
  while none does; the minima above the best by more than the noise allows are reported
  as rejected local minima;
* **structure** (:func:`search_structure`): horizon :math:`N` and MPC step
  :math:`\\Delta t` (in control ticks) are discrete; from a start structure the search
  moves to the best neighbour (:math:`N \\pm 1`, :math:`\\Delta t \\pm 1` tick),
  refitting warm-started weights on a common set of solves, until no neighbour is
  better. Every structure tried is reported with its residual (its support).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator

import numpy as np

from invopt.errors import InfeasibleFitError
from invopt.inverse.mpc_inputs import MPCInputs
from invopt.inverse.mpc_output import FirstStep

#: Upper bound of a state weight over the force weight: beyond it the force cost is lost in
#: the round-off of the QP's Hessian (which must stay positive definite), and the force
#: weight is as good as zero.
W_MAX = 1e12

__all__ = ["W_MAX", "FitSettings", "StartResult", "at_noise_level", "fit_class",
           "gauss_newton", "kkt_start",
           "multi_start", "scale_scan", "search_structure", "start_points"]


@dataclasses.dataclass
class StartResult:
    """One start of :func:`multi_start`: where it began and ended, and its cost."""

    name: str
    start: np.ndarray
    w: np.ndarray
    cost: float
    nfev: int
    accepted: bool = False


def gauss_newton(problem: FirstStep, w0: np.ndarray, max_nfev: int = 30,
                 tol: float = 1e-10, target_rms: float = 0.0, chunk: int = 8
                 ) -> tuple[np.ndarray, float, int]:
    """Bounded Gauss-Newton from ``w0``; ``(w, cost, nfev)`` with cost
    :math:`\\tfrac12 \\lVert \\rho \\rVert^2`.

    Runs in chunks of ``chunk`` evaluations and stops early once the rms residual is at
    most ``target_rms`` or a chunk no longer lowers the cost by a thousandth.
    """
    from scipy.optimize import least_squares

    w = np.clip(np.asarray(w0, float), 0.0, W_MAX)
    r = problem.residuals(w)
    cost, used, m = 0.5 * float(r @ r), 0, max(problem.m, 1)
    while used < max_nfev and np.sqrt(2.0 * cost / m) > target_rms:
        n = min(chunk, max_nfev - used)
        res = least_squares(problem.residuals, w, jac=problem.jacobian,
                            bounds=(0.0, W_MAX), method="trf", x_scale="jac", max_nfev=n,
                            ftol=tol, xtol=tol, gtol=tol)
        used += int(res.nfev)
        w_new = np.clip(res.x, 0.0, W_MAX)
        r = problem.residuals(w_new)
        new = 0.5 * float(r @ r)
        if new < cost:
            w, done = w_new, new > (1.0 - 1e-3) * cost or res.status != 0
            cost = new
        else:
            done = True
        if done:
            break
    return w, cost, used


def scale_scan(problem: FirstStep, shape: np.ndarray, low: float = 1e0, high: float = 1e10,
               points: int = 21) -> float:
    """The scale :math:`c` of ``w = c * shape`` with the smallest output error (log grid)."""
    grid = np.exp(np.linspace(np.log(low), np.log(high), points))
    costs = [float(np.sum(problem.residuals(c * shape) ** 2)) for c in grid]
    return float(grid[int(np.argmin(costs))])


def kkt_start(inputs: MPCInputs, active_tol: float = 1e-6) -> np.ndarray | None:
    """State weights over the force weight from the inverse KKT fit of pseudo-plans
    (``inputs.future``); ``None`` when it has no positive force weight."""
    from invopt.inverse.kkt_matrix import N_W, KKTStatistics, kkt_matrix
    from invopt.inverse.kkt_qp import min_quadratic
    from invopt.mpc_qp import build_qp

    stats = KKTStatistics()
    for i in range(len(inputs)):
        qp = build_qp(inputs.x0[i], inputs.X_ref[i], inputs.contacts[i], inputs.mass,
                      inputs.inertia_w[i], inputs.r[i], float(inputs.yaw[i]), inputs.dt,
                      np.ones(N_W), 1.0, inputs.mu, inputs.f_max)
        if qp.n == 0:
            continue
        D, Ga = kkt_matrix(qp, inputs.future[i].reshape(-1)[qp.columns], active_tol)
        stats.add(D, Ga)
    g = np.diag(stats.gram)
    if stats.n_solves == 0 or not g[:N_W].any():
        return None
    try:
        theta, _ = min_quadratic(stats.sigma + 1e-12 * np.diag(g), np.arange(N_W + 1) < N_W)
    except InfeasibleFitError:  # a start point only: skip it when its QP fails
        return None
    return theta[:N_W] / theta[N_W] if theta[N_W] > 0 else None


def start_points(problem: FirstStep, n_random: int = 2, seed: int = 0, kkt: bool = True
                 ) -> Iterator[tuple[str, np.ndarray]]:
    """Named start points, made as they are asked for (module docstring): equal weights,
    the inverse KKT of pseudo-plans, then random draws."""
    yield "equal weights", np.full(12, scale_scan(problem, np.ones(12)))
    if kkt:
        w = kkt_start(problem.inputs)
        if w is not None and np.all(np.isfinite(w)):
            yield "inverse KKT of pseudo-plans", w
    rng = np.random.default_rng(seed)
    for k in range(n_random):
        shape = np.exp(rng.uniform(np.log(1e-2), np.log(1e2), 12))
        yield f"random {k + 1}", scale_scan(problem, shape, points=11) * shape


def at_noise_level(rms: float, noise_rms: float, m: int, resolution: float) -> bool:
    """Whether an rms residual of ``m`` residuals is the force noise alone: the chi-square
    bound :math:`\\mathrm{rms}^2 \\le \\sigma^2 (1 + 3 \\sqrt{2 / m}) + r^2` with
    :math:`\\sigma` the noise measured between solves and :math:`r` the resolution."""
    return bool(rms ** 2 <= noise_rms ** 2 * (1.0 + 3.0 * np.sqrt(2.0 / max(m, 1)))
                + resolution ** 2)


def multi_start(problem: FirstStep, starts: Iterable[tuple[str, np.ndarray]],
                max_nfev: int = 40, noise_rms: float = 0.0, resolution: float = 1e-6,
                hops: int = 8, seed: int = 0) -> tuple[np.ndarray, list[StartResult]]:
    """Fits from the starts in turn until one ends at the noise level
    (:func:`at_noise_level`); if none does, up to ``hops`` basin hops: the best minimum's
    non-zero weights scaled by :math:`e^{\\xi}`, :math:`\\xi \\sim N(0, 1)`, refitted
    (a minimum above the noise is a local one: measured, z and vz traded against each
    other at 1.4 times the noise from every start, left by 2 of 8 hops). Minima above the
    best by more than the noise allows (:math:`c > c_{best} (1 + 3 \\sqrt{2 / m})`,
    ``m`` residuals) are rejected local minima. Returns the best weights and every
    start's result.
    """
    m = max(problem.m, 1)
    results: list[StartResult] = []

    def done(cost: float) -> bool:
        return at_noise_level(np.sqrt(2.0 * cost / m), noise_rms, m, resolution)

    for name, w0 in starts:
        w, cost, nfev = gauss_newton(problem, w0, max_nfev=max_nfev)
        results.append(StartResult(name, np.asarray(w0, float), w, cost, nfev))
        if done(cost):
            break
    rng = np.random.default_rng(seed)
    for k in range(hops):
        best = min(results, key=lambda r: r.cost)
        if done(best.cost):
            break
        w0 = best.w * np.exp(rng.standard_normal(best.w.size))
        w, cost, nfev = gauss_newton(problem, w0, max_nfev=max_nfev)
        results.append(StartResult(f"hop {k + 1}", w0, w, cost, nfev))
    results.sort(key=lambda r: r.cost)
    best = results[0]
    limit = best.cost * (1.0 + 3.0 * np.sqrt(2.0 / m)) + 0.5 * m * resolution ** 2
    for r in results:
        r.accepted = bool(r.cost <= limit)
    return best.w, results


Structure = tuple[int, int]  # (horizon N, MPC step in control ticks)


def search_structure(evaluate: Callable[[Structure, np.ndarray], tuple[float, np.ndarray]],
                     start: Structure, w0: np.ndarray, horizons: range, steps: range,
                     max_rounds: int = 3, max_evaluations: int = 1000
                     ) -> tuple[Structure, np.ndarray, dict[Structure, float]]:
    """Coordinate hill climb over (horizon, step) from ``start`` (module docstring).

    Each round climbs the horizon at the current step (moving to a better neighbour
    :math:`N \\pm 1` until none is), then the step at that horizon; rounds repeat while
    the step moved. The horizon first: at the solve period (the MIT convention:
    :math:`\\Delta t` is the solve period) the cost is unimodal in :math:`N` near its
    minimum, while along :math:`N \\Delta t \\approx` const it is not.
    ``evaluate(structure, w_start)`` returns ``(cost, w)`` on a common set of solves.
    At most ``max_evaluations`` structures are evaluated. Returns the best structure, its
    weights and the cost of every structure tried.
    """
    costs: dict[Structure, float] = {}
    weights: dict[Structure, np.ndarray] = {}
    costs[start], weights[start] = evaluate(start, w0)

    def climb(current: Structure, axis: int, allowed: range) -> Structure:
        while True:
            moved = False
            for delta in (-1, 1):
                cand = list(current)
                cand[axis] += delta
                c = (cand[0], cand[1])
                if c[axis] not in allowed:
                    continue
                if c not in costs and len(costs) >= max_evaluations:
                    return current
                if c not in costs:
                    costs[c], weights[c] = evaluate(c, weights[current])
                if costs[c] < costs[current]:
                    current, moved = c, True
                    break
            if not moved:
                return current

    current = start
    for _ in range(max_rounds):
        current = climb(current, 0, horizons)
        step_before = current[1]
        current = climb(current, 1, steps)
        if current[1] == step_before:
            break
    return current, weights[current], costs


@dataclasses.dataclass(frozen=True)
class FitSettings:
    """Sizes of the stages of :func:`fit_class` (see :class:`invopt.inverse.mpc.InverseMPC`)."""

    screen_solves: int = 60
    search_solves: int = 120
    n_random: int = 2
    seed: int = 0
    resolution: float = 1e-4
    hops: int = 8


def fit_class(problem: Callable[[Structure, int | None], FirstStep], start: Structure,
              horizons: range, steps: range, noise_rms: float, budget: int,
              settings: FitSettings) -> tuple[Structure, np.ndarray, list[StartResult],
                                              dict[Structure, float], int]:
    """The search of the module docstring: the starts at the start structure (until one
    ends at the noise level), the structure search from the best, then (unless the fit
    there is at the noise level) the starts again at the structure found, and the search
    again if one of them wins.

    ``problem(structure, n)`` is the output-error problem of ``n`` solves (evenly spaced,
    the same solves for every structure). Returns the structure, its weights, the starts'
    results, the cost of every structure tried and the screening problem's size.
    """
    cfg = settings

    def evaluate(st: Structure, w0: np.ndarray) -> tuple[float, np.ndarray]:
        w1, cost, _ = gauss_newton(problem(st, cfg.search_solves), w0, max_nfev=8)
        return cost, w1

    # the starts at the start structure (until one is at the noise level), the structure
    # search from the best, then the starts again where the search ended unless it is there
    screen = problem(start, cfg.screen_solves)
    w, results = multi_start(screen, start_points(screen, cfg.n_random, cfg.seed),
                             noise_rms=noise_rms, resolution=cfg.resolution,
                             hops=cfg.hops, seed=cfg.seed)
    best, w, costs = search_structure(evaluate, start, w, horizons, steps,
                                      max_evaluations=budget)
    screen = problem(best, cfg.screen_solves)
    r = screen.residuals(w)
    if best != start and not at_noise_level(float(np.sqrt(np.mean(r ** 2))), noise_rms,
                                            screen.m, cfg.resolution):
        points = [("structure search", w),
                  *start_points(screen, cfg.n_random, cfg.seed)]
        w_ms, results = multi_start(screen, points, noise_rms=noise_rms,
                                    resolution=cfg.resolution, hops=cfg.hops, seed=cfg.seed)
        if results[0].name != "structure search":
            best, w, more = search_structure(evaluate, best, w_ms, horizons, steps,
                                             max_evaluations=max(budget - len(costs), 1))
            costs.update(more)
        else:
            w = w_ms
    return best, w, results, costs, screen.m
