"""The Log schema: construction, validation, atomic and bit-exact Parquet I/O."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from invopt.errors import LogSchemaError
from invopt.log import Log, LogMeta, field_columns, iter_batches, read_meta

JOINTS = tuple(
    f"{leg}_{j}_joint" for leg in ("FR", "FL", "RR", "RL") for j in ("hip", "thigh", "calf")
)


def make_log(n: int = 200, seed: int = 0, **meta_kwargs) -> Log:
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    meta = LogMeta(
        robot="go2",
        joint_names=JOINTS,
        controller="test",
        controller_config={"kp": 80.0, "gains": [1.0, 2.0]},
        seed=seed,
        mass=15.0,
        **meta_kwargs,
    )
    fields = {
        "t": np.arange(n) * 0.002,
        "base_pos": rng.normal(size=(n, 3)),
        "base_quat": quat,
        "base_lin_vel": rng.normal(size=(n, 3)),
        "base_ang_vel": rng.normal(size=(n, 3)),
        "q": rng.normal(size=(n, 12)),
        "dq": rng.normal(size=(n, 12)),
        "tau": rng.normal(size=(n, 12)),
        "foot_pos": rng.normal(size=(n, 4, 3)),
        "contact": rng.random((n, 4)) > 0.5,
        "grf": rng.normal(size=(n, 4, 3)),
    }
    return Log.from_arrays(meta, fields, extra={"ctrl.mpc.solve_time": rng.random(n)})


def test_field_columns_follow_metadata_names():
    meta = LogMeta(robot="x", joint_names=("a", "b"), feet=("L", "R"))
    assert field_columns("q", meta) == ["q.a", "q.b"]
    assert field_columns("contact", meta) == ["contact.L", "contact.R"]
    assert field_columns("grf", meta)[:3] == ["grf.L.x", "grf.L.y", "grf.L.z"]
    assert field_columns("base_quat", meta) == [f"base_quat.{a}" for a in "wxyz"]


def test_field_arrays_come_back_with_their_shapes():
    log = make_log(50)
    assert log.field("grf").shape == (50, 4, 3)
    assert log.field("q").shape == (50, 12)
    assert log.field("t").shape == (50,)
    assert log.field("contact").dtype == bool
    assert log.has("grf") and not log.has("com_pos")


def test_parquet_round_trip_is_bit_exact(tmp_path: Path):
    log = make_log().validate()
    path = log.write(tmp_path / "run.parquet")
    back = Log.read(path)
    assert back.equals(log)
    np.testing.assert_array_equal(back.field("grf"), log.field("grf"))
    assert read_meta(path) == log.meta


def test_written_file_has_the_usual_permissions(tmp_path: Path):
    umask = os.umask(0o022)
    try:
        path = make_log().write(tmp_path / "run.parquet")
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644


def test_iter_batches_streams_all_rows(tmp_path: Path):
    log = make_log(1000)
    path = log.write(tmp_path / "run.parquet")
    chunks = list(iter_batches(path, columns=["t", "q.FR_hip_joint"], batch_size=300))
    assert [len(c) for c in chunks] == [300, 300, 300, 100]
    np.testing.assert_array_equal(np.concatenate([c["t"].to_numpy() for c in chunks]), log.t)


def test_interrupted_write_leaves_no_file(tmp_path: Path, monkeypatch):
    import pyarrow.parquet as pq

    log = make_log()

    def broken_write(table, where, **kwargs):
        with open(where, "wb") as fh:
            fh.write(b"PAR1 half a file")
        raise KeyboardInterrupt  # the user pressed Ctrl-C mid-write

    monkeypatch.setattr(pq, "write_table", broken_write)
    target = tmp_path / "run.parquet"
    with pytest.raises(KeyboardInterrupt):
        log.write(target)
    assert not target.exists()
    assert os.listdir(tmp_path) == []


def test_interrupted_overwrite_keeps_the_old_file(tmp_path: Path, monkeypatch):
    import pyarrow.parquet as pq

    target = make_log(seed=1).write(tmp_path / "run.parquet")
    before = target.read_bytes()

    def broken_write(table, where, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", broken_write)
    with pytest.raises(OSError, match="disk full"):
        make_log(seed=2).write(target)
    assert target.read_bytes() == before


def test_missing_required_column_is_named():
    log = make_log()
    log.frame = log.frame.drop(columns=["dq.FL_calf_joint"])
    with pytest.raises(LogSchemaError, match=r"lacks required column 'dq\.FL_calf_joint'") as exc:
        log.validate()
    assert exc.value.column == "dq.FL_calf_joint"


def test_nan_and_inf_are_rejected_with_row():
    log = make_log()
    log.frame.loc[17, "grf.HL.z"] = np.nan
    with pytest.raises(LogSchemaError, match=r"'grf\.HL\.z' has a non-finite value .* row 17"):
        log.validate()
    log = make_log()
    log.frame.loc[3, "ctrl.mpc.solve_time"] = np.inf
    with pytest.raises(LogSchemaError, match=r"ctrl\.mpc\.solve_time"):
        log.validate()


def test_time_must_increase():
    log = make_log()
    log.frame.loc[10, "t"] = log.frame.loc[9, "t"]
    with pytest.raises(LogSchemaError, match=r"'t' is not strictly increasing at row 10"):
        log.validate()


def test_wrong_array_width_names_the_field():
    log = make_log(10)
    fields = {name: log.field(name) for name in ("t", "q")}
    fields["q"] = fields["q"][:, :11]
    with pytest.raises(
        LogSchemaError, match=r"field 'q': expected shape \(N, 12\).*found \(10, 11\)"
    ):
        Log.from_arrays(log.meta, fields)


def test_unequal_lengths_and_unknown_fields_are_rejected():
    meta = make_log(5).meta
    with pytest.raises(LogSchemaError, match="has 4 rows, other fields have 5"):
        Log.from_arrays(meta, {"t": np.arange(5.0), "base_pos": np.zeros((4, 3))})
    with pytest.raises(LogSchemaError, match=r"unknown log field 'mpc_plan'.*ctrl\."):
        Log.from_arrays(meta, {"mpc_plan": np.zeros(5)})
    with pytest.raises(LogSchemaError, match=r"extra column 'ctrl\.x': expected shape \(5,\)"):
        Log.from_arrays(meta, {"t": np.arange(5.0)}, extra={"ctrl.x": np.zeros(4)})


def test_unprefixed_unknown_column_is_rejected():
    log = make_log()
    log.frame["solve_time"] = 0.0
    with pytest.raises(LogSchemaError, match=r"unknown column 'solve_time'.*prefix"):
        log.validate()


def test_non_unit_quaternion_is_rejected():
    log = make_log()
    log.frame.loc[5, "base_quat.w"] += 0.5
    with pytest.raises(LogSchemaError, match=r"not a unit quaternion at row 5.*\(w, x, y, z\)"):
        log.validate()


def test_non_numeric_column_is_rejected():
    log = make_log()
    log.frame["q.FR_hip_joint"] = "zero"
    with pytest.raises(LogSchemaError, match=r"'q\.FR_hip_joint' has dtype"):
        log.validate()


def test_empty_log_and_duplicate_joints_are_rejected():
    log = make_log()
    empty = Log(log.frame.iloc[:0], log.meta)
    with pytest.raises(LogSchemaError, match="no rows"):
        empty.validate()
    dup = Log(log.frame, LogMeta(robot="go2", joint_names=("a", "a")))
    with pytest.raises(LogSchemaError, match="duplicates"):
        dup.validate()


def test_reading_foreign_or_missing_files_is_a_schema_error(tmp_path: Path):
    import pandas as pd

    with pytest.raises(LogSchemaError, match="does not exist"):
        Log.read(tmp_path / "nope.parquet")
    (tmp_path / "junk.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(LogSchemaError, match="cannot read .* as Parquet"):
        Log.read(tmp_path / "junk.parquet")
    pd.DataFrame({"a": [1.0]}).to_parquet(tmp_path / "plain.parquet")
    with pytest.raises(LogSchemaError, match="no invopt metadata.*invopt import"):
        Log.read(tmp_path / "plain.parquet")


def test_metadata_json_errors():
    with pytest.raises(LogSchemaError, match="not valid JSON"):
        LogMeta.from_json(b"{")
    with pytest.raises(LogSchemaError, match="lacks 'joint_names'"):
        LogMeta.from_json(b'{"robot": "go2"}')
    with pytest.raises(LogSchemaError, match="schema version 99"):
        LogMeta.from_json(b'{"robot": "go2", "joint_names": [], "schema_version": 99}')
    meta = LogMeta.from_json(b'{"robot": "go2", "joint_names": ["a"], "vendor_note": 1}')
    assert meta.extra == {"vendor_note": 1} and meta.joint_names == ("a",)
