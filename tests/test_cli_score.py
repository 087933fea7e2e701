"""``invopt score`` through the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from cli import main


def test_score_controller_and_log(tmp_path, capsys):
    out = tmp_path / "score"
    assert main(["score", "--controller", "mpc", "--duration", "2", "--vx", "0.5",
                 "--trials", "none", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "[1/6] simulating mpc" in captured.err and "[4/6] fitting the reward" in captured.err
    assert "Verdict" in captured.out and "Scorecard" in captured.out
    assert "single rigid body" in captured.out
    for name in ("report.html", "recording.rrd", "scorecard.json"):
        assert (out / name).exists() and f"written {out / name}" in captured.out
    card = json.loads((out / "scorecard.json").read_text())
    by = {e["criterion"]: e for e in card["scorecard"]}
    assert by["stability"]["value"] is None and "switched off" in by["stability"]["method"]
    # the log just written, scored as a log: re-simulated from its metadata
    log = tmp_path / "trot.parquet"
    assert main(["simulate", "--controller", "mpc", "--duration", "2", "--vx", "0.5",
                 "--out", str(log)]) == 0
    assert main(["score", "--log", str(log), "--trials", "none",
                 "--out", str(tmp_path / "fromlog")]) == 0
    card = json.loads((tmp_path / "fromlog" / "scorecard.json").read_text())
    assert card["resimulated"] is True and "re-simulate 'mpc'" in card["resimulation"]


def test_score_errors(tmp_path, capsys):
    assert main(["score", "--log", "x.parquet", "--vx", "1", "--out", str(tmp_path)]) == 2
    assert "--log scores the log as it is" in capsys.readouterr().err
    assert main(["score", "--controller", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err
    assert main(["score", "--controller", "mpc", "--workers", "0",
                 "--out", str(tmp_path)]) == 2
    assert "--workers: expected >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["score", "--controller", "mpc", "--log", "x.parquet", "--out", str(tmp_path)])
    assert "not allowed with argument" in capsys.readouterr().err


def test_score_help_imports_nothing_heavy():
    code = ("import sys, contextlib, io\nfrom cli import main\n"
            "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
            "    main(['score', '--help'])\n"
            "print(sorted(m for m in ('mujoco', 'pinocchio', 'cvxpy', 'controllers.scoring')"
            " if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "[]"
