"""Is the step block of a QP's Hessian positive definite? Two tests on a fixed pattern.

* :class:`StageCholesky`, numpy only: when every entry couples a node's variables with its own
  node's or a neighbour's, the matrix is block tridiagonal over the nodes, and block cyclic
  reduction decides definiteness in log2(nodes) batched steps.
* :class:`BandedCholesky`, scipy: reverse Cuthill-McKee brings any trajectory's pattern to a
  narrow band, and LAPACK's banded Cholesky decides it in O(n b^2).

The compiled engine uses the banded test (scipy is loaded there anyway); the numpy engine, whose
point is a start-up without scipy, uses the stage test wherever the pattern allows.
"""
from __future__ import annotations

import numpy as np

from glidermpc.ocp.qp.csc import coo_of

__all__ = ["StageBlocks", "StageCholesky", "BandedCholesky", "convexity_test", "convexity_method"]


def convexity_method() -> str:
    """``"banded"`` where the compiled engine runs, else ``"stage"``."""
    from glidermpc.ocp.kernels import numba_available

    return "banded" if numba_available() else "stage"


def convexity_test(P, n, stages):
    """The test for the leading ``n`` x ``n`` block of ``P`` (upper triangle, a fixed pattern).

    Parameters
    ----------
    P : CSCMatrix or scipy sparse matrix
        The pattern; the test takes values in its storage order.
    n : int
        Size of the block to test.
    stages : ndarray
        The node of each of the ``n`` variables.
    """
    if convexity_method() == "stage":
        test = StageCholesky(P, n, stages)
        if test.suitable:
            return test
    return BandedCholesky(P, n)


def _block_entries(P, n):
    """Rows, columns and storage positions of P's entries inside the leading n x n block."""
    rows, cols, _ = coo_of(P)
    inside = (rows < n) & (cols < n)
    return rows[inside], cols[inside], np.flatnonzero(inside)


class StageBlocks:
    """P's leading n x n block as block-tridiagonal arrays over the nodes: ``D[s]`` the node's
    own block (both triangles), ``C[s]`` its coupling to node s + 1; the slots that a node does
    not use get a unit diagonal.

    Parameters
    ----------
    P : CSCMatrix or scipy sparse matrix
        Upper triangle, a fixed pattern.
    n : int
        Size of the block.
    stages : ndarray
        The node of each of the ``n`` variables.
    """

    def __init__(self, P, n, stages):
        rows, cols, self.positions = _block_entries(P, n)
        stages = np.asarray(stages[:n], np.int64)
        self.suitable = bool(rows.size) and bool(np.all(np.abs(stages[rows] - stages[cols]) <= 1))
        if not self.suitable:
            return
        self.n_stages = int(stages.max()) + 1
        counts = np.bincount(stages, minlength=self.n_stages)
        self.block = b = int(counts.max())
        order = np.argsort(stages, kind="stable")
        slot = np.empty(n, np.int64)
        slot[order] = np.arange(n) - np.repeat(np.cumsum(counts) - counts, counts)
        #: where each variable sits in the blocks, as a flat (node, slot) index
        self.flat = stages * b + slot
        s_r, s_c = stages[rows], stages[cols]
        self._same = s_r == s_c
        first = np.minimum(s_r, s_c)
        row_slot = np.where(s_r <= s_c, slot[rows], slot[cols])
        col_slot = np.where(s_r <= s_c, slot[cols], slot[rows])
        self._diag_index = (s_r * b + slot[rows]) * b + slot[cols]
        self._diag_mirror = (s_r * b + slot[cols]) * b + slot[rows]
        self._coupling_index = (first * b + row_slot) * b + col_slot
        padding = np.ones((self.n_stages, b))
        padding[np.arange(b)[None, :] < counts[:, None]] = 0.0
        self._padding = padding

    def blocks(self, data):
        """``(D, C)`` of shapes (nodes, b, b) and (nodes - 1, b, b) from P's values ``data``."""
        values = data[self.positions]
        S, b = self.n_stages, self.block
        D = np.zeros(S * b * b)
        C = np.zeros(S * b * b)
        d = self._same
        D[self._diag_index[d]] = values[d]
        D[self._diag_mirror[d]] = values[d]
        C[self._coupling_index[~d]] = values[~d]
        D = D.reshape(S, b, b)
        D[:, np.arange(b), np.arange(b)] += self._padding
        return D, C.reshape(S, b, b)[:S - 1]

    @staticmethod
    def multiply(D, C, X):
        """``M X`` for the symmetric block-tridiagonal M of ``(D, C)``; X is (nodes, b, m)."""
        Y = D @ X
        Y[:-1] += C @ X[1:]
        Y[1:] += C.transpose(0, 2, 1) @ X[:-1]
        return Y


