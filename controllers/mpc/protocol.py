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

__all__ = ["describe_protocol", "identification_schedule", "protocol_pushes", "with_protocol"]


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


def protocol_pushes(start: float = 1.1, spacing: float = 0.75, force: float = 40.0,
                    duration: float = 0.1) -> tuple[Any, ...]:
    """Six pushes on the base, one along each of :math:`\\pm x, \\pm y, \\pm z` (world),
    ``spacing`` s apart from ``start``: they excite the position and velocity states the
    command steps leave still (x, z and their rates)."""
    from controllers.sim.config import Push

    dirs = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))
    return tuple(Push(t=start + i * spacing, duration=duration,
                      force_w=tuple(float(force * c) for c in d)) for i, d in enumerate(dirs))


def describe_protocol(vx: float, steady: float, hold: float, vy: float, yaw_rate: float,
                      pushes: tuple[Any, ...]) -> str:
    """The protocol in words."""
    push = (f"; {len(pushes)} pushes of {abs(max(pushes[0].force_w, key=abs)):g} N for "
            f"{pushes[0].duration:g} s along +-x, +-y, +-z every "
            f"{pushes[1].t - pushes[0].t:g} s from t = {pushes[0].t:g} s") if pushes else ""
    return (f"identification run: {steady:g} s at vx {vx:g} m/s, then command steps of "
            f"{hold:g} s each: vy +{vy:g}, -{vy:g} m/s, yaw rate +{yaw_rate:g}, -{yaw_rate:g} "
            f"rad/s, both together twice, back to vx{push}")
