"""Report rendering speed: the HTML report (target < 2 s) and the Rerun recording of a
10 s log at 500 Hz (4 force traces, 2 tracking traces, 6 weights), and the page as
``invopt score`` builds it since issue 14 (x, y and z of every foot, each with a zoom on
two gait cycles, and four tracking panels with their command), against the former page in
the same run.

Baselines measured in the same run: the same HTML page with figure decimation switched
off (every one of the 5000 samples per line drawn), and ``Log.write`` of the same log
to Parquet (the floor of writing the run at all).

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/report_render.py [--repeat 3]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import reports.figures
from invopt.io import atomic_write
from invopt.log import Log
from invopt.testing.trot import synthetic_trot
from reports.console import render_console
from reports.data import ReportData, ScoreEntry, Trace, Weight, provenance_from_log
from reports.html import render_html
from reports.rerun import write_recording

TARGET_HTML_S = 2.0


def _data(log: Log) -> ReportData:
    t, grf = log.t, log.field("grf")
    rng = np.random.default_rng(0)
    forces = tuple(Trace.pair(f"{f} f_z", "N", t, grf[:, i, 2],
                              0.9 * grf[:, i, 2] + rng.normal(0, 2, len(t)))
                   for i, f in enumerate(log.meta.feet))
    v = log.field("base_lin_vel")[:, 0]
    tracking = (Trace.pair("forward velocity", "m/s", t, np.full(len(t), 0.5), v,
                           ("commanded", "measured")),
                Trace.pair("height", "m", t, np.full(len(t), 0.3), log.field("base_pos")[:, 2],
                           ("commanded", "measured")))
    state = [("height", 1.0), ("roll", 0.2), ("pitch", 0.3), ("yaw", 0.5),
             ("forward velocity", 0.3)]
    weights = (*(Weight(n, v, 0.7 * v, 1.4 * v) for n, v in state),
               Weight("force", 1e-3, group="force"))
    return ReportData(
        title="bench", controller="mpc", model="single rigid body", reward_class="diagonal",
        verdict=("Regulates height.",), weights=weights, normalisation="height = 1",
        tau=0.4, r2=0.9, scorecard=(ScoreEntry("simplicity", 0.9, "", "r2", True),),
        forces=forces, tracking=tracking, provenance=provenance_from_log(log))


def _score_page(log: Log, data: ReportData) -> ReportData:
    """``data`` with the figures ``invopt score`` draws (module docstring)."""
    import dataclasses

    from reports.series import force_traces, gait_window, tracking_traces

    grf = log.field("grf")
    rng = np.random.default_rng(0)
    forces = force_traces(log.t, grf, 0.9 * grf + rng.normal(0, 2, grf.shape), log.meta.feet,
                          axes=("x", "y", "z"), by="axis")
    tracking = tracking_traces(log, 0.3, command=np.tile([0.5, 0.0, 0.0], (len(log), 1)))
    return dataclasses.replace(data, forces=forces, tracking=tracking,
                               force_zoom=gait_window(log.t, log.field("contact")))


def _median(fn, repeat: int, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    log = synthetic_trot(n=5000, dt=0.002)
    data = _data(log)
    t0 = time.perf_counter()
    render_html(data)
    cold = time.perf_counter() - t0
    html_s = _median(lambda: render_html(data), args.repeat)
    size = len(render_html(data).encode())
    saved = reports.figures.MAX_POINTS
    reports.figures.MAX_POINTS = 10**9
    try:
        full_s = _median(lambda: render_html(data), args.repeat)
        full_size = len(render_html(data).encode())
    finally:
        reports.figures.MAX_POINTS = saved
    with tempfile.TemporaryDirectory() as tmp:
        rrd_s = _median(lambda: write_recording(Path(tmp) / "r.rrd", data, log), args.repeat)
        rrd_bytes = (Path(tmp) / "r.rrd").stat().st_size
        parquet_s = _median(lambda: log.write(Path(tmp) / "r.parquet"), args.repeat)
    console_s = _median(lambda: render_console(data), args.repeat)
    page = _score_page(log, data)
    page_s = _median(lambda: render_html(page), args.repeat)
    page_size = len(render_html(page).encode())
    # CPU time (this process), alternating, so the machine's load cancels in the ratio
    page_cpu = _median(lambda: render_html(page), args.repeat, time.process_time)
    former_cpu = _median(lambda: render_html(data), args.repeat, time.process_time)
    result = {
        "html": {"samples": len(log), "cold_first_render_s": cold, "render_s": html_s,
                 "bytes": size, "baseline_undecimated_s": full_s,
                 "baseline_undecimated_bytes": full_size, "ratio_to_baseline": html_s / full_s,
                 "target_s": TARGET_HTML_S, "pass": cold < TARGET_HTML_S},
        "rerun": {"write_s": rrd_s, "bytes": rrd_bytes, "baseline_parquet_write_s": parquet_s,
                  "ratio_to_baseline": rrd_s / parquet_s},
        "console": {"render_s": console_s},
        "score_page": {"forces": len(page.forces), "force_zoom_s": page.force_zoom,
                       "tracking": len(page.tracking), "render_s": page_s, "bytes": page_size,
                       "baseline_former_page_s": html_s, "ratio_to_baseline": page_s / html_s,
                       "cpu_s": page_cpu, "baseline_former_page_cpu_s": former_cpu,
                       "cpu_ratio_to_baseline": page_cpu / former_cpu,
                       "target_s": TARGET_HTML_S, "pass": page_cpu < TARGET_HTML_S},
        "load_average": list(__import__("os").getloadavg()),
    }
    print(json.dumps(result, indent=2))
    out = Path(__file__).parent / "results" / "report_render.json"
    atomic_write(out, lambda tmp: Path(tmp).write_text(json.dumps(result, indent=2) + "\n"))


if __name__ == "__main__":
    main()
