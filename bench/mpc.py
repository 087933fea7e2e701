"""MPC solve times on the QPs of a logged trot: DAQP (chosen) vs OSQP, Clarabel and cvxpy.

1. Simulates a 1.0 m/s Go2 trot long enough for >= 1000 MPC solves and keeps its log.
2. Rebuilds each logged QP exactly (:func:`controllers.convex_mpc.rebuild_qp`) and solves
   it, in the same run, with: DAQP on the stance-reduced condensed dense QP (the
   controller's solver; timed with and without building the QP, built as the controller
   does, by the compiled ``build_qp(full=False)``; the NumPy build ``full=True`` of the
   inverse KKT timed beside it), OSQP and Clarabel on
   the same QP, and a straightforward cvxpy + Clarabel model (states as variables,
   dynamics as equalities, :class:`invopt.testing.reference_mpc.ReferenceMPC`).
   DAQP runs three times per QP: the first run's times are the figures asked for; the
   minimum of the three shows the cost without preemption on a shared machine.
3. Prints and writes to ``bench/results/mpc.json``: median and p99 times, the ratio
   cvxpy / DAQP, the largest force difference between DAQP and cvxpy, the largest
   relative objective difference, and the largest difference between the logged plan
   and the re-solved one (the log is exact to solver precision).

Usage: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/mpc.py [N_SOLVES]``
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).parent / "results" / "mpc.json"


def logged_trot(n_solves: int):
    """A 1.0 m/s trot log with at least ``n_solves`` MPC solves, and its controller."""
    from controllers.experiments.registry import default_config, get_entry, make_controller
    from controllers.robots import load_robot
    from controllers.sim import SimConfig, run

    robot = load_robot("go2")
    config = get_entry("mpc").apply_command(default_config("mpc", robot), gait="trot", vx=1.0)
    ctrl = make_controller("mpc", robot, config)
    duration = (n_solves + 2) * ctrl.dt_mpc
    result = run(ctrl, robot, SimConfig(duration=duration, initial="stand"))
    if result.fell:
        raise RuntimeError(f"the trot fell: {result.log.meta.fall}")
    return result.log, ctrl


def _stats(times: list[float]) -> dict[str, float]:
    a = np.asarray(times)
    return {"median_ms": float(np.median(a) * 1e3), "p99_ms": float(np.percentile(a, 99) * 1e3),
            "mean_ms": float(a.mean() * 1e3), "max_ms": float(a.max() * 1e3)}


def main(n_solves: int = 1000) -> dict:
    """Run the benchmark; return (and write) the figures."""
    from controllers.convex_mpc import logged_inputs
    from controllers.mpc.qp import solve_qp
    from invopt.io import atomic_write
    from invopt.mpc_qp import build_qp
    from invopt.srb import discrete_srb
    from invopt.testing.reference_mpc import ReferenceMPC

    log, ctrl = logged_trot(n_solves)
    cfg = ctrl.mpc.config
    frame = log.frame
    # Fallback rows hold a shifted earlier plan, not the solution of their logged QP.
    rows = frame[(frame["ctrl.mpc.new_solve"] > 0.5) & (frame["ctrl.mpc.fallback"] < 0.5)]
    rows = rows.iloc[:n_solves]
    w = np.asarray(cfg.state_weights)
    ref = ReferenceMPC(cfg.horizon, w, cfg.force_weight, cfg.mu)
    names = ("daqp_build_solve", "daqp_solve", "daqp_build_solve_min_of_3",
             "daqp_solve_min_of_3", "build_numpy_full", "osqp", "clarabel", "cvxpy_clarabel")
    times: dict[str, list[float]] = {k: [] for k in names}
    max_force_diff = max_rel_obj = max_log_diff = 0.0
    for _, row in rows.iterrows():
        inputs = logged_inputs(row, cfg.horizon)
        runs = []
        for _ in range(3):  # first run: the figure asked for; min of 3: without preemption
            t0 = time.perf_counter()
            qp = build_qp(**inputs, weights=w, alpha=cfg.force_weight, full=False)
            t1 = time.perf_counter()
            sol = solve_qp(qp, "daqp", cfg.tol)
            runs.append((t1 - t0, time.perf_counter() - t1))
        times["daqp_solve"].append(runs[0][1])
        times["daqp_build_solve"].append(sum(runs[0]))
        times["daqp_solve_min_of_3"].append(min(r[1] for r in runs))
        times["daqp_build_solve_min_of_3"].append(min(sum(r) for r in runs))
        t = time.perf_counter()
        build_qp(**inputs, weights=w, alpha=cfg.force_weight)
        times["build_numpy_full"].append(time.perf_counter() - t)
        for name in ("osqp", "clarabel"):
            t = time.perf_counter()
            solve_qp(qp, name, 1e-8)
            times[name].append(time.perf_counter() - t)
        t = time.perf_counter()
        Ad, Bd = discrete_srb(inputs["mass"], inputs["inertia_w"], inputs["r"], inputs["yaw"],
                              inputs["dt"])
        F_ref, obj_ref = ref.solve(qp.x0, qp.X_ref, inputs["contacts"], Ad, Bd, cfg.f_max)
        times["cvxpy_clarabel"].append(time.perf_counter() - t)
        F = qp.expand(sol.u)
        max_force_diff = max(max_force_diff, float(np.abs(F - F_ref).max()))
        max_rel_obj = max(max_rel_obj, abs(qp.objective(sol.u) - obj_ref) / abs(obj_ref))
        logged = np.array([row[c] for c in ctrl.mpc.columns if c.startswith("ctrl.mpc.force.")])
        max_log_diff = max(max_log_diff, float(np.abs(logged - F.reshape(-1)).max()))
    stats = {k: _stats(v) for k, v in times.items()}
    out = {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/mpc.py",
        "n_solves": len(rows),
        "source": "QPs logged by a 1.0 m/s Go2 trot (gait trot, horizon 10, dtMPC 26 ms)",
        "stance_variables_median": float(np.median(
            rows[[c for c in frame.columns if c.startswith("ctrl.mpc.contact.")]].sum(axis=1) * 3)),
        "times": stats,
        "ratio_cvxpy_over_daqp_median": stats["cvxpy_clarabel"]["median_ms"]
        / stats["daqp_solve"]["median_ms"],
        "max_abs_force_difference_daqp_vs_cvxpy_N": max_force_diff,
        "max_rel_objective_difference_daqp_vs_cvxpy": max_rel_obj,
        "max_abs_difference_logged_vs_resolved_N": max_log_diff,
        "in_loop_solve_time_median_ms": float(np.median(rows["ctrl.mpc.solve_time"]) * 1e3),
        "in_loop_solve_time_p99_ms": float(np.percentile(rows["ctrl.mpc.solve_time"], 99) * 1e3),
        "targets": {"median_ms": 0.3, "p99_ms": 1.0},
        "load_average_1min": os.getloadavg()[0],
    }
    text = json.dumps(out, indent=2, sort_keys=True)
    atomic_write(RESULTS, lambda tmp: Path(tmp).write_text(text))
    print(text)
    return out


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1000)
