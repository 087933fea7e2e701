"""Issue 13 acceptance: the MPC class fitted to closed-loop logs without plans (inverse MPC).

Random stable MPC weights (x10 log-uniform about MIT's, some zero), a 10 s trot at 1 m/s
plus the identification protocol (lateral-velocity and yaw-rate steps), every ``ctrl.mpc``
column dropped: weights, horizon and MPC step come back from the applied forces alone.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from controllers.experiments.registry import default_config, get_entry, make_controller
from controllers.sim import SimConfig, run
from invopt.log import Log

NOISE = 0.02


def base_config(robot):
    cfg = get_entry("mpc").apply_command(default_config("mpc", robot), gait="trot", vx=1.0)
    return cfg.with_mpc(max_solve_time=10.0)  # no wall-clock fallbacks


def protocol_run(robot, seed: int, gait=None, **mpc_changes):
    """A stable random draw (redrawn while the robot falls) on the protocol."""
    from controllers.mpc.protocol import with_protocol

    rng = np.random.default_rng(seed)
    base = base_config(robot)
    for _ in range(8):
        w = np.asarray(base.mpc.state_weights) * np.exp(rng.uniform(np.log(0.1), np.log(10.0), 12))
        w[rng.choice([0, 1, 3, 4, 9, 10], size=2, replace=False)] = 0.0
        alpha = base.mpc.force_weight * float(np.exp(rng.uniform(np.log(1 / 3), np.log(3.0))))
        drawn = base.with_mpc(state_weights=tuple(w), force_weight=alpha, **mpc_changes)
        cfg, duration = with_protocol(drawn if gait is None else
                                      dataclasses.replace(drawn, gait=gait))
        res = run(make_controller("mpc", robot, cfg), robot,
                  SimConfig(duration=duration, initial="stand"))
        if not res.fell:
            return cfg, res.log
    pytest.fail("no stable draw in eight tries")


def truth(cfg) -> np.ndarray:
    w = np.asarray(cfg.mpc.state_weights, float)
    return np.append(w, cfg.mpc.force_weight) / w.sum()


def without_plans(log: Log, noise: float = 0.0, seed: int = 0) -> Log:
    frame = log.frame[[c for c in log.frame.columns if not c.startswith("ctrl.mpc.")]].copy()
    if noise:
        grf = [c for c in frame.columns if c.startswith("grf.")]
        rng = np.random.default_rng(seed)
        frame[grf] = frame[grf].to_numpy() * (1.0 + noise * rng.standard_normal(
            (len(frame), len(grf))))
    return Log(frame, log.meta)


def fit(robot, log):
    from controllers.mpc.replay import StackReplay
    from invopt.inverse.mpc import InverseMPC

    return InverseMPC(replay=lambda lg: StackReplay(lg, robot)).fit(log)


def check(est, true: np.ndarray, rtol: float, coverage: float = 0.9, at_least: int = 6
          ) -> None:
    """Identified weights within ``rtol`` of the truth; intervals hold it often enough."""
    inside = 0
    assert all(type(v) is tuple and len(v) == 2 and all(type(x) is float for x in v)
               for v in est.intervals_.values())  # one interval type across estimators
    for j, k in enumerate(est.weights_):
        lo, hi = est.intervals_[k]
        assert lo <= est.theta_[j] <= hi, k
        inside += lo <= true[j] <= hi
        if est.identified_[k]:
            assert true[j] > 0 and abs(est.theta_[j] - true[j]) <= rtol * true[j], (
                k, est.theta_[j], true[j])
    assert inside >= coverage * len(true)
    assert sum(est.identified_.values()) >= at_least


@pytest.fixture(scope="module")
def draw(go2):
    return protocol_run(go2, seed=7)


@pytest.fixture(scope="module")
def fitted(go2, draw):
    return fit(go2, without_plans(draw[1]))


def test_replay_rebuilds_the_logged_inputs(go2, draw):
    """Oracle: the controller's own logged MPC inputs (x0, X_ref, r, contacts)."""
    from controllers.mpc.replay import StackReplay
    from invopt.inverse.mpc_inputs import inputs_from_plans

    _, log = draw
    logged = inputs_from_plans(log)
    bare = without_plans(log)
    for lg in (bare, Log(bare.frame.drop(columns=[c for c in bare.frame.columns
                                                  if c.startswith("ctrl.cmd.")]), log.meta)):
        replay = StackReplay(lg, go2)
        assert (replay.period, replay.phase) == (13, 0)
        inp = replay.inputs(10)
        ref = logged.subset(np.isin(logged.ticks, inp.ticks))
        np.testing.assert_array_equal(inp.ticks, ref.ticks)
        for key in ("x0", "X_ref", "r", "yaw", "inertia_w", "targets"):
            np.testing.assert_allclose(getattr(inp, key), getattr(ref, key), rtol=0,
                                       atol=1e-12, err_msg=key)
        np.testing.assert_array_equal(inp.contacts, ref.contacts)
    assert replay.command_source.startswith("the logged controller config")


