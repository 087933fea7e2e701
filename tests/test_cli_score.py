"""``invopt score`` through the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from cli import main


@pytest.mark.slow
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
    # invopt report: the score folder's verdict again, and a FIT.json's
    assert main(["report", str(out)]) == 0
    shown = " ".join(capsys.readouterr().out.split())
    first = json.loads((out / "scorecard.json").read_text())
    assert " ".join(first["verdict"][1].split()) in shown
    for line in first["scorecard"]:
        assert line["criterion"] in shown
    fit = tmp_path / "FIT.json"
    assert main(["fit", str(log), "--out", str(fit)]) == 0
    capsys.readouterr()
    assert main(["report", str(fit), "--out", str(tmp_path / "fitreport")]) == 0
    shown = capsys.readouterr().out
    assert "long-term evaluation" in shown and "simplicity" in shown
    assert "single rigid body" in shown
    assert (tmp_path / "fitreport" / "report.html").stat().st_size > 0


@pytest.mark.slow
def test_score_without_plans_leads_with_the_closed_loop_mpc_class(tmp_path, capsys):
    """Issue 13 acceptance: with the plans hidden, the closed-loop inverse MPC leads; its
    first sentence names z and yaw with the config's ratios within 2 %, and agrees with
    the exact answer (the config's own weights) within its intervals."""
    out = tmp_path / "noplans"
    assert main(["score", "--controller", "mpc", "--duration", "3", "--vx", "0.5",
                 "--trials", "none", "--no-plans", "--out", str(out)]) == 0
    assert "closed-loop inverse MPC" in capsys.readouterr().err
    card = json.loads((out / "scorecard.json").read_text())
    first = card["verdict"][0]
    assert first.startswith("Closed-loop inverse MPC on ") and "no plans" in first
    assert "the MPC weights z and yaw most" in first
    assert card["classes"]["leading"] == "mpc-output" and card["inverse_kkt"] is None
    conf = {r["term"]: r for r in card["configured"]}
    got = conf["z"]["recovered"] / conf["yaw"]["recovered"]
    assert got == pytest.approx(conf["z"]["configured"] / conf["yaw"]["configured"], rel=0.02)
    for term in ("z", "yaw", "x", "y"):
        r = conf[term]
        assert abs(r["error"]) < 0.02, term
        if r["identified"]:  # the exact answer inside the interval, up to 1e-6
            assert r["low"] - 1e-6 <= r["configured"] <= r["high"] + 1e-6, term


def test_score_errors(tmp_path, capsys):
    assert main(["score", "--log", "x.parquet", "--vx", "1", "--out", str(tmp_path)]) == 2
    assert "--log scores the log as it is" in capsys.readouterr().err
    assert main(["score", "--controller", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err
    assert main(["score", "--controller", "mpc", "--workers", "0",
                 "--out", str(tmp_path)]) == 2
    assert "--workers: expected >= 1" in capsys.readouterr().err
    assert main(["score", "--controller", "mpc", "--workers", "2", "--dask",
                 "tcp://127.0.0.1:8786", "--out", str(tmp_path)]) == 2
    assert "the cluster's workers run the jobs; drop --workers" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["score", "--controller", "mpc", "--log", "x.parquet", "--out", str(tmp_path)])
    assert "not allowed with argument" in capsys.readouterr().err


def test_report_errors(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "expected a score folder" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["report", str(bad)]) == 2
    assert "is not JSON" in capsys.readouterr().err
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"hello": 1}))
    assert main(["report", str(other)]) == 2
    assert "neither a scorecard.json" in capsys.readouterr().err
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({"scorecard": [], "title": "x"}))
    assert main(["report", str(broken)]) == 2
    assert "lacks the key" in capsys.readouterr().err


def test_score_help_imports_nothing_heavy():
    code = ("import sys, contextlib, io\nfrom cli import main\n"
            "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
            "    main(['score', '--help'])\n"
            "print(sorted(m for m in ('mujoco', 'pinocchio', 'cvxpy', 'numba', "
            "'controllers.experiments.scoring') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "[]"
