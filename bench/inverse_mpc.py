"""Inverse MPC benchmark: closed-loop logs without plans, random weights, noise, time.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/inverse_mpc.py [--draws 5]``

* **Accuracy** over ``--draws`` stable random MPCs (state weights x10 log-uniform about
  MIT's, two of roll, pitch, x, y, vx, vy zero, the force weight x3 either way; unstable
  draws redrawn), each a 10 s trot at 1 m/s plus the identification protocol
  (:mod:`controllers.mpc.protocol`) with every ``ctrl.mpc`` column dropped, fitted by
  :class:`invopt.inverse.mpc.InverseMPC`: horizon and step found, the largest error of an
  identified weight (scale-aligned: state weights sum to one), the share of 95 %
  intervals holding the truth; the same with 2 % multiplicative noise on the applied
  forces; the first draw also exported as a ROS 2 MCAP bag, imported back and refitted
  (largest relative weight change).
* **Time** end to end (replay of the stack, solve-period detection, start points,
  structure search, final fit, intervals) on a 400-solve log (a 10.4 s protocol run:
  5.15 s steady), wall and CPU, with the baseline of the same run: the forward DAQP
  solves of the same 400 QPs at the true weights (the controller's own build and solve).

Written to ``bench/results/inverse_mpc.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np

# ``python bench/X.py`` puts this folder first on sys.path, where a script named like an
# installed package (e.g. ``coverage``, which Numba probes at import) would shadow it.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]


def _sibling(name: str):
    """A module of this folder by path (the folder is not a package, and putting it on
    sys.path would shadow installed packages, e.g. ``coverage``)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_cov = _sibling("coverage_mpc")
NOISE, _base_config, _normalised, _robot, draw_weights = (
    _cov.NOISE, _cov._base_config, _cov._normalised, _cov._robot, _cov.draw_weights)
RESULTS = Path(__file__).with_name("results") / "inverse_mpc.json"
ROS_MAPPING = (
    '[ros]\nwrench = ["/FR_foot/wrench", "/FL_foot/wrench", "/RR_foot/wrench", '
    '"/RL_foot/wrench"]\ngrf_is_command = true\n'
    'contact = ["/FR_foot/contact", "/FL_foot/contact", "/RR_foot/contact", '
    '"/RL_foot/contact"]\n')


def protocol_run(robot, rng, steady: float = 10.0):
    from controllers.experiments.registry import make_controller
    from controllers.mpc.protocol import with_protocol
    from controllers.sim import SimConfig, run

    base = _base_config(robot)
    while True:
        w, alpha = draw_weights(rng, base)
        cfg, duration = with_protocol(base.with_mpc(
            state_weights=tuple(w), force_weight=alpha), steady=steady)
        res = run(make_controller("mpc", robot, cfg), robot,
                  SimConfig(duration=duration, initial="stand"))
        if not res.fell:
            return cfg, res.log


def without_plans(log, noise: float = 0.0, rng=None):
    from invopt.log import Log

    frame = log.frame[[c for c in log.frame.columns if not c.startswith("ctrl.mpc.")]].copy()
    if noise:
        grf = [c for c in frame.columns if c.startswith("grf.")]
        frame[grf] = frame[grf].to_numpy() * (1.0 + noise * rng.standard_normal(
            (len(frame), len(grf))))
    return Log(frame, log.meta)


def fit(robot, log):
    from controllers.mpc.replay import StackReplay
    from invopt.inverse.mpc import InverseMPC

    return InverseMPC(replay=lambda lg: StackReplay(lg, robot)).fit(log)


def figures(est, cfg) -> dict:
    true = _normalised(np.asarray(cfg.mpc.state_weights, float), cfg.mpc.force_weight)
    ident = [k for k in est.weights_ if est.identified_[k]]
    idx = {k: j for j, k in enumerate(est.weights_)}
    err = [abs(est.theta_[idx[k]] - true[idx[k]]) / true[idx[k]] for k in ident
           if true[idx[k]] > 0]
    inside = [est.intervals_[k][0] <= true[idx[k]] <= est.intervals_[k][1]
              for k in est.weights_]
    return {"structure_found": [est.horizon_, est.dt_ticks_],
            "structure_true": [cfg.mpc.horizon, cfg.mpc.iterations_between_mpc],
            "identified": len(ident), "identified_max_error": max(err) if err else None,
            "coverage": float(np.mean(inside)), "explained": est.explained_,
            "r2": est.r2_, "rms_N": est.rms_, "fit_wall_s": sum(est.timings_.values())}


