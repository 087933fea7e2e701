"""Hostile inputs through the command line: one line naming the fault, no traceback,
refused before any allocation or run."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import error_line, invopt


@pytest.fixture(scope="module")
def mpc_log(tmp_path_factory) -> Path:
    from controllers.experiments.scenario import simulate_command

    d = tmp_path_factory.mktemp("mpc")
    return simulate_command("mpc", duration=0.6, vx=0.3).log.write(d / "m.parquet")


@pytest.fixture(scope="module")
def csv_log(tmp_path_factory) -> Path:
    from controllers.experiments.scenario import simulate_command
    from invopt.importers import export_log

    log = simulate_command("position", duration=0.2).log
    return export_log(log, tmp_path_factory.mktemp("csv") / "x.csv", "csv")


def rewrite(src: Path, dst: Path, meta_text: str | None = None, columns=None, **changes) -> Path:
    """A copy of the log ``src`` with metadata keys changed (or the metadata text
    replaced) and columns replaced (name -> pyarrow array)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(src)
    meta = json.loads(table.schema.metadata[b"invopt"])
    meta.update(changes)
    for name, values in (columns or {}).items():
        i = table.schema.get_field_index(name)
        table = table.set_column(i, pa.field(name, values.type), values)
    text = meta_text if meta_text is not None else json.dumps(meta)
    pq.write_table(table.replace_schema_metadata({b"invopt": text.encode()}), dst)
    return dst


@pytest.mark.parametrize(("change", "key"), [
    ({"joint_names": 12}, "'joint_names'"), ({"mass": "heavy"}, "'mass'"),
    ({"controller_config": "x"}, "'controller_config'"), ({"feet": [1, 2]}, "'feet'"),
    ({"inertia_body": [1, 2]}, "'inertia_body'"), ({"fall": "yes"}, "'fall'"),
])
def test_metadata_of_the_wrong_type_is_named_in_one_line(mpc_log, tmp_path, change, key):
    bad = rewrite(mpc_log, tmp_path / "bad.parquet", **change)
    for args in (("fit", bad, "--out", tmp_path / "f.json"),
                 ("score", "--log", bad, "--trials", "none", "--out", tmp_path / "s")):
        res = invopt(*args)
        assert "expected" in error_line(res, "log metadata", key)
        assert "[2/6]" not in res.stderr


def test_deeply_nested_metadata_and_schema_version_text(mpc_log, tmp_path):
    import pyarrow.parquet as pq

    text = pq.read_schema(mpc_log).metadata[b"invopt"].decode()
    deep = rewrite(mpc_log, tmp_path / "deep.parquet",
                   meta_text=text[:-1] + ', "deep": ' + "[" * 100000 + "]" * 100000 + "}")
    error_line(invopt("fit", deep, "--out", tmp_path / "f.json"), "deeper than 64 levels")
    version = rewrite(mpc_log, tmp_path / "v.parquet", schema_version="1")
    line = error_line(invopt("fit", version, "--out", tmp_path / "f.json"), "schema_version")
    assert 'expected the integer 1, found "1"' in line and "version 1 is not" not in line


@pytest.mark.slow
def test_a_log_of_an_unknown_robot_is_scored_without_its_body(mpc_log, tmp_path):
    other = rewrite(mpc_log, tmp_path / "spot.parquet", robot="spot", controller="unknown")
    res = invopt("score", "--log", other, "--trials", "none", "--out", tmp_path / "s")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "urdf=PATH" not in res.stderr + res.stdout
    assert (tmp_path / "s" / "recording.rrd").stat().st_size > 0


