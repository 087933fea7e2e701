"""The efficiency entry on a quiet and on a loaded machine (issue 14).

The MPC's standard scenario (``invopt score --controller mpc``: 10 s standing trot from
the stand, seed 0) is simulated ``--repeats`` times on the machine as it is ("quiet"),
then as many times again while ``--load`` busy-looping processes compete for the cores
("loaded"). For each run the entry's figure, the 99th percentile of the controller's
thread CPU time per tick (Numba compilation excluded) over the 2 ms period, is recorded
beside the baseline measured in the same runs: the same percentile of the wall time per
tick (what the entry used before). Prints the medians and the loaded / quiet ratios
(acceptance: the entry within 2x) and writes ``bench/results/efficiency.json``.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/efficiency.py [--repeats 3] [--load N]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from controllers.experiments.scoring_report import write_json

RESULT = Path(__file__).parent / "results" / "efficiency.json"


def _run() -> dict:
    from controllers.experiments.scenario import simulate_command
    from controllers.experiments.scoring_report import _efficiency
    from controllers.sim.timing import machine

    before = machine()["load_average"]
    start = time.perf_counter()
    log = simulate_command("mpc").log
    wall_s = time.perf_counter() - start
    entry = _efficiency(log)
    wall = log.frame["sim.compute_time"].to_numpy()
    period = 1.0 / log.meta.control_hz
    return {"entry_p99_over_period": entry.value, "entry_passed": entry.passed,
            "wall_p99_over_period": float(statistics.quantiles(wall, n=100)[98] / period),
            "load_average_before": before, "run_wall_s": wall_s, "method": entry.method}


def _series(label: str, repeats: int) -> dict:
    runs = [_run() for _ in range(repeats)]
    out = {"runs": runs}
    for key in ("entry_p99_over_period", "wall_p99_over_period"):
        out[key + "_median"] = statistics.median(r[key] for r in runs)
    print(f"{label:7s} entry (thread CPU p99) {out['entry_p99_over_period_median']:.3f} x period"
          f"   baseline (wall p99) {out['wall_p99_over_period_median']:.3f} x period   "
          f"load {runs[-1]['load_average_before']}")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--load", type=int, default=2 * (os.cpu_count() or 1),
                        help="busy processes of the loaded series (default 2 per CPU)")
    args = parser.parse_args()
    from controllers.sim.timing import machine

    _run()  # kernels loaded, caches warm: both series measure the same thing
    quiet = _series("quiet", args.repeats)
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(args.load)]
    try:
        time.sleep(2.0)
        loaded = _series("loaded", args.repeats)
    finally:
        for p in hogs:
            p.kill()
            p.wait()
    ratios = {k: loaded[k + "_median"] / quiet[k + "_median"]
              for k in ("entry_p99_over_period", "wall_p99_over_period")}
    print(f"loaded / quiet: entry x{ratios['entry_p99_over_period']:.2f} (target <= 2), "
          f"baseline wall time x{ratios['wall_p99_over_period']:.2f}")
    write_json(RESULT, {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/efficiency.py",
        "scenario": "invopt score --controller mpc standard scenario: 10 s from the stand, "
                    "seed 0, vx 0",
        "machine": machine(), "repeats": args.repeats, "busy_processes": args.load,
        "quiet": quiet, "loaded": loaded, "ratio_loaded_to_quiet": ratios,
        "within_2x": bool(max(ratios["entry_p99_over_period"],
                              1 / ratios["entry_p99_over_period"]) <= 2.0),
    })
    print(f"written {RESULT}")


if __name__ == "__main__":
    main()
