"""The fast closed-loop paths equal what they replaced (equivalence, not timing).

Oracles: ``scipy.linalg.expm`` and matrix powers for the closed-form SRB matrices; one
``mj_step`` call for the harness's ``mj_step1``/``mj_step2`` split; Pinocchio for the
foot positions and CoM the harness now reads from MuJoCo; ``mj_contactForce`` rotated
by a matrix product for the contact forces, and that walk of the contact list for the
feet's contact sensors; a dict log for the LogRow log; NumPy
formulas for the row-by-row swing; and the final state of a 1 s MPC trot recorded
with the implementation before these changes.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.linalg import expm

from controllers.base import JointCommand, LogRow
from controllers.experiments.registry import default_config, get_entry, make_controller
from controllers.robots.mjcf import foot_geom_name
from controllers.sim import SimConfig, Simulator, run
from controllers.swing import swing_trajectory
from invopt.errors import InvoptError
from invopt.srb import condensed, condensed_srb, continuous_srb, discrete_srb, world_inertia

INERTIA_B = np.diag([0.11, 0.35, 0.38])
MASS = 16.085

# Final state (base pos, quat wxyz, lin vel, ang vel, q, dq) of the 1 s trot of
# ``_trot`` computed with the harness and stack before the speed-up (commit c04b595):
# Pinocchio kinematics per tick, expm SRB model, dict logs.
TROT_1S_FINAL = [
    0.4115029937992722, -0.0018530861683412527, 0.33655249401754656, 0.9986981045595426,
    -0.014407969713563614, 0.04892883830274947, -0.0006893041797853854, 0.9133639630398278,
    0.0018553921581757429, 0.07242665342959159, -1.4711873093281158, -0.11764782570228793,
    0.06140534602103108, 0.08863775443704736, 0.7888120266833141, -2.0888061314604696,
    -0.03736844461482008, 0.8025451158526685, -1.5760670614736758, 0.07907708283833205,
    0.6737176571645821, -1.2688781777792293, 0.0004909343586448531, 0.6806902515447265,
    -1.8082433294471014, 2.547600276237082, -5.985760177070709, -4.271481841545653,
    1.4182492187696945, 3.7910060761366173, -1.1931373232092533, 1.4263457518632563,
    2.9272165127005993, -0.265052933645797, 0.6575829008987618, -4.0501791607714885,
    -5.456576427874579,
]
STATE_FIELDS = ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "q", "dq")


def _trot(go2, duration: float = 1.0):
    cfg = get_entry("mpc").apply_command(default_config("mpc", go2), gait="trot", vx=1.0)
    # no wall-clock fallbacks; the floor as the ground (the behaviour recorded in
    # TROT_1S_FINAL, before the ground-plane estimate existed)
    cfg = dataclasses.replace(cfg.with_mpc(max_solve_time=10.0),
                              ground=dataclasses.replace(cfg.ground, estimate=False))
    return run(make_controller("mpc", go2, cfg), go2, SimConfig(duration=duration,
                                                                 initial="stand"))


@pytest.fixture(scope="module")
def trot_log(go2):
    return _trot(go2).log


def _random_srb(rng):
    r = rng.uniform(-0.3, 0.3, (4, 3))
    r[:, 2] -= 0.3
    yaw = rng.uniform(-np.pi, np.pi)
    return MASS, world_inertia(INERTIA_B, yaw), r, yaw


def test_closed_form_srb_equals_expm_and_matrix_powers():
    rng = np.random.default_rng(0)
    for _ in range(20):
        mass, Iw, r, yaw = _random_srb(rng)
        dt = rng.uniform(0.005, 0.05)
        A, B = continuous_srb(mass, Iw, r, yaw)
        M = np.zeros((25, 25))
        M[:13, :13], M[:13, 13:] = A, B
        E = expm(dt * M)
        Ad, Bd = discrete_srb(mass, Iw, r, yaw, dt)
        np.testing.assert_allclose(Ad, E[:13, :13], rtol=0, atol=1e-13)
        np.testing.assert_allclose(Bd, E[:13, 13:], rtol=0, atol=1e-13 * np.abs(Bd).max())
        A_ref, B_ref = condensed(E[:13, :13], E[:13, 13:], 10)
        A_qp, B_qp = condensed_srb(mass, Iw, r, yaw, dt, 10)
        np.testing.assert_allclose(A_qp, A_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(B_qp, B_ref, rtol=0, atol=1e-12 * np.abs(B_ref).max())
        assert np.allclose(np.linalg.matrix_power(A, 3), 0.0)  # the structure used


def test_split_physics_step_is_bit_identical_to_mj_step(go2):
    sims = [Simulator(go2, SimConfig(initial="stand")) for _ in range(2)]
    for sim in sims:
        sim.reset()
    rng = np.random.default_rng(1)
    for k in range(300):
        kp, kd = rng.uniform(20, 60, 12), rng.uniform(0.5, 2.0, 12)
        ctrl = rng.normal(0, 3, 12) + kp * go2.nominal_q
        push = [0.0, 40.0 * (k % 100 < 20), 0.0]
        for i, sim in enumerate(sims):
            m, d = sim.model, sim.data
            if i == 1:
                mujoco.mj_step1(m, d)
                mujoco.mj_subtreeVel(m, d)
            d.ctrl[:] = ctrl
            m.actuator_biasprm[:, 1], m.actuator_biasprm[:, 2] = -kp, -kd
            d.xfrc_applied[sim.base_body, :3] = push
            if i == 0:
                mujoco.mj_step(m, d, 2)
            else:
                mujoco.mj_step2(m, d)
                mujoco.mj_step(m, d, 1)
    a, b = (s.data for s in sims)
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel)


def test_logged_kinematics_equal_pinocchio(go2, trot_log):
    log = trot_log
    fields = {f: log.field(f) for f in (*STATE_FIELDS, "foot_pos", "com_pos", "com_vel")}
    for k in range(0, len(log), 7):
        state = go2.state_from_pin(*go2.pin_q_v(_state(go2, fields, k)))
        kin = go2.kinematics(state)
        np.testing.assert_allclose(fields["foot_pos"][k], kin.foot_pos_w, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fields["com_pos"][k], kin.com_pos_w, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fields["com_vel"][k], kin.com_vel_w, rtol=0, atol=1e-11)


def _state(go2, fields, k):
    from controllers.base import RobotState

    return RobotState(k / 500.0, *(np.array(fields[f][k]) for f in STATE_FIELDS))


def test_trot_matches_the_log_before_the_speed_up(trot_log):
    last = np.concatenate([trot_log.field(f)[-1] for f in STATE_FIELDS])
    assert len(trot_log) == 500
    np.testing.assert_allclose(last, TROT_1S_FINAL, rtol=1e-9, atol=1e-9)


def _read(sim, m, d) -> tuple[np.ndarray, np.ndarray]:
    """The contact-list walk's flags (4,) and forces on the feet (4, 3) as arrays."""
    on, total = sim.contacts.read(m, d)
    return np.array(on), np.array(total).reshape(4, 3)