def test_text_in_a_numeric_column_is_named(mpc_log, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    n = pq.read_metadata(mpc_log).num_rows
    bad = rewrite(mpc_log, tmp_path / "s.parquet",
                  columns={"ctrl.mpc.x0.z": pa.array(["abc"] * n)})
    for args in (("fit", bad, "--out", tmp_path / "f.json"),
                 ("fit", bad, "--model", "mpc", "--out", tmp_path / "f.json")):
        error_line(invopt(*args), "'ctrl.mpc.x0.z'", "numbers are expected")


def test_all_forces_zero_is_no_force_variance(mpc_log, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = [c for c in pq.read_schema(mpc_log).names if c.startswith("grf.")]
    n = pq.read_metadata(mpc_log).num_rows
    zero = rewrite(mpc_log, tmp_path / "z.parquet",
                   columns={c: pa.array(np.zeros(n)) for c in names})
    error_line(invopt("fit", zero, "--out", tmp_path / "f.json"),
               "no force variance: nothing to fit")
    assert not (tmp_path / "f.json").exists()


@pytest.mark.parametrize(("template", "found"), [
    ("pos_{axis:>999999999}", "unknown placeholder {axis:>999999999}"),
    ("pos_{0}", "unknown placeholder {0}"), ("pos_{foo}", "unknown placeholder {foo}"),
    ("pos_{axis", "unmatched '{'"), ("pos_{axis.__class__}", "{axis.__class__}"),
    ("pos", "lacks {axis}"),
])
def test_mapping_templates_take_only_the_documented_placeholders(csv_log, tmp_path, template,
                                                                 found):
    mapping = tmp_path / "m.toml"
    mapping.write_text(f'[fields.base_pos]\ntemplate = "{template}"\n')
    start = time.perf_counter()
    res = invopt("import", csv_log, "--format", "csv", "--mapping", mapping,
                 "--out", tmp_path / "o.parquet")
    assert found in error_line(res, "fields.base_pos")
    assert time.perf_counter() - start < 60 and len(res.stderr) < 2000  # no 2 GB line


def test_duplicate_columns_time_reuse_units_and_hdf5_timeout_are_refused(csv_log, tmp_path):
    csv = csv_log
    cases = {
        "[fields.base_pos]\ncolumns = ['base_pos.x', 'base_pos.x', 'base_pos.z']\n":
            "twice in fields.base_pos",
        "[fields.base_pos]\ncolumns = ['t', 'base_pos.y', 'base_pos.z']\n":
            "to both fields.t and fields.base_pos",
        "[fields.t]\ncolumns = ['t']\nunit = 'deg'\n": "fields.t.unit 'deg' is not a unit",
        "[hdf5]\ntimeout = 0.0\n": "hdf5.timeout",
        "[hdf5]\ntimeout = 1e300\n": "hdf5.timeout",
    }
    for text, found in cases.items():
        mapping = tmp_path / "m.toml"
        mapping.write_text(text)
        res = invopt("import", csv, "--mapping", mapping, "--out", tmp_path / "o.parquet")
        error_line(res, found)
        assert not (tmp_path / "o.parquet").exists()


@pytest.mark.parametrize(("args", "config", "found"), [
    (("--duration", "1e9"), None, "up to 3600"),
    (("--duration", "inf"), None, "expected a positive number of seconds"),
    (("--seed", "-1"), None, "expected an integer >= 0"),
    ((), "control_hz = 0.0\n", "'control_hz'"),
    ((), "horizon = 1000000000\n", "'horizon': expected 1 to 200"),
    ((), b"\x00\xff\xfe binary", "is not text"),
    ((), "x = " + "[" * 5000 + "]" * 5000 + "\n", "too deeply"),
])
def test_huge_values_are_refused_up_front(tmp_path, args, config, found):
    extra = ()
    if config is not None:
        path = tmp_path / "c.toml"
        path.write_bytes(config if isinstance(config, bytes) else config.encode())
        extra = ("--config", path)
    res = invopt("simulate", "--controller", "mpc", *args, *extra,
                 "--out", tmp_path / "o.parquet", timeout=120)
    error_line(res, found)
    assert not (tmp_path / "o.parquet").exists()


@pytest.mark.parametrize(("args", "found"), [
    (("--grid", "force_weight=[1e-5, -1e-5]"), "sweep point 1"),
    (("--gait", "trot,hop"), "unknown gait 'hop'"),
    (("--grid", "gait.name=['trot', 'hop']"), "unknown gait 'hop'"),
    (("--grid", "state_weights=[[1, 2, 3]]"), "state_weights: expected 12"),
    (("--vx", "0.5,nan"), "command.vx: expected a finite number"),
])
def test_sweep_validates_every_point_before_the_first_run(tmp_path, args, found):
    res = invopt("sweep", "--controller", "mpc", "--duration", "0.3", *args,
                 "--out", tmp_path / "t.parquet")
    error_line(res, found)
    assert "points done" not in res.stderr and not (tmp_path / "t.parquet").exists()


def test_a_huge_sweep_asks_for_max_points_at_once(tmp_path):
    values = ",".join(str(0.001 * i) for i in range(1000))
    res = invopt("sweep", "--controller", "mpc", "--vx", values,
                 "--grid", f"force_weight=[{', '.join(str(1e-5 + i * 1e-8) for i in range(1000))}]",
                 "--out", tmp_path / "t.parquet", timeout=120)
    assert "pass --max-points 1000000" in error_line(res, "1000000 points (1000 x 1000)")
