"""Closed-loop evaluation: seeded pushes, metric closed forms, terrains against flat,
sequential = pooled, the MPC trot, error paths (tiny trial sizes throughout)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.experiments.evaluation import (
    NOISE_UNIT,
    Aggregate,
    EvaluationConfig,
    ProcessExecutor,
    SequentialExecutor,
    evaluate_adaptability,
    evaluate_stability,
    make_executor,
    push_set,
    reference_height,
    trial_metrics,
)
from controllers.experiments.registry import default_config, make_controller
from controllers.sim import SimConfig, run
from controllers.sim.terrain import make_terrain
from invopt.errors import ConfigError, UnknownNameError
from invopt.parallel import DaskExecutor

TINY = EvaluationConfig(duration=1.2, settle=0.4, pushes=2, push_time=(0.5, 0.7),
                        noise_levels=(2.0,), terrains=("flat", "slope"), seed=3)


def _strip(records):
    return [dataclasses.replace(r, wall_time=0.0) for r in records]


def test_push_set_is_seeded_spread_and_in_range():
    ev = EvaluationConfig(pushes=6, seed=11)
    pushes = push_set(ev)
    assert pushes == push_set(ev) and pushes != push_set(dataclasses.replace(ev, seed=12))
    forces = np.array([p.force_w for p in pushes])
    np.testing.assert_array_equal(forces[:, 2], 0.0)
    magnitude = np.hypot(forces[:, 0], forces[:, 1])
    assert ((30 <= magnitude) & (magnitude <= 80)).all()
    assert all(0.1 <= p.duration <= 0.2 and 1.5 <= p.t <= 2.5 for p in pushes)
    angles = np.unwrap(np.arctan2(forces[:, 1], forces[:, 0]))
    np.testing.assert_allclose(np.diff(angles) % (2 * np.pi), 2 * np.pi / 6, atol=1e-9)


def test_metrics_match_closed_forms_on_a_doctored_log(go2):
    """Yaw 90 deg, roll 0.2 rad, world velocity (0.3, 0.1), base 1 cm above reference on
    the slope: e_v = |(0.1, -0.3)|, e_z = 0.01, tilt = 0.2, for a zero command."""
    log = run(make_controller("position", go2), go2, SimConfig(duration=0.1, initial="stand")).log
    slope = make_terrain("slope")
    f, n = log.frame, log.t.size
    yaw, roll = math.pi / 2, 0.2
    qz = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0])
    w1, v1, w2, v2 = qz[0], qz[1:], qx[0], qx[1:]
    quat = np.array([w1 * w2 - v1 @ v2, *(w1 * v2 + w2 * v1 + np.cross(v1, v2))])
    for axis, value in zip("wxyz", quat, strict=True):
        f[f"base_quat.{axis}"] = value
    f["base_lin_vel.x"], f["base_lin_vel.y"] = 0.3, 0.1
    f["base_pos.x"] = np.linspace(0.0, 0.2, n)
    feet_x = [f[f"foot_pos.{leg}.x"].to_numpy() for leg in go2.feet]
    ground = np.mean([slope.height(x, 0.0) for x in feet_x], axis=0)  # under the feet
    f["base_pos.z"] = ground + go2.nominal_height + 0.01
    config = default_config("position", go2)
    m = trial_metrics(log, go2, config, slope, settle=0.05)
    np.testing.assert_allclose(m[:6], [math.hypot(0.1, 0.3)] * 2 + [0.01] * 2 + [0.2] * 2,
                               atol=1e-9)
    assert m[6] == pytest.approx(0.2)


def test_command_is_read_from_the_config_when_not_logged(go2):
    """A locomotion config's command through its rate limiter: (vx ramps at max_accel)."""
    log = run(make_controller("position", go2), go2, SimConfig(duration=0.6, initial="stand")).log
    mpc = default_config("mpc", go2)
    mpc = dataclasses.replace(mpc, command=dataclasses.replace(mpc.command, vx=0.5, vy=0.0))
    f = log.frame
    t = log.t
    f["base_lin_vel.x"], f["base_lin_vel.y"] = np.minimum((t + 1 / 500) * 1.0, 0.5), 0.0
    for axis, value in zip("wxyz", (1.0, 0.0, 0.0, 0.0), strict=True):
        f[f"base_quat.{axis}"] = value
    e_mean, e_max = trial_metrics(log, go2, mpc, None, settle=0.0)[:2]
    assert mpc.command.max_accel == 1.0 and e_max < 1e-9 and e_mean < 1e-9


