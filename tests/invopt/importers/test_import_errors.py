"""Bad input, for each format: empty and truncated files, bit flips, wrong message
types, missing topics/channels/datasets, mismatched joint names. Each gives an
ImportFormatError naming the file, the fault and a fix; the CLI prints it without
a traceback and leaves no output file."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

import cli
from invopt.errors import ImportFormatError, UnknownNameError
from invopt.importers import export_log, import_log
from invopt.log import Log


def _renamed(log: Log, old: str, new: str) -> Log:
    names = tuple(new if n == old else n for n in log.meta.joint_names)
    frame = log.frame.rename(columns=lambda c: c.replace(old, new))
    return Log(frame, dataclasses.replace(log.meta, joint_names=names))


def _cut(path, keep: float = 0.6) -> None:
    """Keep a fraction of the file, off any record boundary (7 bytes short of it)."""
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep) - 7])


def _flip(path, offset: int, mask: int = 0xFF) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= mask
    path.write_bytes(bytes(data))


# ---------------------------------------------------------------------------- empty files
@pytest.mark.parametrize("fmt", ["auto", "csv", "parquet", "rosbag", "lcm", "hdf5"])
def test_empty_file(tmp_path, fmt):
    path = tmp_path / "empty.log"
    path.write_bytes(b"")
    with pytest.raises(ImportFormatError, match=r"empty\.log.*(empty|no rows|cannot read)"):
        import_log(path, format=fmt)


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(ImportFormatError, match="does not exist"):
        import_log(tmp_path / "nope.csv")
    (tmp_path / "a.csv").write_text("t\n0\n")
    with pytest.raises(UnknownNameError, match="unknown import format 'xls'"):
        import_log(tmp_path / "a.csv", format="xls")


# ---------------------------------------------------------------------------- CSV / Parquet
def test_csv_truncated_mid_row(trot, tmp_path):
    path = export_log(trot, tmp_path / "log.csv", "csv")
    text = path.read_text()
    path.write_text(text[: len(text) - len(text.splitlines()[-1]) // 2 - 1])
    with pytest.raises(ImportFormatError, match=r"log\.csv.*(truncated|non-finite|not numeric)"):
        import_log(path)


def test_csv_bit_flip_makes_a_non_numeric_column(trot, tmp_path):
    path = export_log(trot, tmp_path / "log.csv", "csv")
    lines = path.read_text().splitlines()
    lines[5] = "x" + lines[5][1:]  # 't' of row 4 becomes text
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ImportFormatError, match=r"log\.csv.*column 't'.*not numeric"):
        import_log(path)


def test_csv_missing_mapped_column(trot, tmp_path):
    path = export_log(trot, tmp_path / "log.csv", "csv")
    mapping = tmp_path / "m.toml"
    mapping.write_text('[fields.tau]\ntemplate = "torque_{joint}"\n')
    with pytest.raises(ImportFormatError, match=r"log\.csv.*field 'tau'.*torque_FR_hip_joint"):
        import_log(path, mapping=mapping)


def test_csv_without_required_field(trot, tmp_path):
    log = Log(trot.frame.drop(columns=trot.columns("tau")), trot.meta)
    path = tmp_path / "log.csv"
    log.frame.to_csv(path, index=False)
    with pytest.raises(ImportFormatError, match=r"log\.csv.*no tau; map it"):
        import_log(path)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_tabular_mismatched_joint_names(trot, tmp_path, fmt):
    path = export_log(_renamed(trot, "FR_hip_joint", "FR_abad"), tmp_path / f"log.{fmt}", fmt)
    with pytest.raises(ImportFormatError, match=r"missing \['FR_hip_joint'\].*\['FR_abad'\]"):
        import_log(path, robot="go2")


def test_parquet_truncated_and_bit_flipped(trot, tmp_path):
    path = export_log(trot, tmp_path / "log.parquet", "parquet")
    good = path.read_bytes()
    _cut(path)
    with pytest.raises(ImportFormatError, match=r"log\.parquet: cannot read as PARQUET"):
        import_log(path, format="parquet")
    path.write_bytes(good)
    _flip(path, len(good) - 6)  # footer length
    with pytest.raises(ImportFormatError, match=r"log\.parquet: cannot read as PARQUET"):
        import_log(path)


def test_foot_positions_need_a_robot(trot, tmp_path):
    log = Log(trot.frame.drop(columns=trot.columns("foot_pos")), trot.meta)
    path = export_log(log, tmp_path / "log.parquet", "parquet")
    with pytest.raises(ImportFormatError, match="no foot positions.*--robot"):
        import_log(path)
    back = import_log(path, robot="go2")  # recomputed by forward kinematics
    np.testing.assert_allclose(back.field("foot_pos"), trot.field("foot_pos"), atol=1e-12)


# ---------------------------------------------------------------------------- ROS bags
@pytest.fixture()
def mcap(trot, tmp_path):
    return export_log(trot, tmp_path / "bag", "rosbag", storage="mcap")


def test_rosbag_missing_topic_lists_the_topics(mcap, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[ros]\nimu = "/imu/data"\n')
    with pytest.raises(ImportFormatError, match=r"no topic '/imu/data'.*topics: /FL_foot/contact"):
        import_log(mcap, mapping=mapping)


def test_rosbag_wrong_message_type(mcap, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[ros]\nodometry = "/joint_states"\n')
    with pytest.raises(ImportFormatError, match="carries sensor_msgs/msg/JointState, expected nav"):
        import_log(mcap, mapping=mapping)


def test_rosbag_mismatched_joint_names(trot, tmp_path):
    path = export_log(_renamed(trot, "RL_calf_joint", "RL_knee"), tmp_path / "b.bag", "rosbag",
                      storage="ros1")  # fmt: skip
    with pytest.raises(ImportFormatError, match=r"b\.bag.*missing \['RL_calf_joint'\]"):
        import_log(path, robot="go2")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3", "ros1"])
def test_rosbag_truncated(trot, tmp_path, storage):
    path = export_log(trot, tmp_path / ("b.bag" if storage == "ros1" else "b"), "rosbag",
                      storage=storage)  # fmt: skip
    data = path if storage == "ros1" else next(p for p in path.iterdir() if p.suffix != ".yaml")
    _cut(data, 0.5)
    with pytest.raises(ImportFormatError, match=r"cannot read the bag.*corrupt or truncated"):
        import_log(path)


def test_rosbag_bit_flip_in_the_header(trot, tmp_path):
    path = export_log(trot, tmp_path / "b.bag", "rosbag", storage="ros1")
    _flip(path, 3)  # '#ROSBAG' -> not a bag
    with pytest.raises(ImportFormatError, match=r"b\.bag is not a ROS bag"):
        import_log(path, format="rosbag")


def test_rosbag_single_storage_file_with_a_misleading_name(mcap, tmp_path):
    """Detection by content: an .mcap file renamed .dat still imports."""
    target = tmp_path / "renamed.dat"
    shutil.copy(next(mcap.glob("*.mcap")), target)
    mapping = tmp_path / "m.toml"
    mapping.write_text("")
    assert len(import_log(target, robot="go2")) > 0


# ---------------------------------------------------------------------------- LCM
@pytest.fixture()
def lcmlog(trot, tmp_path):
    return export_log(trot, tmp_path / "run.lcmlog", "lcm")


def test_lcm_truncated(lcmlog):
    _cut(lcmlog, 0.55)
    with pytest.raises(ImportFormatError, match=r"run\.lcmlog: truncated LCM log.*truncate -s"):
        import_log(lcmlog)


def _leg_event(path) -> int:
    """Byte offset of the channel name of the first leg_control_data event."""
    return path.read_bytes().index(b"leg_control_data")


def test_lcm_bit_flip_in_a_sync_word(lcmlog):
    _flip(lcmlog, _leg_event(lcmlog) + len("leg_control_data") + 248 + 1)  # next event
    with pytest.raises(ImportFormatError, match=r"run\.lcmlog is corrupt: expected the sync"):
        import_log(lcmlog)


def test_lcm_bit_flip_in_a_fingerprint_is_a_wrong_type(lcmlog):
    _flip(lcmlog, _leg_event(lcmlog) + len("leg_control_data"), 0x01)
    with pytest.raises(ImportFormatError, match=r"'leg_control_data' does not carry leg_control"):
        import_log(lcmlog)


def test_lcm_wrong_message_type_on_a_channel(lcmlog, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[lcm]\nleg_control_data = "state_estimator"\n')
    with pytest.raises(ImportFormatError, match=r"found fingerprints 0x86530874c8755cb7"):
        import_log(lcmlog, mapping=mapping)


def test_lcm_missing_channel(lcmlog, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[lcm]\nstate_estimator = "se"\n')
    with pytest.raises(ImportFormatError, match=r"no channel 'se'.*leg_control_data"):
        import_log(lcmlog, mapping=mapping)


def test_lcm_mismatched_joint_names(lcmlog, tmp_path):
    mapping = tmp_path / "m.toml"
    names = ", ".join(f'"j{i}"' for i in range(12))
    mapping.write_text(f"[joints]\nnames = [{names}]\n")
    with pytest.raises(ImportFormatError, match=r"missing \['FR_hip_joint'.*'j0'"):
        import_log(lcmlog, mapping=mapping, robot="go2")


def test_lcm_not_an_event_log(tmp_path):
    path = tmp_path / "x.lcmlog"
    path.write_bytes(b"\x00" * 64)
    with pytest.raises(ImportFormatError, match="is not an LCM event log"):
        import_log(path, format="lcm")


# ---------------------------------------------------------------------------- HDF5
@pytest.fixture()
def minari(trot, tmp_path):
    return export_log(trot, tmp_path / "ds.h5", "hdf5", layout="minari")


def test_hdf5_truncated_and_superblock_flip(minari):
    good = minari.read_bytes()
    _cut(minari)
    with pytest.raises(ImportFormatError, match=r"ds\.h5: cannot read the HDF5 file"):
        import_log(minari)
    minari.write_bytes(good)
    _flip(minari, 9)  # superblock version
    with pytest.raises(ImportFormatError, match=r"ds\.h5: cannot read the HDF5 file"):
        import_log(minari, format="hdf5")


def test_hdf5_missing_dataset(minari, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[fields.tau]\ndataset = "infos/torque"\n')
    with pytest.raises(ImportFormatError, match=r"dataset 'infos/torque' of field 'tau' is miss"):
        import_log(minari, mapping=mapping)


def test_hdf5_wrong_layout_and_episode(minari, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[hdf5]\nepisode = "episode_7"\n')
    with pytest.raises(ImportFormatError, match=r"no minari episode 'episode_7'"):
        import_log(minari, mapping=mapping)
    mapping.write_text('[hdf5]\nlayout = "d4rl"\n')
    with pytest.raises(ImportFormatError, match=r"ds\.h5"):
        import_log(minari, mapping=mapping)


def test_hdf5_too_few_columns(minari, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[fields.grf]\ndataset = "observations"\nstart = 60\n')
    with pytest.raises(ImportFormatError, match=r"has 65 columns; field 'grf' needs columns 60"):
        import_log(minari, mapping=mapping)


def test_hdf5_mismatched_joint_names(trot, tmp_path):
    path = export_log(_renamed(trot, "FL_hip_joint", "FL_abad"), tmp_path / "d.hdf5", "hdf5",
                      layout="isaaclab")  # fmt: skip
    with pytest.raises(ImportFormatError, match=r"d\.hdf5.*missing \['FL_hip_joint'\]"):
        import_log(path, robot="go2")


def test_hdf5_without_time_needs_dt(trot, tmp_path):
    import h5py

    path = export_log(trot, tmp_path / "d.hdf5", "hdf5", layout="d4rl")
    with h5py.File(path, "a") as h5:
        del h5["infos/time"]
    with pytest.raises(ImportFormatError, match=r"no time dataset.*set \[hdf5\] dt"):
        import_log(path)
    mapping = tmp_path / "m.toml"
    mapping.write_text("[hdf5]\ndt = 0.002\n")
    np.testing.assert_allclose(import_log(path, mapping=mapping).t, np.arange(len(trot)) * 0.002)


# ---------------------------------------------------------------------------- CLI
@pytest.mark.parametrize("name", ["run.lcmlog", "log.csv", "ds.h5", "b.bag", "log.parquet"])
def test_cli_reports_without_traceback_and_writes_nothing(trot, tmp_path, capsys, name):
    fmt = {"lcmlog": "lcm", "csv": "csv", "h5": "hdf5", "bag": "rosbag", "parquet": "parquet"}
    options = {"storage": "ros1"} if name.endswith(".bag") else {}
    path = export_log(trot, tmp_path / name, fmt[name.rsplit(".", 1)[1]], **options)
    _cut(path, 0.55)
    out = tmp_path / "out" / "log.parquet"
    status = cli.main(["import", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 2
    assert err.startswith("invopt import: error: ") and name in err
    assert "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob("out/.*"))


def test_cli_imports_a_sample(samples, tmp_path, capsys):
    out = tmp_path / "log.parquet"
    status = cli.main(["import", str(samples / "trot_cheetah.lcmlog"), "--robot", "go2",
                       "--out", str(out)])  # fmt: skip
    assert status == 0 and "lcm" in capsys.readouterr().out
    assert len(Log.read(out)) == 50


def test_hdf5_non_numeric_dataset_is_a_wrong_type(trot, tmp_path):
    import h5py

    path = export_log(trot, tmp_path / "d.h5", "hdf5", layout="minari")
    with h5py.File(path, "a") as h5:
        h5["episode_0/names"] = np.array([b"a", b"b"] * len(trot))
    mapping = tmp_path / "m.toml"
    mapping.write_text('[fields.tau]\ndataset = "names"\n')
    with pytest.raises(ImportFormatError, match=r"dataset /episode_0/names holds \|S1 values"):
        import_log(path, mapping=mapping)


def test_rosbag_unset_header_stamps_suggest_receive_times(trot, tmp_path):
    from invopt.importers.rosbag_writer import write_rosbag

    frozen = Log(trot.frame.assign(t=0.0), trot.meta)  # every header stamp equal
    path = write_rosbag(frozen, tmp_path / "bag")
    with pytest.raises(ImportFormatError, match=r"repeated stamps.*stamp = \"log\""):
        import_log(path)


def test_hdf5_file_on_which_libhdf5_loops_is_stopped(samples, tmp_path):
    """A one-byte corruption found by the fuzz test makes libhdf5 loop reading attributes."""
    path = tmp_path / "loop.hdf5"
    data = bytearray((samples / "trot_isaaclab.hdf5").read_bytes())
    data[2297] ^= 4  # found by the fuzz test
    path.write_bytes(bytes(data))
    mapping = tmp_path / "m.toml"
    mapping.write_text("[hdf5]\ntimeout = 3.0\n")
    with pytest.raises(ImportFormatError, match=r"loop\.hdf5: reading the HDF5 file did not fin"):
        import_log(path, mapping=mapping)


def test_guarded_reader_times_out_crashes_and_recovers():
    import operator
    import os
    import time
    from pathlib import Path

    from invopt.importers.guard import run_guarded

    assert run_guarded(operator.add, (1, 2), Path("f.h5"), "HDF5", 30) == 3
    with pytest.raises(ImportFormatError, match=r"f\.h5: reading the HDF5 file did not finish"):
        run_guarded(time.sleep, (30,), Path("f.h5"), "HDF5", 0.5)
    with pytest.raises(ImportFormatError, match=r"f\.h5: the HDF5 library crashed.*status 3"):
        run_guarded(os._exit, (3,), Path("f.h5"), "HDF5", 30)
    with pytest.raises(ImportFormatError, match=r"f\.h5: cannot read the HDF5 file \(ValueError"):
        run_guarded(int, ("x",), Path("f.h5"), "HDF5", 30)
    assert run_guarded(operator.add, (2, 2), Path("f.h5"), "HDF5", 30) == 4  # a new worker


def test_rosbag_time_base_must_be_a_mapped_topic(mcap, tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[ros]\ntime_base = "/tf"\n')
    with pytest.raises(ImportFormatError, match=r"time_base '/tf' is none of the mapped topics"):
        import_log(mcap, mapping=mapping)
    mapping.write_text('[ros]\ntime_base = "/odom"\n')
    assert len(import_log(mcap, mapping=mapping, robot="go2")) > 0
