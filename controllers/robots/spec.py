"""Robot constants as data: :class:`RobotSpec` and the URDF locator.

Each robot module (``go2.py``, ``go1.py``, ``a1.py``) defines UPPER_CASE
constants with a comment naming their source and one :class:`RobotSpec`.
Nothing here imports MuJoCo or Pinocchio.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

from invopt.errors import InvoptError

__all__ = ["DATA_PACKAGE", "RobotSpec", "example_robot_data_dir"]

DATA_PACKAGE = "example-robot-data"
"""Distribution that ships the URDFs (installed as a cmeel wheel)."""

_DATA_MARKER = "share/example-robot-data/robots/"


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
    leg_prefixes: tuple[str, str, str, str] = ("FR", "FL", "RR", "RL")
    joint_suffixes: tuple[str, str, str] = ("_hip_joint", "_thigh_joint", "_calf_joint")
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


@functools.cache
def example_robot_data_dir() -> Path:
    """The ``robots/`` folder of the installed example-robot-data distribution.

    Found from the distribution's file list (``importlib.metadata``), so it works
    in any virtual environment and never relies on a hard-coded path.

    Raises
    ------
    InvoptError
        If the distribution is not installed or ships no robots folder.
    """
    import importlib.metadata as md

    try:
        files = md.files(DATA_PACKAGE) or []
    except md.PackageNotFoundError as exc:
        raise InvoptError(
            f"the Python distribution {DATA_PACKAGE!r} is not installed; "
            f"install it with `pip install {DATA_PACKAGE}`"
        ) from exc
    for f in files:
        text = str(f).replace("\\", "/")
        if text.endswith(".urdf") and _DATA_MARKER in text:
            path = Path(f.locate()).resolve()
            rel = text.split(_DATA_MARKER, 1)[1]
            return Path(str(path)[: -len(rel)])
    raise InvoptError(
        f"{DATA_PACKAGE} is installed but lists no file under {_DATA_MARKER!r}; "
        f"reinstall it with `pip install --force-reinstall {DATA_PACKAGE}`"
    )
