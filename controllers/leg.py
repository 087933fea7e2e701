"""Leg impedance control: the pure law, a static force distribution, and a stand controller.

Per leg :math:`i`, with the foot Jacobian :math:`J_i` (``d p_i / d q_leg``), a
feed-forward foot force :math:`f_{ff,i}` (the force the foot applies to the
ground: the negated ground reaction) and Cartesian gains :math:`K_p, K_d`

.. math::

    \\tau_i = J_i^T \\left( f_{ff,i} + K_{p,i} (p_{des,i} - p_i)
              + K_{d,i} (v_{des,i} - v_i) \\right)

:func:`leg_impedance_torque` is frame-agnostic: :math:`J`, forces, positions,
velocities and gains must all be in one frame (world frame with
:meth:`controllers.robots.Robot.leg_jacobians`; rotate body-frame gains with
:func:`rotate_gains`). The convex MPC's stance and swing legs use the same function.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.base import JointCommand, RobotState
from controllers.joint_pd import MINI_CHEETAH_MASS, scaled, smoothstep
from controllers.robots import Robot
from controllers.statics import static_foot_forces
from invopt.errors import ConfigError, ShapeError
from invopt.rotations import quat_to_rot

__all__ = [
    "ImpedanceConfig",
    "ImpedanceStandController",
    "leg_impedance_torque",
    "rotate_gains",
]



def _gain(K: np.ndarray | float, name: str) -> np.ndarray:
    """Gains as (4, 3, 3) matrices from a scalar, (3,), (3, 3), (4, 3) or (4, 3, 3)."""
    K = np.asarray(K, float)
    if K.ndim == 0 or K.shape == (3,):
        return np.broadcast_to(np.eye(3) * K, (4, 3, 3))
    if K.shape == (3, 3):
        return np.broadcast_to(K, (4, 3, 3))
    if K.shape == (4, 3):
        return K[:, :, None] * np.eye(3)
    if K.shape == (4, 3, 3):
        return K
    raise ShapeError(
        f"gain {name}: expected a scalar, (3,), (3, 3), (4, 3) or (4, 3, 3), found {K.shape}"
    )


def leg_impedance_torque(
    J: np.ndarray,
    f_ff: np.ndarray,
    kp: np.ndarray | float,
    kd: np.ndarray | float,
    p_des: np.ndarray,
    p: np.ndarray,
    v_des: np.ndarray,
    v: np.ndarray,
) -> np.ndarray:
    """Joint torques of the leg impedance law, shape (4, 3) (legs FR, FL, HR, HL).

    Parameters
    ----------
    J : ndarray (4, 3, 3)
        Foot Jacobians w.r.t. each leg's joints (ab/ad, hip, knee).
    f_ff : ndarray (4, 3)
        Feed-forward force of each foot on the ground, N.
    kp, kd : scalar or ndarray
        Cartesian stiffness (N/m) and damping (N s/m): a scalar, a diagonal (3,) or a
        matrix (3, 3) for all legs, or per leg (4, 3) diagonals or (4, 3, 3) matrices.
    p_des, p, v_des, v : ndarray (4, 3)
        Desired and actual foot positions (m) and velocities (m/s), in the frame of ``J``.

    Raises
    ------
    ShapeError
        On a wrong shape, naming the argument.
    """
    for name, arr, shape in (("J", J, (4, 3, 3)), ("f_ff", f_ff, (4, 3)), ("p_des", p_des, (4, 3)),
                             ("p", p, (4, 3)), ("v_des", v_des, (4, 3)), ("v", v, (4, 3))):
        if np.shape(arr) != shape:
            raise ShapeError(f"{name}: expected {shape}, found {np.shape(arr)}")
    Kp, Kd = _gain(kp, "kp"), _gain(kd, "kd")
    force = (
        np.asarray(f_ff, float)
        + np.einsum("lij,lj->li", Kp, np.asarray(p_des) - p)
        + np.einsum("lij,lj->li", Kd, np.asarray(v_des) - v)
    )
    return np.einsum("lji,lj->li", J, force)


def rotate_gains(K_b: np.ndarray | float, R: np.ndarray) -> np.ndarray:
    """Gains given in the body frame, expressed in the world frame: :math:`R K R^T`, (4, 3, 3)."""
    R = np.asarray(R, float)
    K = np.asarray(K_b, float)
    if K.ndim == 0 or K.shape == (3,):  # diagonal, the same for every leg: R diag(k) R^T
        return ((R * K) @ R.T)[None].repeat(4, axis=0)
    return R @ _gain(K, "K_b") @ R.T


# Standing on four legs, the feet's vertical stiffness k_z is also the base's roll and pitch
# stiffness (4 k_z l_y^2): MIT's swing value 150 N/m lets a 30 N push roll the Go2 by 0.16 rad.
# Measured in closed loop (Go2, 30 N for 0.2 s lateral push, gains mass-scaled): k_z = 1000 N/m
# and more damping (10, 10, 20) N s/m cut the roll to 0.07 rad (test_leg.py guards < 0.1 rad);
# x, y keep MIT's 700 N/m.
STAND_KP = (700.0, 700.0, 1000.0)
STAND_KD = (10.0, 10.0, 20.0)


@dataclasses.dataclass(frozen=True)
class ImpedanceConfig:
    """Leg impedance stand controller settings (field defaults: for a 9 kg Mini Cheetah).

    Attributes
    ----------
    kp_cart, kd_cart : tuple of 3 float
        Cartesian foot stiffness (N/m) and damping (N s/m), diagonal in the body frame.
    kp_joint, kd_joint : tuple of 3 float
        The small joint PD added on top, per leg joint (N m/rad, N m s/rad).
    stand_up_time : float
        Duration of the foot-target interpolation, s.
    gravity_ff : bool
        Feed forward the static force distribution (:func:`static_foot_forces`).
    control_hz : float
        Control rate, Hz.
    """

    kp_cart: tuple[float, float, float] = STAND_KP
    kd_cart: tuple[float, float, float] = STAND_KD
    # A light posture term chosen here (about 4 % of JointPD's Kp 80, 20 % of its Kd 1): the
    # Cartesian law does the work; the joint PD keeps the knees on their side of the singularity.
    kp_joint: tuple[float, float, float] = (3.0, 3.0, 3.0)
    kd_joint: tuple[float, float, float] = (0.2, 0.2, 0.2)
    stand_up_time: float = 3.0
    gravity_ff: bool = True
    control_hz: float = 500.0

    @classmethod
    def for_robot(cls, robot: Robot, **changes: object) -> ImpedanceConfig:
        """Defaults with every gain scaled by ``robot.mass / MINI_CHEETAH_MASS``."""
        r = robot.mass / MINI_CHEETAH_MASS
        d = cls()
        base = cls(**{k: tuple(scaled(g, r) for g in getattr(d, k))
                      for k in ("kp_cart", "kd_cart", "kp_joint", "kd_joint")})
        return dataclasses.replace(base, **changes)

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key on a bad value."""
        for key in ("kp_cart", "kd_cart", "kp_joint", "kd_joint"):
            if min(getattr(self, key)) < 0:
                raise ConfigError(
                    f"config key {key!r}: expected gains >= 0, found {getattr(self, key)}",
                    key=key,
                )
        for key in ("stand_up_time", "control_hz"):
            if getattr(self, key) <= 0:
                raise ConfigError(
                    f"config key {key!r}: expected > 0, found {getattr(self, key)!r}", key=key
                )


