"""Hostile inputs through the API: typed errors naming the fault, raised before any
allocation (metadata, mapping files, TOML, run limits, sweep points, degenerate data)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from invopt.errors import ConfigError, ImportFormatError, InfeasibleFitError, LogSchemaError
from invopt.log import SCHEMA_VERSION, Log, LogMeta


def _meta(**changes) -> str:
    base = json.loads(LogMeta(robot="go2", joint_names=("a", "b")).to_json())
    base.update(changes)
    return json.dumps(base)


@pytest.mark.parametrize(("change", "match"), [
    ({"joint_names": 12}, r"'joint_names': expected a non-empty list of joint names, found 12"),
    ({"mass": "heavy"}, r"'mass': expected a mass > 0 kg or null, found \"heavy\""),
    ({"mass": -1.0}, r"'mass': expected a mass > 0 kg"),
    ({"controller_config": "x"}, r"'controller_config': expected an object"),
    ({"control_hz": 0}, r"'control_hz': expected a rate > 0 Hz"),
    ({"seed": 1.5}, r"'seed': expected an integer"),
    ({"commands_grf": "yes"}, r"'commands_grf': expected true or false"),
    ({"com_offset_body": [0, 0]}, r"'com_offset_body': expected a list of 3 numbers"),
    ({"extra": {"a": json.loads("[" * 70 + "]" * 70)}}, r"'extra' nests lists or objects "
                                                       "deeper than 64"),
])
def test_metadata_is_checked_on_read_naming_the_key(change, match):
    key = next(iter(change))
    with pytest.raises(LogSchemaError, match=match) as exc:
        LogMeta.from_json(_meta(**change))
    assert exc.value.column == key


def test_a_system_log_may_have_no_joints_and_no_feet_but_a_robot_log_may_not():
    meta = LogMeta.from_json(_meta(joint_names=[], feet=[], state_names=["x0", "x1"]))
    assert meta.feet == () and meta.state_names == ("x0", "x1")
    with pytest.raises(LogSchemaError, match=r"'feet': expected a non-empty list of foot"):
        LogMeta.from_json(_meta(feet=[]))
    with pytest.raises(LogSchemaError, match=r"'feet': expected a non-empty list of foot"):
        LogMeta.from_json(_meta(feet=[1, 2], state_names=["x0"]))


def test_metadata_nesting_and_schema_version():
    deep = _meta()[:-1] + ', "x": ' + "[" * 200000 + "]" * 200000 + "}"
    with pytest.raises(LogSchemaError, match="deeper than 64 levels"):
        LogMeta.from_json(deep)
    with pytest.raises(LogSchemaError, match=r"'schema_version': expected the integer 1, "
                                             r"found \"1\" \(str\)"):
        LogMeta.from_json(_meta(schema_version="1"))
    with pytest.raises(LogSchemaError, match=r"version 2 is not supported \(this invopt reads "
                                             r"version 1\)"):
        LogMeta.from_json(_meta(schema_version=2))
    assert LogMeta.from_json(_meta(schema_version=SCHEMA_VERSION)).joint_names == ("a", "b")


def test_text_in_columns_the_toolkit_reads_as_numbers_is_refused():
    from controllers.experiments.scenario import simulate_command

    log = simulate_command("mpc", duration=0.1).log
    frame = log.frame.copy()
    frame["ctrl.note"] = "free text is fine here"
    Log(frame, log.meta).validate()
    frame["ctrl.mpc.x0.z"] = ["1.0"] * (len(frame) - 1) + ["abc"]
    with pytest.raises(LogSchemaError, match=r"'ctrl.mpc.x0.z' holds text \('abc' at row 49\)"):
        Log(frame, log.meta).validate()


def test_no_force_variance_is_nothing_to_fit(tmp_path):
    from controllers.experiments.scenario import simulate_command
    from controllers.robots import load_robot
    from invopt.inverse.estimator import InverseLQR

    log = simulate_command("mpc", duration=0.6, vx=0.3).log
    frame = log.frame.copy()
    frame[[c for c in frame if c.startswith("grf.")]] = 0.0
    with pytest.raises(InfeasibleFitError, match=r"no force variance: nothing to fit; the log's "
                                                 r"stance ground-reaction forces \(grf\) are all "
                                                 "zero over its 300 samples"):
        InverseLQR(model="srb").fit(Log(frame, log.meta))
    stand = simulate_command("position", duration=0.4).log
    frame = stand.frame.copy()
    frame[[c for c in frame if c.startswith("tau.")]] = 7.0
    with pytest.raises(InfeasibleFitError, match=r"joint torques \(tau\) are constant"):
        InverseLQR(model="joint", pin_model=load_robot("go2").pin_model).fit(
            Log(frame, stand.meta))


@pytest.mark.parametrize(("template", "match"), [
    ("pos_{axis:>999999999}", r"unknown placeholder \{axis:>999999999\}"),
    ("pos_{0}", r"unknown placeholder \{0\}"),
    ("pos_{axis.__class__}", r"unknown placeholder \{axis.__class__\}"),
    ("pos_{axis", r"unmatched '\{'"),
    ("pos_{joint}", r"unknown placeholder \{joint\}; this field's placeholders: \{axis\}"),
])
def test_templates_substitute_only_documented_placeholders(tmp_path, template, match):
    from invopt.importers.mapping import fill_template, load_mapping

    path = tmp_path / "m.toml"
    path.write_text(f'[fields.base_pos]\ntemplate = "{template}"\n')
    start = time.perf_counter()
    with pytest.raises(ImportFormatError, match=match):
        load_mapping(path)
    assert time.perf_counter() - start < 5
    assert fill_template("{axis}{{x}}", axis="z") == "z{x}"
    with pytest.raises(ConfigError, match=r"unknown placeholder \{axis.__class__\}"):
        fill_template("{axis.__class__}", axis="z")  # never evaluated


@pytest.mark.parametrize(("text", "match"), [
    ("[fields.t]\ncolumns = ['t']\nunit = 'deg'\n", r"fields.t.unit 'deg' is not a unit of "
                                                     r"this field; expected one of si, s, ms"),
    ("[fields.q]\ntemplate = 'q.{joint}'\nunit = 'mm'\n", r"fields.q.unit 'mm'"),
    ("[fields.base_pos]\ncolumns = ['a', 'b', 'c']\nscale = 0.0\n", r"scale: expected a finite "
                                                                   "non-zero factor"),
    ("[hdf5]\ntimeout = 0.0\n", r"hdf5.timeout: expected a time limit in \(0, 3600\] s"),
    ("[hdf5]\ntimeout = -5.0\n", r"hdf5.timeout"),
    ("[hdf5]\ntimeout = 1e12\n", r"hdf5.timeout"),
])
def test_mapping_units_and_timeout_are_refused(tmp_path, text, match):
    from invopt.importers.mapping import load_mapping

    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(ImportFormatError, match=match):
        load_mapping(path)


def test_a_column_mapped_twice_is_refused(tmp_path):
    from invopt.importers import export_log, import_log
    from invopt.testing.trot import synthetic_trot

    log = synthetic_trot(n=100)
    csv = export_log(log, tmp_path / "x.csv", "csv")
    mapping = tmp_path / "m.toml"
    mapping.write_text("[fields.base_lin_vel]\ncolumns = ['t', 'base_lin_vel.y', "
                       "'base_lin_vel.z']\n")
    with pytest.raises(ImportFormatError, match=r"column 't' is mapped to both fields.t and "
                                                r"fields.base_lin_vel"):
        import_log(csv, mapping=mapping)
    mapping.write_text("[fields.q]\ntemplate = 'q.FR_hip_joint'\n")
    with pytest.raises(ImportFormatError, match="lacks {joint}"):
        import_log(csv, mapping=mapping)


@pytest.mark.parametrize(("content", "match"), [
    (b"\x89PNG\r\n\x1a\n\x00\x00binary", "is not text"),
    (b"x = " + b"[" * 5000 + b"]" * 5000, "too deeply"),
    (b"# " + b"x" * (2 << 20), "a TOML config file is a few kilobytes"),
])
def test_binary_nested_or_huge_toml_is_refused(tmp_path, content, match):
    from controllers.stack import LocomotionConfig
    from invopt.config import load_toml

    path = tmp_path / "c.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=match):
        load_toml(path, LocomotionConfig)


def test_run_limits_are_checked_before_allocation(go2, monkeypatch):
    import dataclasses

    from controllers.experiments.limits import check_config
    from controllers.experiments.registry import get_entry
    from controllers.sim import recorder
    from controllers.sim.config import SimConfig

    with pytest.raises(ConfigError, match=r"'duration': expected a positive number of seconds "
                                          r"up to 3600"):
        SimConfig(duration=1e9).check()
    with pytest.raises(ConfigError, match="'duration'"):
        SimConfig(duration=float("inf")).check()
    with pytest.raises(ConfigError, match=r"'seed': expected an integer in \[0, 2\*\*63 - 1\]"):
        SimConfig(seed=-1).check()
    entry = get_entry("mpc")
    base = entry.default_config(go2)
    for config, match in ((dataclasses.replace(base, control_hz=0.0),
                           r"'control_hz': expected a rate in \(0, 1000\]"),
                          (base.with_mpc(horizon=10**9), r"'horizon': expected 1 to 200 MPC st"),
                          (base.with_mpc(force_weight=-1.0), "force_weight: expected a positive")):
        with pytest.raises(ConfigError, match=match):
            entry.make(go2, config)
    check_config(base)
    monkeypatch.setattr(recorder, "_available_memory", lambda: 10**8)
    with pytest.raises(ConfigError, match=r"a run of 1800000 control ticks needs about .* GB "
                                          r".*0.1 GB of memory is available"):
        recorder.Recorder(1_800_000)


def test_sweep_points_are_all_validated_and_a_huge_grid_needs_max_points():
    from controllers.experiments.sweep import MAX_POINTS, sweep_points
    from invopt.errors import UnknownNameError

    with pytest.raises(ConfigError, match=r"sweep point 1 \(.*force_weight=-1e-05\): "
                                          r"force_weight: expected a positive number"):
        sweep_points("mpc", grid={"force_weight": [1e-5, -1e-5]})
    with pytest.raises(ConfigError, match="state_weights: expected 12 non-negative"):
        sweep_points("mpc", grid={"state_weights": [[1.0] * 12, [1.0, 2.0]]})
    with pytest.raises(ConfigError, match=r"sweep point 1 \(.*\): unknown gait 'hop'"):
        sweep_points("mpc", grid={"gait.name": ["trot", "hop"]})
    with pytest.raises(UnknownNameError, match="unknown gait 'hop'"):
        sweep_points("mpc", gaits=["trot", "hop"])
    with pytest.raises(ConfigError, match="command.vx: expected a finite number, found nan"):
        sweep_points("mpc", vx=[0.5, float("nan")])
    start = time.perf_counter()
    with pytest.raises(ConfigError, match=r"1000000 points \(1000 x 1000\), more than 10000; "
                                          "pass --max-points 1000000"):
        sweep_points("mpc", vx=list(range(1000)), grid={"mu": [0.4] * 1000})
    assert time.perf_counter() - start < 30 and MAX_POINTS == 10_000
    lines: list[str] = []
    points = sweep_points("mpc", vx=[0.1 * i for i in range(11)], grid={"mu": [0.3, 0.4] * 10},
                          max_points=300, progress=lines.append)
    assert len(points) == 220 and lines == ["sweep: validating 220 points ..."]


def test_kernel_cache_goes_to_the_user_cache_directory(tmp_path):
    """Not into the checkout's __pycache__: once per machine, keyed by module and source."""
    code = ("from controllers.leg_kernel import _clip01\n"
            "print(_clip01(2.0)); print(_clip01._cache._cache_path)\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True, cwd=tmp_path).stdout.split()
    assert out[0] == "1.0"
    assert Path(out[1]) == tmp_path / "cache" / "invopt" / "numba" / "controllers.leg_kernel"
    assert list(Path(out[1]).glob("leg_kernel._clip01-*.nbi"))
    assert list(Path(out[1]).glob("leg_kernel._clip01-*.nbc"))
