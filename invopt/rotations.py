"""Rotations, quaternions and the heading frame: one home for the whole toolkit (no MuJoCo).

Conventions, everywhere in invopt, the controllers and the reports:

* quaternions are unit and scalar first, :math:`q = (w, x, y, z)`, and map base to world:
  :math:`p_w = R(q)\\, p_b`;
* roll-pitch-yaw are Z-Y-X Euler angles, :math:`R = R_z(\\psi) R_y(\\theta) R_x(\\phi)`;
* the world :math:`z` axis points up, and gravity is the vector
  :math:`(0, 0, -g)` with :math:`g` = :data:`GRAVITY` > 0 (the MPC's thirteenth, "gravity"
  state holds :math:`-g`);
* the heading frame is the world frame turned by the base's yaw :math:`\\psi`.

Every function takes one value or a batch along the leading axes, except where its
docstring says otherwise. :func:`quat_to_rot` of a single quaternion reuses its last
result (the harness and the controller convert the same tick's quaternion several times).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "GRAVITY",
    "heading_velocity",
    "quat_between",
    "quat_from_rot",
    "quat_from_rpy",
    "quat_mul",
    "quat_to_rot",
    "rot_from_rpy",
    "rot_z",
    "rpy_from_quat",
    "rpy_from_rot",
    "skew",
    "yaw_of",
]

#: Standard gravity, m/s^2: the magnitude; the world z axis points up.
GRAVITY = 9.81


def skew(v: Any) -> np.ndarray:
    """:math:`[v]_\\times` (the matrix of :math:`u \\mapsto v \\times u`) for ``v`` (..., 3)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros((*v.shape, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def rot_z(angle: float) -> np.ndarray:
    """Rotation about :math:`z` by ``angle`` (rad), shape (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_LAST_ROT: tuple[bytes, np.ndarray] = (b"", np.eye(3))


def _quat_to_rot_one(quat: np.ndarray) -> np.ndarray:
    global _LAST_ROT
    key = quat.tobytes()
    last_key, last = _LAST_ROT
    if key == last_key:
        return last.copy()
    w, x, y, z = quat.tolist()  # Python floats: the same IEEE arithmetic as NumPy's
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    R = np.array(  # one flat list: a third of the cost of nested rows
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ]
    ).reshape(3, 3)
    _LAST_ROT = (key, R)
    return R.copy()


def quat_to_rot(quat_wxyz: Any) -> np.ndarray:
    """Rotation matrices (..., 3, 3), base to world, of unit quaternions (..., 4).

    .. math::

        R(q) = \\begin{pmatrix}
        1 - 2(y^2 + z^2) & 2(xy - wz) & 2(xz + wy) \\\\
        2(xy + wz) & 1 - 2(x^2 + z^2) & 2(yz - wx) \\\\
        2(xz - wy) & 2(yz + wx) & 1 - 2(x^2 + y^2)
        \\end{pmatrix}
    """
    quat = np.asarray(quat_wxyz, dtype=float)
    if quat.shape == (4,):
        return _quat_to_rot_one(quat)
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def rpy_from_quat(quat_wxyz: Any) -> np.ndarray:
    """Roll, pitch, yaw (rad), shape (3,) or (N, 3), of unit quaternions (4,) or (N, 4).

    .. math::

        \\phi = \\operatorname{atan2}(2(wx + yz),\\, 1 - 2(x^2 + y^2)) ,\\quad
        \\theta = \\arcsin(2(wy - zx)) ,\\quad
        \\psi = \\operatorname{atan2}(2(wz + xy),\\, 1 - 2(y^2 + z^2))
    """
    quat = np.asarray(quat_wxyz, float)
    if quat.ndim == 1:  # one quaternion: Python floats (the control tick's path)
        w, x, y, z = quat.tolist()
        roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return np.array([roll, pitch, yaw])
    w, x, y, z = (quat[:, i] for i in range(4))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def yaw_of(quat_wxyz: Any) -> np.ndarray:
    """Yaw :math:`\\psi` (rad) of unit quaternions (..., 4) -> (...)."""
    w, x, y, z = np.moveaxis(np.asarray(quat_wxyz, float), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_from_rpy(rpy: Any) -> np.ndarray:
    """Unit quaternions (N, 4) of roll-pitch-yaw (N, 3): the inverse of
    :func:`rpy_from_quat` for pitch within :math:`\\pm\\pi/2`."""
    rpy = np.asarray(rpy, float)
    cr, cp, cy = (np.cos(0.5 * rpy[:, i]) for i in range(3))
    sr, sp, sy = (np.sin(0.5 * rpy[:, i]) for i in range(3))
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=1)


def rpy_from_rot(R: Any) -> np.ndarray:
    """Roll, pitch, yaw (..., 3) of rotation matrices (..., 3, 3),
    :math:`R = R_z(\\psi) R_y(\\theta) R_x(\\phi)`."""
    R = np.asarray(R, float)
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], -1)


def rot_from_rpy(rpy: Any) -> np.ndarray:
    """Rotation matrices (N, 3, 3) :math:`R_z(\\psi) R_y(\\theta) R_x(\\phi)` of
    roll-pitch-yaw (N, 3)."""
    r, p, y = np.asarray(rpy, float).T
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            np.stack([-sp, cp * sr, cp * cr], -1),
        ],
        -2,
    )


def quat_from_rot(R: Any) -> np.ndarray:
    """Unit quaternions (N, 4) with :math:`w > 0` of rotations (N, 3, 3) by less than
    :math:`\\pi` (near :math:`\\pi`, where :math:`w \\to 0`, it loses accuracy)."""
    R = np.asarray(R, float)
    w = 0.5 * np.sqrt(np.clip(1.0 + R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2], 1e-12, None))
    x = (R[:, 2, 1] - R[:, 1, 2]) / (4 * w)
    y = (R[:, 0, 2] - R[:, 2, 0]) / (4 * w)
    z = (R[:, 1, 0] - R[:, 0, 1]) / (4 * w)
    q = np.stack([w, x, y, z], -1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quat_mul(p: Any, q: Any) -> np.ndarray:
    """Hamilton product :math:`p \\otimes q` of two quaternions (4,):
    :math:`R(p \\otimes q) = R(p) R(q)`."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    w1, v1, w2, v2 = p[0], p[1:], q[0], q[1:]
    return np.array([w1 * w2 - v1 @ v2, *(w1 * v2 + w2 * v1 + np.cross(v1, v2))])


def quat_between(a: Any, b: Any) -> np.ndarray:
    """Quaternion (4,) of the smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = np.cross(a, b)
    sin = float(np.linalg.norm(axis))
    if sin < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    half = 0.5 * math.atan2(sin, float(a @ b))
    return np.array([math.cos(half), *(math.sin(half) * axis / sin)])


def heading_velocity(lin_vel_w: Any, quat_wxyz: Any) -> np.ndarray:
    """World-frame velocities (N, 3) in the heading frame, (N, 2) (forward, lateral):
    :math:`(c v_x + s v_y,\\; -s v_x + c v_y)` with :math:`c, s = \\cos\\psi, \\sin\\psi`."""
    v = np.asarray(lin_vel_w, float)
    psi = yaw_of(quat_wxyz)
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)