class ImpedanceStandController:
    """Stand up by moving the feet, under leg impedance, to the nominal stance.

    Foot targets relative to the base, in the body frame, move along a smoothstep
    from the measured feet :math:`p_0` to the nominal stance :math:`p_s` (feet below
    the hips at the nominal joint pose). In the world frame, with
    :math:`r_i = p_i - p_{base}` and the leg-joint velocity part
    :math:`\\dot r_i = J_i \\dot q_i` and body-frame targets :math:`r_{des,i}`,

    .. math::

        \\tau_i = J_i^T \\big(-f^{stat}_i + R K_p R^T (R r_{des,i} - r_i)
            + R K_d R^T (R \\dot r_{des,i} - J_i \\dot q_i)\\big)
            + K_{p,j} (q_{des} - q) + K_{d,j} (\\dot q_{des} - \\dot q)

    with :math:`f^{stat}` the static ground reactions (:func:`static_foot_forces`) and
    joint targets on the same smoothstep from :math:`q_0` to the nominal pose.

    Parameters
    ----------
    robot : Robot
        The robot (Pinocchio Jacobians).
    config : ImpedanceConfig, optional
        Settings (default :meth:`ImpedanceConfig.for_robot`).
    """

    name = "impedance"

    def __init__(self, robot: Robot, config: ImpedanceConfig | None = None) -> None:
        self.config = ImpedanceConfig.for_robot(robot) if config is None else config
        self.config.check()
        self.robot = robot
        self.control_hz = float(self.config.control_hz)
        rest = robot.standing_state()
        self._r_stand_b = robot.foot_positions(rest) - rest.base_pos
        self._kp_j = np.tile(np.asarray(self.config.kp_joint, float), 4)
        self._kd_j = np.tile(np.asarray(self.config.kd_joint, float), 4)
        self._r0_b = self._r_stand_b.copy()
        self._q0 = robot.nominal_q.copy()
        self._t0 = 0.0

    def reset(self, state: RobotState) -> None:
        """Start from the measured feet and joints of ``state``."""
        R = quat_to_rot(state.base_quat)
        self._r0_b = (self.robot.foot_positions(state) - state.base_pos) @ R
        self._q0 = np.array(state.q, float)
        self._t0 = float(state.t)

    def step(self, state: RobotState) -> JointCommand:
        """Joint torques of the impedance law plus the small joint PD targets."""
        cfg, robot = self.config, self.robot
        T = cfg.stand_up_time
        s, ds = smoothstep((state.t - self._t0) / T)
        R = quat_to_rot(state.base_quat)
        kin = robot.kinematics(state)
        r = kin.foot_pos_w - state.base_pos
        dq_leg = np.asarray(state.dq).reshape(4, 3)
        r_dot = np.einsum("lij,lj->li", kin.J_leg_w, dq_leg)
        d_r = self._r_stand_b - self._r0_b
        r_des = (self._r0_b + s * d_r) @ R.T
        r_dot_des = ((ds / T) * d_r) @ R.T
        grf = static_foot_forces(kin.foot_pos_w, kin.com_pos_w, robot.mass)
        f_ff = -grf if cfg.gravity_ff else np.zeros((4, 3))
        tau = leg_impedance_torque(
            kin.J_leg_w, f_ff, rotate_gains(np.asarray(cfg.kp_cart), R),
            rotate_gains(np.asarray(cfg.kd_cart), R), r_des, r, r_dot_des, r_dot,
        )
        d_q = robot.nominal_q - self._q0
        return JointCommand(
            tau_ff=tau.ravel(),
            q_des=self._q0 + s * d_q,
            dq_des=(ds / T) * d_q,
            kp=self._kp_j,
            kd=self._kd_j,
            grf=grf if cfg.gravity_ff else None,
            log={"ctrl.stand_phase": s},
        )
