"""What the MPC was given at each solve, for the first-step output-error fit.

:class:`MPCInputs` holds, per solve :math:`i`, the initial state :math:`x_{0,i}`, the
reference :math:`X_{ref,i}`, the contact schedule of its :math:`N` steps, the lever
arms :math:`r_i`, the linearisation yaw and the world inertia, and the force the robot
was given at that tick (the *target*: the MPC's first-step force). Two sources:

* a log with the MPC's ``ctrl.mpc.*`` columns: the logged inputs
  (:func:`inputs_from_plans`; the plan forces themselves are not used);
* any other log: the inputs rebuilt by a replay of the controller's conventions (for
  this project's locomotion stack :class:`controllers.mpc.replay.StackReplay`, which
  uses :func:`solve_period`, :func:`scheduled_contacts` and :func:`future_contacts`).

Data-only pieces, no controller code:

* :func:`applied_forces`: the commanded ``grf`` (or the measured contact force);
* :func:`solve_period`: a sampled MPC holds its first-step force between solves, so
  the applied forces are piecewise constant on its solve period: the tick-to-tick
  changes off the solve grid are noise only (zero for noise-free forces);
* :func:`scheduled_contacts`: a foot is in the MPC's stance schedule when its applied
  force is non-zero.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from invopt.errors import InfeasibleFitError
from invopt.log import Log

__all__ = [
    "MPCInputs",
    "PlanSource",
    "PooledSource",
    "applied_forces",
    "concat_inputs",
    "future_contacts",
    "inputs_from_plans",
    "scheduled_contacts",
    "solve_period",
]

_P = "ctrl.mpc."


@dataclasses.dataclass(frozen=True, eq=False)
class MPCInputs:
    """The inputs of :math:`S` MPC solves and the applied first-step forces.

    Attributes
    ----------
    ticks : ndarray (S,) of int
        Log rows of the solves.
    x0 : ndarray (S, 13)
    X_ref : ndarray (S, N, 12)
    contacts : ndarray (S, N, 4) of bool
    r : ndarray (S, 4, 3)
        Feet minus CoM, world, m.
    yaw : ndarray (S,)
        Linearisation yaw, rad.
    inertia_w : ndarray (S, 3, 3)
    targets : ndarray (S, 4, 3)
        Applied force of each solve's tick (zero on swing feet), N.
    future : ndarray (S, N, 4, 3)
        Applied forces at the ticks of the solve's steps (pseudo-plans, for start points).
    mass, mu, f_max, dt : float
    horizon, dt_ticks, period : int
        :math:`N`, the MPC step and the solve period in control ticks.
    control_hz : float
    source : str
    """

    ticks: np.ndarray
    x0: np.ndarray
    X_ref: np.ndarray
    contacts: np.ndarray
    r: np.ndarray
    yaw: np.ndarray
    inertia_w: np.ndarray
    targets: np.ndarray
    future: np.ndarray
    mass: float
    mu: float
    f_max: float
    dt: float
    horizon: int
    dt_ticks: int
    period: int
    control_hz: float
    source: str

    def __len__(self) -> int:
        return int(self.ticks.size)

    def subset(self, index: np.ndarray) -> MPCInputs:
        """The solves ``index`` (an index array or a boolean mask)."""
        per_solve = ("ticks", "x0", "X_ref", "contacts", "r", "yaw", "inertia_w", "targets",
                     "future")
        return dataclasses.replace(self, **{k: getattr(self, k)[index] for k in per_solve})

    def with_targets(self, forces: np.ndarray, future: np.ndarray | None = None) -> MPCInputs:
        """The same solves with other applied forces (e.g. noisy ones), shape (S, 4, 3)."""
        forces = np.asarray(forces, float)
        if forces.shape != self.targets.shape:
            from invopt.errors import ShapeError

            raise ShapeError(f"expected targets of shape {self.targets.shape}, found "
                             f"{forces.shape}")
        return dataclasses.replace(self, targets=forces,
                                   future=self.future if future is None else future)


def applied_forces(log: Log) -> tuple[np.ndarray, str]:
    """The forces the robot was given, (T, 4, 3), and where they come from.

    The commanded ``grf`` when ``meta.commands_grf`` is true, else the measured
    ``contact_force``.

    Raises
    ------
    InfeasibleFitError
        If the log has neither.
    """
    if log.meta.commands_grf:
        return log.field("grf").astype(float), "grf (commanded)"
    if log.has("contact_force"):
        return log.field("contact_force").astype(float), "contact_force (measured)"
    raise InfeasibleFitError(
        "the log has no applied forces: its grf columns are not commands (meta.commands_grf "
        "is false) and it has no contact_force columns; the MPC class is fitted to the forces "
        "a controller applied, so import them (grf_is_command, or the measured contact forces)")


def scheduled_contacts(forces: np.ndarray, threshold: float = 1e-9) -> np.ndarray:
    """Feet with a non-zero applied force (norm above ``threshold`` N), (T, 4) bool."""
    return np.linalg.norm(np.asarray(forces, float), axis=-1) > threshold


def future_contacts(contacts: np.ndarray, ticks: np.ndarray, horizon: int,
                    dt_ticks: int) -> np.ndarray:
    """The realised schedule at the ticks of each solve's steps, (S, N, 4): step ``k`` of
    the solve at tick ``t`` is the contact of tick ``t + k dt_ticks``."""
    idx = np.asarray(ticks)[:, None] + dt_ticks * np.arange(horizon)[None, :]
    return np.asarray(contacts)[idx]


def _changes(forces: np.ndarray) -> np.ndarray:
    """:math:`d_t = \\lVert f_t - f_{t-1} \\rVert^2` over the force components non-zero at
    both ticks (:math:`d_0 = 0`), and the number of those components, (T,) each."""
    F = np.asarray(forces, float).reshape(len(forces), -1)
    on = np.repeat(scheduled_contacts(forces), 3, axis=1)
    both = on[1:] & on[:-1]
    d = np.zeros(len(F))
    d[1:] = np.where(both, (F[1:] - F[:-1]) ** 2, 0.0).sum(axis=1)
    n = np.zeros(len(F))
    n[1:] = both.sum(axis=1)
    return d, n


def solve_period(forces: np.ndarray, max_period: int = 40, rtol: float = 0.1
                 ) -> dict[str, Any]:
    """Solve period and phase of a sampled MPC from its applied forces.

    A sampled MPC holds its force between solves, so the tick-to-tick changes
    :math:`d_t = \\lVert f_t - f_{t-1} \\rVert^2` (stance components) off the solve grid
    :math:`t \\equiv \\phi \\pmod p` are force noise only. For each period the phase is
    the residue class holding the largest changes, and the off-grid mean change per
    component, :math:`\\hat\\sigma^2(p) = \\sum_{t \\not\\equiv \\phi} d_t / (2
    \\sum_{t \\not\\equiv \\phi} n_t)`, estimates the noise variance for the true period
    and its divisors and is larger for any other period.

    Parameters
    ----------
    forces : ndarray (T, 4, 3)
    max_period : int
        Longest period tried, ticks.
    rtol : float
        Periods whose :math:`\\hat\\sigma^2` is within this fraction of the smallest are
        equivalent (the true period's divisors); the largest is taken.

    Returns
    -------
    dict
        ``period``, ``phase``, ``sigma2`` (the noise variance estimate, N^2),
        ``held_share`` (the off-grid share of all tick-to-tick change: 0 for forces held
        exactly between solves), ``next_best`` (the best period that is neither a
        divisor nor the period) and its ``next_sigma2``. Period 1 (and ``sigma2`` nan)
        when no period of 2 or more holds the forces (their off-grid change is not below
        half the median over periods): a solve every tick, or forces that are not held.
    """
    d, n = _changes(forces)
    T = d.size
    total = float(d.sum())
    best: dict[int, tuple[float, int, float]] = {}
    for p in range(2, min(max_period, max(T // 4, 2)) + 1):
        res = np.arange(T) % p
        on_grid = np.bincount(res, weights=d, minlength=p)
        phase = int(np.argmax(on_grid))
        off = res != phase
        count = float(n[off].sum())
        change = float(d[off].sum())
        if count > 0:
            best[p] = (change / (2.0 * count), phase, change)
    if not best:
        return {"period": 1, "phase": 0, "sigma2": float("nan"), "held_share": float("nan"),
                "next_best": None, "next_sigma2": None}
    values = np.array([v for v, _, _ in best.values()])
    smallest = float(values.min())
    floor = 1e-20 * max(total / max(float(n.sum()), 1.0), 1e-300)
    if not smallest <= 0.5 * float(np.median(values)) + floor:
        # no period holds the forces: they change every tick (a solve per tick, or noise)
        return {"period": 1, "phase": 0, "sigma2": float("nan"),
                "held_share": 1.0 if total > 0 else float("nan"), "next_best": None,
                "next_sigma2": None}
    period = max(p for p, (v, _, _) in best.items() if v <= smallest * (1.0 + rtol) + floor)
    others = [p for p in best if period % p != 0]
    nxt = min(others, key=lambda p: best[p][0]) if others else None
    sigma2, phase, change = best[period]
    return {"period": int(period), "phase": phase % period, "sigma2": float(sigma2),
            "held_share": float(change / total) if total > 0 else float("nan"),
            "next_best": None if nxt is None else int(nxt),
            "next_sigma2": None if nxt is None else float(best[nxt][0])}


def inputs_from_plans(log: Log) -> MPCInputs:
    """The logged inputs of every successful solve of a log with ``ctrl.mpc.*`` columns.

    The targets are the applied forces at the solve ticks (the plans' first steps); the
    plans' later steps are not used.

    Raises
    ------
    InfeasibleFitError
        If the log has no plans.
    """
    from invopt.inverse.kkt_log import has_plans, mpc_horizon
    from invopt.mpc_qp import LEGS, STATE_NAMES

    if not has_plans(log):
        raise InfeasibleFitError("the log carries no MPC plans (ctrl.mpc.* columns); rebuild "
                                 "the inputs with a replay (controllers.mpc.replay)")
    N, frame = mpc_horizon(log), log.frame
    ok = ((frame[_P + "new_solve"].to_numpy() > 0.5) & (frame[_P + "status"].to_numpy() >= 1)
          & (frame[_P + "fallback"].to_numpy() < 0.5))
    rows = np.flatnonzero(ok)

    def block(cols: list[str]) -> np.ndarray:
        return frame[cols].to_numpy(float)[rows]

    forces, _ = applied_forces(log)
    S = rows.size
    contacts = block([f"{_P}contact.{k}.{leg}" for k in range(N) for leg in LEGS]) > 0.5
    dt = float(np.median(block([_P + "dt"]))) if S else 0.0
    hz = float(log.meta.control_hz or 500.0)
    dt_ticks = max(round(dt * hz), 1)
    idx = np.minimum(rows[:, None] + dt_ticks * np.arange(N)[None, :], len(log) - 1)
    mass, mu, f_max = (float(np.median(block([_P + s]))) for s in ("mass", "mu", "f_max"))
    return MPCInputs(
        ticks=rows,
        x0=block([f"{_P}x0.{s}" for s in (*STATE_NAMES, "g")]),
        X_ref=block([f"{_P}ref.{k}.{s}" for k in range(N) for s in STATE_NAMES]
                    ).reshape(S, N, 12),
        contacts=contacts.reshape(S, N, 4),
        r=block([f"{_P}r.{leg}.{a}" for leg in LEGS for a in "xyz"]).reshape(S, 4, 3),
        yaw=block([_P + "yaw"])[:, 0],
        inertia_w=block([f"{_P}inertia_w.{i}{j}" for i in range(3) for j in range(3)]
                        ).reshape(S, 3, 3),
        targets=forces[rows], future=forces[idx], mass=mass, mu=mu, f_max=f_max, dt=dt,
        horizon=N, dt_ticks=dt_ticks, period=dt_ticks, control_hz=hz,
        source="logged MPC inputs (ctrl.mpc.*)",
    )


class PlanSource:
    """The logged inputs of a log with plans: one structure, the logged one."""

    def __init__(self, log: Log) -> None:
        self._inputs = inputs_from_plans(log)
        i = self._inputs
        self.period, self.control_hz = i.period, i.control_hz
        forces, self.force_source = applied_forces(log)
        self.period_support = solve_period(forces)
        self.command_source = "logged MPC reference (ctrl.mpc.ref.*)"

    def inputs(self, horizon: int, dt_ticks: int | None = None) -> MPCInputs:
        return self._inputs


def concat_inputs(parts: list[MPCInputs], offsets: list[int]) -> MPCInputs:
    """The solves of several logs as one set, each log's ticks shifted by its offset (its
    first row in the pooled log).

    Raises
    ------
    ConfigError
        When the parts differ in structure (horizon, step, period) or robot.
    """
    from invopt.errors import ConfigError

    first = parts[0]
    for p in parts[1:]:
        same = (p.horizon, p.dt_ticks, p.period, p.mass) == (first.horizon, first.dt_ticks,
                                                              first.period, first.mass)
        if not same:
            raise ConfigError(
                f"pooled logs differ in their MPC structure or robot (horizon, step, period, "
                f"mass {first.horizon, first.dt_ticks, first.period, first.mass} vs "
                f"{p.horizon, p.dt_ticks, p.period, p.mass}): pool logs of one controller",
                key="logs")
    per_solve = ("x0", "X_ref", "contacts", "r", "yaw", "inertia_w", "targets", "future")
    joined = {k: np.concatenate([getattr(p, k) for p in parts]) for k in per_solve}
    ticks = np.concatenate([p.ticks + off for p, off in zip(parts, offsets, strict=True)])
    return dataclasses.replace(first, ticks=ticks, **joined)


class PooledSource:
    """Several logs' input sources as one (:class:`~invopt.inverse.mpc.InverseMPC`'s
    ``replay`` for pooled logs): solves of log ``i`` keep their ticks shifted by
    ``offsets[i]``, the rows before it in the pooled log. Solve period, force noise and
    sources are the first log's (the others must have the same period)."""

    def __init__(self, sources: list[Any], lengths: list[int]) -> None:
        from invopt.errors import ConfigError

        if not sources or len(sources) != len(lengths):
            raise ConfigError(f"PooledSource: expected one length per source, found "
                              f"{len(lengths)} for {len(sources)}", key="sources")
        periods = {int(s.period) for s in sources}
        if len(periods) > 1:
            raise ConfigError(f"pooled logs have different solve periods {sorted(periods)} "
                              "ticks: pool logs of one controller", key="logs")
        self.sources = sources
        self.offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int).tolist()
        s0 = sources[0]
        self.period, self.control_hz = s0.period, s0.control_hz
        self.period_support = s0.period_support
        self.force_source, self.command_source = s0.force_source, s0.command_source

    def inputs(self, horizon: int, dt_ticks: int | None = None) -> MPCInputs:
        return concat_inputs([s.inputs(horizon, dt_ticks) for s in self.sources], self.offsets)
