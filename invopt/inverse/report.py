"""FIT.json: what ``invopt fit`` writes, from a fitted :class:`InverseLQR`.

Keys: ``weights`` (term -> normalised value), ``intervals`` (term -> [low,
high]), ``normalisation`` (text), ``tau`` (s), ``r2``, ``family_dimension``,
``residual``, ``explained``, ``model``, ``structure``, ``states``, ``forces``,
``unexcited`` (states the log does not excite, empty when it excites them all; see
:class:`~invopt.inverse.estimator.InverseLQR`), ``sdp_solves`` (accepted conic solves by
status: ``optimal``, ``optimal_inaccurate``) and ``provenance`` (the log's robot,
controller, source format, seed, invopt version of the log and of the fit, file).
Written atomically.
"""

from __future__ import annotations

import json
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
    return {
        "weights": est.weights_,
        "intervals": {k: [lo, hi] for k, (lo, hi) in est.intervals_.items()},
        "normalisation": est.normalisation_,
        "tau": est.tau_,
        "r2": est.r2_,
        "family_dimension": est.family_dimension_,
        "residual": est.residual_,
        "explained": est.explained_,
        "model": est.model_.name,
        "structure": est.structure_.kind,
        "states": list(est.model_.state_names),
        "forces": list(est.model_.force_names),
        "unexcited": list(getattr(est, "unexcited_", [])),
        "sdp_solves": dict(getattr(est, "sdp_solves_", {})),
        "provenance": prov,
    }


def write_fit(report: dict[str, Any], out: str | Path) -> Path:
    """Write ``report`` as JSON to ``out`` atomically; return the path. Infinite interval
    ends (weights the data leave unbounded) are written as ``null``."""
    import math

    from invopt.log import _atomic_write

    out = Path(out)
    ends = {
        k: [None if v is None or not math.isfinite(float(v)) else v for v in iv]
        for k, iv in report.get("intervals", {}).items()
    }
    text = json.dumps({**report, "intervals": ends} if ends else report, indent=2,
                      sort_keys=False, allow_nan=False)
    _atomic_write(out, lambda tmp: Path(tmp).write_text(text + "\n"))
    return out


def fit_log(
    path: str | Path,
    out: str | Path,
    model: str = "srb",
    structure: str = "diagonal",
    tau: str | float = "auto",
    pin_model=None,
) -> dict[str, Any]:
    """Fit a Parquet log (streamed) and write FIT.json; return the report."""
    from invopt.inverse.estimator import InverseLQR
    from invopt.log import read_meta

    meta = read_meta(path)
    est = InverseLQR(structure=structure, tau=tau, model=model, pin_model=pin_model).fit(path)
    report = fit_report(est, meta, path)
    write_fit(report, out)
    return report
