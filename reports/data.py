"""What a report shows: the plain-data contract between the scorer and the renderers.

Every renderer (:mod:`reports.html`, :mod:`reports.console`, :mod:`reports.rerun`)
takes a :class:`ReportData` and nothing else from the analysis, so the
presentation does not depend on how the numbers were computed. All text in it is
treated as *untrusted*: renderers escape it (a controller named
``<script>alert(1)</script>`` is shown as those characters).

The verdict wording is not made here: :mod:`invopt.score` writes the sentences,
this layer only renders them. The scorecard's records, :class:`ScoreEntry` and
:class:`Weight`, are the scorer's own (:mod:`invopt.score_record`, re-exported here).

A weight is reported relative to the normalisation (reward weights are only
defined up to a common scale, see ``theory.md`` sec. 4): with the reward

.. math::

    r(x, F) = -(x - x_d)^T H_X (x - x_d) - F^T H_F F ,

``Weight(term="height", value=2.0, low=1.5, high=2.6)`` says the height entry of
``diag H_X`` is 2.0 times the normalising quantity, and every weight in
``[1.5, 2.6]`` explains the data within the fit tolerance.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from invopt.errors import ReportDataError
from invopt.score_record import ScoreEntry, Weight

if TYPE_CHECKING:
    from invopt.log import Log

__all__ = [
    "MODELS",
    "PACKAGES",
    "ClassRow",
    "ConfiguredRow",
    "Provenance",
    "ReportData",
    "ReportDataError",
    "ScoreEntry",
    "Trace",
    "Weight",
    "package_versions",
    "provenance_from_log",
]

#: The reduced models a verdict can be relative to (``theory.md`` sec. 1).
MODELS = ("single rigid body", "joint space", "linear system", "convex MPC")

#: Distributions whose versions go into the provenance section.
PACKAGES = (
    "invopt",
    "numpy",
    "scipy",
    "mujoco",
    "pin",
    "cvxpy",
    "clarabel",
    "pandas",
    "pyarrow",
    "rerun-sdk",
)


def _finite(name: str, value: float | None, allow_none: bool = True) -> None:
    if value is None and allow_none:
        return
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ReportDataError(f"{name}: expected a finite number, found {value!r}")


@dataclasses.dataclass(frozen=True)
class ClassRow:
    """One candidate class of the classes table (leading class first).

    Attributes
    ----------
    name : str
        The class and how it was fitted.
    r2_heldout : float or None
        Held-out force prediction on the common time folds.
    closed_loop : str
        Closed-loop reproduction in words (survival, tracking ratio), or why not run.
    identified : str
        ``"k of n"`` weights identified.
    top : str
        The two largest state weights.
    supported : bool
        Held-out r2 and closed-loop reproduction meet the headline's bar.
    """

    name: str
    r2_heldout: float | None
    closed_loop: str
    identified: str
    top: str
    supported: bool

    def __post_init__(self) -> None:
        _finite(f"class {self.name!r} r2_heldout", self.r2_heldout)


@dataclasses.dataclass(frozen=True)
class ConfiguredRow:
    """A configured weight (a simulated controller's own), normalised like the recovered
    one, beside the recovered estimate and its interval."""

    term: str
    configured: float
    recovered: float
    low: float | None = None
    high: float | None = None
    identified: bool = False

    def __post_init__(self) -> None:
        _finite(f"configured {self.term!r}", self.configured, allow_none=False)
        _finite(f"recovered {self.term!r}", self.recovered, allow_none=False)

    @property
    def error(self) -> float | None:
        """Relative error of the recovered weight (``None`` for a configured zero)."""
        if self.configured == 0:
            return None
        return (self.recovered - self.configured) / self.configured


@dataclasses.dataclass(frozen=True, eq=False)
class Trace:
    """Several signals of one quantity on a common time base (one small plot).

    Attributes
    ----------
    name : str
        Quantity ("FR f_z", "forward velocity").
    unit : str
        Unit of every line ("N", "m/s").
    t : numpy.ndarray
        Time, s, shape ``(N,)``, strictly increasing.
    lines : tuple of (label, numpy.ndarray)
        Each a label ("logged", "reproduced", "commanded") and values of shape
        ``(N,)``; NaN marks a gap. The first line is the reference.
    """

    name: str
    unit: str
    t: np.ndarray
    lines: tuple[tuple[str, np.ndarray], ...]

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64)
        if t.ndim != 1 or t.size < 2:
            raise ReportDataError(
                f"trace {self.name!r}: expected t of shape (N,) with N >= 2, found {t.shape}"
            )
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ReportDataError(
                f"trace {self.name!r}: t must be finite and strictly increasing"
            )
        if not self.lines:
            raise ReportDataError(f"trace {self.name!r}: give at least one line")
        lines = []
        for label, values in self.lines:
            y = np.array(values, dtype=np.float64)
            if y.shape != t.shape:
                raise ReportDataError(
                    f"trace {self.name!r}, line {label!r}: expected shape {t.shape} like t, "
                    f"found {y.shape}"
                )
            y.flags.writeable = False
            lines.append((str(label), y))
        t.flags.writeable = False
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "lines", tuple(lines))

    @classmethod
    def pair(
        cls,
        name: str,
        unit: str,
        t: np.ndarray,
        reference: np.ndarray,
        other: np.ndarray,
        labels: tuple[str, str] = ("logged", "reproduced"),
    ) -> Trace:
        """A trace of two lines, e.g. logged vs reproduced force."""
        return cls(name, unit, t, ((labels[0], reference), (labels[1], other)))


@dataclasses.dataclass(frozen=True)
class Provenance:
    """Where the numbers come from.

    Attributes
    ----------
    metadata : mapping
        The log's metadata (:class:`invopt.log.LogMeta` as a dict), JSON-like.
    versions : mapping
        Distribution name -> version (see :func:`package_versions`).
    generated : str
        UTC time the report was generated, ISO 8601.
    """

    metadata: Mapping[str, Any]
    versions: Mapping[str, str]
    generated: str = dataclasses.field(
        default_factory=lambda: datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    )


@dataclasses.dataclass(frozen=True)
class ReportData:
    """Everything a report shows.

    Attributes
    ----------
    title : str
        Page title.
    controller : str
        Controller name (user text: always escaped).
    model : str
        Reduced model the verdict is relative to, one of :data:`MODELS`.
    reward_class : str
        Class of rewards searched ("diagonal H_X, H_F; tau fitted").
    verdict : tuple of str
        Plain-words verdict sentences, written by :mod:`invopt.score`.
    weights : tuple of Weight
        Normalised weights with intervals.
    normalisation : str
        How the weights are normalised ("trace H_F = 1").
    tau : float or None
        Fitted discount time constant, s.
    r2 : float or None
        Share of the stance-force variance the fitted policy explains.
    scorecard : tuple of ScoreEntry
        One entry per criterion.
    forces : tuple of Trace
        Logged vs reproduced forces (per foot or per joint).
    tracking : tuple of Trace
        Commanded vs measured velocity / height.
    provenance : Provenance or None
        Log metadata and package versions.
    classes : tuple of ClassRow
        The candidate classes, leading first (:mod:`invopt.inverse.select`).
    configured : tuple of ConfiguredRow
        A simulated controller's configured weights beside the leading class's.
    configured_note : str
        What ``configured`` compares (normalisation, which class).
    force_zoom : tuple of 2 float or None
        Window ``(t0, t1)``, s, of the zoomed force panels drawn beside the overview;
        ``None``: no zoom.
    force_zoom_label : str
        What the window shows ("two gait cycles", "the first second").
    """

    title: str
    controller: str
    model: str
    reward_class: str
    verdict: tuple[str, ...]
    weights: tuple[Weight, ...]
    normalisation: str
    tau: float | None
    r2: float | None
    scorecard: tuple[ScoreEntry, ...] = ()
    forces: tuple[Trace, ...] = ()
    tracking: tuple[Trace, ...] = ()
    provenance: Provenance | None = None
    classes: tuple[ClassRow, ...] = ()
    configured: tuple[ConfiguredRow, ...] = ()
    configured_note: str = ""
    force_zoom: tuple[float, float] | None = None
    force_zoom_label: str = "two gait cycles"

    def __post_init__(self) -> None:
        if self.force_zoom is not None:
            lo, hi = (float(v) for v in self.force_zoom)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ReportDataError(f"force_zoom: expected (t0, t1) with t0 < t1, finite, "
                                      f"found {self.force_zoom!r}")
            object.__setattr__(self, "force_zoom", (lo, hi))
        if self.model not in MODELS:
            raise ReportDataError(
                f"model: expected one of {', '.join(map(repr, MODELS))}, found {self.model!r}"
            )
        if isinstance(self.verdict, str):
            raise ReportDataError("verdict: expected a tuple of sentences, found a single str")
        for name in ("verdict", "weights", "scorecard", "forces", "tracking", "classes",
                     "configured"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        _finite("tau", self.tau)
        if self.tau is not None and self.tau <= 0:
            raise ReportDataError(f"tau: expected a time constant > 0 s, found {self.tau}")
        _finite("r2", self.r2)
        if self.r2 is not None and self.r2 > 1:
            raise ReportDataError(f"r2: expected a value <= 1, found {self.r2}")
        terms = [w.term for w in self.weights]
        dup = sorted({x for x in terms if terms.count(x) > 1})
        if dup:
            raise ReportDataError(f"weights: duplicate terms {dup}; name each term once")
        _check_types("weights", self.weights, Weight)
        _check_types("scorecard", self.scorecard, ScoreEntry)
        _check_types("forces", self.forces, Trace)
        _check_types("tracking", self.tracking, Trace)
        _check_types("classes", self.classes, ClassRow)
        _check_types("configured", self.configured, ConfiguredRow)

    def summary(self) -> dict[str, Any]:
        """JSON-ready dict of the verdict, weights, tau, r2 and scorecard (no series).

        An unbounded interval end is the string ``"inf"``.
        """
        return {
            "title": self.title,
            "controller": self.controller,
            "model": self.model,
            "reward_class": self.reward_class,
            "verdict": list(self.verdict),
            "normalisation": self.normalisation,
            "tau": self.tau,
            "r2": self.r2,
            "weights": [_jsonable(dataclasses.asdict(w)) for w in self.weights],
            "scorecard": [dataclasses.asdict(s) for s in self.scorecard],
            "classes_table": [dataclasses.asdict(c) for c in self.classes],
            "configured": [_jsonable({**dataclasses.asdict(c), "error": c.error})
                           for c in self.configured],
            "configured_note": self.configured_note,
            "provenance": None if self.provenance is None else {
                "metadata": dict(self.provenance.metadata),
                "versions": dict(self.provenance.versions),
                "generated": self.provenance.generated},
        }


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    """Infinite interval ends become the strings ``"inf"``/``"-inf"`` (JSON has no inf)."""
    return {k: (str(v) if isinstance(v, float) and math.isinf(v) else v) for k, v in d.items()}


def _check_types(name: str, items: Sequence[Any], cls: type) -> None:
    for i, item in enumerate(items):
        if not isinstance(item, cls):
            raise ReportDataError(
                f"{name}[{i}]: expected a {cls.__name__}, found {type(item).__name__}"
            )


def package_versions(names: Sequence[str] = PACKAGES) -> dict[str, str]:
    """Installed versions of ``names`` (``"not installed"`` for a missing one)."""
    from importlib import metadata

    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def provenance_from_log(log: Log, versions: Mapping[str, str] | None = None) -> Provenance:
    """Provenance of a report on ``log``: its metadata and the installed versions."""
    import json

    meta = json.loads(log.meta.to_json())
    meta["samples"] = len(log)
    if len(log):
        meta["duration_s"] = float(log.t[-1] - log.t[0])
    return Provenance(metadata=meta, versions=dict(versions or package_versions()))
