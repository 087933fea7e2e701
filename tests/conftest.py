"""Shared fixtures (kept small): robots, cached per session by ``load_robot``."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest


@pytest.fixture(scope="session")
def go2():
    """The default robot (Unitree Go2)."""
    from controllers.robots import load_robot

    return load_robot("go2")
