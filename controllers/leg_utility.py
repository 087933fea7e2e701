"""Gait-free, event-based stepping by kinematic leg utility (Bjelonic et al., arXiv 2010.06322).

The utility of a stance leg measures how much kinematic room it has left.
With the foot's offset :math:`r` from its reference point (the hip projected on
the ground) decomposed along (:math:`r_\\parallel`) and across
(:math:`r_\\perp`) the commanded direction of motion,

.. math::

    u = \\mathrm{clip}\\left(1 - \\sqrt{(r_\\parallel / l_\\parallel)^2
        + (r_\\perp / l_\\perp)^2},\\; 0,\\; 1\\right) .

A stance leg lifts off when :math:`u < u_{min}` and both its neighbours (the
other leg of its pair, left/right, and the other leg of its side, front/hind)
are in stance; it then swings for a fixed time to its Raibert foothold and is
in stance again. Candidates are taken lowest utility first, so diagonal legs
(which are not neighbours) may lift together.

Defaults: the reimplementation's :math:`l_\\parallel = 0.4`, :math:`l_\\perp = 0.2`
m and :math:`u_{min} = 0.3` are for a leg of about 0.6 m; scaled by the Go2's
0.426 m (thigh + calf) they become 0.28 and 0.14 m.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from invopt.errors import ConfigError

__all__ = ["NEIGHBOURS", "LegUtilityConfig", "UtilityScheduler", "leg_utility"]

# FR, FL, HR, HL: lateral partner and same-side partner.
NEIGHBOURS = ((1, 2), (0, 3), (3, 0), (2, 1))


@dataclasses.dataclass(frozen=True)
class LegUtilityConfig:
    """Leg-utility stepping.

    Attributes
    ----------
    l_par, l_perp : float
        Ellipse half-axes along and across the motion, m.
    threshold : float
        Lift-off utility :math:`u_{min}`.
    swing_time : float
        Swing duration, s (a multiple of the MPC step: events happen on MPC ticks).
    min_stance_time : float
        A leg stays in stance at least this long after touchdown, s.
    """

    l_par: float = 0.28
    l_perp: float = 0.14
    threshold: float = 0.3
    swing_time: float = 0.13
    min_stance_time: float = 0.078

    def check(self) -> None:
        """Check the values; raise :class:`ConfigError` naming the key."""
        for key in ("l_par", "l_perp", "swing_time"):
            if not getattr(self, key) > 0:
                raise ConfigError(
                    f"leg_utility.{key}: expected a positive number, found "
                    f"{getattr(self, key)}", key=f"leg_utility.{key}")
        if not 0.0 <= self.threshold < 1.0:
            raise ConfigError(
                f"leg_utility.threshold: expected a number in [0, 1), found {self.threshold}",
                key="leg_utility.threshold")


def leg_utility(
    foot_xy: np.ndarray, ref_xy: np.ndarray, direction_xy: np.ndarray, l_par: float,
    l_perp: float,
) -> np.ndarray:
    """Kinematic utility of each leg, shape (4,), in [0, 1].

    Parameters
    ----------
    foot_xy, ref_xy : ndarray (4, 2)
        Foot positions and reference points (hips on the ground), world, m.
    direction_xy : ndarray (2,)
        Direction of motion (normalised here; any non-zero vector), world.
    l_par, l_perp : float
        Half-axes, m.
    """
    d = np.asarray(direction_xy, float)
    d = d / np.linalg.norm(d)
    r = np.asarray(foot_xy, float) - np.asarray(ref_xy, float)
    r_par = r @ d
    r_perp = r @ np.array([-d[1], d[0]])
    return np.clip(1.0 - np.sqrt((r_par / l_par) ** 2 + (r_perp / l_perp) ** 2), 0.0, 1.0)


class UtilityScheduler:
    """Event-based contact schedule: lift-offs by utility, timed swings.

    Call :meth:`update` once per control tick with the current utilities.
    """

    def __init__(self, config: LegUtilityConfig) -> None:
        config.check()
        self.config = config
        self.reset(0.0)

    def reset(self, t: float) -> None:
        """All legs in stance since ``t``."""
        self.contact = np.ones(4, bool)
        self.event_time = np.full(4, float(t))  # last touchdown (stance) or lift-off (swing)

    def update(self, t: float, utility: np.ndarray) -> np.ndarray:
        """Advance to time ``t``; return the lift-off flags of this tick, shape (4,)."""
        c = self.config
        ended = ~self.contact & (t - self.event_time >= c.swing_time - 1e-9)
        self.contact[ended] = True
        self.event_time[ended] = t
        liftoff = np.zeros(4, bool)
        for i in np.argsort(utility):
            ready = t - self.event_time[i] >= c.min_stance_time - 1e-9
            if (self.contact[i] and ready and utility[i] < c.threshold
                    and all(self.contact[j] for j in NEIGHBOURS[i])):
                self.contact[i] = False
                self.event_time[i] = t
                liftoff[i] = True
        return liftoff

    def swing_phase(self, t: float) -> np.ndarray:
        """Swing progress in [0, 1] per leg (0 in stance)."""
        phase = (t - self.event_time) / self.config.swing_time
        return np.where(self.contact, 0.0, np.clip(phase, 0.0, 1.0))

    def horizon(self, t0: float, dt: float, n: int) -> np.ndarray:
        """Predicted contacts of an MPC horizon (swings end on time, no new lift-offs), (n, 4)."""
        mid = t0 + (np.arange(n) + 0.5) * dt
        end = self.event_time + self.config.swing_time
        return self.contact[None, :] | (mid[:, None] >= end[None, :])
