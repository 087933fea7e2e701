"""A controller config checked as a whole before the controller is built.

:func:`check_config` runs, on a (nested) frozen config dataclass, every check the
controller's constructor would run (each section's ``check()`` method through
:func:`invopt.config.check`, the gait name), without building anything, and bounds the
keys whose size drives an allocation (a horizon of 1e9 steps would ask for gigabytes before any
check of the QP). It is what :meth:`controllers.experiments.registry.ControllerEntry.make` runs
first, and what ``invopt sweep`` runs on every point before the first run.

Limits (each refused with a :class:`~invopt.errors.ConfigError` naming the key):

=========================  ==================================================
``control_hz``             a finite rate in (0, :data:`MAX_CONTROL_HZ`] Hz
``horizon``                MPC steps in [1, :data:`MAX_HORIZON`]
``iterations_between_mpc`` control ticks per MPC step in [1, 1000]
=========================  ==================================================
"""

from __future__ import annotations

import math
from typing import Any

from invopt.errors import ConfigError

__all__ = ["MAX_CONTROL_HZ", "MAX_HORIZON", "check_config"]

#: Highest control rate, Hz (the physics runs at 1 kHz; a controller cannot be faster).
MAX_CONTROL_HZ = 1000.0
#: Longest MPC horizon, steps (MIT: 10; 200 steps of 26 ms look 5 s ahead).
MAX_HORIZON = 200
_BOUNDS = {
    "horizon": (1, MAX_HORIZON, "MPC steps"),
    "iterations_between_mpc": (1, 1000, "control ticks per MPC step"),
}


def check_config(config: Any, prefix: str = "") -> Any:
    """Validate ``config`` (module docstring); return it unchanged.

    Raises
    ------
    ConfigError
        Naming the key, on a value out of its limits or refused by a sub-config's check.
    UnknownNameError
        On an unknown gait name.
    """
    _check_limits(config, prefix)
    _walk(config)
    return config


def _check_limits(config: Any, prefix: str) -> None:
    from invopt.config import value_at

    def value(key: str) -> Any:
        try:
            return value_at(config, key)  # through the MPC section of a LocomotionConfig
        except ConfigError:
            return None

    hz = value("control_hz")
    if hz is not None and not (isinstance(hz, int | float) and math.isfinite(hz)
                               and 0 < hz <= MAX_CONTROL_HZ):
        raise ConfigError(f"config key '{prefix}control_hz': expected a rate in (0, "
                          f"{MAX_CONTROL_HZ:g}] Hz (the physics runs at 1 kHz), found {hz!r}",
                          key=f"{prefix}control_hz")
    for key, (low, high, what) in _BOUNDS.items():
        v = value(key)
        if v is not None and not low <= v <= high:
            raise ConfigError(f"config key '{prefix}{key}': expected {low} to {high} {what}, "
                              f"found {v!r}", key=prefix + key)


def _walk(config: Any) -> None:
    """Every section's own ``check()`` (:func:`invopt.config.check`), and the gait built."""
    from controllers.gait import make_gait
    from invopt.config import check

    check(config)
    gait = getattr(config, "gait", None)
    if gait is not None:  # the gait table checks its name when it is built
        make_gait(gait)
