"""A primal-dual interior-point method for trajectory QPs, on a banded factorisation of the KKT matrix.

The QPs of a transcription couple each node only to its neighbours. Ordered by reverse
Cuthill-McKee, their KKT matrix

    [[P + Sigma, J'], [J, -delta I]]

is a narrow band, so one LDL' factorisation costs O(n w^2) (n about 800, w about 16 for the
report's pull-up): a few hundred microseconds, where a general sparse solver spends milliseconds.
The matrix is quasi-definite (a small regularisation delta on both blocks), which makes LDL'
without pivoting stable; one step of iterative refinement on the unregularised matrix removes
delta's trace from the step.

The QP is ``min 1/2 d'Pd + q'd  s.t.  J d = b,  lo <= d <= hi`` (sides may be infinite, and
``lo == hi`` fixes a variable). The method is Mehrotra's predictor-corrector; the whole loop
is compiled (numba), so no Python runs per iteration.
"""
from __future__ import annotations

import math

import numpy as np

from glidermpc.ocp.memo import StructureCache

__all__ = ["BandedKKT", "IPM_TOLERANCE", "IPM_MAX_ITERATIONS", "MAX_BANDWIDTH"]

#: Relative tolerance on the stationarity and equality residuals and on the complementarity
#: (scaled problem units): as tight as OSQP's polished solutions, so the SCP's ratio test sees
#: the same steps.
IPM_TOLERANCE = 1e-10
#: Interior-point iterations before the QP is declared unsolved (well-posed steps take 10-25).
IPM_MAX_ITERATIONS = 60
#: Widest band this method takes; a wider one (a global collocation's dense blocks) goes to OSQP.
MAX_BANDWIDTH = 80
#: Regularisation of the KKT matrix's diagonal blocks (relative to 1, the scaled curvature).
REGULARISATION = 1e-9

#: The equalities are judged infeasible against the bounds when their residual falls by less
#: than STALL_RATIO over STALL_WINDOW iterations (a feasible QP's falls by orders of magnitude).
STALL_WINDOW = 6
STALL_RATIO = 0.9

_COMPILED = {}
#: Band orderings by pattern, built once in the process.
_ORDERINGS = StructureCache()