def test_contact_forces_equal_matrix_rotated_mj_contact_force(go2):
    sim = Simulator(go2, SimConfig(initial="stand"))
    sim.reset()
    m, d = sim.model, sim.data
    m.actuator_biasprm[:, 1], m.actuator_biasprm[:, 2] = -80.0, -2.0
    d.ctrl[:] = 80.0 * go2.nominal_q
    d.xfrc_applied[sim.base_body, :3] = [30.0, -20.0, 0.0]
    foot_geoms = {m.geom(foot_geom_name(f)).id: i for i, f in enumerate(go2.feet)}
    f6 = np.zeros(6)
    for _ in range(100):
        mujoco.mj_step(m, d, 3)
        flags, forces = _read(sim, m, d)
        ref_flags, ref = np.zeros(4, bool), np.zeros((4, 3))
        for k in range(d.ncon):  # the floor is geom1, a foot sphere geom2
            foot = foot_geoms[int(d.contact.geom[k, 1])]
            mujoco.mj_contactForce(m, d, k, f6)
            ref_flags[foot] = True
            ref[foot] += d.contact.frame[k].reshape(3, 3).T @ f6[:3]
        assert np.array_equal(flags, ref_flags)
        np.testing.assert_allclose(forces, ref, rtol=0, atol=1e-9)
    assert flags.all() and forces[:, 2].sum() > 0.5 * go2.mass * 9.81


def test_contact_sensors_equal_the_contact_walk(go2):
    """The harness's contact reading (the feet's MuJoCo contact sensors) equals the contact
    list walked with mj_contactForce, through lift-offs, touchdowns and pushes."""
    from controllers.sim.terrain import make_terrain

    rng = np.random.default_rng(3)
    for terrain in (None, make_terrain("stairs")):
        sim = Simulator(go2, SimConfig(initial="stand"), terrain=terrain)
        sim.reset()
        m, d = sim.model, sim.data
        assert sim.contacts.sensors is not None
        m.actuator_biasprm[:, 1], m.actuator_biasprm[:, 2] = -60.0, -1.5
        seen = set()
        for k in range(600):
            q = go2.nominal_q + 0.4 * np.sin(0.02 * k + np.arange(12)) * (k % 200 > 100)
            d.ctrl[:] = 60.0 * q + rng.normal(0, 2, 12)
            d.xfrc_applied[sim.base_body, :3] = [0.0, 40.0 * (k % 150 < 10), 0.0]
            mujoco.mj_step(m, d, 2)
            flags, forces = _read(sim, m, d)
            s_flags, s_forces = sim.contacts.from_sensor_rows(sim.contacts.sensor_view(d)[None])
            np.testing.assert_array_equal(s_flags[0], flags)
            np.testing.assert_allclose(s_forces[0], forces, rtol=0, atol=1e-9)
            seen.add(tuple(flags))
        assert len(seen) > 2  # feet on and off the ground


