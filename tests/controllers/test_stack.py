"""Closed-loop acceptance of the locomotion stack (Go2 in MuJoCo) and its CLI/config plumbing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.convex_mpc import LEGS, logged_inputs, plan_columns, rebuild_qp
from controllers.experiments.registry import default_config, get_entry, make_controller
from controllers.mpc.qp import solve_qp
from controllers.sim import SimConfig, run
from controllers.stack import LocomotionConfig, apply_command
from invopt.errors import ConfigError, UnknownNameError
from invopt.mpc_qp import build_qp


def _run(go2, name: str, duration: float, **command):
    cfg = get_entry(name).apply_command(default_config(name, go2), **command)
    # A wall-clock deadline makes runs on a loaded machine non-deterministic: the closed-loop
    # tests use a lenient one (the fallback itself is tested in test_convex_mpc.py).
    cfg = cfg.with_mpc(max_solve_time=1.0)
    ctrl = make_controller(name, go2, cfg)
    return ctrl, run(ctrl, go2, SimConfig(duration=duration, initial="stand"))


@pytest.fixture(scope="module")
def trot(go2):
    """A 10 s trot at 1.0 m/s (the acceptance run), shared by the tests below."""
    return _run(go2, "mpc", 10.0, gait="trot", vx=1.0)


def _heading_velocity(log):
    from invopt.rotations import heading_velocity

    return heading_velocity(log.field("base_lin_vel"), log.field("base_quat"))[:, 0]


def test_trot_one_metre_per_second_for_ten_seconds(trot):
    ctrl, result = trot
    log = result.log.validate()
    assert not result.fell and len(log) == 5000
    tail = log.t >= 2.0
    vx = _heading_velocity(log)[tail].mean()
    assert abs(vx - 1.0) <= 0.10
    z = log.field("base_pos")[tail, 2]
    assert np.abs(z - ctrl.z_base_ref).max() <= 0.03
    assert log.frame["ctrl.mpc.fallback_count"].iloc[-1] == 0


def test_plan_logged_every_tick_and_solves_every_13_ticks(trot):
    _, result = trot
    frame = result.log.frame
    for col in [*plan_columns(10), "ctrl.mpc.new_solve"]:
        assert col in frame.columns and frame[col].dtype == np.float64
    new = frame["ctrl.mpc.new_solve"].to_numpy()
    np.testing.assert_array_equal(np.flatnonzero(new), np.arange(0, 5000, 13))
    idx = frame["ctrl.mpc.solve_index"].to_numpy()
    np.testing.assert_array_equal(np.diff(idx)[new[1:] == 0], 0)  # held between solves
    # The commanded GRF is the plan's first step on the scheduled stance legs.
    grf = result.log.field("grf")
    k = 500
    first = np.array([[frame[f"ctrl.mpc.force.0.{leg}.{a}"].iloc[k] for a in "xyz"]
                      for leg in LEGS])
    contact = np.array([frame[f"ctrl.contact_plan.{leg}"].iloc[k] for leg in LEGS]) > 0.5
    np.testing.assert_allclose(grf[k], first * contact[:, None])


def test_logged_plans_are_the_optima_of_the_rebuilt_qps(trot, tmp_path):
    from invopt.log import Log

    ctrl, result = trot
    path = result.log.write(tmp_path / "trot.parquet")
    frame = Log.read(path).frame  # float64 survives the Parquet round trip
    cfg = ctrl.mpc.config
    solves = frame[(frame["ctrl.mpc.new_solve"] > 0.5) & (frame["ctrl.mpc.fallback"] < 0.5)]
    for i in np.linspace(5, len(solves) - 1, 8).astype(int):
        row = solves.iloc[i]
        qp = rebuild_qp(row, cfg.state_weights, cfg.force_weight)
        logged = np.array([row[f"ctrl.mpc.force.{k}.{leg}.{a}"] for k in range(10)
                           for leg in LEGS for a in "xyz"])
        sol = solve_qp(qp)
        np.testing.assert_allclose(logged[qp.columns], sol.u, atol=1e-7)
        # Other weights give another plan: the log identifies what was optimised.
        other = build_qp(**logged_inputs(row), weights=np.ones(12), alpha=1e-3)
        assert np.abs(solve_qp(other).u - sol.u).max() > 1.0


def test_leg_utility_steps_by_utility(go2):
    ctrl, result = _run(go2, "leg-utility", 3.0, vx=0.5)
    assert not result.fell
    frame = result.log.frame
    u = frame[[f"ctrl.lu.utility.{leg}" for leg in LEGS]].to_numpy()
    lift = frame[[f"ctrl.lu.liftoff.{leg}" for leg in LEGS]].to_numpy() > 0.5
    assert lift.sum() >= 8
    assert (u[lift] < ctrl.config.leg_utility.threshold).all()
    assert _heading_velocity(result.log)[result.log.t > 1.5].mean() > 0.3


def test_config_file_changes_what_the_mpc_optimises(tmp_path):
    from controllers.experiments.scenario import simulate_command

    path = tmp_path / "mpc.toml"
    path.write_text("state_weights = [1, 1, 5, 1, 1, 20, 0.1, 0.1, 0.3, 0.5, 0.5, 0.1]\n"
                    "force_weight = 2e-5\nmax_solve_time = 1.0\n")
    result = simulate_command("mpc", duration=0.2, config_path=path, gait="trot", vx=0.3)
    meta = result.log.meta.controller_config
    assert meta["force_weight"] == 2e-5 and meta["state_weights"][5] == 20.0
    row = result.log.frame.iloc[-13 * 3]
    qp = rebuild_qp(row, meta["state_weights"], meta["force_weight"])
    logged = np.array([row[f"ctrl.mpc.force.{k}.{leg}.{a}"] for k in range(10)
                       for leg in LEGS for a in "xyz"])
    np.testing.assert_allclose(logged[qp.columns], solve_qp(qp).u, atol=1e-7)


def test_config_show_lists_the_weights(capsys):
    from cli import main

    assert main(["config", "show", "mpc"]) == 0
    out = capsys.readouterr().out
    assert "state_weights = [" in out and "force_weight = 1.25e-05" in out
    assert "[gait]" in out and 'name = "trot"' in out


def test_robot_scaled_defaults(go2):
    go1 = default_config("mpc", "go1")
    assert default_config("mpc", go2).mpc.f_max == pytest.approx(120 * go2.mass / 9.0, abs=0.1)
    assert go1.mpc.force_weight > default_config("mpc", go2).mpc.force_weight


def test_command_and_config_errors(tmp_path, go2):
    from controllers.experiments.scenario import simulate_command

    with pytest.raises(UnknownNameError, match="unknown gait 'hop'"):
        apply_command(LocomotionConfig(), gait="hop")
    path = tmp_path / "bad.toml"
    path.write_text("state_weights = [1, 2, 3]\n")
    with pytest.raises(ConfigError, match="state_weights: expected 12 non-negative numbers"):
        simulate_command("mpc", duration=0.1, config_path=path)
    cfg = dataclasses.replace(LocomotionConfig(), command=dataclasses.replace(
        LocomotionConfig().command, schedule=((1.0, 0.5, 0, 0), (0.5, 0, 0, 0))))
    with pytest.raises(ConfigError, match="expected rows sorted by t_start"):
        make_controller("mpc", go2, cfg)


def test_command_schedule_and_rate_limit():
    from controllers.commands import CommandConfig, CommandFilter, command_at

    cfg = CommandConfig(vx=0.2, schedule=((1.0, 0.5, 0.0, 0.0), (2.0, 0.0, 0.1, 0.5)))
    np.testing.assert_array_equal(command_at(cfg, 0.5), [0.2, 0.0, 0.0])
    np.testing.assert_array_equal(command_at(cfg, 1.0), [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(command_at(cfg, 3.0), [0.0, 0.1, 0.5])
    f = CommandFilter(CommandConfig(vx=1.0, max_accel=1.0), dt=0.002)
    values = [f(0.002 * k)[0] for k in range(600)]
    np.testing.assert_allclose(values[:3], [0.002, 0.004, 0.006])
    assert values[-1] == 1.0


def test_configs_round_trip_through_toml(tmp_path):
    from invopt.config import load_toml, to_toml

    for name in ("mpc", "leg-utility"):
        cfg = default_config(name, "go1")
        path = tmp_path / f"{name}.toml"
        path.write_text(to_toml(cfg))
        assert load_toml(path, type(cfg), base=default_config(name, "go2")) == cfg
    path = tmp_path / "schedule.toml"
    path.write_text("[command]\nschedule = [[0.0, 0.3, 0.0, 0.0], [1.0, 0.6, 0.0, 0.2]]\n")
    cfg = load_toml(path, LocomotionConfig, base=LocomotionConfig())
    assert cfg.command.schedule == ((0.0, 0.3, 0.0, 0.0), (1.0, 0.6, 0.0, 0.2))


def test_logged_plans_satisfy_the_inverse_kkt_conditions_of_the_true_weights(trot):
    """The inverse-KKT statistics (invopt.inverse.kkt) of the logged plans vanish at the
    MPC's weights and not at others: the log identifies what the MPC optimised."""
    from invopt.inverse.kkt import KKTStatistics, kkt_matrix

    ctrl, result = trot
    cfg = ctrl.mpc.config
    frame = result.log.frame
    rows = frame[(frame["ctrl.mpc.new_solve"] > 0.5) & (frame["ctrl.mpc.fallback"] < 0.5)]
    rows = rows.iloc[5:200]
    cols = [f"ctrl.mpc.force.{k}.{leg}.{a}" for k in range(10) for leg in LEGS for a in "xyz"]
    stats = KKTStatistics()
    for _, row in rows.iterrows():
        qp = rebuild_qp(row, cfg.state_weights, cfg.force_weight)  # weights unused by D
        stats.add(*kkt_matrix(qp, row[cols].to_numpy(float)[qp.columns], 1e-6))
    theta = np.append(cfg.state_weights, cfg.force_weight)
    rel = theta @ stats.sigma @ theta / (theta @ stats.gram @ theta)
    # zero to round-off: theta' Sigma theta from the summed 13 x 13 statistics has a float
    # floor near 1e-10 here (between -9e-12 and 1.5e-10 across bit-level changes of the
    # pipeline; the direct sum of |P D theta|^2 is ~1e-24 of sum |D theta|^2)
    assert abs(rel) <= 1e-9
    other = theta.copy()
    other[5] *= 2.0  # z weight doubled
    assert other @ stats.sigma @ other / (other @ stats.gram @ other) > 0.1


