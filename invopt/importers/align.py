"""Time alignment of streams sampled at different rates onto one time base.

Two methods, both stated in the log's metadata (``extra.import.align``):

``previous`` (zero-order hold, the default)
    :math:`y(t_k) = x(s_j)` with :math:`j = \\max\\{j : s_j \\le t_k\\}`: the
    newest sample not later than :math:`t_k`, which is what a controller saw.
``linear``
    :math:`y(t_k) = x_j + (x_{j+1} - x_j)(t_k - s_j)/(s_{j+1} - s_j)` for
    :math:`s_j \\le t_k \\le s_{j+1}`; quaternions are interpolated component-wise
    and renormalised (nlerp) after a sign fix so neighbours lie in one hemisphere.

The time base (one stream's stamps) is cut to the span where every stream has a
sample: :math:`[\\max_i s^i_0, \\min_i s^i_{end}]` for ``linear`` and
:math:`[\\max_i s^i_0, \\infty)` for ``previous``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from invopt.errors import ImportFormatError

__all__ = ["METHODS", "align", "common_span"]

METHODS = ("previous", "linear")
Method = Literal["previous", "linear"]


def common_span(
    t_base: np.ndarray, streams: Sequence[np.ndarray], method: Method, file: str | Path
) -> np.ndarray:
    """Boolean mask of the base stamps inside the span every stream covers.

    Raises
    ------
    ImportFormatError
        If the streams do not overlap the time base at all.
    """
    lo = max(float(s[0]) for s in streams) if streams else -np.inf
    hi = min(float(s[-1]) for s in streams) if streams and method == "linear" else np.inf
    mask = (t_base >= lo) & (t_base <= hi)
    if not mask.any():
        raise ImportFormatError(
            f"{file}: the streams do not overlap in time (time base {t_base[0]:.6f} .. "
            f"{t_base[-1]:.6f} s, others from {lo:.6f} to {hi:.6f} s); check the topics or "
            "channels chosen in the mapping file"
        )
    return mask


def align(
    t_base: np.ndarray,
    t_src: np.ndarray,
    values: np.ndarray,
    method: Method = "previous",
    quaternion: bool = False,
) -> np.ndarray:
    """Resample ``values`` (stamped ``t_src``, rows) at the stamps ``t_base``.

    Parameters
    ----------
    t_base : (N,) array
        Target stamps, s, inside the span of ``t_src`` (see :func:`common_span`).
    t_src : (M,) array
        Source stamps, s, non-decreasing.
    values : (M, ...) array
        Source samples.
    method : {"previous", "linear"}
        See the module docstring.
    quaternion : bool
        Rows are unit quaternions: nlerp with hemisphere fix (``linear`` only).

    Returns
    -------
    (N, ...) array
    """
    if method not in METHODS:
        raise ImportFormatError(
            f"unknown alignment method {method!r}; use one of {', '.join(METHODS)}"
        )
    if len(t_src) == len(t_base) and np.array_equal(t_src, t_base):
        return values
    j = np.clip(np.searchsorted(t_src, t_base, side="right") - 1, 0, len(t_src) - 1)
    if method == "previous" or len(t_src) == 1:
        return values[j]
    j = np.minimum(j, len(t_src) - 2)
    span = t_src[j + 1] - t_src[j]
    w = np.where(span > 0, (t_base - t_src[j]) / np.where(span > 0, span, 1.0), 0.0)
    a, b = values[j], values[j + 1]
    if quaternion:
        b = np.where((np.sum(a * b, axis=1) < 0)[:, None], -b, b)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    out = a + (b - a) * w
    if quaternion:
        out = out / np.linalg.norm(out, axis=1, keepdims=True)
    return out
