"""Reward structures: which quadratic rewards an inverse fit may choose from.

The reward of theory.md eq. (3),

.. math::

    r(x, F) = -(x - x_d)^T H_X (x - x_d) - F^T H_F F ,
    \\qquad H_X \\succeq 0, \\; H_F \\succ 0 ,

is parameterised linearly by named terms: :math:`H_X = \\sum_j \\theta_j E_j`,
:math:`H_F = \\sum_k \\theta_k E_k` with fixed symmetric basis matrices in the
*reported* coordinates (for the single rigid body: roll, pitch, yaw, x, y, z,
wx, wy, wz, vx, vy, vz; see :mod:`invopt.models`). There is never a state-force
cross term (allowing one makes every stabilising gain optimal, Kreindler and
Jameson 1972).

Structures
----------
``diagonal`` (default)
    One weight per label of each group, tied across the group's copies (e.g. the
    force weights ``fx, fy, fz`` shared by the four feet).
``block``
    A full symmetric block per group (entries ``group[a,b]``), tied across copies.
``full``
    Every entry of the full symmetric :math:`H_X` and :math:`H_F`
    (:math:`n(n+1)/2 + m(m+1)/2` terms).

Normalisation (the reward is only defined up to scale): weights are scaled so
that :math:`\\mathrm{trace}\\,H_F = m`, i.e. the mean force weight is 1.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Literal

import numpy as np

from invopt.errors import ShapeError, UnknownNameError

__all__ = ["STRUCTURES", "Group", "RewardStructure", "make_structure"]

STRUCTURES = ("diagonal", "block", "full")
Structure = Literal["diagonal", "block", "full"]


@dataclasses.dataclass(frozen=True)
class Group:
    """Named group of coordinates.

    Attributes
    ----------
    name : str
        Group name (used in ``block`` term names).
    copies : tuple of tuple of int
        Index tuples, one per copy, each of length ``len(labels)``; weights are
        shared by the copies (e.g. the four feet's x, y, z force components).
    labels : tuple of str
        Name of each coordinate in a copy.
    """

    name: str
    copies: tuple[tuple[int, ...], ...]
    labels: tuple[str, ...]


@dataclasses.dataclass(frozen=True, eq=False)
class RewardStructure:
    """A linear parameterisation of :math:`(H_X, H_F)` with named terms.

    Attributes
    ----------
    kind : str
        ``diagonal``, ``block`` or ``full``.
    state_terms, force_terms : tuple of str
        Term names, in parameter order (state terms first).
    state_basis : ndarray (p_X, n, n)
        Basis of :math:`H_X` in reported coordinates.
    force_basis : ndarray (p_F, m, m)
        Basis of :math:`H_F`.
    blocks : tuple of ndarray
        Symmetric blocks of the weight matrices, each a (k, k) array of parameter
        indices (1 x 1 per term for the diagonal structure): a block is
        :math:`\\succeq 0` for every reward of the class.
    """

    kind: str
    state_terms: tuple[str, ...]
    force_terms: tuple[str, ...]
    state_basis: np.ndarray
    force_basis: np.ndarray
    force_kind: str = ""
    blocks: tuple[np.ndarray, ...] = ()

    def __post_init__(self) -> None:
        if not self.force_kind:
            object.__setattr__(self, "force_kind", self.kind)

    @property
    def n(self) -> int:
        """State dimension."""
        return self.state_basis.shape[1]

    @property
    def m(self) -> int:
        """Force dimension."""
        return self.force_basis.shape[1]

    @property
    def terms(self) -> tuple[str, ...]:
        """All term names, state terms first."""
        return self.state_terms + self.force_terms

    @property
    def n_params(self) -> int:
        """Number of weights."""
        return len(self.terms)

    @property
    def nonnegative(self) -> bool:
        """True when every basis matrix is PSD with disjoint support, so that
        :math:`\\theta \\ge 0` is equivalent to the PSD cones (the diagonal case)."""
        return self.kind == "diagonal" and self.force_kind == "diagonal"

    @property
    def normalisation(self) -> str:
        """The normalisation, as stated in every output."""
        return (
            f"weights scaled so that trace(H_F) = {self.m}, the number of force components "
            "(mean force weight 1); state weights in the reported coordinates (SI units), "
            "all ratios to it"
        )

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split a parameter vector into its state and force parts."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.n_params,):
            raise ShapeError(
                f"expected ({self.n_params},), found {theta.shape} for the weight vector theta"
            )
        p = len(self.state_terms)
        return theta[:p], theta[p:]

    def H_X(self, theta: np.ndarray) -> np.ndarray:
        """:math:`H_X = \\sum_j \\theta_j E_j` (reported coordinates)."""
        return np.tensordot(self.split(theta)[0], self.state_basis, axes=1)

    def H_F(self, theta: np.ndarray) -> np.ndarray:
        """:math:`H_F = \\sum_k \\theta_k E_k`."""
        return np.tensordot(self.split(theta)[1], self.force_basis, axes=1)

    def normalise(self, theta: np.ndarray) -> np.ndarray:
        """Scale ``theta`` so that :math:`\\mathrm{trace}\\,H_F = m`."""
        tr = np.trace(self.H_F(theta))
        if not tr > 0:
            raise ShapeError(f"trace(H_F) = {tr} is not positive; cannot normalise the weights")
        return np.asarray(theta, dtype=float) * (self.m / tr)

    def theta_from(self, H_X: np.ndarray, H_F: np.ndarray) -> np.ndarray:
        """Least-squares parameters of given matrices (exact when they fit the structure)."""
        basis = [self.state_basis, self.force_basis]
        out = []
        for name, H, E in zip(("H_X", "H_F"), (H_X, H_F), basis, strict=True):
            H = np.asarray(H, dtype=float)
            if H.shape != E.shape[1:]:
                raise ShapeError(f"expected {E.shape[1:]}, found {H.shape} for {name}")
            out.append(np.linalg.lstsq(E.reshape(len(E), -1).T, H.ravel(), rcond=None)[0])
        return np.concatenate(out)

    def as_dict(self, theta: np.ndarray) -> dict[str, float]:
        """Term name -> value."""
        return {k: float(v) for k, v in zip(self.terms, theta, strict=True)}


def _sym(n: int, i: int, j: int) -> np.ndarray:
    E = np.zeros((n, n))
    E[i, j] = E[j, i] = 1.0
    return E


def _side(kind: str, names: Sequence[str], groups: Sequence[Group]):
    """Terms, basis matrices and blocks (k x k arrays of term indices: one symmetric
    block per group for ``block``, one for ``full``, 1 x 1 per term for ``diagonal``)."""
    n = len(names)
    terms: list[str] = []
    basis: list[np.ndarray] = []
    blocks: list[np.ndarray] = []
    if kind == "full":
        idx = np.zeros((n, n), dtype=int)
        for i in range(n):
            for j in range(i, n):
                idx[i, j] = idx[j, i] = len(terms)
                terms.append(names[i] if i == j else f"{names[i]}*{names[j]}")
                basis.append(_sym(n, i, j))
        return terms, basis, [idx]
    covered: set[int] = set()
    for g in groups:
        k = len(g.labels)
        for copy in g.copies:
            if len(copy) != k or any(not 0 <= c < n for c in copy):
                raise ShapeError(f"group {g.name!r}: copy {copy} must hold {k} indices in [0, {n})")
            covered.update(copy)
        pairs = (
            [(a, a) for a in range(k)]
            if kind == "diagonal"
            else [(a, b) for a in range(k) for b in range(a, k)]
        )
        idx = np.zeros((k, k), dtype=int)
        for a, b in pairs:
            E = sum(_sym(n, c[a], c[b]) for c in g.copies)
            idx[a, b] = idx[b, a] = len(terms)
            if kind == "diagonal":
                blocks.append(np.array([[len(terms)]]))
            terms.append(
                g.labels[a] if kind == "diagonal" else f"{g.name}[{g.labels[a]},{g.labels[b]}]"
            )
            basis.append(E)
        if kind != "diagonal":
            blocks.append(idx)
    if covered != set(range(n)):
        missing = sorted(set(range(n)) - covered)
        raise ShapeError(
            f"groups leave coordinates {[names[i] for i in missing]} without a weight; "
            "add them to a group"
        )
    return terms, basis, blocks


def make_structure(
    kind: str,
    state_names: Sequence[str],
    force_names: Sequence[str],
    state_groups: Sequence[Group] | None = None,
    force_groups: Sequence[Group] | None = None,
    force_kind: str | None = None,
) -> RewardStructure:
    """Build a :class:`RewardStructure`.

    Parameters
    ----------
    kind : {"diagonal", "block", "full"}
        Structure.
    state_names, force_names : sequence of str
        Reported coordinate names (length n and m).
    state_groups, force_groups : sequence of Group, optional
        Groups (default: one group holding every coordinate, untied; for
        ``diagonal`` that is one weight per coordinate).
    force_kind : str, optional
        Structure of :math:`H_F` when it differs from ``kind`` (the SRB's ``full``
        uses a full 3x3 force block shared by the feet: ``block``).

    Raises
    ------
    UnknownNameError
        For an unknown ``kind``.
    """
    force_kind = kind if force_kind is None else force_kind
    for k in (kind, force_kind):
        if k not in STRUCTURES:
            raise UnknownNameError("reward structure", k, STRUCTURES)
    sg = state_groups or [Group("x", (tuple(range(len(state_names))),), tuple(state_names))]
    fg = force_groups or [Group("F", (tuple(range(len(force_names))),), tuple(force_names))]
    st, sb, sblk = _side(kind, state_names, sg)
    ft, fb, fblk = _side(force_kind, force_names, fg)
    blocks = tuple(sblk) + tuple(b + len(st) for b in fblk)
    return RewardStructure(
        kind, tuple(st), tuple(ft), np.array(sb), np.array(fb), force_kind, blocks
    )
