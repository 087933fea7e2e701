"""invopt tune: the search space's syntax and checks, the objective, the Pareto front
against a hand count, an end-to-end study that writes its four files and resumes, and the
command's one-line errors that write nothing."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pandas as pd
import pytest

from controllers.experiments.registry import default_config
from controllers.experiments.tune import plan_tune, run_score
from controllers.experiments.tune_space import (
    DEFAULT_SPACES,
    Objective,
    apply_params,
    parse_objective,
    parse_params,
)
from invopt.errors import ConfigError
from reports.tune_page import pareto


@pytest.fixture(scope="module")
def mpc(go2):
    return default_config("mpc", go2)


def test_each_range_syntax_reads_as_its_kind(mpc):
    params = parse_params(["swing.height=0.05:0.2", "force_weight=log:1e-6:1e-4",
                           "gait.name=trot|walk", "perception.enabled=true|false",
                           "state_weights=x0.2:5", "iterations_between_mpc=10:25"], mpc, "mpc")
    kinds = {p.key: (p.kind, p.size, p.choices) for p in params}
    assert kinds["swing.height"][0] == "float" and kinds["force_weight"][0] == "log"
    assert kinds["gait.name"] == ("choice", 0, ("trot", "walk"))
    assert kinds["perception.enabled"] == ("choice", 0, (True, False))
    assert kinds["state_weights"][:2] == ("scale", 12)
    assert kinds["iterations_between_mpc"][0] == "int"
    assert [p.text() for p in params][2:4] == ["gait.name=trot|walk",
                                                 "perception.enabled=true|false"]


def test_factors_multiply_the_configs_own_values(mpc):
    params = parse_params(["state_weights=x0.5:2", "force_weight=x0.1:10"], mpc, "mpc")
    new = apply_params(mpc, {"state_weights": [2.0] * 12, "force_weight": 0.5}, params)
    assert new.mpc.state_weights == tuple(2.0 * w for w in mpc.mpc.state_weights)
    assert new.mpc.force_weight == pytest.approx(0.5 * mpc.mpc.force_weight)
    assert new.mpc.state_weights[6] == 0.0  # a zero weight stays zero
    plain = apply_params(mpc, {"swing.height": 0.12, "gait.period": 0.4})
    assert (plain.swing.height, plain.gait.period) == (0.12, 0.4)


def test_default_spaces_are_valid_for_their_controllers(go2):
    for name, items in DEFAULT_SPACES.items():
        params = parse_params([], default_config(name, go2), name)
        assert len(params) == len(items)


@pytest.mark.parametrize(("items", "match"), [
    (["swing.hieght=0:1"], r"tune key 'swing.hieght' is not in the controller's config .*"
                           r"valid keys of swing: height"),
    (["nonsense=0:1"], r"tune key 'nonsense' is not in the controller's config"),
    (["swing.height"], r"expected KEY=LOW:HIGH"),
    (["swing.height=0.2:0.1"], r"expected LOW < HIGH, found 0.2:0.1"),
    (["swing.height=a:b"], r"expected finite numbers in LOW:HIGH, found 'a'"),
    (["force_weight=log:0:1"], r"log:LOW:HIGH needs LOW > 0"),
    (["state_weights=0:1"], r"an array key takes factors, xLOW:HIGH"),
    (["gait.name=0:1"], r"a range needs a numeric key"),
    (["swing.height=0.1:0.2", "swing.height=0.1:0.3"], r"key 'swing.height' given twice"),
    (["gait.name=trot|moonwalk"], r"unknown gait 'moonwalk'|gait"),
    (["ground.filter=0.5:2"], r"ground.filter: expected a fraction in \(0, 1\]"),
])
def test_bad_params_raise_one_clear_error(mpc, items, match):
    with pytest.raises(Exception, match=match):
        parse_params(items, mpc, "mpc")


def test_objective_weights_and_their_errors():
    assert parse_objective(None) == Objective()
    assert parse_objective("tracking=2, cot=0") == Objective(tracking=2.0, cot=0.0)
    for text, match in (("tracking=nan", r"--objective tracking: expected a finite weight"),
                        ("survival=-1", r"expected a finite weight >= 0, found '-1'"),
                        ("speed=1", r"expected terms survival, tracking, cot, torque"),
                        ("survival=0, tracking=0, cot=0, torque=0", r"every weight is 0")):
        with pytest.raises(ConfigError, match=match):
            parse_objective(text)


def test_run_score_puts_survival_first():
    o = Objective(survival=10.0, tracking=1.0, cot=0.1, torque=0.1)
    ok = {"survived": True, "crossed": True, "progress": 1.0, "tracking": 0.05, "cot": 1.0,
          "torque": 0.5}
    assert run_score(o, ok) == pytest.approx(0.05 + 0.1 + 0.05)
    halfway = {**ok, "survived": False, "crossed": False, "progress": 0.5}
    assert run_score(o, halfway) == pytest.approx(10 * 0.75 + 0.2)
    worst = {**halfway, "progress": 0.0, "tracking": math.nan, "cot": math.inf}
    assert run_score(o, worst) == pytest.approx(10 + 1 + 0.5 + 0.05)


def test_pareto_front_against_a_hand_count():
    rows = [{"trial": 0, "survival": 1.0, "tracking": 0.1, "cot": 1.0},
            {"trial": 1, "survival": 1.0, "tracking": 0.2, "cot": 0.5},
            {"trial": 2, "survival": 1.0, "tracking": 0.3, "cot": 0.9},  # dominated by 1
            {"trial": 3, "survival": 0.5, "tracking": 0.01, "cot": 0.1},  # fell: left out
            {"trial": 4, "survival": 1.0, "tracking": 0.05, "cot": 2.0}]
    assert pareto(rows) == [4, 0, 1]


def test_plan_refuses_bad_counts_terrains_and_commands():
    for kwargs, match in (({"budget": 0}, r"--budget: expected an integer >= 1, found 0"),
                          ({"seeds": 0}, r"--seeds: expected an integer >= 1"),
                          ({"sampler": "grid"}, r"--sampler: expected one of tpe, cmaes"),
                          ({"vx": (0.0,)}, r"--vx: expected forward speeds"),
                          ({"timeout": -1.0}, r"--timeout: expected a positive")):
        with pytest.raises(ConfigError, match=match):
            plan_tune("mpc", ["stairs12"], **kwargs)
    with pytest.raises(ConfigError, match=r"'rise': expected a positive"):
        plan_tune("mpc", ["stairs:rise=-0.1"])
    with pytest.raises(ConfigError, match=r"takes no locomotion command"):
        plan_tune("position", ["flat"])


TINY = ["--controller", "mpc", "--terrain", "stairs:rise=0.04, steps=2", "--seeds", "1",
        "--param", "swing.height=0.06:0.12", "--param", "force_weight=x0.5:2"]


def _tune(*args):
    return subprocess.run([sys.executable, "-m", "cli", "tune", *args], capture_output=True,
                          text=True, env={"OPENBLAS_NUM_THREADS": "1", "PATH": ""})


@pytest.mark.slow
def test_a_tiny_study_writes_its_files_and_resumes(tmp_path):
    out = tmp_path / "tune"
    first = _tune(*TINY, "--budget", "2", "--holdout", "1", "--out", str(out))
    assert first.returncode == 0, first.stderr
    assert {p.name for p in out.iterdir()} == {"best.toml", "trials.parquet", "summary.json",
                                               "tune.html", "study.journal"}
    table = pd.read_parquet(out / "trials.parquet")
    assert list(table["trial"]) == [0, 1] and set(table) >= {"objective", "swing.height"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 2 and summary["budget"] == 2 and summary["wall_s_this_run"] > 0
    assert set(summary["holdout"]) == {"seeds", "best", "base", "runs"}
    assert summary["holdout"]["seeds"] == [1000]
    html = (out / "tune.html").read_text()
    assert "Content-Security-Policy" in html and "<svg" in html and "Pareto" in html
    from controllers.experiments.registry import get_entry
    from invopt.config import load_toml

    best = load_toml(out / "best.toml", get_entry("mpc").config_class)
    assert best.swing.height == pytest.approx(summary["best"]["values"]["swing.height"])
    again = _tune(*TINY, "--budget", "3", "--holdout", "0", "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert list(pd.read_parquet(out / "trials.parquet")["trial"]) == [0, 1, 2]  # resumed
    other = _tune(*TINY[:3], "flat", *TINY[4:], "--budget", "3", "--out", str(out))
    assert other.returncode == 2 and "was run with other settings (terrains differ)" in \
        other.stderr and "Traceback" not in other.stderr


@pytest.mark.parametrize(("args", "match"), [
    (["--budget", "0"], "--budget: expected an integer >= 1, found 0"),
    (["--param", "swing.hieght=0:1"], "tune key 'swing.hieght' is not in the controller"),
    (["--objective", "tracking=nan"], "--objective tracking: expected a finite weight"),
    (["--terrain", "stairs:rise=-0.1"], "terrain key 'rise': expected a positive finite"),
    (["--terrain", "lava"], "unknown terrain 'lava'"),
])
def test_tune_errors_are_one_line_and_write_nothing(tmp_path, args, match):
    out = tmp_path / "tune"
    base = ["--controller", "mpc", "--terrain", "stairs12"]
    proc = _tune(*base, *args, "--out", str(out))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and match in lines[0]
    assert "Traceback" not in proc.stderr and not out.exists()
