"""Registry and standard scenarios (what `invopt simulate` and `invopt config show` use)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from controllers.base import Controller
from controllers.experiments.registry import CONTROLLERS, default_config, get_entry, make_controller
from controllers.experiments.scenario import scenario_config, simulate_command
from invopt.config import load_toml, to_toml
from invopt.errors import ConfigError, UnknownNameError


def test_registry_entries_build_protocol_controllers(go2):
    assert {"position", "impedance"} <= set(CONTROLLERS)
    for name, entry in CONTROLLERS.items():
        assert entry.summary and "\n" not in entry.summary
        cfg = default_config(name, robot=go2)
        assert dataclasses.is_dataclass(cfg) and isinstance(cfg, entry.config_class)
        with pytest.raises(dataclasses.FrozenInstanceError):
            cfg.control_hz = 1.0
        ctrl = make_controller(name, go2, cfg)
        assert isinstance(ctrl, Controller) and ctrl.name == name and ctrl.config == cfg


def test_default_configs_round_trip_through_toml(tmp_path):
    for name in ("position", "impedance"):
        cfg = default_config(name, robot="a1")
        path = tmp_path / f"{name}.toml"
        path.write_text(to_toml(cfg))
        assert load_toml(path, type(cfg), base=default_config(name, "go2")) == cfg


def test_default_configs_depend_on_the_robot():
    assert default_config("position", "go2").kp != default_config("position", "go1").kp


def test_simulate_command_runs_the_standard_scenario():
    result = simulate_command("position", "go1", duration=0.5, seed=5)
    log = result.log.validate()
    assert (log.meta.robot, log.meta.controller, log.meta.seed) == ("go1", "position", 5)
    assert len(log) == 250
    assert log.meta.extra["sim"]["initial"] == "crouch"
    assert scenario_config("impedance").duration == 10.0


def test_config_file_overrides_the_defaults(tmp_path):
    path = tmp_path / "fast.toml"
    path.write_text("stand_up_time = 0.5\nkd_joint = [0.1, 0.1, 0.1]\n")
    result = simulate_command("impedance", duration=0.1, config_path=path)
    cfg = result.log.meta.controller_config
    assert cfg["stand_up_time"] == 0.5 and cfg["kd_joint"] == [0.1, 0.1, 0.1]
    assert cfg["kp_cart"] == list(default_config("impedance").kp_cart)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("stand_uptime = 1.0\n", "unknown config key 'stand_uptime' for JointPDConfig"),
        ('stand_up_time = "fast"\n', "config key 'stand_up_time': expected a number, found 'fast'"),
        ("kp = [1.0, 2.0]\n", "config key 'kp': expected 3 values, found 2"),
        ("stand_up_time = -1.0\n", "config key 'stand_up_time': expected > 0 s"),
    ],
)
def test_bad_config_files_are_rejected(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        simulate_command("position", duration=0.1, config_path=path)


def test_locomotion_command_is_refused_by_stand_controllers():
    with pytest.raises(ConfigError, match=r"'position' takes no locomotion command, found "
                                          r"--gait, --yaw-rate"):
        simulate_command("position", duration=0.1, gait="trot", yaw_rate=0.5)


def test_unknown_names_are_answered_with_the_valid_names():
    with pytest.raises(UnknownNameError, match=r"unknown controller 'pid'; valid names: "
                                               r"position, impedance"):
        get_entry("pid")
    with pytest.raises(UnknownNameError, match="unknown controller 'pid'"):
        default_config("pid")
    with pytest.raises(UnknownNameError, match=r"unknown robot 'b2'; valid names: go2, go1, a1"):
        simulate_command("position", robot="b2", duration=0.1)


def test_registry_and_scenario_import_no_heavy_module():
    code = ("import sys, controllers.experiments.registry, controllers.experiments.scenario; "
            "print(sorted(m for m in ('mujoco', 'pinocchio', 'cvxpy', 'numba') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("robot", ["go1", "a1"])
@pytest.mark.parametrize("controller", ["position", "impedance"])
def test_every_robot_stands_with_every_stand_controller(robot, controller):
    from controllers.robots import load_robot

    result = simulate_command(controller, robot, duration=5.0)
    log = result.log
    z = log.field("base_pos")[:, 2]
    assert not result.fell
    last = log.t >= 4.0
    assert np.abs(z[last] - load_robot(robot).nominal_height).max() < 0.01
