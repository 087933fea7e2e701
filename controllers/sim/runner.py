"""Closed-loop runs in MuJoCo: :class:`Simulator`, :func:`run`, :class:`SimResult`.

Timing. Physics runs at ``physics_hz`` (1 kHz), the controller at its own
``control_hz`` (500 Hz by default). At control tick :math:`k` (time
:math:`t_k = k / f_c`) the harness reads the true state, logs it, gives the
controller a (possibly noisy) copy, loads the returned :class:`JointCommand`
into the motor model and advances ``physics_hz / control_hz`` physics steps
with one ``mj_step`` call. The motor model (MuJoCo actuators, see
:mod:`controllers.robots.mjcf`) evaluates at every physics step

.. math::

    \\tau = \\mathrm{clip}(\\tau_{ff} + K_p (q_{des} - q) + K_d (\\dot q_{des} - \\dot q),
    -\\tau_{max}, \\tau_{max}).

Logged ``tau`` is this torque **at the first physics step of the tick** (the
logged state's torque, MuJoCo's ``actuator_force``). ``contact`` and
``contact_force`` are MuJoCo's contacts and constraint forces of the last physics
step before the tick (the step from :math:`t_k - 1` ms to :math:`t_k`; at
:math:`t_0`, of the initial state), which saves a second ``mj_forward`` per tick; they
are the feet's MuJoCo contact sensors (:mod:`controllers.sim.contacts`).

Per tick the first physics step is split, ``mj_step1`` (positions and velocities of
the tick's state) before the controller and ``mj_step2`` (motors, constraints,
integration) after it, then ``mj_step`` advances the remaining steps: bit for bit
the same physics as one ``mj_step`` call, and the logged foot positions
(``site_xpos`` of the foot sites), CoM position and velocity (``subtree_com``,
``subtree_linvel`` of the base) are MuJoCo's of the logged state, with no extra
kinematics pass. A fall (base height below ``fall_height_min`` or tilt above
``fall_tilt_max``) is logged at the tick where it is detected, recorded in
``meta.fall`` and ends the run (that tick's command is logged, not applied).

Each ``controller.step`` is timed in wall time and in thread CPU time, and ticks with
Numba compilation are flagged (:mod:`controllers.sim.timing`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from controllers.base import Controller, JointCommand, RobotState
from controllers.robots import Robot
from controllers.robots.mjcf import foot_site_name
from controllers.sim.config import SensorNoise, SimConfig
from controllers.sim.contacts import FootContacts
from controllers.sim.recorder import Recorder
from controllers.sim.timing import JitWatch, machine
from invopt.config import to_dict
from invopt.errors import InvoptError, ShapeError
from invopt.log import Log, LogMeta

__all__ = ["SimResult", "Simulator", "run"]

TAU_SAMPLE = "first physics step of each control tick"
_EPS = 1e-9  # s, tolerance of push windows against tick times (k / control_hz)


@dataclasses.dataclass(frozen=True)
class SimResult:
    """Outcome of a closed-loop run.

    Attributes
    ----------
    log : Log
        Every control tick (see :mod:`invopt.log`).
    fell : bool
        Whether a fall was detected (``log.meta.fall`` holds time and reason).
    real_time_factor : float
        Simulated time over wall time of the loop (controller included).
    wall_time : float
        Wall time of the loop, s.
    """

    log: Log
    fell: bool
    real_time_factor: float
    wall_time: float

    def summary(self) -> str:
        """A few lines for the console."""
        log = self.log
        z = log.field("base_pos")[:, 2]
        tail = z[log.t >= log.t[-1] - min(5.0, log.t[-1] / 2)]
        sim_time = log.t[-1] + 1 / log.meta.control_hz
        lines = [
            f"{log.meta.controller} on {log.meta.robot}: {sim_time:.3f} s simulated"
            f" in {self.wall_time:.2f} s (real-time factor {self.real_time_factor:.1f})",
            f"base height: final {z[-1]:.4f} m, last {tail.size} ticks mean {tail.mean():.4f} m, "
            f"range {np.ptp(tail) * 1000:.2f} mm",
        ]
        lines.append(self.tracking_line())
        if self.fell:
            lines.append(f"FELL at t = {log.meta.fall['t']:.3f} s: {log.meta.fall['reason']}")
        return "\n".join(lines)

    def tracking_line(self) -> str:
        """Mean measured velocity (heading frame) and yaw rate against the command, from
        t = 1 s (or the second half of a shorter run): the command comes from the log's
        ``cmd_vel`` or ``ctrl.cmd`` columns; a controller without one holds still."""
        log = self.log
        t = log.t
        window = t >= min(1.0, t[-1] / 2)
        w, x, y, z = log.field("base_quat")[window].T
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        v = log.field("base_lin_vel")[window]
        measured = (float(np.mean(np.cos(yaw) * v[:, 0] + np.sin(yaw) * v[:, 1])),
                    float(np.mean(-np.sin(yaw) * v[:, 0] + np.cos(yaw) * v[:, 1])),
                    float(np.mean(log.field("base_ang_vel")[window, 2])))
        cols = log.frame.columns
        command = None
        for names in (("cmd_vel.x", "cmd_vel.y", "cmd_vel.yaw"),
                      ("ctrl.cmd.vx", "ctrl.cmd.vy", "ctrl.cmd.yaw_rate")):
            if all(n in cols for n in names):
                command = log.frame.loc[window, list(names)].to_numpy(float).mean(axis=0)
        start = float(t[window][0])
        if command is None:
            return (f"tracking (from t = {start:.2g} s; no velocity command: holds still): mean "
                    f"vx {measured[0]:+.3f} m/s, vy {measured[1]:+.3f} m/s, yaw rate "
                    f"{measured[2]:+.3f} rad/s")
        return (f"tracking (from t = {start:.2g} s, measured vs command): mean vx "
                f"{measured[0]:+.3f} vs {command[0]:+.3f} m/s, vy {measured[1]:+.3f} vs "
                f"{command[1]:+.3f} m/s, yaw rate {measured[2]:+.3f} vs {command[2]:+.3f} rad/s")


class Simulator:
    """A robot's MuJoCo world, ready to run controllers in closed loop.

    Parameters
    ----------
    robot : Robot
        The robot.
    config : SimConfig
        Run settings.
    terrain : callable, optional
        Passed to :meth:`Robot.mj_model`. A terrain of :mod:`controllers.sim.terrain`
        (anything with ``place(robot, state)`` and ``height(x, y)``) also places the
        initial pose on its ground, and falls are then judged by the height above it.
    """

    def __init__(self, robot: Robot, config: SimConfig | None = None, terrain: Any = None):
        import mujoco

        self._mujoco = mujoco
        self.robot = robot
        self.config = SimConfig() if config is None else config
        self.terrain = terrain
        self.model = robot.mj_model(terrain, self.config.collision_meshes)
        self.model.opt.timestep = 1.0 / self.config.physics_hz
        self.data = mujoco.MjData(self.model)
        self.contacts = FootContacts(self.model, robot.feet)
        self.base_body = self.model.body(robot.spec.base_link).id
        self.foot_sites = np.array([self.model.site(foot_site_name(f)).id for f in robot.feet])
        self._ground_height = getattr(terrain, "height", None)  # falls judged above it

    def reset(self) -> RobotState:
        """Put the robot in its initial pose, at rest on the floor; return the state."""
        robot = self.robot
        q0 = robot.crouch_q if self.config.initial == "crouch" else robot.nominal_q
        self._mujoco.mj_resetData(self.model, self.data)
        state = robot.standing_state(q0)
        if hasattr(self.terrain, "place"):
            state = self.terrain.place(robot, state)
        self.data.qpos[:], self.data.qvel[:] = robot.mujoco_qpos_qvel(state)
        self._mujoco.mj_forward(self.model, self.data)
        return robot.state_from_mujoco(self.data, t=0.0)

    def run(self, controller: Controller) -> SimResult:
        """Run ``controller`` for ``config.duration`` seconds (or until a fall).

        A controller with an ``attach_world(model, data, base_body, seed)`` method (one that
        simulates its own sensors, e.g. the height scanner of
        :mod:`controllers.perception`) gets this world first: ``data`` holds each tick's
        positions when ``step`` is called.
        """
        cfg = self.config
        nstep = cfg.steps_per_tick(controller.control_hz)
        n = round(cfg.duration * controller.control_hz)
        rec = Recorder(n)
        rng = np.random.default_rng(cfg.seed)
        state = self.reset()
        attach = getattr(controller, "attach_world", None)
        if attach is not None:  # a controller with simulated sensors (perception)
            attach(self.model, self.data, self.base_body, cfg.seed)
        controller.reset(_noisy(state, cfg.noise, rng))
        start = time.perf_counter()
        rec.push[:] = self._push_schedule(n, controller.control_hz)
        self._machine = machine()  # where and under which load the compute time is measured
        with JitWatch() as jit:
            fall = self._loop(controller, rec, nstep, rng)
        rec.jit = jit.flags(rec.tick_start, rec.compute_time)
        rec.finish()  # held log values to one row per tick: part of the run's cost
        wall = time.perf_counter() - start
        sim_time = rec.count / controller.control_hz
        log = rec.to_log(self._meta(controller, rec, fall))
        return SimResult(log, fall is not None, sim_time / max(wall, 1e-12), wall)

    def _loop(self, controller: Controller, rec: Recorder, nstep: int,
              rng: np.random.Generator) -> dict[str, Any] | None:
        """The control ticks (module docstring); returns the fall, if any.

        Per tick the MuJoCo values (foot sites, base subtree CoM and velocity, the feet's
        contact sensors) are one row copy, stored into the recorder's fields after the last
        tick (:meth:`_store_mujoco_rows`).
        """
        d = self.data
        lo, hi = int(self.foot_sites.min()), int(self.foot_sites.max())
        sites = d.site_xpos[lo : hi + 1].reshape(-1)  # a view: the foot sites' row block
        sources = [sites, d.subtree_com[self.base_body], d.subtree_linvel[self.base_body]]
        if self.contacts.sensors is not None:  # contact sensors: last physics step's values
            sources.append(self.contacts.sensor_view(d))  # (mj_step1 does not change them)
        mj_rows = np.empty((rec.n, sum(a.size for a in sources)))
        contacts: list[tuple[list[bool], list[float]]] | None = (
            None if self.contacts.sensors is not None else [])
        fall = self._ticks(controller, rec, nstep, rng, tuple(sources), mj_rows, contacts)
        self._store_mujoco_rows(rec, mj_rows, contacts, lo, sites.size)
        return fall

    def _ticks(self, controller: Controller, rec: Recorder, nstep: int,
               rng: np.random.Generator, sources: tuple[np.ndarray, ...], mj_rows: np.ndarray,
               contacts: list) -> dict[str, Any] | None:
        mj, m, d, robot = self._mujoco, self.model, self.data, self.robot
        self._gains: tuple[Any, Any] = (None, None)  # gains loaded into biasprm
        self._targets: tuple[Any, Any] = (None, None)  # read-only finite q_des, dq_des
        self._ctrl, self._biasprm = d.ctrl, self.model.actuator_biasprm
        self._zeros_nu = np.zeros(self.model.nu)
        hz, noise, tau = float(controller.control_hz), self.config.noise, rec.fields["tau"]
        read_state = robot.mujoco_state_reader(d, d.cvel[self.base_body, :3])  # after step1
        read_contacts = self.contacts.read
        force, push, xfrc = d.actuator_force, rec.push, d.xfrc_applied[self.base_body, :3]
        clock, noisy, concatenate = time.perf_counter, noise.any, np.concatenate
        cpu, cpu_time, tick_start = time.thread_time, rec.compute_cpu_time, rec.tick_start
        append = None if contacts is None else contacts.append
        step1, step2, step, subtree_vel = mj.mj_step1, mj.mj_step2, mj.mj_step, mj.mj_subtreeVel
        record_row, record_command, compute_time = (rec.record_state_row, rec.record_command,
                                                    rec.compute_time)
        changed = np.ones(rec.n, bool)  # ticks whose push differs from the previous tick's
        changed[1:] = (push[1:] != push[:-1]).any(axis=1)
        for k in range(rec.n):
            if append is not None:  # no contact sensors: walk the contact list
                append(read_contacts(m, d))  # of the last physics step
            step1(m, d)  # positions and velocities of this tick's state
            subtree_vel(m, d)
            state = read_state(k / hz)
            record_row(k, state.t, state.base_pos.base)  # the state's arrays view one row
            concatenate(sources, out=mj_rows[k])
            seen = _noisy(state, noise, rng) if noisy else state
            t0 = clock()
            c0 = cpu()
            cmd = controller.step(seen)
            cpu_time[k] = cpu() - c0
            compute_time[k] = clock() - t0
            tick_start[k] = t0
            if k == 0:
                _check_command(cmd)
            record_command(k, cmd)
            self._load_motors(cmd, state, k)
            if changed[k]:
                xfrc[:] = push[k]
            fall = self._fall(state)
            if fall is not None:  # logged, not applied: MuJoCo's torque is not computed
                tau[k] = _motor_torque(cmd, state, robot.torque_limits)
                return fall
            step2(m, d)
            tau[k] = force  # actuator order is the canonical joint order
            if nstep > 1:
                step(m, d, nstep - 1)
        return None

    def _store_mujoco_rows(self, rec: Recorder, mj_rows: np.ndarray, contacts: list | None,
                           lo: int, w: int) -> None:
        """Foot positions, CoM and CoM velocity, contact flags and forces of the recorded
        ticks into ``rec.fields`` (the foot sites in canonical order); ``w`` is the width of
        the site block, ``contacts`` the Python readings when there are no contact sensors."""
        n, f = rec.count, rec.fields
        if n == 0:
            return
        f["foot_pos"][:n] = mj_rows[:n, :w].reshape(n, -1, 3)[:, self.foot_sites - lo]
        f["com_pos"][:n], f["com_vel"][:n] = mj_rows[:n, w : w + 3], mj_rows[:n, w + 3 : w + 6]
        if contacts is None:
            f["contact"][:n], f["contact_force"][:n] = self.contacts.from_sensor_rows(
                mj_rows[:n, w + 6 :])
        else:
            f["contact"][:n] = [c[0] for c in contacts[:n]]
            f["contact_force"][:n] = np.array([c[1] for c in contacts[:n]]).reshape(n, 4, 3)

    def _load_motors(self, cmd: JointCommand, state: RobotState, k: int) -> None:
        kp, kd = cmd.kp, cmd.kd
        gains_loaded = (kp is self._gains[0] and kd is self._gains[1]
                        and not (kp.flags.writeable or kd.flags.writeable))
        if (gains_loaded and self._zero_gains and cmd.q_des is self._targets[0]
                and cmd.dq_des is self._targets[1]):
            # torque control (the same read-only zero gains and finite targets as last tick):
            # tau_ff + 0 q_des + 0 dq_des is tau_ff
            ctrl = cmd.tau_ff
        else:
            ctrl = cmd.tau_ff + kp * cmd.q_des + kd * cmd.dq_des
        if math.isnan(ctrl @ self._zeros_nu):  # 0 x = NaN exactly when x is inf or NaN
            raise InvoptError(
                f"controller command at tick {k} (t = {state.t:.4f} s) is not finite; "
                "check the controller for a division by zero or a failed solve"
            )
        self._ctrl[:] = ctrl
        if gains_loaded:
            return  # the same read-only gains as last tick (torque control): already loaded
        bias = self._biasprm
        bias[:, 1] = -kp
        bias[:, 2] = -kd
        self._gains = (kp, kd)
        self._zero_gains = not (kp.any() or kd.any())
        q_des, dq_des = cmd.q_des, cmd.dq_des
        if (isinstance(q_des, np.ndarray) and isinstance(dq_des, np.ndarray)
                and not (q_des.flags.writeable or dq_des.flags.writeable)
                and np.isfinite(q_des).all() and np.isfinite(dq_des).all()):
            self._targets = (q_des, dq_des)
        else:
            self._targets = (None, None)

    def _push_schedule(self, n: int, control_hz: float) -> np.ndarray:
        """External force on the base at each tick, world, N, shape (n, 3)."""
        t = np.arange(n) / control_hz
        force = np.zeros((n, 3))
        for push in self.config.pushes:
            active = (push.t - _EPS <= t) & (t < push.t + push.duration - _EPS)
            force[active] += np.asarray(push.force_w, float)
        return force

    def _fall(self, state: RobotState) -> dict[str, Any] | None:
        cfg = self.config
        _, x, y, _ = state.base_quat.tolist()
        tilt = math.acos(min(max(1.0 - 2.0 * (x * x + y * y), -1.0), 1.0))
        px, py, z = state.base_pos.tolist()
        if self._ground_height is not None:  # height above the local ground
            z = z - float(self._ground_height(px, py))
        if z < cfg.fall_height_min:
            return {"t": state.t, "reason": f"base height {z:.4f} m below "
                    f"{cfg.fall_height_min} m"}
        if tilt > cfg.fall_tilt_max:
            return {"t": state.t, "reason": f"base tilt {tilt:.3f} rad above "
                    f"{cfg.fall_tilt_max} rad"}
        return None

    def _meta(self, controller: Controller, rec: Recorder, fall: Any) -> LogMeta:
        robot, cfg = self.robot, self.config
        return LogMeta(
            robot=robot.name,
            joint_names=robot.joint_names,
            feet=robot.feet,
            controller=controller.name,
            controller_config=to_dict(controller.config),
            control_hz=float(controller.control_hz),
            physics_hz=float(cfg.physics_hz),
            seed=cfg.seed,
            source_format="simulation",
            mass=robot.mass,
            inertia_body=tuple(robot.inertia_body.ravel().tolist()),
            com_offset_body=tuple(robot.com_offset_body.tolist()),
            commands_grf=rec.commands_grf,
            fall=fall,
            extra={"sim": to_dict(cfg), "tau_sample": TAU_SAMPLE,
                   "machine": getattr(self, "_machine", None) or machine(),
                   "state": "true state; the controller saw it with config sim.noise added",
                   **_terrain_meta(self.terrain)},
        )


def run(controller: Controller, robot: Robot, config: SimConfig | None = None,
        terrain: Any = None) -> SimResult:
    """Run ``controller`` on ``robot`` in a fresh :class:`Simulator`."""
    return Simulator(robot, config, terrain).run(controller)


def _terrain_meta(terrain: Any) -> dict[str, Any]:
    """``{"terrain": {"name": ..., <config keys>}}`` of a terrain with a config, else ``{}``."""
    config = getattr(terrain, "config", None)
    if config is None or not dataclasses.is_dataclass(config):
        return {}
    return {"terrain": {"name": getattr(terrain, "name", type(terrain).__name__),
                        **to_dict(config)}}


def _motor_torque(cmd: JointCommand, state: RobotState, limits: np.ndarray) -> np.ndarray:
    """The motor model's torque at ``state`` (module docstring), N m, shape (12,)."""
    tau = cmd.tau_ff + cmd.kp * (cmd.q_des - state.q) + cmd.kd * (cmd.dq_des - state.dq)
    return np.clip(tau, -limits, limits)


