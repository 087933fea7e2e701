"""Output files: atomic writes and the one JSON convention for numbers.

* :func:`atomic_write` (defined in :mod:`invopt.outputs`, with the other output checks):
  write to a temporary sibling, fsync, rename over the target, so a reader never sees a
  half-written file and a failure leaves the old one; every file the toolkit writes goes
  through it.
* JSON has no infinity: every file of the toolkit (FIT.json, scorecard.json, bench
  results) writes a non-finite number as the string ``"inf"``, ``"-inf"`` or
  ``"nan"`` (:func:`dumps`), and :func:`number` reads those strings back (and
  ``null``, which files of earlier versions wrote for an unbounded end, as ``inf``
  where the caller says so).
"""

from __future__ import annotations

import json
import math
from typing import Any

from invopt.outputs import atomic_write

__all__ = ["atomic_write", "dumps", "encode", "number"]


def encode(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by its string (recursively)."""
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: encode(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [encode(v) for v in obj]
    if hasattr(obj, "item") and hasattr(obj, "dtype"):  # numpy scalars
        return encode(obj.item())
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """JSON text with the toolkit's convention for non-finite numbers."""
    return json.dumps(encode(obj), allow_nan=False, **kwargs)


def number(value: Any, none: float | None = None) -> float | None:
    """A JSON number back as a float: ``"inf"``, ``"-inf"``, ``"nan"`` strings
    included; ``null`` gives ``none`` (e.g. ``math.inf`` for an open interval end)."""
    if value is None:
        return none
    if isinstance(value, str):
        try:
            return float({"inf": "inf", "-inf": "-inf", "nan": "nan"}[value])
        except KeyError as exc:
            from invopt.errors import ConfigError

            raise ConfigError(
                f"expected a number or 'inf', '-inf', 'nan', found {value!r}") from exc
    return float(value)
