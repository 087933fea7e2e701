"""A log read for ``invopt score --log`` in bounded memory.

:func:`read_for_score` passes over the Parquet log once, in row batches, validating every
batch as :meth:`invopt.log.Log.validate` does (and time increasing across batches), and
keeps only what the score needs beside the streamed fit (which reads the file itself):

- the **report log**: every ``stride``-th row, ``stride = ceil(N / max_rows)``, without
  the MPC's plan columns beyond the first step (traces, forces, the recording, the
  comparison with the Q-gradient run); a log of at most ``max_rows`` rows is kept whole;
- the **solve rows** of a log with MPC plans (``ctrl.mpc.new_solve``), at most
  ``max_solves`` of them evenly spaced, with every column (the inverse KKT fit reads
  only those rows);
- the **timing columns** at full rate (the efficiency entry).

So memory depends on ``max_rows`` and ``max_solves``, not on the length of the log.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from invopt.errors import LogSchemaError

__all__ = ["MAX_REPORT_ROWS", "MAX_SOLVES", "ScoreInput", "read_for_score"]

#: Rows kept for the report and the recording (40 s at 500 Hz).
MAX_REPORT_ROWS = 20_000
#: MPC solves kept for the inverse KKT fit.
MAX_SOLVES = 1_000
_PLAN = re.compile(r"^ctrl\.mpc\.(ref|pred|force|contact)\.(\d+)\.")
_TIMING = ("sim.compute_time", "sim.compute_cpu_time", "sim.jit", "ctrl.mpc.new_solve")


@dataclasses.dataclass
class ScoreInput:
    """What :func:`read_for_score` keeps (module docstring)."""

    path: Path
    log: Any
    stride: int
    n_rows: int
    solves: Any = None
    n_solves: int = 0
    timing: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def describe(self) -> dict[str, Any]:
        """scorecard.json ``log_rows``: how much of the log each part used."""
        return {"rows": self.n_rows, "report_stride": self.stride,
                "report_rows": len(self.log), "mpc_solves": self.n_solves,
                "mpc_solves_fitted": 0 if self.solves is None else len(self.solves)}


def _report_column(name: str) -> bool:
    m = _PLAN.match(name)
    return m is None or (m.group(1) == "ref" and m.group(2) == "0")


def _solve_rows(pf: Any, names: list[str], max_solves: int) -> tuple[np.ndarray | None, int]:
    """Row indices of the solves kept (evenly spaced), and how many the log has."""
    if "ctrl.mpc.new_solve" not in names or "ctrl.mpc.ref.0.roll" not in names:
        return None, 0
    new = pf.read(columns=["ctrl.mpc.new_solve"]).column(0).to_numpy()
    rows = np.flatnonzero(new > 0.5)
    if rows.size > max_solves:
        rows = rows[np.linspace(0, rows.size - 1, max_solves).round().astype(int)]
    return rows, int((new > 0.5).sum())


def read_for_score(path: str | Path, max_rows: int = MAX_REPORT_ROWS,
                   max_solves: int = MAX_SOLVES, batch_size: int = 8192) -> ScoreInput:
    """Read ``path`` for a score (module docstring).

    Raises
    ------
    LogSchemaError
        If the file is not a valid invopt log (naming the rows of the batch at fault).
    """
    import pandas as pd
    import pyarrow.parquet as pq

    from invopt.log import Log, read_meta

    path = Path(path)
    meta = read_meta(path)
    try:
        pf = pq.ParquetFile(path, pre_buffer=False)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise LogSchemaError(f"cannot read {path} as Parquet: {exc}") from exc
    n = pf.metadata.num_rows
    if n == 0:
        raise LogSchemaError("log has no rows; a log needs at least one tick", column="t")
    names = list(pf.schema_arrow.names)
    stride = max(1, math.ceil(n / max_rows))
    keep_cols = [c for c in names if _report_column(c)]
    solve_rows, n_solves = _solve_rows(pf, names, max_solves)
    report, solves, timing = [], [], {c: [] for c in _TIMING if c in names}
    start, last_t = 0, -np.inf
    for batch in pf.iter_batches(batch_size=batch_size):
        frame = batch.to_pandas()
        end = start + len(frame)
        try:
            Log(frame, meta).validate()
        except LogSchemaError as exc:
            raise LogSchemaError(f"{exc} (in rows {start} to {end - 1} of {path})",
                                 column=exc.column) from None
        if not frame["t"].iloc[0] > last_t:
            raise LogSchemaError(f"column 't' is not strictly increasing at row {start} "
                                 f"({last_t} then {frame['t'].iloc[0]})", column="t")
        last_t = float(frame["t"].iloc[-1])
        first = (-start) % stride
        # copies: a view (or pandas' lazy copy) would keep the whole batch alive
        report.append(frame.iloc[first::stride][keep_cols].copy(deep=True))
        if solve_rows is not None:
            mine = solve_rows[(solve_rows >= start) & (solve_rows < end)] - start
            if mine.size:
                solves.append(frame.iloc[mine].copy(deep=True))
        for c, parts in timing.items():
            parts.append(frame[c].to_numpy(float, copy=True))  # not a view of the batch
        start = end
    log = Log(pd.concat(report, ignore_index=True), meta)
    kkt = Log(pd.concat(solves, ignore_index=True), meta) if solves else None
    return ScoreInput(path, log, stride, n, kkt, n_solves,
                      {c: np.concatenate(p) for c, p in timing.items()})
