"""The command line as a new user meets it: mistyped flags, config show, simulate's
summary, no silent defaults, and what the README promises."""

from __future__ import annotations

import re
import tomllib

import pytest
from cli_helpers import ROOT, invopt


@pytest.mark.parametrize(("args", "usage", "near"), [
    (("simulate", "--controler", "mpc", "--out", "x.parquet"), "usage: invopt simulate",
     "--controller"),
    (("score", "--controller", "mpc", "--outt", "d"), "usage: invopt score", "--out"),
    (("fit", "x.parquet", "--mdel", "mpc", "--out", "f.json"), "usage: invopt fit", "--model"),
    (("sweep", "--controller", "mpc", "--max-pionts", "5", "--out", "t.csv"),
     "usage: invopt sweep", "--max-points"),
])
def test_a_mistyped_flag_shows_the_subcommand_usage_and_the_nearest_flag(tmp_path, args,
                                                                       usage, near):
    res = invopt(*args, cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.startswith(usage) and "usage: invopt [-h]" not in res.stderr
    assert res.stderr.strip().splitlines()[-1].endswith(f"did you mean {near}?")


def test_simulate_has_no_silent_default_controller(tmp_path):
    res = invopt("simulate", "--out", tmp_path / "x.parquet")
    assert res.returncode == 2 and "required: --controller" in res.stderr
    assert not (tmp_path / "x.parquet").exists()


@pytest.mark.parametrize("name", ["mpc", "position", "impedance", "leg-utility"])
def test_config_show_prints_commented_toml(name):
    from controllers.experiments.registry import default_config
    from invopt.config import to_dict

    res = invopt("config", "show", name)
    assert res.returncode == 0, res.stderr
    text = res.stdout
    assert tomllib.loads(text) == to_dict(default_config(name))  # the keys --config accepts
    lines = text.splitlines()
    for i, line in enumerate(lines):  # every key has its meaning on the line above
        if re.match(r"^[a-z_]+ = ", line):
            assert lines[i - 1].startswith("# ") and len(lines[i - 1]) > 8, line
    if name in ("mpc", "leg-utility"):
        block = text.split("state_weights = [\n", 1)[1].split("]", 1)[0].splitlines()
        names = [ln.split("# ", 1)[1].split(" (", 1)[0] for ln in block]
        assert names == ["roll", "pitch", "yaw", "x", "y", "z", "wx", "wy", "wz", "vx", "vy",
                         "vz"]
        assert "# x (error in m), per m^2" in block[3] and "per (rad/s)^2" in block[8]
        assert "1200.0,  # x, N/m" in text  # the swing kp, per axis
    if name == "position":
        assert "143.0,  # hip (ab/ad), N m/rad" in text
        assert "1.787,  # calf (knee), N m s/rad" in text
    if name == "impedance":
        assert "# x, N/m" in text and "# calf (knee), N m s/rad" in text


@pytest.mark.slow
def test_simulate_summary_reports_tracking(tmp_path):
    res = invopt("simulate", "--controller", "mpc", "--vx", "0.5", "--duration", "2",
                 "--out", tmp_path / "x.parquet")
    assert res.returncode == 0, res.stderr
    line = next(x for x in res.stdout.splitlines() if x.startswith("tracking"))
    m = re.search(r"mean vx ([+-][\d.]+) vs \+0\.500 m/s", line)
    assert m and abs(float(m.group(1)) - 0.5) < 0.15  # it trots at about the command
    res = invopt("simulate", "--controller", "position", "--duration", "1",
                 "--out", tmp_path / "y.parquet")
    assert "tracking (from t = 0.5 s; no velocity command: holds still)" in res.stdout


def test_readme_states_what_the_tests_need_and_where_the_kernel_cache_goes():
    from invopt.jit import cache_dir

    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "apt-get install -y chromium" in readme and "7 browser tests" in readme
    assert re.search(r"about [\d.]+ GB per environment", readme)
    assert "~/.cache/invopt/numba" in readme and "NUMBA_CACHE_DIR" in readme
    assert str(cache_dir()).endswith("invopt/numba")
