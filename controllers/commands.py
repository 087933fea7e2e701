"""Velocity commands, constant or scheduled.

A command is :math:`(v_x, v_y, \\dot\\psi)`: forward and lateral velocity in the
heading (yaw) frame, m/s, and yaw rate, rad/s. A schedule is a list of rows
``(t_start, vx, vy, yaw_rate)``, piecewise constant, sorted by ``t_start``; before
the first row the constant command applies. The command the controller tracks
is rate limited (``max_accel``, ``max_yaw_accel``) so that steps in the
schedule become ramps, like MIT's low-pass filter of the commanded velocity.

Sensor noise is the harness's (``controllers.sim.SensorNoise`` in ``SimConfig``):
off by default, so the controller sees the simulator's ground truth.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from invopt.errors import ConfigError

__all__ = ["CommandConfig", "CommandFilter", "command_at"]


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    """Velocity command.

    Attributes
    ----------
    vx, vy : float
        Constant forward / lateral velocity, heading frame, m/s.
    yaw_rate : float
        Constant yaw rate, rad/s.
    schedule : tuple of (t_start, vx, vy, yaw_rate) rows
        Piecewise-constant schedule (s, m/s, m/s, rad/s); empty for a constant command.
    max_accel : float
        Rate limit of the tracked linear velocity command, m/s^2.
    max_yaw_accel : float
        Rate limit of the tracked yaw-rate command, rad/s^2.
    """

    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    schedule: tuple[tuple[float, float, float, float], ...] = ()
    max_accel: float = 1.0
    max_yaw_accel: float = 2.0

    def check(self) -> None:
        """Check the command is finite, the schedule sorted and the rate limits positive
        (:class:`ConfigError` naming the key)."""
        values = [("command.vx", self.vx), ("command.vy", self.vy),
                  ("command.yaw_rate", self.yaw_rate)]
        values += [(f"command.schedule[{i}]", v) for i, row in enumerate(self.schedule)
                   for v in row]
        for key, value in values:
            if not math.isfinite(value):
                raise ConfigError(f"{key}: expected a finite number, found {value!r}", key=key)
        starts = [row[0] for row in self.schedule]
        if any(b < a for a, b in itertools.pairwise(starts)):
            raise ConfigError(
                f"command.schedule: expected rows sorted by t_start, found starts {starts}; "
                "sort the rows", key="command.schedule")
        if not (self.max_accel > 0 and self.max_yaw_accel > 0):
            raise ConfigError(
                f"command.max_accel / max_yaw_accel: expected positive numbers, found "
                f"{self.max_accel}, {self.max_yaw_accel}", key="command.max_accel")


def command_at(config: CommandConfig, t: float) -> np.ndarray:
    """The (unfiltered) command ``(vx, vy, yaw_rate)`` at time ``t`` (s since the start)."""
    cmd = np.array([config.vx, config.vy, config.yaw_rate])
    for t_start, vx, vy, w in config.schedule:
        if t >= t_start:
            cmd = np.array([vx, vy, w])
        else:
            break
    return cmd


class CommandFilter:
    """Rate limiter: each tick the command moves at most ``max_accel * dt`` towards the target."""

    def __init__(self, config: CommandConfig, dt: float) -> None:
        config.check()
        self.config = config
        self.step_max = np.array([config.max_accel, config.max_accel, config.max_yaw_accel]) * dt
        self._step_max = self.step_max.tolist()
        self._constant = (config.vx, config.vy, config.yaw_rate)
        self.reset()

    def reset(self) -> None:
        """Back to a zero command."""
        self._value = [0.0, 0.0, 0.0]

    @property
    def value(self) -> np.ndarray:
        """The current filtered command ``(vx, vy, yaw_rate)``."""
        return np.array(self._value)

    def __call__(self, t: float) -> np.ndarray:
        """Filtered command at time ``t`` (call once per tick)."""
        return np.array(self.advance(t))

    def advance(self, t: float) -> list[float]:
        """:meth:`__call__` as three Python floats (a new list)."""
        target = command_at(self.config, t).tolist() if self.config.schedule else self._constant
        (a, b, c), (x, y, z), (m0, m1, m2) = target, self._value, self._step_max
        # three scalars: Python floats, the same IEEE arithmetic as arrays
        v = [x + min(max(a - x, -m0), m0), y + min(max(b - y, -m1), m1),
             z + min(max(c - z, -m2), m2)]
        self._value = v
        return v.copy()