def test_first_step_forces_and_jacobian(go2, draw):
    """The applied forces are the re-solved first steps at the true weights (the
    controller's DAQP solves); the implicit-function Jacobian matches finite differences."""
    from controllers.mpc.replay import StackReplay
    from invopt.inverse.mpc_output import FirstStep

    cfg, log = draw
    inp = StackReplay(without_plans(log), go2).inputs(10)
    w = np.asarray(cfg.mpc.state_weights) / cfg.mpc.force_weight
    full = FirstStep(inp)
    assert np.abs(full.residuals(w)).max() < 1e-8
    # two implementations agree: the batch kernel and one QP at a time (forward MPC path)
    w_off = w * np.exp(np.random.default_rng(1).normal(0, .5, 12))
    assert np.abs(full.solved(w_off) - full.first_step(w_off)).max() < 1e-8
    fs = FirstStep(inp.subset(np.arange(0, len(inp), 25)))
    rng = np.random.default_rng(0)
    w2 = np.asarray(base_config(go2).mpc.state_weights) / 1.25e-5 * np.exp(rng.normal(0, .3, 12))
    J = fs.jacobian(w2)
    for j in (0, 2, 4, 5, 9, 11):
        h = 1e-6 * w2[j]
        e = np.zeros(12)
        e[j] = h
        fd = (fs.residuals(w2 + e) - fs.residuals(w2 - e)) / (2 * h)
        assert np.abs(fd - J[:, j]).max() <= 1e-5 * np.abs(fd).max(), j


def test_random_weights_horizon_and_step_recovered_without_plans(draw, fitted):
    cfg, log = draw
    est = fitted
    assert (est.horizon_, est.dt_ticks_) == (cfg.mpc.horizon, cfg.mpc.iterations_between_mpc)
    assert est.dt_ == pytest.approx(0.026)
    assert est.explained_ and est.r2_ > 0.999999
    check(est, truth(cfg), rtol=0.02)
    # every neighbour of the structure found fits worse
    best = est.structure_support_[f"{est.horizon_},{est.dt_ticks_}"]
    assert all(v > 100 * best for k, v in est.structure_support_.items()
               if k != f"{est.horizon_},{est.dt_ticks_}")
    # predict: the fitted class's first-step forces at the solves of a log
    bare = without_plans(log)
    forces = est.predict(bare)
    applied = bare.field("grf")[est.predict_ticks_]
    assert forces.shape == applied.shape and np.abs(forces - applied).max() < 1e-4
    assert est.score(bare) > 0.999999


def test_another_horizon_and_step_recovered(go2):
    """N = 8 steps of 22 ms (11 ticks, the gait period 10 steps): the search starts at
    MIT's N = 10 and finds both."""
    robot = go2
    gait = dataclasses.replace(base_config(robot).gait, period=10 * 11 / 500)
    cfg, log = protocol_run(robot, seed=3, horizon=8, iterations_between_mpc=11, gait=gait)
    est = fit(robot, without_plans(log))
    assert (est.horizon_, est.dt_ticks_) == (8, 11) and est.explained_
    check(est, truth(cfg), rtol=0.02)


def test_two_percent_force_noise(go2, draw):
    cfg, log = draw
    est = fit(go2, without_plans(log, NOISE, seed=1))
    assert (est.horizon_, est.dt_ticks_) == (10, 13)
    assert est.explained_ and est.residual_autocorrelation_ < 0.3
    assert est.noise_rms_ == pytest.approx(est.rms_, rel=0.1)
    check(est, truth(cfg), rtol=0.05, at_least=5)  # 5 measured (within 1 %)


def test_ros2_mcap_round_trip_gives_the_same_weights(go2, draw, fitted, tmp_path):
    from invopt.importers import import_log
    from invopt.importers.rosbag_writer import write_rosbag

    _, log = draw
    mapping = tmp_path / "ros.toml"
    mapping.write_text(
        '[ros]\nwrench = ["/FR_foot/wrench", "/FL_foot/wrench", "/RR_foot/wrench", '
        '"/RL_foot/wrench"]\ngrf_is_command = true\n'
        'contact = ["/FR_foot/contact", "/FL_foot/contact", "/RR_foot/contact", '
        '"/RL_foot/contact"]\n')
    bag = write_rosbag(without_plans(log), tmp_path / "trot_bag", storage="mcap")
    back = import_log(bag, mapping=mapping, robot="go2")
    assert back.meta.source_format == "rosbag" and back.meta.commands_grf
    est = fit(go2, back)
    assert (est.horizon_, est.dt_ticks_) == (fitted.horizon_, fitted.dt_ticks_)
    np.testing.assert_allclose(est.theta_, fitted.theta_, rtol=1e-3, atol=1e-9)


