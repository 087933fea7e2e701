"""URDF text preparation shared by the MuJoCo and the Pinocchio builders.

Both models are built from the same processed text, so they carry the same
masses and inertias: visual elements are dropped (MuJoCo reads neither
``package://`` paths nor DAE meshes), collision elements are dropped or their
mesh paths rewritten to the installed files, and the robot's inertia fixes
(:attr:`RobotSpec.inertia_fixes`) are applied.
"""

from __future__ import annotations

import re
from pathlib import Path

from controllers.robots.spec import RobotSpec
from invopt.errors import InvoptError
from invopt.robot_data import example_robot_data_dir, urdf_path

__all__ = ["MUJOCO_COMPILER", "prepare_urdf", "read_urdf"]

MUJOCO_COMPILER = (
    '<mujoco><compiler fusestatic="true" discardvisual="true" balanceinertia="false" '
    'inertiafromgeom="false" strippath="false" angle="radian"/></mujoco>'
)
"""MuJoCo's URDF extension element: keep URDF inertias as written, fuse fixed links."""

_VISUAL = re.compile(r"<visual\b.*?</visual>", re.S)
_COLLISION = re.compile(r"<collision\b.*?</collision>", re.S)
_INERTIA = re.compile(r"<inertia\b[^>]*/>", re.S)
_PACKAGE = "package://example-robot-data/"


def read_urdf(spec: RobotSpec) -> tuple[Path, str]:
    """Path and raw text of the robot's URDF in the installed example-robot-data."""
    path = urdf_path(spec.name, spec.urdf)
    return path, path.read_text()


def _fix_inertia(text: str, link: str, values: tuple[float, ...]) -> str:
    pattern = re.compile(rf'<link\s+name="{re.escape(link)}"\s*>(.*?)</link>', re.S)
    match = pattern.search(text)
    if match is None or _INERTIA.search(match.group(1)) is None:
        raise InvoptError(f"inertia fix: link {link!r} with an <inertia> not found in the URDF")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    new = "<inertia " + " ".join(f'{k}="{v!r}"' for k, v in zip(keys, values, strict=True)) + "/>"
    body = _INERTIA.sub(new, match.group(1), count=1)
    return text[: match.start(1)] + body + text[match.end(1) :]


def _keep_collision(block: str, share: Path) -> str:
    if ".dae" in block.lower():
        return ""
    return block.replace(_PACKAGE, share.as_posix() + "/")


def prepare_urdf(spec: RobotSpec, collision_meshes: bool = False, mujoco: bool = False) -> str:
    """Processed URDF text of a robot.

    Parameters
    ----------
    spec : RobotSpec
        The robot.
    collision_meshes : bool
        Keep ``<collision>`` elements (mesh paths made absolute; DAE ones dropped).
    mujoco : bool
        Insert MuJoCo's ``<mujoco><compiler .../></mujoco>`` element.
    """
    _, text = read_urdf(spec)
    text = _VISUAL.sub("", text)
    if collision_meshes:
        share = example_robot_data_dir().parent
        text = _COLLISION.sub(lambda m: _keep_collision(m.group(0), share), text)
    else:
        text = _COLLISION.sub("", text)
    for link, values in spec.inertia_fixes:
        text = _fix_inertia(text, link, values)
    if mujoco:
        text = re.sub(r"(<robot\b[^>]*>)", lambda m: m.group(1) + MUJOCO_COMPILER, text, count=1)
    return text
