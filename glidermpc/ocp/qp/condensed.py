"""The trajectory QP condensed: the defects eliminated along their chain, in numpy alone.

A shooting transcription's defect rows form a chain: row block k sets the states of node k + 1
(coefficient -1) from node k's states and the controls. Solving the chain for those states
leaves a dense QP in the free controls alone,

    minimise 1/2 w' H w + g' w   subject to   E w = e  (the fixed states: the target),
                                              lower <= w <= upper  (the controls' bounds),

with H = Z' P Z on the null space Z of the defects. The chain is solved for every node at once
by a log-depth scan (:class:`glidermpc.ocp.scan.LinearChain`), H is formed by node blocks, and
the controls' bounds are met by a primal-dual active-set method warm-started from the last QP's
active set. The defects' multipliers come back from the states' stationarity by the same scan
run backwards. Nothing here imports scipy, which is the point: a one-shot solve then starts in a
fraction of the time (the command line's ``pullup`` and ``steady``).

It takes the hard QP of the SCP's subproblem (rows: the defects, then one bound row per
variable). The states' bounds are checked after the solve: a QP where one binds, with more free
inputs than :data:`MAX_INPUTS`, or without a chain goes to OSQP (a solution that meets every
state's bound without them is the bounded QP's too); a hard QP it cannot solve (infeasible:
the elastic QP decides, by Clarabel) is reported as failed, and any other failure goes to
Clarabel, counted in ``fallbacks``. Every solution is checked against the full QP's optimality conditions.
"""
from __future__ import annotations

import time

import numpy as np

from glidermpc.ocp.qp.backends import OSQPBackend, QPSolution, _data_problem
from glidermpc.ocp.qp.convexity import StageBlocks
from glidermpc.ocp.scan import LinearChain

__all__ = ["CondensedBackend", "ChainCondenser", "ReducedHessianTest", "MAX_INPUTS", "PIVOT_TOLERANCE",
           "ACTIVE_SET_PASSES", "KKT_TOLERANCE"]

#: Most variables the chain does not set (the controls and the first node's states) that the
#: dense reduced Hessian is built for: it costs O(n_c n_w^2) to form and O(n_w^3) to
#: factorise, which passes OSQP's sparse solve beyond a few hundred.
MAX_INPUTS = 400
#: Pivot, relative to the largest entry, below which the remaining rows of the fixed states'
#: constraints depend on the others (their values are then checked, not solved for).
PIVOT_TOLERANCE = 1e-12
#: Most passes of the active-set method on the inputs' bounds before the QP goes to OSQP (a
#: warm start from the last QP's active set settles in two or three).
ACTIVE_SET_PASSES = 30
#: Largest relative residual of the full QP's optimality conditions (stationarity against the
#: size of the gradient, the defects against their right-hand side) that a solution may keep.
KKT_TOLERANCE = 1e-7


