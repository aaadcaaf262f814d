"""The problem's integral cost as a quadratic form on a discretisation's variables z."""
from __future__ import annotations

import numpy as np

from glidermpc.ocp.memo import StructureCache
from glidermpc.ocp.qp.csc import CSCMatrix, coo_of

__all__ = ["QuadraticCost"]

#: The same weights on the same grid (a repeated solve, a multistart) build the matrices once.
_MATRICES = StructureCache()


class QuadraticCost:
    """cost(z) = 1/2 (z - z_nom)' P (z - z_nom), split into the free and the fixed part.

    The fixed part (the terms of fixed controls) is a constant of the problem: ``cost`` leaves
    it out and ``cost_fixed`` gives it.

    Parameters
    ----------
    disc : Discretization
        Supplies the layout, ``control_mass`` and ``state_weights``.
    """

    def __init__(self, disc):
        self.disc = disc
        prob = disc.problem
        nu = disc.n_u
        free = np.zeros(nu, bool)
        free[list(prob.free_controls)] = True
        self.R_free = np.where(free, prob.R, 0.0)
        self.R_fixed = np.where(free, 0.0, prob.R)
        m_rows, m_cols, m_vals = coo_of(disc.control_mass)
        n_xvars = disc.n_nodes * disc.n_x
        weights, Q = np.asarray(disc.state_weights, float), np.asarray(prob.Q, float)

        def build():
            x_diag = np.outer(weights, Q).ravel()
            x_index = np.arange(n_xvars)
            u_rows, u_cols, u_vals = _kron_diagonal(m_rows, m_cols, m_vals, self.R_free, offset=n_xvars)
            P = CSCMatrix.from_coo(np.concatenate([x_index, u_rows]), np.concatenate([x_index, u_cols]),
                                   np.concatenate([x_diag, u_vals]), (disc.n_z, disc.n_z))
            f_rows, f_cols, f_vals = _kron_diagonal(m_rows, m_cols, m_vals, self.R_fixed, offset=0)
            n_uvars = disc.n_z - n_xvars
            return P, CSCMatrix.from_coo(f_rows, f_cols, f_vals, (n_uvars, n_uvars))

        P, Pu_fixed = _MATRICES.get(build, m_rows, m_cols, m_vals, self.R_free, self.R_fixed, weights, Q,
                                    disc.n_z)
        self.P, self._Pu_fixed = P.copy(), Pu_fixed.copy()
        self.set_reference(prob.x_track, prob.u_track)
        self.n_x_vars = disc.n_nodes * disc.n_x

    def set_reference(self, x_track, u_track=None) -> None:
        """Change the tracked states and controls (the weights and the pattern stay).

        Parameters
        ----------
        x_track : ndarray
            States to track at the nodes, ``(n_nodes, n_x)``.
        u_track : ndarray, optional
            Controls at the nodes, ``(n_nodes, n_u)``; default the problem's ``u_nom``.
        """
        d = self.disc
        nu = d.n_u
        U = np.broadcast_to(d.problem.u_nom, (d.n_unodes, nu)) if u_track is None else \
            np.asarray(u_track, float)[:d.n_unodes]
        self.z_nom = d.pack(np.asarray(x_track, float), U)

    def value(self, z) -> float:
        """The free part of the cost at ``z``."""
        dz = z - self.z_nom
        return 0.5 * float(dz @ (self.P @ dz))

    def gradient(self, z) -> np.ndarray:
        """Gradient of the free part of the cost at ``z``."""
        return self.P @ (z - self.z_nom)

    def fixed(self, z) -> float:
        """The constant part of the cost from the fixed controls at ``z``."""
        du = z[self.n_x_vars:] - self.z_nom[self.n_x_vars:]
        return 0.5 * float(du @ (self._Pu_fixed @ du))

    def terms(self, z) -> dict:
        """The cost split by control and state component, each 1/2 ∫ R_j (u_j - u_nom_j)^2 dt."""
        disc = self.disc
        X, U = disc.unpack(z - self.z_nom)
        M = disc.control_mass
        out = {}
        prob = disc.problem
        for j, name in enumerate(disc.model.control_names):
            out[name] = 0.5 * prob.R[j] * float(U[:, j] @ (M @ U[:, j]))
        for i, name in enumerate(disc.model.state_names):
            if prob.Q[i] > 0:
                out[f"track_{name}"] = 0.5 * prob.Q[i] * float(disc.state_weights @ X[:, i] ** 2)
        return out


def _kron_diagonal(rows, cols, values, diagonal, offset):
    """Entries of kron(M, diag(d)) from M's entries, the zero ones left out, shifted by ``offset``."""
    n = diagonal.size
    keep = diagonal != 0
    component = np.arange(n)[keep]
    r = (rows[:, None] * n + component[None, :]).ravel() + offset
    c = (cols[:, None] * n + component[None, :]).ravel() + offset
    return r, c, (values[:, None] * diagonal[None, keep]).ravel()
