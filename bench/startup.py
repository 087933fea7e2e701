"""Start-up time of the command line: ``invopt --help`` (target < 1 s), which imports no
heavy module (cvxpy, MuJoCo, Pinocchio, pandas, scipy, Numba: tests/test_cli.py checks that).

Each repeat starts a fresh interpreter:

* ``floor``: ``python -c pass`` (the interpreter's own start-up, the same-run baseline);
* ``help_in_process``: the time from before ``import cli`` to after ``cli.main(["--help"])``,
  measured inside the child (what the program adds to the interpreter);
* ``console_script``: the wall time of the installed ``invopt --help`` (what a user waits).

Prints and writes ``bench/results/startup.json``: medians, the ratio of the console
script to the floor, the load average, and whether each target is met.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/startup.py [--repeats 7]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from invopt.io import atomic_write

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 1.0
HELP = (
    "import sys, time; t = time.perf_counter(); import cli; import contextlib, io\n"
    "with contextlib.redirect_stdout(io.StringIO()):\n"
    "    try: cli.main(['--help'])\n"
    "    except SystemExit: pass\n"
    "print(time.perf_counter() - t)"
)


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    exe = Path(sys.executable).with_name("invopt")
    if not exe.exists():
        sys.exit("the console command `invopt` is not installed: run `pip install -e .`")
    floor, inproc, console = [], [], []
    for _ in range(args.repeats):
        floor.append(_wall([sys.executable, "-c", "pass"]))
        out = subprocess.run([sys.executable, "-c", HELP], capture_output=True, text=True,
                             check=True, cwd=ROOT).stdout  # fmt: skip
        inproc.append(float(out.split()[-1]))
        console.append(_wall([str(exe), "--help"]))
    med = {k: statistics.median(v) for k, v in
           (("floor", floor), ("help_in_process", inproc), ("console_script", console))}
    result = {
        "command": "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/startup.py",
        "repeats": args.repeats,
        "floor_python_c_pass_s": med["floor"],
        "help_in_process_s": med["help_in_process"],
        "console_script_help_s": med["console_script"],
        "ratio_console_to_floor": med["console_script"] / med["floor"],
        "target_s": TARGET_S,
        "pass": bool(med["help_in_process"] < TARGET_S and med["console_script"] < TARGET_S),
        "samples": {"floor": floor, "help_in_process": inproc, "console_script": console},
        "load_average": os.getloadavg()[0],
    }
    print(json.dumps(result, indent=2))
    out = Path(__file__).parent / "results" / "startup.json"
    atomic_write(out, lambda tmp: Path(tmp).write_text(json.dumps(result, indent=2) + "\n"))


if __name__ == "__main__":
    main()
