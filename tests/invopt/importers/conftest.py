"""Shared fixtures of the importer tests: a synthetic trot log and the committed samples."""

from __future__ import annotations

from pathlib import Path

import pytest

from invopt.testing.trot import synthetic_trot

SAMPLES = Path(__file__).resolve().parents[3] / "datasets" / "samples"
ROS_MAPPING = (
    '[ros]\nwrench = ["/FR_foot/wrench", "/FL_foot/wrench", "/RR_foot/wrench", '
    '"/RL_foot/wrench"]\ngrf_is_command = true\n'
    'contact = ["/FR_foot/contact", "/FL_foot/contact", "/RR_foot/contact", '
    '"/RL_foot/contact"]\n'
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
