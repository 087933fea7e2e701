"""Leg kinematics of a :class:`~controllers.robots.robot.Robot` with Pinocchio.

For foot :math:`i` with frame Jacobian :math:`J_i(q) \\in \\mathbb{R}^{3 \\times 18}`
(translational, ``LOCAL_WORLD_ALIGNED``: world-frame velocity of the frame origin)

.. math::

    \\dot p_i = J_i(q)\\, v , \\qquad J_{leg,i} = J_i[:, \\text{leg } i \\text{ joints}]

so a force :math:`f` at the foot (world frame) maps to the leg's joint torques
:math:`\\tau_{leg,i} = J_{leg,i}^T f`.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from controllers.base import RobotState

__all__ = ["Kinematics", "PinocchioKinematics"]


class Kinematics(NamedTuple):
    """Kinematic quantities of one state (world frame, canonical leg order).

    A named tuple (immutable, built once per control tick at a fraction of a frozen
    dataclass's cost).

    Attributes
    ----------
    foot_pos_w, foot_vel_w : ndarray (4, 3)
        Foot frame positions (m) and linear velocities (m/s).
    J_leg_w : ndarray (4, 3, 3)
        ``d foot_pos_w[i] / d q_leg[i]``.
    J_foot_w : ndarray (4, 3, 18)
        Full translational foot Jacobians in Pinocchio's ``v`` (base-frame twist, then
        joints in Pinocchio order).
    com_pos_w, com_vel_w : ndarray (3,)
        Centre of mass position (m) and velocity (m/s).
    q_pin, v_pin : ndarray (19,), (18,)
        The state as Pinocchio's configuration and velocity (:meth:`Robot.pin_q_v`), for
        further Pinocchio quantities of the same state (gravity torques, momentum).
    base_rot : ndarray (3, 3)
        Base-to-world rotation of the state's quaternion
        (:func:`~invopt.rotations.quat_to_rot`).
    """

    foot_pos_w: np.ndarray
    foot_vel_w: np.ndarray
    J_leg_w: np.ndarray
    J_foot_w: np.ndarray
    com_pos_w: np.ndarray
    com_vel_w: np.ndarray
    q_pin: np.ndarray
    v_pin: np.ndarray
    base_rot: np.ndarray


class _Workspace:
    """One thread's Pinocchio data, state buffer and last result."""

    __slots__ = ("buffer", "data", "key", "last")

    def __init__(self, data: Any, buffer: np.ndarray) -> None:
        self.data, self.buffer = data, buffer
        self.key: bytes = b""
        self.last: Kinematics | None = None


