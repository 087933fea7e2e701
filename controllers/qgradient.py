"""The Q-gradient controller: the force policy a fitted quadratic Q function defines.

With the SRB model of :mod:`invopt.models` (state :math:`x = (\\Theta, r, L, P)`, error
:math:`e = x - x_d` against the reference :math:`x_d`) and the fitted value function
:math:`Q(x) = -e^T P e + 2 g^T p_e + \\text{const}` (``InverseLQR.P_`` and its affine
term ``g_``; only the momentum rows :math:`G = P_{p\\cdot}` matter), the
momentum-gradient is :math:`(\\partial Q / \\partial p)^T = 2 (g - G e)` and the HJB
maximiser under the contact constraints (theory.md sec. 2) is the small QP

.. math::

    F^* = \\arg\\max_{F \\in \\mathcal C}\\; -F^T H_F F + \\frac{\\partial Q}{\\partial p} B F
        = \\arg\\min_{F \\in \\mathcal C}\\; \\sum_{f \\in \\text{stance}}
          f^T H_3 f - 2 (B_f^T w)^T f ,\\qquad w = g - G e ,

with :math:`B_f = [[r_f]_\\times; I]` (:math:`r_f` = foot - CoM), :math:`H_F = I
\\otimes H_3` (the fit's per-foot force weight) and :math:`\\mathcal C` the friction
pyramid :math:`|f_x|, |f_y| \\le \\mu f_z`, :math:`0 \\le f_z \\le f_{max}` on stance
feet (swing feet: zero). Unconstrained it is the fitted policy
:math:`f = H_3^{-1} B_f^T w` that ``InverseLQR`` regresses. Solved by DAQP every
control tick.

:class:`QGradientController` runs it in closed loop in place of the convex MPC: it is a
:class:`controllers.stack.LocomotionController` (same gait or leg-utility schedule,
Raibert footholds, swing and stance leg control) whose force planner is this QP,
evaluated at every control tick from the measured state (the MPC's force is only
renewed every ``iterations_between_mpc`` ticks; leg-utility lift-offs and foothold
refreshes keep that rate, so the footsteps are the stack's).
The error :math:`e` is formed exactly as the fit forms it from a log
(:meth:`invopt.models.SRBModel.samples`: Euler angles, CoM, :math:`L = I_w \\omega`
with the base angular velocity, :math:`P = m v_{CoM}`), against the stack's
first-step reference. Logged per tick: ``ctrl.mpc.ref.0.<state>`` (that reference,
so the run can itself be fitted), ``ctrl.qg.status`` (1 solved, 0 no stance foot,
< 0 solver failure), ``ctrl.qg.solve_time`` (s).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from controllers.stack import LocomotionConfig, LocomotionController
from invopt.errors import NotFittedError, ShapeError
from invopt.robot_data import MPC_STATE_NAMES

__all__ = ["QFunction", "QGradientController", "care_q_function", "qgradient_forces"]

_INF = 1e30
_REF_KEYS = tuple(f"ctrl.mpc.ref.0.{n}" for n in MPC_STATE_NAMES)  # logged


@dataclasses.dataclass(frozen=True, eq=False)
class QFunction:
    """The part of a fitted SRB Q function the controller needs.

    Attributes
    ----------
    G : ndarray (6, 12)
        Momentum rows of :math:`P` (:math:`Q = -e^T P e + \\dots`), model coordinates.
    g : ndarray (6,)
        Affine term of the momentum-gradient, :math:`(\\partial Q/\\partial p)^T = 2 (g - G e)`.
    H3 : ndarray (3, 3)
        Per-foot force weight (symmetric positive definite).
    mass : float
        kg (turns a CoM velocity into momentum).
    inertia_body : ndarray (3, 3)
        kg m^2 (turns an angular velocity into angular momentum).
    """

    G: np.ndarray
    g: np.ndarray
    H3: np.ndarray
    mass: float
    inertia_body: np.ndarray
    #: The QP's matrices per (stance feet, mu, f_max): the same at every such tick.
    _qp: dict = dataclasses.field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        for name, shape in (("G", (6, 12)), ("g", (6,)), ("H3", (3, 3)),
                            ("inertia_body", (3, 3))):
            value = np.asarray(getattr(self, name), float)
            if value.shape != shape:
                raise ShapeError(f"expected {shape}, found {value.shape} for {name}")
            if not np.all(np.isfinite(value)):
                raise ShapeError(f"{name} of the Q function has non-finite entries; refit the "
                                 "log (InverseLQR) before running the Q-gradient controller")
            object.__setattr__(self, name, value)
        if np.linalg.eigvalsh(0.5 * (self.H3 + self.H3.T)).min() <= 0:
            raise ShapeError("H3 (per-foot force weight) must be positive definite, found "
                             f"eigenvalues {np.linalg.eigvalsh(self.H3)}")

    @classmethod
    def from_estimator(cls, est: Any) -> QFunction:
        """From a fitted ``InverseLQR(model="srb")``.

        Raises
        ------
        NotFittedError
            If the estimator is not fitted or was not fitted on the SRB model.
        """
        if not hasattr(est, "g_") or getattr(est, "P_", None) is None:
            raise NotFittedError("the Q-gradient controller needs an InverseLQR fitted with "
                                 "model='srb' (attributes P_ and g_); call fit(log) first")
        red = est.reduced_
        return cls(np.asarray(est.P_)[6:], np.asarray(est.g_), np.asarray(est.H_F_)[:3, :3],
                   float(red.mass), np.asarray(red.inertia_body))

    def momentum_gradient(self, e: np.ndarray) -> np.ndarray:
        """:math:`w = g - G e`, half of :math:`(\\partial Q / \\partial p)^T`, shape (6,)."""
        return self.g - self.G @ e


def care_q_function(robot: Any, mpc: Any, tau: float | None = 0.26,
                    stance_fraction: float = 0.5) -> QFunction:
    """The Q function of an MPC's own weights (``mpc``, a
    :class:`~controllers.convex_mpc.MPCConfig`): the discounted CARE on the linearised SRB.

    :math:`H_X = T^T \\mathrm{diag}(\\text{state\\_weights}) T` (the MPC's coordinates),
    :math:`H_F = \\alpha I` (``force_weight``), linearised at the robot's standing feet with
    each foot in stance ``stance_fraction`` of the time (0.5: a trot); the affine term
    :math:`g_z = m g\\, \\alpha / (4 \\cdot \\text{stance\\_fraction})` makes the
    unconstrained policy carry the weight on the feet in stance at zero error. An oracle:
    a Q function known to be right for the MPC's reward, independent of any fit.
    """
    from invopt.lqr import care
    from invopt.models import SRBModel
    from invopt.rotations import GRAVITY

    srb = SRBModel(robot.mass, np.asarray(robot.inertia_body), np.asarray(robot.com_offset_body))
    rest = robot.standing_state()
    lm = srb.linearise(robot.foot_positions(rest) - robot.com(rest)[0],
                       np.full(4, stance_fraction))
    alpha = float(mpc.force_weight)
    P, _ = care(lm.A, lm.B, lm.T.T @ np.diag(mpc.state_weights) @ lm.T,
                alpha * np.eye(12), tau)
    g = np.zeros(6)
    g[5] = robot.mass * GRAVITY * alpha / (4 * stance_fraction)
    return QFunction(P[6:], g, alpha * np.eye(3), robot.mass, np.asarray(robot.inertia_body))


def qgradient_forces(qf: QFunction, e: np.ndarray, r: np.ndarray, contact: np.ndarray,
                     mu: float, f_max: float) -> tuple[np.ndarray, int]:
    """Solve the Q-gradient QP of the module docstring.

    Parameters
    ----------
    qf : QFunction
    e : ndarray (12,)
        State error, model coordinates :math:`(\\Theta, r, L, P) - x_d`.
    r : ndarray (4, 3)
        Foot minus CoM, world, m.
    contact : ndarray (4,) of bool
        Stance feet.
    mu, f_max : float
        Friction coefficient and normal-force limit, N.

    Returns
    -------
    forces : ndarray (4, 3)
        Forces on the robot, world, N (zero on swing feet).
    status : int
        1 solved, 0 no stance foot, < 0 DAQP failure (forces then zero).
    """
    import daqp

    forces = np.zeros((4, 3))
    stance = [i for i, c in enumerate(np.asarray(contact).tolist()) if c]
    if not stance:
        return forces, 0
    a, b, c, p0, p1, p2 = qf.momentum_gradient(e).tolist()
    k = len(stance)
    H, C, bu, bl = _qp_matrices(qf, k, float(mu), float(f_max))
    # -2 B_i^T w = -2 (skew(r_i)^T w_L + w_P) = -2 (w_L x r_i + w_P) per stance foot, in
    # Python floats (for at most four feet cheaper than NumPy's cross product)
    rows = np.asarray(r, float).tolist()
    f_lin = np.array([v for x, y, z in (rows[i] for i in stance) for v in (
        -2.0 * (b * z - c * y + p0), -2.0 * (c * x - a * z + p1), -2.0 * (a * y - b * x + p2))])
    x, _, flag, _ = daqp.solve(H, f_lin, C, bu, bl)
    if flag not in (1, 2) or not np.all(np.isfinite(x)):
        return forces, int(flag) if flag < 0 else -100 - int(flag)
    forces[stance] = np.asarray(x, float).reshape(k, 3)
    return forces, 1


def _qp_matrices(qf: QFunction, k: int, mu: float, f_max: float) -> tuple[np.ndarray, ...]:
    """Hessian, friction-pyramid rows and bounds of the QP with ``k`` stance feet: the same
    for every tick with that many feet (cached on ``qf`` per ``(k, mu, f_max)``)."""
    cache, key = qf._qp, (k, mu, f_max)
    if key not in cache:
        H = np.kron(np.eye(k), 2.0 * qf.H3)
        rows = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu],
                         [0.0, -1.0, -mu]])
        C = np.kron(np.eye(k), rows)
        bu = np.concatenate([np.tile([_INF, _INF, f_max], k), np.zeros(4 * k)])
        bl = np.concatenate([np.tile([-_INF, -_INF, 0.0], k), np.full(4 * k, -_INF)])
        cache[key] = (H, C, bu, bl)
    return cache[key]


class _Plan:
    """What the stack reads of a planner's plan: ``forces`` (1, 4, 3)."""

    def __init__(self) -> None:
        self.forces = np.zeros((1, 4, 3))


class _Planner:
    """Stands in for :class:`~controllers.convex_mpc.ConvexMPC` inside the stack."""

    def __init__(self) -> None:
        self.plan = _Plan()

    def reset(self) -> None:
        self.plan = _Plan()


class QGradientController(LocomotionController):
    """The locomotion stack with the Q-gradient QP as its force planner.

    Parameters
    ----------
    robot : controllers.robots.Robot
    config : LocomotionConfig
        The original controller's config (gait or leg-utility stepping, command,
        swing, ``mu`` and ``f_max``); its MPC weights are not used.
    q_function : QFunction
        The fitted Q function (:meth:`QFunction.from_estimator`).
    """

    def __init__(self, robot: Any, config: LocomotionConfig | None,
                 q_function: QFunction) -> None:
        if not isinstance(q_function, QFunction):
            raise ShapeError(f"expected a QFunction, found {type(q_function).__name__}")
        self.q_function = q_function
        super().__init__(robot, config)
        self.name = "qgradient"
        self._mpc_iters = self.iters
        self.iters = 1  # the stack calls the planner (``_solve``) at every tick
        self.mpc = _Planner()
        self.reset(robot.standing_state())

    def _srb_state(self, s: Any, kin: Any) -> np.ndarray:
        self._state, self._kin = s, kin
        return super()._srb_state(s, kin)

    def _schedule(self, t: float, s: Any, R: np.ndarray, kin: Any, v_des_w: np.ndarray,
                  mpc_tick: bool) -> tuple[np.ndarray, np.ndarray, float, float]:
        # leg-utility lift-offs and foothold refreshes stay on the original MPC ticks
        mpc_tick = (self.tick - 1) % self._mpc_iters == 0
        out = super()._schedule(t, s, R, kin, v_des_w, mpc_tick)
        self._qg_refresh = mpc_tick or bool((~out[0] & self.prev_contact).any())
        return out

    def _leg_torques(self, *args: Any) -> tuple[np.ndarray, np.ndarray]:
        self._refresh_footholds = self._qg_refresh  # as the MPC stack: MPC ticks, lift-offs
        return super()._leg_torques(*args)

    def _centroidal_omega(self, s: Any, yaw: float) -> np.ndarray:
        return np.asarray(s.base_ang_vel, float)  # unused: the error uses the base's, as the fit

    def error(self, x_ref: np.ndarray) -> np.ndarray:
        """State error :math:`e` (12,) of the current state against ``x_ref`` (12, MPC order).

        Per tick (the planner runs at every tick): the base rotation is the tick's
        kinematics' (the state's quaternion as a matrix), its roll, pitch and yaw in scalar
        arithmetic (the values of :func:`invopt.rotations.rpy_from_rot`).
        """
        s, kin, qf = self._state, self._kin, self.q_function
        R = kin.base_rot
        (r00, _, _), (r10, _, _), (r20, r21, r22) = R.tolist()
        I_w = R @ qf.inertia_body @ R.T
        e = np.empty(12)
        e[0] = math.atan2(r21, r22)
        e[1] = -math.asin(min(max(r20, -1.0), 1.0))
        e[2] = math.atan2(r10, r00)
        e[3:6] = kin.com_pos_w
        e[:6] -= x_ref[:6]
        e[6:9] = I_w @ s.base_ang_vel - I_w @ x_ref[6:9]
        e[9:12] = qf.mass * kin.com_vel_w - qf.mass * x_ref[9:12]
        e[:3] = (e[:3] + np.pi) % (2 * np.pi) - np.pi
        return e

    def _solve(self, t: float, x0: np.ndarray, feet_w: np.ndarray, v_des_w: np.ndarray,
               yaw_rate: float, contact: np.ndarray) -> None:
        x_ref = self._reference(v_des_w, yaw_rate)[0]
        start = time.perf_counter()
        forces, status = qgradient_forces(self.q_function, self.error(x_ref),
                                          feet_w - self._kin.com_pos_w, contact,
                                          self.config.mpc.mu, self.config.mpc.f_max)
        self.mpc.plan.forces[0] = forces
        log = dict(zip(_REF_KEYS, x_ref.tolist(), strict=True))
        log["ctrl.qg.status"] = float(status)
        log["ctrl.qg.solve_time"] = time.perf_counter() - start
        self._plan_log = log
