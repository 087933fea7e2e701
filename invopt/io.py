"""Output files: atomic writes and the one JSON convention for numbers.

* :func:`atomic_write`: write to a temporary sibling, fsync, rename over the target,
  so a reader never sees a half-written file and a failure leaves the old one.
* JSON has no infinity: every file of the toolkit (FIT.json, scorecard.json, bench
  results) writes a non-finite number as the string ``"inf"``, ``"-inf"`` or
  ``"nan"`` (:func:`dumps`), and :func:`number` reads those strings back (and
  ``null``, which files of earlier versions wrote for an unbounded end, as ``inf``
  where the caller says so).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "dumps", "encode", "number"]


def atomic_write(path: str | Path, write: Callable[[str], Any]) -> Path:
    """Call ``write(tmp_path)`` then rename ``tmp_path`` over ``path``; return ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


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
