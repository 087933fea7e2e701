"""Import throughput: a 1e6-sample Parquet log (target <= 3 s) and a 100 MB ROS 2 MCAP bag
(target <= 30 s). Prints the figures and writes ``bench/results/import.json``.

Baselines measured in the same run: ``pyarrow.parquet.read_table`` of the same Parquet
file (the floor for any Parquet import) and ``rosbags``' raw message iteration of the
same bag without deserialisation (the floor for any bag import).

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/import.py [--repeat 3]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from invopt.importers import export_log, import_log
from invopt.io import atomic_write
from invopt.log import Log
from invopt.testing.trot import synthetic_trot

TARGET_PARQUET_S = 3.0
TARGET_MCAP_S = 30.0


def _tile(log: Log, n: int) -> Log:
    """``log`` repeated to ``n`` rows, time continued (a long log without long FK)."""
    reps = -(-n // len(log))
    frame = log.frame.loc[np.tile(np.arange(len(log)), reps)[:n]].reset_index(drop=True)
    dt = float(log.t[1] - log.t[0])
    frame["t"] = np.arange(n) * dt
    return Log(frame, log.meta)


def _median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_parquet(tmp: Path, repeat: int) -> dict:
    import pyarrow.parquet as pq

    log = _tile(synthetic_trot(n=2000), 1_000_000)
    path = export_log(log, tmp / "big.parquet", "parquet")
    t_import = _median_time(lambda: import_log(path, robot="go2"), repeat)
    t_base = _median_time(lambda: pq.read_table(path).to_pandas(), repeat)
    return {"samples": len(log), "bytes": path.stat().st_size, "import_s": t_import,
            "baseline_read_table_s": t_base, "ratio_to_baseline": t_import / t_base,
            "target_s": TARGET_PARQUET_S, "pass": t_import <= TARGET_PARQUET_S}  # fmt: skip


def bench_mcap(tmp: Path, repeat: int, megabytes: float) -> dict:
    from rosbags.highlevel import AnyReader

    probe = export_log(synthetic_trot(n=200), tmp / "probe", "rosbag", storage="mcap")
    per_tick = sum(f.stat().st_size for f in probe.glob("*.mcap")) / 200
    n = int(1.04 * megabytes * 1e6 / per_tick)  # the probe underestimates per-tick size
    log = _tile(synthetic_trot(n=2000), n)
    mapping = tmp / "ros.toml"
    feet = ", ".join(f'"/{leg}_foot/wrench"' for leg in ("FR", "FL", "RR", "RL"))
    mapping.write_text(f"[ros]\nwrench = [{feet}]\ngrf_is_command = true\n")
    t0 = time.perf_counter()
    path = export_log(log, tmp / "big_mcap", "rosbag", storage="mcap")
    t_write = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in path.glob("*.mcap"))

    counted = []

    def raw_iter() -> None:
        with AnyReader([path]) as reader:
            counted.append(sum(1 for _ in reader.messages()))

    t_import = _median_time(lambda: import_log(path, mapping=mapping, robot="go2"), repeat)
    t_base = _median_time(raw_iter, repeat)
    return {"ticks": n, "messages": counted[0], "bytes": size, "write_s": t_write,
            "import_s": t_import, "baseline_raw_iteration_s": t_base,
            "ratio_to_baseline": t_import / t_base, "target_s": TARGET_MCAP_S,
            "pass": t_import <= TARGET_MCAP_S}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed repetitions (median)")
    parser.add_argument("--megabytes", type=float, default=100.0, help="MCAP bag size")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="invopt-bench-") as tmp:
        results = {"parquet_1e6": bench_parquet(Path(tmp), args.repeat)}
        print("parquet", json.dumps(results["parquet_1e6"], indent=1))
        results["mcap_100MB"] = bench_mcap(Path(tmp), args.repeat, args.megabytes)
        print("mcap", json.dumps(results["mcap_100MB"], indent=1))
    out = Path(__file__).parent / "results" / "import.json"
    atomic_write(out, lambda p: Path(p).write_text(json.dumps(results, indent=2) + "\n"))
    print(f"written {out}")


if __name__ == "__main__":
    main()
