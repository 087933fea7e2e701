"""Sweeps: grid parsing and validation, rows against direct runs, known weights recovered
per point, executor independence (local pool and a loopback Dask cluster), tables, CLI."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pandas as pd
import pytest

from cli import main
from controllers.experiments.evaluation import trial_metrics
from controllers.experiments.registry import default_config
from controllers.experiments.scenario import simulate_command
from controllers.experiments.sweep import (
    parse_grid,
    parse_values,
    run_point,
    run_sweep,
    summary_lines,
    sweep_points,
    write_table,
)
from invopt.errors import ConfigError, OutputError, UnknownNameError
from invopt.parallel import DaskExecutor, ProcessExecutor

TIMING = ("real_time_factor", "wall_time", "compute_time_mean")  # differ between runs


def test_parse_values_reads_comma_lists():
    assert parse_values("0.5, 1.0,1.5", float, "--vx") == [0.5, 1.0, 1.5]
    assert parse_values("trot,bound", str, "--gait") == ["trot", "bound"]
    assert parse_values(None, float, "--vx") == [None]


@pytest.mark.parametrize("text", ["0.5,,1.0", "fast", ""])
def test_parse_values_refuses_bad_lists(text):
    with pytest.raises(ConfigError, match=r"--vx: expected comma-separated values such as "
                       r"0.5,1.0, found"):
        parse_values(text, float, "--vx")


def test_parse_grid_reads_toml_arrays():
    grid = parse_grid(["force_weight=[1e-5, 4e-5]", "swing.kp = [[1, 2, 3], [4, 5, 6]]"])
    assert grid == {"force_weight": [1e-5, 4e-5], "swing.kp": [[1, 2, 3], [4, 5, 6]]}


@pytest.mark.parametrize(("items", "match"), [
    (["force_weight"], r"expected KEY=\[v1, v2, ...\], found 'force_weight'"),
    (["=[1]"], r"expected KEY=\[v1, v2, ...\]"),
    (["a=[1]", "a=[2]"], "key 'a' given twice"),
    (["a=3"], r"expected a non-empty TOML array of values, found '3'"),
    (["a=[]"], "expected a non-empty TOML array"),
    (["a=[1,"], r"expected a TOML array such as \[1e-5, 4e-5\]"),
])
def test_parse_grid_refuses_bad_items(items, match):
    with pytest.raises(ConfigError, match=match):
        parse_grid(items)


def test_points_are_the_product_with_validated_configs(go2):
    points = sweep_points("mpc", vx=[0.5, 1.0], seeds=[0, 1, 2], duration=0.2,
                          grid={"force_weight": [1e-5, 2e-5], "swing.height": [0.07]})
    assert len(points) == 12
    assert [p.labels["point"] for p in points] == list(range(12))
    p = points[-1]
    assert (p.labels["vx"], p.labels["seed"], p.labels["force_weight"]) == (1.0, 2, 2e-5)
    assert p.config.mpc.force_weight == 2e-5 and p.config.swing.height == 0.07
    assert p.config.command.vx == 1.0 and p.sim.seed == 2 and p.sim.duration == 0.2
    assert p.labels["gait"] == default_config("mpc", go2).gait.name  # the effective gait


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"grid": {"swing.kpp": [[1.0, 1.0, 1.0]]}}, ConfigError, "unknown config key 'swing.kpp'"),
    ({"grid": {"force_weight": ["high"]}}, ConfigError, "force_weight"),
    ({"terrains": ["moon"]}, UnknownNameError, "moon"),
    ({"gaits": ["hop"]}, UnknownNameError, "hop"),
    ({"fit": "joint"}, ConfigError, "--fit: expected none, srb or mpc, found 'joint'"),
])
def test_bad_points_fail_before_anything_runs(kwargs, error, match):
    with pytest.raises(error, match=match):
        sweep_points("mpc", **kwargs)


def test_a_command_for_a_controller_without_one_is_refused():
    with pytest.raises(ConfigError, match="takes no locomotion command, found --vx"):
        sweep_points("position", vx=[0.5])


def test_rows_equal_direct_runs_of_the_same_scenario(go2):
    points = sweep_points("mpc", vx=[0.4, 0.8], duration=0.4)
    rows = run_sweep(points)
    names = ("vel_err_mean", "vel_err_max", "height_err_mean", "height_err_max", "tilt_mean",
             "tilt_max", "distance")
    for row, vx in zip(rows, (0.4, 0.8), strict=True):
        direct = simulate_command("mpc", duration=0.4, vx=vx)
        cfg = default_config("mpc", go2)
        cfg = dataclasses.replace(cfg, command=dataclasses.replace(cfg.command, vx=vx))
        expected = trial_metrics(direct.log, go2, cfg, None, 1.0)
        assert [row[n] for n in names] == list(expected)
        assert row["survived"] and row["fall_time"] is None and "error" not in row


def test_each_point_recovers_its_own_force_weight(go2):
    weights = np.asarray(default_config("mpc", go2).mpc.state_weights)
    rows = run_sweep(sweep_points("mpc", vx=[0.5], duration=1.0, fit="mpc",
                                  grid={"force_weight": [1e-5, 4e-5]}))
    for row, alpha in zip(rows, (1e-5, 4e-5), strict=True):
        assert row["fit.explained"] and row["fit.r2"] > 0.999
        assert row["fit.w.force"] == pytest.approx(alpha / weights.sum(), rel=1e-6)
        assert row["fit.w.z"] == pytest.approx(weights[5] / weights.sum(), rel=1e-6)


@pytest.mark.slow
def test_the_table_does_not_depend_on_the_executor():
    import distributed

    points = sweep_points("mpc", vx=[0.3, 0.6], seeds=[0, 1], duration=0.3)
    base = run_sweep(points)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        others = [run_sweep(points, ProcessExecutor(2)),
                  run_sweep(points, DaskExecutor(cluster.scheduler_address))]
    strip = [{k: v for k, v in r.items() if k not in TIMING} for r in base]
    for rows in others:
        assert [{k: v for k, v in r.items() if k not in TIMING} for r in rows] == strip


def test_a_failing_point_keeps_its_row():
    point = sweep_points("mpc", vx=[0.5], duration=0.1)[0]
    row = run_point(dataclasses.replace(point, terrain="moon"))  # past the validation
    assert row["vx"] == 0.5 and row["error"].startswith("UnknownNameError: ")
    assert "survived" not in row
    assert "moon" in summary_lines([row])[1]


def test_a_failing_fit_keeps_the_run(go2):
    row = run_sweep(sweep_points("mpc", vx=[0.5], duration=0.2, fit="srb"))[0]
    assert row["survived"] and row["fit.error"].startswith("InfeasibleFitError: ")
    assert "fit: InfeasibleFitError" in summary_lines([row])[1]


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_tables_round_trip(tmp_path, suffix):
    rows = [{"point": 0, "vx": 0.5, "survived": True, "error": None},
            {"point": 1, "vx": 1.0, "survived": False, "error": "X"}]
    path = write_table(rows, tmp_path / f"t{suffix}")
    read = pd.read_parquet(path) if suffix == ".parquet" else pd.read_csv(path)
    assert read["vx"].tolist() == [0.5, 1.0] and read["survived"].tolist() == [True, False]


def test_a_table_that_cannot_be_written_leaves_nothing(tmp_path):
    with pytest.raises(ConfigError, match=r"--out: expected a .parquet or .csv table"):
        write_table([{"a": 1}], tmp_path / "t.txt")
    with pytest.raises(OutputError, match=r"t.parquet: cannot write the table as Parquet: "
                                          r"\(?'?Could not convert.*write it as CSV instead"):
        write_table([{"a": object()}], tmp_path / "t.parquet")
    assert list(tmp_path.iterdir()) == []


def test_cli_sweep_writes_table_logs_and_summary(tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    rc = main(["sweep", "--controller", "mpc", "--vx", "0.5,1.0", "--duration", "0.2",
               "--grid", "force_weight=[1e-5]", "--logs", str(tmp_path / "logs"),
               "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0 and "[2/2] points done" in captured.err
    table = pd.read_csv(out)
    assert table["vx"].tolist() == [0.5, 1.0] and table["force_weight"].tolist() == [1e-5] * 2
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == [
        "point_0000.parquet", "point_0001.parquet"]
    assert "vel_err_mean" in captured.out and f"table written to {out}" in captured.out
    assert math.isfinite(table["vel_err_mean"].iloc[1])


@pytest.mark.parametrize(("argv", "match"), [
    (["--out", "t.txt"], "expected a .parquet or .csv table"),
    (["--workers", "0", "--out", "t.csv"], "--workers: expected an integer >= 1"),
    (["--grid", "force_weight", "--out", "t.csv"], r"expected KEY=\[v1, v2, ...\]"),
    (["--vx", "a", "--out", "t.csv"], "--vx: expected comma-separated values"),
])
def test_cli_sweep_errors_are_one_line_and_write_nothing(tmp_path, capsys, monkeypatch, argv,
                                                         match):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--controller", "mpc", "--duration", "0.1", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("invopt sweep: error: ") and len(err.strip().splitlines()) == 1
    assert re.search(match, err)
    assert list(tmp_path.iterdir()) == []
