"""Inverse MPC from closed-loop data: the MPC class fitted to the forces a robot was given.

A log from a real robot (or any log without the MPC's plans) has states, contacts, foot
positions, commands and the applied forces. :class:`InverseMPC` finds the stage weights
:math:`w` (12, MPC state order), the force weight :math:`\\alpha`, the horizon
:math:`N` and the MPC step :math:`\\Delta t` for which the MPC's *first-step* forces,
re-solved from the logged inputs, match the applied ones:

.. math::

    \\min_{w \\ge 0,\\, N,\\, \\Delta t} \\sum_i \\lVert f_i - u^\\star_{0}(x_{0,i},
    X_{ref,i}, c_i, r_i;\\, w / \\alpha, N, \\Delta t) \\rVert^2

(:mod:`invopt.inverse.mpc_output`: the QP of :mod:`invopt.mpc_qp` solved by DAQP, the
Jacobian by the implicit function theorem on its active set). Non-convex: multi-start
and a hill climb over :math:`(N, \\Delta t)` (:mod:`invopt.inverse.mpc_fit`). The
inputs come from the log's ``ctrl.mpc.*`` columns when it has them, else from a replay
of the controller's conventions (``replay``; for this project's stack
:class:`controllers.mpc.replay.StackReplay`, which ``invopt fit --model mpc`` passes).

Weights are reported normalised like :class:`~invopt.inverse.kkt.InverseKKT`'s (state
weights sum to one, the force weight on the same scale) with 95 % confidence intervals
(:mod:`invopt.inverse.mpc_intervals`, through the toolkit's
:mod:`invopt.inverse.confidence`: profile intervals on the Gauss-Newton quadratic, noise
level from the residuals, a sandwich-adjusted threshold over blocks of solves) and
"identified" when an interval lies within ``identified_factor`` of its estimate.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from invopt.errors import ConfigError, NotFittedError
from invopt.inverse.mpc_inputs import MPCInputs, PlanSource
from invopt.inverse.mpc_output import FirstStep
from invopt.inverse.params import Estimator
from invopt.log import Log
from invopt.robot_data import MPC_STATE_NAMES

__all__ = ["MPC_TERMS", "InverseMPC"]

MPC_TERMS = (*MPC_STATE_NAMES, "force")


class InverseMPC(Estimator):
    """Fit the MPC class (weights, horizon, step) to closed-loop data by first-step output error.

    Parameters
    ----------
    replay : callable, optional
        ``replay(log)`` returns the inputs' source for a log without plans: an object with
        ``inputs(horizon, dt_ticks) -> MPCInputs``, ``period``, ``control_hz``,
        ``period_support``, ``force_source`` and ``command_source``
        (e.g. :class:`controllers.mpc.replay.StackReplay`).
    horizons : range
        Horizons :math:`N` searched.
    steps : range, optional
        MPC steps searched, control ticks (default: half to twice the solve period).
    start : (int, int), optional
        Start of the search (default: ``N = 10`` and the solve period).
    n_random : int
        Random start points besides equal weights and the inverse KKT of pseudo-plans.
    screen_solves, search_solves : int
        Solves used by the multi-start and by the structure search.
    max_structures : int
        Structures (horizon, step) the search may evaluate (half as many for a log whose
        forces are not held between solves); a search that stops at this budget leaves the
        log unexplained.
    max_solves : int, optional
        Solves of the final fit, evenly spaced (``None``: all).
    level : float
        Confidence level of the intervals.
    identified_factor : float
        An identified weight's interval lies within this factor of the estimate on both
        sides (:func:`invopt.inverse.confidence.identified`).
    r2_explained : float
        Share of the applied force variance the fitted class must reproduce.
    max_autocorrelation : float
        The log is explained by the class when, besides ``r2_explained``, the misfit is
        noise: at the force noise measured between solves, or uncorrelated from one solve
        to the next (lag-one correlation of the residuals at most this; a systematic misfit
        of another controller is correlated over the solves), and the structure found is
        not at an edge of the searched ranges.
    resolution : float
        Numerical resolution of the re-solved forces, N (solver tolerances): the floor of
        the residuals' noise in the intervals and in the multi-start's acceptance.
    random_state : int

    Attributes
    ----------
    weights_, intervals_, identified_ : dict
        Term (:data:`MPC_TERMS`) -> normalised weight, ``(low, high)`` (a tuple of two
        floats, as every estimator's), bool.
    theta_ : ndarray (13,)
        The normalised weights.
    horizon_, dt_, dt_ticks_ : int, float, int
    structure_support_ : dict
        ``"N,ticks"`` -> rms first-step residual (N) of every structure tried.
    r2_, rms_ : float
        On the first-step forces of the final fit.
    residual_ : float
        Relative misfit of those forces, :math:`\\sqrt{1 - R^2}` (the ``residual_`` of
        every estimator of :mod:`invopt.inverse`).
    noise_rms_ : float
        Force noise estimated from the forces between solves (N, ``nan`` if unknown).
    explained_ : bool
    starts_ : list of dict
    source_, method_ : str
    n_solves_ : int
    P_, g_, H_F_, reduced_
        The receding-horizon Q function (:mod:`invopt.inverse.mpc_value`), in the form
        :meth:`controllers.qgradient.QFunction.from_estimator` reads.
    """

    _PARAMS = ("replay", "horizons", "steps", "start", "n_random", "screen_solves",
               "search_solves", "max_structures", "max_solves", "level", "identified_factor",
               "r2_explained", "max_autocorrelation", "resolution", "random_state")

    def __init__(self, replay: Callable[[Log], Any] | None = None,
                 horizons: range = range(3, 21), steps: range | None = None,
                 start: tuple[int, int] | None = None, n_random: int = 2,
                 screen_solves: int = 60, search_solves: int = 120,
                 max_structures: int = 16,
                 max_solves: int | None = 800, level: float = 0.95,
                 identified_factor: float = 1.05, r2_explained: float = 0.95,
                 max_autocorrelation: float = 0.3, resolution: float = 1e-4,
                 random_state: int = 0) -> None:
        self.replay = replay
        self.horizons = horizons
        self.steps = steps
        self.start = start
        self.n_random = n_random
        self.screen_solves = screen_solves
        self.search_solves = search_solves
        self.max_structures = max_structures
        self.max_solves = max_solves
        self.level = level
        self.identified_factor = identified_factor
        self.r2_explained = r2_explained
        self.max_autocorrelation = max_autocorrelation
        self.resolution = resolution
        self.random_state = random_state

    # -- fitting ---------------------------------------------------------------------
    def _source(self, log: Log) -> Any:
        from invopt.inverse.kkt_log import has_plans

        if has_plans(log):
            return PlanSource(log)
        if self.replay is None:
            raise ConfigError(
                "the log carries no MPC plans, so the MPC's inputs must be rebuilt from it: pass "
                "replay= (for this project's locomotion stack "
                "controllers.mpc.replay.StackReplay; `invopt fit --model mpc` does)",
                key="replay")
        return self.replay(log)

    def fit(self, log: Log | str) -> InverseMPC:
        """Fit to a :class:`~invopt.log.Log` (or a Parquet path)."""
        import time

        from invopt.inverse.mpc_fit import FitSettings, fit_class

        clock = [time.perf_counter()]
        log = log if isinstance(log, Log) else Log.read(log)
        src = self._source(log)
        clock.append(time.perf_counter())
        horizons, steps, start = self._ranges(src)
        self._horizons, self._steps = horizons, steps
        future = (max(horizons) - 1) * max(steps)
        if len(log) < future + 4 * max(int(src.period), 1):
            raise ConfigError(
                f"the log has {len(log)} ticks; the MPC structures searched (horizons up to "
                f"{max(horizons)} steps of up to {max(steps)} ticks) need {future} ticks of "
                "the log's own future after each solve and at least 4 solves: fit a longer "
                "log (10 s or more)", key="log")
        common = src.inputs(max(horizons), max(steps)).ticks
        problems: dict[tuple[int, int, int], FirstStep] = {}

        def problem(st: tuple[int, int], n: int | None, final: bool = False) -> FirstStep:
            """``n`` solves (all: ``None``) of the solves every structure has (the final
            fit: of all the solves this structure has)."""
            key = (*st, -1 if n is None else n, final)
            if key not in problems:
                inp = src.inputs(*st)
                pool = inp.ticks if final else common
                ticks = pool if n is None else _spread(pool, n)
                problems[key] = FirstStep(inp.subset(np.isin(inp.ticks, ticks)))
            return problems[key]

        noise = float(np.nan_to_num(np.sqrt(src.period_support.get("sigma2", 0.0))))
        clock.append(time.perf_counter())
        # a log whose forces are not held (no solve period) gets half the budget
        self._budget = (self.max_structures if src.period > 1 else
                        max(self.max_structures // 2, 1))
        best, w, results, costs, screen_m = fit_class(
            problem, start, horizons, steps, noise, self._budget,
            FitSettings(self.screen_solves, self.search_solves, self.n_random,
                        self.random_state, self.resolution))
        clock.append(time.perf_counter())
        self._finish(src, best, w, results, costs, problem, screen_m)
        clock.append(time.perf_counter())
        self.timings_ = dict(zip(("inputs", "setup", "search", "final"),
                                 np.diff(clock).tolist(), strict=True))
        self.meta_ = log.meta
        return self

    def _ranges(self, src: Any) -> tuple[range, range, tuple[int, int]]:
        if isinstance(src, PlanSource):
            i = src.inputs(0)
            return range(i.horizon, i.horizon + 1), range(i.dt_ticks, i.dt_ticks + 1), (
                i.horizon, i.dt_ticks)
        p = int(src.period)
        # no solve period (forces not held): a solve every tick, the MPC step unknown:
        # steps up to twice MIT's 26 ms, from MIT's
        mit = max(round(0.026 * float(src.control_hz)), 1)
        steps = self.steps or (range(max(1, p // 2), 2 * p + 1) if p > 1 else
                               range(1, 2 * mit + 1))
        horizons = self.horizons
        start = self.start or (10 if 10 in horizons else horizons[len(horizons) // 2],
                               p if p > 1 else mit)
        if start[0] not in horizons or start[1] not in steps:
            raise ConfigError(f"start {start} is outside the searched horizons "
                              f"{horizons} and steps {steps}", key="start")
        return horizons, steps, start

    def _finish(self, src: Any, best: tuple[int, int], w: np.ndarray, results: list,
                costs: dict, problem: Callable, screen_m: int) -> None:
        from invopt.inverse.mpc_fit import at_noise_level, gauss_newton

        final = problem(best, self.max_solves, final=True)
        w, _, _ = gauss_newton(final, w, max_nfev=30, target_rms=0.01 * self.resolution)
        self.w_ = w
        self.horizon_, self.dt_ticks_ = int(best[0]), int(best[1])
        self.dt_ = best[1] / float(src.control_hz)
        self.period_ = int(src.period)
        n_search = problem(best, self.search_solves).m
        self.structure_support_ = {f"{N},{d}": float(np.sqrt(2.0 * c / max(n_search, 1)))
                                   for (N, d), c in sorted(costs.items())}
        self.starts_ = [{"start": r.name, "rms": float(np.sqrt(2.0 * r.cost / max(screen_m, 1))),
                         "accepted": r.accepted} for r in results]
        self.inputs_ = final.inputs
        self._intervals(final, w)
        r = final.residuals(w)
        y = final.y
        sst = float(np.sum((y - y.mean()) ** 2))
        self.rms_ = float(np.sqrt(np.mean(r ** 2)))
        self.r2_ = float(1.0 - np.sum(r ** 2) / sst) if sst > 0 else float("nan")
        self.residual_ = float(np.sqrt(np.sum(r ** 2) / sst)) if sst > 0 else float("nan")
        sup = dict(src.period_support)
        self.period_support_ = sup
        self.noise_rms_ = float(np.sqrt(sup["sigma2"])) if "sigma2" in sup else float("nan")
        self.residual_autocorrelation_ = final.lag_correlation(r)
        at_noise = at_noise_level(self.rms_, float(np.nan_to_num(self.noise_rms_)), final.m,
                                  10.0 * self.resolution)
        white = self.residual_autocorrelation_ <= self.max_autocorrelation
        edge = [name for name, v, rng in (("horizon", best[0], self._horizons),
                                         ("step", best[1], self._steps))
                if len(rng) > 1 and v in (rng[0], rng[-1])]
        self.budget_exhausted_ = len(costs) >= self._budget
        self.at_search_edge_ = edge
        self.explained_ = bool(self.r2_ >= self.r2_explained and (at_noise or white)
                               and not edge and not self.budget_exhausted_)
        self.verdict_ = self._verdict(at_noise, white, edge)
        self.n_solves_ = len(final.inputs)
        self.source_ = final.inputs.source
        self.force_source_ = src.force_source
        self.command_source_ = src.command_source
        self.method_ = ("first-step output error (re-solved MPC QPs match the applied forces; "
                        "horizon and step searched)")
        self._q_function(final.inputs)

    def _verdict(self, at_noise: bool, white: bool, edge: list[str]) -> str:
        """One sentence: explained or not, and the misfit."""
        misfit = (f"first-step misfit rms {self.rms_:.3g} N, r2 {self.r2_:.4f}"
                  + ("" if not np.isfinite(self.noise_rms_) else
                     f", force noise between solves {self.noise_rms_:.3g} N"))
        if self.explained_:
            return f"explained by the MPC class ({misfit})"
        why = []
        if self.r2_ < self.r2_explained:
            why.append(f"r2 below {self.r2_explained:g}")
        if not (at_noise or white):
            why.append("the misfit is systematic (residuals of consecutive solves correlate "
                       f"{self.residual_autocorrelation_:.2f})")
        if edge:
            why.append(f"the best {' and '.join(edge)} lie at the edge of the searched range")
        if self.budget_exhausted_:
            why.append(f"the structure search stopped at its budget ({self._budget} "
                       "structures) still improving")
        if self.period_ == 1:
            why.append("the applied forces are not held between solves (no solve period)")
        return f"not explained by the MPC class ({misfit}): {'; '.join(why)}"

    def _intervals(self, final: FirstStep, w: np.ndarray) -> None:
        from invopt.inverse.mpc_intervals import normalised_intervals

        theta, out, ident = normalised_intervals(
            final.jacobian(w), final.residuals(w), w, final.blocks, self.level,
            floor=self.resolution, factor=self.identified_factor)
        self.theta_ = theta
        self.weights_ = dict(zip(MPC_TERMS, theta.tolist(), strict=True))
        self.intervals_ = {k: (float(lo), float(hi)) for k, (lo, hi) in zip(MPC_TERMS, out,
                                                                            strict=True)}
        self.identified_ = dict(zip(MPC_TERMS, ident.tolist(), strict=True))

    def _q_function(self, inputs: MPCInputs) -> None:
        from invopt.inverse.mpc_value import q_function_of

        q = q_function_of(inputs, self.theta_, self.horizon_, self.dt_)
        self.P_, self.g_, self.H_F_, self.reduced_, self.K_ = q.P, q.g, q.H_F, q.model, q.K

    # -- results ---------------------------------------------------------------------
    def _check(self) -> None:
        if not hasattr(self, "theta_"):
            raise NotFittedError("this InverseMPC is not fitted yet; call fit(log) first")

    def predict(self, log: Log | str) -> np.ndarray:
        """First-step forces the fitted MPC gives at the solves of ``log``, (S, 4, 3)
        (solve rows in :attr:`predict_ticks_`)."""
        self._check()
        log = log if isinstance(log, Log) else Log.read(log)
        inputs = self._source(log).inputs(self.horizon_, self.dt_ticks_)
        self.predict_ticks_ = inputs.ticks
        return FirstStep(inputs).predict(self.w_)

    def score(self, log: Log | str) -> float:
        """:math:`R^2` of the first-step forces on ``log``'s solves."""
        self._check()
        log = log if isinstance(log, Log) else Log.read(log)
        inputs = self._source(log).inputs(self.horizon_, self.dt_ticks_)
        fs = FirstStep(inputs)
        r = fs.residuals(self.w_)
        sst = float(np.sum((fs.y - fs.y.mean()) ** 2))
        return float(1.0 - np.sum(r ** 2) / sst) if sst > 0 else float("nan")

    def summary(self) -> dict[str, Any]:
        """FIT.json-ready results (non-finite numbers are written by :mod:`invopt.io`)."""
        self._check()
        meta = getattr(self, "meta_", None)
        provenance = {} if meta is None else {
            "robot": meta.robot, "controller": meta.controller,
            "source_format": meta.source_format, "seed": meta.seed,
            "invopt_version": meta.invopt_version}
        out = {
            "model": "mpc", "structure": "diagonal", "method": self.method_,
            "weights": self.weights_,
            "intervals": {k: [lo, hi] for k, (lo, hi) in self.intervals_.items()},
            "interval_level": self.level, "identified": self.identified_,
            "identified_rule": f"the {self.level:.0%} interval within a factor "
                               f"{self.identified_factor:g} of the estimate",
            "normalisation": "state weights sum to 1; force weight on the same scale",
            "horizon": self.horizon_, "dt": self.dt_, "horizon_s": self.horizon_ * self.dt_,
            "solve_period_ticks": self.period_, "structure_support": self.structure_support_,
            "r2": self.r2_, "rms": self.rms_, "noise_rms": self.noise_rms_,
            "residual_autocorrelation": self.residual_autocorrelation_,
            "at_search_edge": self.at_search_edge_,
            "explained": self.explained_, "verdict": self.verdict_,
            "n_solves": self.n_solves_, "source": self.source_,
            "force_source": self.force_source_, "command_source": self.command_source_,
            "starts": self.starts_, "tau": None, "provenance": provenance,
        }
        return out


def _spread(ticks: np.ndarray, n: int) -> np.ndarray:
    """At most ``n`` of ``ticks``, evenly spaced."""
    if ticks.size <= n:
        return ticks
    return ticks[np.unique(np.linspace(0, ticks.size - 1, n).astype(int))]
