"""Assemble the SCP's trust-region subproblem directly as a sparse QP with a fixed pattern.

Variables, all scaled by the model's typical magnitudes: the step ``d`` in ``z`` (states and
controls at the nodes), and the virtual control ``nu = nu_plus - nu_minus`` on each defect row.

    minimise   1/2 d' Ps d + qs' d + 1/(2 r^2) |d|^2 + w'(nu_plus + nu_minus)
    subject to Js d - nu_plus + nu_minus = -c / E          (linearised defects, scaled by E)
               lo <= d <= hi                             (bounds, scaled)
               nu_plus, nu_minus >= 0

with w each defect row's L1 weight (the SCP's merit weighs the defects the same way).

The trust region of radius r enters through its multiplier, as the proximal term
1/(2 r^2) |d|^2 (the Levenberg-Marquardt form of an L2 trust region): the subproblem stays a
QP, it is strongly convex in d, and the step shrinks smoothly in every direction instead of
jumping to the corners of a box.

With second-order information, Ps also holds the dynamics' Lagrangian curvature H (weighted by
the last duals) plus sigma Js'Js, and qs the term sigma Js'(c / E). On the linearised defects
(Js d = -c / E) the added term is zero, so the step is the SQP step; elsewhere it lifts H to a
positive definite matrix (Finsler's lemma), which keeps the QP convex without clipping the
curvature that Newton's method needs. sigma grows tenfold until a Cholesky factorisation
succeeds (:mod:`glidermpc.ocp.qp.convexity`).

The matrix A = [[Js, -I, I], [I]] keeps one sparsity pattern for every iteration: only the
values of Js and the vectors change, so OSQP is set up once and then updated.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from glidermpc.ocp.memo import StructureCache
from glidermpc.ocp.qp.convexity import convexity_method, convexity_test
from glidermpc.ocp.qp.csc import CSCMatrix, coo_of

__all__ = ["QPData", "TrajectoryStructure", "TrustRegionQP", "CONTROL_TRUST_WEIGHT", "GAUSS_NEWTON_WEIGHT",
           "GAUSS_NEWTON_WEIGHT_MAX"]

#: Weight of the controls in the trust-region metric, relative to the states'.
CONTROL_TRUST_WEIGHT = 1e-2
#: First weight sigma of the Gauss-Newton term sigma J'J that makes the curvature convex
#: (normalised cost per squared scaled defect); raised tenfold until the Hessian is definite.
GAUSS_NEWTON_WEIGHT = 10.0
#: Largest sigma tried before the dynamics' curvature is dropped for an iteration. The curvature
#: scales with the defects' multipliers: on the rigid body near its shortest tf (31-33 s, the
#: angle of attack on its 7 deg bound) they reach 2e5-2e6 and sigma needs 1e7-1e9. With 1e6 the
#: curvature was dropped at every iteration there, the steps were first order, and 31 s ended at
#: its iteration limit after 35 s; with 1e10 it converges (87 iterations) to IPOPT's optimum.
GAUSS_NEWTON_WEIGHT_MAX = 1e10

#: Largest typical magnitude of a control the QP takes [its unit]: the cost's curvature goes as
#: its square, which must stay finite.
MAX_CONTROL_SCALE = 1e100


@dataclass
class QPData:
    """min 1/2 x'Px + q'x  s.t.  l <= A x <= u, with P, A in CSC of a fixed pattern.

    Attributes
    ----------
    P : CSCMatrix or scipy.sparse.csc_matrix
        Upper triangle of the Hessian.
    q : ndarray
        Linear term.
    A : CSCMatrix or scipy.sparse.csc_matrix
        Constraint matrix (its ``data`` is refreshed in place each iteration).
    l, u : ndarray
        Constraint bounds; ``l == u`` marks an equality.
    n_eq : int
        The first ``n_eq`` rows are the defect equalities.
    n_virtual : int
        When > 0, the last ``2 n_virtual`` variables are the virtual controls ``nu_plus,
        nu_minus`` of the defect rows (each with the L1 weight in ``q``), and the rows after
        the defects bound every variable in order. A backend may then solve the hard QP (no
        virtual control) first; its solution is the elastic QP's whenever the defects'
        multipliers stay below the L1 weight (exact penalty).
    structure : TrajectoryStructure, optional
        What the transcription says about the variables and the defect rows.
    """

    P: "CSCMatrix"
    q: np.ndarray
    A: "CSCMatrix"
    l: np.ndarray
    u: np.ndarray
    n_eq: int
    n_virtual: int = 0
    structure: "TrajectoryStructure | None" = None

    def family(self) -> tuple:
        """A key shared by the QPs of one pattern (sizes, row split, entry counts, and whether a
        transcription described it): what a backend sets up once per family."""
        return (self.P.shape, self.A.shape, self.n_eq, self.n_virtual, self.P.nnz, self.A.nnz, self.structure is None)

    def equality_entries(self):
        """A's entries ``(rows, cols, positions)`` in its equality rows, when the rows after
        those bound one variable each, in order, with coefficient 1 (the trust-region QP's
        ``[J; I]``); else None."""
        n = self.P.shape[0]
        if self.A.shape[0] != self.n_eq + n:
            return None
        rows, cols, values = coo_of(self.A)
        box = rows >= self.n_eq
        if not (np.count_nonzero(box) == n and np.array_equal(rows[box] - self.n_eq, cols[box])
                and np.all(values[box] == 1.0)):
            return None
        return rows[~box], cols[~box], np.flatnonzero(~box)


@dataclass(frozen=True)
class TrajectoryStructure:
    """What a transcription tells QP backends about a trajectory QP's step variables.

    Attributes
    ----------
    stages : ndarray
        The node of each step variable; P couples only a node's variables with its own node's
        and its neighbours'.
    chain : ndarray or None
        For a shooting transcription's defects: the column that each defect row sets (its
        coefficient is -1, and its other columns are free ones or columns that earlier rows
        set), which lets a backend eliminate them (:mod:`glidermpc.ocp.qp.condensed`).
    chain_block : int
        Defect rows per link of the chain (the states of one node).
    """

    stages: np.ndarray
    chain: np.ndarray | None = None
    chain_block: int = 0


#: Patterns of the QPs built so far, by structure (solving the same problem family again, or a
#: continuation's next tf, skips building them: a third of a warm solve otherwise).
_PATTERNS = StructureCache()


class _QPPattern:
    """The sparsity structure of one family of trust-region QPs, and where each term's values go.

    P holds the whole diagonal of d, the cost's entries, the dynamics' curvature blocks and the
    Gauss-Newton term J'J of the defects (pairs of Jacobian entries on one row); A is
    ``[[Js, -I, I], [I]]``.
    """

    def __init__(self, disc, nz, nc, n_var, free, cost_rows, cost_cols, second_order, stages):
        diag = np.arange(nz)
        hr, hc = disc.hess_rows, disc.hess_cols
        self.hess_keep = (hr <= hc) & free[hr] & free[hc]
        if not second_order:
            self.hess_keep[:] = False
        pair_a, pair_b = _row_pairs(disc.jac_rows, disc.jac_cols) if second_order else \
            (np.zeros(0, np.int64), np.zeros(0, np.int64))
        keep = free[disc.jac_cols[pair_a]] & free[disc.jac_cols[pair_b]]
        self.pair_a, self.pair_b = pair_a[keep], pair_b[keep]
        jr_pair, jc_pair = disc.jac_cols[self.pair_a], disc.jac_cols[self.pair_b]
        rows = np.concatenate([cost_rows, diag, hr[self.hess_keep], jr_pair])
        cols = np.concatenate([cost_cols, diag, hc[self.hess_keep], jc_pair])
        self.P = CSCMatrix.from_coo(rows, cols, 1.0, (n_var, n_var))
        self.cost_positions = self._positions(cost_rows, cost_cols)
        self.diag_positions = self._positions(diag, diag)
        self.hess_positions = self._positions(hr[self.hess_keep], hc[self.hess_keep])
        self.pair_positions = self._positions(jr_pair, jc_pair)
        self.band = convexity_test(self.P, nz, stages) if second_order else None
        eye_c = np.arange(nc)
        rows = np.concatenate([disc.jac_rows, eye_c, eye_c, nc + np.arange(n_var)])
        cols = np.concatenate([disc.jac_cols, nz + eye_c, nz + nc + eye_c, np.arange(n_var)])
        nnz = rows.size
        tagged = CSCMatrix.from_coo(rows, cols, np.arange(1, nnz + 1, dtype=float), (nc + n_var, n_var))
        if tagged.nnz != nnz:
            raise ValueError("the discretisation's Jacobian pattern has duplicate entries")
        self.A_perm = tagged.data.astype(np.int64) - 1
        self.A = tagged

    def _positions(self, rows, cols):
        """Positions in ``P.data`` of the entries (rows, cols) of its pattern."""
        P = self.P
        n = P.shape[0]
        keys = P.column_indices() * n + P.indices
        return np.searchsorted(keys, np.asarray(cols, np.int64) * n + np.asarray(rows, np.int64))


def _row_pairs(rows, cols):
    """Index pairs (a, b) of Jacobian entries on the same row with cols[a] <= cols[b]."""
    order = np.argsort(rows, kind="stable")
    counts = np.bincount(rows)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    per_entry = counts[rows[order]]
    a = np.repeat(order, per_entry)
    offset = np.arange(a.size) - np.repeat(np.cumsum(per_entry) - per_entry, per_entry)
    b = order[starts[rows[a]] + offset]
    keep = cols[a] <= cols[b]
    return a[keep], b[keep]


class TrustRegionQP:
    """Builds the trust-region QP of one discretisation; refreshes its values each iteration.

    Parameters
    ----------
    disc : Discretization
        The transcription bound to the problem.
    cost : QuadraticCost
        The problem's cost on ``z``.
    penalty : float
        First L1 weight w of every defect row's scaled virtual control (:meth:`set_weights`
        gives each row its own), in units of the normalised cost (the cost divided by its
        largest scaled curvature, ``cost_scale``).
    second_order : bool
        Make room for the dynamics' curvature and the Gauss-Newton term in P's pattern (the
        SCP's ``second_order`` setting); without it P holds only the cost and the trust term.
    u_scale : array_like, optional
        The controls' typical magnitudes, shape ``(n_u,)``, > 0; default the model's
        (``model.u_scale``). The states keep the model's.
    """

    def __init__(self, disc, cost, penalty: float, second_order: bool = True, u_scale=None):
        self.disc, self.cost, self.penalty = disc, cost, float(penalty)
        prob, model = disc.problem, disc.model
        nz, nc = disc.n_z, disc.n_constraints
        self.n_z, self.n_c = nz, nc
        self.n_var = nz + 2 * nc
        u_scale = model.u_scale if u_scale is None else np.asarray(u_scale, float)
        if u_scale.shape != (disc.n_u,) or not np.all((u_scale > 0) & (u_scale <= MAX_CONTROL_SCALE)):
            raise ValueError(f"u_scale must be {disc.n_u} typical magnitudes in (0, {MAX_CONTROL_SCALE:g}], "
                             f"got {u_scale!r}")
        self.z_scale = disc.pack(np.broadcast_to(model.x_scale, (disc.n_nodes, disc.n_x)),
                                 np.broadcast_to(u_scale, (disc.n_unodes, disc.n_u)))
        self.c_scale = disc.constraint_scale
        self._jac_factor = self.z_scale[disc.jac_cols] / self.c_scale[disc.jac_rows]
        # the cost's upper triangle in scaled variables, entry by entry (no sparse products)
        P_rows, P_cols, P_vals = coo_of(cost.P)
        upper = (P_rows <= P_cols) & (P_vals != 0)
        cost_rows, cost_cols = P_rows[upper], P_cols[upper]
        cost_vals = P_vals[upper] * self.z_scale[cost_rows] * self.z_scale[cost_cols]
        curvature = cost_vals[cost_rows == cost_cols]
        # the cost is divided by its typical curvature, so that a trust radius of 1 and the
        # penalty mean the same whatever the weights R and Q are
        self.cost_scale = float(curvature.max()) if curvature.size and curvature.max() > 0 else 1.0
        cost_vals = cost_vals / self.cost_scale
        self.z_lo, self.z_hi, self.z_fixed = self._variable_bounds(prob, disc)
        free = ~self.z_fixed
        stages = disc.stage_of_variables()
        pattern = _PATTERNS.get(lambda: _QPPattern(disc, nz, nc, self.n_var, free, cost_rows, cost_cols, second_order,
                                                   stages),
                                nz, nc, second_order, free, cost_rows, cost_cols, disc.hess_rows, disc.hess_cols,
                                disc.jac_rows, disc.jac_cols, stages, convexity_method())
        chain = getattr(disc, "defect_state_columns", None)
        self.structure = TrajectoryStructure(stages, chain, disc.n_x if chain is not None else 0)
        hr, hc = disc.hess_rows, disc.hess_cols
        self._hess_keep = pattern.hess_keep
        self._pair_a, self._pair_b = pattern.pair_a, pattern.pair_b
        self.P = pattern.P.copy()          # its values are this problem's own
        self._P_base = np.zeros(self.P.nnz)
        np.add.at(self._P_base, pattern.cost_positions, cost_vals)
        self._P_diag = pattern.diag_positions
        self._hess_pos = pattern.hess_positions
        self._hess_scale = (self.z_scale[hr] * self.z_scale[hc])[self._hess_keep]
        self._pair_pos = pattern.pair_positions
        self._free_cols = free[disc.jac_cols]
        self._band = pattern.band
        self.sigma = GAUSS_NEWTON_WEIGHT
        self._q_base = None
        self._Js = None
        # the trust region is measured on the states, where the dynamics' nonlinearity shows;
        # controls act through the linearised dynamics and carry their own cost curvature
        self.trust_weights = np.ones(nz)
        self.trust_weights[disc.n_nodes * disc.n_x:] = CONTROL_TRUST_WEIGHT
        self._perm = pattern.A_perm
        self._values = np.concatenate([np.zeros(disc.jac_rows.size), -np.ones(nc), np.ones(nc),
                                       np.ones(self.n_var)])
        self.A = pattern.A.copy()
        self.A.data = self._values[self._perm]
        self.weights = np.full(nc, self.penalty)     # each defect row's L1 weight
        self.q_nu = np.full(2 * nc, self.penalty)
        self._first_node = None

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

    def set_initial_state(self, x0) -> None:
        """Fix the first node's states at ``x0`` (receding horizon: the pattern stays).

        Parameters
        ----------
        x0 : array_like
            Initial state, shape ``(n_x,)``; it may lie outside the state bounds.
        """
        if self._first_node is None:
            disc = self.disc
            X = np.zeros((disc.n_nodes, disc.n_x))
            X[0] = 1.0
            self._first_node = disc.pack(X, np.zeros((disc.n_unodes, disc.n_u))) > 0
        self.z_lo[self._first_node] = self.z_hi[self._first_node] = np.asarray(x0, float)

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
            units of the normalised cost. It is kept whole on the null space of the linearised
            defects and convexified by sigma J'J elsewhere (see :attr:`sigma`).
        """
        nc = self.n_c
        P = self.P.data
        P[:] = self._P_base
        trust = self.trust_weights / radius ** 2
        P[self._P_diag] += trust
        Js = jac_values * self._jac_factor
        self._values[:jac_values.size] = Js
        self.A.data = self._values[self._perm]
        self._Js = Js
        self._q_base = self.z_scale * self.cost.gradient(z) / self.cost_scale
        if curvature is None:
            self.sigma = 0.0
        else:
            np.add.at(P, self._hess_pos, curvature[self._hess_keep] * self._hess_scale)
            self.sigma = self._convexify(P, Js, trust)
        rhs = -c / self.c_scale
        s = self.z_scale
        lo_d = (self.z_lo - z) / s
        hi_d = np.maximum((self.z_hi - z) / s, lo_d)
        l = np.concatenate([rhs, lo_d, np.zeros(2 * nc)])
        u = np.concatenate([rhs, hi_d, np.full(2 * nc, np.inf)])
        return QPData(self.P, self._linear_term(rhs), self.A, l, u, nc, nc, structure=self.structure)

    def adapt_to(self, backend) -> None:
        """Let ``backend`` judge convexity its own way, where it offers a ``convexity_test(qp)``.

        The condensed method solves on the defects' null space, where sigma J'J vanishes: its
        test (the reduced Hessian's Cholesky factorisation) is one per iteration, whatever
        sigma, and its solve reuses the factorisation.
        """
        maker = getattr(backend, "convexity_test", None)
        if maker is None or self._band is None:
            return
        test = maker(self)
        if test is not None:
            self._band = test

    def hard_pattern(self) -> QPData:
        """The pattern of the hard QP (no virtual controls): P and A's leading blocks, no values."""
        nz, nc = self.n_z, self.n_c
        return QPData(self.P.leading(nz, nz), None, self.A.leading(nc + nz, nz), None, None, nc,
                      structure=self.structure)

    def _convexify(self, P, Js, trust) -> float:
        """Add sigma J'J (zero on the linearised defects) until the step's Hessian is positive definite.

        On the null space of the defects' Jacobian the Lagrangian's curvature is kept exactly,
        as Newton's method wants it; the Gauss-Newton term sigma J'J lifts the other directions
        (Finsler's lemma). If even the largest sigma does not do it, the curvature is dropped
        for this iteration. Returns the sigma used (0 when dropped).
        """
        jtj = Js[self._pair_a] * Js[self._pair_b]
        base = P.copy()
        sigma = max(GAUSS_NEWTON_WEIGHT, self.sigma / 10.0)
        # a test on the null space of the defects is blind to sigma: one try decides
        largest = sigma if getattr(self._band, "null_space", False) else GAUSS_NEWTON_WEIGHT_MAX
        while sigma <= largest:
            P[:] = base
            np.add.at(P, self._pair_pos, sigma * jtj)
            if self._band.positive_definite(P):
                return sigma
            sigma *= 10.0
        P[:] = self._P_base
        P[self._P_diag] += trust
        return 0.0

    def _linear_term(self, rhs):
        """q for the defect right-hand side ``rhs`` (-c / E); sigma J'J's linear part follows it."""
        q = self._q_base
        if self.sigma > 0:
            q = q - self.sigma * np.bincount(self.disc.jac_cols, weights=self._Js * rhs[self.disc.jac_rows]
                                             * self._free_cols, minlength=self.n_z)
        return np.concatenate([q, self.q_nu])

    def with_defects(self, data: QPData, c) -> QPData:
        """The same QP with the defects ``c`` on the right-hand side (a second-order correction).

        Parameters
        ----------
        data : QPData
            The QP of this iteration (changed in place).
        c : ndarray
            The defects the linearised constraints should cancel.
        """
        rhs = -c / self.c_scale
        data.l[:self.n_c] = data.u[:self.n_c] = rhs
        data.q = self._linear_term(rhs)
        return data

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
        """Merit: normalised cost plus the weighted L1 penalty on the scaled defects.

        Parameters
        ----------
        z : ndarray
            Point.
        c : ndarray
            Defects at ``z``.
        """
        return self.cost.value(z) / self.cost_scale + float(self.weights @ np.abs(c / self.c_scale))

    def model_merit(self, z_new, nu) -> float:
        """The subproblem's merit of a step to ``z_new`` with scaled virtual control ``nu``."""
        return self.cost.value(z_new) / self.cost_scale + float(self.weights @ np.abs(nu))

    def set_penalty(self, penalty: float) -> None:
        """Give every defect row the L1 weight ``penalty`` (only the QP's linear term changes)."""
        self.set_weights(np.full(self.n_c, float(penalty)))

    def set_weights(self, weights) -> None:
        """Give each defect row its own L1 weight (only the QP's linear term changes).

        Parameters
        ----------
        weights : ndarray
            Weights of the scaled defects, shape ``(n_c,)``, > 0, in normalised cost units.
        """
        w = np.asarray(weights, dtype=float)
        if w.shape != (self.n_c,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"weights must be {self.n_c} finite numbers > 0 (one per defect row), "
                             f"got shape {w.shape}")
        self.weights = w.copy()
        self.penalty = float(self.weights.max(initial=0.0))
        self.q_nu[:self.n_c] = self.weights
        self.q_nu[self.n_c:] = self.weights
