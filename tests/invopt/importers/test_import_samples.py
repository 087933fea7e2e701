"""The committed samples import, hold the synthetic trot they were made from, and
are regenerated identically by datasets/make_samples.py."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from invopt.importers import import_log
from invopt.testing.trot import synthetic_trot

# sample -> mapping file (None: the format's defaults)
SAMPLE_MAPPINGS = {
    "trot.csv": "trot_csv.toml",
    "trot.parquet": None,
    "trot_ros1.bag": "trot_ros.toml",
    "trot_ros2_mcap": "trot_ros.toml",
    "trot_ros2_sqlite3": "trot_ros.toml",
    "trot_lowstate_mcap": "trot_lowstate.toml",
    "trot_cheetah.lcmlog": None,
    "trot_minari.h5": None,
    "trot_d4rl.hdf5": None,
    "trot_isaaclab.hdf5": None,
}
FLOAT32 = {"trot_lowstate_mcap", "trot_cheetah.lcmlog", "trot_d4rl.hdf5", "trot_isaaclab.hdf5"}
FIELDS = ("t", "base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq", "tau",
          "foot_pos", "contact")  # fmt: skip


@pytest.fixture(scope="module")
def reference():
    return synthetic_trot(n=50)


@pytest.mark.parametrize("name", list(SAMPLE_MAPPINGS))
def test_sample_imports_to_the_reference_trot(samples, reference, name):
    mapping = SAMPLE_MAPPINGS[name]
    log = import_log(samples / name, mapping=samples / mapping if mapping else None, robot="go2")
    tol = {"rtol": 1e-4, "atol": 1e-5} if name in FLOAT32 else {"rtol": 0, "atol": 1e-12}
    for field in FIELDS:
        np.testing.assert_allclose(log.field(field), reference.field(field), **tol, err_msg=field)
    force = "contact_force" if name.startswith("trot_lowstate") else "grf"
    np.testing.assert_allclose(log.field(force)[:, :, 2], reference.field("grf")[:, :, 2],
                               atol=0.5)  # fmt: skip  (LowState: integer counts)


def test_make_samples_regenerates_the_committed_files(samples, tmp_path):
    script = samples.parent / "make_samples.py"
    spec = importlib.util.spec_from_file_location("make_samples", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.make_samples(tmp_path)
    for name in ("trot.csv", "trot_cheetah.lcmlog", "trot_csv.toml", "trot_ros.toml"):
        assert (tmp_path / name).read_bytes() == (samples / name).read_bytes(), name
    for name, mapping in SAMPLE_MAPPINGS.items():  # containers may embed creation times
        a = import_log(tmp_path / name, mapping=samples / mapping if mapping else None)
        b = import_log(samples / name, mapping=samples / mapping if mapping else None)
        assert a.frame.equals(b.frame), name
