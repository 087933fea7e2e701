"""MuJoCo world of a robot, built with :class:`mujoco.MjSpec` from the URDF text.

The world: the robot with a free joint on its base, a contact sphere and a
site at every foot frame, torque motors on every leg joint, a floor, and the
physics options (1 ms step, ``implicitfast``). Contacts are only robot-floor
(robot geoms never collide with each other). Each foot sphere has a contact sensor
(``found`` and ``force``, ``reduce="netforce"``: the number of its contacts and their net
force in the world frame, computed by MuJoCo at every physics step), which the harness
records instead of walking the contact list in Python
(:class:`controllers.sim.contacts.FootContacts`).

Motor model. Each motor is a MuJoCo ``general`` actuator with unit gain and an
affine bias, so that with ``ctrl = tau_ff + K_p q_des + K_d qd_des`` and
``biasprm = (0, -K_p, -K_d)`` it produces, at every physics step,

.. math::

    \\tau = \\mathrm{clip}(\\tau_{ff} + K_p (q_{des} - q) + K_d (\\dot q_{des} - \\dot q),
    -\\tau_{max}, \\tau_{max})

(``forcerange`` is the clip); the harness refills ``ctrl`` and ``biasprm`` each tick.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from controllers.robots.spec import RobotSpec
from controllers.robots.urdf import prepare_urdf
from invopt.errors import ConfigError

if TYPE_CHECKING:
    import mujoco

__all__ = ["FLOOR", "PHYSICS_TIMESTEP", "build_mj_model", "foot_geom_name", "foot_sensor_name",
           "foot_site_name"]

PHYSICS_TIMESTEP = 0.001  # s, 1 kHz physics (issue 2)
FLOOR = "floor"
_ROBOT_CONTYPE, _FLOOR_CONTYPE = 2, 1
# Torsional and rolling friction of the foot spheres (MuJoCo defaults).
_SPIN_ROLL = (0.005, 0.0001)
_REDUCE_NETFORCE = 3  # contact sensor reduce="netforce" (none, mindist, maxforce, netforce)


def foot_site_name(foot: str) -> str:
    """Name of the MuJoCo site at the foot frame of canonical foot ``foot`` (FR...)."""
    return f"foot_{foot}"


def foot_geom_name(foot: str) -> str:
    """Name of the MuJoCo contact sphere of canonical foot ``foot``."""
    return f"foot_{foot}_sphere"


def foot_sensor_name(foot: str) -> str:
    """Name of the MuJoCo contact sensor of canonical foot ``foot``'s sphere."""
    return f"foot_{foot}_contact"


def build_mj_model(
    spec: RobotSpec,
    feet: tuple[str, ...],
    terrain: Callable[[Any], None] | None = None,
    collision_meshes: bool = False,
) -> mujoco.MjModel:
    """Compile the MuJoCo world of a robot.

    Parameters
    ----------
    spec : RobotSpec
        Robot constants.
    feet : tuple of str
        Canonical foot names, in the order of ``spec.leg_prefixes``.
    terrain : callable, optional
        ``terrain(mjspec)`` adds geoms to the world (a floor plane is always added).
    collision_meshes : bool
        Add the URDF's collision geometry (robot-floor contacts only).

    Raises
    ------
    ConfigError
        If ``terrain`` is not callable.
    """
    import mujoco

    if terrain is not None and not callable(terrain):
        raise ConfigError(
            f"terrain: expected a callable terrain(spec) that adds geoms, found "
            f"{type(terrain).__name__}",
            key="terrain",
        )
    ms = mujoco.MjSpec.from_string(prepare_urdf(spec, collision_meshes, mujoco=True))
    ms.modelname = spec.name
    ms.option.timestep = PHYSICS_TIMESTEP
    ms.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for geom in ms.geoms:
        geom.contype, geom.conaffinity = _ROBOT_CONTYPE, 0
        geom.group = 3
    ms.body(spec.base_link).add_freejoint(name="base_free")
    _add_floor(ms, spec)
    for foot, frame in zip(feet, spec.foot_frames, strict=True):
        body = ms.body(frame)
        body.add_site(name=foot_site_name(foot))
        body.add_geom(
            name=foot_geom_name(foot),
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[spec.foot_radius, 0.0, 0.0],
            friction=[spec.floor_friction, *_SPIN_ROLL],
            condim=3,
            contype=_ROBOT_CONTYPE,
            conaffinity=0,
            mass=0.0,
            group=3,  # the robot's group: ray-cast sensors skip it
        )
    fields = mujoco.mjtConDataField
    data = (1 << int(fields.mjCONDATA_FOUND)) | (1 << int(fields.mjCONDATA_FORCE))
    for foot in feet:  # consecutive: one block of 4 x (found, fx, fy, fz) in sensordata
        ms.add_sensor(name=foot_sensor_name(foot), type=mujoco.mjtSensor.mjSENS_CONTACT,
                      objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=foot_geom_name(foot),
                      intprm=[data, _REDUCE_NETFORCE, 1])
    for name, limit, arm in zip(
        spec.joint_names, spec.torque_limits_leg * 4, spec.armature_leg * 4, strict=True
    ):
        ms.joint(name).armature = arm
        ms.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            gainprm=[1.0] + [0.0] * 9,
            biasprm=[0.0] * 10,
            ctrllimited=False,
            forcelimited=True,
            forcerange=[-limit, limit],
        )
    if terrain is not None:
        terrain(ms)
    return ms.compile()


def _add_floor(ms: Any, spec: RobotSpec) -> None:
    import mujoco

    ms.worldbody.add_geom(
        name=FLOOR,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        friction=[spec.floor_friction, *_SPIN_ROLL],
        condim=3,
        contype=_FLOOR_CONTYPE,
        conaffinity=_ROBOT_CONTYPE,
    )
