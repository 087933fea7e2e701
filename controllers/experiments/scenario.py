"""Standard scenarios: what ``invopt simulate`` runs.

position / impedance: start crouched (feet on the floor), stand up, hold; 10 s.
Controllers registered with a ``command`` hook (locomotion) receive
``gait, vx, vy, yaw_rate``; the others refuse them.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from controllers.experiments.registry import get_entry
from controllers.sim import SimConfig, SimResult, Simulator
from invopt.config import load_toml
from invopt.errors import ConfigError

__all__ = ["scenario_config", "simulate_command"]


def scenario_config(controller: str, duration: float | None = None, seed: int = 0) -> SimConfig:
    """The :class:`SimConfig` of a controller's standard scenario."""
    entry = get_entry(controller)
    return SimConfig(
        duration=entry.duration if duration is None else float(duration),
        seed=int(seed),
        initial=entry.initial,
    )


def simulate_command(
    controller: str = "position",
    robot: str = "go2",
    duration: float | None = None,
    seed: int = 0,
    config_path: str | Path | None = None,
    gait: str | None = None,
    vx: float | None = None,
    vy: float | None = None,
    yaw_rate: float | None = None,
    terrain: str | None = None,
    on_controller: Callable[[Any, Any], None] | None = None,
) -> SimResult:
    """Run a controller's standard scenario (the ``invopt simulate`` command).

    Parameters
    ----------
    controller, robot : str
        Registry names.
    duration : float, optional
        Seconds (default: the scenario's).
    seed : int
        Seed of all randomness.
    config_path : path, optional
        TOML overrides of the controller's default config (keys of ``invopt config show``).
    gait, vx, vy, yaw_rate : optional
        Locomotion command, for controllers that take one.
    terrain : str, optional
        A terrain spec (:mod:`controllers.sim.terrain_spec`: a name of
        :data:`controllers.sim.terrain.TERRAINS` with its default config, a preset such as
        ``stairs12`` drawn with ``seed``, or ``NAME:key=value, ...``); the robot is placed on
        it at the origin. ``None``: the flat floor alone.
    on_controller : callable, optional
        Called as ``on_controller(robot, config)`` once the controller is built (its
        kernels compiled or loaded) and before the simulation starts: ``invopt score``
        forks its evaluation trials there.

    Raises
    ------
    UnknownNameError
        On an unknown controller, robot or terrain.
    ConfigError
        On a bad config file, key or value, a bad terrain spec, or a command given to a
        controller without one.
    """
    from controllers.robots import load_robot

    entry = get_entry(controller)
    if entry.config_class.__name__ == "LocomotionConfig":  # a first run: compile beside
        from controllers.convex_mpc import prefetch_kernels  # the set-up (imports, robot)

        if prefetch_kernels():  # the log's frame library now, while the MPC kernel compiles
            import pandas  # noqa: F401  (imported by the log anyway: the same work, earlier)
    bot = load_robot(robot)
    command = {"gait": gait, "vx": vx, "vy": vy, "yaw_rate": yaw_rate}
    given = [k for k, v in command.items() if v is not None]
    config: Any = entry.default_config(bot)
    if config_path is not None:
        config = load_toml(config_path, entry.config_class, base=config)
    if entry.command is None:
        if given:
            flags = ", ".join("--" + k.replace("_", "-") for k in given)
            raise ConfigError(
                f"controller {controller!r} takes no locomotion command, found {flags}; "
                "drop them, or use a locomotion controller (see `invopt config list`)",
                key=given[0],
            )
    else:
        config = entry.apply_command(config, **command)
    sim = scenario_config(controller, duration, seed)
    world = None
    if terrain is not None:
        from controllers.sim.terrain_spec import parse_terrain

        world = parse_terrain(terrain, seed=seed)
    made = entry.make(bot, config)
    if on_controller is not None:
        on_controller(bot, config)
    return Simulator(bot, sim, world).run(made)