def test_command_rate_limits_must_be_positive():
    from controllers.commands import CommandConfig, CommandFilter

    with pytest.raises(ConfigError, match="max_accel / max_yaw_accel: expected positive"):
        CommandFilter(CommandConfig(max_yaw_accel=0.0), dt=0.002)


@pytest.mark.parametrize("gait", ["trot_running", "bound", "pronk", "pace", "gallop", "walk",
                                  "stand"])
def test_every_gait_of_the_table_keeps_walking(go2, gait):
    """Short runs (the 10 s figures are in bench/locomotion.py): no fall, forward progress."""
    vx = 0.0 if gait in ("pronk", "stand") else 0.5
    _, result = _run(go2, "mpc", 2.5, gait=gait, vx=vx)
    assert not result.fell
    v = _heading_velocity(result.log)[result.log.t >= 1.5].mean()
    assert abs(v - vx) <= 0.15


def test_lateral_push_is_recovered(go2):
    from controllers.sim import Push

    cfg = get_entry("mpc").apply_command(default_config("mpc", go2), gait="trot", vx=0.5)
    ctrl = make_controller("mpc", go2, cfg.with_mpc(max_solve_time=1.0))
    push = Push(t=1.0, duration=0.1, force_w=(0.0, 50.0, 0.0))
    result = run(ctrl, go2, SimConfig(duration=3.0, initial="stand", pushes=(push,)))
    assert not result.fell
    vy = result.log.field("base_lin_vel")[:, 1]
    t = result.log.t
    assert np.abs(vy[(t > 1.0) & (t < 1.3)]).max() > 0.1  # the push did move the robot
    assert np.abs(vy[t > 2.5]).mean() < 0.05
