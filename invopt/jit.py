"""Numba compilation of the toolkit's small numeric kernels, cached on disk when possible.

:func:`compiled` is ``numba.njit(cache=True, nogil=True)``, except where Numba finds no
writable cache directory (a read-only install with no writable home, e.g. some
containers): Numba then refuses to decorate ("cannot cache function ...: no locator
available"), and the kernel is compiled without the on-disk cache instead, once per
process (a few seconds), with a warning saying how to restore the cache
(``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

__all__ = ["compiled"]


def compiled(fn: Callable[..., Any]) -> Any:
    """``fn`` compiled by Numba in nopython mode, releasing the GIL, cached when possible."""
    from numba import njit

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
