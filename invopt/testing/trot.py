"""A small, plausible quadruped trot log for format round trips, samples and tests.

The base moves forward at ``vx`` with a vertical bob and small roll/pitch
oscillations at the gait frequency; diagonal leg pairs (FR+HL, FL+HR) alternate
stance and swing. Joint angles are a stance posture plus sinusoids, and their
velocities are the exact time derivatives. Stance feet carry half the weight
(:math:`f_z = m g / 2`) plus a small horizontal component; swing feet carry none.
Foot positions come from forward kinematics of the robot's URDF, so that an
importer recomputing them from ``q`` reproduces them.

:func:`kinematic_srb_log` is the other way round: the SRB log of a known reward
(:func:`invopt.testing.synthetic.go2_srb_log`, forces from the reward's Q-gradient policy)
given joint angles by inverse kinematics of its feet, so that it survives the
formats that keep only joints, base state and forces (ROS bags) and its weights are
identified: the oracle of the fit-after-import round trip.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from invopt.importers.robots import FEET, canonical_joints, foot_positions
from invopt.log import Log, LogMeta

__all__ = ["feet_inverse_kinematics", "kinematic_srb_log", "synthetic_trot"]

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


def feet_inverse_kinematics(
    robot: str,
    base_pos: np.ndarray,
    base_quat_wxyz: np.ndarray,
    feet_w: np.ndarray,
    q0: np.ndarray,
    tol: float = 1e-13,
    max_iter: int = 20,
) -> np.ndarray:
    """Joint angles (N, 12) putting the feet at ``feet_w`` (N, 4, 3), by Newton's method.

    Per sample and leg, :math:`q \\leftarrow q + J_f(q)^{-1} (p_f^* - p_f(q))` on the
    fixed-base URDF (base frame: :math:`p^* = R^T (p^*_w - p_{base})`), from ``q0``
    (12,) at the first sample and from the previous solution after it.

    Raises
    ------
    ImportFormatError
        When a foot does not converge to ``tol`` (m) in ``max_iter`` steps (out of reach).
    """
    import pinocchio as pin

    from invopt.errors import ImportFormatError
    from invopt.robot_data import URDF_LEGS, urdf_path
    from invopt.rotations import quat_to_rot

    model = pin.buildModelFromUrdf(str(urdf_path(robot)))
    data = model.createData()
    names = canonical_joints(robot)
    cols = np.array([model.joints[model.getJointId(n)].idx_q for n in names])
    vcols = np.array([model.joints[model.getJointId(n)].idx_v for n in names])
    frames = [model.getFrameId(f"{leg}_foot") for leg in URDF_LEGS]
    local = np.einsum("nji,nfj->nfi", quat_to_rot(base_quat_wxyz), feet_w - base_pos[:, None])
    out = np.empty((len(feet_w), 12))
    qpin = pin.neutral(model)
    qpin[cols] = q0
    for k in range(len(feet_w)):
        for f, fid in enumerate(frames):
            leg_q, leg_v = cols[3 * f : 3 * f + 3], vcols[3 * f : 3 * f + 3]
            for _ in range(max_iter):
                pin.framesForwardKinematics(model, data, qpin)
                err = local[k, f] - data.oMf[fid].translation
                if np.abs(err).max() <= tol:
                    break
                J = pin.computeFrameJacobian(model, data, qpin, fid, pin.LOCAL_WORLD_ALIGNED)
                qpin[leg_q] += np.linalg.solve(J[:3, leg_v], err)
            else:
                raise ImportFormatError(
                    f"inverse kinematics of foot {FEET[f]} at sample {k} did not converge to "
                    f"{tol} m in {max_iter} steps (error {np.abs(err).max():.2e} m): the foot "
                    "target is out of the leg's reach"
                )
        out[k] = qpin[cols]
    return out


def kinematic_srb_log(n: int = 1500, seed: int = 0, gait: str = "trot", **kwargs):
    """:func:`invopt.testing.synthetic.go2_srb_log` with joint angles by inverse kinematics.

    Returns ``(log, truth)`` as that function does; ``q`` puts every foot where the log
    says (to 1e-13 m), ``dq`` is its central difference, and ``foot_pos`` is then the
    forward kinematics of ``q``, so an importer that recomputes the feet from the joints
    reproduces the log to rounding.
    """
    from invopt.testing.synthetic import GO2_STAND, go2_srb_log

    log, truth = go2_srb_log(n, seed=seed, gait=gait, **kwargs)
    fields = {name: log.field(name) for name in ("t", "base_pos", "base_quat", "base_lin_vel",
                                                  "base_ang_vel", "tau", "contact", "grf")}
    q = feet_inverse_kinematics(log.meta.robot, fields["base_pos"], fields["base_quat"],
                                log.field("foot_pos"), np.tile(GO2_STAND, 4))
    fields["q"] = q
    fields["dq"] = np.gradient(q, fields["t"], axis=0)
    fields["foot_pos"] = foot_positions(log.meta.robot, fields["base_pos"], fields["base_quat"], q)
    meta = dataclasses.replace(
        log.meta,
        joint_names=canonical_joints(log.meta.robot),
        inertia_body=tuple(float(v) for v in log.meta.inertia_body),
        com_offset_body=tuple(float(v) for v in log.meta.com_offset_body),
    )
    return Log.from_arrays(meta, fields).validate(), truth
