"""A controller config checked as a whole before the controller is built.

:func:`check_config` runs, on a (nested) frozen config dataclass, every check the
controller's constructor would run (each sub-config's ``validate()`` or ``check()``
method, the gait name), without building anything, and bounds the keys whose size
drives an allocation (a horizon of 1e9 steps would ask for gigabytes before any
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

import dataclasses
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
    _walk(config, prefix)
    return config


def _check_limits(config: Any, prefix: str) -> None:
    hz = getattr(config, "control_hz", None)
    if hz is not None and not (isinstance(hz, int | float) and math.isfinite(hz)
                               and 0 < hz <= MAX_CONTROL_HZ):
        raise ConfigError(f"config key '{prefix}control_hz': expected a rate in (0, "
                          f"{MAX_CONTROL_HZ:g}] Hz (the physics runs at 1 kHz), found {hz!r}",
                          key=f"{prefix}control_hz")
    for key, (low, high, what) in _BOUNDS.items():
        value = getattr(config, key, None)
        if value is not None and not low <= value <= high:
            raise ConfigError(f"config key '{prefix}{key}': expected {low} to {high} {what}, "
                              f"found {value!r}", key=prefix + key)


def _walk(config: Any, prefix: str) -> None:
    """Call every nested config's own ``validate()``/``check()`` (and build its gait)."""
    from controllers.gait import GaitConfig, make_gait

    if isinstance(config, GaitConfig):
        make_gait(config)
    for method in ("validate", "check"):
        fn = getattr(type(config), method, None)
        if callable(fn) and _takes_no_arguments(fn):
            fn(config)
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            _walk(value, f"{prefix}{f.name}.")


def _takes_no_arguments(fn: Any) -> bool:
    import inspect

    params = list(inspect.signature(fn).parameters.values())[1:]
    return all(p.default is not p.empty or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
               for p in params)
