"""Leg impedance: the pure law against an explicit loop, static forces, the impedance stand."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.leg import (
    ImpedanceConfig,
    ImpedanceStandController,
    leg_impedance_torque,
    rotate_gains,
)
from controllers.sim import Push, SimConfig, run
from controllers.statics import static_foot_forces
from invopt.errors import ConfigError, ShapeError
from invopt.log import Log
from invopt.rotations import GRAVITY, quat_to_rot


def _args(rng):
    return {
        "J": rng.normal(size=(4, 3, 3)),
        "f_ff": rng.normal(size=(4, 3)),
        "p_des": rng.normal(size=(4, 3)),
        "p": rng.normal(size=(4, 3)),
        "v_des": rng.normal(size=(4, 3)),
        "v": rng.normal(size=(4, 3)),
    }


def test_impedance_law_matches_an_explicit_per_leg_loop():
    rng = np.random.default_rng(0)
    a = _args(rng)
    Kp, Kd = rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3, 3))
    tau = leg_impedance_torque(a["J"], a["f_ff"], Kp, Kd, a["p_des"], a["p"], a["v_des"], a["v"])
    for i in range(4):
        f = a["f_ff"][i] + Kp[i] @ (a["p_des"][i] - a["p"][i]) + Kd[i] @ (a["v_des"][i] - a["v"][i])
        np.testing.assert_allclose(tau[i], a["J"][i].T @ f, rtol=1e-12, atol=1e-12)


def test_gain_shapes_are_equivalent():
    rng = np.random.default_rng(1)
    a = _args(rng)
    diag = np.array([700.0, 700.0, 150.0])
    forms = [diag, np.diag(diag), np.tile(diag, (4, 1)), np.tile(np.diag(diag), (4, 1, 1))]
    ref = leg_impedance_torque(kp=forms[0], kd=7.0, **a)
    for kp in forms[1:]:
        np.testing.assert_allclose(leg_impedance_torque(kp=kp, kd=np.full(3, 7.0), **a), ref)


def test_virtual_work_of_a_pure_force():
    """tau . dq = f . (J dq): the law is J^T f."""
    rng = np.random.default_rng(2)
    a = _args(rng)
    tau = leg_impedance_torque(a["J"], a["f_ff"], 0.0, 0.0, a["p"], a["p"], a["v"], a["v"])
    dq = rng.normal(size=(4, 3))
    work_joint = np.einsum("li,li->l", tau, dq)
    work_foot = np.einsum("li,li->l", a["f_ff"], np.einsum("lij,lj->li", a["J"], dq))
    np.testing.assert_allclose(work_joint, work_foot)


def test_rotate_gains_is_r_k_rt():
    q = np.array([0.9, 0.1, -0.3, 0.2])
    R = quat_to_rot(q / np.linalg.norm(q))
    K = rotate_gains(np.array([1.0, 2.0, 3.0]), R)
    for leg in range(4):
        np.testing.assert_allclose(K[leg], R @ np.diag([1.0, 2.0, 3.0]) @ R.T, atol=1e-12)
        np.testing.assert_allclose(K[leg] @ R[:, 1], 2.0 * R[:, 1], atol=1e-12)


def test_static_forces_balance_weight_and_moments():
    rng = np.random.default_rng(3)
    feet = np.array([[0.2, -0.15, 0], [0.2, 0.15, 0], [-0.2, -0.15, 0], [-0.2, 0.15, 0]])
    com = np.array([0.02, -0.01, 0.3])
    f = static_foot_forces(feet + rng.normal(scale=0.01, size=(4, 3)), com, 15.0)
    assert f[:, 2].sum() == pytest.approx(15.0 * GRAVITY)
    np.testing.assert_allclose(f[:, :2], 0.0)
    r = feet - com
    sym = static_foot_forces(feet, np.array([0.0, 0.0, 0.3]), 15.0)
    np.testing.assert_allclose(sym[:, 2], 15.0 * GRAVITY / 4)
    np.testing.assert_allclose(np.cross(r, static_foot_forces(feet, com, 15.0)).sum(0)[:2], 0,
                               atol=1e-9)
    two = static_foot_forces(feet, com, 10.0, contact=np.array([True, False, False, True]))
    np.testing.assert_allclose(two[:, 2], [49.05, 0.0, 0.0, 49.05])
    assert not static_foot_forces(feet, com, 10.0, contact=np.zeros(4, bool)).any()


def test_wrong_shapes_are_rejected():
    a = _args(np.random.default_rng(4))
    with pytest.raises(ShapeError, match=r"gain kp: expected a scalar, \(3,\).*found \(2,\)"):
        leg_impedance_torque(kp=np.ones(2), kd=1.0, **a)
    a["p"] = np.zeros((3, 3))
    with pytest.raises(ShapeError, match=r"p: expected \(4, 3\), found \(3, 3\)"):
        leg_impedance_torque(kp=1.0, kd=1.0, **a)


@pytest.fixture(scope="module")
def pushed(go2):
    push = Push(t=6.0, duration=0.2, force_w=(0.0, 30.0, 0.0))
    return run(ImpedanceStandController(go2), go2, SimConfig(duration=10.0, pushes=(push,)))


@pytest.mark.slow
def test_impedance_stands_up_and_rejects_a_30n_lateral_push(pushed, go2):
    log = pushed.log
    assert not pushed.fell and log.meta.fall is None
    z = log.field("base_pos")[:, 2]
    assert z[0] < go2.nominal_height - 0.15
    last = log.t >= log.t[-1] - 5.0
    assert np.abs(z[last] - go2.nominal_height).max() < 0.01
    push_y = log.frame["sim.push.y"].to_numpy()
    assert push_y.max() == 30.0 and (push_y > 0).sum() == 100  # 0.2 s at 500 Hz
    y = log.field("base_pos")[:, 1]
    assert np.ptp(y[log.t < 6.0]) < 1e-4 < np.ptp(y)  # the push moved the robot
    assert log.field("contact")[last].all()  # all feet stayed down
    quat = log.field("base_quat")
    roll = np.arctan2(2 * (quat[:, 0] * quat[:, 1] + quat[:, 2] * quat[:, 3]),
                      1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2))
    assert 0.01 < np.abs(roll).max() < 0.1


@pytest.mark.slow
def test_impedance_log_validates_and_round_trips(pushed, tmp_path):
    log = pushed.log.validate()
    back = Log.read(log.write(tmp_path / "imp.parquet"))
    assert back.equals(log)
    assert back.meta.commands_grf
    np.testing.assert_allclose(log.field("grf")[-1, :, 2].sum(), log.meta.mass * GRAVITY)


def test_impedance_config_errors(go2):
    with pytest.raises(ConfigError, match="config key 'kd_cart': expected gains >= 0"):
        ImpedanceStandController(go2, ImpedanceConfig(kd_cart=(-1.0, 0.0, 0.0)))
    with pytest.raises(ConfigError, match="config key 'stand_up_time': expected > 0"):
        ImpedanceStandController(go2, ImpedanceConfig(stand_up_time=0.0))
