"""Raibert footholds against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.footstep import FootstepConfig, raibert_footholds
from invopt.rotations import rot_z

HIPS = np.array([[0.2, -0.15, 0.0], [0.2, 0.15, 0.0], [-0.2, -0.15, 0.0], [-0.2, 0.15, 0.0]])


def test_straight_trot_by_hand():
    cfg = FootstepConfig(lateral_offset=0.065, ground_height=0.02)
    base = np.array([1.0, 2.0, 0.3])
    v = np.array([1.0, 0.0, 0.0])
    p = raibert_footholds(base, np.eye(3), HIPS, v, v, 0.0, 0.13, np.full(4, 0.065), cfg)
    # x: base + hip + v_des * T_rem + v * T_st / 2 ; y: hip + 0.065 outward ; z: ground.
    np.testing.assert_allclose(p[0], [1.0 + 0.2 + 0.065 + 0.065, 2.0 - 0.215, 0.02])
    np.testing.assert_allclose(p[3], [1.0 - 0.2 + 0.065 + 0.065, 2.0 + 0.215, 0.02])


def test_velocity_error_and_centripetal_terms():
    cfg = FootstepConfig(lateral_offset=0.0)
    base = np.array([0.0, 0.0, 0.3])
    v, v_des, w = np.array([1.2, 0.1, 0.0]), np.array([1.0, 0.0, 0.0]), 0.5
    p = raibert_footholds(base, np.eye(3), HIPS, v, v_des, w, 0.2, np.zeros(4), cfg)
    hip = rot_z(0.5 * w * 0.2) @ HIPS[1]
    dx = 0.5 * 1.2 * 0.2 + 0.03 * 0.2 + 0.3 / (2 * 9.81) * 0.1 * w
    dy = 0.5 * 0.1 * 0.2 + 0.03 * 0.1 - 0.3 / (2 * 9.81) * 1.2 * w
    np.testing.assert_allclose(p[1, :2], hip[:2] + np.array([dx, dy]))


def test_clip_and_rotation():
    cfg = FootstepConfig(lateral_offset=0.0, max_offset=0.3)
    R = rot_z(np.pi / 2)  # heading +y
    v = np.array([10.0, 0.0, 0.0])
    p = raibert_footholds(np.zeros(3), R, HIPS, v, np.zeros(3), 0.0, 0.2, np.zeros(4), cfg)
    # correction clipped to +0.3 m in world x; hip rotated by 90 deg: (0.2, -0.15) -> (0.15, 0.2)
    np.testing.assert_allclose(p[0, :2], [0.15 + 0.3, 0.2])


def test_default_config_used():
    p = raibert_footholds(np.zeros(3), np.eye(3), HIPS, np.zeros(3), np.zeros(3), 0.0, 0.1,
                          np.zeros(4))
    assert p[0, 1] == pytest.approx(-0.15 - FootstepConfig().lateral_offset)
