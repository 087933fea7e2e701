"""Output paths: checked before the work, written all-or-nothing, never over an input.

Every command that writes checks its output paths first (:func:`check_file`,
:func:`check_folder`), so that a path it cannot write fails in a second with one line,
not after the computation:

- an output that resolves to one of the command's inputs (also through a symlink or a
  hard link) is refused: writing it would destroy the input;
- an existing folder given as a file, an existing file given as a folder, or anything
  that is not a regular file (a device node, a FIFO, a socket) is refused;
- the folder that would hold the output is probed by writing a small temporary file in
  it: a read-only folder or file system, a missing permission or a full disk shows here.

Files are written by :func:`atomic_write` (a temporary sibling, then a rename) and
folders by :func:`atomic_folder` (a temporary sibling folder, then an exchange of the
two names), so a killed run leaves the previous output whole. The temporary names carry
the writer's process id; a later write of the same output removes those of processes
that no longer run (:func:`clean_stale`). An :class:`OSError` while writing becomes an
:class:`~invopt.errors.OutputError` naming the path, the cause and a fix.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from invopt.errors import OutputError

__all__ = ["atomic_folder", "atomic_write", "check_file", "check_folder", "clean_stale"]

PathLike = str | os.PathLike
_PROBE_BYTES = 4096
_FIXES = {
    errno.ENOSPC: "free space on that disk or choose another output path",
    errno.EDQUOT: "free space (disk quota exceeded) or choose another output path",
    errno.EROFS: "the file system is read-only: choose an output path on a writable disk",
    errno.EACCES: "you lack write permission there: choose a folder you can write",
    errno.EPERM: "the operation is not permitted there: choose a folder you can write",
    errno.ENOTDIR: "a component of the path is a file, not a folder: fix the path",
    errno.EISDIR: "it is a folder: give a file path",
    errno.ENAMETOOLONG: "shorten the path",
    errno.EFBIG: "the file exceeds the file-size limit (ulimit -f): raise it or write less",
}


def _fix(exc: OSError) -> str:
    return _FIXES.get(exc.errno or 0, "check the path and the disk")


def output_error(path: PathLike, exc: OSError, flag: str = "--out") -> OutputError:
    """One-line :class:`OutputError` of an ``OSError`` raised writing ``path``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    code = f" [Errno {exc.errno}]" if exc.errno else ""
    err = OutputError(f"{flag} {os.fspath(path)}: cannot write: {reason}{code}; {_fix(exc)}",
                      path=os.fspath(path))
    err.errno, err.strerror, err.filename = exc.errno, exc.strerror, os.fspath(path)
    return err


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _same(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name the same file (through symlinks and hard links)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _inside(path: Path, folder: Path) -> bool:
    real, top = os.path.realpath(path), os.path.realpath(folder)
    return real == top or real.startswith(top.rstrip(os.sep) + os.sep)


def _existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest existing ancestor (the folder a write would create from)."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe(folder: Path, target: Path, flag: str) -> None:
    """Write and remove a small file in ``folder``: raises :class:`OutputError` on a
    read-only or full disk or a missing permission."""
    if not folder.is_dir():
        raise OutputError(f"{flag} {target}: {folder} is a file, not a folder; fix the path",
                          path=str(target))
    fd = None
    name = None
    try:
        fd, name = tempfile.mkstemp(prefix=f".invopt-probe.{os.getpid()}.", dir=folder)
        os.write(fd, b"\0" * _PROBE_BYTES)
        os.fsync(fd)
    except OSError as exc:
        raise output_error(target, exc, flag) from None
    finally:
        if fd is not None:
            os.close(fd)
        if name is not None:
            with contextlib.suppress(OSError):
                os.unlink(name)


def _check_inputs(out: Path, inputs: Iterable[PathLike | None], flag: str) -> None:
    for given in inputs:
        if given is None:
            continue
        src = Path(given)
        if src.exists() and _same(out, src):
            raise OutputError(
                f"{flag} {out} is the input {src}"
                + ("" if os.path.realpath(out) == os.path.abspath(out) else
                   f" (through a link: both are {os.path.realpath(src)})")
                + "; writing it would destroy the input: choose another output path",
                path=str(out))


def check_file(out: PathLike, inputs: Iterable[PathLike | None] = (),
               flag: str = "--out") -> Path:
    """Check that ``out`` can be written as a file without harm, before the work.

    Parameters
    ----------
    out : path
        The output file.
    inputs : iterable of paths
        The command's input files (``None`` entries are skipped).
    flag : str
        The option named in messages.

    Returns
    -------
    pathlib.Path
        ``out`` resolved through symlinks (where the data will go).

    Raises
    ------
    OutputError
        If ``out`` is an input, an existing folder or not a regular file, or its folder
        cannot be written (read-only, no permission, full).
    """
    path = Path(out)
    _check_inputs(path, inputs, flag)
    real = Path(os.path.realpath(path))
    if real.exists() or real.is_symlink():
        mode = os.stat(real).st_mode if real.exists() else 0
        if stat.S_ISDIR(mode):
            raise OutputError(f"{flag} {path} is an existing folder; give a file path such as "
                              f"{path / 'out'}{path.suffix or ''}", path=str(path))
        if real.exists() and not stat.S_ISREG(mode):
            raise OutputError(f"{flag} {path} is {_kind(mode)}; give the path of a regular "
                              "file", path=str(path))
    _probe(_existing_ancestor(real.parent), path, flag)
    return real


def check_folder(out: PathLike, inputs: Iterable[PathLike | None] = (), flag: str = "--out",
                 owned: Iterable[str] | None = ()) -> Path:
    """Check that ``out`` can be (re)written as a whole folder, before the work.

    Parameters
    ----------
    out : path
        The output folder (created, or replaced as a whole by :func:`atomic_folder`).
    inputs : iterable of paths
        The command's inputs: none may be ``out`` or lie inside it.
    flag : str
        The option named in messages.
    owned : iterable of str or None
        File names the command writes there: an existing folder holding anything else is
        refused (replacing the folder would delete it). ``None``: the command writes files
        into the folder without replacing it (anything else there is kept).

    Returns
    -------
    pathlib.Path
        ``out`` resolved through symlinks.

    Raises
    ------
    OutputError
        If ``out`` is an existing file, holds an input or files the command did not
        write, or its parent folder cannot be written.
    """
    path = Path(out)
    real = Path(os.path.realpath(path))
    for given in inputs if owned is not None else ():
        if given is not None and Path(given).exists() and _inside(Path(given), real):
            raise OutputError(f"{flag} {path} holds the input {given}; the folder is replaced "
                              "as a whole: choose another output folder", path=str(path))
    if real.exists():
        mode = os.stat(real).st_mode
        if not stat.S_ISDIR(mode):
            what = "an existing file" if stat.S_ISREG(mode) else _kind(mode)
            raise OutputError(f"{flag} {path} is {what}; give a folder path (it is created)",
                              path=str(path))
        allowed = set(owned or ())
        foreign = [] if owned is None else sorted(
            p.name for p in real.iterdir() if p.name not in allowed)
        if foreign:
            listed = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5 else "")
            raise OutputError(f"{flag} {path} holds files this command did not write ({listed}); "
                              "the folder is replaced as a whole: choose a new or empty folder",
                              path=str(path))
    _probe(_existing_ancestor(real.parent), path, flag)
    return real


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (where that cannot be asked safely, assume it does:
    on Windows ``os.kill`` would terminate it)."""
    if pid == os.getpid() or os.name == "nt":
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def clean_stale(path: PathLike) -> list[Path]:
    """Remove the temporary siblings of ``path`` left by writers that no longer run.

    Temporary names are ``.<name>.<pid>.<random>.tmp`` (files) and
    ``.<name>.<pid>.<random>.tmpdir`` (folders; ``.old.tmpdir``: a replaced folder being
    removed). Returns what was removed.
    """
    path = Path(path)
    pattern = re.compile(r"\." + re.escape(path.name) + r"\.(\d+)\.[a-z0-9_]+(\.old)?\.tmp(dir)?$")
    removed = []
    try:
        siblings = list(path.parent.iterdir())
    except OSError:
        return removed
    for p in siblings:
        m = pattern.match(p.name)
        if m is None or _alive(int(m.group(1))):
            continue
        with contextlib.suppress(OSError):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p)
    return removed


def atomic_write(path: PathLike, write: Callable[[str], object], flag: str = "--out") -> Path:
    """Call ``write(tmp_path)`` then rename ``tmp_path`` over ``path``; return ``path``.

    The one atomic writer of the toolkit (public as :func:`invopt.io.atomic_write`).

    ``path`` is resolved through symlinks first (the link's target is replaced, not the
    link). The file appears complete or not at all; stale temporary files of killed
    writers are removed first (:func:`clean_stale`).

    Raises
    ------
    OutputError
        On an :class:`OSError` of the file system (full disk, read-only, permission).
    """
    given = Path(path)
    path = Path(os.path.realpath(path))
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        clean_stale(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp",
                                   dir=path.parent)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise output_error(path, exc, flag) from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return given


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap the names ``a`` and ``b`` in one step (Linux ``renameat2``); ``False`` where the
    system or file system cannot."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


@contextlib.contextmanager
def atomic_folder(path: PathLike, flag: str = "--out") -> Iterator[Path]:
    """Yield a temporary sibling folder of ``path``; on success it replaces ``path``.

    Everything written into the yielded folder appears at ``path`` at once: a new folder
    is renamed into place; an existing one is exchanged with it in one step
    (``renameat2(RENAME_EXCHANGE)``; elsewhere two renames) and then removed. On an
    error the temporary folder is removed and ``path`` is left as it was.

    Raises
    ------
    OutputError
        On an :class:`OSError` of the file system.
    """
    path = Path(os.path.realpath(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        clean_stale(path)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmpdir",
                                    dir=path.parent))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
    except OSError as exc:
        raise output_error(path, exc, flag) from None
    try:
        yield tmp
        _swap_into_place(tmp, path)
    except OSError as exc:
        raise output_error(path, exc, flag) from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _swap_into_place(tmp: Path, path: Path) -> None:
    for p in tmp.iterdir():
        if p.is_file():
            with open(p, "rb") as fh:
                os.fsync(fh.fileno())
    if not path.exists():
        os.rename(tmp, path)
        return
    if _exchange(tmp, path):
        return  # tmp now holds the old folder: removed by the caller
    old = tmp.with_name(tmp.name.replace(".tmpdir", ".old.tmpdir"))
    os.rename(path, old)
    os.rename(tmp, path)
    shutil.rmtree(old, ignore_errors=True)
