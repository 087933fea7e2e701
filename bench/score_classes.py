"""Class selection in ``invopt score``: wall and CPU time, and the headline's acceptance.

In one run, ``invopt score --controller mpc --out TMP`` (standard evaluation) as
subprocesses, alternating:

* ``baseline``: the same command on another source tree (``--baseline-src DIR``, e.g. an
  export of the main branch before class selection), when given;
* ``classes``: this tree (identification protocol, pooled fits, classes ranked);
* ``no-protocol``: this tree with ``--no-protocol``;
* ``no-plans``: this tree with ``--no-plans`` (the closed-loop inverse MPC leads).

Each: wall time, CPU time of the process tree (user + system: what a loaded shared
machine does not inflate), the per-step timings of ``scorecard.json``, the first verdict
sentence and the acceptance check of issue 13 (top weights z and yaw, their ratio within
2 % of the config's). Medians over ``--repeat`` rounds; ratios to the baseline (or to
``no-protocol``) of the same run. Writes ``bench/results/score_classes.json``.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/score_classes.py [--baseline-src DIR]
[--repeat 1] [--trials standard]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNNER = "import sys; from cli import main; sys.exit(main(sys.argv[1:]))"


def _run(src: Path, args: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), OPENBLAS_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "score"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", RUNNER, "score", "--controller", "mpc",
                               *args, "--out", str(out)], cwd=src, env=env,
                              capture_output=True, text=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise SystemExit(f"score failed ({args}): {proc.stderr[-2000:]}")
        card = json.loads((out / "scorecard.json").read_text())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "timings_s": card.get("timings_s"),
            "first": card["verdict"][0], "acceptance": _acceptance(card)}


def _acceptance(card: dict) -> dict | None:
    rows = {r["term"]: r for r in card.get("configured") or ()}
    if not rows:
        return None
    top = sorted((k for k in rows if k != "force"), key=lambda k: -rows[k]["recovered"])[:2]
    got = rows["z"]["recovered"] / rows["yaw"]["recovered"]
    want = rows["z"]["configured"] / rows["yaw"]["configured"]
    named = "weights z and yaw most" in card["verdict"][0]
    return {"top": top, "ratio_z_yaw": got, "config_ratio": want,
            "ratio_error": got / want - 1.0, "named_first": named,
            "pass": bool(top == ["z", "yaw"] and abs(got / want - 1) <= 0.02 and named)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-src", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--trials", default="standard")
    a = ap.parse_args()
    cases = {"classes": (ROOT, []), "no-protocol": (ROOT, ["--no-protocol"]),
             "no-plans": (ROOT, ["--no-plans"])}
    if a.baseline_src is not None:
        cases = {"baseline": (a.baseline_src.resolve(), []), **cases}
    runs: dict[str, list] = {k: [] for k in cases}
    for _ in range(a.repeat):
        for name, (src, extra) in cases.items():
            r = _run(src, ["--trials", a.trials, *extra])
            runs[name].append(r)
            print(f"{name:12s} wall {r['wall_s']:6.1f} s  cpu {r['cpu_s']:6.1f} s  "
                  f"acceptance {r['acceptance'] and r['acceptance']['pass']}", flush=True)
    ref = "baseline" if "baseline" in runs else "no-protocol"
    out = {"machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0],
                       "python": platform.python_version()},
           "trials": a.trials, "repeat": a.repeat, "reference": ref, "cases": {}}
    for name, rs in runs.items():
        wall = statistics.median(r["wall_s"] for r in rs)
        cpu = statistics.median(r["cpu_s"] for r in rs)
        ref_wall = statistics.median(r["wall_s"] for r in runs[ref])
        ref_cpu = statistics.median(r["cpu_s"] for r in runs[ref])
        out["cases"][name] = {"wall_s": wall, "cpu_s": cpu, "wall_ratio": wall / ref_wall,
                              "cpu_ratio": cpu / ref_cpu, "runs": rs}
        print(f"{name:12s} median wall {wall:6.1f} s (x{wall / ref_wall:.2f} {ref}), cpu "
              f"{cpu:6.1f} s (x{cpu / ref_cpu:.2f})")
    path = ROOT / "bench" / "results" / "score_classes.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"written {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
