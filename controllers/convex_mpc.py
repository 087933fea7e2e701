"""MIT's convex MPC on the single rigid body (Di Carlo et al., IROS 2018).

Every ``iterations_between_mpc`` control ticks the MPC solves, over a horizon of
:math:`N` steps of :math:`\\Delta t` (default 10 x 26 ms),

.. math::

    \\min_{U} \\sum_{k=1}^{N} (x_k - x_{ref,k})^T Q (x_k - x_{ref,k})
    + \\alpha \\sum_{k=0}^{N-1} \\lVert f_k \\rVert^2
    \\quad\\text{s.t.}\\quad x_{k+1} = A_d x_k + B_d f_k ,\\;
    |f_{x}|, |f_{y}| \\le \\mu f_{z} ,\\; 0 \\le f_{z} \\le f_{max} \\text{ (stance)},\\;
    f = 0 \\text{ (swing)}

with the SRB model of :mod:`invopt.srb` (mass and inertia from the
robot's Pinocchio model at the nominal stance) in the condensed, stance-reduced
form of :mod:`invopt.mpc_qp`, solved by DAQP (chosen by measurement:
``bench/mpc.py``). A failed or late solve keeps the previous plan shifted by
the steps elapsed; it is counted and logged.

Logged per tick (value of the latest solve), columns ``ctrl.mpc.*``:
``ref.<k>.<s>`` and ``pred.<k>.<s>`` (k = 0..N-1 for steps 1..N, s in
:data:`STATE_NAMES`), ``force.<k>.<leg>.<x|y|z>``, ``contact.<k>.<leg>``,
``x0.<s>`` (13 with ``g``), ``r.<leg>.<x|y|z>`` (foot minus CoM, world),
``inertia_w.<ij>``, ``yaw`` (linearisation yaw), ``dt``, ``mass``, ``mu``,
``f_max``, ``solve_time`` (s), ``status`` (1 solved, 0 no stance foot, < 0
solver failure), ``fallback``, ``fallback_count``, ``solve_index``,
``new_solve``. :func:`rebuild_qp` rebuilds the exact QP of a logged solve; rows
with ``fallback = 1`` hold a shifted earlier plan (with that plan's ``x0`` and
``r``), not the solution of a QP: drop them before an inverse-KKT fit.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Literal

import numpy as np

from controllers.mpc.qp import solve_qp
from invopt.errors import ConfigError
from invopt.mpc_qp import LEGS, STATE_NAMES, build_qp, logged_inputs, plan_columns, rebuild_qp
from invopt.rotations import GRAVITY
from invopt.srb import world_inertia

__all__ = [
    "LEGS",
    "STATE_NAMES",
    "ConvexMPC",
    "MPCConfig",
    "MPCPlan",
    "logged_inputs",
    "plan_columns",
    "rebuild_qp",
]

# MIT Cheetah-Software ConvexMPCLocomotion defaults (cheetah_reference.md).
MIT_STATE_WEIGHTS = (0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1)
MIT_FORCE_WEIGHT = 4e-5
MINI_CHEETAH_MASS = 9.0  # kg, the robot MIT's numbers were tuned for
GO2_MASS = 16.085  # kg, Pinocchio model of example-robot-data's go2.urdf (robot.mass)


@dataclasses.dataclass(frozen=True)
class MPCConfig:
    """Convex MPC parameters.

    Attributes
    ----------
    horizon : int
        Steps :math:`N` (MIT: 10).
    iterations_between_mpc : int
        Control ticks per MPC step (MIT Mini Cheetah: 13 at 500 Hz, dtMPC 26 ms).
    state_weights : tuple of 12 floats
        Diagonal :math:`Q` in the order of :data:`STATE_NAMES` (default MIT's).
    force_weight : float
        :math:`\\alpha` on :math:`\\lVert f \\rVert^2`. MIT's 4e-5 is for the 9 kg Mini
        Cheetah; forces scale with the mass, so the default keeps MIT's balance of force
        and state costs on the 16.1 kg Go2: :math:`4 \\cdot 10^{-5} (9 / 16.085)^2 =
        1.25 \\cdot 10^{-5}` (with 4e-5 unscaled the Go2 drifts unstably in pitch and x
        while standing: the receding horizon under-uses force).
    mu : float
        Friction coefficient of the pyramid (MIT: 0.4).
    f_max : float
        Normal-force limit per stance foot, N. MIT's 120 N is for the 9 kg Mini
        Cheetah (1.36 m g); scaled to the 16.1 kg Go2 by the mass ratio: 215 N.
    solver : {"daqp", "osqp", "clarabel"}
        QP solver (DAQP measured fastest, ``bench/mpc.py``).
    tol : float
        Solver primal tolerance (tight, so logged plans satisfy the KKT conditions).
    max_solve_time : float
        Wall time after which a solve counts as late and falls back, s (default dtMPC,
        the real-time deadline). In simulation this makes a run depend on the machine's
        load (a loaded machine may see a rare fallback); set it large for bit-exact
        reproducible runs.
    """

    horizon: int = 10
    iterations_between_mpc: int = 13
    state_weights: tuple[float, ...] = MIT_STATE_WEIGHTS
    force_weight: float = 1.25e-5  # MIT_FORCE_WEIGHT * (MINI_CHEETAH_MASS / GO2_MASS) ** 2
    mu: float = 0.4
    f_max: float = 215.0  # 120 N * GO2_MASS / MINI_CHEETAH_MASS
    solver: Literal["daqp", "osqp", "clarabel"] = "daqp"
    tol: float = 1e-10
    max_solve_time: float = 0.026

    def check(self) -> None:
        """Check values; raise :class:`ConfigError` naming the key."""
        if len(self.state_weights) != 12 or any(w < 0 for w in self.state_weights):
            raise ConfigError(
                f"state_weights: expected 12 non-negative numbers in the order "
                f"{', '.join(STATE_NAMES)}, found {list(self.state_weights)}",
                key="state_weights",
            )
        checks = (("force_weight", self.force_weight), ("mu", self.mu), ("f_max", self.f_max),
                  ("horizon", self.horizon), ("iterations_between_mpc",
                                              self.iterations_between_mpc))
        for key, value in checks:
            if not value > 0:
                raise ConfigError(f"{key}: expected a positive number, found {value}", key=key)


@dataclasses.dataclass
class MPCPlan:
    """One MPC solve (or its fallback), everything needed to rebuild the QP.

    Attributes
    ----------
    forces : ndarray (N, 4, 3)
        Planned forces on the robot, world, N.
    states : ndarray (N, 13)
        Predicted states of steps 1..N.
    X_ref : ndarray (N, 12)
    contacts : ndarray (N, 4) of bool
    x0 : ndarray (13,)
    r : ndarray (4, 3)
        Foot minus CoM, world, m.
    inertia_w : ndarray (3, 3)
    yaw : float
    solve_time : float
        Wall time of build + solve, s.
    status : int
        1 solved, 0 no stance foot, < 0 solver failure.
    fallback : bool
        True when this plan is a shifted previous plan.
    """

    forces: np.ndarray
    states: np.ndarray
    X_ref: np.ndarray
    contacts: np.ndarray
    x0: np.ndarray
    r: np.ndarray
    inertia_w: np.ndarray
    yaw: float
    solve_time: float
    status: int
    fallback: bool = False

    def shifted(self, steps: int) -> MPCPlan:
        """This plan advanced by ``steps`` (last step repeated), marked as a fallback."""
        def shift(a: np.ndarray) -> np.ndarray:
            idx = np.minimum(np.arange(a.shape[0]) + steps, a.shape[0] - 1)
            return a[idx]

        return dataclasses.replace(
            self, forces=shift(self.forces), states=shift(self.states),
            X_ref=shift(self.X_ref), contacts=shift(self.contacts), fallback=True,
        )


_PREFETCH = "convex-mpc"  # the name of the background compilation of the MPC's kernel


def prefetch_kernels() -> bool:
    """Compile the MPC's QP kernel in a background process when the on-disk cache does not
    hold it yet (a machine's first run), while this process goes on with the rest of its
    set-up (imports, the leg and kinematics kernels); :meth:`ConvexMPC.warm_up` waits for
    it. Returns whether a compilation was started (:func:`invopt.jit.compile_in_background`:
    ``python -m controllers.mpc.warm``)."""
    import sys

    from invopt.jit import compile_in_background, missing_on_disk

    loaded = sys.modules.get("invopt.mpc_qp_kernel")
    if loaded is not None and loaded.stance_qp.signatures:  # compiled in this process: no
        return False  # look at the disk (every controller built calls this)
    if missing_on_disk("invopt.mpc_qp_kernel", "stance_qp"):  # a first run: start it before
        return compile_in_background(_PREFETCH, "controllers.mpc.warm", [])  # importing Numba
    from invopt.mpc_qp_kernel import stance_qp

    return compile_in_background(_PREFETCH, "controllers.mpc.warm", [stance_qp])


class ConvexMPC:
    """The MPC solver: model pieces in, plan out.

    Parameters
    ----------
    config : MPCConfig
    mass : float
        Total mass, kg.
    inertia_body : ndarray (3, 3)
        Inertia about the CoM, body frame, nominal stance, kg m^2.
    dt : float
        MPC step, s (``iterations_between_mpc / control_hz``).
    warm_up : bool
        Solve once now (:meth:`warm_up`); False leaves it to the caller (the locomotion
        stack warms its other kernels first, while the MPC's compiles in the background).
    """

    def __init__(self, config: MPCConfig, mass: float, inertia_body: np.ndarray,
                 dt: float, warm_up: bool = True) -> None:
        config.check()
        self.config = config
        self.mass = float(mass)
        self.inertia_body = np.asarray(inertia_body, float)
        self.dt = float(dt)
        self.weights = np.asarray(config.state_weights, float)
        self.columns = plan_columns(config.horizon)
        self.reset()
        if warm_up:
            self.warm_up()

    def warm_up(self) -> None:
        """One throw-away solve, then :meth:`reset`: imports and first-call costs must not
        make the first real solve late. On a machine's first run it waits for the kernel's
        background compilation if one runs (:func:`prefetch_kernels`) and loads the kernel
        from the cache; else it compiles the kernel here."""
        from invopt.jit import wait_for_background

        wait_for_background(_PREFETCH)
        N = self.config.horizon
        r = np.array([[0.2, -0.15, -0.3], [0.2, 0.15, -0.3], [-0.2, -0.15, -0.3],
                      [-0.2, 0.15, -0.3]])
        x0 = np.zeros(13)
        x0[12] = -GRAVITY
        self.solve(x0, np.zeros((N, 12)), np.ones((N, 4), bool), r, 0.0)
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan and the counters."""
        self.plan: MPCPlan | None = None
        self.solve_index = 0
        self.fallback_count = 0

    def solve(self, x0: np.ndarray, X_ref: np.ndarray, contacts: np.ndarray, r: np.ndarray,
              yaw: float, steps_since_last: int = 1) -> MPCPlan:
        """Solve one MPC problem; fall back to the shifted previous plan on failure or lateness.

        Parameters
        ----------
        x0 : ndarray (13,)
        X_ref : ndarray (N, 12)
        contacts : ndarray (N, 4) of bool
        r : ndarray (4, 3)
            Foot minus CoM, world, m.
        yaw : float
            Linearisation yaw, rad.
        steps_since_last : int
            MPC steps since the previous plan was made (for the fallback shift).
        """
        c = self.config
        t0 = time.perf_counter()
        inertia_w = world_inertia(self.inertia_body, yaw)
        qp = build_qp(x0, X_ref, contacts, self.mass, inertia_w, r, yaw, self.dt, self.weights,
                      c.force_weight, c.mu, c.f_max, full=False)
        sol = solve_qp(qp, c.solver, c.tol)
        elapsed = time.perf_counter() - t0
        status = 0 if qp.n == 0 else sol.status
        self.solve_index += 1
        ok = status >= 0 and elapsed <= c.max_solve_time and np.all(np.isfinite(sol.u))
        if ok or self.plan is None:
            u = sol.u if ok else np.zeros(qp.n)
            self.plan = MPCPlan(qp.expand(u), qp.predict(u), np.array(X_ref, float),
                                np.array(contacts, bool), np.array(x0, float),
                                np.array(r, float), inertia_w, float(yaw), elapsed, status,
                                fallback=not ok)
        else:
            self.plan = dataclasses.replace(self.plan.shifted(steps_since_last),
                                            solve_time=elapsed, status=status)
        if not ok:
            self.fallback_count += 1
        return self.plan

    def plan_values(self) -> list[float]:
        """Values of :func:`plan_columns` for the current plan (float64 as Python floats)."""
        return self.plan_array().tolist()

    def plan_array(self, out: np.ndarray | None = None) -> np.ndarray:
        """Values of :func:`plan_columns` for the current plan, float64 (written to ``out``
        when given, shape ``(len(columns),)``)."""
        p, c = self.plan, self.config
        if p is None:
            raise ConfigError("ConvexMPC.plan_values called before the first solve")
        tail = (p.yaw, self.dt, self.mass, c.mu, c.f_max, p.solve_time, float(p.status),
                float(p.fallback), float(self.fallback_count), float(self.solve_index))
        parts = (p.X_ref.reshape(-1), p.states[:, :12].reshape(-1), p.forces.reshape(-1),
                 p.contacts.reshape(-1), p.x0, p.r.reshape(-1), p.inertia_w.reshape(-1), tail)
        if out is None:
            return np.concatenate(parts, dtype=float, casting="unsafe")
        return np.concatenate(parts, out=out, casting="unsafe")
