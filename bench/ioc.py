"""Ground-truth benchmark of the inverse LQR engine -> bench/results/ioc.json.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/ioc.py [--quick] [--only cli ...]``

Figures (medians; the error is the scale-aligned relative l2 weight error):

* noise-free diagonal recovery for n = 4 ... 48 random mechanical systems;
* 1e4 samples, 20 random systems, force noise 0 / 5 / 20 %: weight and tau error;
* Go2 single rigid body (stance and trot), force noise 0 / 5 / 20 %;
* traps: gain 2 K* (diagonal: not explained; full: explained), full-structure
  family dimension;
* time of the intervals of 24 weights;
* ``invopt fit`` end to end on a 1e6-sample log (wall and CPU time, median of 5)
  against a baseline measured in the same run, interleaved (a process that only
  reads the same Parquet columns), and peak resident memory (VmHWM) on a
  1e7-sample log.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from invopt.inverse import InverseLQR  # noqa: E402
from invopt.io import atomic_write  # noqa: E402
from invopt.models import LinearModel  # noqa: E402
from invopt.stats import AffineStats  # noqa: E402
from invopt.testing.synthetic import closed_loop, go2_srb_log, random_system  # noqa: E402


def aligned_error(w, w_true) -> float:
    w, w_true = np.asarray(w, float), np.asarray(w_true, float)
    c = (w @ w_true) / (w @ w)
    return float(np.linalg.norm(c * w - w_true) / np.linalg.norm(w_true))


def linear(s) -> LinearModel:
    n, m = s.B.shape
    return LinearModel(
        s.A, s.B, np.eye(n), tuple(f"x{i}" for i in range(n)), tuple(f"u{i}" for i in range(m))
    )


def fit_system(s, samples, noise, seed):
    x, F, _ = closed_loop(s, samples, force_noise=noise, seed=seed)
    t = time.perf_counter()
    est = InverseLQR().fit_stats(AffineStats.from_arrays(x, F), linear(s))
    return est, time.perf_counter() - t


def noise_free(sizes) -> dict:
    out = {}
    for n in sizes:
        s = random_system(n, seed=1000 + n)
        est, dt = fit_system(s, 10_000, 0.0, seed=n)
        out[str(n)] = {
            "error": aligned_error(list(est.weights_.values()), s.weights),
            "tau": est.tau_,
            "fit_s": dt,
        }
        print(
            f"noise-free n={n:2d}: error {out[str(n)]['error']:.2e}  tau {est.tau_:.6f}  "
            f"{dt:.2f} s",
            flush=True,
        )
    return out


def noisy(n_systems: int) -> dict:
    rng = np.random.default_rng(0)
    sizes = rng.choice([4, 8, 12, 16, 24], n_systems)
    out = {}
    for noise in (0.0, 0.05, 0.2):
        errs, taus = [], []
        for i, n in enumerate(sizes):
            s = random_system(int(n), seed=i)
            est, _ = fit_system(s, 10_000, noise, seed=100 + i)
            errs.append(aligned_error(list(est.weights_.values()), s.weights))
            taus.append(abs(est.tau_ / s.tau - 1))
        out[f"{noise:.2f}"] = {
            "median_error": float(np.median(errs)),
            "max_error": float(np.max(errs)),
            "median_tau_rel_error": float(np.median(taus)),
            "max_tau_rel_error": float(np.max(taus)),
            "sizes": [int(v) for v in sizes],
        }
        print(
            f"random systems, force noise {noise:.0%}: median error {np.median(errs):.2e} "
            f"(max {np.max(errs):.2e}), median tau error {np.median(taus):.2e}",
            flush=True,
        )
    return out


def srb(seeds: int) -> dict:
    out = {}
    for gait in ("stand", "trot"):
        for noise in (0.0, 0.05, 0.2):
            errs, taus, r2 = [], [], []
            for seed in range(seeds):
                log, truth = go2_srb_log(10_000, gait=gait, force_noise=noise, seed=seed)
                est = InverseLQR().fit(log)
                errs.append(aligned_error(list(est.weights_.values()), truth["weights"]))
                taus.append(abs(est.tau_ / truth["tau"] - 1))
                r2.append(est.r2_)
            key = f"{gait}_{noise:.2f}"
            out[key] = {
                "median_error": float(np.median(errs)),
                "median_tau_rel_error": float(np.median(taus)),
                "median_r2": float(np.median(r2)),
            }
            print(
                f"Go2 SRB {gait}, noise {noise:.0%}: median error {np.median(errs):.2e}, "
                f"tau error {np.median(taus):.2e}, r2 {np.median(r2):.4f}",
                flush=True,
            )
    return out


def traps() -> dict:
    s = random_system(8, seed=3)
    diag = InverseLQR(tau=0.5).fit_gain(2 * s.K, s.A, s.B)
    full = InverseLQR(tau=0.5, structure="full").fit_gain(2 * s.K, s.A, s.B)
    exact = InverseLQR(tau=0.5, structure="full").fit_gain(s.K, s.A, s.B)
    out = {
        "2K_diagonal_explained": diag.explained_,
        "2K_diagonal_residual": diag.residual_,
        "2K_full_explained": full.explained_,
        "2K_full_residual": full.residual_,
        "full_family_dimension": exact.family_dimension_,
        "full_family_dimension_expected": 36 + 10 - 32,
    }
    print(f"traps: {out}", flush=True)
    return out


def intervals_time() -> dict:
    """The estimator's whole fit with its 95 % intervals (profile likelihood over the
    discount's set, :mod:`invopt.inverse.confidence`) on a 16-state log, and the share
    of the intervals holding the truth."""
    from invopt.inverse import InverseLQR

    s = random_system(16, seed=5)
    model = linear(s)
    out = {}
    for noise in (0.0, 0.05):
        x, F, _ = closed_loop(s, 10_000, force_noise=noise, seed=6)
        times, est = [], None
        for _ in range(3):
            t = time.perf_counter()
            est = InverseLQR(structure="diagonal").fit_arrays(x, F, model)
            times.append(time.perf_counter() - t)
        truth = est.structure_.normalise(est.structure_.theta_from(s.H_X, s.H_F))
        iv = np.array(list(est.intervals_.values()))
        w = np.array(list(est.weights_.values()))
        width = float(np.median((iv[:, 1] - iv[:, 0]) / np.maximum(np.abs(w), 1e-12)))
        out[f"{noise:.2f}"] = {
            "n_weights": len(w),
            "median_s": float(np.median(times)),
            "median_relative_width": width,
            "truth_in_interval": float(np.mean((iv[:, 0] <= truth) & (truth <= iv[:, 1]))),
            "identified": int(sum(est.identified_.values())),
        }
        print(f"fit with intervals of {len(w)} weights, noise {noise:.0%}: "
              f"{np.median(times):.2f} s, median relative width {width:.1e}, truth inside "
              f"{out[f'{noise:.2f}']['truth_in_interval']:.2f}", flush=True)
    return out


def _run(cmd: list[str], cpu: list[float] | None = None) -> float:
    """Wall time of ``cmd``; its CPU time (user + system, all threads) is appended to
    ``cpu``: unlike the wall time it does not grow when other jobs share the cores."""
    import resource

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=ROOT)
    dt = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if cpu is not None:
        cpu.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return dt


def _write_repeated(log, path: Path, copies: int, per_group: int = 10) -> None:
    """A log of ``copies`` x len(log) rows (time shifted), in row groups of
    ``per_group`` copies (1e6 rows for a 1e5-row log, as ``Log.write`` would group them)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = log.to_table()
    span = float(log.t[-1] - log.t[0]) + float(log.t[1] - log.t[0])
    t_col = table.schema.get_field_index("t")

    def shifted(k: int):
        return table.set_column(t_col, "t", pa.array(log.t + k * span))

    def write(tmp):
        with pq.ParquetWriter(tmp, table.schema, compression="zstd") as w:
            for g in range(0, copies, per_group):
                group = pa.concat_tables([shifted(k) for k in range(g, min(g + per_group, copies))])
                w.write_table(group, row_group_size=len(group))

    atomic_write(path, write)


