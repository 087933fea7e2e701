"""A plain state/input table (CSV or Parquet) as a system log: no robot, no feet.

The mapping names the state and input columns in order::

    name = "spring-mass chain"      # the system's name (log metadata ``robot``)
    controller = "lqr"              # optional
    [fields]
    t = "time"                      # optional, default "t"
    t_unit = "s"                    # optional: s, ms, us, ns
    x = ["q1", "q2", "v1", "v2"]    # state columns, in the system file's order
    u = ["f1", "f2"]                # input columns
    states = ["q1", "q2", "v1", "v2"]   # optional names (default: the column names)
    inputs = ["f1", "f2"]

and the result is a :class:`~invopt.log.Log` with ``t``, ``x.<state>`` and
``u.<input>`` columns (:attr:`invopt.log.LogMeta.state_names`), what
``invopt fit --model linear --system SYSTEM.toml`` reads.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from invopt.errors import ImportFormatError

__all__ = ["is_system_mapping", "read_system_table"]

_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
_KEYS = {"t", "t_unit", "x", "u", "states", "inputs"}


def is_system_mapping(data: dict[str, Any]) -> bool:
    """Whether a parsed mapping describes a state/input table (``[fields]`` x and u)."""
    fields = data.get("fields")
    return isinstance(fields, dict) and "x" in fields and "u" in fields


def _names(fields: dict[str, Any], key: str, path: Path) -> list[str]:
    v = fields.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(c, str) for c in v):
        raise ImportFormatError(f"mapping {path}: [fields] {key} must be a non-empty list of "
                                f"column names, found {v!r}")
    if len(set(v)) != len(v):
        raise ImportFormatError(f"mapping {path}: [fields] {key} names a column twice")
    return v


def read_system_table(path: Path, fmt: str, data: dict[str, Any], mapping_path: Path):
    """Read the table at ``path`` (``fmt`` csv or parquet) with the parsed mapping."""
    from invopt.log import Log, LogMeta

    fields = data["fields"]
    unknown = sorted(set(fields) - _KEYS)
    if unknown:
        raise ImportFormatError(f"mapping {mapping_path}: unknown key [fields] {unknown[0]!r} "
                                f"for a state/input table (keys: {', '.join(sorted(_KEYS))})")
    xs, us = _names(fields, "x", mapping_path), _names(fields, "u", mapping_path)
    t_col = fields.get("t", "t")
    if not isinstance(t_col, str):
        raise ImportFormatError(f"mapping {mapping_path}: [fields] t must be a column name")
    unit = fields.get("t_unit", "s")
    if unit not in _TIME_UNITS:
        raise ImportFormatError(f"mapping {mapping_path}: t_unit must be one of "
                                f"{', '.join(_TIME_UNITS)}, found {unit!r}")
    both = set(xs) & set(us) | ({t_col} & (set(xs) | set(us)))
    if both:
        raise ImportFormatError(f"mapping {mapping_path}: column {sorted(both)[0]!r} is mapped "
                                "twice (a state, an input or the time); map each once")
    states = fields.get("states", xs)
    inputs = fields.get("inputs", us)
    if len(states) != len(xs) or len(inputs) != len(us):
        raise ImportFormatError(f"mapping {mapping_path}: states/inputs must give one name per "
                                "column of x/u")
    table = _read(path, fmt)
    cols = [t_col, *xs, *us]
    missing = [c for c in cols if c not in table]
    if missing:
        raise ImportFormatError(f"{path}: no column {missing[0]!r} (columns: "
                                f"{', '.join(list(table)[:12])})")
    arrays = {}
    for c in cols:
        try:
            arrays[c] = np.asarray(table[c], dtype=float)
        except (TypeError, ValueError):
            raise ImportFormatError(f"{path}: column {c!r} is not numeric; expected numbers"
                                    ) from None
        bad = ~np.isfinite(arrays[c])
        if bad.any():
            raise ImportFormatError(f"{path}: column {c!r} has a non-finite value at row "
                                    f"{int(np.argmax(bad))}; drop or interpolate those rows")
    t = arrays[t_col] * _TIME_UNITS[unit]
    dt = np.diff(t)
    hz = float(1.0 / np.median(dt)) if len(dt) and np.median(dt) > 0 else None
    meta = LogMeta(robot=str(data.get("name", "linear system")), joint_names=(), feet=(),
                   controller=str(data.get("controller", "unknown")), control_hz=hz,
                   source_format=f"{fmt} state/input table", state_names=tuple(states),
                   input_names=tuple(inputs))
    log = Log.from_arrays(meta, {"t": t, "x": np.column_stack([arrays[c] for c in xs]),
                                 "u": np.column_stack([arrays[c] for c in us])})
    try:
        return log.validate()
    except Exception as exc:
        raise ImportFormatError(f"{path}: {exc}") from exc


def _read(path: Path, fmt: str) -> dict[str, np.ndarray]:
    import pyarrow as pa

    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
        else:
            import pyarrow.csv as pcsv

            table = pcsv.read_csv(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise ImportFormatError(f"{path}: cannot read it as {fmt} ({exc})") from None
    return {name: table.column(name).to_numpy(zero_copy_only=False)
            for name in table.column_names}
