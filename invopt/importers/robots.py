"""Canonical joint and foot names of the supported robots, joint matching, foot kinematics.

The importers must not import :mod:`controllers` (which loads MuJoCo), so the
joint tables live here as data. Their source is the URDFs shipped by the
``example-robot-data`` distribution (``robots/<robot>_description/urdf/<robot>.urdf``);
a test checks this table against those URDFs. The canonical order is the MIT
leg order FR, FL, HR, HL (URDF prefixes FR, FL, RR, RL), and within a leg
hip (ab/ad), thigh (hip), calf (knee).

Foot positions, when a source has none, come from forward kinematics of the
URDF with Pinocchio (imported lazily):

.. math::

    p_{f}(t) = p_b(t) + R(q_b(t))\\, {}^{b}p_{f}(q(t))

with :math:`R` the base rotation and :math:`{}^{b}p_f` the foot frame origin
(``<leg>_foot``) in the base frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from invopt.errors import ImportFormatError
from invopt.models import quat_to_rot

__all__ = [
    "FEET",
    "ROBOT_JOINTS",
    "URDF_LEGS",
    "canonical_joints",
    "foot_positions",
    "match_joints",
    "quat_from_rpy",
    "rpy_from_quat",
    "urdf_path",
]

# Log foot order (MIT) and the URDF leg prefixes in the same order (H = rear = R).
FEET = ("FR", "FL", "HR", "HL")
URDF_LEGS = ("FR", "FL", "RR", "RL")
_PARTS = ("hip", "thigh", "calf")
_UNITREE = tuple(f"{leg}_{part}_joint" for leg in URDF_LEGS for part in _PARTS)
# Source: example-robot-data 6.0 go2.urdf, go1.urdf, a1.urdf (identical joint names).
ROBOT_JOINTS: dict[str, tuple[str, ...]] = {"go2": _UNITREE, "go1": _UNITREE, "a1": _UNITREE}


def canonical_joints(robot: str) -> tuple[str, ...]:
    """Joint names of ``robot`` in the canonical order (FR, FL, RR, RL; hip, thigh, calf).

    Raises
    ------
    ImportFormatError
        If the robot is not one of :data:`ROBOT_JOINTS`.
    """
    try:
        return ROBOT_JOINTS[robot]
    except KeyError:
        raise ImportFormatError(
            f"unknown robot {robot!r}; known robots: {', '.join(ROBOT_JOINTS)}; pass one of "
            "them with --robot, or omit --robot to keep the source's joint names"
        ) from None


def match_joints(
    source: Sequence[str], target: Sequence[str], file: str | Path, rename: dict | None = None
) -> np.ndarray:
    """Indices ``idx`` such that ``source[idx[k]]`` is ``target[k]`` (matching by name).

    Parameters
    ----------
    source : sequence of str
        Joint names in the file's order.
    target : sequence of str
        The robot's canonical joint names.
    file : path
        File being imported (for the error message).
    rename : dict, optional
        Source name -> target name, applied first (from the mapping file).

    Raises
    ------
    ImportFormatError
        Listing the target names with no source joint and the source names left over.
    """
    rename = rename or {}
    names = [rename.get(n, n) for n in source]
    where = {n: i for i, n in enumerate(names)}
    missing = [n for n in target if n not in where]
    if missing or len(where) != len(names):
        extra = [n for n in names if n not in set(target)]
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ImportFormatError(
            f"{file}: joint names do not match the robot: missing {missing or 'none'}, "
            f"unmatched source names {extra or 'none'}"
            + (f", duplicated {dup}" if dup else "")
            + f"; expected {list(target)}. Add a [joints.rename] table to the mapping file "
            "(source name = robot name) or pick the right --robot"
        )
    return np.array([where[n] for n in target], dtype=np.intp)


def urdf_path(robot: str) -> Path:
    """Path of the robot's URDF inside the installed ``example-robot-data`` distribution."""
    import importlib.metadata as md

    canonical_joints(robot)
    dist = md.distribution("example-robot-data")
    rel = f"cmeel.prefix/share/example-robot-data/robots/{robot}_description/urdf/{robot}.urdf"
    for f in dist.files or ():
        if str(f) == rel:
            return Path(str(dist.locate_file(f)))
    raise ImportFormatError(
        f"the URDF of {robot!r} ({rel}) is not in the installed example-robot-data; "
        "reinstall example-robot-data or provide foot positions in the source"
    )


def foot_positions(
    robot: str, base_pos: np.ndarray, base_quat_wxyz: np.ndarray, q: np.ndarray
) -> np.ndarray:
    """World foot positions by forward kinematics, shape ``(N, 4, 3)`` in foot order FR, FL, HR, HL.

    Parameters
    ----------
    robot : str
        Robot name (a key of :data:`ROBOT_JOINTS`).
    base_pos : (N, 3) array
        Base position, world frame, m.
    base_quat_wxyz : (N, 4) array
        Base orientation, unit quaternion, scalar first.
    q : (N, 12) array
        Joint angles in the canonical order, rad.
    """
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf_path(robot)))  # fixed base: base frame = root
    data = model.createData()
    cols = [model.joints[model.getJointId(n)].idx_q for n in canonical_joints(robot)]
    frames = [model.getFrameId(f"{leg}_foot") for leg in URDF_LEGS]
    n = len(q)
    local = np.empty((n, 4, 3))
    qpin = np.zeros(model.nq)
    for k in range(n):
        qpin[cols] = q[k]
        pin.framesForwardKinematics(model, data, qpin)
        for i, fid in enumerate(frames):
            local[k, i] = data.oMf[fid].translation
    return base_pos[:, None, :] + np.einsum("nij,nfj->nfi", quat_to_rot(base_quat_wxyz), local)


def rpy_from_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw ``(N, 3)`` (Z-Y-X Euler angles) of unit quaternions ``(N, 4)``
    (w, x, y, z)."""
    w, x, y, z = (quat_wxyz[:, i] for i in range(4))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def quat_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(N, 4)`` (w, x, y, z) of Z-Y-X Euler angles ``(N, 3)``: the
    inverse of :func:`rpy_from_quat` (for pitch within +-pi/2)."""
    cr, cp, cy = (np.cos(0.5 * rpy[:, i]) for i in range(3))
    sr, sp, sy = (np.sin(0.5 * rpy[:, i]) for i in range(3))
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=1)
