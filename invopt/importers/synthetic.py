"""A small, plausible quadruped trot log for format round trips, samples and tests.

The base moves forward at ``vx`` with a vertical bob and small roll/pitch
oscillations at the gait frequency; diagonal leg pairs (FR+HL, FL+HR) alternate
stance and swing. Joint angles are a stance posture plus sinusoids, and their
velocities are the exact time derivatives. Stance feet carry half the weight
(:math:`f_z = m g / 2`) plus a small horizontal component; swing feet carry none.
Foot positions come from forward kinematics of the robot's URDF, so that an
importer recomputing them from ``q`` reproduces them.
"""

from __future__ import annotations

import numpy as np

from invopt.importers.robots import FEET, canonical_joints, foot_positions
from invopt.log import Log, LogMeta

__all__ = ["synthetic_trot"]

# Go2 stance posture (hip, thigh, calf), rad: the Unitree "stand" pose.
_STANCE = np.array([0.0, 0.8, -1.5])
_MASS = 15.0  # kg, Go2's order of magnitude (controllers/robots holds the sourced value)
_INERTIA = (0.18, 0.0, -0.017, 0.0, 0.51, 0.0, -0.017, 0.0, 0.56)  # kg m^2, same order
_COM = (-0.001, 0.0, -0.02)  # m


def synthetic_trot(
    n: int = 400, dt: float = 0.002, robot: str = "go2", period: float = 0.4, vx: float = 0.5
) -> Log:
    """Return a trotting-like Log of ``n`` ticks at ``1/dt`` Hz.

    Parameters
    ----------
    n : int
        Number of ticks.
    dt : float
        Control period, s.
    robot : str
        Robot whose joint names and URDF are used.
    period : float
        Gait period, s (each diagonal pair is in stance half of it).
    vx : float
        Forward speed, m/s.
    """
    t = np.arange(n) * dt
    w = 2 * np.pi / period
    base_pos, quat, base_lin_vel, base_ang_vel = _base_motion(t, w, vx)
    phase = np.array([0.0, np.pi, np.pi, 0.0])  # FR, FL, HR, HL: FR+HL together
    amp = np.array([0.05, 0.25, 0.35])
    arg = w * t[:, None, None] + phase[None, :, None] + np.array([0.0, 0.0, 0.7])
    q = (_STANCE + amp * np.sin(arg)).reshape(n, 12)
    dq = (amp * w * np.cos(arg)).reshape(n, 12)
    tau = (np.array([1.0, -4.0, 9.0]) + np.array([0.5, 3.0, 5.0]) * np.cos(arg)).reshape(n, 12)
    contact = np.sin(w * t[:, None] + phase[None, :]) >= 0
    fz = np.where(contact, _MASS * 9.81 / 2, 0.0)
    grf = np.stack([0.05 * fz * np.cos(w * t)[:, None], 0.02 * fz, fz], axis=2)
    meta = LogMeta(
        robot=robot,
        joint_names=canonical_joints(robot),
        feet=FEET,
        controller="synthetic-trot",
        control_hz=1.0 / dt,
        source_format="simulation",
        mass=_MASS,
        inertia_body=_INERTIA,
        com_offset_body=_COM,
        commands_grf=True,
    )
    fields = {
        "t": t,
        "base_pos": base_pos,
        "base_quat": quat,
        "base_lin_vel": base_lin_vel,
        "base_ang_vel": base_ang_vel,
        "q": q,
        "dq": dq,
        "tau": tau,
        "foot_pos": foot_positions(robot, base_pos, quat, q),
        "contact": contact,
        "grf": grf,
    }
    return Log.from_arrays(meta, fields).validate()


def _base_motion(t: np.ndarray, w: float, vx: float) -> tuple[np.ndarray, ...]:
    """Base position, quaternion (Z-Y-X Euler roll/pitch/yaw), linear and angular velocity."""
    n = len(t)
    roll, pitch, yaw = 0.02 * np.sin(w * t), 0.03 * np.sin(w * t + 0.5), 0.1 * t
    half = 0.5 * np.stack([roll, pitch, yaw])
    c, s = np.cos(half), np.sin(half)
    quat = np.stack(
        [
            c[0] * c[1] * c[2] + s[0] * s[1] * s[2],
            s[0] * c[1] * c[2] - c[0] * s[1] * s[2],
            c[0] * s[1] * c[2] + s[0] * c[1] * s[2],
            c[0] * c[1] * s[2] - s[0] * s[1] * c[2],
        ],
        axis=1,
    )
    base_pos = np.stack([vx * t, 0.01 * np.sin(w * t), 0.33 + 0.01 * np.cos(2 * w * t)], 1)
    base_lin_vel = np.stack(
        [np.full(n, vx), 0.01 * w * np.cos(w * t), -0.02 * w * np.sin(2 * w * t)], 1
    )
    base_ang_vel = np.stack(
        [0.02 * w * np.cos(w * t), 0.03 * w * np.cos(w * t + 0.5), np.full(n, 0.1)], 1
    )
    return base_pos, quat, base_lin_vel, base_ang_vel
