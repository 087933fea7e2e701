"""The :class:`Robot`: one URDF, a MuJoCo world and a Pinocchio model, one state layer.

State conventions (the single conversion layer of the project):

=====================  ==========================  =============================
quantity               :class:`RobotState`         MuJoCo / Pinocchio
=====================  ==========================  =============================
base orientation       (w, x, y, z)                MuJoCo (w, x, y, z); Pinocchio (x, y, z, w)
base linear velocity   world frame                 MuJoCo world; Pinocchio base frame
base angular velocity  world frame                 MuJoCo base frame; Pinocchio base frame
joint order            canonical (FR, FL, HR, HL)  both by name (URDF and alphabetical orders)
=====================  ==========================  =============================

With :math:`R` the base-to-world rotation, Pinocchio's free-flyer velocity is
:math:`v = (R^T \\dot p, R^T \\omega, \\dot q)` and MuJoCo's is
:math:`(\\dot p, R^T \\omega, \\dot q)`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from controllers.base import RobotState
from controllers.robots.kinematics import Kinematics, PinocchioKinematics
from controllers.robots.spec import RobotSpec
from controllers.robots.urdf import prepare_urdf, read_urdf
from invopt.robot_data import FEET
from invopt.rotations import quat_to_rot

if TYPE_CHECKING:
    import mujoco

__all__ = ["FEET", "Robot"]



class Robot:
    """A quadruped described by one URDF of example-robot-data.

    Parameters
    ----------
    spec : RobotSpec
        Its constants (see ``controllers/robots/go2.py``).

    Attributes
    ----------
    spec, name, joint_names, feet, urdf_path
        Constants; ``joint_names`` in canonical order (FR, FL, HR, HL; ab/ad, hip, knee).
    mass : float
        Total mass, kg.
    inertia_body : ndarray (3, 3)
        Rotational inertia about the CoM, base frame, at the nominal stance, kg m^2.
    com_offset_body : ndarray (3,)
        CoM in the base frame at the nominal stance, m.
    nominal_q, crouch_q, torque_limits, armature : ndarray (12,)
        Stand pose, lying-down pose (rad), motor limits (N m), reflected rotor inertias.
    nominal_height, crouch_height : float
        Base height with the feet on flat ground at the nominal / crouch pose, m.
    foot_radius : float
        Foot sphere radius, m (foot frames are the sphere centres).
    """

    feet: tuple[str, ...] = FEET

    def __init__(self, spec: RobotSpec) -> None:
        self.spec = spec
        self.name = spec.name
        self.joint_names: tuple[str, ...] = spec.joint_names
        self.urdf_path: Path = read_urdf(spec)[0]
        self.nominal_q = np.tile(np.asarray(spec.nominal_leg_q, float), 4)
        self.crouch_q = np.tile(np.asarray(spec.crouch_leg_q, float), 4)
        self.torque_limits = np.tile(np.asarray(spec.torque_limits_leg, float), 4)
        self.armature = np.tile(np.asarray(spec.armature_leg, float), 4)
        self.foot_radius = float(spec.foot_radius)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, mass={self.mass:.3f} kg)"

    def __reduce__(self) -> tuple[Any, tuple[RobotSpec]]:
        """Pickle as the spec only: the receiving process builds one robot per spec (its
        models lazily) and shares it between the jobs it receives, as the sending process
        shares its own (a pool's worker does not rebuild the models for every trial)."""
        return (_robot_of_spec, (self.spec,))

    # -- Pinocchio -----------------------------------------------------------------
    @functools.cached_property
    def pin_model(self) -> Any:
        """Pinocchio model with a ``JointModelFreeFlyer`` root (rotor armature included)."""
        import pinocchio as pin

        model = pin.buildModelFromXML(prepare_urdf(self.spec), pin.JointModelFreeFlyer())
        for name, arm in zip(self.joint_names, self.armature, strict=True):
            model.armature[model.joints[model.getJointId(name)].idx_v] = arm
        return model

    @functools.cached_property
    def _kin(self) -> PinocchioKinematics:
        return PinocchioKinematics(self.pin_model, self.spec.foot_frames, self.pin_v_idx,
                                   self._pin_order)

    @functools.cached_property
    def pin_q_idx(self) -> np.ndarray:
        """Index in Pinocchio's ``q`` of each canonical joint."""
        m = self.pin_model
        return np.array([m.joints[m.getJointId(n)].idx_q for n in self.joint_names])

    @functools.cached_property
    def pin_v_idx(self) -> np.ndarray:
        """Index in Pinocchio's ``v`` of each canonical joint."""
        m = self.pin_model
        return np.array([m.joints[m.getJointId(n)].idx_v for n in self.joint_names])

    # -- MuJoCo --------------------------------------------------------------------
    def mj_model(self, terrain: Any = None, collision_meshes: bool = False) -> mujoco.MjModel:
        """A fresh MuJoCo world of the robot (see :mod:`controllers.robots.mjcf`)."""
        from controllers.robots.mjcf import build_mj_model

        return build_mj_model(self.spec, self.feet, terrain, collision_meshes)

    @functools.cached_property
    def _mj_index(self) -> tuple[np.ndarray, np.ndarray]:
        import mujoco

        model = self.mj_model()
        qadr, vadr = [], []
        for name in self.joint_names:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            qadr.append(model.jnt_qposadr[jid])
            vadr.append(model.jnt_dofadr[jid])
        return np.array(qadr), np.array(vadr)

    @property
    def mj_q_idx(self) -> np.ndarray:
        """Index in MuJoCo's ``qpos`` of each canonical joint."""
        return self._mj_index[0]

    @property
    def mj_v_idx(self) -> np.ndarray:
        """Index in MuJoCo's ``qvel`` of each canonical joint."""
        return self._mj_index[1]

    # -- state conversion ----------------------------------------------------------
    def state_from_mujoco(self, data: Any, t: float | None = None) -> RobotState:
        """The :class:`RobotState` of MuJoCo ``data`` (world velocities, wxyz, canonical)."""
        return self.mujoco_state_reader(data)(float(data.time if t is None else t))

    def mujoco_state_reader(self, data: Any, angular_velocity: np.ndarray | None = None
                            ) -> Callable[[float], RobotState]:
        """A function ``t -> RobotState`` of MuJoCo ``data``'s current state.

        The harness's per-tick conversion: ``qpos`` and ``qvel`` are packed into one buffer
        and gathered into the canonical layout (pose, twist, q, dq) by one index; the base
        angular velocity is rotated to the world frame, :math:`\\omega = R \\omega_b`, or,
        when ``angular_velocity`` is given, read from it: a view of MuJoCo's world-frame
        angular velocity of the base (``data.cvel[base, :3]``, valid after the velocity
        stage, e.g. ``mj_step1``; equal to :math:`R \\omega_b` to round-off). The state's
        arrays are views of one new (37,) array per call.
        """
        qpos, qvel = data.qpos, data.qvel  # views of MjData's buffers, valid while it lives
        nq, nv = qpos.size, qvel.size
        q_idx, v_idx = self._mj_index
        ang = np.arange(3, 6) + nq if angular_velocity is None else np.arange(3) + nq + nv
        src = np.concatenate((np.arange(7), nq + np.arange(3), ang, q_idx, nq + v_idx))
        parts = (qpos, qvel) if angular_velocity is None else (qpos, qvel, angular_velocity)
        buf, n = np.empty(sum(p.size for p in parts)), len(self.joint_names)
        concatenate, rotate = np.concatenate, angular_velocity is None

        def read(t: float) -> RobotState:
            concatenate(parts, out=buf)
            x = buf[src]  # (indexing, not np.take: a fraction of its call overhead)
            w = x[10:13]
            if rotate:
                w[:] = quat_to_rot(x[3:7]) @ w
            return RobotState(t, x[0:3], x[3:7], x[7:10], w, x[13 : 13 + n], x[13 + n :])

        return read

    def mujoco_qpos_qvel(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo ``(qpos (19,), qvel (18,))`` of a state."""
        qpos, qvel = np.zeros(19), np.zeros(18)
        quat = np.asarray(state.base_quat, float)
        qpos[0:3], qpos[3:7] = state.base_pos, quat
        qpos[self.mj_q_idx] = state.q
        qvel[0:3] = state.base_lin_vel
        qvel[3:6] = quat_to_rot(quat).T @ np.asarray(state.base_ang_vel, float)
        qvel[self.mj_v_idx] = state.dq
        return qpos, qvel

    def pin_q_v(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio ``(q (19,), v (18,))``: xyzw quaternion, base-frame base twist."""
        quat = np.asarray(state.base_quat, float)
        Rt = quat_to_rot(quat).T
        q_order, v_order = self._pin_order
        q = np.concatenate((state.base_pos, quat[1:4], quat[0:1],
                            np.asarray(state.q, float)[q_order]))
        v = np.concatenate((Rt @ np.asarray(state.base_lin_vel, float),
                            Rt @ np.asarray(state.base_ang_vel, float),
                            np.asarray(state.dq, float)[v_order]))
        return q, v

    @functools.cached_property
    def _pin_order(self) -> tuple[np.ndarray, np.ndarray]:
        """Canonical joint at each of Pinocchio's joint slots (``q[7:]``, ``v[6:]``)."""
        q_idx, v_idx = self.pin_q_idx, self.pin_v_idx
        n = len(self.joint_names)
        if sorted(q_idx) != list(range(7, 7 + n)) or sorted(v_idx) != list(range(6, 6 + n)):
            from invopt.errors import ConfigError

            raise ConfigError(f"robot {self.name!r}: expected one-DoF joints filling "
                              f"Pinocchio's q[7:] and v[6:], found q indices {list(q_idx)}; "
                              "check the URDF's joint types")
        return np.argsort(q_idx), np.argsort(v_idx)

    def state_from_pin(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> RobotState:
        """The :class:`RobotState` of Pinocchio ``(q, v)`` (inverse of :meth:`pin_q_v`)."""
        q, v = np.asarray(q, float), np.asarray(v, float)
        quat = np.array([q[6], q[3], q[4], q[5]])
        R = quat_to_rot(quat)
        return RobotState(
            t=float(t),
            base_pos=q[0:3].copy(),
            base_quat=quat,
            base_lin_vel=R @ v[0:3],
            base_ang_vel=R @ v[3:6],
            q=q[self.pin_q_idx],
            dq=v[self.pin_v_idx],
        )

    def standing_state(self, q: np.ndarray | None = None, t: float = 0.0) -> RobotState:
        """A resting state at joint angles ``q`` (default nominal), feet on flat ground."""
        q = self.nominal_q if q is None else np.asarray(q, float)
        return RobotState(
            t, np.array([0.0, 0.0, self.height_on_ground(q)]), np.array([1.0, 0, 0, 0]),
            np.zeros(3), np.zeros(3), q.copy(), np.zeros(12),
        )

    def height_on_ground(self, q: np.ndarray) -> float:
        """Base height, level base, at which the lowest foot sphere touches z = 0."""
        rest = RobotState(0.0, np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3),
                          np.zeros(3), np.asarray(q, float), np.zeros(12))
        return float(self.foot_radius - self.foot_positions(rest)[:, 2].min())

    # -- kinematics and mass properties (Pinocchio) --------------------------------
    def kinematics(self, state: RobotState) -> Kinematics:
        """Feet positions, velocities, leg Jacobians and CoM in one Pinocchio pass."""
        return self._kin(state)

    def foot_positions(self, state: RobotState) -> np.ndarray:
        """Foot frame (sphere centre) positions, world frame, m, shape (4, 3)."""
        return self._kin(state).foot_pos_w

    def foot_velocities(self, state: RobotState) -> np.ndarray:
        """Foot frame linear velocities, world frame, m/s, shape (4, 3)."""
        return self._kin(state).foot_vel_w

    def leg_jacobians(self, state: RobotState) -> np.ndarray:
        """``J[i] = d foot_pos_w[i] / d q_leg[i]``, world frame, shape (4, 3, 3).

        Used as :math:`\\tau_{leg} = J^T f` with ``f`` a force at the foot, world frame.
        """
        return self._kin(state).J_leg_w

    def com(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """CoM position and velocity, world frame (m, m/s)."""
        k = self._kin(state)
        return k.com_pos_w, k.com_vel_w

    @functools.cached_property
    def _mass_properties(self) -> tuple[float, np.ndarray, np.ndarray]:
        import pinocchio as pin

        model, data = self.pin_model, self.pin_model.createData()
        q, _ = self.pin_q_v(self.standing_state())
        q[0:3] = 0.0
        pin.ccrba(model, data, q, np.zeros(model.nv))
        inertia = np.array(data.Ig.inertia)
        return float(data.Ig.mass), 0.5 * (inertia + inertia.T), np.array(data.com[0])

    @property
    def mass(self) -> float:
        """Total mass, kg."""
        return self._mass_properties[0]

    @property
    def inertia_body(self) -> np.ndarray:
        """Rotational inertia about the CoM, base frame, nominal stance, kg m^2 (3, 3)."""
        return self._mass_properties[1].copy()

    @property
    def com_offset_body(self) -> np.ndarray:
        """CoM position in the base frame at the nominal stance, m (3,)."""
        return self._mass_properties[2].copy()

    @functools.cached_property
    def nominal_height(self) -> float:
        """Base height at the nominal stance with the feet on flat ground, m."""
        return self.height_on_ground(self.nominal_q)

    @functools.cached_property
    def crouch_height(self) -> float:
        """Base height at the crouch pose with the feet on flat ground, m."""
        return self.height_on_ground(self.crouch_q)


@functools.lru_cache(maxsize=8)
def _robot_of_spec(spec: RobotSpec) -> Robot:
    """The unpickled robot of ``spec`` in this process (:meth:`Robot.__reduce__`)."""
    return Robot(spec)
