"""How the inverse LQR scales -> bench/results/ioc_scale.json.

Run ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/ioc_scale.py [--big]``. Each case is
a fresh process (its peak resident memory is its own), with the same-run baseline of a
process that only builds the system and its CARE gain:

* the full structure from an exact gain, n = 24 states and m = 8 inputs (target 60 s);
* ``--big``: the full structure, n = 48, m = 16 (targets 10 min, 4 GB); a known gain in a
  block or full class takes :mod:`invopt.inverse.exact_set`'s margin SDPs;
* the diagonal structure from a 1e4-sample log, n = 48 (target 5 s; the fit is timed,
  the simulation of its log is recorded apart as ``log_generation_s``).

The end-to-end ``invopt fit`` of a 1e6-sample log is ``bench/ioc.py --only cli``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "ioc_scale.json"

CASE = r"""
import json, resource, sys, time
import numpy as np
from invopt.testing.synthetic import closed_loop, random_system
from invopt.models import LinearModel
n, m, kind, source, work = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
s = random_system(n, m, tau=0.5, seed=1)
out = {}
if work == "fit" and source == "log":  # the log is the input: its simulation is not timed
    t0 = time.perf_counter()
    x, F, _ = closed_loop(s, 10_000, force_noise=0.05, seed=1)
    model = LinearModel(s.A, s.B, np.eye(n), tuple(f"x{i}" for i in range(n)),
                        tuple(f"u{i}" for i in range(m)))
    out["log_generation_s"] = time.perf_counter() - t0
start, cpu = time.perf_counter(), time.process_time()
if work == "fit":
    from invopt.inverse import InverseLQR
    if source == "gain":
        est = InverseLQR(structure=kind).fit_gain(s.K, s.A, s.B)
    else:
        est = InverseLQR(structure=kind).fit_arrays(x, F, model)
    truth = est.structure_.normalise(est.structure_.theta_from(s.H_X, s.H_F))
    w = np.array(list(est.weights_.values()))
    iv = np.array(list(est.intervals_.values()))
    out |= {"explained": bool(est.explained_), "residual": float(est.residual_),
           "family_dimension": int(est.family_dimension_),
           "identified": int(sum(est.identified_.values())), "weights": len(w),
           "truth_in_interval": float(np.mean((iv[:, 0] <= truth) & (truth <= iv[:, 1]))),
           "tau": est.tau_, "tau_interval": list(est.tau_interval_)}
out["wall_s"] = time.perf_counter() - start
out["cpu_s"] = time.process_time() - cpu
out["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
print(json.dumps(out))
"""


def run(n: int, m: int, kind: str, source: str, work: str = "fit") -> dict:
    py = str(ROOT / ".venv/bin/python") if (ROOT / ".venv/bin/python").exists() else sys.executable
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    t = time.perf_counter()
    res = subprocess.run([py, "-c", CASE, str(n), str(m), kind, source, work], env=env,
                         capture_output=True, text=True, cwd=ROOT, check=True)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out["process_s"] = time.perf_counter() - t
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--big", action="store_true", help="also n = 48, m = 16, full structure")
    args = ap.parse_args(argv)
    cases = [("full_exact_gain_n24_m8", 24, 8, "full", "gain", 60.0),
             ("diagonal_log_1e4_n48_m16", 48, 16, "diagonal", "log", 5.0)]
    if args.big:
        cases.append(("full_exact_gain_n48_m16", 48, 16, "full", "gain", 600.0))
    results = {"load_average": os.getloadavg()[0], "cases": {}}
    for name, n, m, kind, source, target in cases:
        base = run(n, m, kind, source, "baseline")
        out = run(n, m, kind, source)
        out.update(target_s=target, baseline_wall_s=base["wall_s"],
                   baseline_peak_rss_gb=base["peak_rss_gb"])
        results["cases"][name] = out
        print(f"{name}: {out['wall_s']:.1f} s (CPU {out['cpu_s']:.1f} s; target {target:g} s), "
              f"peak {out['peak_rss_gb']:.2f} GB, explained {out['explained']}, truth in interval "
              f"{out['truth_in_interval']:.2f}, identified {out['identified']}/{out['weights']}",
              flush=True)
    from invopt.io import atomic_write, dumps

    results["load_average_end"] = os.getloadavg()[0]
    atomic_write(RESULT, lambda tmp: Path(tmp).write_text(dumps(results, indent=2) + "\n"))
    print(f"written {RESULT.relative_to(ROOT)}")
    return results


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
