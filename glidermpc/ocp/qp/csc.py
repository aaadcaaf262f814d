"""A compressed-sparse-column matrix as plain numpy arrays, for QP data built without scipy.

The QP of a one-shot solve is assembled and solved without importing scipy (its import costs
more than the solve). Solvers that need scipy's type get one from :meth:`CSCMatrix.to_scipy`,
which shares the arrays.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

__all__ = ["CSCMatrix", "coo_of", "as_scipy"]


class CSCMatrix:
    """Sorted CSC arrays without duplicates (``data``, ``indices``, ``indptr``, ``shape``).

    Parameters
    ----------
    data, indices, indptr : ndarray
        The CSC arrays: values, row indices, column pointers.
    shape : tuple of int
        Rows and columns.
    """

    has_canonical_format = True

    def __init__(self, data, indices, indptr, shape):
        self.data = np.asarray(data, float)
        self.indices = np.asarray(indices, np.int64)
        self.indptr = np.asarray(indptr, np.int64)
        self.shape = (int(shape[0]), int(shape[1]))
        self._cols = None

    @classmethod
    def from_coo(cls, rows, cols, values, shape) -> "CSCMatrix":
        """The matrix with ``values`` at (``rows``, ``cols``); repeated entries are summed."""
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        values = np.broadcast_to(np.asarray(values, float), rows.shape)
        keys = cols * shape[0] + rows
        # sorted and merged by hand: np.unique's first call imports numpy.ma (tens of ms)
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        first = np.ones(sorted_keys.size, bool)
        first[1:] = sorted_keys[1:] != sorted_keys[:-1]
        unique = sorted_keys[first]
        group = np.empty(keys.size, np.int64)
        group[order] = np.cumsum(first) - 1
        data = np.bincount(group, weights=values, minlength=unique.size)
        indptr = np.searchsorted(unique // shape[0], np.arange(shape[1] + 1)).astype(np.int64)
        return cls(data, unique % shape[0], indptr, shape)

    @property
    def nnz(self) -> int:
        """Number of stored entries."""
        return int(self.data.size)

    def column_indices(self) -> np.ndarray:
        """The column of each stored entry (the pattern is fixed: computed once)."""
        if self._cols is None or self._cols.size != self.indices.size:
            self._cols = np.repeat(np.arange(self.shape[1]), np.diff(self.indptr))
        return self._cols

    def tocoo(self):
        """The entries as ``row``, ``col`` and ``data`` arrays (in storage order)."""
        return SimpleNamespace(row=self.indices, col=self.column_indices(), data=self.data, shape=self.shape)

    def copy(self) -> "CSCMatrix":
        """A copy with its own arrays."""
        return CSCMatrix(self.data.copy(), self.indices.copy(), self.indptr.copy(), self.shape)

    def leading(self, n_rows: int, n_cols: int) -> "CSCMatrix":
        """The block of the first ``n_rows`` rows and ``n_cols`` columns (entries keep their order)."""
        end = self.indptr[n_cols]
        keep = self.indices[:end] < n_rows
        counts = np.bincount(self.column_indices()[:end][keep], minlength=n_cols)
        indptr = np.concatenate([[0], np.cumsum(counts)])
        return CSCMatrix(self.data[:end][keep], self.indices[:end][keep], indptr, (n_rows, n_cols))

    def __matmul__(self, x):
        x = np.asarray(x, float)
        return np.bincount(self.indices, weights=self.data * x[self.column_indices()], minlength=self.shape[0])

    def to_scipy(self):
        """scipy's ``csc_matrix`` on the same arrays."""
        import scipy.sparse as sp

        return sp.csc_matrix((self.data, self.indices, self.indptr), shape=self.shape)


def coo_of(matrix):
    """``row``, ``col``, ``data`` of a :class:`CSCMatrix` or a scipy sparse matrix."""
    coo = matrix.tocoo()
    return np.asarray(coo.row, np.int64), np.asarray(coo.col, np.int64), np.asarray(coo.data, float)


def as_scipy(matrix):
    """``matrix`` as a scipy sparse matrix (itself if it is one)."""
    return matrix.to_scipy() if isinstance(matrix, CSCMatrix) else matrix
