"""The result of ``invopt score``: built by :mod:`controllers.experiments.scoring_report`,
returned by
:func:`controllers.experiments.scoring.score` (a module of its own, so that neither imports the
other)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

__all__ = ["ScoreResult"]


@dataclasses.dataclass(frozen=True)
class ScoreResult:
    """``data`` (the ReportData), ``summary`` (scorecard.json content), ``paths``, the
    scored ``log`` and the fitted ``estimator`` (``None`` when the fit failed)."""

    data: Any
    summary: dict[str, Any]
    paths: dict[str, Path]
    log: Any = None
    estimator: Any = None
