"""Sufficient statistics per time block: what the confidence intervals resample.

The statistics of :mod:`invopt.stats` are sums over samples, so the statistics of
consecutive time blocks add up to those of the log. Keeping them per block (a few
hundred blocks, whatever the log's length) gives the per-block scores of the
sandwich variance (:mod:`invopt.inverse.confidence`) and the folds of the held-out
test of a reward class, at no extra pass over the data.

:class:`BlockAccumulator` fills blocks of ``rows`` consecutive samples; when
``2 * max_blocks`` are full, neighbours are merged pairwise and the block length
doubles, so the number of blocks stays between ``max_blocks`` and twice that.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from typing import Any

__all__ = ["BlockAccumulator", "BlockedStats", "rows_per_block"]

MAX_BLOCKS = 128
MIN_ROWS = 16


def rows_per_block(n_rows: int | None, max_blocks: int = MAX_BLOCKS) -> int:
    """Initial block length for a log of ``n_rows`` samples (unknown: 64)."""
    if n_rows is None:
        return 64
    return max(int(n_rows) // (2 * max_blocks), MIN_ROWS)


@dataclasses.dataclass(eq=False)
class BlockedStats:
    """Statistics of consecutive time blocks, in time order.

    Attributes
    ----------
    blocks : list
        One statistics object (:class:`~invopt.stats.AffineStats` or
        :class:`~invopt.stats.SRBStats`) per block.
    """

    blocks: list[Any]
    lag_n: int | None = None

    @classmethod
    def from_arrays(cls, x, F, rows: int | None = None, lagged: bool = True,
                    exclude=None) -> BlockedStats:
        """Per-block :class:`~invopt.stats.AffineStats` of states ``x`` (N, n) and forces
        ``F`` (N, m) in time order (``rows`` per block; default about 256 blocks).

        ``lagged``: the statistics are of the stacked state :math:`(x_t, x_{t-1})` (the
        first sample dropped), for the instrumental-variable fit of
        :mod:`invopt.inverse.iv`; :meth:`plain` gives those of :math:`x_t` alone.
        ``exclude``: a :class:`~invopt.saturation.ForceLimits`, samples on a limit are
        left out (after pairing, so a pair is always two consecutive samples)."""
        import numpy as np

        from invopt.stats import AffineStats

        x, F = np.atleast_2d(x), np.atleast_2d(F)
        n = x.shape[1]
        if lagged:
            x, F = np.hstack([x[1:], x[:-1]]), F[1:]
        if exclude is not None:
            keep = ~exclude.at_limit(F)
            x, F = x[keep], F[keep]
        acc = BlockAccumulator(lambda: AffineStats.zeros(x.shape[1], F.shape[1]),
                               rows or rows_per_block(len(x)))
        acc.feed(len(x), lambda st, sl: st.update(x[sl], F[sl]))
        out = acc.result()
        out.lag_n = n if lagged else None
        return out

    def plain(self) -> BlockedStats:
        """The statistics of :math:`(x_t, 1, F_t)` of lagged blocks (themselves otherwise)."""
        if self.lag_n is None:
            return self
        import numpy as np

        from invopt.stats import AffineStats

        n = self.lag_n
        out = []
        for b in self.blocks:
            idx = np.r_[0:n, 2 * n : b.S.shape[0]]
            out.append(AffineStats(n, b.m, b.S[np.ix_(idx, idx)], b.count))
        return BlockedStats(out)

    def total(self) -> Any:
        """The statistics of the whole log (the sum of the blocks)."""
        out = self.blocks[0]
        for b in self.blocks[1:]:
            out = out + b
        return out

    def __add__(self, other: BlockedStats) -> BlockedStats:
        """Blocks of two logs (or two parts of one) side by side."""
        lag = self.lag_n if self.lag_n == other.lag_n else None
        a, b = (self, other) if lag is not None else (self.plain(), other.plain())
        return BlockedStats([*a.blocks, *b.blocks], lag)

    def __len__(self) -> int:
        return len(self.blocks)

    def folds(self, k: int) -> list[tuple[Any, Any]]:
        """``k`` contiguous folds: (statistics of the other folds, of this fold)."""
        nb = len(self.blocks)
        k = max(1, min(k, nb))
        edges = [round(i * nb / k) for i in range(k + 1)]
        parts = [BlockedStats(self.blocks[a:b]).total() for a, b in itertools.pairwise(edges)]
        out = []
        for i, held in enumerate(parts):
            rest = [p for j, p in enumerate(parts) if j != i]
            train = rest[0]
            for p in rest[1:]:
                train = train + p
            out.append((train, held))
        return out

    def sub(self, blocks: list[Any]) -> BlockedStats:
        """Blocks of the same kind (lagged or not)."""
        return BlockedStats(blocks, self.lag_n)


class BlockAccumulator:
    """Fill time blocks of statistics from batches of consecutive samples.

    Parameters
    ----------
    zeros : callable
        Returns empty statistics.
    rows : int
        Initial block length (samples).
    max_blocks : int
        Blocks are merged pairwise when twice as many are full.
    """

    def __init__(self, zeros: Callable[[], Any], rows: int = 64, max_blocks: int = MAX_BLOCKS):
        self.zeros, self.rows, self.max_blocks = zeros, max(int(rows), 1), max_blocks
        self.blocks: list[Any] = []
        self.current, self.filled = zeros(), 0

    def feed(self, n_rows: int, update: Callable[[Any, slice], None]) -> None:
        """Add ``n_rows`` samples; ``update(stats, rows)`` adds the rows ``rows`` of the
        batch to ``stats`` in place."""
        start = 0
        while start < n_rows:
            take = min(self.rows - self.filled, n_rows - start)
            update(self.current, slice(start, start + take))
            self.filled += take
            start += take
            if self.filled == self.rows:
                self._close()

    def _close(self) -> None:
        self.blocks.append(self.current)
        self.current, self.filled = self.zeros(), 0
        if len(self.blocks) >= 2 * self.max_blocks:
            pairs = zip(self.blocks[0::2], self.blocks[1::2], strict=True)
            self.blocks = [a + b for a, b in pairs]
            self.rows *= 2

    def result(self) -> BlockedStats:
        """The blocks so far (a partial last block included)."""
        blocks = list(self.blocks)
        if self.filled:
            blocks.append(self.current)
        if not blocks:
            blocks = [self.current]
        return BlockedStats(blocks)
