"""Running ``invopt`` as a user does (a subprocess) and checking its one-line errors."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INVOPT = [sys.executable, "-c", "import sys; from cli import console; sys.exit(console())"]


def invopt(*args: str, cwd: Path | str | None = None, timeout: float = 600,
           env: dict | None = None) -> subprocess.CompletedProcess:
    """``invopt ARGS`` in a subprocess (text output captured)."""
    full = {**os.environ, "OPENBLAS_NUM_THREADS": "1", **(env or {})}
    return subprocess.run([*INVOPT, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=full)


def error_line(res: subprocess.CompletedProcess, *fragments: str) -> str:
    """The one error line of a failed command: a non-zero exit, no traceback, exactly one
    ``invopt CMD: error:`` line, last on stderr, containing every fragment."""
    assert res.returncode != 0, res.stdout[-2000:]
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if ": error: " in line]
    assert len(errors) == 1 and errors[0] == lines[-1], res.stderr[-3000:]
    for fragment in fragments:
        assert fragment in errors[0], errors[0]
    return errors[0]


def namespace_available() -> bool:
    """Whether ``unshare`` can give a private mount namespace (to mount a tiny tmpfs)."""
    if shutil.which("unshare") is None:
        return False
    done = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", "sh", "-c",
                           "mount -t tmpfs -o size=64k tmpfs /mnt 2>/dev/null || "
                           "mount -t tmpfs -o size=64k tmpfs /tmp"],
                          capture_output=True)
    return done.returncode == 0


needs_namespace = pytest.mark.skipif(
    not namespace_available(),
    reason="needs `unshare --user --map-root-user --mount` to mount a tiny tmpfs (a real full "
    "or read-only file system) without touching the machine's mounts")


LISTING = "--- files on the tmpfs after the command ---"


def invopt_on_tmpfs(mount: Path, setup: str, *args: str, size: str = "256k",
                    timeout: float = 600) -> tuple[subprocess.CompletedProcess, list[str]]:
    """``invopt ARGS`` in a private mount namespace where ``mount`` is a fresh tmpfs of
    ``size``, after the shell commands ``setup`` (e.g. filling it, or remounting it
    read-only); returns the result and every path left on the tmpfs afterwards (the
    mount disappears with the process)."""
    mount.mkdir(parents=True, exist_ok=True)
    cmd = " ".join(f"'{a}'" for a in [*INVOPT, *map(str, args)])
    script = (f"mount -t tmpfs -o size={size} tmpfs '{mount}' || exit 99; {setup} || exit 98; "
              f"{cmd}; rc=$?; echo '{LISTING}'; cd '{mount}' && find . -mindepth 1; exit $rc")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    res = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", "sh", "-c",
                          script], capture_output=True, text=True, timeout=timeout, env=env)
    assert res.returncode not in (98, 99), res.stderr
    out, _, listing = res.stdout.partition(LISTING)
    res.stdout = out
    return res, sorted(line[2:] for line in listing.split() if line.startswith("./"))
