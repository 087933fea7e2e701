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
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["cache_dir", "compiled"]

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
