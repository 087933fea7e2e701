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
from invopt.robot_data import FEET, ROBOT_JOINTS, URDF_LEGS, urdf_path
from invopt.rotations import quat_to_rot

__all__ = [
    "FEET",
    "ROBOT_JOINTS",
    "URDF_LEGS",
    "canonical_joints",
    "foot_positions",
    "match_joints",
]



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

    joints = canonical_joints(robot)
    model = pin.buildModelFromUrdf(str(urdf_path(robot)))  # fixed base: base frame = root
    data = model.createData()
    cols = [model.joints[model.getJointId(n)].idx_q for n in joints]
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