def cli_perf(quick: bool) -> dict:
    py = str(ROOT / ".venv/bin/python") if (ROOT / ".venv/bin/python").exists() else sys.executable
    out = {}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        n = 100_000 if quick else 1_000_000
        log, _ = go2_srb_log(100_000, gait="trot", seed=1, force_noise=0.05)
        big = d / "big.parquet"
        _write_repeated(log, big, n // 100_000)
        fit = [
            py,
            "-c",
            "import cli, sys; sys.exit(cli.console())",  # the console script's entry
            "fit",
            str(big),
            "--out",
            str(d / "fit.json"),
        ]
        cols = (
            "import pyarrow.parquet as pq, sys; from invopt.models import SRBModel; "
            "from invopt.log import read_meta; p = sys.argv[1]; "
            "m = SRBModel.from_meta(read_meta(p)); "
            "pq.read_table(p, columns=m.columns(pq.read_schema(p).names))"
        )
        fit_cpu: list[float] = []
        read_cpu: list[float] = []
        fit_t, read_t = [], []
        for _ in range(5):  # interleaved, so both see the same load of the shared machine
            fit_t.append(_run(fit, fit_cpu))
            read_t.append(_run([py, "-c", cols, str(big)], read_cpu))
        out["fit_1e6"] = {
            "samples": n,
            "median_s": float(np.median(fit_t)),
            "min_s": float(np.min(fit_t)),
            "cpu_median_s": float(np.median(fit_cpu)),
            "baseline_read_columns_s": float(np.median(read_t)),
            "baseline_cpu_median_s": float(np.median(read_cpu)),
            "ratio_to_baseline": float(np.median(fit_t) / np.median(read_t)),
            "load_average_1min": os.getloadavg()[0],
        }
        print(
            f"invopt fit, {n} samples: {np.median(fit_t):.2f} s end to end (min "
            f"{np.min(fit_t):.2f}, CPU {np.median(fit_cpu):.2f} s); reading the columns "
            f"alone {np.median(read_t):.2f} s (CPU {np.median(read_cpu):.2f} s); load "
            f"average {os.getloadavg()[0]:.2f}",
            flush=True,
        )
        if not quick:
            huge = d / "huge.parquet"
            _write_repeated(log, huge, 100)
            # VmHWM: peak resident memory of this process image (ru_maxrss would also count
            # the pages of the forking parent, which Linux keeps across exec)
            code = (
                "import sys, cli; rc = cli.main(['fit', sys.argv[1], '--out', sys.argv[2]]); "
                "print([l.split()[1] for l in open('/proc/self/status') "
                "if l.startswith('VmHWM')][0])"
            )
            env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
            t = time.perf_counter()
            res = subprocess.run(
                [py, "-c", code, str(huge), str(d / "fit2.json")],
                check=True,
                capture_output=True,
                text=True,
                env=env,
                cwd=ROOT,
            )
            dt = time.perf_counter() - t
            rss_mb = int(res.stdout.strip().splitlines()[-1]) / 1024
            out["fit_1e7"] = {"samples": 10_000_000, "peak_rss_mb": rss_mb, "wall_s": dt}
            print(f"invopt fit, 1e7 samples: peak RSS {rss_mb:.0f} MB, {dt:.1f} s", flush=True)
    return out


SECTIONS = {
    "noise_free": lambda q: noise_free([4, 8] if q else [4, 8, 12, 16, 24, 32, 48]),
    "random_systems_1e4": lambda q: noisy(3 if q else 20),
    "go2_srb_1e4": lambda q: srb(1 if q else 5),
    "traps": lambda q: traps(),
    "intervals": lambda q: intervals_time(),
    "cli": cli_perf,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke run)")
    ap.add_argument(
        "--only",
        nargs="+",
        choices=sorted(SECTIONS),
        default=sorted(SECTIONS),
        help="run only these sections; the other keys of ioc.json (including "
        "inverse_kkt, written by bench/kkt.py) are kept",
    )
    args = ap.parse_args()
    path = ROOT / "bench" / "results" / "ioc.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    for name in sorted(args.only, key=list(SECTIONS).index):
        results[name] = SECTIONS[name](args.quick)
    results["machine"] = {
        "cpus": os.cpu_count(),
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
    }
    text = json.dumps(results, indent=2, default=float)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text + "\n"))
    print(f"written {path}")


if __name__ == "__main__":
    main()