def _ipm(n, m, pos, nb, w, single, P_row, P_col, P_val, J_row, J_col, J_val, q, b, lo, hi, fixed,
         tol, max_iter, reg, stall_window, z0, d, lam, y_box):
    """Mehrotra's method in place on ``d``, ``lam`` and ``y_box``; returns (status, iterations).

    status 0 solved, 1 iteration limit, 2 numerical failure (a pivot of the wrong sign or NaN),
    3 the equalities stall against the bounds (the hard QP looks infeasible).
    """
    nk = n + m
    L = np.zeros((nb, w + 1))
    base = np.empty((nb, w + 1))
    h_base = np.empty(n)
    sign = np.empty(nb)
    h_single = np.ones(n)
    # plain loops, not array expressions: each of those costs numba seconds of compilation
    has_lo = np.empty(n, np.bool_)
    has_hi = np.empty(n, np.bool_)
    z_lo = np.zeros(n)
    z_hi = np.zeros(n)
    s_lo = np.ones(n)
    s_hi = np.ones(n)
    n_bounds = 0
    for i in range(n):
        has_lo[i] = math.isfinite(lo[i]) and not fixed[i]
        has_hi[i] = math.isfinite(hi[i]) and not fixed[i]
        if fixed[i]:
            d[i] = lo[i]
        elif has_lo[i] and has_hi[i]:
            margin = min(1.0, 0.25 * (hi[i] - lo[i]))
            d[i] = min(max(d[i], lo[i] + margin), hi[i] - margin)
        elif has_lo[i]:
            d[i] = max(d[i], lo[i] + 1.0)
        elif has_hi[i]:
            d[i] = min(d[i], hi[i] - 1.0)
        if has_lo[i]:
            n_bounds += 1
            z_lo[i] = z0
            s_lo[i] = d[i] - lo[i]
        if has_hi[i]:
            n_bounds += 1
            z_hi[i] = z0
            s_hi[i] = hi[i] - d[i]
    scale_q = 1.0
    for i in range(n):
        scale_q = max(scale_q, 1.0 + abs(q[i]))
    scale_b = 1.0
    for k in range(m):
        lam[k] = 0.0
        scale_b = max(scale_b, 1.0 + abs(b[k]))
    rd = np.empty(n)
    rp = np.empty(m)
    sigma_diag = np.empty(n)
    rhs = np.empty(nk)
    sol = np.empty(nk)
    work = np.empty(nk)
    dd_a = np.empty(n)
    dz_lo_a = np.empty(n)
    dz_hi_a = np.empty(n)
    c_lo = np.empty(n)
    c_hi = np.empty(n)
    status = 1
    it = 0
    history = np.empty(max_iter + 1)
    _fill_base(base, h_base, sign, n, m, pos, single, P_row, P_col, P_val, J_row, J_col, J_val, fixed)
    for it in range(max_iter):
        # residuals
        for i in range(n):
            rd[i] = q[i] - z_lo[i] + z_hi[i]
        for e in range(P_val.size):
            r, c, v = P_row[e], P_col[e], P_val[e]
            rd[r] += v * d[c]
            if r != c:
                rd[c] += v * d[r]
        for k in range(m):
            rp[k] = -b[k]
        for e in range(J_val.size):
            rp[J_row[e]] += J_val[e] * d[J_col[e]]
            rd[J_col[e]] += J_val[e] * lam[J_row[e]]
        mu = 0.0
        for i in range(n):
            mu += s_lo[i] * z_lo[i] * has_lo[i] + s_hi[i] * z_hi[i] * has_hi[i]
        mu = mu / max(n_bounds, 1)
        r_dual = 0.0
        for i in range(n):
            if not fixed[i]:
                r_dual = max(r_dual, abs(rd[i]))
        r_prim = 0.0
        for k in range(m):
            r_prim = max(r_prim, abs(rp[k]))
        if r_dual <= tol * scale_q and r_prim <= tol * scale_b and mu <= tol:
            status = 0
            break
        history[it] = r_prim
        if 0 < stall_window <= it and r_prim > STALL_RATIO * history[it - stall_window]:
            status = 3
            break
        for i in range(n):
            sigma_diag[i] = z_lo[i] / s_lo[i] * has_lo[i] + z_hi[i] / s_hi[i] * has_hi[i]
        if not _factor(L, base, h_base, sign, n, m, pos, w, single, h_single, J_row, J_val, sigma_diag, fixed, reg):
            status = 2
            break
        # predictor (affine) direction: complementarity targets 0
        for i in range(n):
            c_lo[i] = -s_lo[i] * z_lo[i] * has_lo[i]
            c_hi[i] = -s_hi[i] * z_hi[i] * has_hi[i]
        _direction(L, n, m, pos, single, h_single, P_row, P_col, P_val, J_row, J_col, J_val, sigma_diag, fixed,
                   rd, rp, s_lo, s_hi, z_lo, z_hi, has_lo, has_hi, c_lo, c_hi, rhs, sol, work, dd_a, dz_lo_a, dz_hi_a,
                   False)
        alpha = min(1.0, _step_length(n, s_lo, s_hi, z_lo, z_hi, has_lo, has_hi, dd_a, dz_lo_a, dz_hi_a))
        mu_aff = 0.0
        for i in range(n):
            if has_lo[i]:
                mu_aff += (s_lo[i] + alpha * dd_a[i]) * (z_lo[i] + alpha * dz_lo_a[i])
            if has_hi[i]:
                mu_aff += (s_hi[i] - alpha * dd_a[i]) * (z_hi[i] + alpha * dz_hi_a[i])
        mu_aff = mu_aff / max(n_bounds, 1)
        centring = (mu_aff / mu) ** 3 if mu > 0 else 0.0
        # corrector: centred targets, with the predictor's second-order term
        target = centring * mu
        for i in range(n):
            c_lo[i] = (target - s_lo[i] * z_lo[i] - dd_a[i] * dz_lo_a[i]) * has_lo[i]
            c_hi[i] = (target - s_hi[i] * z_hi[i] + dd_a[i] * dz_hi_a[i]) * has_hi[i]
        _direction(L, n, m, pos, single, h_single, P_row, P_col, P_val, J_row, J_col, J_val, sigma_diag, fixed,
                   rd, rp, s_lo, s_hi, z_lo, z_hi, has_lo, has_hi, c_lo, c_hi, rhs, sol, work, dd_a, dz_lo_a, dz_hi_a,
                   True)
        alpha = min(1.0, 0.99 * _step_length(n, s_lo, s_hi, z_lo, z_hi, has_lo, has_hi, dd_a, dz_lo_a, dz_hi_a))
        for i in range(n):
            d[i] += alpha * dd_a[i]
            z_lo[i] += alpha * dz_lo_a[i]
            z_hi[i] += alpha * dz_hi_a[i]
            if has_lo[i]:
                s_lo[i] = max(s_lo[i] + alpha * dd_a[i], 1e-300)
            if has_hi[i]:
                s_hi[i] = max(s_hi[i] - alpha * dd_a[i], 1e-300)
        for k in range(m):
            lam[k] += alpha * sol[n + k]
        finite = math.isfinite(alpha)
        for i in range(n):
            finite = finite and math.isfinite(d[i])
        if not finite:
            status = 2
            break
    for i in range(n):
        y_box[i] = z_hi[i] - z_lo[i]
        if fixed[i]:
            y_box[i] = -rd[i] + z_lo[i] - z_hi[i]    # from stationarity: the fixed variable's bound carries it
    return status, it


