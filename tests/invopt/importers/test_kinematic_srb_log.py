"""Inverse kinematics of the feet (forward kinematics as the oracle) and the
known-reward log built on it."""

import numpy as np
import pytest

from invopt.errors import ImportFormatError
from invopt.importers.robots import foot_positions
from invopt.testing.synthetic import GO2_STAND, go2_srb_log
from invopt.testing.trot import feet_inverse_kinematics, kinematic_srb_log


def test_inverse_kinematics_reproduces_forward_kinematics():
    rng = np.random.default_rng(0)
    n = 20
    q_true = np.tile(GO2_STAND, 4) + 0.15 * rng.standard_normal((n, 12))
    base = np.array([0.1, -0.05, 0.3]) + 0.01 * rng.standard_normal((n, 3))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) + 0.02 * rng.standard_normal((n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    feet = foot_positions("go2", base, quat, q_true)
    q = feet_inverse_kinematics("go2", base, quat, feet, np.tile(GO2_STAND, 4))
    assert np.abs(foot_positions("go2", base, quat, q) - feet).max() <= 1e-12
    assert np.allclose(q, q_true, atol=1e-9)  # the same knee branch as the stance pose


def test_unreachable_foot_is_refused_with_the_foot_and_sample():
    base, quat = np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0, 0.0]])
    feet = np.tile([0.0, 0.0, -1.0], (1, 4, 1))  # 1 m below the base: out of reach
    with pytest.raises(ImportFormatError, match=r"foot FR at sample 0 did not converge"):
        feet_inverse_kinematics("go2", base, quat, feet, np.tile(GO2_STAND, 4))


def test_kinematic_log_keeps_the_srb_log_and_puts_the_feet_on_the_legs():
    log, truth = kinematic_srb_log(200, seed=1, noise_scale=0.2)
    ref, truth_ref = go2_srb_log(200, seed=1, gait="trot", noise_scale=0.2)
    assert np.array_equal(truth["weights"], truth_ref["weights"])
    for name in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "grf", "contact"):
        assert np.array_equal(log.field(name), ref.field(name)), name
    assert np.abs(log.field("foot_pos") - ref.field("foot_pos")).max() <= 1e-12
    feet = foot_positions("go2", log.field("base_pos"), log.field("base_quat"), log.field("q"))
    assert np.array_equal(feet, log.field("foot_pos"))
