"""Controller registry: names -> lazy factories, config classes and standard scenarios.

Adding a controller is one entry in :data:`CONTROLLERS`::

    "mpc": ControllerEntry("convex MPC locomotion (MIT)",
        "controllers.stack:LocomotionController", "controllers.stack_config:LocomotionConfig",
        command="controllers.stack_config:apply_command", initial="stand"),

Targets are ``"module:attribute"`` strings imported on first use, so importing
this module (``invopt config list``) imports neither MuJoCo nor Pinocchio.
A config class may define ``for_robot(robot)`` (robot-scaled defaults); else its
no-argument constructor gives the defaults.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Literal

from invopt.errors import UnknownNameError

__all__ = ["CONTROLLERS", "ControllerEntry", "default_config", "get_entry", "make_controller"]


def _resolve(target: str) -> Any:
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """One registered controller.

    Attributes
    ----------
    summary : str
        One line for ``invopt config list``.
    factory : str
        ``"module:Class"``; ``Class(robot, config)`` builds the controller.
    config : str
        ``"module:ConfigClass"`` (a frozen dataclass).
    command : str or None
        ``"module:function"`` with ``function(config, gait, vx, vy, yaw_rate) -> config``
        folding a CLI locomotion command into the config; ``None``: the controller takes no
        command (``--gait``, ``--vx``, ``--vy``, ``--yaw-rate`` are refused).
    duration : float
        Default duration of its standard scenario, s.
    initial : {"crouch", "stand"}
        Initial pose of its standard scenario.
    """

    summary: str
    factory: str
    config: str
    command: str | None = None
    duration: float = 10.0
    initial: Literal["crouch", "stand"] = "crouch"

    @property
    def config_class(self) -> type:
        """The config dataclass (imported on first use)."""
        return _resolve(self.config)

    def default_config(self, robot: Any) -> Any:
        """Default config for ``robot`` (a :class:`~controllers.robots.Robot`)."""
        cls = self.config_class
        return cls.for_robot(robot) if hasattr(cls, "for_robot") else cls()

    def make(self, robot: Any, config: Any = None) -> Any:
        """Build the controller (``config=None``: the robot's defaults), after
        :func:`controllers.experiments.limits.check_config` of the config."""
        from controllers.experiments.limits import check_config

        config = self.default_config(robot) if config is None else config
        return _resolve(self.factory)(robot, check_config(config))

    def apply_command(self, config: Any, **command: Any) -> Any:
        """Fold a locomotion command into ``config`` (see :attr:`command`)."""
        return _resolve(self.command)(config, **command) if self.command else config


CONTROLLERS: dict[str, ControllerEntry] = {
    "position": ControllerEntry(
        "joint PD with a timed smoothstep stand-up (MIT JointPD, gains scaled by mass)",
        "controllers.joint_pd:JointPositionController", "controllers.joint_pd:JointPDConfig"),
    "impedance": ControllerEntry(
        "leg impedance J^T(f_ff + Kp dp + Kd dv) + joint PD, stand-up of the feet",
        "controllers.leg:ImpedanceStandController", "controllers.leg:ImpedanceConfig"),
    "mpc": ControllerEntry(
        "convex MPC locomotion (MIT): gait table, Raibert footholds, smoothstep swing, SRB MPC",
        "controllers.stack:LocomotionController", "controllers.stack_config:LocomotionConfig",
        command="controllers.stack_config:apply_command", initial="stand"),
    "leg-utility": ControllerEntry(
        "gait-free stepping by kinematic leg utility, driven by the same convex MPC",
        "controllers.stack:LocomotionController",
        "controllers.stack_config:LegUtilityLocomotionConfig",
        command="controllers.stack_config:apply_command", initial="stand"),
}


def get_entry(name: str) -> ControllerEntry:
    """The entry of a controller name (:class:`UnknownNameError` if unknown)."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise UnknownNameError("controller", name, list(CONTROLLERS)) from None


def _robot(robot: Any) -> Any:
    if isinstance(robot, str):
        from controllers.robots import load_robot

        return load_robot(robot)
    return robot


def default_config(name: str, robot: Any = "go2") -> Any:
    """The frozen default config of controller ``name`` for ``robot`` (name or Robot).

    Raises
    ------
    UnknownNameError
        If the controller or robot name is unknown.
    """
    entry = get_entry(name)
    return entry.default_config(_robot(robot))


def make_controller(name: str, robot: Any = "go2", config: Any = None) -> Any:
    """Build controller ``name`` for ``robot`` with ``config`` (default: robot defaults)."""
    entry = get_entry(name)
    return entry.make(_robot(robot), config)