def _direction(L, n, m, pos, single, h_single, P_row, P_col, P_val, J_row, J_col, J_val, sigma_diag, fixed,
               rd, rp, s_lo, s_hi, z_lo, z_hi, has_lo, has_hi, c_lo, c_hi, rhs, sol, work, dd, dz_lo, dz_hi, refine):
    """The Newton direction (dd, dz_lo, dz_hi, and dlam in ``sol[n:]``) for complementarity
    targets c: s dz + z ds = c on each finite side (ds = dd below, -dd above). ``refine``: one
    step of iterative refinement (the step taken needs it; the predictor's estimate does not)."""
    for i in range(n):
        v = -rd[i]
        if has_lo[i]:
            v += c_lo[i] / s_lo[i]
        if has_hi[i]:
            v -= c_hi[i] / s_hi[i]
        rhs[i] = 0.0 if fixed[i] else v
    for k in range(m):
        rhs[n + k] = -rp[k]
    if refine:
        _solve_refined(L, n, m, pos, single, h_single, P_row, P_col, P_val, J_row, J_col, J_val, sigma_diag,
                       fixed, rhs, sol, work)
    else:
        _kkt_solve(L, n, m, pos, single, h_single, J_row, J_val, rhs, sol, work)
    for i in range(n):
        dd[i] = sol[i]
        dz_lo[i] = (c_lo[i] - z_lo[i] * sol[i]) / s_lo[i] if has_lo[i] else 0.0
        dz_hi[i] = (c_hi[i] + z_hi[i] * sol[i]) / s_hi[i] if has_hi[i] else 0.0


def _step_length(n, s_lo, s_hi, z_lo, z_hi, has_lo, has_hi, dd, dz_lo, dz_hi):
    """Largest step that keeps slacks and multipliers nonnegative (1e300 when nothing blocks)."""
    alpha = 1e300
    for i in range(n):
        if has_lo[i]:
            if dd[i] < 0:
                alpha = min(alpha, -s_lo[i] / dd[i])
            if dz_lo[i] < 0:
                alpha = min(alpha, -z_lo[i] / dz_lo[i])
        if has_hi[i]:
            if dd[i] > 0:
                alpha = min(alpha, s_hi[i] / dd[i])
            if dz_hi[i] < 0:
                alpha = min(alpha, -z_hi[i] / dz_hi[i])
    return alpha


