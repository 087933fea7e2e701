"""Unitree A1 constants, with their sources.

URDF: example-robot-data ``a1_description/urdf/a1.urdf`` (13.741 kg). Its
``base`` link has no inertial (mass 0); the ``trunk`` link fixed to it carries the body.
"""

from __future__ import annotations

from controllers.robots.spec import RobotSpec
from invopt.robot_data import ROBOT_URDFS

__all__ = ["SPEC"]

URDF = ROBOT_URDFS["a1"]
# MIT Mini Cheetah stand pose with Unitree's signs (see go2.py); A1 thigh and calf 0.2 m.
NOMINAL_LEG_Q = (0.0, 0.8, -1.6)
# Unitree lie-down pose, inside the A1's calf range [-2.697, -0.916].
CROUCH_LEG_Q = (0.0, 1.36, -2.65)
# URDF <limit effort="33.5"> of every A1 joint.
TORQUE_LIMITS_LEG = (33.5, 33.5, 33.5)
# The A1 URDF has no rotor links: assume the Go1 rotor (0.000111842 kg m^2, same motor family)
# behind the A1's 9.1:1 planetary gear (Unitree A1 motor data).
ARMATURE_LEG = tuple(0.000111842 * 9.1**2 for _ in range(3))
# URDF FR_foot <collision><sphere radius="0.02"/>.
FOOT_RADIUS = 0.02

SPEC = RobotSpec(
    name="a1",
    urdf=URDF,
    nominal_leg_q=NOMINAL_LEG_Q,
    crouch_leg_q=CROUCH_LEG_Q,
    torque_limits_leg=TORQUE_LIMITS_LEG,
    armature_leg=ARMATURE_LEG,  # type: ignore[arg-type]
    foot_radius=FOOT_RADIUS,
)