def ros_round_trip(robot, log, est) -> float:
    from invopt.importers import import_log
    from invopt.importers.rosbag_writer import write_rosbag

    with tempfile.TemporaryDirectory() as tmp:
        mapping = Path(tmp) / "ros.toml"
        mapping.write_text(ROS_MAPPING)
        bag = write_rosbag(without_plans(log), Path(tmp) / "bag", storage="mcap")
        back = fit(robot, import_log(bag, mapping=mapping, robot="go2"))
    keep = est.theta_ > 1e-6 * est.theta_.max()
    return float(np.max(np.abs(back.theta_[keep] / est.theta_[keep] - 1.0)))


def forward_baseline(robot, cfg, est) -> float:
    """Wall time of the controller's build and DAQP solve of the fitted log's QPs at the
    true weights."""
    from controllers.mpc.qp import solve_qp
    from invopt.mpc_qp import build_qp

    inp = est.inputs_
    w = np.asarray(cfg.mpc.state_weights, float)
    t0 = time.perf_counter()
    for i in range(len(inp)):
        qp = build_qp(inp.x0[i], inp.X_ref[i], inp.contacts[i], inp.mass, inp.inertia_w[i],
                      inp.r[i], float(inp.yaw[i]), inp.dt, w, cfg.mpc.force_weight,
                      cfg.mpc.mu, cfg.mpc.f_max, full=False)
        solve_qp(qp, "daqp", cfg.mpc.tol)
    return time.perf_counter() - t0


def timing(robot, rng) -> dict:
    cfg, log = protocol_run(robot, rng, steady=5.15)
    bare = without_plans(log)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    est = fit(robot, bare)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    forward = min(forward_baseline(robot, cfg, est) for _ in range(3))
    return {"solves": est.n_solves_, "ticks": len(log), "wall_s": wall, "cpu_s": cpu,
            "stages_wall_s": est.timings_, "forward_daqp_wall_s": forward,
            "ratio_to_forward": wall / forward, "target_wall_s": 20.0,
            "structure_found": [est.horizon_, est.dt_ticks_], "load_avg": os.getloadavg()[0]}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--draws", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    robot = _robot()
    rng = np.random.default_rng(args.seed)
    fit(robot, without_plans(protocol_run(robot, rng, steady=2.0)[1]))  # warm: compile, load
    result: dict = {"draws": [], "noise": NOISE}
    result["time_400_solves"] = timing(robot, rng)
    for d in range(args.draws):
        cfg, log = protocol_run(robot, rng)
        est = fit(robot, without_plans(log))
        row = {"draw": d, "exact": figures(est, cfg),
               "noisy": figures(fit(robot, without_plans(log, NOISE, rng)), cfg)}
        if d == 0:
            row["ros2_mcap_max_relative_change"] = ros_round_trip(robot, log, est)
        result["draws"].append(row)
        print(json.dumps(row), flush=True)
    ex = [r["exact"] for r in result["draws"]]
    nz = [r["noisy"] for r in result["draws"]]
    result["summary"] = {
        "structures_exact": sum(r["structure_found"] == r["structure_true"] for r in ex),
        "exact_identified_max_error": max(r["identified_max_error"] or 0 for r in ex),
        "exact_coverage_min": min(r["coverage"] for r in ex),
        "noisy_identified_max_error": max(r["identified_max_error"] or 0 for r in nz),
        "noisy_coverage_mean": float(np.mean([r["coverage"] for r in nz])),
        "structures_noisy": sum(r["structure_found"] == r["structure_true"] for r in nz),
        "ros2_mcap_max_relative_change": result["draws"][0].get(
            "ros2_mcap_max_relative_change"),
    }
    from invopt.io import atomic_write, dumps

    text = dumps(result, indent=1)
    atomic_write(RESULTS, lambda tmp: Path(tmp).write_text(text + "\n"))
    print(json.dumps(result["summary"], indent=1))
    print(json.dumps(result["time_400_solves"], indent=1))
    return result


if __name__ == "__main__":
    main()
