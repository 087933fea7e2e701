"""The command line: fast start-up, clean errors, no tracebacks."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import cli

ROOT = Path(__file__).resolve().parents[1]


def test_help_imports_nothing_heavy():
    """(Its start-up time is measured by bench/startup.py, target < 1 s.)"""
    code = (
        "import sys; import cli; "
        "import contextlib, io\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try: cli.main(['--help'])\n"
        "    except SystemExit: pass\n"
        "heavy = [m for m in ('cvxpy', 'mujoco', 'pinocchio', 'pandas', 'scipy', 'numba')\n"
        "         if m in sys.modules]\n"
        "print(heavy)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout
    assert out.strip() == "[]"


def test_console_script_answers_help():
    exe = Path(sys.executable).with_name("invopt")
    if not exe.exists():
        pytest.fail("the console command `invopt` is not installed: run `pip install -e .`")
    res = subprocess.run([str(exe), "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "simulate" in res.stdout and res.stderr == ""


def test_user_errors_exit_2_with_a_message_and_no_traceback(capsys, monkeypatch):
    from invopt.errors import ConfigError

    def boom(args):
        raise ConfigError("config key 'kp': expected a number, found 'x'", key="kp")

    parser = cli.build_parser()
    args = parser.parse_args(["config", "list"])
    monkeypatch.setattr(cli, "build_parser", lambda: _Fixed(parser, args, boom))
    assert cli.main(["config", "list"]) == 2
    err = capsys.readouterr().err
    assert "invopt config: error: config key 'kp'" in err and "Traceback" not in err


class _Fixed:
    def __init__(self, parser, args, run):
        self.parser, self.args = parser, args
        args.run = run

    def parse_args(self, argv):
        return self.args


def test_unknown_command_is_rejected_by_argparse(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["fly"])
    assert exc.value.code == 2
    assert "invalid choice: 'fly'" in capsys.readouterr().err
