"""The robots as data: leg, foot, joint and state names, and where their URDFs are.

No MuJoCo and no Pinocchio: the importers, the reports and the controllers share these.

Legs. The canonical (MIT) leg order is front-right, front-left, hind-right, hind-left,
:data:`FEET` = FR, FL, HR, HL; the Unitree URDFs name the same legs FR, FL, RR, RL
(:data:`URDF_LEGS`, R for rear = H for hind). Within a leg the joints are hip (ab/ad),
thigh (hip), calf (knee): :data:`JOINT_PARTS`, URDF joint ``<leg>_<part>_joint``, foot
frame ``<leg>_foot``.

State. The convex MPC's twelve physical states are :data:`MPC_STATE_NAMES` (roll,
pitch, yaw; CoM position; world angular velocity; CoM velocity); a thirteenth holds
gravity.

URDFs. They come from the ``example-robot-data`` distribution (installed as a cmeel wheel),
found from its file list (``importlib.metadata``), never from a hard-coded path. Every
missing piece raises :class:`~invopt.errors.RobotDataError`.
"""

from __future__ import annotations

import functools
from pathlib import Path

from invopt.errors import RobotDataError, UnknownNameError

__all__ = [
    "DATA_PACKAGE",
    "FEET",
    "JOINT_PARTS",
    "LEG_OF_URDF",
    "MPC_STATE_NAMES",
    "ROBOT_JOINTS",
    "ROBOT_URDFS",
    "URDF_LEGS",
    "example_robot_data_dir",
    "urdf_path",
]

FEET = ("FR", "FL", "HR", "HL")
URDF_LEGS = ("FR", "FL", "RR", "RL")
#: URDF leg prefix -> canonical leg name.
LEG_OF_URDF = dict(zip(URDF_LEGS, FEET, strict=True))
JOINT_PARTS = ("hip", "thigh", "calf")

MPC_STATE_NAMES = ("roll", "pitch", "yaw", "x", "y", "z", "wx", "wy", "wz", "vx", "vy", "vz")

_UNITREE = tuple(f"{leg}_{part}_joint" for leg in URDF_LEGS for part in JOINT_PARTS)
#: Robot name -> URDF joint names in canonical order. Source: example-robot-data 6.0
#: go2.urdf, go1.urdf, a1.urdf (identical joint names; a test checks them).
ROBOT_JOINTS: dict[str, tuple[str, ...]] = {"go2": _UNITREE, "go1": _UNITREE, "a1": _UNITREE}
#: Robot name -> URDF path inside example-robot-data's ``robots/`` folder.
ROBOT_URDFS: dict[str, str] = {r: f"{r}_description/urdf/{r}.urdf" for r in ("go2", "go1", "a1")}

DATA_PACKAGE = "example-robot-data"
_DATA_MARKER = "share/example-robot-data/robots/"


@functools.cache
def example_robot_data_dir() -> Path:
    """The ``robots/`` folder of the installed example-robot-data distribution.

    Raises
    ------
    RobotDataError
        If the distribution is not installed or ships no robots folder.
    """
    import importlib.metadata as md

    try:
        files = md.files(DATA_PACKAGE) or []
    except md.PackageNotFoundError as exc:
        raise RobotDataError(
            f"the Python distribution {DATA_PACKAGE!r} is not installed; "
            f"install it with `pip install {DATA_PACKAGE}`"
        ) from exc
    for f in files:
        text = str(f).replace("\\", "/")
        if text.endswith(".urdf") and _DATA_MARKER in text:
            path = Path(f.locate()).resolve()
            rel = text.split(_DATA_MARKER, 1)[1]
            return Path(str(path)[: -len(rel)])
    raise RobotDataError(
        f"{DATA_PACKAGE} is installed but lists no file under {_DATA_MARKER!r}; "
        f"reinstall it with `pip install --force-reinstall {DATA_PACKAGE}`"
    )


def urdf_path(robot: str, relative: str | None = None) -> Path:
    """The URDF of ``robot`` (a key of :data:`ROBOT_URDFS`) in example-robot-data.

    ``relative`` (a path inside the ``robots/`` folder) overrides the table, for a robot
    described elsewhere (:class:`controllers.robots.spec.RobotSpec`).

    Raises
    ------
    UnknownNameError
        If ``robot`` is not in the table and no ``relative`` path is given.
    RobotDataError
        If the file is not installed.
    """
    if relative is None:
        if robot not in ROBOT_URDFS:
            raise UnknownNameError("robot", robot, ROBOT_URDFS)
        relative = ROBOT_URDFS[robot]
    path = example_robot_data_dir() / relative
    if not path.is_file():
        raise RobotDataError(
            f"URDF of robot {robot!r} not found: expected {path}; reinstall "
            f"{DATA_PACKAGE} (`pip install --force-reinstall {DATA_PACKAGE}`)"
        )
    return path
