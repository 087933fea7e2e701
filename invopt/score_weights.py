"""The weights table and the plain-words verdict of the scorecard (theory.md sec. 7).

:func:`weight_rows` turns a fit's weights and intervals into rows
(:class:`~invopt.score_record.Weight`, an identified flag each), :func:`weight_unit`
names their units, and
:func:`verdict` says in plain words what the controller mostly optimises and what it
ignores, relative to the reduced model and the reward class searched.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

from invopt.score_record import Weight

__all__ = ["TERM_UNITS", "TERM_WORDS", "identified", "verdict", "weight_rows", "weight_unit"]

#: Plain words for the SRB terms (MPC state order) and force axes.
TERM_WORDS = {
    "roll": "roll", "pitch": "pitch", "yaw": "yaw", "x": "forward position",
    "y": "lateral position", "z": "height", "wx": "roll rate", "wy": "pitch rate",
    "wz": "yaw rate", "vx": "forward velocity", "vy": "lateral velocity",
    "vz": "vertical velocity", "fx": "force x", "fy": "force y", "fz": "force z",
}
#: Unit of each SRB term (MPC state order, force axes) and of the joint-space prefixes.
TERM_UNITS = {
    "roll": "rad", "pitch": "rad", "yaw": "rad", "x": "m", "y": "m", "z": "m",
    "wx": "rad/s", "wy": "rad/s", "wz": "rad/s", "vx": "m/s", "vy": "m/s", "vz": "m/s",
    "fx": "N", "fy": "N", "fz": "N", "force": "N", "q": "rad", "dq": "rad/s", "tau": "N m",
}
_ZERO = 1e-3  # "near zero": below this share of the group's largest weight


def weight_unit(model: str, term: str) -> str:
    """Unit of a weight of ``term``: the reward per unit of the term squared (``"1/m^2"``
    for a height, ``"1/N^2"`` for a force), ``""`` when the term's unit is not known (a
    linear system's own coordinates)."""
    if model == "linear system":
        return ""
    words = {w: t for t, w in TERM_WORDS.items()}  # "height" -> "z"
    unit = (TERM_UNITS.get(words.get(term, term))
            or TERM_UNITS.get(term.split(".", 1)[0] if "." in term else ""))
    if not unit:
        return ""
    return f"1/{unit}^2" if "/" not in unit and " " not in unit else f"1/({unit})^2"


def identified(value: float, low: float, high: float) -> bool:
    """The toolkit's one definition (:func:`invopt.inverse.confidence.identified`):
    bounded and within a factor 1.5 of the estimate."""
    from invopt.inverse.confidence import identified as _identified

    return _identified(value, low, high)


def weight_rows(weights: Mapping[str, float], intervals: Mapping[str, Sequence[float]],
                force_terms: Sequence[str],
                identified_: Mapping[str, bool] | None = None) -> list[Weight]:
    """Weights as rows with their intervals as fitted (a missing end: unbounded) and the
    fit's own ``identified`` flags (computed by :func:`identified` for files that do
    not carry them)."""
    from invopt.io import number

    rows = []
    for term, value in weights.items():
        v = float(value)
        lo, hi = intervals.get(term, (None, None))
        w = Weight(term, v, number(lo, -math.inf), number(hi, math.inf), False,
                   "force" if term in force_terms else "state")  # a NaN end: unbounded
        flag = (identified(v, w.low, w.high) if identified_ is None  # type: ignore[arg-type]
                else bool(identified_.get(term)))
        rows.append(dataclasses.replace(w, identified=flag))
    return rows


def _words(term: str) -> str:
    return TERM_WORDS.get(term, term)


def _span(r: Weight, scale: float) -> str:
    lo = "-inf" if not math.isfinite(r.low) else f"{r.low / scale:.2g}"
    hi = "inf" if not math.isfinite(r.high) else f"{r.high / scale:.2g}"
    return f"[{lo}, {hi}]"


def verdict(rows: Sequence[Weight], model: str, reward_class: str, r2: float,
            force_share: float | None = None, top: int = 2) -> tuple[str, ...]:
    """Plain-words verdict: what the controller mostly optimises and what it ignores.

    Parameters
    ----------
    rows : sequence of Weight
    model, reward_class : str
        What the verdict is relative to.
    r2 : float
        Share of the force variance explained.
    force_share : float, optional
        Force cost's share of the recovered cost along the run (for "force cost small").
    top : int
        How many leading state weights to name.
    """
    state = sorted((r for r in rows if r.group == "state"), key=lambda r: -r.value)
    out = [f"Relative to the {model} model and the reward class '{reward_class}':"]
    if not state or state[0].value <= 0:
        return (*out, "no state weight is positive: the fit found nothing the controller "
                "regulates.")
    lead, scale = state[0], state[0].value
    heads = [r for r in state[:top] if r.value >= _ZERO * scale]
    others = [r for r in state[top:] if r.identified and r.value >= _ZERO * scale]
    details = [f"{_words(r.term)} weight {r.value / scale:.2g} of {_words(lead.term)}'s "
               f"{_span(r, scale)}" for r in heads[1:] + others]
    hedge = "" if any(r.identified for r in state) else "(tentatively: no state weight is " \
        "identified) "
    out.append(f"regulates {hedge}" + " and ".join(_words(r.term) for r in heads) + " most"
               + ("; " + "; ".join(details) if details else "") + ".")
    if force_share is not None and math.isfinite(force_share):
        size = "small" if force_share < 0.1 else "large" if force_share > 0.5 else "moderate"
        out.append(f"force cost {size}: {force_share:.0%} of the recovered cost along the run.")
    ignored = [r for r in state if r.value < _ZERO * scale]
    loose = [r for r in state if r.value >= _ZERO * scale and not r.identified]
    if ignored:
        out.append("does not appear to care about " + ", ".join(_words(r.term) for r in ignored)
                   + f" (weights below {_ZERO:g} of {_words(lead.term)}'s).")
    if loose:
        out.append("not identified by the data: " + ", ".join(
            f"{_words(r.term)} {_span(r, scale)}" for r in loose) + " (relative intervals).")
    if not math.isfinite(r2):
        out.append(f"caution: the fit's R^2 is {r2} (a failed fit): no weight above can be "
                   "trusted.")
    elif r2 < 0.8:
        out.append(f"caution: this reward explains only {max(r2, 0.0):.0%} of the force "
                   "variance (R^2 < 0.8), so the controller is not well described by it.")
    else:
        out.append(f"the fitted policy explains {r2:.0%} of the force variance.")
    return tuple(out)
