"""Blind contact detection: early and late touchdowns, and the stumble reflex.

A blind controller's schedule says when a foot should land; on stairs it lands early (the
tread is higher than the ground estimate), late (a step down: the foot hovers at the
height it expected), or hits a riser in mid-swing; even on flat ground the Go2's feet,
lagging their soft swing impedance, land 10-20 ms after the schedule. As on MIT's Cheetah 3
(Bledt et al., "Contact model fusion for event-based locomotion in unstructured terrains",
ICRA 2018), the controller then follows the contacts it detects, not the schedule.

A foot has **touched down** when it stopped after descending: its vertical speed was
below :math:`-v_d` (``descend_speed``) within the last ``memory`` ticks, is now above
:math:`-v_s` (``blocked_speed``), and it stands more than ``blocked_height`` above its
target (the swing's, or the search's), all for ``debounce`` ticks. A foot that reaches
its target in the air (a hover) stops *at* the target, and one at the top of its swing has
not been descending, so neither counts. Then:

* **early touchdown**: a swing foot past ``early_phase`` of its swing that touches down
  becomes a stance leg until its next scheduled lift-off (in the MPC's horizon too);
* **late touchdown**: a foot whose scheduled stance begins before it touched down, or a
  stance foot that sinks faster than ``slip_speed`` for ``debounce`` ticks (off an
  edge), keeps swinging with no force planned, its target going down from the planned
  touchdown height at ``search_speed``, until it touches down (or ``search_depth`` is
  reached), and then stands;
* **stumble**: a swing foot in the first ``stumble_phase`` of its swing that lags its
  trajectory horizontally by more than ``stumble_error`` has hit an obstacle (a riser):
  its apex is raised by ``stumble_lift`` for the rest of the swing.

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

__all__ = ["ContactDetectionConfig", "ContactDetector", "swing_z"]

SCHEDULED, EARLY, SEARCH = 0, 1, 2  # a leg's mode


@dataclasses.dataclass(frozen=True)
class ContactDetectionConfig:
    """Contact detection of the locomotion stack (module docstring).

    Attributes
    ----------
    enabled : bool
        Follow detected contacts (else the schedule alone, bit for bit).
    early_phase : float
        Swing phase after which a blocked foot is an early touchdown.
    descend_speed, blocked_speed, slip_speed : float
        Descent before a stop, the speed below which a foot has stopped, and the sinking
        speed of a stance foot without ground, m/s.
    blocked_height : float
        Height above its target of a stopped foot that touched down, m.
    memory : int
        Ticks a descent is remembered.
    search_speed, search_depth : float
        Descent of a late foot's target (m/s) and how far it searches (m).
    debounce : int
        Ticks a condition must hold.
    stumble : bool
        Raise the swing of a foot that hits an obstacle.
    stumble_phase, stumble_error, stumble_lift : float
        Part of the swing watched, horizontal lag that is a hit (m), apex raise (m).
    resolve : bool
        Solve the MPC on the tick of a touchdown event.
    """

    enabled: bool = False
    early_phase: float = 0.55
    descend_speed: float = 0.25
    blocked_speed: float = 0.1
    blocked_height: float = 0.005
    memory: int = 10
    slip_speed: float = 0.3
    search_speed: float = 0.5
    search_depth: float = 0.25
    debounce: int = 2
    stumble: bool = True
    stumble_phase: float = 0.6
    stumble_error: float = 0.03
    stumble_lift: float = 0.06
    resolve: bool = True

    def validate(self) -> ContactDetectionConfig:
        """Return ``self``, or raise :class:`ConfigError` naming the key."""
        for key in ("early_phase", "stumble_phase"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ConfigError(f"contact_detection.{key}: expected a swing phase in [0, 1], "
                                  f"found {getattr(self, key)!r}", key=f"contact_detection.{key}")
        for key in ("descend_speed", "blocked_speed", "blocked_height", "slip_speed",
                    "search_speed", "search_depth", "stumble_error", "stumble_lift"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"contact_detection.{key}: expected a positive number, found "
                                  f"{value!r}", key=f"contact_detection.{key}")
        for key in ("debounce", "memory"):
            value = getattr(self, key)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"contact_detection.{key}: expected an integer >= 1, found "
                                  f"{value!r}", key=f"contact_detection.{key}")
        return self


def swing_z(phase: float, p0z: float, pfz: float, h: float) -> float:
    """Commanded height of the swing at ``phase`` (:mod:`controllers.swing`), m."""
    if phase < 0.5:
        x = min(max(2.0 * phase, 0.0), 1.0)
        return p0z + x * x * (3.0 - 2.0 * x) * h
    x = min(max(2.0 * phase - 1.0, 0.0), 1.0)
    return p0z + h + x * x * (3.0 - 2.0 * x) * (pfz - p0z - h)


class ContactDetector:
    """Per-leg modes and counters (module docstring).

    Parameters
    ----------
    config : ContactDetectionConfig
    dt : float
        Control period, s.
    lift : float
        The swing's lift fraction (:class:`controllers.swing.SwingConfig`).
    """

    def __init__(self, config: ContactDetectionConfig, dt: float, lift: float = 0.0) -> None:
        self.config = config.validate()
        self.dt = float(dt)
        self.lift = float(lift)
        self.reset()

    def reset(self) -> None:
        """Every leg as scheduled, standing."""
        self.mode = [SCHEDULED] * 4
        self.landed = [True] * 4
        self._count = [0] * 4
        self._since_descent = [10**9] * 4
        self._stumbled = [False] * 4
        self._was_stance = [True] * 4
        self.search_z = [0.0] * 4  # current target height of a searching foot
        self._search_end = [0.0] * 4
        self.search_xy = [(0.0, 0.0)] * 4
        self.events = 0

    def update(self, scheduled: list[bool], phase: list[float], feet: np.ndarray,
               vel: np.ndarray, p0: np.ndarray, pf: np.ndarray, T: float,
               h: np.ndarray) -> tuple[list[bool], bool]:
        """The contacts to follow this tick and whether a touchdown event occurred.

        ``scheduled``: the schedule's stance flags; ``phase``: swing phases; ``feet``,
        ``vel``: foot positions and velocities (4, 3), world; ``p0``, ``pf``: lift-off and
        touchdown points; ``T``: swing time (unused by the tests here, kept for the
        signature of trajectory-based detectors); ``h``: apex heights (raised in place by
        a stumble).
        """
        c = self.config
        out, event = [], False
        z, vz = feet[:, 2].tolist(), vel[:, 2].tolist()
        for i in range(4):
            mode, v = self.mode[i], vz[i]
            self._since_descent[i] = 0 if v < -c.descend_speed else self._since_descent[i] + 1
            if scheduled[i]:
                mode, e = self._stance(i, mode, z[i], v, feet, pf)
            else:
                mode, e = self._swing(i, mode, z[i], v, phase[i], feet, p0, pf, h)
            event |= e
            if mode != self.mode[i]:
                self._count[i] = 0
            self.mode[i], self._was_stance[i] = mode, scheduled[i]
            out.append(mode == EARLY or (scheduled[i] and mode != SEARCH))
        self.events += event
        return out, event

    def _touched(self, i: int, z: float, v: float, target: float) -> bool:
        """Leg ``i`` stopped after descending, above its target (module docstring)."""
        c = self.config
        return self._held(i, self._since_descent[i] <= c.memory and v > -c.blocked_speed
                          and z - target > c.blocked_height)

    def _stance(self, i: int, mode: int, z: float, v: float, feet: np.ndarray,
                pf: np.ndarray) -> tuple[int, bool]:
        c = self.config
        if mode == EARLY:
            mode = SCHEDULED  # the schedule's stance took over
        if mode == SCHEDULED:
            slip = self.landed[i] and self._held(i, v < -c.slip_speed)
            if self.landed[i] and not slip:
                return mode, False
            self.search_z[i] = min(float(pf[i, 2]), z) if not slip else z
            self._search_end[i] = self.search_z[i] - c.search_depth
            self.search_xy[i] = (float(feet[i, 0]), float(feet[i, 1]))
            self.landed[i] = False
            return SEARCH, True
        self.search_z[i] = max(self.search_z[i] - c.search_speed * self.dt, self._search_end[i])
        if self._touched(i, z, v, self.search_z[i]) or self.search_z[i] <= self._search_end[i]:
            self.landed[i] = True
            return SCHEDULED, True
        return mode, False

    def _swing(self, i: int, mode: int, z: float, v: float, phi: float, feet: np.ndarray,
               p0: np.ndarray, pf: np.ndarray, h: np.ndarray) -> tuple[int, bool]:
        c = self.config
        if self._was_stance[i]:  # lifted by the schedule: a new swing
            mode, self.landed[i], self._stumbled[i] = SCHEDULED, False, False
        if mode != SCHEDULED:
            return mode, False
        if c.stumble and not self._stumbled[i] and phi < c.stumble_phase:
            self._stumble(i, phi, feet, p0, pf, h)
        if phi >= c.early_phase and self._touched(
                i, z, v, swing_z(phi, float(p0[i, 2]), float(pf[i, 2]), float(h[i]))):
            self.landed[i] = True
            return EARLY, True
        return mode, False

    def _held(self, i: int, condition: bool) -> bool:
        """Count ticks of ``condition`` for leg ``i``; whether it has held ``debounce``."""
        self._count[i] = self._count[i] + 1 if condition else 0
        return self._count[i] >= self.config.debounce

    def _stumble(self, i: int, phi: float, feet: np.ndarray, p0: np.ndarray, pf: np.ndarray,
                 h: np.ndarray) -> None:
        """Raise leg ``i``'s apex when its foot lags the swing horizontally (a hit)."""
        dx, dy = pf[i, 0] - p0[i, 0], pf[i, 1] - p0[i, 1]
        length = math.hypot(dx, dy)
        if length < 1e-6:
            return
        x = min(max((phi - self.lift) / (1.0 - self.lift), 0.0), 1.0)
        s = x * x * (3.0 - 2.0 * x)  # the trajectory's progress along x, y
        lag = s * length - ((feet[i, 0] - p0[i, 0]) * dx + (feet[i, 1] - p0[i, 1]) * dy) / length
        if lag > self.config.stumble_error:
            h[i] += self.config.stumble_lift
            self._stumbled[i] = True
