"""The two records of a scorecard, used by the scorer and the report alike.

:class:`ScoreEntry` is one criterion's line, :class:`Weight` one normalised reward weight
with its interval. :mod:`invopt.score` makes them, :mod:`reports.data` carries them to
the renderers and ``scorecard.json`` stores them; this module is the one place that
decides what a value a computation could not give becomes:

- a non-finite number as an entry's value (a failed fit or solve) becomes *not
  measured*: value ``None``, neither pass nor fail, and the method says what the
  computation gave;
- a not-measured entry (value ``None``) never passes or fails: asking for both is
  refused (give the value that failed, e.g. ``"unbounded"``);
- a NaN interval end of a weight becomes *unbounded* (``-inf`` below, ``inf`` above);
  the weight itself must be a finite number.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from invopt.errors import ReportDataError

__all__ = ["ScoreEntry", "Weight"]


@dataclasses.dataclass(frozen=True)
class ScoreEntry:
    """One line of the scorecard (``theory.md`` sec. 7).

    Attributes
    ----------
    criterion : str
        The criterion ("stability", "long-term evaluation", ...).
    value : float, int, str or None
        The measured number (or a short text such as ``"3 of 12"``); ``None`` when not
        measured (then ``method`` says why). A non-finite float is not measured (module
        docstring).
    unit : str
        Unit of ``value`` (``""`` when dimensionless).
    method : str
        How it was measured, in plain words.
    passed : bool or None
        Pass/fail against the criterion's threshold, ``None`` when there is none or when
        not measured.

    Raises
    ------
    ReportDataError
        On a not-measured entry (value ``None``) marked pass or fail.
    """

    criterion: str
    value: float | int | str | None
    unit: str
    method: str
    passed: bool | None = None

    def __post_init__(self) -> None:
        if isinstance(self.value, float) and not math.isfinite(self.value):
            object.__setattr__(self, "method", f"not measured: the computation gave "
                               f"{self.value} (a failed fit or solve); {self.method}")
            object.__setattr__(self, "value", None)
            object.__setattr__(self, "passed", None)
        if self.value is None and self.passed is not None:
            raise ReportDataError(
                f"scorecard {self.criterion!r}: a not-measured entry (value None) cannot "
                f"{'pass' if self.passed else 'fail'}; give the value that failed (e.g. "
                "'unbounded', 'fell') or passed=None"
            )

    @classmethod
    def from_json(cls, e: dict[str, Any]) -> ScoreEntry:
        """The entry of a ``scorecard.json`` line; an older file's "not measured" marked
        pass or fail is read as not measured, saying so in the method."""
        passed, method = e["passed"], e["method"]
        if e["value"] is None and passed is not None:
            method = (f"(marked {'pass' if passed else 'fail'} without a value by an older "
                      f"invopt) {method}")
            passed = None
        return cls(e["criterion"], e["value"], e["unit"], method, passed)


@dataclasses.dataclass(frozen=True)
class Weight:
    """One normalised reward weight and its identifiability interval.

    Attributes
    ----------
    term : str
        Name of the state or force term ("height", "yaw rate", "force").
    value : float
        Point estimate relative to the report's normalisation (>= 0 for a diagonal
        entry; an off-diagonal entry of a block or full structure may be < 0).
    low, high : float or None
        Confidence interval (``low <= value <= high``; either end may be infinite: a NaN
        end is unbounded); ``None`` when not computed.
    identified : bool
        Whether the interval is bounded and within the stated factor of the estimate.
    group : str
        ``"state"`` (an entry of ``H_X``) or ``"force"`` (an entry of ``H_F``).

    Raises
    ------
    ReportDataError
        On a non-finite value, one interval end without the other, an interval that does
        not contain the value, or an unknown group.
    """

    term: str
    value: float
    low: float | None = None
    high: float | None = None
    identified: bool = True
    group: str = "state"

    def __post_init__(self) -> None:
        v = self.value
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
            raise ReportDataError(
                f"weight {self.term!r} value: expected a finite number, found {v!r}")
        if (self.low is None) != (self.high is None):
            raise ReportDataError(
                f"weight {self.term!r}: give both low and high of the interval, or neither")
        if self.low is not None and self.high is not None:
            if math.isnan(self.low):
                object.__setattr__(self, "low", -math.inf)
            if math.isnan(self.high):
                object.__setattr__(self, "high", math.inf)
            if self.low > self.high:
                raise ReportDataError(f"weight {self.term!r}: expected low <= high, found "
                                      f"[{self.low}, {self.high}]")
            tol = 1e-9 * max(1.0, abs(v))
            if not (self.low - tol <= v <= self.high + tol):
                raise ReportDataError(
                    f"weight {self.term!r}: expected low <= value <= high, found "
                    f"{self.low} <= {v} <= {self.high}; the interval must contain the point "
                    "estimate")
        if self.group not in ("state", "force"):
            raise ReportDataError(
                f"weight {self.term!r}: group must be 'state' or 'force', found {self.group!r}")

    @classmethod
    def from_json(cls, w: dict[str, Any]) -> Weight:
        """The weight of a ``scorecard.json`` row (interval ends as numbers, ``"inf"``
        strings or ``null``: not computed)."""
        from invopt.io import number

        low = None if w["low"] is None else number(w["low"], -math.inf)
        high = None if w["high"] is None else number(w["high"], math.inf)
        return cls(w["term"], float(w["value"]), low, high, bool(w["identified"]),
                   w["group"])
