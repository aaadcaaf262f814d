"""What the engine builds once per structure in a process: small caches keyed by array contents.

A repeated solve, a multistart's starts and a continuation's steps pose QPs of one sparsity
structure; its patterns, orderings and weight matrices are built for the first and shared by the
rest. The caches are bounded (the oldest entry goes first), so a long sweep over many grids does
not grow without end.
"""
from __future__ import annotations

import numpy as np

__all__ = ["structure_key", "StructureCache"]


def structure_key(*parts) -> tuple:
    """A key for the contents of ``parts`` (sizes, flags and index or value arrays).

    The key holds the bytes themselves, so equal keys mean equal contents (no digest that two
    structures could share).
    """
    key = []
    for part in parts:
        a = np.ascontiguousarray(part)
        key.append((a.dtype.str, a.shape, a.tobytes()))
    return tuple(key)


class StructureCache:
    """At most ``size`` values by :func:`structure_key`, built on first demand.

    Parameters
    ----------
    size : int
        Entries kept (16: a sweep's few grids, with room to spare).
    """

    def __init__(self, size: int = 16):
        self.size = int(size)
        self._values = {}

    def get(self, build, *parts):
        """The value for ``parts``, built by ``build()`` the first time."""
        key = structure_key(*parts)
        if key not in self._values:
            if len(self._values) >= self.size:
                self._values.pop(next(iter(self._values)))
            self._values[key] = build()
        return self._values[key]
