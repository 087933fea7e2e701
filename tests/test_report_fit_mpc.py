"""`invopt report` of the FIT.json of `invopt fit --model mpc` (issue 14), both variants.

A 2 s MPC log is simulated through the CLI and fitted twice: with its logged plans
(inverse KKT) and with the plan columns dropped (inverse MPC, first-step output error).
``invopt report`` of each FIT.json prints the weights as fitted and the provenance the
file has (the log's file, robot, controller, method, number of solves), and its HTML
report shows the same provenance.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from invopt.log import Log

pytestmark = pytest.mark.slow


def _cli(*args) -> subprocess.CompletedProcess:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "cli", *map(str, args)], capture_output=True,
                          text=True, env=env)


@pytest.fixture(scope="module")
def fits(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fit_mpc")
    res = _cli("simulate", "--controller", "mpc", "--duration", "2", "--out",
               tmp / "trot.parquet")
    assert res.returncode == 0, res.stderr
    log = Log.read(tmp / "trot.parquet")
    Log(log.frame[[c for c in log.frame.columns if not c.startswith("ctrl.mpc.")]],
        log.meta).write(tmp / "bare.parquet")
    out = {}
    for name in ("trot", "bare"):
        res = _cli("fit", tmp / f"{name}.parquet", "--model", "mpc", "--out",
                   tmp / f"{name}.json")
        assert res.returncode == 0, res.stderr
        out[name] = tmp / f"{name}.json"
    return out


@pytest.mark.parametrize(("name", "method"), [("trot", "inverse KKT"), ("bare", "inverse MPC")])
def test_report_reads_the_mpc_fit_and_prints_its_provenance(fits, name, method, tmp_path):
    fit = json.loads(fits[name].read_text())
    assert fit["model"] == "mpc" and fit["method"].startswith(method)
    res = _cli("report", fits[name], "--out", tmp_path / "html")
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    text = " ".join(res.stdout.split())  # the console wraps lines
    assert "relative to: convex MPC model" in text
    prov = text[text.index("Provenance"):]
    assert f"file {name}.parquet; robot go2; controller mpc; log format simulation" in prov
    assert f"method {method}" in prov and f"solves {fit['n_solves']}" in prov
    z = fit["weights"]["z"]
    assert f"z H_X {z:.3g}" in text  # the weights as fitted
    html = (tmp_path / "html" / "report.html").read_text()
    assert f"{name}.parquet" in html and "Provenance" in html and "1/m^2" in html
