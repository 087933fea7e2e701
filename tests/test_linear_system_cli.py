"""Any linear system through the CLI: the README's spring-mass chain, and the system
file's error paths (one line, no traceback, nothing written)."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from invopt.errors import ConfigError
from invopt.linear_system import SystemModel

ROOT = Path(__file__).resolve().parents[1]
CHAIN = ROOT / "datasets" / "spring_mass_chain"


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "import cli, sys; sys.exit(cli.console())",
                           *args], capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def chain_fit(tmp_path_factory):
    """The README's two commands on the shipped chain."""
    d = tmp_path_factory.mktemp("chain")
    imp = _cli("import", str(CHAIN / "chain.csv"), "--mapping", str(CHAIN / "mapping.toml"),
               "--out", str(d / "chain.parquet"))
    assert imp.returncode == 0, imp.stderr
    fit = _cli("fit", str(d / "chain.parquet"), "--model", "linear", "--system",
               str(CHAIN / "system.toml"), "--out", str(d / "fit.json"))
    assert fit.returncode == 0, fit.stderr
    return d, fit.stdout


def test_the_chain_goes_through_import_and_fit_with_no_robot(chain_fit):
    d, out = chain_fit
    fit = json.loads((d / "fit.json").read_text())
    truth = tomllib.loads((CHAIN / "truth.toml").read_text())
    assert fit["model"] == "linear" and "go2" not in json.dumps(fit["provenance"])
    assert fit["provenance"]["robot"] == "spring-mass chain"
    from invopt.io import number

    inside = [number(fit["intervals"][t][0]) <= v <= number(fit["intervals"][t][1])
              for t, v in truth["weights"].items()]
    assert np.mean(inside) >= 0.85
    ident = [t for t in truth["weights"] if fit["identified"][t]]
    errs = [abs(fit["weights"][t] / truth["weights"][t] - 1) for t in ident]
    assert len(ident) >= 12 and np.median(errs) <= 0.02
    lo, hi = (number(v) for v in fit["tau_interval"])
    assert lo <= truth["tau"] <= hi
    assert "linear system" in out


def test_report_of_the_fit_prints_what_fit_printed(chain_fit):
    d, out = chain_fit
    rep = _cli("report", str(d / "fit.json"))
    assert rep.returncode == 0, rep.stderr
    table = out.split("fit written to")[0]
    assert rep.stdout == table
    assert "relative to: linear system model" in rep.stdout


def _system_file(tmp_path, **changes) -> Path:
    data = tomllib.loads((CHAIN / "system.toml").read_text())
    data.update(changes)
    for k in [k for k, v in changes.items() if v is None]:
        del data[k]
    import tomli_w

    path = tmp_path / "system.toml"
    path.write_bytes(tomli_w.dumps(data).encode())
    return path


@pytest.mark.parametrize(("changes", "match"), [
    ({"A": [[0.0, 1.0, 2.0], [1.0, 0.0, 0.0]]}, r"A must be square"),
    ({"B": [[1.0]] * 5}, r"expected B with 12 rows"),
    ({"A": [[float("nan")] * 12] * 12}, r"non-finite"),
    ({"states": ["q0", "q1"]}, r"expected 12 names in states"),
    ({"inputs": ["f0", "f0", "f1", "f2"]}, r"duplicate names"),
    ({"A": "not a matrix"}, r"A must be a matrix"),
    ({"B": None}, r"has no 'B'"),
])
def test_bad_system_files_are_refused(tmp_path, changes, match):
    path = _system_file(tmp_path, **changes)
    with pytest.raises(ConfigError, match=match):
        SystemModel.read(path)


def test_bad_system_file_through_the_cli_is_one_line_and_writes_nothing(tmp_path, chain_fit):
    d, _ = chain_fit
    path = _system_file(tmp_path, A=[[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]])
    res = _cli("fit", str(d / "chain.parquet"), "--model", "linear", "--system", str(path),
               "--out", str(tmp_path / "fit.json"))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "A must be square" in res.stderr
    assert not (tmp_path / "fit.json").exists()


@pytest.mark.parametrize(("args", "match"), [
    (["--model", "linear"], "--model linear needs --system"),
    (["--model", "srb", "--system", "SYSTEM"], "use it with --model linear"),
])
def test_model_and_system_options_go_together(tmp_path, chain_fit, args, match):
    d, _ = chain_fit
    args = [str(CHAIN / "system.toml") if a == "SYSTEM" else a for a in args]
    res = _cli("fit", str(d / "chain.parquet"), *args, "--out", str(tmp_path / "f.json"))
    assert res.returncode == 2 and match in res.stderr and "Traceback" not in res.stderr


def test_a_system_that_does_not_match_the_log_is_named(tmp_path, chain_fit):
    d, _ = chain_fit
    data = tomllib.loads((CHAIN / "system.toml").read_text())
    data["states"] = [s.replace("q", "p") for s in data["states"]]
    import tomli_w

    path = tmp_path / "other.toml"
    path.write_bytes(tomli_w.dumps(data).encode())
    res = _cli("fit", str(d / "chain.parquet"), "--model", "linear", "--system", str(path),
               "--out", str(tmp_path / "f.json"))
    assert res.returncode == 2 and "no state or input 'p0'" in res.stderr
