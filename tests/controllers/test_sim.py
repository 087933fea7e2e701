"""Simulation harness: motor model, logging, contacts, pushes, noise, falls, errors."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from controllers.base import Controller, JointCommand, RobotState
from controllers.joint_pd import JointPDConfig, JointPositionController
from controllers.sim import Push, SensorNoise, SimConfig, Simulator, run
from invopt.config import load_toml, to_dict, to_toml
from invopt.errors import ConfigError, InvoptError, ShapeError
from invopt.rotations import GRAVITY


@dataclasses.dataclass(frozen=True)
class HoldConfig:
    kp: float = 60.0
    kd: float = 2.0
    tau: float = 1.5


class Hold:
    """Stiff joint PD on the initial pose plus a constant torque; records what it saw."""

    name = "hold"
    control_hz = 500.0

    def __init__(self, config: HoldConfig = HoldConfig(), log=None, shape=12) -> None:
        self.config, self._log, self._shape = config, log, shape
        self.seen: list[RobotState] = []

    def reset(self, state: RobotState) -> None:
        self.q0 = np.array(state.q)

    def step(self, state: RobotState) -> JointCommand:
        self.seen.append(state)
        n = 12
        c = self.config
        return JointCommand(np.full(self._shape, c.tau), self.q0, np.zeros(n), np.full(n, c.kp),
                            np.full(n, c.kd), log=self._log(state) if self._log else None)


def test_test_controller_follows_the_protocol():
    assert isinstance(Hold(), Controller)


def test_logged_tau_is_the_torque_mujoco_applies(go2):
    """With physics = control rate (one step per tick), MuJoCo's actuator force is the log."""
    sim = Simulator(go2, SimConfig(duration=0.002, physics_hz=500.0, initial="stand"))
    result = sim.run(Hold(HoldConfig(kp=60.0, kd=2.0, tau=100.0)))
    np.testing.assert_allclose(result.log.field("tau")[0], sim.data.actuator_force)
    np.testing.assert_allclose(result.log.field("tau")[0], go2.torque_limits)  # clipped


def test_motor_model_is_clipped_pd_at_every_physics_step(go2):
    result = run(Hold(), go2, SimConfig(duration=0.5, initial="crouch"))
    log = result.log
    q, dq, tau = log.field("q"), log.field("dq"), log.field("tau")
    expected = np.clip(1.5 + 60.0 * (q[0] - q) + 2.0 * (0 - dq), -go2.torque_limits,
                       go2.torque_limits)
    np.testing.assert_allclose(tau, expected, atol=1e-12)
    assert len(log) == 250 and np.allclose(np.diff(log.t), 0.002)


def test_log_metadata(go2):
    ctrl = JointPositionController(go2)
    cfg = SimConfig(duration=0.1, seed=7)
    log = run(ctrl, go2, cfg).log.validate()
    meta = log.meta
    assert (meta.robot, meta.controller, meta.seed) == ("go2", "position", 7)
    assert meta.controller_config == to_dict(ctrl.config)
    assert (meta.control_hz, meta.physics_hz, meta.source_format) == (500.0, 1000.0, "simulation")
    assert meta.mass == go2.mass and meta.joint_names == go2.joint_names
    assert np.allclose(np.reshape(meta.inertia_body, (3, 3)), go2.inertia_body)
    assert meta.commands_grf and meta.fall is None
    assert meta.extra["sim"] == to_dict(cfg)
    for col in ("sim.push.x", "sim.compute_time", "ctrl.stand_phase", "com_pos.z",
                "contact_force.HL.z"):
        assert col in log.frame.columns
    assert (log.frame["sim.compute_time"] > 0).all()


def test_contact_flags_and_forces_at_rest(go2):
    log = run(Hold(HoldConfig(tau=0.0, kp=300.0, kd=5.0)), go2,
              SimConfig(duration=1.0, initial="stand")).log
    assert log.field("contact").all()
    total = log.field("contact_force")[-50:].sum(axis=1).mean(axis=0)
    np.testing.assert_allclose(total, [0.0, 0.0, go2.mass * GRAVITY], atol=0.01 * go2.mass * 9.81)
    np.testing.assert_allclose(log.field("com_pos")[-1], go2.com(_last_state(log))[0])