class ChainCondenser:
    """The pattern of one family of hard QPs ``[J; I]`` with a defect chain, and its elimination.

    Parameters
    ----------
    data : QPData
        A hard QP (no virtual controls) whose ``structure`` names the column each defect row
        sets and the node of each variable.
    """

    def __init__(self, data):
        self.suitable = False
        nc, n = data.n_eq, data.P.shape[0]
        st = data.structure
        if st is None or st.chain is None or data.n_virtual:
            return
        b = int(st.chain_block)
        equalities = data.equality_entries()
        if b <= 0 or nc % b or st.stages.size != n or equalities is None:
            return
        jr, jc, j_positions = equalities
        dep = np.asarray(st.chain, np.int64)
        is_dep = np.zeros(n, bool)
        is_dep[dep] = True
        link_of = np.full(n, -1, np.int64)
        link_of[dep] = np.arange(nc) // b
        slot_of = np.zeros(n, np.int64)
        slot_of[dep] = np.arange(nc) % b
        at_dep = jc == dep[jr]
        prior = is_dep[jc] & ~at_dep
        if np.count_nonzero(at_dep) != nc or np.any(link_of[jc[prior]] != jr[prior] // b - 1):
            return
        independent = np.flatnonzero(~is_dep)
        if independent.size > MAX_INPUTS:
            return
        self.blocks = StageBlocks(data.P, n, st.stages)
        if not self.blocks.suitable:
            return
        position = np.full(n, -1, np.int64)
        position[independent] = np.arange(independent.size)
        self.n, self.n_c, self.chain_block, self.links = n, nc, b, nc // b
        self.dep, self.independent = dep, independent
        self.j_positions, self.j_rows, self.j_cols = j_positions, jr, jc
        self.at_dep, self.prior, self.free_entry = at_dep, prior, ~is_dep[jc]
        self.L_index = jr[prior] * b + slot_of[jc[prior]]
        self.JI_index = jr[self.free_entry] * independent.size + position[jc[self.free_entry]]
        self.suitable = True
        self._chain_key = self._reduced_key = None
        #: the inputs' bounds in the last solve (-1 lower, +1 upper, 0 none): the next QP's start
        self.active = np.zeros(0, np.int8)
        #: the null-space convexity tests of the trust-region QPs this family serves
        self.tests = []

    def _chain(self, J_values, fixed):
        """The chain's transitions L and its solution T (d_dep = T d_independent - (I - L)^-1 r),
        and the elimination of the fixed states."""
        key = (J_values.tobytes(), fixed.tobytes())
        if key != self._chain_key:
            b, K, nI = self.chain_block, self.links, self.independent.size
            L = np.zeros(K * b * b)
            L[self.L_index] = J_values[self.prior]
            JI = np.zeros(self.n_c * nI)
            JI[self.JI_index] = J_values[self.free_entry]
            L = L.reshape(K, b, b)
            self.L = L
            self.forward = LinearChain(L)
            reverse = np.zeros_like(L)
            reverse[1:] = L[:0:-1].transpose(0, 2, 1)
            self.backward = LinearChain(reverse)
            self.T = self.forward.solve(JI.reshape(K, b, nI)).reshape(self.n_c, nI)
            w_of = np.flatnonzero(~fixed[self.independent])
            self.set_dep = np.flatnonzero(fixed[self.dep])
            self.fixed_states = _Elimination(self.T[np.ix_(self.set_dep, w_of)])
            if self.active.size != w_of.size:
                self.active = np.zeros(w_of.size, np.int8)
            self._chain_key = key
            self._reduced_key = None
        return self.T

    def _reduced(self, P_values, fixed):
        """The Hessian H = Z' P Z on the free inputs, or None when it is not definite on the fixed
        states' null space (the test is H_E's Cholesky factorisation, H_E cached, and P's node
        blocks kept for the solve)."""
        key = (P_values.tobytes(), self._chain_key)
        if key == self._reduced_key:
            return self._H
        ind, blocks = self.independent, self.blocks
        w_of = np.flatnonzero(~fixed[ind])
        Tw = self.T[:, w_of]
        S, bs = blocks.n_stages, blocks.block
        Z = np.zeros((S * bs, w_of.size))
        Z[blocks.flat[ind[w_of]], np.arange(w_of.size)] = 1.0
        Z[blocks.flat[self.dep]] = Tw
        Z = Z.reshape(S, bs, w_of.size)
        self._P_blocks = blocks.blocks(P_values)
        PZ = blocks.multiply(*self._P_blocks, Z).reshape(S * bs, w_of.size)
        H = PZ[blocks.flat[ind[w_of]]] + Tw.T @ PZ[blocks.flat[self.dep]]
        self._H_E = self.fixed_states.reduce(H)
        try:
            np.linalg.cholesky(self._H_E)
        except np.linalg.LinAlgError:
            H = None
        self._H, self._reduced_key = H, key
        return H

    def _times_P(self, x):
        """``P x`` for the symmetric P of the last :meth:`_reduced`, by its node blocks."""
        blocks = self.blocks
        X = np.zeros(blocks.n_stages * blocks.block)
        X[blocks.flat] = x
        Y = blocks.multiply(*self._P_blocks, X.reshape(blocks.n_stages, blocks.block, 1))
        return Y.reshape(-1)[blocks.flat]

    def solve(self, P_values, q, A_values, l, u):
        """The hard QP's solution as ``(x, y, status)`` (``x`` None on failure).

        Returns None when the QP's values do not fit the method (a state's bound that binds, a
        set coefficient that is not -1, defect rows that are not equalities).

        Parameters
        ----------
        P_values, A_values : ndarray
            Values of P (upper triangle) and A on the pattern this condenser was built for.
        q : ndarray
            Linear term.
        l, u : ndarray
            Row bounds: the defects' right-hand side, then each variable's bounds.
        """
        nc, n = self.n_c, self.n
        J_values = A_values[self.j_positions]
        lo, hi = l[nc:], u[nc:]
        fixed = lo == hi
        bounded = ~fixed & (np.isfinite(lo) | np.isfinite(hi))
        if not np.all(J_values[self.at_dep] == -1.0) or not np.array_equal(l[:nc], u[:nc]):
            return None
        r = u[:nc]
        T = self._chain(J_values, fixed)
        H = self._reduced(P_values, fixed)
        if H is None:
            return None, None, "condensed: the reduced Hessian is not positive definite"
        ind, D = self.independent, self.dep
        w_of, f_of = np.flatnonzero(~fixed[ind]), np.flatnonzero(fixed[ind])
        W, F = ind[w_of], ind[f_of]
        Tw = T[:, w_of]
        s = T[:, f_of] @ lo[F] + self.forward.solve(-r.reshape(self.links, self.chain_block)).ravel()
        d0 = np.zeros(n)
        d0[F] = lo[F]
        d0[D] = s
        v0 = self._times_P(d0) + q
        g = v0[W] + Tw.T @ v0[D]
        set_dep = self.set_dep
        targets = lo[D[set_dep]] - s[set_dep]
        rows = self.fixed_states.rows
        solved = _active_set_qp(H, g, Tw[set_dep[rows]], targets[rows], lo[W], hi[W], self.active)
        if solved is None:
            # the active set did not settle (or the bounds leave the fixed states unreachable):
            # OSQP decides, with the whole Hessian definite (a bounded family's test)
            self.active = np.zeros_like(self.active)
            return None
        w, nu_rows, self.active = solved
        nu = np.zeros(set_dep.size)
        nu[rows] = nu_rows
        missed = np.abs(Tw[set_dep] @ w - targets).max(initial=0.0) / (1.0 + np.abs(targets).max(initial=0.0))
        if not missed <= KKT_TOLERANCE:
            return None, None, f"condensed: the fixed states cannot be met (hard QP infeasible; off by {missed:.1e})"
        d = d0
        d[W] = w
        d[D] = Tw @ w + s
        bounded_states = D[bounded[D]]
        if np.any(d[bounded_states] < lo[bounded_states]) or np.any(d[bounded_states] > hi[bounded_states]):
            # a state's bound binds: the method knows only the inputs' bounds, so OSQP decides
            return None
        # the defects' multipliers from the stationarity of the states they set: lam_k = h_k +
        # L_{k+1}' lam_{k+1}, the chain run backwards
        v = self._times_P(d) + q
        h = v[D].copy()
        h[set_dep] += nu
        lam = self.backward.solve(h.reshape(self.links, self.chain_block)[::-1])[::-1].ravel()
        y_box = -(v + np.bincount(self.j_cols, weights=J_values * lam[self.j_rows], minlength=n))
        # a lower bound's multiplier is <= 0, an upper one's >= 0 (active is -1, +1 or 0)
        wrong_sign = np.maximum(-self.active * y_box[W], 0.0)
        inactive = self.active == 0
        stationarity = max(np.abs(y_box[W][inactive]).max(initial=0.0), wrong_sign.max(initial=0.0)) / \
            (1.0 + np.abs(v).max())
        defects = np.bincount(self.j_rows, weights=J_values * d[self.j_cols], minlength=nc) - r
        primal = np.abs(defects).max(initial=0.0) / (1.0 + np.abs(r).max(initial=0.0))
        if not (np.isfinite(stationarity) and np.isfinite(primal)) or max(stationarity, primal) > KKT_TOLERANCE:
            return None, None, (f"condensed: inaccurate solution (stationarity {stationarity:.1e}, "
                                f"defects {primal:.1e})")
        y_box[W[inactive]] = 0.0
        y_box[D] = 0.0
        y_box[D[set_dep]] = nu
        return d, np.concatenate([lam, y_box]), "solved"


class _Elimination:
    """The null space of the fixed states' rows ``E w = e``, for the definiteness test.

    Basis columns B are chosen by Gaussian elimination with complete pivoting, one per
    independent row of E; a row that no input moves (a held actuator's state, say) is left out
    (``rows`` are the independent ones), and its value is checked after the solve.

    Parameters
    ----------
    E : ndarray
        ``(m, n)`` rows of the fixed states in the inputs.
    """

    def __init__(self, E):
        m, n = E.shape
        work = np.array(E, float)
        scale = np.abs(work).max(initial=0.0)
        left = np.ones(m, bool)
        rows, cols = [], []
        for _ in range(m):                  # one pass per fixed state (a few), not per node
            size = np.where(left[:, None], np.abs(work), -1.0)
            r, c = np.unravel_index(np.argmax(size), size.shape)
            if size[r, c] <= PIVOT_TOLERANCE * scale:
                break
            rows.append(r)
            cols.append(c)
            left[r] = False
            work[left] -= np.outer(work[left, c] / work[r, c], work[r])
        self.rows, self.basis = np.array(rows, np.int64), np.array(cols, np.int64)
        others = np.ones(n, bool)
        others[self.basis] = False
        self.others = np.flatnonzero(others)
        E_B = E[np.ix_(self.rows, self.basis)]
        self.X = np.linalg.solve(E_B, E[np.ix_(self.rows, self.others)]) if rows else np.zeros((0, self.others.size))

    def reduce(self, H):
        """H on the null space of E: ``Q' H Q`` with ``Q = [-X; I]`` (rows B, then the others)."""
        B, N, X = self.basis, self.others, self.X
        HX = H[np.ix_(N, B)] @ X
        return H[np.ix_(N, N)] - HX - HX.T + X.T @ H[np.ix_(B, B)] @ X


def _active_set_qp(H, g, E, e, lower, upper, active):
    """min 1/2 w'Hw + g'w s.t. E w = e, lower <= w <= upper, by a primal-dual active-set method.

    Each pass solves the equality QP (its KKT system) with the active inputs on their bounds,
    then frees those whose multiplier has the wrong sign and binds those beyond a bound. It
    starts from ``active`` (-1 lower, +1 upper, 0 free: the last QP's, which an SCP's next QP
    mostly shares) and returns ``(w, nu, active)``, or None when the set did not settle within
    :data:`ACTIVE_SET_PASSES` or the system was singular.
    """
    n, m = g.size, e.size
    state = np.where(np.isfinite(lower) | np.isfinite(upper), active, 0).astype(np.int8)
    for _ in range(ACTIVE_SET_PASSES):
        w = np.where(state < 0, lower, np.where(state > 0, upper, 0.0))
        free = state == 0
        bound = ~free
        nf = int(free.sum())
        K = np.zeros((nf + m, nf + m))
        K[:nf, :nf] = H[np.ix_(free, free)]
        K[:nf, nf:] = E[:, free].T
        K[nf:, :nf] = E[:, free]
        rhs = np.concatenate([-g[free] - H[np.ix_(free, bound)] @ w[bound], e - E[:, bound] @ w[bound]])
        try:
            sol = np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:
            return None
        w[free] = sol[:nf]
        nu = sol[nf:]
        slope = H @ w + g + E.T @ nu
        new = np.zeros_like(state)
        new[(state < 0) & (slope > 0)] = -1
        new[(state > 0) & (slope < 0)] = 1
        beyond = np.maximum(lower - w, w - upper)
        beyond[~free] = 0.0
        # bind the inputs beyond a bound, the farthest first, while enough stay free to meet the
        # fixed states: binding all at once can leave too few, and the passes then go round
        room = max(int(np.count_nonzero(new == 0)) - m, 0)
        order = np.argsort(-beyond)[:room]
        order = order[beyond[order] > 0]
        new[order] = np.where(w[order] < lower[order], -1, 1)
        if np.array_equal(new, state):
            if np.any(beyond > 0):
                return None            # bounds violated that no free input is left to take
            return w, nu, state
        state = new
    return None


class ReducedHessianTest:
    """Definiteness of a trust-region QP's Hessian on the null space of its linearised defects.

    It is the reduced Hessian's Cholesky test, which :class:`CondensedBackend` then reuses for
    the solve (the same condenser caches it). Once one of these QPs has gone elsewhere (OSQP, or
    Clarabel's elastic QP: ``full_space`` set), it tests the whole Hessian, as they need it.
    """

    def __init__(self, condenser, qp):
        self.condenser, self.qp = condenser, qp
        self.full_space = False
        self._full_test = None
        self._fixed = qp.z_fixed

    @property
    def null_space(self) -> bool:
        """True while the test is on the defects' null space (then sigma plays no part)."""
        return not self.full_space

    def positive_definite(self, data) -> bool:
        """Whether the Hessian with P's values ``data`` (at the QP's current Jacobian) is definite
        on the defects' null space (or on the whole space, once ``full_space``)."""
        if self.full_space:
            if self._full_test is None:
                from glidermpc.ocp.qp.convexity import convexity_test

                self._full_test = convexity_test(self.qp.P, self.qp.n_z, self.qp.structure.stages)
            return self._full_test.positive_definite(data)
        c = self.condenser
        c._chain(self.qp.A.data[c.j_positions], self._fixed)
        return c._reduced(data, self._fixed) is not None


class CondensedBackend(OSQPBackend):
    """The condensed method on the hard QP, OSQP for what it does not take, Clarabel after a failure.

    Parameters
    ----------
    fallback : bool
        Hand a QP it cannot solve to Clarabel. Default True.
    """

    name = "condensed"

    def __init__(self, fallback: bool = True):
        super().__init__(fallback=fallback)
        self._condensers = {}
        self.condensed_solves = 0

    def convexity_test(self, qp):
        """The null-space test for the trust-region QP ``qp``, or None (then the whole Hessian must
        be definite). Only a family without bounds gets it: with bounds, steps the hard QP cannot
        take go to Clarabel's elastic QP, which needs the whole Hessian definite."""
        condenser = self._condenser(qp.hard_pattern())
        bounded = ~qp.z_fixed & (np.isfinite(qp.z_lo) | np.isfinite(qp.z_hi))
        if not condenser or np.any(bounded):
            return None
        test = ReducedHessianTest(condenser, qp)
        condenser.tests.append(test)
        return test

    def _elastic(self, data) -> QPSolution:
        """Clarabel's elastic QP, unless this QP's Hessian was only tested on the defects' null
        space: then the step fails (the SCP retries with a smaller radius), and the family's
        next QPs are convexified whole, as Clarabel needs them."""
        condenser = self._condenser(self._hard_view(data)[1])
        tests = condenser.tests if condenser else []
        if any(not t.full_space for t in tests):
            for test in tests:
                test.full_space = True
            return QPSolution(False, None, None, "condensed: the elastic QP's Hessian was tested only on the "
                              "defects' null space; retried convexified whole", 0, 0.0)
        return super()._elastic(data)

    def _condenser(self, data):
        key = data.family()
        if key not in self._condensers:
            condenser = ChainCondenser(data)
            self._condensers[key] = condenser if condenser.suitable else False
        return self._condensers[key]

    def _solve(self, data, elastic, warm, t0) -> QPSolution:
        condenser = self._condenser(data)
        if not condenser:
            return super()._solve(data, elastic, warm, t0)
        problem = _data_problem(data, data.l, data.u)
        if problem:
            return self._failed(f"condensed refused the QP: {problem}", elastic, t0)
        out = condenser.solve(data.P.data, data.q, data.A.data, data.l, data.u)
        if out is None:
            # OSQP takes this family from now on, and it needs the whole Hessian definite
            for test in condenser.tests:
                test.full_space = True
            return super()._solve(data, elastic, warm, t0)
        x, y, status = out
        self.condensed_solves += 1
        if x is None:
            if elastic is not data:
                # the hard QP failed: the elastic QP decides, and needs the whole Hessian definite
                return QPSolution(False, None, None, status, 1, time.perf_counter() - t0)
            return self._failed(status, elastic, t0)
        return QPSolution(True, x, y, status, 1, time.perf_counter() - t0)
