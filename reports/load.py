"""Reports from files: a score folder's ``scorecard.json`` or a FIT.json of ``invopt fit``.

:func:`report_from_file` turns either into :class:`~reports.data.ReportData` (verdict,
weights with their intervals and identified flags as fitted, tau, r2; no time series,
which need the log), so ``invopt fit`` and ``invopt report`` of the same file print the
same numbers: both render :func:`from_fit` of the same dictionary.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from invopt import score
from invopt.io import number

__all__ = ["FIT_PROVENANCE", "MODEL_NAMES", "fit_provenance", "from_fit", "from_scorecard",
           "report_from_file"]

MODEL_NAMES = {"srb": "single rigid body", "joint": "joint space", "linear": "linear system",
               "mpc": "convex MPC"}


#: Keys of a FIT.json (besides its ``provenance``) that say how the fit was made.
FIT_PROVENANCE = ("method", "n_solves", "source", "horizon", "dt", "horizon_s",
                  "solve_period_ticks", "force_source", "command_source", "interval_level",
                  "identified_rule", "structure", "tau_bounds")


def fit_provenance(fit: dict[str, Any]):
    """The :class:`~reports.data.Provenance` of a FIT.json: its ``provenance`` (the log's
    file, robot, controller, source format, seed, invopt version) and the keys of
    :data:`FIT_PROVENANCE` it has; ``None`` when it has none of them."""
    from reports.data import Provenance

    prov = fit.get("provenance")
    meta = dict(prov) if isinstance(prov, dict) else {}
    meta.update({k: fit[k] for k in FIT_PROVENANCE if fit.get(k) is not None})
    if not meta:
        return None
    version = meta.get("invopt_version")
    return Provenance(metadata=meta, versions={} if version is None else
                      {"invopt (of the fit)": str(version)}, generated="")


def _num(value: Any, none: float = math.nan) -> float:
    out = number(value, none)
    return none if out is None else out


def from_scorecard(card: dict[str, Any]):
    """ReportData of a ``scorecard.json``."""
    from reports.data import ClassRow, ConfiguredRow, ReportData, ScoreEntry, Weight

    weights = tuple(Weight.from_json(w) for w in card["weights"])
    entries = tuple(ScoreEntry.from_json(e) for e in card["scorecard"])
    tau = card.get("tau")
    classes = tuple(ClassRow(c["name"], c["r2_heldout"], c["closed_loop"], c["identified"],
                             c["top"], bool(c["supported"]))
                    for c in card.get("classes_table") or ())
    configured = tuple(ConfiguredRow(c["term"], float(c["configured"]), float(c["recovered"]),
                                     None if c["low"] is None else _num(c["low"], -math.inf),
                                     None if c["high"] is None else _num(c["high"], math.inf),
                                     bool(c["identified"]))
                       for c in card.get("configured") or ())
    prov = card.get("provenance")
    provenance = None
    if isinstance(prov, dict) and isinstance(prov.get("metadata"), dict):
        from reports.data import Provenance

        provenance = Provenance(prov["metadata"], dict(prov.get("versions") or {}),
                                str(prov.get("generated", "")))
    return ReportData(card["title"], card["controller"], card["model"], card["reward_class"],
                      tuple(card["verdict"]), weights, card["normalisation"],
                      None if tau is None else _num(tau), card["r2"], entries,
                      classes=classes, configured=configured,
                      configured_note=str(card.get("configured_note") or ""),
                      provenance=provenance)


def _fit_verdict(fit: dict[str, Any], rows, model: str, reward_class: str) -> tuple[str, ...]:
    r2 = _num(fit.get("r2"))
    out = list(score.verdict(rows, model, reward_class, r2))
    if fit.get("verdict"):
        out.append(str(fit["verdict"]))
    return tuple(out)


def from_fit(fit: dict[str, Any]):
    """ReportData of a FIT.json (inverse LQR or inverse MPC)."""
    from reports.data import ReportData

    kind = str(fit.get("model", "srb"))
    forces = (*fit.get("forces", ()), "fx", "fy", "fz", "force")
    rows = score.weight_rows(fit["weights"], fit["intervals"], forces, fit.get("identified"))
    model = MODEL_NAMES.get(kind, kind)
    reward_class = (f"{fit.get('structure', 'diagonal')} H_X and H_F, no state-force cross "
                    "term" if kind != "mpc" else "diagonal state weights and force weight of "
                    "the MPC's QP over its own horizon")
    tau = fit.get("tau")
    tau_v = None if tau is None else _num(tau, math.inf)
    entries = []
    if kind != "mpc":
        iv = fit.get("tau_interval")
        entries.append(score.horizon_entry(
            tau_v, "from FIT.json", interval=None if iv is None else
            [_num(iv[0], math.inf), _num(iv[1], math.inf)],
            tau_identified=fit.get("tau_identified")))
    r2 = _num(fit.get("r2"))
    entries.append(score.simplicity_entry(r2 if math.isfinite(r2) else 0.0, rows,
                                          bool(fit.get("explained")),
                                          int(fit.get("family_dimension") or 0),
                                          "on held-out data" if kind != "mpc" else
                                          "(plans or applied forces reproduced by a QP of the "
                                          "MPC's form to the noise level)"))
    controller = str(fit.get("provenance", {}).get("controller", "unknown"))
    return ReportData(
        f"What does {controller} optimise?", controller, model, reward_class,
        _fit_verdict(fit, rows, model, reward_class),
        tuple(rows),
        str(fit.get("normalisation", "")),
        tau_v if tau_v is not None and math.isfinite(tau_v) else None,
        min(r2, 1.0) if math.isfinite(r2) else None,
        tuple(entries),
        provenance=fit_provenance(fit))


def report_from_file(path: str | Path):
    """The :class:`~reports.data.ReportData` of a score folder (its ``scorecard.json``),
    a ``scorecard.json`` or a FIT.json.

    Raises
    ------
    ConfigError
        If the path does not exist or is neither file.
    """
    from invopt.errors import ConfigError

    p = Path(path)
    p = p / "scorecard.json" if p.is_dir() else p
    if not p.is_file():
        raise ConfigError(f"expected a score folder (with scorecard.json), a scorecard.json or "
                          f"a FIT.json, found no file {p}; run `invopt score` or `invopt fit` "
                          "first", key="path")
    try:
        content = json.loads(p.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p} is not JSON ({exc}); give a scorecard.json or a FIT.json",
                          key="path") from None
    try:
        if isinstance(content, dict) and "scorecard" in content:
            return from_scorecard(content)
        if isinstance(content, dict) and {"weights", "intervals"} <= set(content):
            return from_fit(content)
    except KeyError as exc:
        raise ConfigError(f"{p} lacks the key {exc} of its format; regenerate it with the "
                          "current invopt", key="path") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{p} has a value of the wrong type ({exc}); regenerate it with "
                          "the current invopt", key="path") from None
    raise ConfigError(f"{p} is neither a scorecard.json (key 'scorecard') nor a FIT.json "
                      "(keys 'weights', 'intervals')", key="path")
