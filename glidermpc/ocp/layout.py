"""Where states and controls sit in a transcription's decision vector z.

z stacks the node states row by row, then the control nodes row by row:
``[x_0, x_1, ..., x_{n_nodes-1}, u_0, ..., u_{n_unodes-1}]``. Every transcription of the
package uses this layout, so costs, QPs and results read any of them the same way.
"""
from __future__ import annotations

import numpy as np

__all__ = ["NodeLayout", "controls_at_nodes"]


class NodeLayout:
    """Mixin: indexing, packing and unpacking of z from ``n_nodes``, ``n_unodes``, ``n_x``, ``n_u``."""

    def x_index(self, k, i):
        """Position of state component ``i`` at node ``k`` in ``z``.

        Parameters
        ----------
        k, i : int
            Node and component.
        """
        return k * self.n_x + i

    def u_index(self, k, j):
        """Position of control component ``j`` at control node ``k`` in ``z``.

        Parameters
        ----------
        k, j : int
            Control node and component.
        """
        return self.n_nodes * self.n_x + k * self.n_u + j

    def stage_of_variables(self) -> np.ndarray:
        """The node of each entry of ``z`` (a state's node, or a control's control node)."""
        return np.concatenate([np.repeat(np.arange(self.n_nodes), self.n_x),
                               np.repeat(np.arange(self.n_unodes), self.n_u)])

    def pack(self, X, U) -> np.ndarray:
        """Stack states ``X`` ``(n_nodes, n_x)`` and controls ``U`` ``(n_unodes, n_u)`` into ``z``.

        Parameters
        ----------
        X, U : array_like
            States and controls at the nodes.
        """
        return np.concatenate([np.asarray(X, float).ravel(), np.asarray(U, float).ravel()])

    def unpack(self, z):
        """Split ``z`` into states ``(n_nodes, n_x)`` and controls ``(n_unodes, n_u)``.

        Parameters
        ----------
        z : ndarray
            Stacked variables.
        """
        nxz = self.n_nodes * self.n_x
        return z[:nxz].reshape(self.n_nodes, self.n_x), z[nxz:].reshape(self.n_unodes, self.n_u)


def controls_at_nodes(U, n_nodes):
    """The controls at every node: a zero-order hold's ``n_nodes - 1`` values with the last one
    held at the final node (a first-order hold's already has them).

    Parameters
    ----------
    U : array_like
        Control nodes, ``(n_nodes, n_u)`` or ``(n_nodes - 1, n_u)``.
    n_nodes : int
        Number of state nodes.
    """
    U = np.asarray(U, float)
    return U[:n_nodes] if U.shape[0] >= n_nodes else np.vstack([U, U[-1:]])