def _put(L, i, j, v):
    """Add v at KKT position (i, j) of the lower band (either order); ``L[j, d]`` holds the
    entry (j + d, j), so that every loop of the factorisation runs along contiguous memory."""
    if i < j:
        i, j = j, i
    L[j, i - j] += v


def _fill_base(base, h_base, sign, n, m, pos, single, P_row, P_col, P_val, J_row, J_col, J_val, fixed):
    """The part of the KKT band that stays the same over one solve's iterations: the Hessian's
    and the equality rows' entries (a singleton's Hessian diagonal goes to ``h_base``), and the
    sign each pivot must have (+ for a variable, - for a constraint row)."""
    for i in range(base.shape[0]):
        for j in range(base.shape[1]):
            base[i, j] = 0.0
    for i in range(n):
        h_base[i] = 0.0
    for e in range(P_val.size):
        r, c = P_row[e], P_col[e]
        if single[r] >= 0:
            h_base[r] += P_val[e]            # a singleton's only Hessian entry is its diagonal
            continue
        if fixed[r] or fixed[c]:
            continue
        _put(base, pos[r], pos[c], P_val[e])
    for e in range(J_val.size):
        c = J_col[e]
        if fixed[c] or single[c] >= 0:
            continue
        _put(base, pos[n + J_row[e]], pos[c], J_val[e])
    for i in range(n):
        if single[i] < 0:
            sign[pos[i]] = 1.0
    for k in range(m):
        sign[pos[n + k]] = -1.0


def _factor(L, base, h_base, sign, n, m, pos, w, single, h_single, J_row, J_val, sigma_diag, fixed, reg):
    """The regularised KKT matrix (``base`` plus this iteration's diagonal) factored as L D L'
    in place (D on the diagonal ``L[:, 0]``, column j of L below it in ``L[j, 1:]``). False on
    a pivot of the wrong sign.

    A singleton variable (``single[i] >= 0``: no Hessian coupling, one equality entry, such as
    a virtual control) is eliminated first: its row's diagonal takes -a^2 / h, h its own
    diagonal (kept in ``h_single``), so it never widens the band.
    """
    nb = L.shape[0]
    for i in range(nb):
        for j in range(w + 1):
            L[i, j] = base[i, j]
    for i in range(n):
        if single[i] >= 0:
            # a fixed one does not move
            h_single[i] = 1e300 if fixed[i] else sigma_diag[i] + reg + h_base[i]
            e = single[i]
            L[pos[n + J_row[e]], 0] -= J_val[e] * J_val[e] / h_single[i]
        elif fixed[i]:
            L[pos[i], 0] = 1.0
        else:
            L[pos[i], 0] += sigma_diag[i] + reg
    for k in range(m):
        L[pos[n + k], 0] -= reg
    scaled = np.empty(w + 1)          # column j of L D, before it is divided by its pivot
    # right-looking: each pivot's column updates the block below and to the right of it
    for j in range(nb):
        dj = L[j, 0]
        if not (dj * sign[j] > 0.0) or not math.isfinite(dj):
            return False
        reach = min(w, nb - 1 - j)
        for d in range(1, reach + 1):
            scaled[d] = L[j, d]
            L[j, d] = scaled[d] / dj
        for d1 in range(1, reach + 1):
            f = scaled[d1]
            col = j + d1
            for d2 in range(d1, reach + 1):
                L[col, d2 - d1] -= L[j, d2] * f
    return True


def _band_solve(L, w, x):
    """Solve L D L' x = x in place (band order; x may be longer than the band)."""
    nk = L.shape[0]
    for j in range(nk):
        v = x[j]
        for d in range(1, min(w, nk - 1 - j) + 1):
            x[j + d] -= L[j, d] * v
    for i in range(nk):
        x[i] /= L[i, 0]
    for j in range(nk - 1, -1, -1):
        v = x[j]
        for d in range(1, min(w, nk - 1 - j) + 1):
            v -= L[j, d] * x[j + d]
        x[j] = v


