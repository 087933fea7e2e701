"""Robots of the project: Unitree Go2 (default), Go1 and A1 from example-robot-data.

>>> from controllers.robots import load_robot
>>> robot = load_robot("go2")          # doctest: +SKIP
>>> robot.joint_names[:3]              # doctest: +SKIP
('FR_hip_joint', 'FR_thigh_joint', 'FR_calf_joint')

Importing this package imports neither MuJoCo nor Pinocchio; they load when a
model is first used.
"""

from __future__ import annotations

import functools
import importlib

from controllers.robots.robot import FEET, Robot
from controllers.robots.spec import RobotSpec
from invopt.errors import UnknownNameError

__all__ = ["FEET", "ROBOTS", "Robot", "RobotSpec", "load_robot", "robot_spec"]

ROBOTS: tuple[str, ...] = ("go2", "go1", "a1")


def robot_spec(name: str) -> RobotSpec:
    """The :class:`RobotSpec` of a robot name (``UnknownNameError`` if unknown)."""
    if name not in ROBOTS:
        raise UnknownNameError("robot", name, ROBOTS)
    return importlib.import_module(f"controllers.robots.{name}").SPEC


@functools.cache
def load_robot(name: str = "go2") -> Robot:
    """The :class:`Robot` of a name, cached per name.

    Raises
    ------
    UnknownNameError
        If ``name`` is not one of :data:`ROBOTS`.
    """
    return Robot(robot_spec(name))
