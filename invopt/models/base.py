"""What the reduced models share: the linear model they linearise to, the log column
prefixes of the controllers' extras, and a batch's columns as rows (:class:`_Block`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from invopt.errors import LogSchemaError, ShapeError
from invopt.rewards import Group

if TYPE_CHECKING:  # pandas loads on first use: the fit path streams Arrow batches
    pass

__all__ = ["CONTACT_PLAN_PREFIX", "FORCE_AXES", "MPC_PREFIX", "REF_PREFIX", "LinearModel"]

FORCE_AXES = ("fx", "fy", "fz")
CONTACT_PLAN_PREFIX = "ctrl.contact_plan."  # + foot: the controller's planned stance (0/1)
MPC_PREFIX = "ctrl.mpc."  # convex-MPC solve inputs: x0.<s>, r.<foot>.<a>, contact.0.<foot>, ...
REF_PREFIX = "ctrl.mpc.ref.0."  # + MPC_STATE_NAMES: the MPC's first-step reference (world, SI)


@dataclasses.dataclass(frozen=True, eq=False)
class LinearModel:
    """A linear model :math:`\\dot x = A x + B F` with reported coordinates :math:`z = T x`.

    Attributes
    ----------
    A, B : ndarray (n, n), (n, m)
    T : ndarray (n, n)
        Reported coordinates; a reported weight :math:`W` is :math:`T^T W T` here.
    state_names, force_names : tuple of str
        Reported coordinate names.
    state_groups, force_groups : tuple of Group
        Default groups for the reward structures.
    name : str
        ``srb``, ``joint`` or ``linear``.
    """

    A: np.ndarray
    B: np.ndarray
    T: np.ndarray
    state_names: tuple[str, ...]
    force_names: tuple[str, ...]
    state_groups: tuple[Group, ...] = ()
    force_groups: tuple[Group, ...] = ()
    name: str = "linear"

    def __post_init__(self) -> None:
        n, m = len(self.state_names), len(self.force_names)
        for label, M, shape in (
            ("A", self.A, (n, n)),
            ("B", self.B, (n, m)),
            ("T", self.T, (n, n)),
        ):
            if np.shape(M) != shape:
                raise ShapeError(f"expected {shape}, found {np.shape(M)} for {label}")

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Force dimension."""
        return self.B.shape[1]


def _cols(frame, cols: Sequence[str]) -> np.ndarray:
    """The columns ``cols`` of a batch as rows, shape (len(cols), N), float64, C order."""
    missing = [c for c in cols if c not in frame.columns]
    if missing:
        raise LogSchemaError(
            f"log has no column {missing[0]!r}, needed by the model", column=missing[0]
        )
    rows = getattr(frame, "rows", None)
    if rows is not None:  # a decoded Parquet batch (invopt.streaming): already one row per column
        return rows(cols)
    return np.ascontiguousarray(frame[list(cols)].to_numpy(dtype=float).T)


class _Block:
    """The needed columns of a batch as one float64 array of rows (one row per
    column, so every quantity below is a contiguous vector over the batch),
    sliced by column name: a run of adjacent columns is a view, not a copy."""

    def __init__(self, frame, cols: Sequence[str]) -> None:
        self.arr = _cols(frame, cols)
        self.idx = {c: i for i, c in enumerate(cols)}

    def __call__(self, names: Sequence[str]) -> np.ndarray:
        i = [self.idx[c] for c in names]
        if i == list(range(i[0], i[0] + len(i))):
            return self.arr[i[0] : i[0] + len(i)]
        return self.arr[i]
