"""Forward-solver benchmark: HJB policy iteration vs the CARE, SLIP table and value iteration.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/forward.py [--repeats 5]``

Figures (medians over repeats) go to ``bench/results/forward.json``:

* ``hjb_lq``: :class:`invopt.forward.HJBPolicyIteration` (degree 2, collocation) on random
  LQ systems of 4 and 12 states, against :func:`invopt.lqr.care` timed in the same run
  (ratio), with the iterations and the largest relative difference of P and K.
* ``slip``: the transition table of the SLIP apex map over 31 heights x 33 touchdown angles
  built by the vectorised integrator and by ``solve_ivp`` point by point (the largest
  difference between them), value-iteration time and sweeps, and the largest difference
  between the value-iteration value and the linear-solve evaluation of its greedy policy.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

RESULTS = Path(__file__).with_name("results") / "forward.json"


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def bench_hjb(n, m, tau, repeats):
    from invopt.forward import ControlAffineSystem, HJBPolicyIteration
    from invopt.lqr import care, stabilising_gain
    from invopt.testing.synthetic import random_system

    s = random_system(n, m=m, seed=n)
    system = ControlAffineSystem.linear(s.A, s.B, s.H_X, s.H_F)
    K0 = stabilising_gain(s.A, s.B)
    t_pi, pi = timed(lambda: HJBPolicyIteration(degree=2, tau=tau, tol=1e-12).solve(system, K0),
                     repeats)
    t_care, (P, K) = timed(lambda: care(s.A, s.B, s.H_X, s.H_F, tau), repeats)
    P_pi = pi.features_.quadratic_part(pi.theta_)
    K_pi = -pi.policy(np.eye(n)).T
    return {
        "n": n, "m": m, "tau": tau, "n_features": pi.features_.n_features,
        "n_points": len(pi.points_), "iterations": pi.n_iter_,
        "policy_iteration_time_s_median": t_pi, "care_time_s_median": t_care,
        "policy_iteration_over_care_ratio": t_pi / t_care,
        "P_max_rel_diff": float(np.abs(P_pi - P).max() / np.abs(P).max()),
        "K_max_rel_diff": float(np.abs(K_pi - K).max() / np.abs(K).max()),
        "hjb_residual_rms": pi.residual_,
    }


def bench_slip(repeats):
    from invopt.forward import SLIPParams, evaluate_policy, transition_table, value_iteration

    p = SLIPParams()
    energy = p.energy(1.0, 5.0)
    heights = np.linspace(0.9, 1.2, 31)
    alphas = np.radians(np.linspace(16.0, 32.0, 33))
    t_batch, table = timed(lambda: transition_table(heights, alphas, energy), repeats)
    t_ivp, table_ivp = timed(
        lambda: transition_table(heights, alphas, energy, method="solve_ivp"), 1)
    t_vi, res = timed(lambda: value_iteration(table, 1.0, gamma=0.9, tol=1e-13), repeats)
    return {
        "params": {"m": p.m, "l0": p.l0, "k": p.k, "g": p.g, "energy_J": energy,
                   "target_height_m": 1.0, "gamma": 0.9},
        "grid": [len(heights), len(alphas)],
        "falls_in_table": int(table.fell.sum()),
        "table_batch_time_s_median": t_batch,
        "table_solve_ivp_time_s": t_ivp,
        "table_solve_ivp_over_batch_ratio": t_ivp / t_batch,
        "table_max_abs_diff_m": float(np.nanmax(np.abs(table.next_height
                                                       - table_ivp.next_height))),
        "table_fall_flags_equal": bool(np.array_equal(table.fell, table_ivp.fell)),
        "value_iteration_time_s_median": t_vi,
        "value_iteration_sweeps": res.n_iter,
        "value_vs_linear_policy_evaluation_max_abs_diff": float(
            np.abs(evaluate_policy(res) - res.value).max()),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    out = {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/forward.py",
        "repeats": args.repeats,
        "hjb_lq": [bench_hjb(n, m, tau, args.repeats)
                   for n, m in ((4, 2), (12, 6)) for tau in (None, 0.5)],
        "slip": bench_slip(args.repeats),
        "load_average": os.getloadavg()[0],
    }
    from invopt.io import atomic_write

    atomic_write(RESULTS, lambda tmp: Path(tmp).write_text(json.dumps(out, indent=2) + "\n"))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
