"""The inputs and outputs of an inverse-LQR fit (:func:`invopt.inverse.pipeline.solve`) and
the bounds every reward of a class obeys."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from invopt.inverse import profile as prof_mod
from invopt.models import LinearModel
from invopt.rewards import RewardStructure

__all__ = ["Problem", "Solution", "class_bounds", "kappa_bounds", "lower_bounds", "norm_of"]


def kappa_bounds(tau_bounds: tuple[float, float]) -> tuple[float, float]:
    """:math:`\\kappa = 1/\\tau` bounds of ``tau_bounds`` (0 for an infinite upper tau)."""
    lo, hi = float(tau_bounds[0]), float(tau_bounds[1])
    return (0.0 if math.isinf(hi) else 1.0 / hi, 1.0 / lo)


@dataclasses.dataclass(eq=False)
class Problem:
    """Inputs of :func:`solve`.

    Attributes
    ----------
    model : LinearModel
    structure : RewardStructure
    objective : object
        An objective of :mod:`invopt.inverse.objective` (its ``norm`` attribute, if
        set, is the normalisation over the force terms).
    K_seed : ndarray (m, n)
        Regressed gain (model coordinates) for the SDP seeds.
    extra0 : ndarray
        Initial nuisance parameters.
    W : ndarray (n, r), optional
        Excited subspace basis (stationarity kept along it only).
    sigma2 : float or callable
        Residual variance in the objective's units (1 when whitened); a callable of the
        best output error returns ``(sigma2, dof)`` (a known gain).
    dof : float
        Degrees of freedom of ``sigma2`` (inf: known).
    blocks : bool
        Whether the objective has per-block scores (sandwich factors).
    force_seed : ndarray, optional
        SRB: the regression's per-axis force weights (a second seed).
    """

    model: LinearModel
    structure: RewardStructure
    objective: object
    K_seed: np.ndarray
    extra0: np.ndarray
    W: np.ndarray | None = None
    sigma2: object = 1.0
    dof: float = math.inf
    blocks: bool = True
    force_seed: np.ndarray | None = None


@dataclasses.dataclass(eq=False)
class Solution:
    """Outputs of :func:`solve` (weights in reported coordinates, normalised)."""

    theta: np.ndarray
    kappa: float
    extra: np.ndarray
    ssr: float
    P: np.ndarray
    K: np.ndarray
    intervals: np.ndarray
    family: np.ndarray
    kappa_set: tuple[float, float]
    factors: np.ndarray
    kappa_factor: float
    dof: float
    threshold: float
    profile: prof_mod.Profile
    sdp_solves: dict[str, int]
    islands: list[tuple[float, float]]

    @property
    def tau(self) -> float:
        return math.inf if self.kappa == 0 else 1.0 / self.kappa

    @property
    def tau_interval(self) -> tuple[float, float]:
        lo, hi = self.kappa_set
        return (1.0 / hi if hi > 0 else math.inf, 1.0 / lo if lo > 0 else math.inf)


def class_bounds(s: RewardStructure, norm: np.ndarray) -> np.ndarray:
    """(p, 2) bounds every reward of the class obeys under the normalisation
    :math:`\\sum_k c_k \\theta_k = \\sum_k c_k` over the force terms (``norm``: the
    :math:`c_k`): state diagonal entries :math:`[0, \\infty)`, force diagonal entries
    :math:`[0, \\sum c / c_k]`, off-diagonal entries of :math:`H_F` within the largest
    diagonal bound (:math:`|H_{ab}| \\le \\sqrt{H_{aa} H_{bb}}`), of :math:`H_X` free."""
    pX = len(s.state_terms)
    out = np.column_stack([np.full(s.n_params, -np.inf), np.full(s.n_params, np.inf)])
    rhs = float(norm.sum())
    diag_hi = []
    for k, E in enumerate(s.force_basis):
        if np.any(np.diag(E) != 0):
            hi = rhs / norm[k] if norm[k] > 0 else np.inf
            out[pX + k] = [0.0, hi]
            diag_hi.append(hi)
    big = max(diag_hi) if diag_hi else np.inf
    for k, E in enumerate(s.force_basis):
        if not np.any(np.diag(E) != 0):
            out[pX + k] = [-big, big]
    for j, E in enumerate(s.state_basis):
        if np.any(np.diag(E) != 0):
            out[j, 0] = 0.0
    return out


def lower_bounds(s: RewardStructure) -> np.ndarray:
    """Lower bounds of the weights in the class (diagonal structure: 0; else none)."""
    return np.zeros(s.n_params) if s.nonnegative else np.full(s.n_params, -np.inf)


def norm_of(problem: Problem) -> np.ndarray:
    s = problem.structure
    norm = getattr(problem.objective, "norm", None)
    return np.array([np.trace(E) for E in s.force_basis]) if norm is None else norm
