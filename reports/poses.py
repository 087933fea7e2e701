r"""World poses of a robot's collision meshes along a log (Pinocchio forward kinematics).

Used by :mod:`reports.rerun` to animate the robot. It needs nothing from
``controllers``: the URDF comes from ``example-robot-data`` (or the caller), and
Pinocchio is imported only when poses are computed. With a free-flyer root the
configuration of a log row is ``q = (base_pos, base_quat as (x, y, z, w), joint
angles)`` and each geometry's world pose is

.. math::

    {}^{o}M_{g} = {}^{o}M_{i}(q)\, {}^{i}M_{g} ,

``i`` the geometry's parent joint and ``iMg`` its fixed placement in the URDF.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from invopt.errors import PoseError, UnknownNameError
from invopt.log import Log
from invopt.robot_data import ROBOT_URDFS, urdf_path

__all__ = ["ROBOT_URDFS", "PoseError", "Poses", "link_poses", "robot_urdf"]



def robot_urdf(robot: str) -> Path:
    """URDF of a known robot (see :data:`ROBOT_URDFS`) in example-robot-data."""
    if robot not in ROBOT_URDFS:
        raise UnknownNameError("robot (for the recording; pass urdf=PATH)", robot, ROBOT_URDFS)
    return urdf_path(robot)


@dataclasses.dataclass(frozen=True)
class Poses:
    names: list[str]
    meshes: list[Path]
    scales: list[np.ndarray]
    translations: np.ndarray  # (G, F, 3)
    quaternions: np.ndarray  # (G, F, 4), xyzw


def link_poses(log: Log, rows: np.ndarray, urdf: Path) -> Poses:
    """World poses of every collision geometry at ``rows`` of the log (Pinocchio FK).

    The configuration is ``q = (base_pos, base_quat as xyzw, joint angles)`` with
    a free-flyer root; each geometry's pose is ``oMg = oMi(parent) * iMg``.
    """
    import pinocchio as pin

    share = urdf.parents[4] if urdf.parents[2].name == "robots" else urdf.parent
    model, cmodel, _ = pin.buildModelsFromUrdf(
        str(urdf), package_dirs=[str(share)], root_joint=pin.JointModelFreeFlyer()
    )
    idx = []
    missing = []
    for name in log.meta.joint_names:
        if not model.existJointName(name):
            missing.append(name)
            continue
        idx.append(model.joints[model.getJointId(name)].idx_q)
    if missing:
        raise PoseError(
            f"log joints {missing[:4]} are not joints of {urdf.name} (which has "
            f"{list(model.names)[2:6]}...); pass the robot's own URDF with urdf=PATH"
        )
    data, gdata = model.createData(), pin.GeometryData(cmodel)
    pos, quat, qj = log.field("base_pos"), log.field("base_quat"), log.field("q")
    geoms = list(cmodel.geometryObjects)
    trans = np.empty((len(geoms), len(rows), 3))
    quats = np.empty((len(geoms), len(rows), 4))
    q = pin.neutral(model)
    for k, r in enumerate(rows):
        q[:3] = pos[r]
        w, x, y, z = quat[r] / np.linalg.norm(quat[r])
        q[3:7] = (x, y, z, w)
        q[idx] = qj[r]
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, cmodel, gdata)
        for g, placement in enumerate(gdata.oMg):
            trans[g, k] = placement.translation
            quats[g, k] = pin.Quaternion(placement.rotation).coeffs()  # x, y, z, w
    return Poses(
        names=[g.name for g in geoms],
        meshes=[Path(g.meshPath) for g in geoms],
        scales=[np.asarray(g.meshScale, dtype=float) for g in geoms],
        translations=trans,
        quaternions=quats,
    )
