"""The candidate classes of a log, each fitted and tested on the same time folds.

A log can be explained by several classes of the toolkit; :mod:`invopt.inverse.select`
ranks them. Each fit here returns a :class:`Candidate`: the class's normalised weights
with their intervals, its held-out force prediction and (filled in by the caller, which
can simulate) its closed-loop reproduction.

* **MPC class, exact** (:func:`kkt_candidate`): inverse KKT on the logged plans
  (:class:`~invopt.inverse.kkt.InverseKKT`); held out: the KKT fit of the other folds'
  plans re-solves the fold's QPs.
* **MPC class, closed loop** (:func:`mpc_candidate`): first-step output error without
  plans (:class:`~invopt.inverse.mpc.InverseMPC`); held out: Gauss-Newton from the fit
  on the other folds' solves, then the fold's QPs re-solved.
* **LQR classes** (:func:`lqr_candidate`): the discounted infinite-horizon LQR on the
  single-rigid-body or joint-space model (:class:`~invopt.inverse.estimator.InverseLQR`),
  whose held-out test splits its equal-length time blocks into the same contiguous folds.

The held-out :math:`R^2` of every class is
:math:`1 - \\sum_f \\mathrm{SSR}_f / \\sum_f \\mathrm{SST}_f` over ``folds`` contiguous time
folds (:func:`invopt.inverse.verdict.time_folds`), totals about per-foot, per-axis (or
per-joint) means.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["FOLDS", "Candidate", "kkt_candidate", "lqr_candidate", "mpc_candidate"]

#: Contiguous time folds of every class's held-out test.
FOLDS = 5


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One class fitted to a log.

    Attributes
    ----------
    key : str
        ``"mpc-kkt"``, ``"mpc-output"``, ``"srb-lqr"`` or ``"joint-lqr"``.
    name : str
        The class and how it was fitted, in words.
    weights : mapping
        Term -> normalised weight (``normalisation`` says how).
    intervals : mapping
        Term -> ``(low, high)`` 95 % interval.
    identified : mapping
        Term -> bool.
    state_terms : tuple of str
        The state weights among ``weights`` (the others are force weights).
    normalisation : str
    r2_heldout : float
    heldout_how : str
    exact : bool
        Fitted from the controller's own plans (no output error).
    closed_loop : mapping or None
        ``survived`` (bool), ``ratio`` (tracking error over the original's), ``how``;
        ``None``: not run (``closed_loop_reason`` says why).
    closed_loop_reason : str
    explained : bool
        The fit's own verdict (held-out or KKT test).
    note : str
        The fit's own verdict in words.
    extra : mapping
        Class-specific results (horizon, tau, ...).
    """

    key: str
    name: str
    weights: Mapping[str, float]
    intervals: Mapping[str, tuple[float, float]]
    identified: Mapping[str, bool]
    state_terms: tuple[str, ...]
    normalisation: str
    r2_heldout: float
    heldout_how: str
    exact: bool = False
    closed_loop: Mapping[str, Any] | None = None
    closed_loop_reason: str = "not run"
    explained: bool = False
    note: str = ""
    extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def n_identified(self) -> int:
        return sum(bool(v) for v in self.identified.values())

    def with_closed_loop(self, result: Mapping[str, Any] | None, reason: str = "") -> Candidate:
        """This candidate with its closed-loop reproduction (``None``: not run, why)."""
        return dataclasses.replace(self, closed_loop=result,
                                   closed_loop_reason=reason or self.closed_loop_reason)


def _w_of(theta: np.ndarray) -> np.ndarray:
    """FirstStep weights (12 state weights over the force weight) of normalised ``theta``."""
    theta = np.asarray(theta, float)
    return theta[:12] / max(float(theta[12]), 1e-300)


