"""Inverse KKT benchmark: fit time for 400 MPC solves, accuracy over random weights and noise.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/kkt.py [--draws 6]``

Figures (medians over repeats) go to ``bench/results/ioc.json`` under the key
``inverse_kkt`` (the rest of that file is ``bench/ioc.py``'s). Baseline measured
in the same run: DAQP solves of the same 400 stance-reduced QPs (the rebuilt
problems, which carry unit weights: same sizes and constraints as the MPC's, not its
exact cost), so the fit time is stated as a ratio to a forward solve of each.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

RESULTS = Path(__file__).with_name("results") / "ioc.json"


def trot(robot, duration, **weights):
    from controllers.experiments.registry import default_config, get_entry, make_controller
    from controllers.sim import SimConfig, run

    cfg = get_entry("mpc").apply_command(default_config("mpc", robot), gait="trot", vx=0.5)
    cfg = cfg.with_mpc(max_solve_time=10.0, **weights)
    res = run(make_controller("mpc", robot, cfg), robot, SimConfig(duration=duration,
                                                                   initial="stand"))
    return cfg, res


def truth(cfg):
    w = np.asarray(cfg.mpc.state_weights, float)
    return np.append(w, cfg.mpc.force_weight) / w.sum()


def max_rel_error(est, true, floor=1e-3):
    from invopt.inverse.kkt import KKT_TERMS

    errs = []
    for j, k in enumerate(KKT_TERMS):
        if est.identified_[k]:
            scale = true[j] if true[j] > 0 else floor * true.max()
            errs.append(abs(est.theta_[j] - true[j]) / scale)
    return float(max(errs)), len(errs)


def main() -> None:
    from controllers.mpc.qp import solve_qp
    from controllers.robots import load_robot
    from invopt.inverse.kkt import InverseKKT
    from invopt.inverse.kkt_log import plans_from_log

    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    robot = load_robot("go2")
    cfg, res = trot(robot, 16.0)
    log = res.log
    # 400 solves: the fit on the first 400 solves of a 16 s trot.
    t_fit, t_fwd = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        plans, forces, _ = plans_from_log(log)
        plans, forces = plans[:400], forces[:400]
        est = InverseKKT().fit_plans(plans, forces)
        t_fit.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for p in plans:
            solve_qp(p, "daqp", cfg.mpc.tol)  # same-size QPs (unit weights), not its cost
        t_fwd.append(time.perf_counter() - t0)
    exact_err, exact_n = max_rel_error(est, truth(cfg))
    # Noise 2 % on the plans.
    rng = np.random.default_rng(0)
    noisy = [u * (1.0 + 0.02 * rng.standard_normal(u.shape)) for u in forces]
    t0 = time.perf_counter()
    est_n = InverseKKT().fit_plans(plans, noisy)
    t_noisy = time.perf_counter() - t0
    noisy_err, noisy_n = max_rel_error(est_n, truth(cfg))
    # Random stable weights (log-uniform x10 around the defaults, two set to zero).
    draws = []
    base = np.asarray(cfg.mpc.state_weights, float)
    for _ in range(args.draws):
        w = base * np.exp(rng.uniform(np.log(0.1), np.log(10.0), size=12))
        w[rng.choice([0, 1, 3, 4, 9, 10], size=2, replace=False)] = 0.0
        c, r = trot(robot, 10.0, state_weights=tuple(w))
        if r.fell:
            draws.append({"fell": True})
            continue
        e = InverseKKT().fit(r.log)
        err, n = max_rel_error(e, truth(c))
        draws.append({"fell": False, "max_rel_error_identified": err, "n_identified": n,
                      "kkt_residual_median": float(np.median(e.residual_))})
    ok = [d for d in draws if not d["fell"]]
    out = {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/kkt.py",
        "n_solves": len(plans),
        "fit_time_s_median": float(np.median(t_fit)),
        "forward_daqp_time_s_median": float(np.median(t_fwd)),
        "fit_over_forward_ratio": float(np.median(t_fit) / np.median(t_fwd)),
        "exact_max_rel_error_identified": exact_err, "exact_n_identified": exact_n,
        "noise_2pct_max_rel_error_identified": noisy_err, "noise_2pct_n_identified": noisy_n,
        "noise_2pct_fit_time_s": t_noisy,
        "random_draws": draws,
        "random_draws_stable": len(ok),
        "random_max_rel_error_median": float(np.median(
            [d["max_rel_error_identified"] for d in ok])) if ok else None,
        "load_average": os.getloadavg()[0],
    }
    data = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    data["inverse_kkt"] = out
    from invopt.io import atomic_write

    atomic_write(RESULTS, lambda tmp: Path(tmp).write_text(json.dumps(data, indent=2) + "\n"))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