def _kkt_times(n, m, P_row, P_col, P_val, J_row, J_col, J_val, sigma_diag, fixed, v, out):
    """out = K v for the unregularised KKT matrix (original order)."""
    for i in range(n + m):
        out[i] = 0.0
    for e in range(P_val.size):
        r, c, a = P_row[e], P_col[e], P_val[e]
        if fixed[r] or fixed[c]:
            continue
        out[r] += a * v[c]
        if r != c:
            out[c] += a * v[r]
    for e in range(J_val.size):
        c = J_col[e]
        if fixed[c]:
            continue
        out[n + J_row[e]] += J_val[e] * v[c]
        out[c] += J_val[e] * v[n + J_row[e]]
    for i in range(n):
        out[i] += v[i] if fixed[i] else sigma_diag[i] * v[i]


def _kkt_solve(L, n, m, pos, single, h_single, J_row, J_val, rhs, sol, work):
    """sol = K^-1 rhs by the factorisation, the singletons eliminated and recovered."""
    for i in range(n):
        if single[i] < 0:
            work[pos[i]] = rhs[i]
    for k in range(m):
        work[pos[n + k]] = rhs[n + k]
    for i in range(n):
        if single[i] >= 0:
            e = single[i]
            work[pos[n + J_row[e]]] -= J_val[e] * rhs[i] / h_single[i]
    _band_solve(L, L.shape[1] - 1, work)
    for i in range(n):
        if single[i] < 0:
            sol[i] = work[pos[i]]
    for k in range(m):
        sol[n + k] = work[pos[n + k]]
    for i in range(n):
        if single[i] >= 0:
            e = single[i]
            sol[i] = (rhs[i] - J_val[e] * sol[n + J_row[e]]) / h_single[i]


def _solve_refined(L, n, m, pos, single, h_single, P_row, P_col, P_val, J_row, J_col, J_val, sigma_diag, fixed,
                   rhs, sol, work):
    """sol = K^-1 rhs by the factorisation, plus one step of iterative refinement."""
    nk = n + m
    _kkt_solve(L, n, m, pos, single, h_single, J_row, J_val, rhs, sol, work)
    res = np.empty(nk)
    _kkt_times(n, m, P_row, P_col, P_val, J_row, J_col, J_val, sigma_diag, fixed, sol, res)
    for i in range(nk):
        res[i] = rhs[i] - res[i]
    corr = np.empty(nk)
    _kkt_solve(L, n, m, pos, single, h_single, J_row, J_val, res, corr, work)
    for i in range(nk):
        sol[i] += corr[i]


def _compiled():
    """The numba-compiled method (built on first use, cached on disk)."""
    if "ipm" not in _COMPILED:
        import numba

        jit = numba.njit(cache=True)
        g = globals()
        for name in ("_step_length", "_put", "_fill_base", "_factor", "_band_solve", "_kkt_times", "_kkt_solve",
                     "_solve_refined", "_direction"):
            g[name] = jit(g[name])
        _COMPILED["ipm"] = jit(_ipm)
    return _COMPILED["ipm"]


