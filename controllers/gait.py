"""Periodic gaits as data: MIT's offset-duration gait table on a fixed clock.

A gait cycle of period :math:`T` is split into :math:`N = 10` equal segments.
Leg :math:`j` (order FR, FL, HR, HL) starts its stance at segment ``offsets[j]``
and stays in stance for ``stance`` segments. On the fixed clock (time since the
gait started, never since the last MPC solve, so a late solve cannot shift the
gait), the phase of leg :math:`j` at time :math:`t` is

.. math::

    \\phi_j(t) = \\left(\\frac{t}{T} - \\frac{o_j}{N}\\right) \\bmod 1 ,

the leg is in stance while :math:`\\phi_j < d` with duty factor :math:`d = s/N`,
its stance phase is :math:`\\phi_j / d` and its swing phase
:math:`(\\phi_j - d) / (1 - d)`. Stance time :math:`d T`, swing time
:math:`(1 - d) T` (0.13 s for MIT's trot at :math:`T = 0.26` s).

Source of the table: MIT Cheetah-Software ``ConvexMPCLocomotion`` gait
definitions (see ``cheetah_reference.md``); the numbers are data, the code is
this project's.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from invopt.errors import ConfigError, UnknownNameError

__all__ = ["FOOTHOLD_SHIFT", "GAITS", "N_SEGMENTS", "Gait", "GaitConfig", "GaitPhase", "make_gait"]

N_SEGMENTS = 10
"""Segments per gait cycle (MIT's ``nSegment``)."""

# name -> (offsets FR, FL, HR, HL in segments, stance duration in segments).
# Source: Cheetah-Software user/MIT_Controller ConvexMPCLocomotion.cpp (commit c71c5a1).
GAITS: dict[str, tuple[tuple[int, int, int, int], int]] = {
    "trot": ((0, 5, 5, 0), 5),
    "trot_running": ((0, 5, 5, 0), 4),
    "bound": ((5, 5, 0, 0), 4),
    "pronk": ((0, 0, 0, 0), 4),
    "pace": ((5, 0, 5, 0), 5),
    "gallop": ((0, 2, 7, 9), 4),
    "walk": ((0, 3, 5, 8), 5),
    "stand": ((0, 0, 0, 0), 10),
}

# name -> outward shift of the footholds, m (this project's addition; MIT's table has none).
# A pace stands on one side's legs at a time; the Go2's feet are 0.28 m apart, so that support
# line passes 0.14 m beside the CoM and the body rolls by +-0.75 rad every step (measured at
# 0.5 m/s). Footholds 0.12 m inward put the support lines 0.02 m from the CoM (roll +-0.16).
FOOTHOLD_SHIFT: dict[str, float] = {"pace": -0.12}


@dataclasses.dataclass(frozen=True)
class GaitConfig:
    """Gait choice and timing.

    Attributes
    ----------
    name : str
        A key of :data:`GAITS` (``trot``, ``trot_running``, ``bound``, ``pronk``,
        ``pace``, ``gallop``, ``walk``, ``stand``; ``-`` is accepted for ``_``).
    period : float
        Gait cycle period :math:`T`, s (MIT: 10 MPC steps of 26 ms = 0.26 s).
    foothold_shift : float or None
        Outward shift of the footholds, m (``None``: the gait's entry of
        :data:`FOOTHOLD_SHIFT`, else 0).
    """

    name: str = "trot"
    period: float = 0.26
    foothold_shift: float | None = None

    def shift(self) -> float:
        """The foothold shift in effect, m."""
        if self.foothold_shift is not None:
            return float(self.foothold_shift)
        return FOOTHOLD_SHIFT.get(self.name.replace("-", "_"), 0.0)


@dataclasses.dataclass(frozen=True)
class GaitPhase:
    """Per-leg gait state at one instant.

    Attributes
    ----------
    contact : ndarray (4,) of bool
        Scheduled stance.
    stance_phase, swing_phase : ndarray (4,)
        Progress in [0, 1) through the current stance / swing (0 where not in it).
    stance_time, swing_time : float
        Durations of the stance and swing of each leg, s.
    swing_remaining : ndarray (4,)
        Time left in the current swing (0 in stance), s.
    """

    contact: np.ndarray
    stance_phase: np.ndarray
    swing_phase: np.ndarray
    stance_time: float
    swing_time: float
    swing_remaining: np.ndarray


class Gait:
    """An offset-duration gait on a fixed clock.

    Parameters
    ----------
    offsets : sequence of 4 int
        Stance start per leg, in segments of the cycle, each in ``[0, N)``.
    stance : int
        Stance duration in segments, ``1 <= stance <= N``.
    period : float
        Cycle period, s, positive.
    name : str
        Label.

    Raises
    ------
    ConfigError
        On offsets outside ``[0, N)``, a stance outside ``[1, N]`` or a
        non-positive period.
    """

    def __init__(
        self, offsets: tuple[int, ...], stance: int, period: float, name: str = "custom"
    ) -> None:
        offsets = tuple(int(o) for o in offsets)
        if len(offsets) != 4 or any(o < 0 or o >= N_SEGMENTS for o in offsets):
            raise ConfigError(
                f"gait {name!r}: expected 4 offsets in [0, {N_SEGMENTS}), found {offsets}",
                key="gait.offsets",
            )
        if not 1 <= int(stance) <= N_SEGMENTS:
            raise ConfigError(
                f"gait {name!r}: expected a stance of 1..{N_SEGMENTS} segments, found {stance}",
                key="gait.stance",
            )
        if not period > 0:
            raise ConfigError(
                f"gait {name!r}: expected a positive period in s, found {period}",
                key="gait.period",
            )
        self.name = name
        self.offsets = np.array(offsets, dtype=float) / N_SEGMENTS
        self._offsets = self.offsets.tolist()
        self.duty = int(stance) / N_SEGMENTS
        self.period = float(period)
        self.stance_time = self.duty * self.period
        self.swing_time = (1.0 - self.duty) * self.period
        self._midpoints: dict[tuple[float, int], np.ndarray] = {}  # (dt, n) -> step midpoints

    def leg_phase(self, t: float | np.ndarray) -> np.ndarray:
        """Raw phase :math:`\\phi_j(t)` in [0, 1), shape ``t.shape + (4,)``."""
        t = np.asarray(t, dtype=float)
        return np.mod(t[..., None] / self.period - self.offsets, 1.0)

    def contact(self, t: float | np.ndarray) -> np.ndarray:
        """Scheduled stance at time(s) ``t``, bool, shape ``t.shape + (4,)``."""
        return self.leg_phase(t) < self.duty - 1e-12

    def contact_and_swing_phase(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Scheduled stance (4,) bool and swing phase (4,) at time ``t`` (of :meth:`phase`)."""
        contact, swing = self.contact_and_swing_lists(t)
        return np.array(contact), np.array(swing)

    def contact_and_swing_lists(self, t: float) -> tuple[list[bool], list[float]]:
        """:meth:`contact_and_swing_phase` as Python lists.

        Four legs: Python floats (the same IEEE arithmetic as the array form of
        :meth:`leg_phase`, at a fraction of its call overhead).
        """
        x, d = t / self.period, self.duty
        o0, o1, o2, o3 = self._offsets  # four legs, written out (no comprehension frames)
        phi = ((x - o0) % 1.0, (x - o1) % 1.0, (x - o2) % 1.0, (x - o3) % 1.0)
        e, span = d - 1e-12, 1.0 - d
        contact = [phi[0] < e, phi[1] < e, phi[2] < e, phi[3] < e]
        if d < 1.0:
            swing = [0.0 if c else (p - d) / span for p, c in zip(phi, contact, strict=True)]
        else:
            swing = [0.0] * 4
        return contact, swing

    def phase(self, t: float) -> GaitPhase:
        """Per-leg stance/swing state at time ``t`` on the gait clock."""
        phi = np.mod(t / self.period - self.offsets, 1.0)
        contact, swing_phase = self.contact_and_swing_phase(t)
        stance_phase = contact * (phi / self.duty)
        swing_remaining = ~contact * ((1.0 - swing_phase) * self.swing_time)
        return GaitPhase(
            contact, stance_phase, swing_phase, self.stance_time, self.swing_time,
            swing_remaining,
        )

    def horizon(self, t0: float, dt: float, n: int) -> np.ndarray:
        """Contact schedule of an MPC horizon, shape ``(n, 4)``.

        Step :math:`k` covers :math:`[t_0 + k\\,dt, t_0 + (k+1)\\,dt)`; its contact
        is the schedule at the step's midpoint :math:`t_0 + (k + 1/2)\\,dt`
        (with ``dt = T / N`` and solves on segment boundaries this is exactly the
        segment's contact).
        """
        key = (dt, n)
        mid = self._midpoints.get(key)
        if mid is None:
            mid = self._midpoints[key] = (np.arange(n) + 0.5) * dt
        return np.mod((t0 + mid)[:, None] / self.period - self.offsets, 1.0) < self.duty - 1e-12


def make_gait(config: GaitConfig) -> Gait:
    """Build the :class:`Gait` named by ``config``.

    Raises
    ------
    UnknownNameError
        If the name is not a key of :data:`GAITS`.
    """
    key = config.name.replace("-", "_")
    if key not in GAITS:
        raise UnknownNameError("gait", config.name, list(GAITS))
    offsets, stance = GAITS[key]
    return Gait(offsets, stance, config.period, name=key)
