"""Numba compilation of the toolkit's small numeric kernels, cached once per machine.

:func:`compiled` is ``numba.njit(cache=True, nogil=True)`` with the on-disk cache in the
user's cache directory (:func:`cache_dir`: ``$XDG_CACHE_HOME/invopt/numba``, by default
``~/.cache/invopt/numba``; ``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows),
one folder per module, validated by the content hash of the module's source. So a
kernel compiles once per machine and invopt version, not once per checkout (Numba's
default is the ``__pycache__`` folder beside the source, keyed by the file's path), and
nothing is written into the checkout. ``NUMBA_CACHE_DIR`` set by the user takes
precedence (Numba's own locator).

Where no cache directory is writable (a read-only install with no writable home, e.g.
some containers), Numba refuses to decorate ("cannot cache function ...: no locator
available"): the kernel is then compiled without the on-disk cache, once per process (a
few seconds), with a warning saying how to restore the cache (``NUMBA_CACHE_DIR``).

On a machine's first run every kernel compiles in the process that first calls it, one
after another (some 4 s for the locomotion stack). :func:`compile_in_background` starts a
process that compiles a module's kernels into the cache while this one goes on with other
work (imports, other kernels); :func:`wait_for_background` then waits for it before the
first call, which loads the kernel from the cache instead of compiling it again. When the
cache already holds the kernels, or there is no cache, nothing is started.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

__all__ = ["cache_dir", "compile_in_background", "compiled", "is_cached",
           "missing_on_disk", "wait_for_background"]

#: Background compilations of this process: name -> (the starting process's id, process).
_BACKGROUND: dict[str, tuple[int, subprocess.Popen]] = {}

_PACKAGES = ("invopt.", "controllers.", "reports.")


def cache_dir() -> Path:
    """The folder of invopt's compiled kernels (module docstring)."""
    if sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    elif os.name == "nt":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "invopt" / "numba"


def _install_locator() -> None:
    """Put :class:`ModuleCacheLocator` first among Numba's cache locators (once)."""
    from numba.core import caching

    locators = caching.CacheImpl._locator_classes
    if any(getattr(c, "_invopt", False) for c in locators):
        return
    base = (getattr(caching, "_SourceFileBackedLocatorMixin", None),
            getattr(caching, "_CacheLocator", None))
    if None in base:  # another Numba: its default locators apply
        return

    class ModuleCacheLocator(*base):  # type: ignore[misc]
        """Kernels of invopt's packages cached in :func:`cache_dir`, one folder per module
        (the source stamp is the content hash, Numba's default)."""

        _invopt = True

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(cache_dir() / py_func.__module__)

        def get_cache_path(self) -> str:
            return self._cache_path

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if os.environ.get("NUMBA_CACHE_DIR") or not (
                    f"{py_func.__module__}.".startswith(_PACKAGES) and os.path.exists(py_file)):
                return None
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:  # not writable: the next locator (or none)
                return None
            return self

    locators.insert(0, ModuleCacheLocator)


def compiled(fn: Callable[..., Any]) -> Any:
    """``fn`` compiled by Numba in nopython mode, releasing the GIL, cached when possible."""
    from numba import njit

    _install_locator()
    try:
        return njit(cache=True, nogil=True)(fn)
    except RuntimeError as exc:
        if "cannot cache" not in str(exc):
            raise
        warnings.warn(
            f"Numba cannot cache {fn.__module__}.{fn.__qualname__} (no writable cache "
            "directory): it is compiled again in every process; set NUMBA_CACHE_DIR to a "
            "writable directory to cache it", RuntimeWarning, stacklevel=2)
        return njit(cache=False, nogil=True)(fn)


def is_cached(kernel: Any) -> bool:
    """Whether Numba's on-disk cache holds a compiled version of ``kernel`` (a
    :func:`compiled` function) that matches its current source (the cache's index and
    source stamp, read as Numba reads them); False where it is not cached at all."""
    try:
        return bool(kernel._cache._cache_file._load_index())
    except (AttributeError, OSError, EOFError, ValueError, TypeError):
        return False


def _cacheable(kernel: Any) -> bool:
    return type(getattr(kernel, "_cache", None)).__name__ == "FunctionCache"


def missing_on_disk(module: str, qualname: str) -> bool:
    """Whether invopt's cache directory (:func:`cache_dir`) certainly holds no compiled
    version of kernel ``module.qualname``: no index file for it, in a writable cache
    directory that Numba uses (no ``NUMBA_CACHE_DIR``). A check by file name, without
    importing Numba; False when unsure (then :func:`is_cached` decides)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    folder = cache_dir() / module
    stem = module.rsplit(".", 1)[-1]
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if not os.access(folder, os.W_OK):
            return False
        return not any(folder.glob(f"{stem}.{qualname}-*.{tag}.nbi"))
    except OSError:
        return False


def compile_in_background(name: str, module: str, kernels: Sequence[Any]) -> bool:
    """Start ``python -m module``, which compiles ``kernels`` into the on-disk cache, beside
    this process; return whether it was started.

    Nothing is started when every kernel is compiled in this process or cached already
    (the first is checked first: no cache index is read again), when one cannot be cached (no
    writable cache directory: a background compilation would be lost), on a single core
    (it would only take turns with this process), or when ``name`` was started before by
    this process. :func:`wait_for_background` ``(name)`` waits for it. With no
    ``kernels`` (the caller knows from :func:`missing_on_disk` that they are not cached,
    before importing Numba) only the last two conditions apply.
    The process inherits the environment (so the same cache directory); its output is
    discarded, and if it fails the kernels compile in this process as without it.
    """
    from invopt.parallel import spare_cores

    if name in _BACKGROUND or not all(_cacheable(k) for k in kernels) or not spare_cores():
        return False
    if kernels and all(getattr(k, "signatures", None) or is_cached(k) for k in kernels):
        return False  # compiled in this process already, or in the cache
    proc = subprocess.Popen([sys.executable, "-m", module], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _BACKGROUND[name] = (os.getpid(), proc)
    return True


def wait_for_background(name: str, timeout: float = 120.0) -> None:
    """Wait (at most ``timeout`` s) for the background compilation ``name`` of this process,
    if one runs; past the timeout it is stopped (the caller then compiles the kernels
    itself). A process forked from the one that started it does not wait for it."""
    started = _BACKGROUND.pop(name, None)
    if started is None or started[0] != os.getpid():
        return
    proc = started[1]
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
