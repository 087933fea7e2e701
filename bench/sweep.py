"""``invopt sweep``'s executors: one grid run sequentially, on a local process pool and on
a Dask cluster (all on this machine), in the same run.

The grid: the MPC trot at 4 speeds x 2 seeds (8 points of 10 s each). For each executor the
wall time of :func:`controllers.experiments.sweep.run_sweep` (median of ``--repeats``), its
ratio to the
sequential run, and whether the tables agree (every column but the timing ones). The pool
and the cluster have 2 workers (this machine has 2 cores); the Dask cluster is a
``distributed.LocalCluster`` of 2 worker processes on 127.0.0.1, started before the timing.

The local pool spawns its workers for each sweep (about 1 s here: interpreter, imports,
robot models, kernel cache), so it pays off for long sweeps; the cluster's workers
persist between sweeps (the first repeat warms them).

Prints and writes ``bench/results/sweep.json``.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/sweep.py [--repeats 3]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

RESULT = Path(__file__).parent / "results" / "sweep.json"
TIMING = ("real_time_factor", "wall_time", "compute_time_mean")


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark; return (and write) the figures."""
    import distributed

    from controllers.experiments.sweep import run_sweep, sweep_points
    from invopt.io import atomic_write
    from invopt.parallel import DaskExecutor, ProcessExecutor, SequentialExecutor

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    points = sweep_points("mpc", gaits=["trot"], vx=[0.25, 0.5, 0.75, 1.0], seeds=[0, 1],
                          duration=10.0)
    times: dict[str, list[float]] = {"sequential": [], "process_pool_2": [], "dask_2": []}
    tables: dict[str, list] = {}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        executors = {"sequential": SequentialExecutor(), "process_pool_2": ProcessExecutor(2),
                     "dask_2": DaskExecutor(cluster.scheduler_address)}
        for _ in range(args.repeats):
            for name, executor in executors.items():
                start = time.perf_counter()
                rows = run_sweep(points, executor)
                times[name].append(time.perf_counter() - start)
                tables[name] = [{k: v for k, v in r.items() if k not in TIMING} for r in rows]
    med = {k: statistics.median(v) for k, v in times.items()}
    out = {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/sweep.py",
        "grid": f"mpc trot, vx 0.25/0.5/0.75/1.0 x seeds 0/1, {len(points)} points of 10 s",
        "repeats": args.repeats,
        "wall_s_median": med,
        "wall_s_samples": times,
        "ratio_to_sequential": {k: v / med["sequential"] for k, v in med.items()},
        "tables_agree": all(t == tables["sequential"] for t in tables.values()),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg()[0],
    }
    text = json.dumps(out, indent=2)
    atomic_write(RESULT, lambda tmp: Path(tmp).write_text(text + "\n"))
    print(f"{len(points)} points: " + ", ".join(
        f"{k} {v:.2f} s (x{out['ratio_to_sequential'][k]:.2f})" for k, v in med.items())
        + f"; tables agree: {out['tables_agree']}; load {out['load_average']:.1f}")
    return out


if __name__ == "__main__":
    main()
