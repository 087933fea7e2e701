"""The stationarity matrix of a gain for many discounts from one eigendecomposition."""

from __future__ import annotations

import numpy as np

from invopt.inverse import sdp as _sdp
from invopt.models import LinearModel
from invopt.rewards import RewardStructure

__all__ = ["StationarityScan"]


class StationarityScan:
    """:math:`\\mathcal{L}(K, \\kappa)` for many discounts from one eigendecomposition of
    :math:`A - B K = V \\Lambda V^{-1}` (the discount shifts the eigenvalues by
    :math:`-\\kappa/2` and leaves the eigenvectors)."""

    def __init__(self, model: LinearModel, s: RewardStructure, K: np.ndarray, W) -> None:
        from invopt.inverse.gain_derivs import SparseBasis

        self.model, self.s, self.K, self.W = model, s, K, W
        EX, EF = _sdp.model_basis(model, s)
        self.C = np.concatenate([EX, K.T @ EF @ K])
        self.lam, self.V = np.linalg.eig(model.A - model.B @ K)
        try:
            self.Vinv = np.linalg.inv(self.V)
            ok = np.linalg.norm(self.V, 1) * np.linalg.norm(self.Vinv, 1) < 1e6
        except np.linalg.LinAlgError:
            ok = False
        self.ok = ok
        if ok:  # the rows B^T X of the solutions, term by term (gain_derivs.basis_rows)
            self.Wb = model.B.T @ self.Vinv.T
            self.terms = [(SparseBasis(s.state_basis), model.T @ self.V),
                          (SparseBasis(s.force_basis), K @ self.V)]
        self.FK = s.force_basis @ K

    def __call__(self, kappa: float) -> np.ndarray | None:
        from invopt.inverse.gain_derivs import basis_rows
        from invopt.lqr import lyap_batch

        lam = self.lam - 0.5 * kappa
        if lam.real.max() >= 0:
            return None
        if self.ok:
            G = 1.0 / -(lam[:, None] + lam[None, :])
            cols = -np.concatenate([basis_rows(self.Wb, G, self.Vinv, sb, R)
                                    for sb, R in self.terms])
        else:
            X = lyap_batch(self.model.A - self.model.B @ self.K - 0.5 * kappa * np.eye(
                self.model.n), self.C)
            cols = -(self.model.B.T @ X)
        pX = len(self.s.state_terms)
        cols[pX:] += self.FK
        if self.W is not None:
            cols = cols @ self.W
        return cols.reshape(len(cols), -1).T
