"""Joint position controller: stand-up trajectory, gains, and the 10 s Go2 stand."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.joint_pd import (
    MINI_CHEETAH_KP,
    MINI_CHEETAH_MASS,
    JointPDConfig,
    JointPositionController,
    smoothstep,
)
from controllers.sim import SimConfig, run
from invopt.errors import ConfigError
from invopt.log import Log
from invopt.rotations import GRAVITY


@pytest.fixture(scope="module")
def stand(go2):
    return run(JointPositionController(go2), go2, SimConfig(duration=10.0, initial="crouch"))


@pytest.mark.slow
def test_stands_the_go2_from_a_crouch_to_its_nominal_height(stand, go2):
    log = stand.log
    z = log.field("base_pos")[:, 2]
    assert z[0] < go2.nominal_height - 0.15  # really started crouched
    last = log.t >= log.t[-1] - 5.0
    assert not stand.fell
    assert np.abs(z[last] - go2.nominal_height).max() < 0.01
    np.testing.assert_allclose(log.field("q")[-1], go2.nominal_q, atol=0.02)
    # simulated over wall time (the speed itself: bench/sim.py, not a correctness test)
    assert stand.real_time_factor * stand.wall_time == pytest.approx(10.0, rel=1e-9)


@pytest.mark.slow
def test_stand_log_validates_and_round_trips_bit_exactly(stand, go2, tmp_path):
    log = stand.log.validate()
    assert len(log) == 5000
    back = Log.read(log.write(tmp_path / "stand.parquet"))
    assert back.equals(log)
    assert back.meta.controller == "position"
    assert back.meta.controller_config["kp"] == list(JointPDConfig.for_robot(go2).kp)


def test_smoothstep_closed_form():
    assert smoothstep(-1.0) == (0.0, 0.0) and smoothstep(2.0) == (1.0, 0.0)
    assert smoothstep(0.5) == (0.5, 1.5)
    h = 1e-6
    for tau in (0.1, 0.3, 0.7):
        fd = (smoothstep(tau + h)[0] - smoothstep(tau - h)[0]) / (2 * h)
        assert smoothstep(tau)[1] == pytest.approx(fd, rel=1e-6)


def test_targets_interpolate_from_the_measured_pose(go2):
    ctrl = JointPositionController(go2, JointPDConfig.for_robot(go2, stand_up_time=2.0))
    start = go2.standing_state(go2.crouch_q)
    ctrl.reset(start)
    np.testing.assert_allclose(ctrl.step(start).q_des, go2.crouch_q)
    late = start.copy()
    late.t = 2.5
    cmd = ctrl.step(late)
    np.testing.assert_allclose(cmd.q_des, go2.nominal_q)
    np.testing.assert_allclose(cmd.dq_des, 0.0)
    mid, h = start.copy(), 1e-6
    mid.t = 0.6
    ahead = mid.copy()
    ahead.t += h
    fd = (ctrl.step(ahead).q_des - ctrl.step(mid).q_des) / h
    np.testing.assert_allclose(ctrl.step(mid).dq_des, fd, rtol=1e-4, atol=1e-6)


def test_gains_scale_with_the_mass_ratio(go2):
    cfg = JointPDConfig.for_robot(go2)
    assert cfg.kp[0] == pytest.approx(MINI_CHEETAH_KP * go2.mass / MINI_CHEETAH_MASS, rel=1e-3)
    assert JointPDConfig().kp == (80.0, 80.0, 80.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.kp = (1.0, 1.0, 1.0)  # type: ignore[misc]


def test_gravity_feed_forward_holds_the_static_ground_reactions(go2):
    ctrl = JointPositionController(go2)
    state = go2.standing_state()
    ctrl.reset(state)
    cmd = ctrl.step(state)
    assert cmd.grf[:, 2].sum() == pytest.approx(go2.mass * GRAVITY)
    com, _ = go2.com(state)
    r = go2.foot_positions(state) - com
    np.testing.assert_allclose(np.cross(r, cmd.grf).sum(axis=0), 0.0, atol=1e-9)
    J = go2.leg_jacobians(state)
    tau = cmd.tau_ff.reshape(4, 3)
    for i in range(4):
        np.testing.assert_allclose(tau[i], -J[i].T @ cmd.grf[i])
    off = JointPositionController(go2, JointPDConfig.for_robot(go2, gravity_ff=False))
    off.reset(state)
    assert off.step(state).grf is None and not off.step(state).tau_ff.any()


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"kp": (-1.0, 1.0, 1.0)}, "config key 'kp': expected gains >= 0"),
        ({"stand_up_time": 0.0}, "config key 'stand_up_time': expected > 0 s"),
        ({"control_hz": -5.0}, "config key 'control_hz': expected > 0 Hz"),
    ],
)
def test_bad_config_is_rejected(go2, changes, match):
    with pytest.raises(ConfigError, match=match):
        JointPositionController(go2, JointPDConfig.for_robot(go2, **changes))
