"""Linear recurrences along a trajectory, solved for every node at once by a log-depth scan."""
from __future__ import annotations

import numpy as np

__all__ = ["LinearChain", "affine_scan"]


class LinearChain:
    """``y_k = A_k y_{k-1} + B_k`` for k = 0 .. K-1 from ``y_{-1} = 0``, for any inputs B.

    Each doubling step composes every map with the one ``shift`` nodes earlier (Hillis and
    Steele's scan), so a solve is log2(K) batched steps and no loop over k. The composed
    transitions depend on A alone: they are formed once, and each :meth:`solve` only moves
    the inputs.

    Parameters
    ----------
    A : ndarray
        ``(K, n, n)`` transition matrices (``A_0`` is never used).
    """

    def __init__(self, A):
        A = np.asarray(A, float)
        self.size = K = A.shape[0]
        self.levels = []
        shift = 1
        while shift < K:
            self.levels.append((shift, A[shift:]))
            if 2 * shift < K:
                composed = A.copy()
                composed[shift:] = A[shift:] @ A[:-shift]
                A = composed
            shift *= 2

    def solve(self, B) -> np.ndarray:
        """``y`` for the inputs ``B``: ``(K, n)``, or ``(K, n, m)`` for m recurrences at once."""
        vector = B.ndim == 2
        y = np.array(B[..., None] if vector else B, float)
        for shift, A in self.levels:
            step = y.copy()
            step[shift:] += A @ y[:-shift]
            y = step
        return y[..., 0] if vector else y


def affine_scan(A, B) -> np.ndarray:
    """``y_k = A_k y_{k-1} + B_k`` from ``y_{-1} = 0`` (see :class:`LinearChain`), shaped like ``B``."""
    return LinearChain(A).solve(B)