@dataclasses.dataclass(frozen=True)
class _NoConfig:
    """The logging controller has no settings."""


class _Logging:
    """A fixed joint-PD hold logging ``ctrl.a`` (changes every 5 ticks) and ``ctrl.b``
    (every tick) as a dict, a LogRow, or a LogRow holding ``ctrl.a``."""

    name, control_hz, config = "logging", 500.0, _NoConfig()

    def __init__(self, go2, mode: str, bad: str = "") -> None:
        self.q, self.mode, self.bad = go2.nominal_q.copy(), mode, bad
        self.names, self.tick = ("ctrl.a", "ctrl.b"), 0
        self.held = np.zeros(1)

    def reset(self, state) -> None:
        """Nothing to reset."""

    def step(self, state):
        z = np.zeros(12)
        k, self.tick = self.tick, self.tick + 1
        if k % 5 == 0:
            self.held = np.array([float(state.q[2])])  # a new object when the value changes
        a, b = float(self.held[0]), float(state.t)
        if self.mode == "dict":
            log = {"ctrl.a": a, "ctrl.b": b}
        elif self.mode == "row":
            log = LogRow(self.names, np.array([a, b, 0.0] if self.bad else [a, b]))
        else:
            held = None if self.bad and k == 3 else self.held
            log = LogRow(self.names, np.array([b]), held=held)
        return JointCommand(z, self.q, z, np.full(12, 60.0), np.full(12, 2.0), log=log)


def test_log_row_logs_what_a_dict_logs(go2):
    cfg = SimConfig(duration=0.2, initial="stand")
    a = run(_Logging(go2, "dict"), go2, cfg).log.frame
    timing = ("sim.compute_time", "sim.compute_cpu_time", "sim.jit")  # the machine's
    cols = [c for c in a.columns if c not in timing]
    for mode in ("row", "held"):
        b = run(_Logging(go2, mode), go2, cfg).log.frame
        assert list(a.columns) == list(b.columns)
        assert a[cols].equals(b[cols]), mode
    assert a["ctrl.a"].nunique() > 10  # the held value did change
    row = LogRow(("ctrl.x", "ctrl.y", "ctrl.z"), np.array([-2.0, 4.0]), held=np.array([1.5]))
    assert dict(row) == {"ctrl.x": 1.5, "ctrl.y": -2.0, "ctrl.z": 4.0} and len(row) == 3


def test_log_row_with_the_wrong_length_is_rejected(go2):
    with pytest.raises(InvoptError, match="expected 2 values for its 2 names"):
        run(_Logging(go2, "row", bad="length"), go2, SimConfig(duration=0.01))
    with pytest.raises(InvoptError, match="expected 1 held values, found 0"):
        run(_Logging(go2, "held", bad="held"), go2, SimConfig(duration=0.02))


def test_row_by_row_swing_equals_array_formulas():
    rng = np.random.default_rng(3)
    p0, pf = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    phase, T, h = np.array([0.0, 0.3, 0.5, 0.85]), 0.13, 0.08
    p, v = swing_trajectory(p0, pf, phase, T, h)
    phi = np.clip(phase, 0, 1)
    s, ds = phi * phi * (3 - 2 * phi), 6 * phi * (1 - phi)
    d = pf - p0
    zph = np.where(phase < 0.5, 2 * phase, 2 * phase - 1)
    sz, dsz = zph * zph * (3 - 2 * zph), 6 * zph * (1 - zph)
    span = np.where(phase < 0.5, h, d[:, 2] - h)
    p_ref = p0 + s[:, None] * d
    p_ref[:, 2] = np.where(phase < 0.5, p0[:, 2], p0[:, 2] + h) + sz * span
    v_ref = (ds / T)[:, None] * d
    v_ref[:, 2] = 2 * dsz * span / T
    np.testing.assert_array_equal(p, p_ref)
    np.testing.assert_array_equal(v, v_ref)
    # the broadcasting path (per-leg durations) agrees with the (4, 3) fast path
    p2, v2 = swing_trajectory(p0, pf, phase, np.full(4, T), h)
    np.testing.assert_array_equal(p, p2)
    np.testing.assert_array_equal(v, v2)