def test_reference_height_follows_the_config(go2):
    assert reference_height(go2, default_config("position", go2)) == go2.nominal_height
    crouch = tuple(go2.crouch_q[:3])
    pd = dataclasses.replace(default_config("position", go2), stand_q=crouch)
    assert reference_height(go2, pd) == pytest.approx(go2.crouch_height)
    mpc = dataclasses.replace(default_config("mpc", go2), body_height=0.25)
    assert reference_height(go2, mpc) == 0.25


def test_stability_of_the_impedance_stand(go2):
    result = evaluate_stability("impedance", go2, evaluation=TINY)
    assert [r.kind for r in result.trials] == ["push", "push", "noise"]
    assert result.tracking == "pose" and result.robot == "go2"
    assert result.push.n == 2 and result.noise.n == 1 and result.overall.survival_rate == 1.0
    for r, p in zip(result.trials, push_set(TINY), strict=False):
        impulse_speed = np.hypot(*p.force_w[:2]) * p.duration / go2.mass
        # the legs resist: the base never gets the whole impulse, but a good part of it
        assert 0.2 * impulse_speed < r.vel_err_max < impulse_speed
    assert "2 trials of 1.2 s" in result.how and "x2" in result.how and "seed 3" in result.how
    agg = Aggregate.of(result.trials[:2])
    assert agg == result.push


def test_adaptability_of_a_stand_on_the_slope_against_flat(go2):
    """Stand perpendicular to a 10 deg slope: tilt = a; the base is h_nom along the normal
    above the feet's contact points, whose sphere centres (radius r) lie r sin a downhill
    of them, so the base is h_nom cos a + r sin a tan a - s above the mean ground under the
    feet, with s the sag under gravity (about 1 mm, below the reference on flat too):
    |e_z| on the slope minus |e_z| on flat is h_nom (1 - cos a) - r sin a tan a = 4.2 mm."""
    ev = dataclasses.replace(TINY, duration=2.5, settle=1.5)
    result = evaluate_adaptability("position", go2, evaluation=ev)
    a = math.radians(10.0)
    flat, slope = result.by_terrain["flat"], result.by_terrain["slope"]
    assert flat.survived and slope.survived
    assert slope.tilt_mean == pytest.approx(a, abs=0.01) and flat.tilt_mean < 0.005
    assert slope.height_err_mean - flat.height_err_mean == pytest.approx(
        go2.nominal_height * (1 - math.cos(a)) - go2.foot_radius * math.sin(a) * math.tan(a),
        abs=3e-4)
    assert (slope.feature, flat.feature) == ("stood on", "")
    assert result.excess["slope"]["height_err_mean"] == pytest.approx(
        slope.height_err_mean - flat.height_err_mean)
    assert result.relative["flat"]["tilt_mean"] == 1.0
    assert result.relative["slope"]["tilt_mean"] > 20
    assert "flat: flat floor, 2.5 s; slope: 10 deg slope from x = -1 m" in result.how


@pytest.mark.slow
def test_pooled_trials_equal_sequential_ones(go2):
    ev = dataclasses.replace(TINY, duration=0.8, pushes=1, push_time=(0.3, 0.3))
    seq = evaluate_stability("impedance", go2, evaluation=ev, executor=SequentialExecutor())
    pool = evaluate_stability("impedance", go2, evaluation=ev, executor=ProcessExecutor(2))
    assert _strip(seq.trials) == _strip(pool.trials)
    import distributed

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        dask = evaluate_stability("impedance", go2, evaluation=ev,
                                  executor=DaskExecutor(cluster.scheduler_address))
    assert _strip(seq.trials) == _strip(dask.trials)
    noisy = seq.trials[-1]
    assert noisy.kind == "noise" and noisy.vel_err_mean > 0
    again = evaluate_stability("impedance", go2, evaluation=dataclasses.replace(ev, seed=4))
    assert _strip(again.trials) != _strip(seq.trials)  # a different seed, different draws


def test_mpc_trot_is_evaluated_on_its_velocity_command(go2):
    ev = EvaluationConfig(duration=2.0, settle=1.0, pushes=1, push_force=(40.0, 40.0),
                          push_time=(1.2, 1.2), noise_levels=(), seed=0)
    result = evaluate_stability("mpc", go2, command={"vx": 0.4}, evaluation=ev)
    (trial,) = result.trials
    assert result.tracking == "velocity" and trial.survived
    assert trial.vel_err_mean < 0.15
    assert 0.4 < trial.distance < 0.8  # 0.4 m/s after a 0.4 s ramp, over 2 s


def test_executor_factory():
    assert isinstance(make_executor(1), SequentialExecutor)
    assert make_executor(2).max_workers == 2


