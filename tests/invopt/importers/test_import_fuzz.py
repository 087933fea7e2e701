"""Property test: randomly corrupted sample files never crash an importer.

Each case takes a committed sample (for a ROS 2 bag folder, its storage file),
applies one random corruption (truncation, bit flips, overwritten or deleted or
duplicated byte ranges) and imports it. The only acceptable outcomes are a valid
Log or an ImportFormatError naming the file. 200 cases per format by default
(``INVOPT_FUZZ_EXAMPLES`` overrides; ``INVOPT_FUZZ_RANDOM=1`` draws new cases
instead of the fixed, reproducible ones).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from invopt.errors import ImportFormatError
from invopt.importers import import_log

settings.register_profile(
    "importers-fuzz",
    max_examples=int(os.environ.get("INVOPT_FUZZ_EXAMPLES", "200")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    derandomize="INVOPT_FUZZ_RANDOM" not in os.environ,  # set it to explore new cases
)
FUZZ = settings.get_profile("importers-fuzz")
SAMPLES = Path(__file__).resolve().parents[3] / "datasets" / "samples"
TARGETS = {
    "csv": ("trot.csv", "trot_csv.toml"),
    "parquet": ("trot.parquet", None),
    "ros1": ("trot_ros1.bag", "trot_ros.toml"),
    "mcap": ("trot_ros2_mcap", "trot_ros.toml"),
    "sqlite3": ("trot_ros2_sqlite3", "trot_ros.toml"),
    "lowstate": ("trot_lowstate_mcap", "trot_lowstate.toml"),
    "lcm": ("trot_cheetah.lcmlog", None),
    "minari": ("trot_minari.h5", "hdf5"),
    "d4rl": ("trot_d4rl.hdf5", "hdf5"),
    "isaaclab": ("trot_isaaclab.hdf5", "hdf5"),
}
HDF5_MAPPING = "[hdf5]\ntimeout = 10.0\n"  # a corrupt file libhdf5 loops on costs 10 s


@st.composite
def corruption(draw, size: int):
    kind = draw(st.sampled_from(["truncate", "flip", "overwrite", "delete", "duplicate"]))
    pos = draw(st.integers(0, max(size - 1, 0)))
    if kind == "truncate":
        return kind, pos, b""
    if kind == "flip":
        return kind, pos, bytes([1 << draw(st.integers(0, 7))])
    if kind == "overwrite":
        return kind, pos, draw(st.binary(min_size=1, max_size=16))
    return kind, pos, bytes([draw(st.integers(1, 255))])  # length for delete/duplicate


def corrupt(data: bytes, op) -> bytes:
    kind, pos, arg = op
    if kind == "truncate":
        return data[:pos]
    if kind == "flip":
        return data[:pos] + bytes([data[pos] ^ arg[0]]) + data[pos + 1 :]
    if kind == "overwrite":
        return data[:pos] + arg + data[pos + len(arg) :]
    n = arg[0]
    if kind == "delete":
        return data[:pos] + data[pos + n :]
    return data[: pos + n] + data[pos : pos + n] + data[pos + n :]


def _storage(root: Path) -> Path:
    return next(p for p in root.iterdir() if p.suffix in (".mcap", ".db3"))


@pytest.mark.slow
@pytest.mark.parametrize("target", list(TARGETS))
def test_corrupted_samples_give_an_import_error_or_a_valid_log(target):
    name, mapping = TARGETS[target]
    source = SAMPLES / name
    size = (_storage(source) if source.is_dir() else source).stat().st_size
    with tempfile.TemporaryDirectory(prefix="invopt-fuzz-") as tmp:
        mapping_path = SAMPLES / mapping if mapping and mapping != "hdf5" else None
        if mapping == "hdf5":
            mapping_path = Path(tmp) / "hdf5.toml"
            mapping_path.write_text(HDF5_MAPPING)
        work = Path(tmp) / name
        if source.is_dir():
            shutil.copytree(source, work)
        file = _storage(work) if source.is_dir() else work
        good = (_storage(source) if source.is_dir() else source).read_bytes()
        outcomes = {"log": 0, "error": 0}

        @FUZZ
        @given(op=corruption(size))
        def case(op):
            file.write_bytes(corrupt(good, op))
            try:
                log = import_log(work, mapping=mapping_path, robot="go2")
            except ImportFormatError as exc:
                assert str(work) in str(exc) or str(file) in str(exc) or "mapping" in str(exc)
                outcomes["error"] += 1
            else:
                assert len(log) > 0
                outcomes["log"] += 1

        case()
    assert sum(outcomes.values()) >= FUZZ.max_examples
    assert outcomes["error"] > 0  # the corruptions do reach the error paths
