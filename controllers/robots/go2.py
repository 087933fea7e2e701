"""Unitree Go2 constants (default robot), with their sources.

URDF: example-robot-data ``go2_description/urdf/go2.urdf`` (15 links with mass,
16.085 kg in total, rotor masses included as fixed links).
"""

from __future__ import annotations

from controllers.robots.spec import RobotSpec
from invopt.robot_data import ROBOT_URDFS

__all__ = ["SPEC"]

URDF = ROBOT_URDFS["go2"]
# MIT Mini Cheetah stand pose (0, -0.8, 1.6) rad (cheetah_reference.md, JointPD), with the
# hip and knee signs flipped for Unitree's joint axes (thigh +y rotates the foot backwards).
# Go2's thigh and calf (0.213 m each) are as long as the Mini Cheetah's (0.209, 0.19), so the
# angles need no scaling: the foot is straight below the hip, 0.297 m down.
NOMINAL_LEG_Q = (0.0, 0.8, -1.6)
# Unitree's lie-down pose of the Go2 (unitree_mujoco stand example, "stand_down").
CROUCH_LEG_Q = (0.0, 1.36, -2.65)
# URDF <limit effort> of FL_hip_joint, FL_thigh_joint, FL_calf_joint (checked by a test).
TORQUE_LIMITS_LEG = (23.7, 23.7, 45.43)
# Rotor inertia about its spin axis, kg m^2: URDF *_rotor links (ixx of FL_hip_rotor).
ROTOR_INERTIA = 0.000111842
# Unitree GO-M8010-6 gear ratio 6.33 (Unitree motor data); the knee's extra reduction is the
# ratio of the URDF effort limits, 45.43 / 23.7.
GEAR_RATIO_LEG = (6.33, 6.33, 6.33 * 45.43 / 23.7)
ARMATURE_LEG = tuple(ROTOR_INERTIA * n**2 for n in GEAR_RATIO_LEG)
# Foot contact sphere radius: MuJoCo Menagerie unitree_go2/go2.xml foot geoms (0.022 m); the
# URDF's foot_convex.stl spans +-0.0225 m about its centre.
FOOT_RADIUS = 0.022

SPEC = RobotSpec(
    name="go2",
    urdf=URDF,
    nominal_leg_q=NOMINAL_LEG_Q,
    crouch_leg_q=CROUCH_LEG_Q,
    torque_limits_leg=TORQUE_LIMITS_LEG,
    armature_leg=ARMATURE_LEG,  # type: ignore[arg-type]
    foot_radius=FOOT_RADIUS,
)
