"""Robot constants as data: :class:`RobotSpec` (the URDF locator, the leg and joint names
are in :mod:`invopt.robot_data`).

Each robot module (``go2.py``, ``go1.py``, ``a1.py``) defines UPPER_CASE
constants with a comment naming their source and one :class:`RobotSpec`.
Nothing here imports MuJoCo or Pinocchio.
"""

from __future__ import annotations

import dataclasses

from invopt.robot_data import JOINT_PARTS, URDF_LEGS

__all__ = ["RobotSpec"]


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """Constants of one quadruped (SI units, canonical leg order FR, FL, HR, HL).

    Attributes
    ----------
    name : str
        Registry name (``go2``...).
    urdf : str
        URDF path relative to example-robot-data's ``robots/`` folder.
    leg_prefixes : tuple of 4 str
        URDF name prefix of each canonical leg (Unitree: FR, FL, RR, RL).
    joint_suffixes : tuple of 3 str
        URDF joint name suffix per leg joint (hip ab/ad, thigh, calf).
    foot_suffix : str
        URDF foot frame suffix (``FR`` + ``_foot``); the frame is the foot sphere's centre.
    nominal_leg_q : tuple of 3 float
        Stand pose of one leg (ab/ad, hip, knee), rad; the same for all legs.
    crouch_leg_q : tuple of 3 float
        Lying-down pose of one leg, rad.
    torque_limits_leg : tuple of 3 float
        Motor torque limits (ab/ad, hip, knee), N m.
    armature_leg : tuple of 3 float
        Reflected rotor inertia per leg joint, kg m^2 (added to both MuJoCo and Pinocchio).
    foot_radius : float
        Radius of the contact sphere at each foot frame, m.
    inertia_fixes : tuple of (link, (ixx, ixy, ixz, iyy, iyz, izz))
        URDF link inertias replaced before building either model (invalid source data).
    floor_friction : float
        Sliding friction coefficient of the floor and feet.
    """

    name: str
    urdf: str
    nominal_leg_q: tuple[float, float, float]
    crouch_leg_q: tuple[float, float, float]
    torque_limits_leg: tuple[float, float, float]
    armature_leg: tuple[float, float, float]
    foot_radius: float
    leg_prefixes: tuple[str, ...] = URDF_LEGS
    joint_suffixes: tuple[str, ...] = tuple(f"_{part}_joint" for part in JOINT_PARTS)
    foot_suffix: str = "_foot"
    base_link: str = "base"
    inertia_fixes: tuple[tuple[str, tuple[float, ...]], ...] = ()
    floor_friction: float = 0.9

    @property
    def joint_names(self) -> tuple[str, ...]:
        """URDF joint names in canonical order (legs FR, FL, HR, HL; ab/ad, hip, knee)."""
        return tuple(p + s for p in self.leg_prefixes for s in self.joint_suffixes)

    @property
    def foot_frames(self) -> tuple[str, ...]:
        """URDF foot frame names in canonical leg order."""
        return tuple(p + self.foot_suffix for p in self.leg_prefixes)
