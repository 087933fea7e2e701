"""No input loses data: output paths checked before the work, written all-or-nothing.

Every case runs the command as a user does (a subprocess) and checks the one-line error
(no traceback) and what is on disk afterwards. Full and read-only disks are real: a tiny
tmpfs mounted in a private mount namespace (``unshare``), gone with the process.
"""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from cli_helpers import error_line, invopt, invopt_on_tmpfs, needs_namespace

SCORE_FAST = ("--trials", "none", "--duration", "1")  # the MPC's score is the quickest


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """A simulated log, its CSV export, a mapping and a config file."""
    from controllers.experiments.scenario import simulate_command
    from invopt.importers import export_log

    d = tmp_path_factory.mktemp("inputs")
    log = simulate_command("position", duration=0.4).log
    paths = {"log": log.write(d / "a.parquet"), "csv": export_log(log, d / "x.csv", "csv"),
             "mapping": d / "m.toml", "config": d / "c.toml"}
    paths["mapping"].write_text('robot = "go2"\n')
    paths["config"].write_text("stand_up_time = 3.0\n")
    return paths


def _copy(src: Path, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    dst = folder / src.name
    dst.write_bytes(src.read_bytes())
    return dst


@pytest.mark.parametrize("case", ["fit", "fit_symlink", "fit_hardlink", "import_mapping",
                                  "import_source", "simulate_config", "score_log_in_folder"])
def test_an_output_that_is_an_input_is_refused_and_the_input_kept(inputs, tmp_path, case):
    d = tmp_path
    log, csv = _copy(inputs["log"], d), _copy(inputs["csv"], d)
    mapping, config = _copy(inputs["mapping"], d), _copy(inputs["config"], d)
    if case == "fit_symlink":
        (d / "link.parquet").symlink_to(log)
    if case == "fit_hardlink":
        os.link(log, d / "hard.parquet")
    args = {
        "fit": ("fit", log, "--out", log),
        "fit_symlink": ("fit", log, "--out", d / "link.parquet"),
        "fit_hardlink": ("fit", log, "--out", d / "hard.parquet"),
        "import_mapping": ("import", csv, "--mapping", mapping, "--out", mapping),
        "import_source": ("import", csv, "--mapping", mapping, "--out", csv),
        "simulate_config": ("simulate", "--controller", "position", "--config", config,
                            "--out", config),
        "score_log_in_folder": ("score", "--log", log, *SCORE_FAST[:2], "--out", d),
    }[case]
    before = {p: p.read_bytes() for p in (log, csv, mapping, config)}
    line = error_line(invopt(*args, cwd=d))
    assert "input" in line and ("destroy the input" in line or "holds the input" in line)
    if case == "fit_symlink":
        assert "through a link" in line
    assert {p: p.read_bytes() for p in before} == before


def test_output_paths_are_checked_before_the_work(inputs, tmp_path):
    """A folder given as a file, a file given as the score folder, a device node or FIFO
    given as the log: one line, before anything runs (no progress line, nothing replaced)."""
    folder = tmp_path / "folder"
    folder.mkdir()
    res = invopt("simulate", "--controller", "position", "--out", folder)
    assert "existing folder" in error_line(res, "--out") and "simulated" not in res.stdout
    existing = tmp_path / "file.txt"
    existing.write_text("keep me")
    res = invopt("score", "--controller", "mpc", "--out", existing)
    assert "is an existing file" in error_line(res) and "[1/6]" not in res.stderr
    assert existing.read_text() == "keep me"
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    nodes = [(fifo, stat.S_ISFIFO, "FIFO")]
    if os.geteuid() == 0:  # a character device node (as /dev/null), made where root may
        dev = tmp_path / "null"
        os.mknod(dev, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        nodes.append((dev, stat.S_ISCHR, "character device"))
    for node, is_kind, word in nodes:
        res = invopt("simulate", "--controller", "position", "--out", node)
        assert word in error_line(res, "regular file")
        assert is_kind(os.lstat(node).st_mode)  # not replaced by the rename
    mixed = tmp_path / "mine"
    mixed.mkdir()
    (mixed / "notes.txt").write_text("mine")
    res = invopt("score", "--controller", "position", "--out", mixed)
    assert "notes.txt" in error_line(res, "did not write") and "[1/6]" not in res.stderr


@needs_namespace
def test_read_only_and_full_disks_fail_before_the_work(tmp_path):
    mount = tmp_path / "mnt"
    res, left = invopt_on_tmpfs(mount, f"mkdir '{mount}/sub' && mount -o remount,ro '{mount}'",
                                "simulate", "--controller", "position", "--out",
                                mount / "sub" / "log.parquet")
    assert "Read-only file system" in error_line(res, "cannot write") and left == ["sub"]
    assert "simulated" not in res.stdout
    fill = f"dd if=/dev/zero of='{mount}/fill' bs=4k 2>/dev/null; true"
    res, left = invopt_on_tmpfs(mount, fill, "score", "--controller", "mpc", "--out",
                                mount / "score")
    assert "No space left on device" in error_line(res, "--out") and left == ["fill"]
    assert "[1/6]" not in res.stderr


@pytest.mark.slow
@needs_namespace
def test_a_disk_full_at_the_end_fails_in_one_line_and_leaves_nothing(tmp_path):
    """The score fits the probe but not its files: the write fails quickly with one line
    (Rerun's file sink used to block for more than 10 minutes), no temporary file stays."""
    mount = tmp_path / "mnt"
    res, left = invopt_on_tmpfs(mount, "true", "score", "--controller", "mpc",
                                *SCORE_FAST, "--out", mount / "score", size="96k", timeout=300)
    assert "[6/6] writing the reports" in res.stderr
    assert "No space left on device" in error_line(res, "cannot write")
    assert left == []


@pytest.mark.slow
def test_a_killed_score_leaves_the_old_folder_whole_and_is_cleaned_next_time(tmp_path):
    from cli import main

    out = tmp_path / "score"
    assert main(["score", "--controller", "mpc", *SCORE_FAST, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(before) == ["recording.rrd", "report.html", "scorecard.json"]
    # the recording's child process killed: one line, and the old folder whole
    code = ("import os, signal, sys\nimport reports.rerun as rr\n"
            "rr.write_recording = lambda *a, **k: os.kill(os.getpid(), signal.SIGKILL)\n"
            "from cli import main\nsys.exit(main(sys.argv[1:]))\n")
    done = subprocess.run([sys.executable, "-c", code, "score", "--controller", "mpc",
                           *SCORE_FAST, "--seed", "1", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert "ended without a result (killed by SIGKILL)" in last, last
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".score.")]
    # kill -9 of the score once report.html of the new run is written (the recording is
    # written beside it)
    code = ("import os, signal, sys\nimport reports.html as rh\nwrite = rh.write_html\n"
            "def killed(*a, **k):\n    write(*a, **k)\n    os.kill(os.getpid(), signal.SIGKILL)\n"
            "rh.write_html = killed\nfrom cli import main\nsys.exit(main(sys.argv[1:]))\n")
    done = subprocess.run([sys.executable, "-c", code, "score", "--controller", "mpc",
                           *SCORE_FAST, "--seed", "1", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == -signal.SIGKILL
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the old folder whole
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".score.")]
    assert len(stale) == 1 and (stale[0] / "report.html").is_file()  # the killed run's
    # a killed log write leaves its temporary file; the next write of that log removes it
    log = tmp_path / "run.parquet"
    code = ("import os, signal, sys\nimport pyarrow.parquet as pq\n"
            "def write(table, where, **kw):\n"
            "    open(where, 'wb').write(b'PAR1 partial')\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n"
            "pq.write_table = write\n"
            "from cli import main\nsys.exit(main(sys.argv[1:]))\n")
    done = subprocess.run([sys.executable, "-c", code, "simulate", "--controller", "position",
                           "--duration", "0.2", "--out", str(log)], capture_output=True,
                          timeout=600)
    assert done.returncode == -signal.SIGKILL and not log.exists()
    assert [p.name for p in tmp_path.glob(".run.parquet.*.tmp")]
    assert main(["simulate", "--controller", "position", "--duration", "0.2",
                 "--out", str(log)]) == 0
    assert log.is_file() and not list(tmp_path.glob(".run.parquet.*"))
    assert main(["score", "--controller", "mpc", *SCORE_FAST, "--out", str(out)]) == 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".score.")]
    assert sorted(p.name for p in out.iterdir()) == sorted(before)
