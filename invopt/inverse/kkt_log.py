"""MPC solves from a Log, for :class:`invopt.inverse.kkt.InverseKKT`.

Two sources, stated in every fit (``InverseKKT.source_``):

* **logged plans** — the log carries the MPC's ``ctrl.mpc.*`` columns
  (:func:`invopt.mpc_qp.plan_columns`): each solve's initial state, reference,
  contact schedule, model pieces and planned forces. The QP of each solve is
  rebuilt exactly (:func:`invopt.mpc_qp.build_qp`); solves that failed or fell
  back to a shifted plan are left out.
* **realised trajectory** — any other log (another controller, an imported
  run): pseudo-plans made of what happened. Every MPC period the initial state
  is the logged SRB state, the "plan" is the commanded ground-reaction forces
  over the next ``N`` periods on the feet in contact, and the reference is the
  regulation target (logged velocity command integrated from the initial pose,
  the median CoM height, zero roll and pitch). A finite-horizon QP controller
  would make these the solution of its QP only approximately at best, so a
  small KKT residual here would be a strong finding, and a large one says that
  the log is not explained by this class.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from invopt.errors import InfeasibleFitError
from invopt.log import Log
from invopt.mpc_qp import LEGS, StanceQP, build_qp

__all__ = ["has_plans", "mpc_horizon", "plans_from_log", "plans_from_trajectory"]

_P = "ctrl.mpc."
DEFAULT_DT = 0.026  # MIT Mini Cheetah: 13 ticks at 500 Hz (cheetah_reference.md)
DEFAULT_MU, DEFAULT_FMAX = 0.4, 1e4


def mpc_horizon(log: Log) -> int:
    """Horizon of the logged plans (number of ``ctrl.mpc.ref.<k>.roll`` columns)."""
    return sum(1 for c in log.frame.columns if c.startswith(_P + "ref.") and c.endswith(".roll"))


def has_plans(log: Log) -> bool:
    """Whether the log carries complete MPC plans (every column of
    :func:`invopt.mpc_qp.plan_columns` and ``new_solve``; a controller that logs only its
    reference, like the Q-gradient controller, has none)."""
    from invopt.mpc_qp import plan_columns

    N = mpc_horizon(log)
    cols = set(log.frame.columns)
    return N > 0 and _P + "new_solve" in cols and all(c in cols for c in plan_columns(N))


def _forces_columns(horizon: int) -> list[str]:
    return [f"{_P}force.{k}.{leg}.{a}" for k in range(horizon) for leg in LEGS for a in "xyz"]


def plans_from_log(log: Log) -> tuple[list[StanceQP], list[np.ndarray], dict[str, Any]]:
    """The rebuilt QPs and logged solutions of every successful solve.

    Returns
    -------
    plans : list of StanceQP
    forces : list of ndarray
        Logged planned forces on the decision variables (stance feet).
    info : dict
        ``n_solves``, ``n_skipped`` (failed or fallback solves), ``horizon``, ``dt``
        and ``ticks`` (the log row of each plan).
    """
    from invopt.mpc_qp import STATE_NAMES

    N = mpc_horizon(log)
    frame = log.frame
    new = frame[_P + "new_solve"].to_numpy() > 0.5
    ok = new & (frame[_P + "status"].to_numpy() >= 1) & (frame[_P + "fallback"].to_numpy() < 0.5)
    rows = np.flatnonzero(ok)

    def block(cols: list[str]) -> np.ndarray:
        missing = [c for c in cols if c not in frame.columns]
        if missing:
            raise InfeasibleFitError(
                f"the log's MPC plans lack column {missing[0]!r}; it was not written by this "
                "version's mpc or leg-utility controller (see invopt.mpc_qp.plan_columns)"
            )
        return frame[cols].to_numpy(float)[rows]

    X_ref = block([f"{_P}ref.{k}.{s}" for k in range(N) for s in STATE_NAMES]).reshape(-1, N, 12)
    contacts = block([f"{_P}contact.{k}.{leg}" for k in range(N) for leg in LEGS]) > 0.5
    x0 = block([f"{_P}x0.{s}" for s in (*STATE_NAMES, "g")])
    inertia = block([f"{_P}inertia_w.{i}{j}" for i in range(3) for j in range(3)])
    r = block([f"{_P}r.{leg}.{a}" for leg in LEGS for a in "xyz"]).reshape(-1, 4, 3)
    scalars = block([_P + s for s in ("yaw", "dt", "mass", "mu", "f_max")])
    U = block(_forces_columns(N))
    unit = np.ones(12)
    plans, forces, kept = [], [], []
    for i in range(rows.size):
        yaw, dt, mass, mu, f_max = scalars[i]
        qp = build_qp(x0[i], X_ref[i], contacts[i].reshape(N, 4), mass,
                      inertia[i].reshape(3, 3), r[i], yaw, dt, unit, 1.0, mu, f_max)  # fmt: skip
        if qp.n == 0:
            continue
        plans.append(qp)
        forces.append(U[i][qp.columns])
        kept.append(int(rows[i]))
    info = {"n_solves": len(plans), "n_skipped": int(new.sum() - ok.sum()), "horizon": N,
            "ticks": np.asarray(kept, np.int64),
            "dt": float(np.median(scalars[:, 1])) if rows.size else None}  # fmt: skip
    return plans, forces, info


def _srb_states(log: Log) -> np.ndarray:
    """MIT's 13-state vector per row: rpy, CoM, world angular velocity, CoM velocity, g."""
    from invopt.rotations import GRAVITY, rpy_from_quat

    quat = log.field("base_quat")
    rpy = np.array([rpy_from_quat(q) for q in quat])
    rpy[:, 2] = np.unwrap(rpy[:, 2])
    pos = log.field("com_pos") if log.has("com_pos") else log.field("base_pos")
    vel = log.field("com_vel") if log.has("com_vel") else log.field("base_lin_vel")
    g = np.full((len(log), 1), -GRAVITY)
    return np.hstack([rpy, pos, log.field("base_ang_vel"), vel, g])


