"""Coverage of the MPC fits' 95 % intervals: inverse KKT on noisy plans, inverse MPC in closed loop.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/coverage_mpc.py [--plan-trials 40]
[--closed-loop-trials 12] [--seed 0]``

Two classes, one record per (trial, weight) with the class name, the weight name, the
truth and the estimate (normalised: state weights sum to one), the interval and whether
the fit calls the weight identified:

* ``mpc_plans_2pct`` (:func:`mpc_plan_trials`): the QPs of 150 consecutive solves of a
  closed-loop trot with the identification protocol (inputs from its log), solved by DAQP
  for random weights (x10 log-uniform about the MIT defaults, two of roll, pitch, x, y,
  vx, vy set to zero, the force weight x3 either way); 2 % multiplicative noise on every
  planned force; :class:`invopt.inverse.kkt.InverseKKT` (inverse KKT, then output error).
* ``mpc_closed_loop_2pct`` (:func:`mpc_closed_loop_trials`): closed-loop protocol runs of
  stable random MPCs (unstable draws redrawn), plan columns dropped, 2 % multiplicative
  noise on the applied forces of every tick; :class:`invopt.inverse.mpc.InverseMPC`.
  Each draw is simulated once and fitted with several noise seeds.

Per class the summary states: the share of intervals holding the truth (target >= 0.90),
the median relative error of identified weights, and the share of "confident wrong"
records (identified, truth outside, error > 20 %; target <= 0.02). Written to
``bench/results/coverage_mpc.json``.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np

# ``python bench/X.py`` puts this folder first on sys.path, where a script named like an
# installed package (e.g. ``coverage``, which Numba probes at import) would shadow it.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

RESULTS = Path(__file__).with_name("results") / "coverage_mpc.json"
TERMS = ("roll", "pitch", "yaw", "x", "y", "z", "wx", "wy", "wz", "vx", "vy", "vz", "force")
NOISE = 0.02


def _robot():
    from controllers.robots import load_robot

    return load_robot("go2")


def _base_config(robot):
    from controllers.experiments.registry import default_config, get_entry

    cfg = get_entry("mpc").apply_command(default_config("mpc", robot), gait="trot", vx=1.0)
    return cfg.with_mpc(max_solve_time=10.0)  # no wall-clock fallbacks


def draw_weights(rng: np.random.Generator, base) -> tuple[np.ndarray, float]:
    """State weights x10 log-uniform about ``base``'s, two of roll, pitch, x, y, vx, vy
    zero; the force weight x3 log-uniform."""
    w = np.asarray(base.mpc.state_weights, float) * np.exp(
        rng.uniform(np.log(0.1), np.log(10.0), 12))
    w[rng.choice([0, 1, 3, 4, 9, 10], size=2, replace=False)] = 0.0
    alpha = base.mpc.force_weight * float(np.exp(rng.uniform(np.log(1 / 3), np.log(3.0))))
    return w, alpha


def _normalised(w: np.ndarray, alpha: float) -> np.ndarray:
    return np.append(w, alpha) / float(np.sum(w))


def simulate_protocol(robot, cfg):
    """A protocol run (:func:`controllers.mpc.protocol.with_protocol`) of ``cfg``."""
    from controllers.experiments.registry import make_controller
    from controllers.mpc.protocol import with_protocol
    from controllers.sim import SimConfig, run

    cfg, duration = with_protocol(cfg)
    return cfg, run(make_controller("mpc", robot, cfg), robot,
                    SimConfig(duration=duration, initial="stand"))


@functools.cache
def _plan_pool():
    """The logged inputs of a default-weight protocol run (the QPs of the plan trials)."""
    from invopt.inverse.mpc_inputs import inputs_from_plans

    robot = _robot()
    _, res = simulate_protocol(robot, _base_config(robot))
    return inputs_from_plans(res.log)


def _records(cls: str, truth: np.ndarray, est: np.ndarray, intervals: dict,
             identified: dict, trial: int) -> list[dict]:
    return [{"class": cls, "trial": trial, "weight": k, "truth": float(truth[j]),
             "estimate": float(est[j]), "low": float(intervals[k][0]),
             "high": float(intervals[k][1]), "identified": bool(identified[k])}
            for j, k in enumerate(TERMS)]


def mpc_plan_trials(n_trials: int, seed: int = 0, solves: int = 150) -> list[dict]:
    """Inverse KKT (then output error) on noisy MPC plans; one record per (trial, weight)."""
    from controllers.mpc.qp import solve_qp
    from invopt.inverse.kkt import InverseKKT
    from invopt.mpc_qp import build_qp

    pool = _plan_pool()
    base = _base_config(_robot())
    rng = np.random.default_rng(seed)
    out: list[dict] = []
    for trial in range(n_trials):
        w, alpha = draw_weights(rng, base)
        start = int(rng.integers(0, len(pool) - solves))
        plans, noisy = [], []
        for i in range(start, start + solves):
            qp = build_qp(pool.x0[i], pool.X_ref[i], pool.contacts[i], pool.mass,
                          pool.inertia_w[i], pool.r[i], float(pool.yaw[i]), pool.dt, w, alpha,
                          pool.mu, pool.f_max)
            if qp.n == 0:
                continue
            u = solve_qp(qp, "daqp", 1e-12).u
            plans.append(qp)
            noisy.append(u * (1.0 + NOISE * rng.standard_normal(u.shape)))
        est = InverseKKT().fit_plans(plans, noisy)
        out += _records("mpc_plans_2pct", _normalised(w, alpha), est.theta_, est.intervals_,
                        est.identified_, trial)
    return out


def mpc_closed_loop_trials(n_trials: int, seed: int = 0, noise_seeds: int = 3
                           ) -> list[dict]:
    """Inverse MPC on noisy closed-loop protocol runs without plans; one record per
    (trial, weight). A draw is simulated once and fitted with ``noise_seeds`` noise
    realisations."""
    from controllers.mpc.replay import StackReplay
    from invopt.inverse.mpc import InverseMPC
    from invopt.log import Log

    robot = _robot()
    base = _base_config(robot)
    rng = np.random.default_rng(seed)
    out: list[dict] = []
    trial = 0
    while trial < n_trials:
        w, alpha = draw_weights(rng, base)
        _, res = simulate_protocol(robot, base.with_mpc(state_weights=tuple(w),
                                                        force_weight=alpha))
        if res.fell:
            continue
        frame = res.log.frame
        frame = frame[[c for c in frame.columns if not c.startswith("ctrl.mpc.")]].copy()
        grf = [c for c in frame.columns if c.startswith("grf.")]
        clean = frame[grf].to_numpy()
        for _ in range(noise_seeds):
            if trial >= n_trials:
                break
            frame[grf] = clean * (1.0 + NOISE * rng.standard_normal(clean.shape))
            est = InverseMPC(replay=lambda log: StackReplay(log, robot)).fit(
                Log(frame.copy(), res.log.meta))
            out += _records("mpc_closed_loop_2pct", _normalised(w, alpha), est.theta_,
                            est.intervals_, est.identified_, trial)
            trial += 1
    return out


def summarise(records: list[dict]) -> dict:
    """Coverage, identified accuracy and confident-wrong share per class."""
    out = {}
    for cls in sorted({r["class"] for r in records}):
        rs = [r for r in records if r["class"] == cls]
        inside = [r["low"] <= r["truth"] <= r["high"] for r in rs]
        ident = [r for r in rs if r["identified"]]
        err = [abs(r["estimate"] - r["truth"]) / r["truth"] for r in ident if r["truth"] > 0]
        wrong = [r for r in ident if not r["low"] <= r["truth"] <= r["high"]
                 and abs(r["estimate"] - r["truth"]) > 0.2 * max(r["truth"], 1e-300)]
        out[cls] = {
            "trials": len({r["trial"] for r in rs}), "records": len(rs),
            "coverage": float(np.mean(inside)), "identified": len(ident),
            "identified_median_error": float(np.median(err)) if err else None,
            "identified_max_error": float(np.max(err)) if err else None,
            "confident_wrong_share": len(wrong) / len(rs),
            "coverage_ok": bool(np.mean(inside) >= 0.90),
            "confident_wrong_ok": bool(len(wrong) / len(rs) <= 0.02),
        }
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plan-trials", type=int, default=40)
    p.add_argument("--closed-loop-trials", type=int, default=12)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    records = mpc_plan_trials(args.plan_trials, args.seed)
    t1 = time.perf_counter()
    records += mpc_closed_loop_trials(args.closed_loop_trials, args.seed)
    t2 = time.perf_counter()
    result = {"level": 0.95, "noise": NOISE, "seed": args.seed, "summary": summarise(records),
              "wall_s": {"mpc_plans_2pct": t1 - t0, "mpc_closed_loop_2pct": t2 - t1},
              "records": records}
    from invopt.io import atomic_write, dumps

    text = dumps(result, indent=1)
    atomic_write(RESULTS, lambda tmp: Path(tmp).write_text(text + "\n"))
    print(json.dumps(result["summary"], indent=1))
    return result


if __name__ == "__main__":
    main()