def _check_command(cmd: JointCommand) -> None:
    for name in ("tau_ff", "q_des", "dq_des", "kp", "kd"):
        shape = np.shape(getattr(cmd, name))
        if shape != (12,):
            raise ShapeError(f"JointCommand.{name}: expected (12,), found {shape}")
    if cmd.grf is not None and np.shape(cmd.grf) != (4, 3):
        raise ShapeError(f"JointCommand.grf: expected (4, 3), found {np.shape(cmd.grf)}")


def _noisy(state: RobotState, noise: SensorNoise, rng: np.random.Generator) -> RobotState:
    """A copy of ``state`` with sensor noise (the same object when there is none)."""
    if not noise.any:
        return state
    s = state.copy()
    s.base_pos = s.base_pos + noise.base_pos * rng.standard_normal(3)
    s.base_lin_vel = s.base_lin_vel + noise.base_lin_vel * rng.standard_normal(3)
    s.base_ang_vel = s.base_ang_vel + noise.base_ang_vel * rng.standard_normal(3)
    s.q = s.q + noise.q * rng.standard_normal(12)
    s.dq = s.dq + noise.dq * rng.standard_normal(12)
    if noise.base_rot > 0:
        half = 0.5 * noise.base_rot * rng.standard_normal(3)
        dq = np.array([1.0, *half]) / np.sqrt(1.0 + half @ half)
        w1, v1 = s.base_quat[0], s.base_quat[1:]
        w2, v2 = dq[0], dq[1:]
        s.base_quat = np.array([w1 * w2 - v1 @ v2, *(w1 * v2 + w2 * v1 + np.cross(v1, v2))])
    return s
