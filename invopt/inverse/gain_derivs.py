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

a sum of outer products of rows, and only the rows of :math:`\\partial_j P` that are
needed are formed: :math:`B^T \\partial_j P = (B^T V^{-T}) [\\tilde C_j \\oslash D]
V^{-1}`. An outer product divided elementwise is :math:`(r_a^T r_b) \\oslash D =
\\mathrm{diag}(r_a)\\, G\\, \\mathrm{diag}(r_b)` with :math:`G = 1 \\oslash D`, so the
:math:`\\tilde C_j` are never formed: each nonzero of a basis costs two products of an
(r, n) block, done for all of them in two large matrix products (:func:`basis_rows`);
about :math:`4 r n^2` per nonzero instead of :math:`4 n^3` per weight.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["SparseBasis", "basis_rows"]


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
