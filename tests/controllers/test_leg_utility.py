"""Kinematic leg utility and the event-based lift-off scheduler, against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.leg_utility import LegUtilityConfig, UtilityScheduler, leg_utility
from invopt.errors import ConfigError

REF = np.zeros((4, 2))


def test_utility_by_hand():
    feet = np.array([[0.0, 0.0], [-0.14, 0.0], [0.0, 0.07], [0.5, 0.0]])
    u = leg_utility(feet, REF, np.array([2.0, 0.0]), 0.28, 0.14)
    np.testing.assert_allclose(u, [1.0, 0.5, 0.5, 0.0])
    # Along/across follow the direction of motion: moving along +y swaps the axes.
    u = leg_utility(np.array([[0.0, -0.14], [0.14, 0.0], [0, 0], [0, 0]]), REF,
                    np.array([0.0, 1.0]), 0.28, 0.14)
    np.testing.assert_allclose(u[:2], [0.5, 0.0])
    # Ellipse: r_par / l_par = 0.3, r_perp / l_perp = 0.4 -> 1 - 0.5
    u = leg_utility(np.array([[0.084, 0.056]] * 4), REF, np.array([1.0, 0.0]), 0.28, 0.14)
    np.testing.assert_allclose(u, 0.5)


def test_liftoff_lowest_first_and_neighbours_in_stance():
    cfg = LegUtilityConfig(threshold=0.3, swing_time=0.13, min_stance_time=0.078)
    sched = UtilityScheduler(cfg)
    low = np.array([0.1, 0.2, 0.9, 0.15])
    # Too early after touchdown (t = 0): no lift-off however low the utility.
    assert not sched.update(0.026, low).any()
    lift = sched.update(0.104, low)
    # FR lowest lifts; HL (not FR's neighbour) lifts; FL's neighbour FR is now swinging.
    np.testing.assert_array_equal(lift, [True, False, False, True])
    np.testing.assert_array_equal(sched.contact, [False, True, True, False])
    np.testing.assert_allclose(sched.swing_phase(0.104 + 0.065), [0.5, 0, 0, 0.5])
    # The MPC horizon sees the swings end after 0.13 s (5 steps of 26 ms).
    h = sched.horizon(0.104, 0.026, 10)
    np.testing.assert_array_equal(h[:, 0], [False] * 5 + [True] * 5)
    assert h[:, 1].all() and h[:, 2].all()
    # Touchdown after the swing time; the lifted legs are back in stance.
    lift = sched.update(0.104 + 0.13, np.ones(4))
    assert not lift.any() and sched.contact.all()


def test_no_liftoff_above_threshold():
    sched = UtilityScheduler(LegUtilityConfig())
    assert not sched.update(1.0, np.full(4, 0.31)).any()
    assert sched.update(1.0, np.array([0.29, 1, 1, 1])).tolist() == [True, False, False, False]


def test_config_errors():
    with pytest.raises(ConfigError, match=r"leg_utility.threshold: expected a number in \[0, 1\)"):
        UtilityScheduler(LegUtilityConfig(threshold=1.5))
    with pytest.raises(ConfigError, match="leg_utility.l_par: expected a positive number"):
        LegUtilityConfig(l_par=0.0).check()


def test_stack_utilities_equal_the_array_function(go2):
    """The stack's per-tick utilities (Python floats) against :func:`leg_utility` with the
    hips on the ground as reference points, for commands above and below 0.05 m/s."""
    from types import SimpleNamespace

    from controllers.experiments.registry import default_config, make_controller
    from invopt.rotations import quat_to_rot

    ctrl = make_controller("leg-utility", go2, default_config("leg-utility", go2))
    lu = ctrl.config.leg_utility
    rng = np.random.default_rng(2)
    for v in ([0.4, -0.2, 0.0], [0.01, 0.02, 0.0], [0.0, 0.0, 0.0]):
        q = rng.normal(size=4)
        R = quat_to_rot(q / np.linalg.norm(q))
        state = SimpleNamespace(base_pos=rng.normal(size=3))
        feet = state.base_pos + ctrl.hips_b @ R.T + 0.1 * rng.normal(size=(4, 3))
        v_des = np.array(v)
        got = ctrl._utilities(state, R, SimpleNamespace(foot_pos_w=feet), v_des)
        ref = state.base_pos + ctrl.hips_b @ R.T
        d = v_des[:2] if np.linalg.norm(v_des[:2]) > 0.05 else R[:2, 0]
        expected = leg_utility(feet[:, :2], ref[:, :2], d, lu.l_par, lu.l_perp)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)
        assert 0.0 < got.max() <= 1.0
