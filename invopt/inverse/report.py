"""FIT.json: what ``invopt fit`` writes, from a fitted :class:`InverseLQR`.

Keys: ``weights`` (term -> normalised value), ``intervals`` (term -> [low,
high] at ``level``), ``identified`` (term -> bool: bounded and within
``identified_factor`` of the estimate), ``interval_method``, ``normalisation``
(text), ``tau`` (s; ``"inf"``: undiscounted), ``tau_interval``, ``tau_identified``,
``r2``, ``r2_heldout``, ``family_dimension``, ``residual`` (held-out excess error),
``explained``, ``verdict`` (why, in words), ``heldout``, ``saturation`` (share of
samples with a force on a limit, left out), ``certificate`` (one input: Kalman's
return difference), ``model``, ``model_description``, ``structure``, ``states``, ``forces``,
``unexcited`` (states the log does not excite, empty when it excites them all; see
:class:`~invopt.inverse.estimator.InverseLQR`), ``sdp_solves`` (accepted conic solves by
status: ``optimal``, ``optimal_inaccurate``) and ``provenance`` (the log's robot,
controller, source format, seed, invopt version of the log and of the fit, file).
Written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["fit_log", "fit_report", "write_fit"]


def fit_report(est, meta=None, path: str | Path | None = None) -> dict[str, Any]:
    """The FIT.json content of a fitted estimator (``meta``: the log's :class:`LogMeta`)."""
    from invopt import __version__

    est._check_fitted()
    prov: dict[str, Any] = {"invopt_version_fit": __version__}
    if meta is not None:
        prov.update(
            robot=meta.robot,
            controller=meta.controller,
            source_format=meta.source_format,
            seed=meta.seed,
            invopt_version=meta.invopt_version,
        )
    if path is not None:
        prov["file"] = Path(path).name
    tau_lo, tau_hi = est.tau_interval_
    held = getattr(est, "heldout_", None)
    return {
        "model": est.model_.name,
        "model_description": MODEL_DESCRIPTIONS.get(est.model_.name, est.model_.name),
        "method": "inverse LQR (output error of the discounted-LQR policy class)",
        "structure": est.structure_.kind,
        "weights": est.weights_,
        "intervals": {k: [lo, hi] for k, (lo, hi) in est.intervals_.items()},
        "identified": dict(est.identified_),
        "level": est.level_,
        "identified_factor": est.identified_factor,
        "interval_method": est.interval_method_,
        "normalisation": est.normalisation_,
        "tau": est.tau_,
        "tau_interval": [tau_lo, tau_hi],
        "tau_identified": est.tau_identified_,
        "tau_bounds": [float(v) for v in est.tau_bounds],
        "r2": est.r2_,
        "r2_heldout": est.r2_heldout_,
        "family_dimension": est.family_dimension_,
        "residual": est.residual_,
        "explained": est.explained_,
        "verdict": est.verdict_,
        "heldout": None if held is None else {
            "excess": held.rho, "se": held.se, "folds": held.folds, "tolerance": held.tol},
        "saturation": getattr(est, "saturation_", 0.0),
        "certificate": getattr(est, "certificate_", None),
        "states": list(est.model_.state_names),
        "forces": list(est.model_.force_names),
        "unexcited": list(getattr(est, "unexcited_", [])),
        "sdp_solves": dict(getattr(est, "sdp_solves_", {})),
        "provenance": prov,
    }


MODEL_DESCRIPTIONS = {
    "srb": "single rigid body (ground-reaction forces)",
    "joint": "joint space (joint torques)",
    "linear": "linear system (given A, B)",
    "mpc": "convex MPC (receding horizon)",
}


def write_fit(report: dict[str, Any], out: str | Path) -> Path:
    """Write ``report`` as JSON to ``out`` atomically; return the path. Non-finite numbers
    (an unbounded interval end, tau = inf) are written as the strings ``"inf"``,
    ``"-inf"``, ``"nan"`` (:mod:`invopt.io`)."""
    from invopt.io import atomic_write, dumps

    text = dumps(report, indent=2, sort_keys=False)
    return atomic_write(out, lambda tmp: Path(tmp).write_text(text + "\n"))


def fit_log(
    path: str | Path,
    out: str | Path,
    model: str = "srb",
    structure: str = "diagonal",
    tau: str | float = "auto",
    pin_model=None,
    system=None,
) -> dict[str, Any]:
    """Fit a Parquet log (streamed) and write FIT.json; return the report."""
    from invopt.inverse.estimator import InverseLQR
    from invopt.log import read_meta

    meta = read_meta(path)
    est = InverseLQR(structure=structure, tau=tau, model=model, pin_model=pin_model,
                     system=system).fit(path)
    report = fit_report(est, meta, path)
    write_fit(report, out)
    return report