class PinocchioKinematics:
    """Callable ``state -> Kinematics`` bound to a robot's Pinocchio model.

    The last result is cached on the state's values (the harness and the
    controller evaluate the same tick's state): treat its arrays as read-only. The
    Pinocchio data, the buffer and the cache are per thread (a robot is shared by the runs
    of a process, which a threaded executor runs side by side).

    Per evaluation: the state's arrays are packed into one buffer (the cache key). For a
    free-flyer tree of revolute joints about x, y or z (the Unitree models) one compiled
    call (:func:`~controllers.robots.kinematics_kernel.tree_kinematics`) does the rest from
    the model's constants (joint placements, axes, body masses and centres, foot frames):
    Pinocchio's ``q`` and ``v`` (:meth:`Robot.pin_q_v`'s values to round-off), the
    placements :math:`R_k = R_{parent} R^0_k R_{axis}(q_k)`, the joint origins' velocities
    and angular velocities, the foot positions and velocities, the translational
    Jacobians (base columns :math:`R` and :math:`-[p - p_b]_\\times R`, joint columns
    :math:`a_k \\times (p - p_k)`) and the CoM and its velocity; it agrees with
    Pinocchio's algorithms to 1e-15 (tests/controllers/test_robots.py) at half the cost of
    their Python calls (5.5 against 11.5 us). Any other model takes
    :meth:`_evaluate_pinocchio`: :func:`~controllers.robots.kinematics_kernel.pin_q_v`,
    one forward pass, the joint Jacobians, the four frame placements and Jacobians, the
    CoM, and :func:`~controllers.robots.kinematics_kernel.foot_terms`.

    Parameters
    ----------
    pin_model : pinocchio.Model
        The robot's Pinocchio model (free-flyer base).
    foot_frames : sequence of str
        The four foot frames, canonical leg order.
    pin_v_idx : ndarray (12,)
        Pinocchio ``v`` index of each canonical joint.
    pin_order : (ndarray, ndarray)
        Canonical joint at each of Pinocchio's ``q[7:]`` and ``v[6:]`` slots.
    """

    def __init__(self, pin_model: Any, foot_frames: Sequence[str], pin_v_idx: np.ndarray,
                 pin_order: tuple[np.ndarray, np.ndarray]) -> None:
        import pinocchio as pin

        from controllers.robots.kinematics_kernel import foot_terms, pin_q_v

        self._pin = pin
        self._pin_q_v, self._foot_terms = pin_q_v, foot_terms  # compiled (Numba)
        self._model = pin_model
        self._local = threading.local()  # per thread: _Workspace
        self._frames = [self._model.getFrameId(f) for f in foot_frames]
        q_order, v_order = pin_order
        n = len(q_order)
        self._leg_v = np.ascontiguousarray(pin_v_idx, np.int64)  # leg i: [3 i, 3 i + 3)
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self._velocity_level = pin.KinematicLevel.VELOCITY
        self._size = 13 + 2 * n  # the buffer: pose, twist, q, dq (the cache key)
        # Pinocchio q = (p, quat xyz, quat w, q in Pinocchio's joint order) gathered from it
        self._q_src = np.concatenate(([0, 1, 2, 4, 5, 6, 3], 13 + q_order))
        self._v_src = np.concatenate((np.arange(7, 13), 13 + n + v_order))
        self._tree = _tree_arrays(pin_model, self._frames, self._leg_v)
        if self._tree is not None:
            from controllers.robots.kinematics_kernel import tree_kinematics

            self._tree_kinematics = tree_kinematics

    def __call__(self, state: RobotState) -> Kinematics:
        """Evaluate all quantities at ``state`` (cached when the state repeats)."""
        try:
            ws = self._local.ws
        except AttributeError:
            ws = self._local.ws = _Workspace(self._model.createData(), np.empty(self._size))
        buf = ws.buffer
        np.concatenate((state.base_pos, state.base_quat, state.base_lin_vel,
                        state.base_ang_vel, state.q, state.dq), out=buf)
        key = buf.tobytes()  # the exact values (bit patterns)
        if ws.last is None or key != ws.key:
            ws.last = self._evaluate(buf, ws.data)
            ws.key = key
        return ws.last

    def _evaluate(self, buf: np.ndarray, data: Any) -> Kinematics:
        if self._tree is not None:
            return Kinematics(*self._tree_kinematics(buf, self._q_src, self._v_src,
                                                     *self._tree))
        return self._evaluate_pinocchio(buf, data)

    def _evaluate_pinocchio(self, buf: np.ndarray, data: Any) -> Kinematics:
        """The same quantities from Pinocchio's own algorithms (any joint model)."""
        pin, model, lwa, frames = self._pin, self._model, self._lwa, self._frames
        q, v, R = self._pin_q_v(buf, self._q_src, self._v_src)
        pin.forwardKinematics(model, data, q, v)  # one pass: placements and velocities
        pin.computeJointJacobians(model, data)  # at those placements
        jacobian, update = pin.getFrameJacobian, pin.updateFramePlacement
        f0, f1, f2, f3 = frames  # four feet, written out (no comprehension frames)
        J6 = np.array([jacobian(model, data, f0, lwa), jacobian(model, data, f1, lwa),
                       jacobian(model, data, f2, lwa), jacobian(model, data, f3, lwa)])
        pos = np.array([update(model, data, f0).translation, update(model, data, f1).translation,
                        update(model, data, f2).translation, update(model, data, f3).translation])
        com = pin.centerOfMass(model, data, self._velocity_level, False)  # a new array
        vel, J_leg = self._foot_terms(J6, v, self._leg_v)
        return Kinematics(pos, vel, J_leg, J6[:, :3], com, data.vcom[0].copy(), q, v, R)


_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


def _tree_arrays(model: Any, frames: Sequence[int], leg_v: np.ndarray) -> tuple | None:
    """The constant arrays of :func:`~controllers.robots.kinematics_kernel.tree_kinematics`
    for a Pinocchio model whose joint 1 is a free flyer at the origin and whose other joints
    are revolute about x, y or z (the Unitree models); None for any other model (then
    Pinocchio's algorithms are used)."""
    nj = model.njoints
    if nj < 2 or model.joints[1].shortname() != "JointModelFreeFlyer" or model.parents[1] != 0:
        return None
    if not model.jointPlacements[1].isIdentity():
        return None
    topo = np.full((nj, 4), -1, np.int64)
    geom = np.zeros((nj, 16))
    for k in range(1, nj):
        joint = model.joints[k]
        if k > 1:
            axis = _AXES.get(joint.shortname())
            if axis is None or model.parents[k] < 1:
                return None
            topo[k] = (model.parents[k], axis, joint.idx_q, joint.idx_v)
        M = model.jointPlacements[k]
        inertia = model.inertias[k]
        geom[k, :9] = M.rotation.ravel()
        geom[k, 9:12] = M.translation
        geom[k, 12:15] = inertia.lever
        geom[k, 15] = inertia.mass
    topo[1, 0] = 0
    foot_joint = np.array([model.frames[f].parentJoint for f in frames], np.int64)
    foot_p = np.array([model.frames[f].placement.translation for f in frames])
    return topo, geom, foot_joint, foot_p, np.ascontiguousarray(leg_v, np.int64)
