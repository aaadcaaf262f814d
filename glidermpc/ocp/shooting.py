"""Transcriptions: a problem's dynamics turned into equality constraints with a fixed pattern.

A transcription is a value (its settings); :meth:`discretize` binds it to a problem and returns
a :class:`Discretization`, which every engine uses through the same few members:

* ``t`` (state node times), ``t_u`` (control node times);
* ``constraints(X, U, jacobian)`` -> defects ``c`` and the values of their Jacobian on the fixed
  sparsity pattern ``(jac_rows, jac_cols)`` over ``z = [X.ravel(), U.ravel()]``;
* ``control_mass`` and ``state_weights``: the quadrature of the integral cost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from glidermpc.ocp.integrate import rk4_interval
from glidermpc.ocp.layout import NodeLayout
from glidermpc.ocp.problem import OptimalControlProblem
from glidermpc.ocp.qp.csc import CSCMatrix

__all__ = ["MultipleShooting", "Discretization"]

CONTROL_INTERPOLATIONS = ("foh", "zoh")


@dataclass(frozen=True)
class MultipleShooting:
    """Multiple shooting with RK4 substeps and exact sensitivities of the RK4 map.

    Parameters
    ----------
    control_interpolation : {"foh", "zoh"}
        Piecewise-linear controls at the N + 1 nodes (first-order hold, default) or piecewise
        constant over the N intervals (zero-order hold).
    max_substep : float
        Longest RK4 step [s]; each interval takes ceil(h / max_substep) equal substeps.
    """

    control_interpolation: str = "foh"  # "foh": linear between nodes; "zoh": constant per interval
    max_substep: float = 0.1            # longest RK4 substep [s]; sets the integration accuracy

    def __post_init__(self):
        if self.control_interpolation not in CONTROL_INTERPOLATIONS:
            raise ValueError(f"control_interpolation must be one of {CONTROL_INTERPOLATIONS}, "
                             f"got {self.control_interpolation!r}")
        if not (isinstance(self.max_substep, (int, float)) and math.isfinite(self.max_substep)
                and self.max_substep > 0):
            raise ValueError(f"max_substep must be a finite number of seconds > 0, got {self.max_substep!r}")

    def discretize(self, problem: OptimalControlProblem) -> "Discretization":
        """Bind this transcription to ``problem``.

        Parameters
        ----------
        problem : OptimalControlProblem
            The problem to transcribe.
        """
        return Discretization(self, problem)


class Discretization(NodeLayout):
    """A multiple-shooting transcription bound to one problem (see :class:`MultipleShooting`).

    Parameters
    ----------
    transcription : MultipleShooting
        The settings.
    problem : OptimalControlProblem
        The problem.
    """

    kind = "multiple_shooting"

    def __init__(self, transcription: MultipleShooting, problem: OptimalControlProblem):
        self.transcription = transcription
        self.problem = problem
        self.model = problem.model
        self.foh = transcription.control_interpolation == "foh"
        self.control_interpolation = transcription.control_interpolation
        nx, nu, N = self.model.n_x, self.model.n_u, problem.N
        self.n_x, self.n_u, self.N = nx, nu, N
        self.t = problem.grid
        self.h = np.diff(self.t)
        self.t_u = self.t if self.foh else self.t[:-1]
        self.n_nodes = N + 1
        self.n_unodes = N + 1 if self.foh else N
        self.substeps = max(1, int(math.ceil(self.h.max() / transcription.max_substep - 1e-9)))
        self.n_z = self.n_nodes * nx + self.n_unodes * nu
        self.n_constraints = N * nx
        self.constraint_scale = np.tile(self.model.x_scale, N)
        self._build_pattern()
        self._build_hessian_pattern()
        self.control_mass = self._control_mass()
        self.state_weights = np.zeros(N + 1)
        self.state_weights[:-1] += self.h / 2.0
        self.state_weights[1:] += self.h / 2.0

    def _build_pattern(self):
        nx, nu, N = self.n_x, self.n_u, self.N
        k = np.arange(N)
        rows_blk = k[:, None, None] * nx + np.arange(nx)[None, :, None]      # (N, nx, 1)
        col_x = k[:, None, None] * nx + np.arange(nx)[None, None, :]         # (N, 1, nx)
        col_u0 = self.n_nodes * nx + k[:, None, None] * nu + np.arange(nu)[None, None, :]
        rows, cols = [np.broadcast_to(rows_blk, (N, nx, nx)), np.broadcast_to(rows_blk, (N, nx, nu))], \
            [np.broadcast_to(col_x, (N, nx, nx)), np.broadcast_to(col_u0, (N, nx, nu))]
        if self.foh:
            rows.append(np.broadcast_to(rows_blk, (N, nx, nu)))
            cols.append(np.broadcast_to(col_u0 + nu, (N, nx, nu)))
        rows.append(rows_blk[:, :, 0])
        cols.append(rows_blk[:, :, 0] + nx)                                   # -I on x_{k+1}
        self.jac_rows = np.concatenate([r.ravel() for r in rows])
        self.jac_cols = np.concatenate([c.ravel() for c in cols])
        self._minus_identity = -np.ones(N * nx)
        # the defect of row k nx + i sets x_{k+1, i}: the chain that condensing eliminates
        self.defect_state_columns = np.arange(N * nx) + nx

    def _build_hessian_pattern(self):
        """Per-node blocks over (x_k, u_k): where the dynamics' curvature enters the QP."""
        nx, nu = self.n_x, self.n_u
        k = np.arange(self.n_unodes)
        idx = np.concatenate([k[:, None] * nx + np.arange(nx)[None, :],
                              self.n_nodes * nx + k[:, None] * nu + np.arange(nu)[None, :]], axis=1)
        n = nx + nu
        self.hess_rows = np.repeat(idx[:, :, None], n, axis=2).ravel()
        self.hess_cols = np.repeat(idx[:, None, :], n, axis=1).ravel()

    def lagrangian_hessian(self, X, U, duals):
        """Curvature of sum_k duals_k' c_k, as blocks on the pattern ``(hess_rows, hess_cols)``.

        The Hessian of each RK4 map is approximated by the quadrature of the continuous one,
        h_k * d2(lam' f)/d(x, u)^2 at the node, which is consistent to first order in h.

        Parameters
        ----------
        X, U : ndarray
            Node states and controls.
        duals : ndarray
            Multipliers of the defects, shape ``(N n_x,)``, in the defects' own units.
        """
        from glidermpc.ocp.model import lagrangian_hessians

        lam = duals.reshape(self.N, self.n_x)
        K = self.n_unodes
        lam_nodes = np.zeros((K, self.n_x))
        lam_nodes[:self.N] += 0.5 * lam * self.h[:, None]
        if self.foh:
            lam_nodes[1:] += 0.5 * lam * self.h[:, None]
        else:
            lam_nodes += 0.5 * lam * self.h[:, None]
        H = lagrangian_hessians(self.model, X[:K], U, lam_nodes)
        return H.ravel()

    def _control_mass(self):
        """Mass matrix M with 1/2 ∫ u_j(t)^2 dt = 1/2 U_j' M U_j for the chosen control form."""
        h = self.h
        if not self.foh:
            k = np.arange(self.N)
            return CSCMatrix.from_coo(k, k, h, (self.N, self.N))
        main = np.zeros(self.N + 1)
        main[:-1] += h / 3.0
        main[1:] += h / 3.0
        k = np.arange(self.N)
        rows = np.concatenate([np.arange(self.N + 1), k, k + 1])
        cols = np.concatenate([np.arange(self.N + 1), k + 1, k])
        return CSCMatrix.from_coo(rows, cols, np.concatenate([main, h / 6.0, h / 6.0]), (self.N + 1, self.N + 1))

    # -- dynamics --------------------------------------------------------------------
    def propagate(self, X, U, sensitivities=False):
        """End states of every interval from the node states ``X`` ``(N + 1, n_x)`` under the
        control nodes ``U`` ``(n_unodes, n_u)``, with the Jacobians of :func:`rk4_interval` when
        ``sensitivities``."""
        u1 = U[1:] if self.foh else U
        return rk4_interval(self.model, X[:-1], U[:self.N], u1, self.h, self.substeps,
                            foh=self.foh, sensitivities=sensitivities)

    def constraints(self, X, U, jacobian=True):
        """Defects c_k = F_k(x_k, u_k, u_k+1) - x_{k+1} and their Jacobian on the fixed pattern.

        Parameters
        ----------
        X : ndarray
            Node states ``(N + 1, n_x)``.
        U : ndarray
            Control nodes ``(n_unodes, n_u)``.
        jacobian : bool
            Also return the Jacobian values in the order of ``jac_rows``/``jac_cols``.

        Returns
        -------
        tuple
            ``(c, values)``: c has shape ``(N n_x,)``; values is None without ``jacobian``.
        """
        F, Ax, Bu0, Bu1 = self.propagate(X, U, sensitivities=jacobian)
        c = (F - X[1:]).ravel()
        if not jacobian:
            return c, None
        parts = [Ax.ravel(), Bu0.ravel()]
        if self.foh:
            parts.append(Bu1.ravel())
        parts.append(self._minus_identity)
        return c, np.concatenate(parts)

    def control_function(self, U):
        """The control history u(t) that this transcription integrates, as a callable.

        Parameters
        ----------
        U : ndarray
            Control nodes ``(n_unodes, n_u)``.
        """
        t, U = self.t, np.asarray(U, float)
        if self.foh:
            def u_of_t(tq):
                tq = np.clip(tq, t[0], t[-1])
                return np.stack([np.interp(tq, t, U[:, j]) for j in range(U.shape[1])], axis=-1)
        else:
            def u_of_t(tq):
                k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 2)
                return U[k]
        return u_of_t

    def state_function(self, X, U):
        """The state history x(t), integrated from the nearest node before ``t`` with RK4.

        Parameters
        ----------
        X : ndarray
            Node states ``(N + 1, n_x)``.
        U : ndarray
            Control nodes ``(n_unodes, n_u)``.
        """
        t, X = self.t, np.asarray(X, float)
        u_of_t = self.control_function(U)

        def x_of_t(tq):
            tq = np.atleast_1d(np.asarray(tq, float))
            tq = np.clip(tq, t[0], t[-1])
            k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 2)
            dt = tq - t[k]
            out = X[k].copy()
            moving = dt > 0
            if np.any(moving):
                km = k[moving]
                u0 = u_of_t(t[km])
                u1 = u_of_t(tq[moving])
                steps = max(1, int(math.ceil(dt[moving].max() / self.transcription.max_substep)))
                # u1 at the query time makes the linear hold over [t_k, tq] exact for foh
                out[moving] = rk4_interval(self.model, X[km], u0, u1, dt[moving], steps,
                                           foh=self.foh, sensitivities=False)[0]
            return out
        return x_of_t