@pytest.mark.parametrize(("call", "error", "match"), [
    (lambda: evaluate_stability("position", command={"vx": 0.5}), ConfigError,
     r"'position' takes no locomotion command"),
    (lambda: evaluate_stability("position", evaluation=EvaluationConfig(settle=5.0)),
     ConfigError, r"0 <= settle < duration, found 4.0, 5.0"),
    (lambda: evaluate_stability("position", evaluation=EvaluationConfig(push_force=(80, 30))),
     ConfigError, r"'push_force': expected 0 <= low <= high"),
    (lambda: evaluate_stability("position", evaluation=EvaluationConfig(duration=2.0)),
     ConfigError, r"pushes must end within the 2 s trial, found pushes up to 2.7 s"),
    (lambda: evaluate_stability("position", evaluation=EvaluationConfig(pushes=-1)),
     ConfigError, r"'pushes', 'noise_levels': expected >= 0"),
    (lambda: evaluate_stability("teleport"), UnknownNameError, r"unknown controller 'teleport'"),
    (lambda: evaluate_adaptability("position", evaluation=EvaluationConfig(terrains=("ice",))),
     UnknownNameError, r"unknown terrain 'ice'"),
    (lambda: evaluate_stability("mpc", command={"gait": "moonwalk"}), UnknownNameError,
     r"unknown gait 'moonwalk'"),
    (lambda: ProcessExecutor(0), ConfigError, r"expected max_workers >= 1, found 0"),
])
def test_bad_evaluations_raise_typed_errors(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_noise_unit_is_a_real_noise_and_empty_aggregates_are_nan():
    assert NOISE_UNIT.any
    empty = Aggregate.of([])
    assert empty.n == 0 and math.isnan(empty.survival_rate) and math.isnan(empty.tilt_max)


def test_importing_the_evaluation_and_terrains_loads_no_simulator():
    import subprocess
    import sys

    code = ("import sys, controllers.experiments.evaluation, controllers.sim.terrain; "
            "print(sorted(m for m in ('mujoco', 'pinocchio', 'scipy', 'cvxpy', 'numba') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_locomotion_terrain_trials_walk_across_the_feature(go2):
    """An MPC whose own command is zero still walks the terrain trials at terrain_vx, long
    enough to cross: every foot ends past the stairs' last edge."""
    from controllers.experiments.evaluation_terrain import CROSS_MARGIN, trial_terrain

    config = default_config("mpc", go2)  # command vx = 0: it would trot in place
    assert config.command.vx == 0.0
    ev = EvaluationConfig(settle=0.5, pushes=0, noise_levels=(), seed=0,
                          terrains=("flat", "stairs:rise=0.04, steps=2, landing=1.0"))
    result = evaluate_adaptability("mpc", go2, config, evaluation=ev)
    stairs = result.by_terrain["stairs:rise=0.04, steps=2, landing=1.0"]
    assert stairs.survived and stairs.feature == "crossed", stairs.feature_note
    t = trial_terrain("stairs:rise=0.04, steps=2, landing=1.0", True, 0)
    assert stairs.distance > t.feature()[1] + CROSS_MARGIN
    assert result.by_terrain["flat"].vel_err_mean < 0.1  # tracked against 0.5 m/s
    assert "walks straight ahead at a commanded 0.5 m/s" in result.how


def test_a_trial_that_never_reaches_its_feature_is_not_measured(go2):
    """The same check on a walk that stops short of the feature (far ahead) and on one that
    crosses it, from the feet alone."""
    from controllers.experiments.evaluation_terrain import feature_status
    from controllers.sim.terrain_spec import parse_terrain

    t = parse_terrain("stairs:start_x=3.0")
    feet = np.zeros((10, 4, 3))
    feet[:, :, 0] = np.linspace(0.0, 1.0, 10)[:, None] + np.array([0.19, 0.19, -0.19, -0.19])
    status, note = feature_status(t, feet, True, fell=False)
    assert status == "not reached" and "before the stairs at 3.00 m" in note
    feet[:, :, 0] += 2.6
    assert feature_status(t, feet, True, fell=False)[0] == "not crossed"
    feet[:, :, 0] += 1.0
    assert feature_status(t, feet, True, fell=False) == (
        "crossed", "every foot past the stairs (3.00..3.60 m)")
    assert feature_status(None, feet, True, False) == ("", "")


def test_terrain_trial_errors(go2):
    with pytest.raises(ConfigError, match=r"'terrain_vx': expected a forward speed"):
        evaluate_adaptability("mpc", go2, evaluation=EvaluationConfig(terrain_vx=0.0))
    with pytest.raises(ConfigError, match=r"'rise': expected a positive"):
        evaluate_adaptability("mpc", go2, evaluation=EvaluationConfig(
            terrains=("stairs:rise=-1",)))
