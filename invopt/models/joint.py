"""The joint-space reduction (:class:`JointModel`; the theory in :mod:`invopt.models`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from invopt.errors import LogSchemaError, ShapeError
from invopt.rewards import Group

if TYPE_CHECKING:  # pandas loads on first use: the fit path streams Arrow batches
    import pandas as pd
from invopt.models.base import LinearModel, _Block

__all__ = ["JointModel"]


@dataclasses.dataclass(frozen=True, eq=False)
class JointModel:
    """Joint-space reduction of a :class:`pinocchio.Model` about ``q0``.

    Attributes
    ----------
    joint_names : tuple of str
        Actuated joints, in the log's order.
    q0 : ndarray (n_j,)
        Nominal joint angles, rad.
    M : ndarray (n_j, n_j)
        Joint-space inertia at ``q0``.
    dG : ndarray (n_j, n_j)
        :math:`\\partial g / \\partial q` at ``q0``.
    """

    joint_names: tuple[str, ...]
    q0: np.ndarray
    M: np.ndarray
    dG: np.ndarray

    @classmethod
    def from_pinocchio(
        cls, model, q0: np.ndarray | None = None, joint_names: Sequence[str] | None = None
    ) -> JointModel:
        """Mass matrix and gravity derivative from Pinocchio (imported here).

        Parameters
        ----------
        model : pinocchio.Model
            Fixed-base or floating-base (free flyer first) model.
        q0 : ndarray, optional
            Nominal actuated joint angles (default zeros), in ``joint_names`` order.
        joint_names : sequence of str, optional
            Log joint order (default: the model's order). Every name must be a
            one-dof joint of the model.
        """
        import pinocchio as pin

        names = [model.names[i] for i in range(1, model.njoints)]
        act = [n for n in names if model.joints[model.getJointId(n)].nv == 1]
        order = list(joint_names) if joint_names is not None else act
        unknown = [n for n in order if n not in act]
        if unknown:
            raise LogSchemaError(
                f"joints {unknown} are not one-dof joints of the Pinocchio model "
                f"(it has {act}); map the log's joint names to the model's",
                column="joint_names",
            )
        q0 = np.zeros(len(order)) if q0 is None else np.asarray(q0, dtype=float)
        if q0.shape != (len(order),):
            raise ShapeError(f"expected ({len(order)},), found {q0.shape} for q0")
        q = pin.neutral(model)
        idx_v = [model.joints[model.getJointId(n)].idx_v for n in order]
        idx_q = [model.joints[model.getJointId(n)].idx_q for n in order]
        q[idx_q] = q0
        data = model.createData()
        M = np.array(pin.crba(model, data, q))
        M = np.triu(M) + np.triu(M, 1).T
        dG = np.array(pin.computeGeneralizedGravityDerivatives(model, data, q))
        return cls(tuple(order), q0, M[np.ix_(idx_v, idx_v)], dG[np.ix_(idx_v, idx_v)])

    def linearise(self) -> LinearModel:
        """:math:`\\bar A = [[0, M^{-1}], [-\\partial g/\\partial q, 0]]`,
        :math:`\\bar B = [0; I]`."""
        nj = len(self.joint_names)
        Minv = np.linalg.inv(self.M)
        A = np.zeros((2 * nj, 2 * nj))
        A[:nj, nj:] = Minv
        A[nj:, :nj] = -self.dG
        B = np.vstack([np.zeros((nj, nj)), np.eye(nj)])
        T = np.eye(2 * nj)
        T[nj:, nj:] = Minv
        names = tuple(f"q.{j}" for j in self.joint_names) + tuple(
            f"dq.{j}" for j in self.joint_names
        )
        sg = (
            Group("q", (tuple(range(nj)),), names[:nj]),
            Group("dq", (tuple(range(nj, 2 * nj)),), names[nj:]),
        )
        fn = tuple(f"tau.{j}" for j in self.joint_names)
        return LinearModel(
            A, B, T, names, fn, sg, (Group("tau", (tuple(range(nj)),), fn),), "joint"
        )

    def dimensions(self) -> tuple[int, int]:
        """State and force dimensions (2 n_j, n_j)."""
        return 2 * len(self.joint_names), len(self.joint_names)

    def columns(self) -> list[str]:
        """Log columns the model reads."""
        j = self.joint_names
        return [f"q.{n}" for n in j] + [f"dq.{n}" for n in j] + [f"tau.{n}" for n in j]

    def samples(self, frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        """State errors :math:`(q - q_0, M \\dot q)` (N, 2 n_j) and torques (N, n_j)."""
        j = self.joint_names
        blk = _Block(frame, self.columns())
        q = blk([f"q.{n}" for n in j]).T - self.q0
        p = blk([f"dq.{n}" for n in j]).T @ self.M.T
        return np.hstack([q, p]), np.ascontiguousarray(blk([f"tau.{n}" for n in j]).T)
