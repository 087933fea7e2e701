"""invopt.outputs through the API: output checks, atomic files and folders, stale cleanup.

(The same through the command line, on real full and read-only file systems:
tests/test_cli_outputs.py.)"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from invopt.errors import OutputError
from invopt.outputs import atomic_folder, atomic_write, check_file, check_folder, clean_stale


def test_check_file_refuses_inputs_folders_and_special_files(tmp_path):
    src = tmp_path / "in.parquet"
    src.write_bytes(b"data")
    (tmp_path / "link").symlink_to(src)
    with pytest.raises(OutputError, match=r"is the input .*in.parquet \(through a link"):
        check_file(tmp_path / "link", inputs=[src])
    with pytest.raises(OutputError, match=r"--log out .* is the input"):
        check_file(src, inputs=[None, src], flag="--log out")
    with pytest.raises(OutputError, match="is an existing folder; give a file path"):
        check_file(tmp_path)
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(OutputError, match=r"is a FIFO \(named pipe\); give the path of a "
                                          "regular file"):
        check_file(tmp_path / "fifo")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        check_file(src / "x.parquet")
    assert check_file(tmp_path / "new" / "deeper" / "x.parquet") == tmp_path / "new" / \
        "deeper" / "x.parquet"
    assert not (tmp_path / "new").exists()  # checked, not created
    assert src.read_bytes() == b"data"


def test_check_folder_refuses_files_inputs_and_foreign_content(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match="is an existing file; give a folder path"):
        check_folder(f)
    d = tmp_path / "d"
    d.mkdir()
    (d / "log.parquet").write_text("x")
    with pytest.raises(OutputError, match=r"holds the input .*log.parquet; the folder is "
                                          "replaced as a whole"):
        check_folder(d, inputs=[d / "log.parquet"], owned=("report.html",))
    with pytest.raises(OutputError, match=r"holds files this command did not write "
                                          r"\(log.parquet\)"):
        check_folder(d, owned=("report.html",))
    assert check_folder(d, owned=None) == d  # written into, not replaced: fine


def test_atomic_write_turns_a_full_disk_into_one_line_and_leaves_nothing(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")

    def full(tmp: str) -> None:  # what a full disk does to the writer half-way
        Path(tmp).write_bytes(b"partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), tmp)

    with pytest.raises(OutputError, match=r"out.json: cannot write: No space left on device "
                                          r"\[Errno 28\]; free space on that disk") as exc:
        atomic_write(target, full)
    assert isinstance(exc.value, OSError) and exc.value.path == str(target)
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == [
        "out.json"]


def test_stale_temporary_files_of_dead_writers_are_removed(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    live = str(os.getppid())
    stale_file = tmp_path / f".out.json.{dead}.abc_12.tmp"
    stale_dir = tmp_path / f".score.{dead}.xyz_9.tmpdir"
    kept = tmp_path / f".out.json.{live}.abc_12.tmp"
    for p in (stale_file, kept):
        p.write_text("x")
    stale_dir.mkdir()
    (stale_dir / "report.html").write_text("x")
    other = tmp_path / ".out.json.notapid.tmp"
    other.write_text("x")
    atomic_write(tmp_path / "out.json", lambda tmp: Path(tmp).write_text("new"))
    assert not stale_file.exists() and kept.exists() and other.exists()
    assert clean_stale(tmp_path / "score") == [stale_dir] and not stale_dir.exists()


def test_atomic_folder_swaps_whole_folders(tmp_path):
    out = tmp_path / "score"
    with atomic_folder(out) as tmp:
        (tmp / "a.txt").write_text("1")
    assert (out / "a.txt").read_text() == "1"
    with pytest.raises(RuntimeError, match="boom"), atomic_folder(out) as tmp:
        (tmp / "a.txt").write_text("2")
        raise RuntimeError("boom")
    assert (out / "a.txt").read_text() == "1" and len(list(tmp_path.iterdir())) == 1
    with atomic_folder(out) as tmp:
        (tmp / "b.txt").write_text("3")
    assert sorted(p.name for p in out.iterdir()) == ["b.txt"]
    assert len(list(tmp_path.iterdir())) == 1  # the replaced folder is gone


def test_invopt_io_atomic_write_is_the_one_writer_and_returns_the_given_path(tmp_path):
    import ast

    import invopt.io

    assert invopt.io.atomic_write is atomic_write
    out = tmp_path / "sub" / "x.txt"
    assert invopt.io.atomic_write(out, lambda tmp: Path(tmp).write_text("a")) == out
    assert out.read_text() == "a"
    # no other module defines an atomic writer of its own
    root = Path(__file__).resolve().parents[2]
    defs = []
    for package in ("invopt", "controllers", "reports", "bench"):
        for path in (root / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef) and "atomic_write" in node.name:
                    defs.append(f"{path.relative_to(root)}:{node.name}")
    assert defs == ["invopt/outputs.py:atomic_write"]
