"""The test layout: a bare ``pytest`` (the console script) collects what ``python -m pytest``
does, although tests/invopt, tests/controllers and tests/reports share the packages' names."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# a module of a subpackage (invopt.forward: the one shadowed first) and one that imports
# its folder's conftest as a module (tests/reports)
FILES = ("tests/invopt/forward/test_slip.py", "tests/reports/test_series.py")


def _collect(cmd: list[str], cwd: Path) -> str:
    res = subprocess.run([*cmd, "--collect-only", "-q", "-p", "no:cacheprovider",
                          *(str(ROOT / f) for f in FILES)],
                         capture_output=True, text=True, cwd=cwd)  # fmt: skip
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return res.stdout.strip().splitlines()[-1]


def test_bare_pytest_collects_what_python_m_pytest_collects():
    exe = Path(sys.executable).with_name("pytest")
    bare = _collect([str(exe)], ROOT)
    module = _collect([sys.executable, "-m", "pytest"], ROOT)
    assert bare.split(" in ")[0] == module.split(" in ")[0]
    assert "error" not in bare and int(bare.split()[0]) > 0
