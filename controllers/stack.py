"""The locomotion controller: gait (or leg utility) -> footsteps -> swing -> convex MPC -> legs.

Per control tick (500 Hz by default):

1. contact schedule: the gait table on a fixed clock (``stepping = "gait"``) or
   leg-utility lift-offs (``stepping = "leg_utility"``, events on MPC ticks);
2. every ``iterations_between_mpc`` ticks, one MPC solve from the SRB state
   :math:`x_0`: base roll-pitch-yaw (yaw unwrapped), the whole-body CoM position and
   velocity (Pinocchio), and the angular velocity (by default the centroidal one,
   :math:`I_w^{-1} L_G`, see ``angular_velocity``); reference as MIT's: yaw and x, y
   integrated from the rate-limited command (kept within ``max_yaw_error`` /
   ``max_position_error`` of the state), z the nominal CoM height above the ground-plane
   estimate (:mod:`controllers.ground`; the floor with ``ground.estimate = False``), roll
   and pitch along that plane (0 on flat ground), velocities the command; foot
   positions :math:`r_i` relative to the CoM;
3. stance legs: :math:`\\tau = J^T(-f + K_{d,st}(0 - \\dot p)) + g_{leg}(q)` (the MPC
   force :math:`f` acts on the robot, the leg pushes the ground with :math:`-f`;
   :math:`g_{leg}` is the legs' own gravity torque, without which the Go2's 2 kg legs
   add ~20 N to every stance force); swing legs:
   :math:`\\tau = J^T(K_p (p_d - p) + K_d (\\dot p_d - \\dot p)) + g_{leg}(q)` along the
   smoothstep swing to the Raibert foothold on the ground plane (refreshed on MPC ticks
   and lift-offs),
   gains given in the body frame (:math:`K_w = R K_b R^T`); torques clipped to the
   motor limits.

Logged per tick besides the MPC's ``ctrl.mpc.*`` (:mod:`controllers.convex_mpc`):
``ctrl.cmd.{vx,vy,yaw_rate}`` (tracked command), ``ctrl.ref.base_z``,
``ctrl.contact_plan.<leg>`` (scheduled stance) and, for leg-utility stepping,
``ctrl.lu.utility.<leg>`` and ``ctrl.lu.liftoff.<leg>`` (1 on a lift-off tick).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from controllers.base import JointCommand, LogRow, RobotState
from controllers.commands import CommandFilter
from controllers.contact import SEARCH
from controllers.convex_mpc import (
    LEGS,
    ConvexMPC,
    prefetch_kernels,
)
from controllers.footstep import raibert_footholds
from controllers.gait import make_gait
from controllers.ground import GroundPlane
from controllers.leg_utility import UtilityScheduler
from controllers.stack_config import (
    LegUtilityLocomotionConfig,
    LocomotionConfig,
    apply_command,
)
from controllers.stack_terrain import TerrainAware
from controllers.swing import leg_inertias
from invopt.rotations import GRAVITY, rpy_from_quat
from invopt.srb import inv3

__all__ = [  # the configuration lives in controllers.stack_config
    "LegUtilityLocomotionConfig",
    "LocomotionConfig",
    "LocomotionController",
    "apply_command",
]


class LocomotionController(TerrainAware):
    """MIT-style convex-MPC locomotion (the ``mpc`` and ``leg-utility`` controllers).

    Perception and contact detection (off by default) are the methods of
    :class:`controllers.stack_terrain.TerrainAware`.

    Parameters
    ----------
    robot : controllers.robots.Robot
        Mass, inertia, CoM offset, kinematics and limits come from it.
    config : LocomotionConfig, optional
    """

    def __init__(self, robot: Any, config: LocomotionConfig | None = None) -> None:
        c = LocomotionConfig() if config is None else config
        c.check()  # across sections (each part checks its own section)
        prefetch_kernels()  # a first run: the MPC's kernel compiles beside the leg kernels
        self.robot, self.config = robot, c
        self.name = "leg-utility" if c.stepping == "leg_utility" else "mpc"
        self.control_hz = float(c.control_hz)
        self.dt = 1.0 / self.control_hz
        self.iters = int(c.mpc.iterations_between_mpc)
        self.dt_mpc = self.iters * self.dt
        self.mpc = ConvexMPC(c.mpc, robot.mass, robot.inertia_body, self.dt_mpc,
                             warm_up=False)  # last, in _warm_up
        self._inertia_body_inv = inv3(robot.inertia_body).tolist()
        self.gait = make_gait(c.gait)
        self.utility = UtilityScheduler(c.leg_utility)
        self.ground = GroundPlane(c.ground, robot.foot_radius)
        rest = robot.standing_state()
        self.hips_b = robot.foot_positions(rest) - rest.base_pos
        self.hips_b[:, 2] = 0.0
        self._hips_list = self.hips_b.tolist()
        self.com_b = np.asarray(robot.com_offset_body, float)
        self.z_base_ref = c.body_height if c.body_height > 0 else float(robot.nominal_height)
        self.z_com_ref = self.z_base_ref + self.com_b[2]
        self.footstep = dataclasses.replace(
            c.footstep, ground_height=c.footstep.ground_height + robot.foot_radius,
            lateral_offset=c.footstep.lateral_offset + c.gait.shift())
        self._gains = np.array([c.swing.kp, c.swing.kd, c.swing.stance_kd], float)  # rows
        from controllers.swing import check_lift

        self._swing_h = np.full(4, float(c.swing.height))  # per-leg apex heights
        self._lift = check_lift(c.swing.lift)
        self._lifts = np.full(4, self._lift)  # per-leg lift fractions (a stumble delays one)
        from controllers.leg_kernel import leg_torques  # compiled (Numba): imported here

        self._leg_kernel = leg_torques
        self.tau_max = np.asarray(robot.torque_limits, float)
        self._swing_inertia = (leg_inertias(robot) if c.swing.feedforward
                               else np.zeros((0, 3, 3)))
        self.leg_force = np.zeros((4, 3))  # the legs' forces at the feet of the last tick
        import pinocchio

        self._pin, self._pin_data = pinocchio, robot.pin_model.createData()
        self._leg_v = np.asarray(robot.pin_v_idx)
        self._zeros = np.zeros(12)  # shared q_des, dq_des, kp, kd of the torque command
        self._zeros.flags.writeable = False
        self.cmd_filter = CommandFilter(c.command, self.dt)
        self._ref_steps = (np.arange(c.mpc.horizon) + 1.0) * self.dt_mpc  # steps 1..N
        self._ref_template = np.zeros((c.mpc.horizon, 12))
        self._ref_template[:, 5] = self.z_com_ref
        self._no_liftoff = np.zeros(4, bool)
        self._no_liftoff.flags.writeable = False
        self._init_terrain()
        self._init_log()
        self.reset(rest)
        self._warm_up(rest)

    def _init_log(self) -> None:
        """Names of the per-tick :class:`~controllers.base.LogRow`: the plan columns (held:
        a new array on each solve), then the per-tick values (their buffer)."""
        tick = ["ctrl.mpc.new_solve", *self._TICK_KEYS, "ctrl.ref.base_z"]
        if self.config.stepping == "leg_utility":
            tick += self._LU_KEYS
        held = [*self.mpc.columns]
        if self.terrain_map is not None:  # the logged height map: held with the plan
            held += self.terrain_map.log_names
        names = [*held, *tick]
        self._log_names = tuple(names)
        self._log_index = {n: i for i, n in enumerate(names)}
        self._plan_values = np.zeros(len(self.mpc.columns))
        self._held: tuple[Any, Any, np.ndarray] = (None, None, self._plan_values)

    def _warm_up(self, rest: RobotState) -> None:
        """Load (or, on a new machine, compile) the leg kernel with the closed loop's argument
        types now, so that the first control tick is not late; then the MPC's, which a
        first run compiles in the background meanwhile (:func:`prefetch_kernels`)."""
        kin = self.robot.kinematics(rest)
        g = self._pin.computeGeneralizedGravity(self.robot.pin_model, self._pin_data, kin.q_pin)
        self._leg_kernel(kin.base_rot, kin.foot_pos_w, kin.foot_vel_w, kin.J_leg_w,
                         np.zeros((4, 3)), np.zeros(4, bool), np.zeros(4), self.p0, self.pf,
                         1.0, self._swing_h, self._lifts, self._gains, g, self._leg_v,
                         self.tau_max, self._swing_inertia, self.leg_force)
        self.mpc.warm_up()

    # -- protocol --------------------------------------------------------------------
    def reset(self, state: RobotState) -> None:
        """Clear all internal state; the gait clock starts at ``state``."""
        self.tick = 0
        self.mpc.reset()
        self.cmd_filter.reset()
        self.utility.reset(0.0)
        self.yaw = self.yaw_des = float(rpy_from_quat(state.base_quat)[2])
        self.pos_des = tuple(self.robot.com(state)[0][:2].tolist())
        self.p0 = self.robot.foot_positions(state).copy()
        self.ground.reset(self.p0)
        self._reset_terrain()
        self._z_ground = float(self.ground.height(*self.pos_des))
        self.prev_contact = np.ones(4, bool)
        self._prev_stance = [True] * 4
        self._stance_ticks = [self.iters + 1] * 4  # standing: every foot settled
        self.liftoff = np.zeros(4, bool)
        self.pf = self.p0.copy()
        self._refresh_footholds = True
        # a dict of plan values set by a planner's _solve (e.g. the Q-gradient's); None: the
        # MPC's plan, written into the LogRow buffer on solve ticks
        self._plan_log: dict[str, float] | None = None

    def step(self, state: RobotState) -> JointCommand:
        """One control tick (see the module docstring).

        The per-tick scalars are Python floats and the legs' arithmetic one compiled call
        (:mod:`controllers.leg_kernel`): for a few legs and scalars both are cheaper than
        NumPy calls; arrays are made for the outputs, the hooks and the MPC solve ticks.
        """
        k = self.tick
        t = k * self.dt
        self.tick = k + 1
        s = state
        kin = self.robot.kinematics(s)
        R = kin.base_rot  # read-only here
        if self.terrain_map is not None:
            self.terrain_map.tick(k, s.base_pos, R, self.ground.coef)
        vx, vy, yaw_rate = cmd = self.cmd_filter.advance(t)
        self._track_yaw(R)
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        vx_w, vy_w = cy * vx - sy * vy, sy * vx + cy * vy
        v_des_w = np.array([vx_w, vy_w, 0.0])
        self._integrate_reference(kin.com_pos_w.tolist(), vx_w, vy_w, yaw_rate)
        new_solve = k % self.iters == 0
        contact, swing_phase, swing_time, stance_time = self._schedule(t, s, R, kin, v_des_w,
                                                                       new_solve)
        stance = contact.tolist()
        if self.contacts is not None:  # follow the detected contacts (controllers.contact)
            contact, stance, new_solve = self._follow_contacts(stance, swing_phase, kin, R,
                                                               new_solve)
        lifted = stance != self._prev_stance and any(
            p and not c for p, c in zip(self._prev_stance, stance, strict=True))
        if lifted:
            started = ~contact & self.prev_contact
            self.p0[started] = kin.foot_pos_w[started]
            if self.contacts is not None or self.terrain_map is not None:
                self._swing_h[started] = self.config.swing.height  # a new swing's apex
                self._lifts[started] = self._lift
        self._refresh_footholds = new_solve or lifted
        self.prev_contact, self._prev_stance = contact, stance
        self._stance_ticks = [n + 1 if c else 0 for n, c in zip(self._stance_ticks, stance,
                                                                strict=True)]
        if new_solve:
            # where the feet stand: feet in stance for more than an MPC step now (a foot
            # lands some 10-20 ms after its scheduled touchdown), the others at lift-off
            now, lifted_at, it = kin.foot_pos_w, self.p0, self.iters
            plane = self._map_plane(s)
            if plane is None:
                self.ground.update([now[i] if n > it else lifted_at[i]
                                    for i, n in enumerate(self._stance_ticks)])
            else:
                self.ground.update_plane(plane)
            x0 = self._srb_state(s, kin)
            if self.config.angular_velocity == "centroidal":
                x0[6:9] = self._centroidal_omega(s, x0[2])
            self._solve(t, x0, kin.foot_pos_w, v_des_w, yaw_rate, contact)
        tau, grf = self._leg_torques(s, R, kin, contact, stance, swing_phase, swing_time,
                                     stance_time, v_des_w, yaw_rate)
        z = self._zeros
        return JointCommand(tau, z, z, z, z, grf=grf, log=self._log(new_solve, cmd, stance))

    def _log(self, new_solve: bool, cmd: list[float], stance: list[bool]
             ) -> LogRow | dict[str, float]:
        """This tick's log: a LogRow over the plan and the tick values (see the module
        docstring), or, for a planner that logs a dict (``_plan_log``), that dict extended."""
        if self._plan_log is not None:
            log = dict(self._plan_log)
            log["ctrl.mpc.new_solve"] = float(new_solve)
            if self.terrain_map is not None:
                log.update(zip(self.terrain_map.log_names,
                               self.terrain_map.log_values.tolist(), strict=True))
            self._tick_log(log, cmd, stance)
            return log
        values = [float(new_solve), *cmd, *stance, self.z_base_ref + self._z_ground]  # bools 1, 0
        if self.config.stepping == "leg_utility":
            values += [*self.util.tolist(), *self.liftoff.tolist()]
        held = self._plan_values
        if self.terrain_map is not None:  # a new held array when the plan or the map changed
            plan, hmap, _ = self._held
            if plan is not held or hmap is not self.terrain_map.log_values:
                hmap = self.terrain_map.log_values
                self._held = (held, hmap, np.concatenate((held, hmap)))
            held = self._held[2]
        return LogRow(self._log_names, np.array(values), self._log_index, held=held)

    # -- pieces ----------------------------------------------------------------------
    def _track_yaw(self, R: np.ndarray) -> None:
        """Continuous yaw: the base's yaw (of its rotation ``R``, ZYX Euler angles) unwrapped
        onto the previous tick's."""
        yaw = math.atan2(R[1, 0], R[0, 0])  # rpy_from_quat's: 2 (xy + wz), 1 - 2 (yy + zz)
        self.yaw += (yaw - self.yaw + math.pi) % (2 * math.pi) - math.pi

    def _srb_state(self, s: RobotState, kin: Any) -> np.ndarray:
        """MIT's 13-state :math:`x_0` (whole-body CoM, the continuous yaw of this tick)."""
        roll, pitch, _ = rpy_from_quat(s.base_quat).tolist()
        x0 = np.empty(13)
        x0[0], x0[1], x0[2] = roll, pitch, self.yaw
        x0[3:6], x0[6:9], x0[9:12], x0[12] = kin.com_pos_w, s.base_ang_vel, kin.com_vel_w, -GRAVITY
        return x0

    def _centroidal_omega(self, s: RobotState, yaw: float) -> np.ndarray:
        """:math:`\\omega_c = I_w^{-1} L_G`: the whole-body angular momentum about the CoM
        (Pinocchio's centroidal momentum) through the SRB inertia; unlike the base's
        angular velocity it is not shaken by the legs' motion relative to the base.

        :math:`I_w^{-1} = R_z I_b^{-1} R_z^T` (``I_b^{-1}`` computed once), in Python floats.
        """
        kin = self.robot.kinematics(s)  # this tick's (cached): its Pinocchio q and v
        h = self._pin.computeCentroidalMomentum(self.robot.pin_model, self._pin_data,
                                                kin.q_pin, kin.v_pin)
        lx, ly, lz = h.angular.tolist()
        c, sn = math.cos(yaw), math.sin(yaw)
        a, b = c * lx + sn * ly, c * ly - sn * lx  # R_z^T L
        (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = self._inertia_body_inv
        u = i00 * a + i01 * b + i02 * lz
        v = i10 * a + i11 * b + i12 * lz
        return np.array([c * u - sn * v, sn * u + c * v, i20 * a + i21 * b + i22 * lz])

    def _integrate_reference(self, com: list[float], vx: float, vy: float,
                             yaw_rate: float) -> None:
        """Advance the x, y and yaw references by the world-frame command ``vx``, ``vy``,
        ``yaw_rate`` (kept within the config's errors of the CoM ``com`` and the yaw)."""
        c = self.config
        e, dt = c.max_position_error, self.dt
        (px, py), (cx, cy) = self.pos_des, com[:2]
        x = min(max(px + vx * dt, cx - e), cx + e)
        y = min(max(py + vy * dt, cy - e), cy + e)
        self.pos_des = (x, y)
        yaw_des = self.yaw_des + yaw_rate * self.dt
        self.yaw_des = min(max(yaw_des, self.yaw - c.max_yaw_error), self.yaw + c.max_yaw_error)

    def _reference(self, v_des_w: np.ndarray, yaw_rate: float) -> np.ndarray:
        """:math:`X_{ref}` (N, 12) of steps 1..N."""
        steps = self._ref_steps
        X = self._ref_template.copy()  # z reference above the floor, zeros elsewhere
        X[:, 2] = self.yaw_des + yaw_rate * steps
        X[:, 3:5] = np.array(self.pos_des) + steps[:, None] * v_des_w[:2]
        if self.ground.config.estimate:  # on the estimated ground plane
            X[:, 5] += self.ground.height(X[:, 3], X[:, 4])
            X[:, 0], X[:, 1] = self.ground.roll_pitch(self.yaw_des)
        self._z_ground = float(self.ground.height(*self.pos_des))
        X[:, 8] = yaw_rate
        X[:, 9:11] = v_des_w[:2]
        return X

    def _schedule(self, t: float, s: RobotState, R: np.ndarray, kin: Any, v_des_w: np.ndarray,
                  mpc_tick: bool) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Contacts (bool array), swing phases (array, or four floats for the gait), swing and
        stance durations of this tick."""
        if self.config.stepping == "gait":
            contact, swing_phase = self.gait.contact_and_swing_lists(t + 0.5 * self.dt)
            self.liftoff = self._no_liftoff
            return np.array(contact), swing_phase, self.gait.swing_time, self.gait.stance_time
        lu = self.config.leg_utility
        self.util = self._utilities(s, R, kin, v_des_w)
        if mpc_tick:
            self.liftoff = self.utility.update(t, self.util)
        else:
            self.liftoff = self._no_liftoff
        return (self.utility.contact.copy(), self.utility.swing_phase(t), lu.swing_time,
                lu.swing_time)

    def _utilities(self, s: RobotState, R: np.ndarray, kin: Any, v_des_w: np.ndarray
                   ) -> np.ndarray:
        """:func:`controllers.leg_utility.leg_utility` of the four legs (reference points: the
        hips on the ground, ``p_base + R h``; direction: the command, or the heading when the
        command is below 0.05 m/s), in Python floats (a few legs: a fraction of the array
        function's call cost; the tests hold the two to each other)."""
        (r00, r01, r02), (r10, r11, r12), _ = R.tolist()
        bx, by, _ = s.base_pos.tolist()
        vx, vy, _ = v_des_w.tolist()
        norm = math.hypot(vx, vy)
        if not norm > 0.05:
            vx, vy = r00, r10
            norm = math.hypot(vx, vy)
        dx, dy = vx / norm, vy / norm
        lu = self.config.leg_utility
        a, b = lu.l_par, lu.l_perp
        out = []
        for (hx, hy, hz), (fx, fy, _) in zip(self._hips_list, kin.foot_pos_w.tolist(),
                                             strict=True):
            rx = fx - (bx + (r00 * hx + r01 * hy + r02 * hz))
            ry = fy - (by + (r10 * hx + r11 * hy + r12 * hz))
            u = 1.0 - math.sqrt(((rx * dx + ry * dy) / a) ** 2 + ((ry * dx - rx * dy) / b) ** 2)
            out.append(min(max(u, 0.0), 1.0))
        return np.array(out)

    def _solve(self, t: float, x0: np.ndarray, feet_w: np.ndarray, v_des_w: np.ndarray,
               yaw_rate: float, contact: np.ndarray) -> None:
        N = self.config.mpc.horizon
        if self.config.stepping == "gait":
            contacts = self.gait.horizon(t, self.dt_mpc, N)
        else:
            contacts = self.utility.horizon(t, self.dt_mpc, N)
        contacts[0] = contact
        if self.contacts is not None:
            self._early_horizon(contacts)
        X_ref = self._reference(v_des_w, yaw_rate)
        self.mpc.solve(x0, X_ref, contacts, feet_w - x0[3:6], x0[2])
        self._plan_values = self.mpc.plan_array()  # a new array: the LogRow holds it

    def _leg_torques(self, s: RobotState, R: np.ndarray, kin: Any, contact: np.ndarray,
                     stance: list[bool], swing_phase: Any, swing_time: float,
                     stance_time: float, v_des_w: np.ndarray, yaw_rate: float
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Joint torques (12,) and the applied MPC forces (4, 3) (module docstring: stance
        :math:`-f - R K_{d,st} R^T \\dot p`, swing impedance along the smoothstep to the
        foothold, :math:`J^T` and the legs' gravity torques, clipped), by
        :func:`controllers.leg_kernel.leg_torques`; footholds refreshed first (MPC ticks
        and lift-offs, :meth:`_footholds`)."""
        T = float(swing_time)
        if not all(stance):
            if not T > 0:
                from invopt.errors import ConfigError

                raise ConfigError(f"swing duration must be positive (s), found {T}; check "
                                  "the gait's stance duration", key="swing.duration")
            if self._refresh_footholds:
                self._footholds(s, R, swing_phase, T, stance_time, v_des_w, yaw_rate)
            if self.contacts is not None and SEARCH in self.contacts.mode:
                swing_phase = self._search_targets(swing_phase)
        g = self._pin.computeGeneralizedGravity(self.robot.pin_model, self._pin_data, kin.q_pin)
        return self._leg_kernel(R, kin.foot_pos_w, kin.foot_vel_w, kin.J_leg_w,
                                self.mpc.plan.forces[0], contact, np.asarray(swing_phase, float),
                                self.p0, self.pf, T, self._swing_h, self._lifts, self._gains,
                                g, self._leg_v, self.tau_max, self._swing_inertia,
                                self.leg_force)

    def _footholds(self, s: RobotState, R: np.ndarray, swing_phase: Any, swing_time: float,
                   stance_time: float, v_des_w: np.ndarray, yaw_rate: float) -> None:
        """Raibert footholds ``self.pf`` of the swing legs' remaining swing time."""
        remaining = (1.0 - np.asarray(swing_phase)) * swing_time
        self.pf = raibert_footholds(s.base_pos, R, self.hips_b, s.base_lin_vel, v_des_w,
                                    yaw_rate, stance_time, remaining, self.footstep)
        if self.ground.config.estimate:
            self.pf[:, 2] += self.ground.height(self.pf[:, 0], self.pf[:, 1])
        if self.terrain_map is not None:
            self._terrain_footholds(s, R, swing_phase)

    _TICK_KEYS = ("ctrl.cmd.vx", "ctrl.cmd.vy", "ctrl.cmd.yaw_rate",
                  *(f"ctrl.contact_plan.{leg}" for leg in LEGS))
    _LU_KEYS = (*(f"ctrl.lu.utility.{leg}" for leg in LEGS),
                *(f"ctrl.lu.liftoff.{leg}" for leg in LEGS))

    def _tick_log(self, log: dict[str, float], cmd: list[float], stance: list[bool]) -> None:
        log.update(zip(self._TICK_KEYS, [*cmd, *(float(c) for c in stance)], strict=True))
        log["ctrl.ref.base_z"] = self.z_base_ref + self._z_ground
        if self.config.stepping == "leg_utility":
            values = [*self.util.tolist(), *self.liftoff.astype(float).tolist()]
            log.update(zip(self._LU_KEYS, values, strict=True))