def _last_state(log):
    return RobotState(0.0, *(log.field(f)[-1] for f in
                             ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq")))


def test_feet_in_the_air_have_no_contact(go2):
    push = Push(t=0.0, duration=1.0, force_w=(0.0, 0.0, 400.0))  # lifts the robot
    log = run(Hold(), go2, SimConfig(duration=0.4, initial="stand", pushes=(push,))).log
    assert log.field("contact")[0].all() and not log.field("contact")[-1].any()
    assert not log.field("contact_force")[-1].any()


def test_zero_gains_fall_is_detected_and_stops_the_run(go2):
    cfg = JointPDConfig.for_robot(go2, kp=(0.0,) * 3, kd=(0.0,) * 3, gravity_ff=False)
    result = run(JointPositionController(go2, cfg), go2, SimConfig(duration=5.0, initial="stand"))
    assert result.fell
    fall = result.log.meta.fall
    assert "base height" in fall["reason"] and 0 < fall["t"] < 5.0
    assert len(result.log) < 2500 and result.log.t[-1] == pytest.approx(fall["t"])
    assert result.log.field("base_pos")[-1, 2] < 0.07
    result.log.validate()
    assert "FELL" in result.summary()


def test_tilt_fall(go2):
    sim = Simulator(go2, SimConfig(fall_tilt_max=0.5))
    state = go2.standing_state()
    assert sim._fall(state) is None
    state.base_quat = np.array([np.cos(0.3), np.sin(0.3), 0.0, 0.0])  # 0.6 rad roll
    assert "tilt 0.600 rad" in sim._fall(state)["reason"]


def test_noise_is_seeded_and_only_on_the_controller_input(go2):
    noise = SensorNoise(q=0.01, dq=0.1, base_rot=0.01, base_lin_vel=0.01)
    runs = []
    for seed in (3, 3, 4):
        ctrl = Hold()
        log = run(ctrl, go2, SimConfig(duration=0.1, seed=seed, noise=noise)).log
        runs.append((ctrl, log))
    (c1, l1), (_, l2), (_, l3) = runs
    np.testing.assert_array_equal(l1.field("q"), l2.field("q"))
    assert not np.array_equal(l1.field("q"), l3.field("q"))
    seen = np.array([s.q for s in c1.seen])
    err = seen - l1.field("q")
    assert 0.007 < err.std() < 0.013  # 0.01 rad noise on what the controller saw
    np.testing.assert_allclose(np.linalg.norm([s.base_quat for s in c1.seen], axis=1), 1.0)
    quiet = Hold()
    log = run(quiet, go2, SimConfig(duration=0.05)).log
    np.testing.assert_array_equal(np.array([s.q for s in quiet.seen]), log.field("q"))


def test_push_is_applied_and_logged(go2):
    push = Push(t=0.1, duration=0.05, force_w=(0.0, 50.0, 0.0))
    log = run(Hold(), go2, SimConfig(duration=0.3, initial="stand", pushes=(push,))).log
    fy = log.frame["sim.push.y"].to_numpy()
    window = (log.t >= 0.1 - 1e-12) & (log.t < 0.15 - 1e-12)
    assert (fy[window] == 50.0).all() and not fy[~window].any() and window.sum() == 25
    assert log.field("base_lin_vel")[window, 1].max() > 0.01  # pushed along +y


def test_real_time_factor_and_summary(go2):
    result = run(Hold(), go2, SimConfig(duration=0.2))
    assert result.real_time_factor > 0 and result.wall_time > 0
    assert "real-time factor" in result.summary()


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        (SimConfig(physics_hz=1234.0), r"'physics_hz': expected an integer multiple of the "
                                       r"controller's 500 Hz, found 1234 Hz"),
        (SimConfig(duration=0.0), "'duration': expected a positive number of seconds"),
        (SimConfig(noise=SensorNoise(q=-1.0)), r"'noise.q': expected a standard deviation >= 0"),
        (SimConfig(pushes=(Push(duration=0.0),)), r"'pushes\[0\].duration': expected > 0 s"),
        (SimConfig(initial="lying"), r"'initial': expected 'crouch' or 'stand', found 'lying'"),
        (SimConfig(fall_tilt_max=0.0), r"'fall_tilt_max': expected .* tilt in \(0, pi\]"),
    ],
)
def test_bad_sim_config_is_rejected(go2, cfg, match):
    with pytest.raises(ConfigError, match=match):
        run(Hold(), go2, cfg)


def test_bad_commands_are_rejected(go2):
    cfg = SimConfig(duration=0.02)
    with pytest.raises(ShapeError, match=r"JointCommand.tau_ff: expected \(12,\), found \(11,\)"):
        run(Hold(shape=11), go2, cfg)
    with pytest.raises(InvoptError, match="command at tick 0 .* is not finite"):
        run(Hold(HoldConfig(tau=float("nan"))), go2, cfg)
    with pytest.raises(InvoptError, match="log key 'phase' must start with 'ctrl.'"):
        run(Hold(log=lambda s: {"phase": 1.0}), go2, cfg)
    with pytest.raises(InvoptError, match="log keys changed at tick 1"):
        run(Hold(log=lambda s: {"ctrl.a": 1.0} if s.t == 0 else {"ctrl.b": 1.0}), go2, cfg)


def test_sim_config_round_trips_through_toml(tmp_path):
    cfg = SimConfig(duration=3.0, pushes=(Push(1.0, 0.1, (5.0, 0.0, 0.0)), Push()),
                    noise=SensorNoise(q=0.01))
    path = tmp_path / "sim.toml"
    path.write_text(to_toml(cfg))
    assert load_toml(path, SimConfig) == cfg


def test_model_options(go2):
    sim = Simulator(go2)
    assert sim.model.opt.timestep == 0.001
    assert sim.model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for i, name in enumerate(go2.joint_names):  # motors in canonical joint order
        assert sim.model.actuator(i).name == name