def _intervals(summary: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    out = {}
    for k, (lo, hi) in summary["intervals"].items():
        out[k] = (float(lo), math.inf if hi is None else float(hi))
    return out


def kkt_candidate(log: Any, folds: int = FOLDS) -> tuple[Candidate, Any]:
    """Inverse KKT on ``log``'s plans, with its held-out first-step test.

    Returns the candidate and the fitted :class:`~invopt.inverse.kkt.InverseKKT`.

    Raises
    ------
    InfeasibleFitError
        When the log carries no plans.
    """
    from invopt.inverse.kkt import InverseKKT
    from invopt.inverse.kkt_log import plans_from_log
    from invopt.inverse.mpc_inputs import inputs_from_plans
    from invopt.inverse.verdict import heldout_first_step

    est = InverseKKT().fit(log)
    plans, forces, info = plans_from_log(log)
    inputs = inputs_from_plans(log)
    ticks = np.asarray(info["ticks"])
    keep = np.isin(inputs.ticks, ticks)
    inputs = inputs.subset(keep)

    def refit(train: np.ndarray) -> np.ndarray:
        rows = set(inputs.ticks[train].tolist())
        idx = [i for i, t in enumerate(ticks.tolist()) if t in rows]
        fit = InverseKKT(intervals=False).fit_plans([plans[i] for i in idx],
                                                    [forces[i] for i in idx])
        return _w_of(fit.theta_)

    ho = heldout_first_step(inputs, refit, len(log), folds)
    depart = _departures(plans, forces, inputs)
    s = est.summary()
    note = (f"the plans are {'explained' if s['explained'] else 'NOT explained'} by a QP of "
            f"the MPC's form (median KKT residual {s['kkt_residual_median']:.2g})")
    if depart > 0:
        note += (f"; at {100 * depart:.1f} % of the solves the applied forces are not the "
                 "plan's first step")
    cand = Candidate(
        key="mpc-kkt", name=f"Exact inverse KKT on {s['n_solves']} logged plans",
        weights=dict(s["weights"]), intervals=_intervals(s), identified=dict(s["identified"]),
        state_terms=tuple(k for k in s["weights"] if k != "force"),
        normalisation=s["normalisation"], r2_heldout=ho.r2, heldout_how=ho.describe(),
        exact=True, explained=bool(s["explained"]), note=note,
        extra={"departures": depart, "horizon_s": s.get("horizon_s"), "n_solves": s["n_solves"],
               "kkt_residual_median": s["kkt_residual_median"], "r2": s.get("r2")})
    return cand, est


def _departures(plans: list, forces: list, inputs: Any, rtol: float = 1e-6) -> float:
    """Share of the solves whose applied forces differ from the plan's first step."""
    targets = inputs.targets.reshape(len(inputs), 12)
    bad = 0
    for i, (plan, u) in enumerate(zip(plans, forces, strict=True)):
        first = plan.columns < 12
        planned, applied = np.asarray(u)[first], targets[i][plan.columns[first]]
        bad += bool(np.abs(planned - applied).max(initial=0.0)
                    > rtol * max(1.0, float(np.abs(planned).max(initial=0.0))))
    return bad / max(len(plans), 1)


def mpc_candidate(est: Any, n_rows: int, folds: int = FOLDS) -> Candidate:
    """The candidate of a fitted :class:`~invopt.inverse.mpc.InverseMPC` (closed-loop data,
    no plans), with its held-out first-step test on the fit's solves."""
    from invopt.inverse.mpc_fit import gauss_newton
    from invopt.inverse.mpc_output import FirstStep
    from invopt.inverse.verdict import heldout_first_step

    inputs = est.inputs_

    def refit(train: np.ndarray) -> np.ndarray:
        w, _, _ = gauss_newton(FirstStep(inputs.subset(train)), est.w_, max_nfev=16)
        return w

    ho = heldout_first_step(inputs, refit, n_rows, folds)
    s = est.summary()
    return Candidate(
        key="mpc-output",
        name=(f"Closed-loop inverse MPC on {s['n_solves']} solves (no plans: first-step "
              f"output error, horizon {s['horizon']} x {s['dt'] * 1e3:.3g} ms found)"),
        weights=dict(s["weights"]), intervals=_intervals(s), identified=dict(s["identified"]),
        state_terms=tuple(k for k in s["weights"] if k != "force"),
        normalisation=s["normalisation"], r2_heldout=ho.r2, heldout_how=ho.describe(),
        exact=False, explained=bool(s["explained"]), note=s["verdict"],
        extra={"horizon": s["horizon"], "dt": s["dt"], "n_solves": s["n_solves"],
               "rms": s["rms"], "r2": s["r2"]})


def lqr_candidate(est: Any) -> Candidate:
    """The candidate of a fitted :class:`~invopt.inverse.estimator.InverseLQR` (its own
    held-out test: :attr:`r2_heldout_` over ``est.folds`` contiguous time folds)."""
    srb = est.model_.name == "srb"
    force = set(est.model_.force_names) | {"fx", "fy", "fz"}
    tau = est.tau_
    tau_text = "no discount" if tau is None or not math.isfinite(tau) else f"tau {tau:.3g} s"
    name = ("Discounted infinite-horizon LQR on the single-rigid-body model" if srb else
            "Discounted infinite-horizon LQR on the joint-space model") + f" ({tau_text})"
    intervals = {k: (float(lo), float(hi)) for k, (lo, hi) in est.intervals_.items()}
    return Candidate(
        key="srb-lqr" if srb else "joint-lqr", name=name, weights=dict(est.weights_),
        intervals=intervals, identified=dict(est.identified_),
        state_terms=tuple(k for k in est.weights_ if k not in force),
        normalisation=est.normalisation_, r2_heldout=float(est.r2_heldout_),
        heldout_how=(f"held-out r2 {est.r2_heldout_:.4f} over {est.folds} contiguous time "
                     "folds (the class refitted on the others at the fitted discount)"),
        exact=False, explained=bool(est.explained_), note=str(est.verdict_),
        extra={"tau": tau, "r2": float(est.r2_)})
