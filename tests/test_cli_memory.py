"""Memory does not grow with the log: ``invopt import`` (CSV, Parquet) and ``invopt score
--log`` read in batches, as ``invopt fit`` does; the recording of a long log is decimated.

Each command runs in a subprocess that reports its peak resident memory; the growth from
a short to a long log is what must stay small (holding the log would add about 1 kB per
row for an import and 4 kB per row for a score of an MPC log)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

RSS = ("import resource, sys\nfrom cli import main\nrc = main(sys.argv[1:])\n"
       "print('PEAK', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
       "sys.exit(rc)\n")


def peak_mb(*args) -> float:
    done = subprocess.run([sys.executable, "-c", RSS, *map(str, args)], capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    line = next(x for x in done.stderr.splitlines() if x.startswith("PEAK"))
    return int(line.split()[1]) / 1024


def tiled(log, path: Path, repeats: int, table=None) -> Path:
    """``log`` repeated ``repeats`` times back to back in time, written in row groups."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    base = log.to_table() if table is None else table
    t = log.t
    span = t[-1] - t[0] + (t[1] - t[0])
    i = base.schema.get_field_index("t")
    with pq.ParquetWriter(path, base.schema, compression="zstd") as w:
        for k0 in range(0, repeats, 10):
            w.write_table(pa.concat_tables([base.set_column(i, "t", pa.array(t + k * span))
                                            for k in range(k0, min(repeats, k0 + 10))]))
    return path


@pytest.mark.slow
def test_import_streams_parquet_in_batches(tmp_path):
    import pyarrow as pa

    from invopt.importers.assemble import embedded_meta
    from invopt.importers.tabular import _META_KEY
    from invopt.testing.trot import synthetic_trot

    log = synthetic_trot(n=2000)
    table = pa.Table.from_pandas(log.frame, preserve_index=False).replace_schema_metadata(
        {_META_KEY: embedded_meta(log).encode()})
    short = tiled(log, tmp_path / "short.parquet", 20, table)  # 40 000 rows
    long = tiled(log, tmp_path / "long.parquet", 200, table)  # 400 000 rows
    small = peak_mb("import", short, "--format", "parquet", "--out", tmp_path / "a.parquet")
    big = peak_mb("import", long, "--format", "parquet", "--out", tmp_path / "b.parquet")
    assert big - small < 60, (small, big)  # holding it: about +350 MB
    from invopt.log import Log

    back = Log.read(tmp_path / "b.parquet")
    assert len(back) == 400_000 and back.meta.control_hz == pytest.approx(500.0)


@pytest.mark.slow
def test_score_log_streams_and_decimates_the_recording(tmp_path):
    from controllers.experiments.scenario import simulate_command
    from controllers.experiments.score_input import MAX_REPORT_ROWS
    from reports.rerun import recording_summary

    log = simulate_command("mpc", duration=1.0, vx=0.3).log
    assert MAX_REPORT_ROWS == 20_000
    short = tiled(log, tmp_path / "short.parquet", 40)  # 20 000 rows: reported whole
    long = tiled(log, tmp_path / "long.parquet", 160)  # 80 000 rows: every 4th reported
    small = peak_mb("score", "--log", short, "--trials", "none", "--out", tmp_path / "s1")
    big = peak_mb("score", "--log", long, "--trials", "none", "--out", tmp_path / "s2")
    assert big - small < 120, (small, big)  # holding it: about +1.3 GB
    summary = recording_summary(tmp_path / "s2" / "recording.rrd")
    plots = [v for e, v in summary.entities.items() if e.startswith("/plots/")]
    assert plots and max(plots) <= MAX_REPORT_ROWS
    import json

    card = json.loads((tmp_path / "s2" / "scorecard.json").read_text())
    assert card["log_rows"]["rows"] == 80_000 and card["log_rows"]["report_stride"] == 4
    assert card["log_rows"]["mpc_solves_fitted"] == 1000
