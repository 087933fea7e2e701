"""Robots: Pinocchio and MuJoCo agree; constants agree with the compiled models."""

from __future__ import annotations

import pickle

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controllers.base import RobotState
from controllers.robots import ROBOTS, load_robot, robot_spec
from controllers.robots.mjcf import foot_geom_name, foot_site_name
from controllers.robots.spec import RobotSpec
from controllers.robots.urdf import _fix_inertia, prepare_urdf, read_urdf
from invopt.errors import ConfigError, InvoptError, UnknownNameError
from invopt.rotations import quat_to_rot


def _random_state(robot, rng: np.random.Generator) -> RobotState:
    model = robot.pin_model
    lo = model.lowerPositionLimit[robot.pin_q_idx]
    hi = model.upperPositionLimit[robot.pin_q_idx]
    quat = rng.normal(size=4)
    return RobotState(
        0.0,
        rng.normal(size=3),
        quat / np.linalg.norm(quat),
        rng.normal(size=3),
        rng.normal(size=3),
        rng.uniform(lo, hi),
        rng.normal(size=12),
    )


def _mj(robot, state: RobotState):
    model = robot.mj_model()
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = robot.mujoco_qpos_qvel(state)
    mujoco.mj_forward(model, data)
    return model, data


def _T(robot, state: RobotState) -> np.ndarray:
    """v_mujoco = T v_pinocchio."""
    T = np.zeros((18, 18))
    T[0:3, 0:3] = quat_to_rot(state.base_quat)
    T[3:6, 3:6] = np.eye(3)
    T[robot.mj_v_idx, robot.pin_v_idx] = 1.0
    return T


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def test_total_mass_agrees(robot):
    model = robot.mj_model()
    m_mj = float(model.body_mass.sum())
    m_pin = sum(inertia.mass for inertia in robot.pin_model.inertias)
    assert abs(m_mj - m_pin) <= 1e-9 * m_pin
    assert robot.mass == pytest.approx(m_pin, rel=1e-12)


def test_foot_positions_agree_on_100_random_configurations(robot):
    rng = np.random.default_rng(1)
    model = robot.mj_model()
    data = mujoco.MjData(model)
    sites = [model.site(foot_site_name(f)).id for f in robot.feet]
    worst = 0.0
    for _ in range(100):
        state = _random_state(robot, rng)
        data.qpos[:], data.qvel[:] = robot.mujoco_qpos_qvel(state)
        mujoco.mj_kinematics(model, data)
        worst = max(worst, np.abs(data.site_xpos[sites] - robot.foot_positions(state)).max())
    assert worst < 1e-9


def test_foot_velocities_agree_on_random_states(robot):
    rng = np.random.default_rng(2)
    for _ in range(20):
        state = _random_state(robot, rng)
        model, data = _mj(robot, state)
        vel = np.empty(6)
        for i, foot in enumerate(robot.feet):
            mujoco.mj_objectVelocity(
                model, data, mujoco.mjtObj.mjOBJ_SITE, model.site(foot_site_name(foot)).id, vel, 0
            )
            np.testing.assert_allclose(robot.foot_velocities(state)[i], vel[3:], atol=1e-9)


def test_leg_jacobians_agree_with_mujoco_site_jacobians(robot):
    state = _random_state(robot, np.random.default_rng(3))
    model, data = _mj(robot, state)
    J = robot.leg_jacobians(state)
    jacp = np.zeros((3, model.nv))
    for i, foot in enumerate(robot.feet):
        mujoco.mj_jacSite(model, data, jacp, None, model.site(foot_site_name(foot)).id)
        np.testing.assert_allclose(J[i], jacp[:, robot.mj_v_idx[3 * i : 3 * i + 3]], atol=1e-12)