def test_cli_fit_mpc_says_which_method(draw, tmp_path):
    _, log = draw
    bare = without_plans(log).write(tmp_path / "bare.parquet")
    out = tmp_path / "FIT.json"
    res = subprocess.run([sys.executable, "-m", "cli", "fit", str(bare), "--model", "mpc",
                          "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    fit_json = json.loads(out.read_text())
    assert fit_json["method"].startswith("inverse MPC") and fit_json["horizon"] == 10
    assert fit_json["explained"] and "explained by the MPC class" in res.stdout
    assert "inverse MPC (the log has no plans" in res.stdout
    with_plans = log.write(tmp_path / "plans.parquet")
    res = subprocess.run([sys.executable, "-m", "cli", "fit", str(with_plans), "--model",
                          "mpc", "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert json.loads(out.read_text())["method"].startswith("inverse KKT")


def test_impedance_stand_is_not_explained_by_the_mpc_class(tmp_path):
    from controllers.experiments.scenario import simulate_command

    stand = simulate_command("impedance", "go2", 3.0, 0, None, None, None, None, None).log
    path = stand.write(tmp_path / "stand.parquet")
    out = tmp_path / "FIT.json"
    res = subprocess.run([sys.executable, "-m", "cli", "fit", str(path), "--model", "mpc",
                          "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    line = res.stdout.splitlines()[0]
    assert "not explained by the MPC class" in line and "misfit rms" in line, line
    fit_json = json.loads(out.read_text())
    assert not fit_json["explained"] and fit_json["residual_autocorrelation"] > 0.9


def test_receding_horizon_q_function_runs_the_qgradient_controller(go2):
    """Item 2: the N-step value function of the MPC class fitted without plans, as the
    Q function of the Q-gradient controller, trots like the MPC it was fitted to."""
    from controllers.qgradient import QFunction, QGradientController

    cfg = base_config(go2)
    mpc = run(make_controller("mpc", go2, cfg), go2, SimConfig(duration=6.0, initial="stand"))
    est = fit(go2, without_plans(mpc.log))
    assert (est.horizon_, est.dt_ticks_) == (10, 13)
    qf = QFunction.from_estimator(est)
    np.testing.assert_allclose(qf.H3, est.theta_[12] / est.dt_ * np.eye(3))
    qg = run(QGradientController(go2, cfg, qf), go2, SimConfig(duration=4.0, initial="stand"))
    assert not qg.fell
    late = qg.log.t > 2.0
    vx = qg.log.field("base_lin_vel")[late, 0].mean()
    vx_mpc = mpc.log.field("base_lin_vel")[mpc.log.t > 2.0, 0].mean()
    assert abs(vx - vx_mpc) < 0.05 * vx_mpc
    # the Q-gradient force law carries the body lower than the MPC (1.4 cm measured, the
    # same with the CARE Q function of the true weights): within 2 cm
    z = qg.log.field("base_pos")[late, 2]
    assert abs(z.mean() - mpc.log.field("base_pos")[mpc.log.t > 2.0, 2].mean()) < 0.02


@pytest.mark.parametrize("case, message", [
    ("short", "need 494 ticks of the log's own future"),
    ("no_forces", "the log has no applied forces"),
])
def test_cli_fit_mpc_errors_are_one_line(case, message, tmp_path):
    """A log too short for the searched horizons, and one without applied forces: the CLI
    names the fault and the fix in one line, writes nothing, prints no traceback."""
    from invopt.testing.trot import synthetic_trot

    log = synthetic_trot(n=300 if case == "short" else 60)
    if case == "no_forces":
        log = Log(log.frame, dataclasses.replace(log.meta, commands_grf=False))
    path = log.write(tmp_path / "log.parquet")
    out = tmp_path / "FIT.json"
    res = subprocess.run([sys.executable, "-m", "cli", "fit", str(path), "--model", "mpc",
                          "--out", str(out)], capture_output=True, text=True)
    assert res.returncode != 0 and not out.exists()
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert message in res.stderr, res.stderr


def test_estimator_argument_errors(go2, draw):
    from controllers.mpc.replay import StackReplay
    from invopt.errors import ConfigError
    from invopt.inverse.mpc import InverseMPC

    bare = without_plans(draw[1])
    replay = StackReplay(bare, go2)
    with pytest.raises(ConfigError, match="at least 1"):
        replay.inputs(0)
    with pytest.raises(ConfigError, match="shorter than one MPC horizon"):
        replay.inputs(2000)
    with pytest.raises(ConfigError, match=r"start \(30, 13\) is outside"):
        InverseMPC(replay=lambda lg: replay, start=(30, 13)).fit(bare)
