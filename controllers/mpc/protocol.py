"""An identification protocol for the MPC class: a steady trot, then command steps.

On a steady straight trot the MPC's lateral position and roll weights act on states
that barely move (the first-step output error's weakest directions: y with vy, then
wx and roll). Lateral-velocity steps :math:`\\pm v_y` and yaw-rate steps
:math:`\\pm \\dot\\psi` excite them; :func:`identification_schedule` appends them to a
steady segment as a command schedule (:class:`controllers.commands.CommandConfig`),
so one run carries both. The stack's rate limiter turns each step into a ramp.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["identification_schedule", "with_protocol"]


def identification_schedule(vx: float = 1.0, steady: float = 10.0, hold: float = 0.75,
                            vy: float = 0.3, yaw_rate: float = 0.6
                            ) -> tuple[tuple[float, float, float, float], ...]:
    """Rows ``(t_start, vx, vy, yaw_rate)``: ``steady`` s at ``vx``, then steps of ``hold`` s
    each: :math:`+v_y, -v_y, +\\dot\\psi, -\\dot\\psi`, both together, and back to ``vx``.

    The protocol lasts ``7 * hold`` s after the steady segment.
    """
    steps = ((0.0, 0.0), (vy, 0.0), (-vy, 0.0), (0.0, yaw_rate), (0.0, -yaw_rate),
             (vy, yaw_rate), (-vy, -yaw_rate), (0.0, 0.0))
    return tuple((0.0 if i == 0 else steady + (i - 1) * hold, vx, a, b)
                 for i, (a, b) in enumerate(steps))


def with_protocol(config: Any, vx: float = 1.0, steady: float = 10.0, hold: float = 0.75,
                  vy: float = 0.3, yaw_rate: float = 0.6) -> tuple[Any, float]:
    """``config`` (a :class:`controllers.stack.LocomotionConfig`) with the protocol as its
    command, and the run's duration, s."""
    rows = identification_schedule(vx, steady, hold, vy, yaw_rate)
    command = dataclasses.replace(config.command, vx=vx, vy=0.0, yaw_rate=0.0, schedule=rows)
    return dataclasses.replace(config, command=command), steady + 7 * hold