def test_mass_matrix_and_gravity_agree(robot):
    rng = np.random.default_rng(4)
    pm, pd = robot.pin_model, robot.pin_model.createData()
    for _ in range(10):
        state = _random_state(robot, rng)
        state.base_lin_vel[:] = state.base_ang_vel[:] = state.dq[:] = 0.0
        model, data = _mj(robot, state)
        M_mj = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M_mj)
        T = _T(robot, state)
        q, _ = robot.pin_q_v(state)
        M_pin = pin.crba(pm, pd, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        M_from_mj = T.T @ M_mj @ T
        assert np.linalg.norm(M_pin - M_from_mj) <= 1e-6 * np.linalg.norm(M_pin)
        g_pin = pin.computeGeneralizedGravity(pm, pd, q)
        g_from_mj = T.T @ data.qfrc_bias
        assert np.linalg.norm(g_pin - g_from_mj) <= 1e-6 * np.linalg.norm(g_pin)


def test_com_agrees_with_mujoco_subtree(robot):
    state = _random_state(robot, np.random.default_rng(5))
    model, data = _mj(robot, state)
    mujoco.mj_subtreeVel(model, data)
    base = model.body(robot.spec.base_link).id
    com, vcom = robot.com(state)
    np.testing.assert_allclose(com, data.subtree_com[base], atol=1e-9)
    np.testing.assert_allclose(vcom, data.subtree_linvel[base], atol=1e-9)


def test_state_round_trips_through_mujoco_and_pinocchio(robot):
    rng = np.random.default_rng(6)
    state = _random_state(robot, rng)
    model = robot.mj_model()
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = robot.mujoco_qpos_qvel(state)
    back = robot.state_from_mujoco(data)
    for name in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq"):
        np.testing.assert_allclose(getattr(back, name), getattr(state, name), atol=1e-12)
    q, v = robot.pin_q_v(state)
    np.testing.assert_allclose(q[3:7], [*state.base_quat[1:], state.base_quat[0]])
    R = quat_to_rot(state.base_quat)
    np.testing.assert_allclose(R @ v[0:3], state.base_lin_vel, atol=1e-12)
    back = robot.state_from_pin(q, v)
    for name in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq"):
        np.testing.assert_allclose(getattr(back, name), getattr(state, name), atol=1e-12)
    # joint order is mapped by name, not by position
    for k, jname in enumerate(robot.joint_names):
        jid = robot.pin_model.getJointId(jname)
        assert q[robot.pin_model.joints[jid].idx_q] == state.q[k]


def test_constants_agree_with_compiled_models(robot):
    spec = robot.spec
    model = robot.mj_model()
    pm = robot.pin_model
    for k, name in enumerate(robot.joint_names):
        jid = pm.getJointId(name)
        assert pm.effortLimit[pm.joints[jid].idx_v] == pytest.approx(robot.torque_limits[k])
        act = model.actuator(name)
        limit = robot.torque_limits[k]
        np.testing.assert_allclose(act.forcerange, [-limit, limit])
        assert model.dof_armature[model.joint(name).dofadr[0]] == robot.armature[k]
        lo, hi = model.joint(name).range
        assert lo <= robot.nominal_q[k] <= hi and lo <= robot.crouch_q[k] <= hi
    assert model.opt.timestep == 0.001
    for foot in robot.feet:
        assert model.geom(foot_geom_name(foot)).size[0] == spec.foot_radius
    assert robot.joint_names[:3] == ("FR_hip_joint", "FR_thigh_joint", "FR_calf_joint")
    assert robot.joint_names[6:9] == ("RR_hip_joint", "RR_thigh_joint", "RR_calf_joint")
    # nominal stance: feet straight below the hips, on the ground
    feet = robot.foot_positions(robot.standing_state())
    np.testing.assert_allclose(feet[:, 2], robot.foot_radius, atol=1e-12)
    assert np.linalg.eigvalsh(robot.inertia_body).min() > 0


def test_urdf_is_found_in_the_installed_distribution(robot):
    assert robot.urdf_path.is_file()
    assert "example-robot-data" in robot.urdf_path.as_posix()
    assert "package://" not in prepare_urdf(robot.spec)


def test_go1_dummy_base_inertia_is_made_valid():
    spec = robot_spec("go1")
    raw = read_urdf(spec)[1]
    assert 'ixx="1e-6" ixy="1e-6"' in raw  # the source is singular (all entries equal)
    fixed = prepare_urdf(spec)
    assert 'ixx="1e-06" ixy="0.0" ixz="0.0"' in fixed
    base = load_robot("go1").pin_model.inertias[1]
    assert np.linalg.eigvalsh(base.inertia).min() > 0


def test_collision_meshes_build_and_only_touch_the_floor():
    robot = load_robot("go2")
    model = robot.mj_model(collision_meshes=True)
    assert model.nmesh > 0
    data = mujoco.MjData(model)
    state = robot.standing_state(robot.crouch_q)
    state.base_pos[2] = 1.0
    data.qpos[:], data.qvel[:] = robot.mujoco_qpos_qvel(state)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0  # in the air, legs folded onto the body: no self-contacts
    state.base_pos[2] = 0.0
    data.qpos[:], data.qvel[:] = robot.mujoco_qpos_qvel(state)
    mujoco.mj_forward(model, data)
    floor = model.geom("floor").id
    assert data.ncon > 0
    assert all(floor in (c.geom1, c.geom2) for c in data.contact)


def test_robot_pickles_as_its_spec(go2):
    go2.foot_positions(go2.standing_state())  # models built
    clone = pickle.loads(pickle.dumps(go2))
    assert clone.spec == go2.spec
    np.testing.assert_array_equal(clone.foot_positions(clone.standing_state()),
                                  go2.foot_positions(go2.standing_state()))


def test_unknown_robot_is_rejected_with_the_valid_names():
    with pytest.raises(UnknownNameError, match=r"unknown robot 'spot'; valid names: go2, go1, a1"):
        load_robot("spot")


def test_bad_terrain_is_rejected(go2):
    with pytest.raises(ConfigError, match="terrain: expected a callable"):
        go2.mj_model(terrain="stairs")


def test_inertia_fix_of_a_missing_link_is_rejected():
    with pytest.raises(InvoptError, match="link 'nolink' with an <inertia> not found"):
        _fix_inertia("<robot></robot>", "nolink", (1.0,) * 6)


def test_missing_urdf_is_reported():
    spec = RobotSpec("x", "nowhere/x.urdf", (0, 0, 0), (0, 0, 0), (1, 1, 1), (0, 0, 0), 0.02)
    with pytest.raises(InvoptError, match="URDF of robot 'x' not found"):
        read_urdf(spec)


def test_kinematics_of_a_shared_robot_are_thread_safe(go2):
    """Threads evaluating different states on one robot (as a threaded executor's runs do)
    get each state's own kinematics."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(11)
    states = [_random_state(go2, rng) for _ in range(8)]
    expected = [go2.kinematics(s).foot_pos_w.copy() for s in states]

    def run(i: int) -> bool:
        return all(np.array_equal(go2.kinematics(states[(i + k) % 8]).foot_pos_w,
                                  expected[(i + k) % 8]) for k in range(400))

    with ThreadPoolExecutor(4) as pool:
        assert all(pool.map(run, range(4)))


@pytest.mark.parametrize("name", ["go2", "go1", "a1"])
def test_tree_kinematics_equal_pinocchios_algorithms(name):
    """The compiled pass over the tree (controllers.robots.kinematics_kernel.tree_kinematics)
    against Pinocchio's forwardKinematics, frame Jacobians and centerOfMass, at random
    poses, twists, joint angles and rates: every quantity to round-off."""
    robot = load_robot(name)
    kin = robot._kin
    assert kin._tree is not None
    data = kin._model.createData()
    rng = np.random.default_rng(3)
    for _ in range(20):
        quat = rng.normal(size=4)
        buf = np.concatenate([rng.normal(size=3), quat / np.linalg.norm(quat),
                              rng.normal(size=6), rng.uniform(-2.0, 2.0, 12),
                              rng.normal(size=12)])
        tree, ref = kin._evaluate(buf, data), kin._evaluate_pinocchio(buf, data)
        for field, a, b in zip(tree._fields, tree, ref, strict=True):
            scale = max(float(np.abs(b).max()), 1.0)
            assert np.abs(np.asarray(a) - np.asarray(b)).max() <= 1e-13 * scale, field


def test_a_model_with_other_joints_uses_pinocchios_algorithms():
    """A revolute joint about a skew axis is not in the compiled pass: the kinematics fall
    back to Pinocchio's own algorithms (no approximation)."""
    from controllers.robots.kinematics import _tree_arrays

    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.addJoint(root, pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, 0.8])),
                   pin.SE3.Identity(), "skew")
    assert _tree_arrays(model, [], np.zeros(0, np.int64)) is None
    go2 = load_robot("go2")
    assert _tree_arrays(go2.pin_model, go2._kin._frames, go2.pin_v_idx) is not None
