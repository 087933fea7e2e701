"""Reduced models: rotations, SRB per-sample quantities and linearisation, joint space."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from invopt.errors import LogSchemaError, ShapeError
from invopt.log import LogMeta
from invopt.models import JointModel, LinearModel, SRBModel
from invopt.rotations import quat_to_rot, skew
from invopt.rotations import rpy_from_rot as euler_zyx
from invopt.testing.synthetic import go2_srb_log


def test_rotations_agree_with_scipy():
    rng = np.random.default_rng(0)
    q = rng.standard_normal((50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = quat_to_rot(q)
    ref = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy is scalar-last
    assert np.abs(R - ref).max() < 1e-12
    rpy = euler_zyx(R)
    ypr = Rotation.from_matrix(R).as_euler("ZYX")
    assert np.abs(rpy - ypr[:, ::-1]).max() < 1e-9
    v, w = rng.standard_normal((2, 3))
    assert np.allclose(skew(v) @ w, np.cross(v, w))


def test_srb_columns_are_J_rho_and_weights_convert_to_momentum():
    srb = SRBModel(15.0, np.diag([0.1, 0.3, 0.35]), np.zeros(3))
    r = np.random.default_rng(1).standard_normal((4, 3))
    B0 = srb.B_momentum(r)
    J = SRBModel.J_axes()
    for f in range(4):
        for a in range(3):
            assert np.allclose(B0[:, 3 * f + a], J[a] @ np.r_[r[f], 1.0])
    lm = srb.linearise(r, yaw=0.3)
    assert lm.A.shape == (12, 12) and lm.B.shape == (12, 12)
    # x' = A p: the velocity rows are P/m; yaw rate = wz
    assert np.allclose(lm.A[3:6, 9:], np.eye(3) / 15.0)
    W = np.diag(np.arange(1.0, 13.0))
    H = lm.T.T @ W @ lm.T
    assert np.allclose(np.diag(H)[9:], np.arange(10.0, 13.0) / 15.0**2)  # 1/m^2 on momentum
    with pytest.raises(ShapeError, match=r"expected \(4, 3\), found \(3, 3\) for the lever arms"):
        srb.B_momentum(r[:3])
    with pytest.raises(ShapeError, match=r"expected \(12, 12\), found \(12, 11\) for B"):
        LinearModel(lm.A, lm.B[:, :11], lm.T, lm.state_names, lm.force_names)


def test_srb_samples_recover_the_generated_states():
    log, _ = go2_srb_log(200, seed=4, gait="trot")
    srb = SRBModel.from_meta(log.meta)
    s = srb.samples(log.frame)
    assert s.e.shape == (200, 12) and s.rho.shape == (200, 4, 4)
    # swing feet have zero columns and zero forces
    swing = ~s.contact
    assert np.all(s.rho[swing] == 0) and np.all(s.F[swing] == 0)
    # angular momentum of the log's angular velocity, through the per-sample inertia
    R = quat_to_rot(log.field("base_quat"))
    L = np.einsum("nij,jk,nlk,nl->ni", R, srb.inertia_body, R, log.field("base_ang_vel"))
    assert np.allclose(s.e[:, 6:9], L, atol=1e-12)


def test_srb_metadata_errors():
    meta = LogMeta(robot="x", joint_names=())
    with pytest.raises(LogSchemaError, match="needs meta.mass"):
        SRBModel.from_meta(meta)
    with pytest.raises(LogSchemaError, match="inertia_body"):
        SRBModel.from_meta(LogMeta(robot="x", joint_names=(), mass=10.0))
    bad = LogMeta(robot="x", joint_names=(), mass=10.0, inertia_body=(1, 0, 0, 0, -1, 0, 0, 0, 1))
    with pytest.raises(LogSchemaError, match="not positive definite"):
        SRBModel.from_meta(bad)


def test_joint_model_matches_pinocchio_dynamics():
    model = pin.buildSampleModelManipulator()
    q0 = np.full(6, 0.3)
    jm = JointModel.from_pinocchio(model, q0)
    data = model.createData()
    M = pin.crba(model, data, q0)
    assert np.allclose(jm.M, np.triu(M) + np.triu(M, 1).T)
    lm = jm.linearise()
    assert np.allclose(lm.A[:6, 6:], np.linalg.inv(jm.M))
    # p' = tau - g(q): finite difference of Pinocchio's gravity torque
    eps = 1e-6
    dg = np.stack(
        [
            (
                pin.computeGeneralizedGravity(model, data, q0 + eps * e)
                - pin.computeGeneralizedGravity(model, data, q0 - eps * e)
            )
            / (2 * eps)
            for e in np.eye(6)
        ],
        axis=1,
    )
    assert np.allclose(lm.A[6:, :6], -dg, atol=1e-6)
    assert lm.state_names[0] == "q.shoulder1_joint" and lm.force_names[-1] == "tau.wrist2_joint"
    with pytest.raises(LogSchemaError, match="not one-dof joints"):
        JointModel.from_pinocchio(model, joint_names=["nope"])
    with pytest.raises(ShapeError, match=r"expected \(6,\), found \(2,\) for q0"):
        JointModel.from_pinocchio(model, np.zeros(2))


def test_mpc_solve_inputs_give_the_same_samples():
    from invopt.models import MPC_PREFIX, MPC_STATE_NAMES

    log, _ = go2_srb_log(100, seed=8, gait="trot")
    srb = SRBModel.from_meta(log.meta)
    ref = srb.samples(log.frame)
    R = quat_to_rot(log.field("base_quat"))
    off = R @ srb.com_offset_body
    w = log.field("base_ang_vel")
    com = log.field("base_pos") + off
    x0 = np.hstack([euler_zyx(R), com, w, log.field("base_lin_vel") + np.cross(w, off)])
    frame = log.frame.copy()
    for i, s in enumerate(MPC_STATE_NAMES):
        frame[f"{MPC_PREFIX}x0.{s}"] = x0[:, i]
    r = log.field("foot_pos") - com[:, None]
    I_w = R @ srb.inertia_body @ np.swapaxes(R, 1, 2)
    for f, foot in enumerate(srb.feet):
        frame[f"{MPC_PREFIX}contact.0.{foot}"] = log.field("contact")[:, f].astype(float)
        for a, ax in enumerate("xyz"):
            frame[f"{MPC_PREFIX}r.{foot}.{ax}"] = r[:, f, a]
    for i in range(3):
        for j in range(3):
            frame[f"{MPC_PREFIX}inertia_w.{i}{j}"] = I_w[:, i, j]
    frame[f"{MPC_PREFIX}mass"] = srb.mass
    mpc = srb.samples(frame)
    for name in ("e", "rho", "F", "contact", "yaw"):
        assert np.allclose(getattr(mpc, name), getattr(ref, name), atol=1e-9), name
