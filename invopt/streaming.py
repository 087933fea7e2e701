"""Accumulate the statistics of :mod:`invopt.stats` from a Parquet log, a frame or frames.

A Parquet log is read in row batches of the model's columns only, decoded in a
background thread one batch ahead (Parquet decoding releases the GIL), so memory
does not grow with the log's length; non-finite values are refused with their
column and row, as :meth:`invopt.log.Log.validate` does.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from invopt.blocks import BlockAccumulator, BlockedStats, rows_per_block
from invopt.models import SRBModel
from invopt.saturation import ForceExtremes, ForceLimits
from invopt.stats import AffineStats, SRBStats

if TYPE_CHECKING:  # pandas loads on first use: the fit path streams Arrow batches
    import pandas as pd

    from invopt.models import JointModel

__all__ = ["force_extremes", "stream", "stream_blocks"]


def stream(
    source: str | Path | pd.DataFrame | Iterable[pd.DataFrame],
    model: SRBModel | JointModel,
    batch_size: int = 8192,
):
    """Accumulate the model's statistics from a Parquet file, a frame or frames.

    Returns :class:`SRBStats` for an :class:`SRBModel`, :class:`AffineStats`
    for a :class:`JointModel` (or a linear model with ``samples``).
    """
    return stream_blocks(source, model, batch_size).plain().total()


def stream_blocks(
    source: str | Path | pd.DataFrame | Iterable[pd.DataFrame],
    model,
    batch_size: int = 8192,
    limits: ForceLimits | None = None,
) -> BlockedStats:
    """The model's statistics per time block (:mod:`invopt.blocks`), in one pass.

    Parameters
    ----------
    limits : ForceLimits, optional
        Affine models: samples with a force channel at one of these limits (a
        saturated command) are left out (see :func:`invopt.saturation.detect`).
    """
    n_rows = _n_rows(source)
    if isinstance(source, str | Path):
        batches: Iterable[pd.DataFrame] = _parquet_batches(source, model, batch_size)
    elif _is_frame(source):
        batches = (source.iloc[i : i + batch_size] for i in range(0, len(source), batch_size))
    else:
        batches = source
    rows = rows_per_block(n_rows)
    if isinstance(model, SRBModel):
        acc = BlockAccumulator(lambda: SRBStats.zeros(12, len(model.feet)), rows)
        for _, b in _checked(batches):
            s = model.sample_rows(b)
            acc.feed(s.e.shape[-1], lambda st, sl, s=s: st.update_rows(
                s.e[:, sl], s.rho[..., sl], s.F[..., sl], s.contact[:, sl], s.yaw[sl]))
        return acc.result()
    n, m = model.dimensions()
    acc = BlockAccumulator(lambda: AffineStats.zeros(2 * n, m), rows)
    prev = None
    for _, b in _checked(batches):  # stacked (x_t, x_{t-1}): see invopt.inverse.iv
        x, F = model.samples(b)
        if not len(x):
            continue
        lag = x[:-1] if prev is None else np.vstack([prev, x[:-1]])
        cur, Fc = (x[1:], F[1:]) if prev is None else (x, F)
        prev = x[-1:]
        X = np.hstack([cur, lag])
        if limits is not None:
            keep = ~limits.at_limit(Fc)
            X, Fc = X[keep], Fc[keep]
        acc.feed(len(X), lambda st, sl, X=X, Fc=Fc: st.update(X[sl], Fc[sl]))
    out = acc.result()
    out.lag_n = n
    return out


def force_extremes(source, model, batch_size: int = 8192) -> ForceExtremes:
    """Per force channel: the extreme values and how many samples sit on them (one
    pass; the saturation test of :func:`invopt.saturation.detect`)."""
    if isinstance(source, str | Path):
        batches: Iterable = _parquet_batches(source, model, batch_size)
    elif _is_frame(source):
        batches = (source.iloc[i : i + batch_size] for i in range(0, len(source), batch_size))
    else:
        batches = source
    ext = None
    for _, b in _checked(batches):
        F = model.samples(b)[1]
        ext = ForceExtremes.zeros(F.shape[1]) if ext is None else ext
        ext.update(F)
    return ext if ext is not None else ForceExtremes.zeros(0)


def _n_rows(source) -> int | None:
    """Rows of a Parquet file (from its footer) or a frame; None for an iterable."""
    if isinstance(source, str | Path):
        import pyarrow.parquet as pq

        return int(pq.ParquetFile(source).metadata.num_rows)
    if _is_frame(source):
        return len(source)
    return None


def _is_frame(obj) -> bool:
    """Whether ``obj`` is a pandas DataFrame (without importing pandas: if it is not
    imported yet, nothing can be one)."""
    import sys

    pandas = sys.modules.get("pandas")
    return pandas is not None and isinstance(obj, pandas.DataFrame)


def _parquet_batches(path: str | Path, model, batch_size: int):
    """Row batches of the model's columns. ``pre_buffer=False``: pyarrow's default
    pre-buffering keeps whole row groups' bytes alive (resident memory then grows
    with the file), and only the needed columns are decoded. ``use_threads=False``:
    the batches are decoded in the prefetch thread already; pyarrow's own pool only
    adds CPU time (about 20 % more on 1e6 rows)."""
    import pyarrow.parquet as pq

    names = pq.read_schema(path).names
    cols = model.columns(names) if isinstance(model, SRBModel) else model.columns()
    pf = pq.ParquetFile(path, pre_buffer=False, buffer_size=1 << 16)
    batches = pf.iter_batches(batch_size=batch_size, columns=cols, use_threads=False)
    yield from _prefetch(_ArrowBatch(b) for b in batches)


def _prefetch(items, depth: int = 2):
    """Iterate ``items`` in a background thread, ``depth`` ahead (Parquet decoding
    releases the GIL, so it overlaps with the statistics of the previous batch)."""
    import queue
    import threading

    q: queue.Queue = queue.Queue(maxsize=depth)
    done, stop = object(), threading.Event()

    def put(item) -> None:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.05)
                return
            except queue.Full:
                continue

    def run() -> None:
        try:
            for item in items:
                if stop.is_set():
                    return
                put(item)
        except BaseException as exc:  # re-raised in the consumer
            put(exc)
        put(done)

    threading.Thread(target=run, daemon=True).start()
    try:
        while (item := q.get()) is not done:
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:  # the consumer stopped (or failed): let the producer finish
        stop.set()


class _ArrowBatch:
    """A Parquet record batch as one float64 array of rows (one per column), with
    the part of the DataFrame interface the models use (``columns``, ``rows``),
    which avoids a pandas conversion per batch.

    Columns are copied straight from their Arrow value buffers (bool columns cast to
    float64 first; a column with nulls becomes NaN, refused by :func:`_checked`):
    ``Array.to_numpy`` would import pandas on its first call, 0.2 s of a CLI fit."""

    def __init__(self, batch) -> None:
        self.columns = list(batch.schema.names)
        self.arr = np.empty((batch.num_columns, batch.num_rows))
        for i in range(batch.num_columns):
            self.arr[i] = _float_values(batch.column(i))
        self._idx = {c: i for i, c in enumerate(self.columns)}
        self.finite = bool(np.isfinite(self.arr).all())  # checked in the decoding thread

    def __len__(self) -> int:
        return self.arr.shape[1]

    def rows(self, cols) -> np.ndarray:
        """The columns ``cols`` as rows (len(cols), N); a view when they are all, in order."""
        if list(cols) == self.columns:
            return self.arr
        return self.arr[[self._idx[c] for c in cols]]


def _float_values(column) -> np.ndarray:
    """An Arrow array's values as float64 (nulls as NaN), without pandas."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if column.type != pa.float64():
        column = pc.cast(column, pa.float64())
    if column.null_count:
        column = pc.fill_null(column, np.nan)
    return np.frombuffer(column.buffers()[1], np.float64, len(column), 8 * column.offset)


def _checked(batches: Iterable[pd.DataFrame]):
    """Yield (first row, batch), refusing non-finite values as :meth:`Log.validate` does."""
    from invopt.errors import LogSchemaError

    start = 0
    for b in batches:
        if isinstance(b, _ArrowBatch):
            if b.finite:
                yield start, b
                start += len(b)
                continue
            names, values = b.columns, b.arr.T
        else:
            numeric = b.select_dtypes(include="number")
            names, values = list(numeric.columns), numeric.to_numpy(dtype=float)
        bad = ~np.isfinite(values)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise LogSchemaError(
                f"column {names[col]!r} has a non-finite value at row {start + row}; "
                "drop or interpolate those rows before fitting",
                column=str(names[col]),
            )
        yield start, b
        start += len(b)