class StageCholesky:
    """Definiteness of a block-tridiagonal matrix over nodes by block cyclic reduction.

    Eliminating the odd nodes leaves a block-tridiagonal Schur complement on the even ones; the
    matrix is definite iff the odd blocks and that complement are (the Schur complement
    lemma). Each halving is a few batched numpy calls on all its blocks at once.
    """

    def __init__(self, P, n, stages):
        self.stage_blocks = StageBlocks(P, n, stages)
        self.suitable = self.stage_blocks.suitable

    def positive_definite(self, data) -> bool:
        """Whether the block with values ``data`` (in ``P``'s storage order) is definite."""
        if not np.all(np.isfinite(data[self.stage_blocks.positions])):
            return False
        D, C = self.stage_blocks.blocks(data)
        try:
            while D.shape[0] > 1:
                D, C = _halve(D, C)
            np.linalg.cholesky(D)
        except np.linalg.LinAlgError:
            return False
        return True


def _halve(D, C):
    """Eliminate the odd nodes of the block-tridiagonal (D, C): the Schur complement on the even ones.

    Raises ``LinAlgError`` when an odd block is not definite.
    """
    odd = D[1::2]
    np.linalg.cholesky(odd)
    left = C[0::2][:odd.shape[0]]          # M[2j, 2j+1]
    right = C[1::2]                        # M[2j+1, 2j+2]
    k = right.shape[0]
    even = D[0::2].copy()
    even[:odd.shape[0]] -= left @ np.linalg.solve(odd, left.transpose(0, 2, 1))
    solved_right = np.linalg.solve(odd[:k], right)
    even[1:k + 1] -= right.transpose(0, 2, 1) @ solved_right
    return even, -left[:k] @ solved_right


class BandedCholesky:
    """Definiteness by a banded Cholesky factorisation after reverse Cuthill-McKee ordering.

    The variables are reordered once, which brings a trajectory's pattern (couplings only
    between neighbouring nodes) to a narrow band: the test then costs O(n b^2) instead of a
    dense O(n^3).
    """

    def __init__(self, P, n):
        import scipy.sparse as sp
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        rows, cols, self._positions = _block_entries(P, n)
        ones = np.ones(rows.size)
        sym = sp.coo_matrix((np.concatenate([ones, ones]), (np.concatenate([rows, cols]),
                                                            np.concatenate([cols, rows]))), shape=(n, n)).tocsr()
        order = reverse_cuthill_mckee(sym, symmetric_mode=True)
        where = np.empty(n, dtype=np.int64)
        where[order] = np.arange(n)
        i, j = where[rows], where[cols]
        lo, hi = np.minimum(i, j), np.maximum(i, j)
        self.bandwidth = int((hi - lo).max()) if lo.size else 0
        self.n = n
        # a wide band (a global collocation's dense differentiation matrix) costs more as a
        # band than as a dense matrix
        self.dense = self.bandwidth > n // 8
        self._rows, self._cols = lo, hi
        self._band_index = (self.bandwidth + lo - hi) * n + hi

    def positive_definite(self, data) -> bool:
        """Whether the block with values ``data`` (in ``P``'s storage order) is definite."""
        from scipy.linalg import LinAlgError, cholesky_banded

        if self.dense:
            M = np.zeros((self.n, self.n))
            np.add.at(M, (self._rows, self._cols), data[self._positions])
            M = np.triu(M) + np.triu(M, 1).T
            try:
                np.linalg.cholesky(M)
            except np.linalg.LinAlgError:
                return False
            return True
        ab = np.zeros((self.bandwidth + 1) * self.n)
        np.add.at(ab, self._band_index, data[self._positions])
        try:
            cholesky_banded(ab.reshape(self.bandwidth + 1, self.n), lower=False, check_finite=False)
        except LinAlgError:
            return False
        return True
