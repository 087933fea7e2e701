"""Unitree Go1 constants, with their sources.

URDF: example-robot-data ``go1_description/urdf/go1.urdf`` (13.1 kg). Its
``base`` link is a dummy (mass 1e-6 kg) whose inertia has every entry equal to
1e-6: a singular, not positive-definite matrix that MuJoCo rejects. It is
replaced (see :data:`BASE_INERTIA_FIX`) by the same diagonal with zero
off-diagonals, in both the MuJoCo and the Pinocchio model.
"""

from __future__ import annotations

from controllers.robots.spec import RobotSpec
from invopt.robot_data import ROBOT_URDFS

__all__ = ["SPEC"]

URDF = ROBOT_URDFS["go1"]
# MIT Mini Cheetah stand pose (0, -0.8, 1.6) rad with Unitree's signs (see go2.py); Go1's
# thigh and calf are 0.213 m long like the Go2's, so no scaling.
NOMINAL_LEG_Q = (0.0, 0.8, -1.6)
# Unitree lie-down pose (unitree_mujoco stand example), inside Go1's calf range [-2.818, -0.888].
CROUCH_LEG_Q = (0.0, 1.36, -2.65)
# URDF <limit effort> of FR_hip_joint, FR_thigh_joint, FR_calf_joint.
TORQUE_LIMITS_LEG = (23.7, 23.7, 35.55)
# Rotor inertia about its spin axis, kg m^2: URDF *_rotor links.
ROTOR_INERTIA = 0.000111842
# Go1 motor gear ratio 6.33; knee reduction 1.5 times more (= URDF effort ratio 35.55 / 23.7).
GEAR_RATIO_LEG = (6.33, 6.33, 6.33 * 35.55 / 23.7)
ARMATURE_LEG = tuple(ROTOR_INERTIA * n**2 for n in GEAR_RATIO_LEG)
# URDF FR_foot <collision><sphere radius="0.02"/>.
FOOT_RADIUS = 0.02
# Fix of the singular dummy base inertia (ixx, ixy, ixz, iyy, iyz, izz): off-diagonals zeroed.
BASE_INERTIA_FIX = ("base", (1e-6, 0.0, 0.0, 1e-6, 0.0, 1e-6))

SPEC = RobotSpec(
    name="go1",
    urdf=URDF,
    nominal_leg_q=NOMINAL_LEG_Q,
    crouch_leg_q=CROUCH_LEG_Q,
    torque_limits_leg=TORQUE_LIMITS_LEG,
    armature_leg=ARMATURE_LEG,  # type: ignore[arg-type]
    foot_radius=FOOT_RADIUS,
    inertia_fixes=(BASE_INERTIA_FIX,),
)
