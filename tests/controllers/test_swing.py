"""Smoothstep swing trajectories against hand-computed values and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.swing import smoothstep, swing_trajectory
from invopt.errors import ConfigError

P0 = np.array([0.0, 0.1, 0.02])
PF = np.array([0.2, 0.0, 0.03])


def test_smoothstep_values():
    s, ds = smoothstep(np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0]))
    np.testing.assert_allclose(s, [0.0, 0.0, 0.15625, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(ds, [0.0, 0.0, 1.125, 1.5, 0.0, 0.0])


def test_swing_by_hand():
    T, h = 0.13, 0.08
    p, v = swing_trajectory(P0, PF, np.array(0.5), T, h)
    np.testing.assert_allclose(p, [0.1, 0.05, 0.02 + h])
    np.testing.assert_allclose(v, [1.5 * 0.2 / T, -1.5 * 0.1 / T, 0.0], atol=1e-12)
    p, v = swing_trajectory(P0, PF, np.array(0.25), T, h)
    np.testing.assert_allclose(p, [0.15625 * 0.2, 0.1 - 0.015625, 0.02 + 0.5 * h])
    np.testing.assert_allclose(v[2], 2 * 1.5 * h / T)
    p, _ = swing_trajectory(P0, PF, np.array(1.0), T, h)
    np.testing.assert_allclose(p, PF)


def test_velocity_is_time_derivative():
    T, h = 0.2, 0.06
    phases = np.linspace(0.02, 0.98, 25)
    p, v = swing_trajectory(np.tile(P0, (25, 1)), np.tile(PF, (25, 1)), phases, T, h)
    eps = 1e-6
    p2, _ = swing_trajectory(np.tile(P0, (25, 1)), np.tile(PF, (25, 1)), phases + eps, T, h)
    np.testing.assert_allclose((p2 - p) / (eps * T), v, atol=1e-4)


def test_bad_duration():
    with pytest.raises(ConfigError, match="swing duration must be positive"):
        swing_trajectory(P0, PF, np.array(0.3), 0.0, 0.05)
