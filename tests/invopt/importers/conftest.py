"""Shared fixtures of the importer tests: a synthetic trot log and the committed samples."""

from __future__ import annotations

from pathlib import Path

import pytest

from invopt.importers.synthetic import synthetic_trot

SAMPLES = Path(__file__).resolve().parents[3] / "datasets" / "samples"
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
ROS_MAPPING = (
    '[ros]\nwrench = ["/FR_foot/wrench", "/FL_foot/wrench", "/RR_foot/wrench", '
    '"/RL_foot/wrench"]\ngrf_is_command = true\n'
)


@pytest.fixture(scope="session")
def trot():
    """A 60-tick synthetic Go2 trot (foot positions by forward kinematics)."""
    return synthetic_trot(n=60)


@pytest.fixture(scope="session")
def samples() -> Path:
    """The committed sample folder (regenerate with datasets/make_samples.py)."""
    return SAMPLES


@pytest.fixture()
def ros_mapping(tmp_path) -> Path:
    path = tmp_path / "ros.toml"
    path.write_text(ROS_MAPPING)
    return path
