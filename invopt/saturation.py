"""Forces at their limits: detected, reported, and left out of the quadratic fit.

A saturated command (a torque limit, ``f_max``, a clipped actuator) piles samples
up on one value: with the command clipped at :math:`u_{max}` a share of the logged
samples equals :math:`u_{max}` exactly, which no continuous policy plus noise does.
No reward of the quadratic class describes that part of the behaviour (its
maximiser is linear in the state), so the fit uses the other samples and the
verdict states the share.

:class:`ForceExtremes` keeps, per force channel, the extreme values seen and how
many samples sit on them (within a relative ``1e-9``), in one pass over the log;
:func:`detect` turns them into :class:`ForceLimits` where the share on a limit is
at least ``min_share`` (default 0.5 %).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["MIN_SHARE", "ForceExtremes", "ForceLimits", "detect"]

MIN_SHARE = 0.005
RTOL = 1e-9


@dataclasses.dataclass(eq=False)
class ForceExtremes:
    """Running per-channel minimum and maximum and the counts of samples on them."""

    lo: np.ndarray
    hi: np.ndarray
    n_lo: np.ndarray
    n_hi: np.ndarray
    count: int = 0

    @classmethod
    def zeros(cls, m: int) -> ForceExtremes:
        return cls(np.full(m, np.inf), np.full(m, -np.inf), np.zeros(m, int), np.zeros(m, int))

    def _tol(self, v: np.ndarray) -> np.ndarray:
        return RTOL * np.maximum(np.abs(v), 1e-300)

    def update(self, F: np.ndarray) -> ForceExtremes:
        """Add a batch of forces (N, m) in place."""
        F = np.asarray(F, float)
        if not F.size:
            return self
        for side, pick in (("hi", np.max), ("lo", np.min)):
            cur, n = getattr(self, side), getattr(self, "n_" + side)
            new = pick(F, axis=0)
            better = new > cur if side == "hi" else new < cur
            cur = np.where(better, new, cur)
            on = np.abs(F - cur) <= self._tol(cur)
            n = np.where(better, 0, n) + on.sum(0)
            setattr(self, side, cur)
            setattr(self, "n_" + side, n)
        self.count += len(F)
        return self


@dataclasses.dataclass(frozen=True, eq=False)
class ForceLimits:
    """Detected limits: per channel a lower and an upper value (``-inf``/``inf`` where
    the channel is not saturated there) and the share of samples on them."""

    lo: np.ndarray
    hi: np.ndarray
    share: float
    channels: tuple[int, ...]

    def at_limit(self, F: np.ndarray) -> np.ndarray:
        """Rows of ``F`` (N, m) with some channel on a detected limit."""
        F = np.asarray(F, float)
        # an absent limit (+-inf) keeps its infinite bound (inf - inf would be NaN)
        lo = np.where(np.isfinite(self.lo), self.lo + RTOL * np.abs(self.lo), self.lo)
        hi = np.where(np.isfinite(self.hi), self.hi - RTOL * np.abs(self.hi), self.hi)
        return ((F <= lo) | (F >= hi)).any(1)

    def describe(self, names: tuple[str, ...] | list[str]) -> str:
        """E.g. ``"tau.FR_hip at -23.7 and 23.7"``."""
        parts = []
        for c in self.channels:
            ends = [f"{v:.4g}" for v in (self.lo[c], self.hi[c]) if np.isfinite(v)]
            parts.append(f"{names[c]} at {' and '.join(ends)}")
        return "; ".join(parts)


def detect(ext: ForceExtremes, min_share: float = MIN_SHARE) -> ForceLimits | None:
    """The channels whose extreme value holds at least ``min_share`` of the samples.

    Returns None when no channel is saturated. ``share`` is an upper bound of the
    share of samples on a limit (the channels' counts added; exact with one channel).
    A constant channel is not a saturated one (it is unexcited): it is skipped."""
    if ext.count == 0:
        return None
    need = max(min_share * ext.count, 2)
    moving = ext.hi > ext.lo
    sat_hi = moving & (ext.n_hi >= need)
    sat_lo = moving & (ext.n_lo >= need)
    if not (sat_hi.any() or sat_lo.any()):
        return None
    lo = np.where(sat_lo, ext.lo, -np.inf)
    hi = np.where(sat_hi, ext.hi, np.inf)
    share = float(min(1.0, (ext.n_hi * sat_hi + ext.n_lo * sat_lo).sum() / ext.count))
    chans = tuple(int(c) for c in np.flatnonzero(sat_hi | sat_lo))
    return ForceLimits(lo, hi, share, chans)
