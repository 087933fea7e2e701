"""The standard closed-loop evaluation of every registered controller (stability, terrains).

For each controller (default: all of :data:`controllers.experiments.registry.CONTROLLERS`), on
the Go2: :func:`controllers.experiments.evaluation.evaluate_stability` (8 seeded pushes of
30-80 N for 0.1-0.2 s, sensor noise x1 and x3) and
:func:`controllers.experiments.evaluation.evaluate_adaptability` (flat, 10 degree slope, three
0.08 x 0.30 m steps, 2.5 cm rough height field), 4 s trials, run sequentially;
locomotion controllers trot at 0.5 m/s
(:data:`controllers.experiments.evaluation.STANDARD_COMMAND`).
Then, as the baseline of the executor, the stability set of one controller
(``--pool-controller``) sequentially and through a 2-process pool, alternated
``--pool-repeats`` times: median wall times, their ratio pool / sequential and
whether the records are identical. (The per-controller wall times are single runs;
the survival and error figures are deterministic.)

Prints and writes ``bench/results/evaluation.json``: per controller the survival
rates, tracking errors (mean of trial means, max of trial maxima), per-terrain
records with ratios and excesses over flat, the ``how`` texts and wall times.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/evaluation.py [--controllers mpc,position]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from controllers.experiments.evaluation import (
    EvaluationConfig,
    ProcessExecutor,
    SequentialExecutor,
    evaluate_adaptability,
    evaluate_stability,
)
from controllers.experiments.registry import CONTROLLERS
from invopt.io import atomic_write

RESULT = Path(__file__).parent / "results" / "evaluation.json"


def _record(r) -> dict:
    return dataclasses.asdict(r)


def _controller(name: str, robot: str, ev: EvaluationConfig) -> dict:
    start = time.perf_counter()
    stab = evaluate_stability(name, robot, evaluation=ev)
    adapt = evaluate_adaptability(name, robot, evaluation=ev)
    return {
        "tracking": stab.tracking,
        "wall_time_s": time.perf_counter() - start,
        "stability": {"push": dataclasses.asdict(stab.push),
                      "noise": dataclasses.asdict(stab.noise),
                      "overall": dataclasses.asdict(stab.overall), "how": stab.how,
                      "wall_time_s": stab.wall_time,
                      "trials": [_record(r) for r in stab.trials]},
        "adaptability": {"by_terrain": {k: _record(r) for k, r in adapt.by_terrain.items()},
                         "relative_to_flat": adapt.relative, "excess_over_flat": adapt.excess,
                         "overall": dataclasses.asdict(adapt.overall), "how": adapt.how,
                         "wall_time_s": adapt.wall_time},
    }


def _pool_baseline(name: str, robot: str, ev: EvaluationConfig, repeats: int) -> dict:
    def strip(rs):
        return [dataclasses.replace(r, wall_time=0.0) for r in rs]

    seq_s, pool_s, identical = [], [], True
    for _ in range(repeats):  # alternate, so that load changes hit both alike
        seq = evaluate_stability(name, robot, evaluation=ev, executor=SequentialExecutor())
        pool = evaluate_stability(name, robot, evaluation=ev, executor=ProcessExecutor(2))
        seq_s.append(seq.wall_time)
        pool_s.append(pool.wall_time)
        identical &= strip(seq.trials) == strip(pool.trials)
    seq_med, pool_med = statistics.median(seq_s), statistics.median(pool_s)
    return {"controller": name, "trials": len(seq.trials), "repeats": repeats,
            "sequential_median_s": seq_med, "pool2_median_s": pool_med,
            "sequential_samples_s": seq_s, "pool2_samples_s": pool_s,
            "ratio_pool_to_sequential": pool_med / seq_med, "records_identical": identical,
            "load_average_1min": os.getloadavg()[0]}


def _print(name: str, out: dict) -> None:
    s, a = out["stability"], out["adaptability"]
    key = "vel_err" if out["tracking"] == "velocity" else "height_err"
    unit = "m/s" if key == "vel_err" else "m"
    print(f"{name} ({out['tracking']} tracking, {out['wall_time_s']:.1f} s wall)")
    for part in ("push", "noise"):
        g = s[part]
        print(f"  {part:6s} survival {g['survival_rate']:.2f} of {g['n']}, {key} mean "
              f"{g[key + '_mean']:.4f} max {g[key + '_max']:.4f} {unit}, tilt max "
              f"{g['tilt_max']:.3f} rad")
    for terrain, r in a["by_terrain"].items():
        fell = "survived" if r["survived"] else f"FELL at {r['fall_time']:.2f} s"
        ratio = a["relative_to_flat"][terrain][key + "_mean"]
        print(f"  {terrain:7s} {fell:18s} {key} mean {r[key + '_mean']:.4f} {unit}, tilt mean "
              f"{r['tilt_mean']:.3f} rad, distance {r['distance']:.2f} m, x{ratio:.2f} of flat")


def main(argv: list[str] | None = None) -> dict:
    """Run the evaluation of each controller; return (and write) the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--robot", default="go2")
    parser.add_argument("--pool-controller", default="impedance")
    parser.add_argument("--pool-repeats", type=int, default=3)
    args = parser.parse_args(argv)
    import mujoco

    ev = EvaluationConfig()
    out: dict = {"robot": args.robot, "evaluation": dataclasses.asdict(ev),
                 "machine": {"python": platform.python_version(), "mujoco": mujoco.__version__,
                             "cpus": os.cpu_count()}, "controllers": {}}
    for name in args.controllers.split(","):
        out["controllers"][name] = _controller(name, args.robot, ev)
        _print(name, out["controllers"][name])
    if args.pool_controller:
        base = out["executor_baseline"] = _pool_baseline(args.pool_controller, args.robot, ev,
                                                         args.pool_repeats)
        print(f"executor: {base['trials']} {base['controller']} trials, medians of "
              f"{base['repeats']}: sequential {base['sequential_median_s']:.1f} s, 2-process "
              f"pool {base['pool2_median_s']:.1f} s (ratio {base['ratio_pool_to_sequential']:.2f}"
              f"), identical records: {base['records_identical']}")
    text = json.dumps(out, indent=2, default=float)
    atomic_write(RESULT, lambda tmp: Path(tmp).write_text(text + "\n"))
    print(f"written to {RESULT}")
    return out


if __name__ == "__main__":
    main()
