"""Assemble the SCP's trust-region subproblem directly as a sparse QP with a fixed pattern.

Variables, all scaled by the model's typical magnitudes: the step ``d`` in ``z`` (states and
controls at the nodes), and the virtual control ``nu = nu_plus - nu_minus`` on each defect row.

    minimise   1/2 d' Ps d + qs' d + 1/(2 r^2) |d|^2 + w 1'(nu_plus + nu_minus)
    subject to Js d - nu_plus + nu_minus = -c / E          (linearised defects, scaled by E)
               lo <= d <= hi                             (bounds, scaled)
               nu_plus, nu_minus >= 0

The trust region of radius r enters through its multiplier, as the proximal term
1/(2 r^2) |d|^2 (the Levenberg-Marquardt form of an L2 trust region): the subproblem stays a
QP, it is strongly convex in d, and the step shrinks smoothly in every direction instead of
jumping to the corners of a box.

The matrix A = [[Js, -I, I], [I]] keeps one sparsity pattern for every iteration: only the
values of Js and the vectors change, so OSQP is set up once and then updated.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["QPData", "TrustRegionQP", "CONTROL_TRUST_WEIGHT"]

#: Weight of the controls in the trust-region metric, relative to the states'.
CONTROL_TRUST_WEIGHT = 1e-2


@dataclass
class QPData:
    """min 1/2 x'Px + q'x  s.t.  l <= A x <= u, with P, A in CSC of a fixed pattern.

    Attributes
    ----------
    P : scipy.sparse.csc_matrix
        Upper triangle of the Hessian.
    q : ndarray
        Linear term.
    A : scipy.sparse.csc_matrix
        Constraint matrix (its ``data`` is refreshed in place each iteration).
    l, u : ndarray
        Constraint bounds; ``l == u`` marks an equality.
    n_eq : int
        The first ``n_eq`` rows are the defect equalities.
    """

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    n_eq: int


class TrustRegionQP:
    """Builds the trust-region QP of one discretisation; refreshes its values each iteration.

    Parameters
    ----------
    disc : Discretization
        The transcription bound to the problem.
    cost : QuadraticCost
        The problem's cost on ``z``.
    penalty : float
        Weight w of the L1 penalty on the scaled virtual control, in units of the normalised
        cost (the cost divided by its largest scaled curvature, ``cost_scale``).
    """

    def __init__(self, disc, cost, penalty: float):
        self.disc, self.cost, self.penalty = disc, cost, float(penalty)
        prob, model = disc.problem, disc.model
        nz, nc = disc.n_z, disc.n_constraints
        self.n_z, self.n_c = nz, nc
        self.n_var = nz + 2 * nc
        self.z_scale = disc.pack(np.broadcast_to(model.x_scale, (disc.n_nodes, disc.n_x)),
                                 np.broadcast_to(model.u_scale, (disc.n_unodes, disc.n_u)))
        self.c_scale = disc.constraint_scale
        self._jac_factor = self.z_scale[disc.jac_cols] / self.c_scale[disc.jac_rows]
        S = sp.diags(self.z_scale)
        Ps = sp.triu(S @ cost.P @ S, format="csc")
        curvature = Ps.diagonal()
        # the cost is divided by its typical curvature, so that a trust radius of 1 and the
        # penalty mean the same whatever the weights R and Q are
        self.cost_scale = float(curvature.max()) if curvature.size and curvature.max() > 0 else 1.0
        Ps = Ps / self.cost_scale
        # the pattern holds the whole diagonal of d, even where the cost has no curvature
        Ps_coo = Ps.tocoo()
        diag = np.arange(nz)
        hr, hc = disc.hess_rows, disc.hess_cols
        upper = hr <= hc
        tagged_P = sp.coo_matrix((np.ones(Ps_coo.nnz + nz + int(upper.sum())),
                                  (np.concatenate([Ps_coo.row, diag, hr[upper]]),
                                   np.concatenate([Ps_coo.col, diag, hc[upper]]))),
                                 shape=(self.n_var, self.n_var)).tocsc()
        self.P = tagged_P
        self._P_base = np.zeros(self.P.nnz)
        self._P_base[self._P_positions(Ps_coo.row, Ps_coo.col)] = Ps_coo.data
        self._P_diag = self._P_positions(np.arange(nz), np.arange(nz))
        self._hess_upper = upper
        self._hess_pos = self._P_positions(hr[upper], hc[upper])
        n_blk = disc.n_x + disc.n_u
        self._hess_shape = (hr.size // (n_blk * n_blk), n_blk, n_blk)
        self._hess_scale = (self.z_scale[hr] * self.z_scale[hc]).reshape(self._hess_shape)
        # Gershgorin split of the cost: Ps - diag(g) stays positive semidefinite, so diag(g)
        # may be lent to the curvature blocks, which then keep the dynamics' negative curvature
        # wherever the cost's own curvature covers it
        Psym = (Ps + Ps.T - sp.diags(Ps.diagonal())).tocsr()
        off = np.asarray(abs(Psym).sum(axis=1)).ravel() - np.abs(Psym.diagonal())
        g = np.maximum(Psym.diagonal() - off, 0.0)
        block_vars = hr.reshape(self._hess_shape)[:, :, 0]
        self._lent = np.zeros(self._hess_shape)
        idx = np.arange(n_blk)
        self._lent[:, idx, idx] = g[block_vars]
        # the trust region is measured on the states, where the dynamics' nonlinearity shows;
        # controls act through the linearised dynamics and carry their own cost curvature
        self.trust_weights = np.ones(nz)
        self.trust_weights[disc.n_nodes * disc.n_x:] = CONTROL_TRUST_WEIGHT
        eye_c = np.arange(nc)
        rows = np.concatenate([disc.jac_rows, eye_c, eye_c, nc + np.arange(self.n_var)])
        cols = np.concatenate([disc.jac_cols, nz + eye_c, nz + nc + eye_c, np.arange(self.n_var)])
        nnz = rows.size
        tagged = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)),
                               shape=(nc + self.n_var, self.n_var)).tocsc()
        if tagged.nnz != nnz:
            raise ValueError("the discretisation's Jacobian pattern has duplicate entries")
        self._perm = tagged.data.astype(np.int64) - 1
        self._values = np.concatenate([np.zeros(disc.jac_rows.size), -np.ones(nc), np.ones(nc),
                                       np.ones(self.n_var)])
        self.A = tagged
        self.A.data = self._values[self._perm]
        self.z_lo, self.z_hi, self.z_fixed = self._variable_bounds(prob, disc)
        self.q_nu = np.full(2 * nc, self.penalty)

    def _P_positions(self, rows, cols):
        """Positions in ``self.P.data`` of the entries (rows, cols)."""
        P = self.P
        out = np.empty(len(rows), dtype=np.int64)
        for n, (r, c) in enumerate(zip(rows, cols)):
            start, stop = P.indptr[c], P.indptr[c + 1]
            out[n] = start + np.searchsorted(P.indices[start:stop], r)
        return out

    @staticmethod
    def _variable_bounds(prob, disc):
        nx, nu = disc.n_x, disc.n_u
        Xlo = np.broadcast_to(prob.x_lo, (disc.n_nodes, nx)).copy()
        Xhi = np.broadcast_to(prob.x_hi, (disc.n_nodes, nx)).copy()
        Xlo[0] = Xhi[0] = prob.x0
        Xlo[-1] = np.maximum(prob.xf - prob.xf_tol, prob.x_lo)
        Xhi[-1] = np.minimum(prob.xf + prob.xf_tol, prob.x_hi)
        Ulo = np.broadcast_to(prob.u_lo, (disc.n_unodes, nu)).copy()
        Uhi = np.broadcast_to(prob.u_hi, (disc.n_unodes, nu)).copy()
        for j, value in prob.fixed_controls.items():
            v = np.broadcast_to(value, (disc.n_unodes,)) if np.ndim(value) == 0 or np.size(value) == disc.n_unodes \
                else None
            if v is None:
                raise ValueError(f"fixed_controls[{disc.model.control_names[j]}] history must have "
                                 f"{disc.n_unodes} values (one per control node), got {np.size(value)}")
            Ulo[:, j] = Uhi[:, j] = v
        lo, hi = disc.pack(Xlo, Ulo), disc.pack(Xhi, Uhi)
        if np.any(lo > hi):
            raise ValueError("the final-state box lies outside the state bounds")
        return lo, hi, lo == hi

    def project(self, z):
        """``z`` moved into the bounds, with fixed entries set exactly."""
        return np.clip(z, self.z_lo, self.z_hi)

    def data(self, z, c, jac_values, radius, curvature=None) -> QPData:
        """The QP at the reference ``z`` with defects ``c``, their Jacobian and a trust radius.

        Parameters
        ----------
        z : ndarray
            Reference point (inside the bounds).
        c : ndarray
            Defects at ``z``.
        jac_values : ndarray
            Jacobian values on the discretisation's pattern.
        radius : float
            Trust-region radius on the scaled step; sets the proximal weight 1 / radius^2.
        curvature : ndarray, optional
            The dynamics' Lagrangian curvature on the discretisation's Hessian pattern, in
            units of the normalised cost; it is made positive semidefinite block by block.
        """
        nc = self.n_c
        self.P.data[:] = self._P_base
        if curvature is not None:
            H = curvature.reshape(self._hess_shape) * self._hess_scale + self._lent
            w, V = np.linalg.eigh(H)
            H = (V * np.maximum(w, 0.0)[:, None, :]) @ np.transpose(V, (0, 2, 1)) - self._lent
            np.add.at(self.P.data, self._hess_pos, H.ravel()[self._hess_upper])
        self.P.data[self._P_diag] += self.trust_weights / radius ** 2
        self._values[:jac_values.size] = jac_values * self._jac_factor
        self.A.data = self._values[self._perm]
        q = np.concatenate([self.z_scale * self.cost.gradient(z) / self.cost_scale, self.q_nu])
        s = self.z_scale
        lo_d = (self.z_lo - z) / s
        hi_d = np.maximum((self.z_hi - z) / s, lo_d)
        rhs = -c / self.c_scale
        l = np.concatenate([rhs, lo_d, np.zeros(2 * nc)])
        u = np.concatenate([rhs, hi_d, np.full(2 * nc, np.inf)])
        return QPData(self.P, q, self.A, l, u, nc)

    def step(self, x):
        """Split a QP solution into the physical step in ``z`` and the scaled virtual control."""
        nz, nc = self.n_z, self.n_c
        return x[:nz] * self.z_scale, x[nz:nz + nc] - x[nz + nc:]

    def jacobian_times(self, jac_values, dz) -> np.ndarray:
        """The defects' Jacobian times a step.

        Parameters
        ----------
        jac_values : ndarray
            Jacobian values on the discretisation's pattern.
        dz : ndarray
            Step in ``z``.
        """
        disc = self.disc
        return np.bincount(disc.jac_rows, weights=jac_values * dz[disc.jac_cols], minlength=self.n_c)

    def merit(self, z, c) -> float:
        """Merit: normalised cost plus the L1 penalty on the scaled defects.

        Parameters
        ----------
        z : ndarray
            Point.
        c : ndarray
            Defects at ``z``.
        """
        return self.cost.value(z) / self.cost_scale + self.penalty * float(np.abs(c / self.c_scale).sum())

    def model_merit(self, z_new, nu) -> float:
        """The subproblem's merit of a step to ``z_new`` with scaled virtual control ``nu``."""
        return self.cost.value(z_new) / self.cost_scale + self.penalty * float(np.abs(nu).sum())

    def set_penalty(self, penalty: float) -> None:
        """Change the L1 penalty weight (only the QP's linear term changes)."""
        self.penalty = float(penalty)
        self.q_nu[:] = self.penalty
