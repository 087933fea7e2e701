"""invopt.rotations against independent implementations: SciPy's Rotation and Pinocchio's."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from invopt import rotations as rot


def _quats(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _rpy(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n),
                            rng.uniform(-np.pi, np.pi, n)])


def test_gravity_is_the_positive_magnitude():
    assert rot.GRAVITY == pytest.approx(9.81) and rot.GRAVITY > 0


def test_quat_to_rot_matches_scipy_one_and_batched():
    q = _quats(50)
    ref = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(rot.quat_to_rot(q), ref, atol=1e-12)
    for qi, Ri in zip(q, ref, strict=True):
        np.testing.assert_allclose(rot.quat_to_rot(qi), Ri, atol=1e-12)
        np.testing.assert_allclose(rot.quat_to_rot(qi), Ri, atol=1e-12)  # the cached path
    # the cached result is a copy: changing it does not change the next call
    R = rot.quat_to_rot(q[0])
    R[:] = 0.0
    np.testing.assert_allclose(rot.quat_to_rot(q[0]), ref[0], atol=1e-12)
    # one value and the batch agree to the bit (the log depends on it)
    assert np.array_equal(rot.quat_to_rot(q[3]), rot.quat_to_rot(q[:5])[3])


def test_quat_to_rot_matches_pinocchio():
    for qi in _quats(20, seed=5):
        ref = pin.Quaternion(qi[0], qi[1], qi[2], qi[3]).toRotationMatrix()
        np.testing.assert_allclose(rot.quat_to_rot(qi), ref, atol=1e-12)


def test_rpy_conversions_match_scipy_extrinsic_xyz():
    rpy = _rpy(60)
    R = Rotation.from_euler("xyz", rpy)  # extrinsic x, y, z = R_z R_y R_x
    q = R.as_quat(scalar_first=True)
    np.testing.assert_allclose(rot.rpy_from_quat(q), rpy, atol=1e-9)
    for qi, ri in zip(q, rpy, strict=True):
        np.testing.assert_allclose(rot.rpy_from_quat(qi), ri, atol=1e-9)
    np.testing.assert_allclose(rot.rpy_from_rot(R.as_matrix()), rpy, atol=1e-9)
    np.testing.assert_allclose(rot.rot_from_rpy(rpy), R.as_matrix(), atol=1e-12)
    back = rot.quat_from_rpy(rpy)
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)  # +-q
    np.testing.assert_allclose(rot.yaw_of(q), rpy[:, 2], atol=1e-9)


def test_rpy_from_rot_matches_pinocchio():
    for R in Rotation.from_euler("xyz", _rpy(20, seed=3)).as_matrix():
        np.testing.assert_allclose(rot.rpy_from_rot(R), pin.rpy.matrixToRpy(R), atol=1e-9)


def test_quat_from_rot_matches_scipy_with_positive_w():
    R = Rotation.from_rotvec(np.random.default_rng(4).uniform(-1.5, 1.5, (40, 3)))
    ref = R.as_quat(scalar_first=True)
    ref *= np.sign(ref[:, :1])
    np.testing.assert_allclose(rot.quat_from_rot(R.as_matrix()), ref, atol=1e-12)


def test_skew_and_rot_z():
    rng = np.random.default_rng(6)
    v, u = rng.normal(size=(2, 7, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", rot.skew(v), u), np.cross(v, u))
    np.testing.assert_allclose(rot.skew(v[0]), pin.skew(v[0]))
    for a in (-2.0, 0.3, 3.0):
        np.testing.assert_allclose(rot.rot_z(a), Rotation.from_euler("z", a).as_matrix(),
                                   atol=1e-15)


def test_quat_mul_and_quat_between():
    p, q = _quats(2, seed=7)
    ref = (Rotation.from_quat(p, scalar_first=True) * Rotation.from_quat(q, scalar_first=True))
    np.testing.assert_allclose(rot.quat_to_rot(rot.quat_mul(p, q)), ref.as_matrix(), atol=1e-12)
    rng = np.random.default_rng(8)
    for _ in range(10):
        a, b = rng.normal(size=(2, 3))
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        qb = rot.quat_between(a, b)
        np.testing.assert_allclose(rot.quat_to_rot(qb) @ a, b, atol=1e-12)
        # the smallest rotation: its angle is the angle between the vectors
        angle = Rotation.from_quat(qb, scalar_first=True).magnitude()
        assert angle == pytest.approx(np.arccos(np.clip(a @ b, -1, 1)), abs=1e-9)
    np.testing.assert_array_equal(rot.quat_between(a, a), [1.0, 0.0, 0.0, 0.0])


def test_heading_velocity_is_the_world_velocity_in_the_yawed_frame():
    rpy = _rpy(30, seed=9)
    q = Rotation.from_euler("xyz", rpy).as_quat(scalar_first=True)
    v = np.random.default_rng(10).normal(size=(30, 3))
    ref = Rotation.from_euler("z", rpy[:, 2:]).inv().apply(v)[:, :2]
    np.testing.assert_allclose(rot.heading_velocity(v, q), ref, atol=1e-12)
