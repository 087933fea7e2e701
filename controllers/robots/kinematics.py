"""Leg kinematics of a :class:`~controllers.robots.robot.Robot` with Pinocchio.

For foot :math:`i` with frame Jacobian :math:`J_i(q) \\in \\mathbb{R}^{3 \\times 18}`
(translational, ``LOCAL_WORLD_ALIGNED``: world-frame velocity of the frame origin)

.. math::

    \\dot p_i = J_i(q)\\, v , \\qquad J_{leg,i} = J_i[:, \\text{leg } i \\text{ joints}]

so a force :math:`f` at the foot (world frame) maps to the leg's joint torques
:math:`\\tau_{leg,i} = J_{leg,i}^T f`.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from controllers.base import RobotState

if TYPE_CHECKING:
    from controllers.robots.robot import Robot

__all__ = ["Kinematics", "PinocchioKinematics"]


@dataclasses.dataclass(frozen=True)
class Kinematics:
    """Kinematic quantities of one state (world frame, canonical leg order).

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
    """

    foot_pos_w: np.ndarray
    foot_vel_w: np.ndarray
    J_leg_w: np.ndarray
    J_foot_w: np.ndarray
    com_pos_w: np.ndarray
    com_vel_w: np.ndarray


class PinocchioKinematics:
    """Callable ``state -> Kinematics`` bound to a robot's Pinocchio model.

    The last result is cached on the state's values (the harness and the
    controller evaluate the same tick's state): treat its arrays as read-only.
    """

    def __init__(self, robot: Robot) -> None:
        import pinocchio as pin

        self._pin = pin
        self._robot = robot
        self._model = robot.pin_model
        self._data = self._model.createData()
        self._frames = [self._model.getFrameId(f) for f in robot.spec.foot_frames]
        nv = self._model.nv
        leg_v = robot.pin_v_idx.reshape(4, 3)
        # J_leg[i, r, j] = J_full[i, r, leg_v[i, j]] as one gather from the flat J_full
        self._leg_flat = (np.arange(4)[:, None, None] * 3 * nv
                          + np.arange(3)[None, :, None] * nv + leg_v[:, None, :])
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self._buffer = np.empty(13 + 2 * len(robot.joint_names))  # pose, twist, q, dq
        self._key = b""
        self._last: Kinematics | None = None

    def __call__(self, state: RobotState) -> Kinematics:
        """Evaluate all quantities at ``state`` (cached when the state repeats)."""
        np.concatenate((state.base_pos, state.base_quat, state.base_lin_vel,
                        state.base_ang_vel, state.q, state.dq), out=self._buffer)
        key = self._buffer.tobytes()  # the exact values (bit patterns)
        if self._last is None or key != self._key:
            self._last = self._evaluate(state)
            self._key = key
        return self._last

    def _evaluate(self, state: RobotState) -> Kinematics:
        pin, model, data, lwa = self._pin, self._model, self._data, self._lwa
        q, v = self._robot.pin_q_v(state)
        pin.computeJointJacobians(model, data, q)
        pos = np.empty((4, 3))
        J_full = np.empty((4, 3, model.nv))
        for i, fid in enumerate(self._frames):  # only the feet's placements are updated
            pos[i] = pin.updateFramePlacement(model, data, fid).translation
            J_full[i] = pin.getFrameJacobian(model, data, fid, lwa)[:3]
        com = pin.centerOfMass(model, data, q, v, False)
        return Kinematics(pos, J_full @ v, J_full.reshape(-1)[self._leg_flat], J_full,
                          np.array(com), np.array(data.vcom[0]))