def plans_from_trajectory(
    log: Log, horizon: int = 10, dt: float | None = None
) -> tuple[list[StanceQP], list[np.ndarray], dict[str, Any]]:
    """Pseudo-plans from the realised trajectory (see the module docstring).

    Parameters
    ----------
    log : Log
        Needs ``meta.mass`` and ``meta.inertia_body``.
    horizon : int
        Steps per pseudo-plan.
    dt : float, optional
        Period between steps, s (default: the MPC period of the logged
        controller config if any, else 26 ms).
    """
    from invopt.srb import world_inertia

    meta = log.meta
    if meta.mass is None or meta.inertia_body is None:
        raise InfeasibleFitError(
            "the log's metadata lacks mass or inertia_body, which the single-rigid-body MPC "
            "model needs; add them to the metadata (e.g. `invopt import --mapping`)"
        )
    cfg = dict(meta.controller_config or {})
    hz = meta.control_hz or (1.0 / float(np.median(np.diff(log.t))))
    if dt is None:
        its = cfg.get("iterations_between_mpc")
        dt = its / hz if its else DEFAULT_DT
    step = max(round(dt * hz), 1)
    X = _srb_states(log)
    grf = log.field("grf").reshape(len(log), 12)
    contact = log.field("contact")
    feet = log.field("foot_pos")
    cmd = log.field("cmd_vel") if log.has("cmd_vel") else np.zeros((len(log), 3))
    z_ref = float(np.median(X[:, 5]))
    I_b = np.asarray(meta.inertia_body, float).reshape(3, 3)
    mu, f_max = float(cfg.get("mu", DEFAULT_MU)), float(cfg.get("f_max", DEFAULT_FMAX))
    plans, forces = [], []
    for j in range(0, len(log) - horizon * step, step):
        idx = j + step * np.arange(horizon)
        x0, yaw = X[j], X[j, 2]
        tk = dt * (1 + np.arange(horizon))
        c, s = np.cos(yaw), np.sin(yaw)
        v_w = np.array([c * cmd[j, 0] - s * cmd[j, 1], s * cmd[j, 0] + c * cmd[j, 1], 0.0])
        X_ref = np.zeros((horizon, 12))
        X_ref[:, 2] = yaw + cmd[j, 2] * tk
        X_ref[:, 3:5] = x0[3:5] + np.outer(tk, v_w[:2])
        X_ref[:, 5] = z_ref
        X_ref[:, 8] = cmd[j, 2]
        X_ref[:, 9:12] = v_w
        qp = build_qp(x0, X_ref, contact[idx], meta.mass, world_inertia(I_b, yaw),
                      feet[j] - x0[3:6], yaw, dt, np.ones(12), 1.0, mu, f_max)  # fmt: skip
        if qp.n == 0:
            continue
        plans.append(qp)
        forces.append(grf[idx].reshape(-1)[qp.columns])
    if not plans:
        raise InfeasibleFitError(
            f"the log ({len(log)} ticks) is too short or has no foot in contact: no "
            f"{horizon}-step window of {dt * 1e3:.0f} ms periods could be formed"
        )
    info = {"n_solves": len(plans), "n_skipped": 0, "horizon": horizon, "dt": dt}
    return plans, forces, info