class BandedKKT:
    """The fixed pattern of one QP family: its band ordering, ready to solve many value sets.

    Parameters
    ----------
    n, m : int
        Variables and equality rows.
    P_row, P_col : ndarray
        Positions of the Hessian's upper-triangle entries.
    J_row, J_col : ndarray
        Positions of the equality rows' entries.

    Attributes
    ----------
    bandwidth : int
        Half-bandwidth of the ordered KKT matrix; above :data:`MAX_BANDWIDTH` the pattern is
        not ``suitable``.
    """

    def __init__(self, n, m, P_row, P_col, J_row, J_col):
        import scipy.sparse as sp
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        self.n, self.m = n, m
        self.P_row, self.P_col = (np.ascontiguousarray(a, dtype=np.int64) for a in (P_row, P_col))
        self.J_row, self.J_col = (np.ascontiguousarray(a, dtype=np.int64) for a in (J_row, J_col))
        # singletons: no off-diagonal Hessian entry and one equality entry (virtual controls)
        off = self.P_row != self.P_col
        coupled = np.zeros(n, bool)
        coupled[self.P_row[off]] = True
        coupled[self.P_col[off]] = True
        entries = np.bincount(self.J_col, minlength=n)
        single = np.full(n, -1, dtype=np.int64)
        is_single = (~coupled) & (entries == 1)
        where = np.flatnonzero(is_single[self.J_col])
        single[self.J_col[where]] = where
        self.single = single
        core = np.flatnonzero(~is_single)
        index = np.full(n + m, -1, dtype=np.int64)          # band node of each KKT index
        index[core] = np.arange(core.size)
        index[n:] = core.size + np.arange(m)
        keep_p = ~(is_single[self.P_row] | is_single[self.P_col])
        keep_j = ~is_single[self.J_col]
        nb = core.size + m
        rows = np.concatenate([index[self.P_row[keep_p]], index[n + self.J_row[keep_j]], np.arange(nb)])
        cols = np.concatenate([index[self.P_col[keep_p]], index[self.J_col[keep_j]], np.arange(nb)])
        pattern = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(nb, nb)).tocsr()
        pattern = (pattern + pattern.T).tocsr()
        order = reverse_cuthill_mckee(pattern, symmetric_mode=True)
        band_pos = np.empty(nb, dtype=np.int64)
        band_pos[order] = np.arange(nb)
        self.pos = np.where(index >= 0, band_pos[np.maximum(index, 0)], -1)
        self.n_band = nb
        self.bandwidth = int(np.abs(band_pos[rows] - band_pos[cols]).max())
        self.suitable = self.bandwidth <= MAX_BANDWIDTH

    @classmethod
    def for_pattern(cls, n, m, P_row, P_col, J_row, J_col):
        """The pattern's ordering, built once per pattern in the process (a repeated solve, a
        multistart's starts and a continuation's steps share it)."""
        return _ORDERINGS.get(lambda: cls(n, m, P_row, P_col, J_row, J_col), n, m, P_row, P_col, J_row, J_col)

    def solve(self, P_val, J_val, q, b, lo, hi, tol=IPM_TOLERANCE, max_iter=IPM_MAX_ITERATIONS, feasible=False,
              z0=1.0):
        """Solve one QP of this pattern.

        Parameters
        ----------
        P_val, J_val : ndarray
            Values of the Hessian's upper triangle and of the equality rows, at the positions
            given at set-up.
        q : ndarray
            Linear term.
        b : ndarray
            Right-hand side of the equalities ``J d = b``.
        lo, hi : ndarray
            Bounds of the variables (infinite sides allowed; ``lo == hi`` fixes one).
        tol : float
            Relative tolerance of the residuals and the complementarity.
        max_iter : int
            Iteration limit.
        feasible : bool
            The QP is feasible by construction (an elastic one): no stall test.
        z0 : float
            First value of the bounds' multipliers.

        Returns
        -------
        tuple
            ``(status, iterations, d, lam, y_box)``: status 0 solved, 1 iteration limit,
            2 numerical failure, 3 the equalities stall against the bounds; the step, the
            equalities' multipliers and the bounds' (upper minus lower).
        """
        n, m = self.n, self.m
        d = np.zeros(n)
        lam = np.zeros(m)
        y_box = np.zeros(n)
        lo = np.ascontiguousarray(lo, dtype=float)
        hi = np.ascontiguousarray(hi, dtype=float)
        fixed = lo == hi
        status, iterations = _compiled()(n, m, self.pos, self.n_band, self.bandwidth, self.single,
                                         self.P_row, self.P_col,
                                         np.ascontiguousarray(P_val, dtype=float), self.J_row, self.J_col,
                                         np.ascontiguousarray(J_val, dtype=float),
                                         np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(b, dtype=float),
                                         lo, hi, fixed, float(tol), int(max_iter), REGULARISATION,
                                         0 if feasible else STALL_WINDOW, float(z0), d, lam, y_box)
        return int(status), int(iterations) + 1, d, lam, y_box
