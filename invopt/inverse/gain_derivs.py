"""Derivatives of the CARE gain with respect to the weights, in O(p n^2) per weight.

For the closed loop :math:`A_{cl} = V \\Lambda V^{-1}` the derivative of :math:`P` along
a weight is the Lyapunov solution
:math:`\\partial_j P = V^{-T} [\\tilde C_j \\oslash D] V^{-1}`,
:math:`\\tilde C_j = V^T C_j V`, :math:`D_{ab} = -(\\lambda_a + \\lambda_b)`, and the gain's
:math:`\\partial_j K = H_F^{-1}(B^T \\partial_j P - E^F_j K)`. The basis matrices of the
reward structures are sparse (an entry, a pair, a few tied copies), so with
:math:`R = T V` (state terms, :math:`C_j = T^T E_j T`) and :math:`S = K V` (force terms,
:math:`C_j = K^T E_j K`)

.. math::

    \\tilde C_j = \\sum_{(a, b) \\in E_j} (E_j)_{ab}\\, r_a^T r_b ,

a sum of outer products of rows (no :math:`n^3` product per weight), and only the rows
of :math:`\\partial_j P` that are needed are formed: :math:`B^T \\partial_j P =
(B^T V^{-T}) [\\tilde C_j \\oslash D] V^{-1}` costs :math:`2 m n^2` per weight instead
of :math:`4 n^3`. For 48 states and 16 inputs with a full structure (1312 weights) that
is ~10x faster than a dense batched Lyapunov solve.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from invopt.lqr import eig_lyap_parts

__all__ = ["SparseBasis", "basis_rows", "lyapunov_rows"]


class SparseBasis:
    """The nonzero pattern of a stack of basis matrices (k, d, d) as a sparse map from
    the (d*d) products of rows to the k terms."""

    def __init__(self, basis: np.ndarray) -> None:
        k, d, _ = basis.shape
        idx = np.nonzero(basis)
        self.term, self.a, self.b = idx
        self.val = basis[idx]
        self.k, self.d = k, d
        # scatter matrix: term <- nonzero entry
        self.S = sp.csr_matrix((self.val, (self.term, np.arange(len(self.val)))),
                               shape=(k, len(self.val)))

    def transformed(self, R: np.ndarray) -> np.ndarray:
        """:math:`\\sum_{(a,b)} E_{ab} R_a^T R_b` for every term, shape (k, n, n), with
        :math:`R_a` the rows of ``R`` (d, n)."""
        n = R.shape[1]
        outer = R[self.a][:, :, None] * R[self.b][:, None, :]  # (nnz, n, n)
        out = self.S @ outer.reshape(len(self.val), n * n)
        return np.asarray(out).reshape(self.k, n, n)


def lyapunov_rows(lam: np.ndarray, V: np.ndarray, Ct: np.ndarray, L: np.ndarray
                  ) -> np.ndarray | None:
    """Rows ``L`` (r, n) of :math:`X_j` with :math:`A^T X_j + X_j A + C_j = 0`, given
    :math:`\\tilde C_j = V^T C_j V` (k, n, n): :math:`L V^{-T} [\\tilde C_j \\oslash D]
    V^{-1}`, shape (k, r, n); None when :math:`V` is too ill-conditioned."""
    parts = eig_lyap_parts(lam, V)
    if parts is None:
        return None
    denom, Vinv = parts
    W = L @ Vinv.T  # (r, n)
    X = (W[None] @ (Ct / denom)) @ Vinv
    return X.real


def basis_rows(W: np.ndarray, G: np.ndarray, Vinv: np.ndarray, basis: SparseBasis,
               R: np.ndarray) -> np.ndarray:
    """Rows :math:`W [\\tilde C_j \\oslash D] V^{-1}` (k, r, n) of every term of a sparse
    basis, :math:`\\tilde C_j = \\sum_{(a,b) \\in E_j} (E_j)_{ab} r_a^T r_b`, without
    forming the :math:`\\tilde C_j`: an outer product divided elementwise is
    :math:`(r_a^T r_b) \\oslash D = \\mathrm{diag}(r_a)\\, G\\, \\mathrm{diag}(r_b)`
    with :math:`G = 1 \\oslash D`, so each nonzero costs two products of an (r, n) block
    (``W`` (r, n) the rows in the eigenbasis, ``R`` (d, n) the transformed rows)."""
    r, n = W.shape
    nnz = len(basis.val)
    Y = (W[None, :, :] * R[basis.a][:, None, :]).reshape(nnz * r, n) @ G
    Y = Y.reshape(nnz, r, n) * R[basis.b][:, None, :]
    Y = basis.S @ Y.reshape(nnz, r * n)
    return (np.asarray(Y).reshape(basis.k * r, n) @ Vinv).real.reshape(basis.k, r, n)
