"""`invopt fit`: FIT.json content and provenance, atomic write, bad input exits with status 2."""

import json

import numpy as np
import pytest

import cli
from invopt.testing.synthetic import go2_srb_log


@pytest.fixture(scope="module")
def trot_log(tmp_path_factory):
    log, truth = go2_srb_log(4000, gait="trot", seed=11)
    path = tmp_path_factory.mktemp("fit") / "trot.parquet"
    log.write(path)
    return path, truth


def test_fit_writes_fit_json(trot_log, tmp_path, capsys):
    path, truth = trot_log
    out = tmp_path / "FIT.json"
    assert cli.main(["fit", str(path), "--out", str(out)]) == 0
    fit = json.loads(out.read_text())
    for key in (
        "weights",
        "intervals",
        "normalisation",
        "tau",
        "r2",
        "family_dimension",
        "residual",
        "model",
        "structure",
        "provenance",
    ):
        assert key in fit
    w = np.array([fit["weights"][k] for k in truth["names"]])
    true = truth["weights"] * 3 / truth["weights"][12:].sum()
    assert np.allclose(w, true, rtol=1e-6)
    assert np.mean(w[12:]) == pytest.approx(1.0)  # the stated normalisation
    assert "trace(H_F) = 12, the number of force components" in fit["normalisation"]
    assert fit["tau"] == pytest.approx(0.5, rel=1e-5)
    assert fit["r2"] > 0.999999 and fit["family_dimension"] == 1
    from invopt.io import number

    assert all(number(lo) <= fit["weights"][k] <= number(hi)
               for k, (lo, hi) in fit["intervals"].items())
    assert set(fit["identified"]) == set(fit["weights"])
    prov = fit["provenance"]
    assert prov["robot"] == "go2" and prov["controller"] == "synthetic-srb-lqr"
    assert prov["seed"] == 11 and prov["file"] == "trot.parquet"
    assert {"source_format", "invopt_version"} <= prov.keys()
    assert [p.name for p in tmp_path.iterdir()] == ["FIT.json"]  # no temporary left over
    assert "fit written to" in capsys.readouterr().out


def test_fit_fixed_tau_and_block_structure(trot_log, tmp_path):
    path, _ = trot_log
    out = tmp_path / "fit.json"
    assert (
        cli.main(["fit", str(path), "--tau", "0.5", "--structure", "block", "--out", str(out)]) == 0
    )
    fit = json.loads(out.read_text())
    assert fit["tau"] == 0.5 and fit["structure"] == "block"
    assert "orientation[roll,pitch]" in fit["weights"] and fit["r2"] > 0.999


def test_bad_input_exits_2(trot_log, tmp_path, capsys):
    path, _ = trot_log
    with pytest.raises(SystemExit) as exc:
        cli.main(["fit", str(path), "--tau", "-1", "--out", str(tmp_path / "x.json")])
    assert exc.value.code == 2
    assert "positive number of seconds" in capsys.readouterr().err
    assert cli.main(["fit", str(tmp_path / "missing.parquet"), "--out", "x.json"]) == 2
    assert "does not exist" in capsys.readouterr().err
    log, _ = go2_srb_log(100, seed=1)
    log.frame.loc[5, "grf.FL.x"] = np.inf
    bad = log.write(tmp_path / "bad.parquet")
    assert cli.main(["fit", str(bad), "--out", str(tmp_path / "y.json")]) == 2
    assert "'grf.FL.x' has a non-finite value at row 5" in capsys.readouterr().err
    assert not (tmp_path / "y.json").exists()


def test_help_does_not_import_heavy_modules():
    import subprocess
    import sys

    code = (
        "import sys, cli; cli.build_parser(); "
        "print(any(m in sys.modules for m in ('cvxpy', 'mujoco', 'pinocchio', 'scipy', 'numba')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_unexcited_log_names_the_states(tmp_path, capsys):
    log, _ = go2_srb_log(200, seed=2, noise_scale=0.0)  # the robot never moves
    path = log.write(tmp_path / "still.parquet")
    assert cli.main(["fit", str(path), "--out", str(tmp_path / "fit.json")]) == 2
    err = capsys.readouterr().err
    assert "does not excite the states roll, pitch, yaw" in err and "constant" in err


def test_fit_prints_no_solver_warnings_and_reports_solve_statuses(tmp_path):
    """FIT.json counts the conic solves the fit accepted, by cvxpy status, exactly as the
    estimator does in-process on the same log, and the command prints no solver warning:
    an ``optimal_inaccurate`` solve (Clarabel meeting only its reduced tolerances, which
    this noisy log gets from the Clarabel of this writing) is counted, not printed. Which
    statuses occur is the solver's business; the counts and the silence are the command's."""
    import json
    import subprocess
    import sys

    from invopt.inverse import InverseLQR

    log, _ = go2_srb_log(3000, gait="trot", seed=1, force_noise=0.05)
    path, out = log.write(tmp_path / "noisy.parquet"), tmp_path / "fit.json"
    res = subprocess.run([sys.executable, "-c", "import cli, sys; sys.exit(cli.console())",
                          "fit", str(path), "--out", str(out)],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "Warning" not in res.stderr, res.stderr
    solves = json.loads(out.read_text())["sdp_solves"]
    assert solves == InverseLQR().fit(path).sdp_solves_
    assert set(solves) <= {"optimal", "optimal_inaccurate"} and sum(solves.values()) > 0
