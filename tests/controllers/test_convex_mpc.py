"""Convex MPC: the QP against an independent cvxpy model, the SRB model against Pinocchio,
exact ZOH against ODE integration, fallback and error paths."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.convex_mpc import (
    LEGS,
    STATE_NAMES,
    ConvexMPC,
    MPCConfig,
    plan_columns,
    rebuild_qp,
)
from controllers.mpc.qp import solve_qp
from invopt.errors import ConfigError, UnknownNameError
from invopt.mpc_qp import build_qp
from invopt.srb import condensed, continuous_srb, discrete_srb, world_inertia

MASS = 16.085
INERTIA_B = np.array([[0.11, 0.001, -0.002], [0.001, 0.30, 0.0], [-0.002, 0.0, 0.34]])
FEET = np.array([[0.19, -0.14, -0.30], [0.19, 0.14, -0.30], [-0.19, -0.14, -0.30],
                 [-0.19, 0.14, -0.30]])
CFG = MPCConfig()


def random_problem(rng: np.random.Generator, N: int = 10):
    yaw = rng.uniform(-np.pi, np.pi)
    r = FEET + rng.normal(0.0, 0.04, (4, 3))
    x0 = np.concatenate([rng.normal(0, 0.1, 2), [yaw], rng.normal(0, 0.05, 2), [0.3],
                         rng.normal(0, 0.5, 3), rng.normal(0, 0.6, 3), [-9.81]])
    X_ref = np.zeros((N, 12))
    steps = (np.arange(N) + 1) * 0.026
    v = rng.uniform(-1.5, 1.5, 2)
    X_ref[:, 2] = yaw + rng.uniform(-1, 1) * steps
    X_ref[:, 3:5] = x0[3:5] + steps[:, None] * v
    X_ref[:, 5] = 0.3 + rng.normal(0, 0.02)
    X_ref[:, 9:11] = v
    contacts = rng.random((N, 4)) < 0.6
    return x0, X_ref, contacts, r, yaw


def test_qp_equals_independent_cvxpy_model_on_50_problems():
    from invopt.testing.reference_mpc import ReferenceMPC

    rng = np.random.default_rng(3)
    w = np.asarray(CFG.state_weights)
    ref = ReferenceMPC(CFG.horizon, w, CFG.force_weight, CFG.mu)
    worst = 0.0
    for _ in range(50):
        x0, X_ref, contacts, r, yaw = random_problem(rng)
        Iw = world_inertia(INERTIA_B, yaw)
        qp = build_qp(x0, X_ref, contacts, MASS, Iw, r, yaw, 0.026, w, CFG.force_weight,
                      CFG.mu, CFG.f_max)
        sol = solve_qp(qp, "daqp", 1e-10)
        assert sol.status == 1
        Ad, Bd = discrete_srb(MASS, Iw, r, yaw, 0.026)
        F_ref, obj_ref = ref.solve(x0, X_ref, contacts, Ad, Bd, CFG.f_max)
        obj = qp.objective(sol.u)
        worst = max(worst, abs(obj - obj_ref) / abs(obj_ref))
        F = qp.expand(sol.u)
        assert np.all(F[~contacts] == 0.0)
        np.testing.assert_allclose(F, F_ref, atol=1e-3 * CFG.f_max)
    assert worst <= 1e-6


@pytest.mark.parametrize("solver", ["osqp", "clarabel"])
def test_solvers_agree(solver):
    rng = np.random.default_rng(5)
    w = np.asarray(CFG.state_weights)
    for _ in range(3):
        x0, X_ref, contacts, r, yaw = random_problem(rng)
        qp = build_qp(x0, X_ref, contacts, MASS, world_inertia(INERTIA_B, yaw), r, yaw, 0.026,
                      w, CFG.force_weight, CFG.mu, CFG.f_max)
        a, b = solve_qp(qp, "daqp"), solve_qp(qp, solver)
        assert b.status == 1
        assert abs(qp.objective(a.u) - qp.objective(b.u)) <= 1e-6 * abs(qp.objective(a.u))


def test_condensed_prediction_equals_rollout():
    rng = np.random.default_rng(0)
    x0, _, _, r, yaw = random_problem(rng)
    Ad, Bd = discrete_srb(MASS, world_inertia(INERTIA_B, yaw), r, yaw, 0.026)
    A_qp, B_qp = condensed(Ad, Bd, 10)
    U = rng.normal(0, 30, (10, 12))
    x, rollout = x0.copy(), []
    for k in range(10):
        x = Ad @ x + Bd @ U[k]
        rollout.append(x)
    np.testing.assert_allclose(A_qp @ x0 + B_qp @ U.reshape(-1), np.concatenate(rollout),
                               rtol=1e-12, atol=1e-12)


def test_zoh_equals_ode_integration():
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(1)
    x0, _, _, r, yaw = random_problem(rng)
    Iw = world_inertia(INERTIA_B, yaw)
    A, B = continuous_srb(MASS, Iw, r, yaw)
    u = rng.normal(0, 40, 12)
    sol = solve_ivp(lambda t, x: A @ x + B @ u, (0, 0.026), x0, rtol=1e-12, atol=1e-12)
    Ad, Bd = discrete_srb(MASS, Iw, r, yaw, 0.026)
    np.testing.assert_allclose(Ad @ x0 + Bd @ u, sol.y[:, -1], rtol=1e-9, atol=1e-10)


def test_srb_momentum_rate_equals_pinocchio_centroidal_dynamics(go2):
    import pinocchio as pin

    from controllers.base import RobotState

    model, data = go2.pin_model, go2.pin_model.createData()
    rng = np.random.default_rng(7)
    quat = np.array([1.0, *rng.normal(0, 0.1, 3)])
    quat /= np.linalg.norm(quat)
    state = RobotState(0.0, np.array([0.1, -0.2, 0.3]), quat, rng.normal(0, 0.3, 3),
                       rng.normal(0, 0.5, 3), go2.nominal_q + rng.normal(0, 0.1, 12),
                       rng.normal(0, 1.0, 12))
    q, v = go2.pin_q_v(state)
    kin = go2.kinematics(state)
    f = np.column_stack([rng.normal(0, 10, 4), rng.normal(0, 10, 4), rng.uniform(20, 60, 4)])
    # Contact forces as external forces on the calf joints, in the joint frames, at the feet.
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    for i, name in enumerate(go2.spec.foot_frames):
        frame = model.frames[model.getFrameId(name)]
        oMi = data.oMi[frame.parentJoint]
        lever = oMi.rotation.T @ (kin.foot_pos_w[i] - oMi.translation)
        f_loc = oMi.rotation.T @ f[i]
        fext[frame.parentJoint] += pin.Force(f_loc, np.cross(lever, f_loc))
    tau = np.concatenate([np.zeros(6), rng.normal(0, 5, model.nv - 6)])  # joints only: internal
    a = pin.aba(model, data, q, v, tau, fext)
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    dh_lin, dh_ang = np.array(data.dhg.linear), np.array(data.dhg.angular)
    com = kin.com_pos_w
    yaw = 0.3
    Iw = world_inertia(go2.inertia_body, yaw)
    A, B = continuous_srb(go2.mass, Iw, kin.foot_pos_w - com, yaw)
    x = np.zeros(13)
    x[12] = -9.81
    xdot = A @ x + B @ f.reshape(-1)
    np.testing.assert_allclose(go2.mass * xdot[9:12], dh_lin, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(Iw @ xdot[6:9], dh_ang, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_srb_accelerations_equal_pinocchio_rigid_body_at_yaw_and_angular_velocity(seed):
    """One free-flying rigid body (mass, body inertia) in Pinocchio, turned by a yaw
    that is not a multiple of pi/2 and spinning about a tilted axis, pushed by four
    foot forces: Pinocchio's forward dynamics (ABA) against the SRB's continuous model.

    The SRB's angular acceleration is :math:`I_w^{-1} \\sum_i r_i \\times f_i`, the
    Newton-Euler one without its gyroscopic term, which Euler's equations give in the
    body frame from :math:`I_b` alone (no world inertia):
    :math:`\\dot\\omega_{srb} - \\dot\\omega = R I_b^{-1} (\\omega_b \\times I_b \\omega_b)`.
    The Euler-angle rates :math:`R_z^T \\omega` are exact at zero roll and pitch, checked
    by central differences of Pinocchio's integrator."""
    import pinocchio as pin

    rng = np.random.default_rng(seed)
    yaw = rng.uniform(0.3, 1.2) * rng.choice([-1.0, 1.0]) + rng.integers(-1, 2) * np.pi
    omega_w = rng.normal(0.0, 2.0, 3)  # rad/s, world
    v_w = rng.normal(0.0, 0.5, 3)
    r = FEET + rng.normal(0.0, 0.04, (4, 3))  # feet relative to the CoM, world
    f = np.column_stack([rng.normal(0, 15, 4), rng.normal(0, 15, 4), rng.uniform(20, 80, 4)])

    model = pin.Model()
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(base, pin.Inertia(MASS, np.zeros(3), INERTIA_B), pin.SE3.Identity())
    data = model.createData()
    R = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
    q = np.concatenate([[0.1, -0.2, 0.3], pin.Quaternion(R).coeffs()])  # x, y, z, w
    v = np.concatenate([R.T @ v_w, R.T @ omega_w])  # free-flyer velocity: body frame
    wrench_w = np.concatenate([f.sum(0), np.cross(r, f).sum(0)])  # about the CoM, world
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[base] = pin.Force(R.T @ wrench_w[:3], R.T @ wrench_w[3:])  # body frame, at the CoM
    a = pin.aba(model, data, q, v, np.zeros(6), fext)
    omega_b = v[3:]
    domega_pin = R @ a[3:]
    acc_pin = R @ (a[:3] + np.cross(omega_b, v[:3]))  # classical acceleration of the CoM

    A, B = continuous_srb(MASS, world_inertia(INERTIA_B, yaw), r, yaw)
    x = np.concatenate([[0.0, 0.0, yaw], q[:3], omega_w, v_w, [-9.81]])
    xdot = A @ x + B @ f.reshape(-1)
    gyroscopic = R @ np.linalg.solve(INERTIA_B, np.cross(omega_b, INERTIA_B @ omega_b))
    assert np.linalg.norm(gyroscopic) > 1e-3 * np.linalg.norm(domega_pin)  # really spinning
    np.testing.assert_allclose(xdot[6:9], domega_pin + gyroscopic, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(xdot[9:12], acc_pin, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(xdot[3:6], v_w, rtol=1e-12)
    h = 1e-6
    rpy = [pin.rpy.matrixToRpy(pin.Quaternion(pin.integrate(model, q, s * h * v)[3:])
                               .toRotationMatrix()) for s in (1.0, -1.0)]
    rates = np.unwrap(np.array(rpy), axis=0)
    np.testing.assert_allclose(xdot[0:3], (rates[0] - rates[1]) / (2 * h), atol=1e-6)


def test_mass_and_inertia_come_from_pinocchio(go2):
    import pinocchio as pin

    model = go2.pin_model
    assert go2.mass == pytest.approx(pin.computeTotalMass(model))
    from controllers.stack import LocomotionController

    ctrl = LocomotionController(go2)
    assert ctrl.mpc.mass == go2.mass
    np.testing.assert_array_equal(ctrl.mpc.inertia_body, go2.inertia_body)


def _solve_once(mpc: ConvexMPC, seed: int = 2):
    x0, X_ref, contacts, r, yaw = random_problem(np.random.default_rng(seed))
    return mpc.solve(x0, X_ref, contacts, r, yaw), (x0, X_ref, contacts, r, yaw)


def test_logged_values_rebuild_the_qp_and_satisfy_kkt():
    mpc = ConvexMPC(CFG, MASS, INERTIA_B, 0.026)
    plan, _ = _solve_once(mpc)
    row = dict(zip(mpc.columns, mpc.plan_values(), strict=True))
    assert mpc.columns == plan_columns(10) and len(row) == len(mpc.columns)
    qp = rebuild_qp(row, CFG.state_weights, CFG.force_weight)
    u = plan.forces.reshape(-1)[qp.columns]
    sol = solve_qp(qp)
    np.testing.assert_allclose(u, sol.u, atol=1e-9)
    # KKT: H u + g + A_act^T lam = 0 with lam >= 0 on the active rows (upper fz, pyramid)
    # and lam <= 0 on active lower bounds fz = 0.
    grad = qp.H @ u + qp.g
    rows = [np.eye(qp.n)[i] for i in range(qp.n) if qp.ub[i] < 1e29 and u[i] >= qp.ub[i] - 1e-8]
    rows += [-np.eye(qp.n)[i] for i in range(qp.n) if qp.lb[i] > -1e29 and u[i] <= 1e-8]
    rows += [c for c in qp.C if c @ u >= -1e-8]
    from scipy.optimize import nnls

    A_act = np.array(rows).T if rows else np.zeros((qp.n, 0))
    res = nnls(A_act, -grad)[1] if rows else np.linalg.norm(grad)
    assert res <= 1e-8 * max(1.0, np.linalg.norm(qp.g))
    pred = np.array([row[f"ctrl.mpc.pred.9.{s}"] for s in STATE_NAMES])
    np.testing.assert_allclose(pred, qp.predict(u)[9, :12])


def test_late_solve_falls_back_to_shifted_plan():
    mpc = ConvexMPC(CFG, MASS, INERTIA_B, 0.026)
    first, args = _solve_once(mpc)
    mpc.config = dataclasses.replace(CFG, max_solve_time=0.0)
    second = mpc.solve(*args, steps_since_last=1)
    assert second.fallback and mpc.fallback_count == 1 and mpc.solve_index == 2
    np.testing.assert_array_equal(second.forces[:-1], first.forces[1:])
    np.testing.assert_array_equal(second.forces[-1], first.forces[-1])
    values = dict(zip(mpc.columns, mpc.plan_values(), strict=True))
    assert values["ctrl.mpc.fallback"] == 1.0 and values["ctrl.mpc.fallback_count"] == 1.0


def test_failed_solve_falls_back():
    mpc = ConvexMPC(CFG, MASS, INERTIA_B, 0.026)
    first, (x0, X_ref, contacts, r, yaw) = _solve_once(mpc)
    bad = x0.copy()
    bad[0] = np.nan
    second = mpc.solve(bad, X_ref, contacts, r, yaw, steps_since_last=2)
    assert second.fallback and mpc.fallback_count == 1
    np.testing.assert_array_equal(second.forces[:-2], first.forces[2:])


def test_no_stance_foot_is_a_free_fall():
    mpc = ConvexMPC(CFG, MASS, INERTIA_B, 0.026)
    x0, X_ref, _, r, yaw = random_problem(np.random.default_rng(4))
    plan = mpc.solve(x0, X_ref, np.zeros((10, 4), bool), r, yaw)
    assert plan.status == 0 and not plan.fallback and np.all(plan.forces == 0)
    np.testing.assert_allclose(plan.states[-1, 11], x0[11] - 9.81 * 0.26, rtol=1e-12)


def test_errors():
    with pytest.raises(ConfigError, match=r"state_weights: expected 12 non-negative numbers"):
        MPCConfig(state_weights=(1.0,) * 11).check()
    with pytest.raises(ConfigError, match="force_weight: expected a positive number, found 0"):
        ConvexMPC(MPCConfig(force_weight=0.0), MASS, INERTIA_B, 0.026)
    mpc = ConvexMPC(CFG, MASS, INERTIA_B, 0.026)
    mpc.reset()
    with pytest.raises(ConfigError, match="before the first solve"):
        mpc.plan_values()
    with pytest.raises(UnknownNameError, match="unknown QP solver 'qpoases'"):
        x0, X_ref, contacts, r, yaw = random_problem(np.random.default_rng(0))
        qp = build_qp(x0, X_ref, contacts, MASS, INERTIA_B, r, yaw, 0.026,
                      np.ones(12), 1e-5, 0.4, 200.0)
        solve_qp(qp, "qpoases")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"log row lacks MPC column 'ctrl.mpc.ref.0.roll'"):
        rebuild_qp({"t": 0.0}, CFG.state_weights, CFG.force_weight)


def test_plan_columns_layout():
    cols = plan_columns(10)
    assert len(cols) == len(set(cols))
    assert cols[0] == "ctrl.mpc.ref.0.roll" and f"ctrl.mpc.force.9.{LEGS[-1]}.z" in cols
    assert all(c.startswith("ctrl.mpc.") for c in cols)


def test_reference_model_reports_an_unsolved_problem(monkeypatch):
    from invopt.errors import InfeasibleFitError
    from invopt.testing.reference_mpc import ReferenceMPC

    ref = ReferenceMPC(10, np.asarray(CFG.state_weights), CFG.force_weight, CFG.mu)
    x0, X_ref, contacts, r, yaw = random_problem(np.random.default_rng(9))
    Ad, Bd = discrete_srb(MASS, world_inertia(INERTIA_B, yaw), r, yaw, 0.026)
    monkeypatch.setattr(ref.problem, "solve", lambda **kwargs: None)  # a solver that gave up
    with pytest.raises(InfeasibleFitError, match="reference MPC problem not solved"):
        ref.solve(x0, X_ref, contacts, Ad, Bd, CFG.f_max)
