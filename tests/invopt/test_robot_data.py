"""invopt.robot_data: one URDF locator, one error, names that agree with the URDFs."""

from __future__ import annotations

import importlib.metadata as md

import pinocchio as pin
import pytest

from invopt import robot_data
from invopt.errors import InvoptError, RobotDataError, UnknownNameError


@pytest.mark.parametrize("robot", sorted(robot_data.ROBOT_URDFS))
def test_every_robot_urdf_is_installed_and_has_the_tabled_names(robot):
    path = robot_data.urdf_path(robot)
    assert path.is_file() and path.name == f"{robot}.urdf"
    model = pin.buildModelFromUrdf(str(path))
    joints = [n for n in model.names if n != "universe"]
    assert sorted(joints) == sorted(robot_data.ROBOT_JOINTS[robot])
    for leg in robot_data.URDF_LEGS:
        assert model.existFrame(f"{leg}_foot")


def test_leg_names_map_the_urdf_prefixes_to_the_canonical_order():
    assert robot_data.FEET == ("FR", "FL", "HR", "HL")
    assert robot_data.LEG_OF_URDF == {"FR": "FR", "FL": "FL", "RR": "HR", "RL": "HL"}
    assert robot_data.ROBOT_JOINTS["go2"][:3] == ("FR_hip_joint", "FR_thigh_joint",
                                                  "FR_calf_joint")
    assert robot_data.ROBOT_JOINTS["go2"][6] == "RR_hip_joint"  # third canonical leg: HR


def test_state_names_are_one_tuple_everywhere():
    from controllers.convex_mpc import STATE_NAMES as convex
    from invopt.inverse.kkt import KKT_TERMS
    from invopt.inverse.mpc import MPC_TERMS
    from invopt.models import MPC_STATE_NAMES
    from invopt.mpc_qp import STATE_NAMES

    assert STATE_NAMES is MPC_STATE_NAMES is convex is robot_data.MPC_STATE_NAMES
    assert KKT_TERMS == MPC_TERMS == (*robot_data.MPC_STATE_NAMES, "force")


def test_unknown_robot_is_named():
    with pytest.raises(UnknownNameError, match=r"unknown robot 'spot'; valid names: go2"):
        robot_data.urdf_path("spot")


def test_missing_urdf_raises_the_one_typed_error():
    with pytest.raises(RobotDataError, match=r"URDF of robot 'x' not found: expected .*"
                                             r"nowhere/x\.urdf; reinstall example-robot-data"):
        robot_data.urdf_path("x", "nowhere/x.urdf")
    assert issubclass(RobotDataError, InvoptError)


def test_every_locator_raises_the_same_error_when_the_distribution_is_missing(monkeypatch):
    """The controllers' read_urdf, the importers' foot kinematics and the recording's
    robot_urdf all go through the one locator."""
    import numpy as np

    from controllers.robots import robot_spec
    from controllers.robots.urdf import read_urdf
    from invopt.importers.robots import foot_positions
    from reports.poses import robot_urdf

    def missing(name):
        raise md.PackageNotFoundError(name)

    robot_data.example_robot_data_dir.cache_clear()
    monkeypatch.setattr(md, "files", missing)
    try:
        calls = [lambda: robot_data.urdf_path("go2"), lambda: read_urdf(robot_spec("go2")),
                 lambda: robot_urdf("go2"),
                 lambda: foot_positions("go2", np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]),
                                        np.zeros((1, 12)))]
        for call in calls:
            with pytest.raises(RobotDataError, match=r"'example-robot-data' is not installed; "
                                                     r"install it with `pip install"):
                call()
    finally:
        monkeypatch.undo()
        robot_data.example_robot_data_dir.cache_clear()
    assert robot_data.urdf_path("go2").is_file()
