"""Blind contact detection: early and late touchdowns, and the stumble reflex.

A blind controller's schedule says when a foot should land; on stairs it lands early (the
tread is higher than the ground estimate), late (a step down: the foot hovers at the
height it expected), or hits a riser in mid-swing; even on flat ground the Go2's feet,
lagging their soft swing impedance, land 10-20 ms after the schedule. As on MIT's Cheetah 3
(Bledt et al., "Contact model fusion for event-based locomotion in unstructured terrains",
ICRA 2018), the controller then follows the contacts it detects, not the schedule.

A foot *touches* when the ground pushes it: from the foot dynamics
:math:`\\Lambda \\dot v = f + f_g` (:math:`\\Lambda` the leg's operational-space
inertia at the nominal stance, world frame; :math:`f` the force the leg exerted at the foot
over the last tick, :mod:`controllers.leg_kernel`; :math:`\\dot v` the foot's acceleration
over that tick from its velocity, the controller's state estimate), the ground's vertical
force is estimated as

.. math::

    \\hat f_{g,z} = e_z^T (\\Lambda \\dot v - f) ,

and a foot touches while :math:`\\hat f_{g,z}` > ``touch_force`` (``debounce`` ticks in a
row; it lets go below half of it). A foot in the air accelerates as the leg pushes it
(:math:`\\hat f_{g,z} \\approx 0`, up to the model's error: the base's acceleration and
the inertia's change with the pose, a few newtons); a foot on the ground does not. Then:

* **early touchdown**: a swing foot past ``early_phase`` of its swing that touches
  while it moves slower than ``stop_speed`` (the ground stopped it; the estimate of a
  swinging foot decelerating in the air, or under a rolling base, reads 30-90 N at times,
  and a foot taken for landed in the air tipped the trot over on the 8 cm stairs)
  becomes a stance leg until its next scheduled lift-off (in the MPC's horizon too);
* **late touchdown**: a foot in its scheduled stance that has pushed down (the leg's
  force below :math:`-` ``touch_force``) for ``late_grace`` ticks without a touch, or a
  stance foot that stops touching while it sinks faster than
  ``slip_speed`` (off an edge), keeps swinging with no force planned, its target going
  down from the planned touchdown height at ``search_speed``, until it touches while
  sinking slower than ``stop_speed`` (or ``search_depth`` is reached), and then stands (as
  on Cheetah 3, the leg keeps extending instead of standing in the air; 1.5 m/s, about
  the speed of the swing's descent, reaches an 8 cm tread in 50 ms: at 0.5 m/s the
  diagonal partner carried the body alone for 160 ms per step down and the trot rolled
  over on every seed of the 8 cm stairs, bench/terrain.py);
* **stumble**: a swing foot in the first ``stumble_phase`` of its swing that lags its
  trajectory horizontally by more than ``stumble_error`` has hit an obstacle (a riser):
  it backs off ``stumble_back`` from where it hit and rises ``stumble_lift`` above it
  before it moves on (its x, y wait ``stumble_delay`` of the swing; its apex is raised),
  and it cannot touch down early until it is past where it hit (a foot pressed against
  a riser is held up by friction, not by a tread).

Each event can trigger an MPC solve (``resolve``) so that the forces follow the new
contacts at once. The signals are the controller's own: the feet's positions and
velocities from its state estimate and the swing trajectory it commands; the true
contacts of the simulation (``contact`` in the log) are only used to test it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from invopt.errors import ConfigError

__all__ = ["ContactDetectionConfig", "ContactDetector"]

SCHEDULED, EARLY, SEARCH = 0, 1, 2  # a leg's mode


@dataclasses.dataclass(frozen=True)
class ContactDetectionConfig:
    """Contact detection of the locomotion stack (module docstring).

    Attributes
    ----------
    enabled : bool
        Follow detected contacts (else the schedule alone, bit for bit).
    touch_force : float
        Estimated vertical ground force of a touching foot, N.
    early_phase : float
        Swing phase after which a touching foot is an early touchdown.
    late_grace : int
        Ticks a stance foot pushes without a touch before it searches.
    slip_speed : float
        Sinking speed of a stance foot that lost the ground, m/s.
    search_speed, search_depth : float
        Descent of a late foot's target (m/s) and how far it searches (m).
    debounce : int
        Ticks a touch must hold.
    stop_speed : float
        A touch ends a swing only while the foot moves slower than this, and a search only
        while it sinks slower, m/s (the ground stops the foot; a swinging foot decelerating
        in the air, or a base rolling, can read as a touch).
    stumble : bool
        Raise the swing of a foot that hits an obstacle.
    stumble_phase, stumble_error, stumble_lift, stumble_back, stumble_delay : float
        Part of the swing watched, horizontal lag that is a hit (m), rise above the hit
        (m), back-off (m), and the share of the swing x, y wait.
    resolve : bool
        Solve the MPC on the tick of a touchdown event.
    """

    enabled: bool = False
    touch_force: float = 20.0
    early_phase: float = 0.5
    late_grace: int = 8
    slip_speed: float = 0.3
    search_speed: float = 1.5
    search_depth: float = 0.25
    debounce: int = 2
    stop_speed: float = 0.15
    stumble: bool = True
    stumble_phase: float = 0.6
    stumble_error: float = 0.03
    stumble_lift: float = 0.06
    stumble_back: float = 0.02
    stumble_delay: float = 0.25
    resolve: bool = True

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key on a value out of range."""
        for key in ("early_phase", "stumble_phase", "stumble_delay"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ConfigError(f"contact_detection.{key}: expected a swing phase in [0, 1], "
                                  f"found {getattr(self, key)!r}", key=f"contact_detection.{key}")
        for key in ("touch_force", "slip_speed", "search_speed", "search_depth",
                    "stop_speed", "stumble_error", "stumble_lift", "stumble_back"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"contact_detection.{key}: expected a positive number, found "
                                  f"{value!r}", key=f"contact_detection.{key}")
        for key, low in (("debounce", 1), ("late_grace", 0)):
            value = getattr(self, key)
            if not (isinstance(value, int) and value >= low):
                raise ConfigError(f"contact_detection.{key}: expected an integer >= {low}, found "
                                  f"{value!r}", key=f"contact_detection.{key}")


class ContactDetector:
    """Per-leg touch estimates, modes and counters (module docstring).

    Parameters
    ----------
    config : ContactDetectionConfig
    dt : float
        Control period, s.
    inertia : ndarray (4, 3, 3)
        The legs' operational-space inertias, body frame
        (:func:`controllers.swing.leg_inertias`).
    lift : float
        The swing's lift fraction (:class:`controllers.swing.SwingConfig`).
    """

    def __init__(self, config: ContactDetectionConfig, dt: float, inertia: np.ndarray,
                 lift: float = 0.0) -> None:
        config.check()
        self.config = config
        self.dt = float(dt)
        self.inertia = np.asarray(inertia, float)
        self.lift = float(lift)
        self.reset()

    def reset(self) -> None:
        """Every leg as scheduled, standing."""
        self.mode = [SCHEDULED] * 4
        self.landed = [True] * 4
        self.touch = [True] * 4
        self.force = [0.0] * 4  # estimated vertical ground forces, N
        self._count = [0] * 4
        self._pushed = [0] * 4  # ticks a stance foot pushed without a touch
        self._stumbled = [False] * 4
        self._was_stance = [True] * 4
        self._v_prev: np.ndarray | None = None
        self._lifts = np.zeros(4)
        self._hit = [(0.0, 0.0)] * 4  # where a stumbling foot hit
        self.search_z = [0.0] * 4  # current target height of a searching foot
        self._search_end = [0.0] * 4
        self.search_xy = [(0.0, 0.0)] * 4
        self.events = 0

    def estimate(self, R: np.ndarray, vel: np.ndarray, force: np.ndarray) -> list[float]:
        """Vertical ground forces on the feet (module docstring), N: ``vel`` this tick's foot
        velocities, ``force`` the legs' forces of the last tick (world)."""
        if self._v_prev is None:
            self._v_prev = vel.copy()
        acc = (vel - self._v_prev) / self.dt
        self._v_prev = vel.copy()
        row = R[2] @ self.inertia @ R.T  # e_z^T R Lambda R^T, per leg: (4, 3)
        return (np.einsum("ij,ij->i", row, acc) - force[:, 2]).tolist()

    def update(self, scheduled: list[bool], phase: list[float], feet: np.ndarray,
               vel: np.ndarray, p0: np.ndarray, pf: np.ndarray, h: np.ndarray,
               lifts: np.ndarray, R: np.ndarray, force: np.ndarray
               ) -> tuple[list[bool], bool]:
        """The contacts to follow this tick and whether a touchdown event occurred.

        ``scheduled``: the schedule's stance flags; ``phase``: swing phases; ``feet``,
        ``vel``: foot positions and velocities (4, 3), world; ``p0``, ``pf``: lift-off and
        touchdown points; ``h``, ``lifts``: the swings' apex heights and lift fractions;
        ``R``: base rotation; ``force``: the legs' forces at the feet of the last tick. A
        stumble changes ``p0``, ``h`` and ``lifts`` of its leg in place.
        """
        self._lifts = lifts
        c = self.config
        self.force = self.estimate(R, vel, force)
        out, event = [], False
        z, vz = feet[:, 2].tolist(), vel[:, 2].tolist()
        speed = np.linalg.norm(vel, axis=1).tolist()
        for i in range(4):
            f = self.force[i]
            self._count[i] = self._count[i] + 1 if f > c.touch_force else 0
            if self._count[i] >= c.debounce:
                self.touch[i] = True
            elif f < 0.5 * c.touch_force:
                self.touch[i] = False
            if scheduled[i]:
                pushing = force[i, 2] < -c.touch_force and not self.touch[i]
                self._pushed[i] = self._pushed[i] + 1 if pushing else 0
                mode, e = self._stance(i, self.mode[i], z[i], vz[i], feet, pf)
            else:
                mode, e = self._swing(i, self.mode[i], phase[i], speed[i], feet, p0, pf, h)
            event |= e
            self.mode[i], self._was_stance[i] = mode, scheduled[i]
            out.append(mode == EARLY or (scheduled[i] and mode != SEARCH))
        self.events += event
        return out, event

    def _stance(self, i: int, mode: int, z: float, v: float, feet: np.ndarray,
                pf: np.ndarray) -> tuple[int, bool]:
        c = self.config
        if mode == EARLY:
            mode = SCHEDULED  # the schedule's stance took over
        if mode == SCHEDULED:
            if self.touch[i]:
                self.landed[i] = True
                return mode, False
            late = not self.landed[i] and self._pushed[i] >= max(c.late_grace, 1)
            slip = self.landed[i] and v < -c.slip_speed
            if not (late or slip):
                return mode, False
            self.search_z[i] = min(float(pf[i, 2]), z) if late else z
            self._search_end[i] = self.search_z[i] - c.search_depth
            self.search_xy[i] = (float(feet[i, 0]), float(feet[i, 1]))
            self.landed[i] = False
            return SEARCH, True
        self.search_z[i] = max(self.search_z[i] - c.search_speed * self.dt, self._search_end[i])
        if (self.touch[i] and v > -c.stop_speed) or self.search_z[i] <= self._search_end[i]:
            self.landed[i] = True
            return SCHEDULED, True
        return mode, False

    def _swing(self, i: int, mode: int, phi: float, v: float, feet: np.ndarray,
               p0: np.ndarray, pf: np.ndarray, h: np.ndarray) -> tuple[int, bool]:
        c = self.config
        if self._was_stance[i]:  # lifted by the schedule: a new swing
            mode, self.landed[i], self._stumbled[i] = SCHEDULED, False, False
            self.touch[i] = False
        if mode != SCHEDULED:
            return mode, False
        lag = self._lag(i, phi, feet, p0, pf)
        if c.stumble and not self._stumbled[i] and phi < c.stumble_phase and (
                lag > c.stumble_error):
            self._stumble(i, phi, feet, p0, pf, h)
        blocked = self._stumbled[i] and self._past_hit(i, feet, p0, pf) < 0.01
        if phi >= c.early_phase and self.touch[i] and v < c.stop_speed and not blocked:
            self.landed[i] = True
            return EARLY, True
        return mode, False

    def _lag(self, i: int, phi: float, feet: np.ndarray, p0: np.ndarray,
             pf: np.ndarray) -> float:
        """How far leg ``i``'s foot lags its swing along the swing's direction, m."""
        dx, dy = pf[i, 0] - p0[i, 0], pf[i, 1] - p0[i, 1]
        length = math.hypot(dx, dy)
        if length < 1e-6:
            return 0.0
        li = float(self._lifts[i])
        x = min(max((phi - li) / (1.0 - li), 0.0), 1.0)
        s = x * x * (3.0 - 2.0 * x)  # the trajectory's progress along x, y
        return s * length - ((feet[i, 0] - p0[i, 0]) * dx + (feet[i, 1] - p0[i, 1]) * dy) / length

    def _past_hit(self, i: int, feet: np.ndarray, p0: np.ndarray, pf: np.ndarray) -> float:
        """How far leg ``i``'s foot is past where it hit, along the swing, m."""
        dx, dy = pf[i, 0] - p0[i, 0], pf[i, 1] - p0[i, 1]
        length = max(math.hypot(dx, dy), 1e-9)
        hx, hy = self._hit[i]
        return ((feet[i, 0] - hx) * dx + (feet[i, 1] - hy) * dy) / length

    def _stumble(self, i: int, phi: float, feet: np.ndarray, p0: np.ndarray, pf: np.ndarray,
                 h: np.ndarray) -> None:
        """Leg ``i`` hit an obstacle: back off, rise above the hit, then move on."""
        c = self.config
        dx, dy = pf[i, 0] - p0[i, 0], pf[i, 1] - p0[i, 1]
        length = math.hypot(dx, dy)
        self._hit[i] = (float(feet[i, 0]), float(feet[i, 1]))
        p0[i, 0] = feet[i, 0] - c.stumble_back * dx / length
        p0[i, 1] = feet[i, 1] - c.stumble_back * dy / length
        h[i] = max(h[i], float(feet[i, 2] - p0[i, 2]) + c.stumble_lift)
        self._lifts[i] = min(phi + c.stumble_delay, 0.8)
        self._stumbled[i] = True
