"""QP solvers behind one interface: ``solve(data, warm) -> QPSolution``.

* ``osqp``: set up once with the fixed pattern, then only values are updated and the solve
  is warm-started from the previous primal and dual solution.
* ``clarabel``: an interior-point method, rebuilt each solve; robust and accurate.
* ``cvxpy``: states the same QP in cvxpy (for cross-checks, and for users' extra constraints).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from glidermpc.ocp.qp.assemble import QPData
from glidermpc.ocp.qp.csc import CSCMatrix, as_scipy

__all__ = ["QPSolution", "OSQPBackend", "ClarabelBackend", "CvxpyBackend", "OSQP_SETTINGS"]

#: OSQP settings. Its defaults (eps 1e-3, no polishing) leave errors far above the SCP's
#: step tolerance (1e-6 on scaled variables), which would stall the ratio test; so the
#: tolerances are tight and the solution is polished to the exact active set.
OSQP_SETTINGS = dict(
    eps_abs=1e-8,               # absolute primal/dual residual tolerance
    eps_rel=1e-8,               # relative residual tolerance
    eps_prim_inf=1e-9,          # primal infeasibility tolerance
    eps_dual_inf=1e-9,          # dual infeasibility tolerance
    max_iter=1000,              # ADMM iterations before handing the QP to Clarabel (a well-posed step takes < 200)
    polishing=True,             # refine to the exact active set (accurate steps and duals)
    polish_refine_iter=5,       # iterative refinement steps of the polish
    adaptive_rho=True,          # let OSQP retune its penalty
    check_termination=10,       # test convergence every 10 ADMM iterations
    verbose=False,
)


@dataclass
class QPSolution:
    """Outcome of one QP solve.

    Attributes
    ----------
    ok : bool
        True when the solver reports an optimal (or polished) solution.
    x : ndarray or None
        Primal solution.
    y : ndarray or None
        Dual solution, one per row of A, sign convention: Lagrangian + y'(A x).
    status : str
        The solver's own status text.
    iterations : int
        Solver iterations.
    time_s : float
        Wall time of the solve [s].
    fallback : bool
        True when another solver finished the QP.
    """

    ok: bool
    x: np.ndarray | None
    y: np.ndarray | None
    status: str
    iterations: int
    time_s: float
    fallback: bool = False


class OSQPBackend:
    """OSQP, set up once on the first QP and then updated and warm-started.

    On an SCP subproblem (``data.n_virtual > 0``) OSQP solves the hard QP, the linearised
    defects as equalities without virtual control: ADMM converges on it in tens of iterations,
    while the elastic form (an L1 term whose weight dwarfs the cost) stalls it for thousands.
    The hard solution is the elastic one whenever the defects' multipliers stay below the L1
    weight; otherwise (or when the hard QP is infeasible) the elastic QP goes to Clarabel.

    Parameters
    ----------
    settings : dict, optional
        Overrides of :data:`OSQP_SETTINGS`.
    fallback : bool
        Hand a QP that OSQP cannot solve to Clarabel (counted in ``fallbacks``). Default True.
    """

    name = "osqp"

    def __init__(self, settings: dict | None = None, fallback: bool = True):
        self.settings = {**OSQP_SETTINGS, **(settings or {})}
        self.fallback = fallback
        self.fallbacks = 0
        self.elastic_solves = 0
        self._solver = None
        self._n_setups = 0
        self._hard = None
        self._infinity = None

    @property
    def setups(self) -> int:
        """How many times OSQP has been set up (1 while the pattern is fixed)."""
        return self._n_setups

    def solve(self, data, warm=None) -> QPSolution:
        """Solve ``data``; warm-start from ``warm = (x, y)`` when given.

        Parameters
        ----------
        data : QPData
            The QP.
        warm : tuple, optional
            Primal and dual start.
        """
        t0 = time.perf_counter()
        if data.n_virtual:
            return self._solve_hard_first(data, warm, t0)
        return self._solve(data, data, warm, t0)

    def _solve(self, data, elastic, warm, t0) -> QPSolution:
        """OSQP on ``data``; a failure goes to Clarabel on ``elastic`` when ``fallback``."""
        import osqp

        if self._infinity is None:
            self._infinity = float(osqp.constant("OSQP_INFTY"))    # a slow lookup: once
        l = np.maximum(data.l, -self._infinity)
        u = np.minimum(data.u, self._infinity)
        problem = _data_problem(data, l, u)
        if problem:
            return self._failed(f"osqp refused the QP: {problem}", elastic, t0)
        try:
            if self._solver is not None and self._family != data.family():
                self._solver = None              # another problem's QP (a continuation's next grid)
            if self._solver is None:
                self._family = data.family()
                self._solver = osqp.OSQP()
                self._solver.setup(as_scipy(data.P), data.q, as_scipy(data.A), l, u, **self.settings)
                self._n_setups += 1
                self._P_last = data.P.data.copy()
            else:
                # a receding horizon keeps P from step to step (same weights, same first radius):
                # then only A's values go to OSQP
                same_P = np.array_equal(self._P_last, data.P.data)
                if not same_P:
                    self._P_last[:] = data.P.data
                self._solver.update(q=data.q, l=l, u=u, Px=None if same_P else data.P.data, Ax=data.A.data)
            if warm is not None and warm[0] is not None:
                self._solver.warm_start(x=warm[0], y=warm[1])
            res = self._solver.solve(raise_error=False)
        except (osqp.OSQPException, ValueError) as exc:
            self._solver = None          # the workspace may be half-updated: set it up afresh next time
            return self._failed(f"osqp error {type(exc).__name__}: {exc}", elastic, t0)
        if res.info.status_val == osqp.SolverStatus.OSQP_SIGINT:
            raise KeyboardInterrupt("the QP solve was interrupted")
        status = res.info.status
        ok = status == "solved" and res.x is not None and np.all(np.isfinite(res.x))
        if not ok:
            return self._failed(f"osqp {status}", elastic, t0, int(res.info.iter))
        return QPSolution(ok, res.x, res.y, status, int(res.info.iter), time.perf_counter() - t0)

    def _failed(self, status, elastic, t0, iterations=0) -> QPSolution:
        """A QP OSQP could not solve: Clarabel's answer on ``elastic`` when ``fallback``, else a failure."""
        if not self.fallback:
            return QPSolution(False, None, None, status, iterations, time.perf_counter() - t0)
        # ADMM stalls on some badly conditioned subproblems; the interior-point method does not
        self.fallbacks += 1
        sol = ClarabelBackend().solve(elastic)
        sol.status = f"{status}; " + (sol.status if sol.status.startswith("clarabel") else f"clarabel {sol.status}")
        sol.iterations += iterations
        sol.time_s = time.perf_counter() - t0
        sol.fallback = True
        return sol

    def _hard_view(self, data):
        """The hard QP: the first n_z columns of P and A (contiguous in CSC), the defect and z rows."""
        nc = data.n_eq
        nz = data.P.shape[0] - 2 * data.n_virtual
        if self._hard is None or self._hard_family != data.family():
            self._hard_family = data.family()
            P = _leading(data.P, nz, nz)
            A = _leading(data.A, nc + nz, nz)
            if P.nnz != data.P.indptr[nz] or A.nnz != data.A.indptr[nz]:
                raise ValueError("QPData with virtual controls must couple them to nothing but their rows")
            self._hard = (nz, P, A)
        nz, P, A = self._hard
        P.data = data.P.data[:P.nnz]
        A.data = data.A.data[:A.nnz]
        return nz, QPData(P, data.q[:nz], A, data.l[:nc + nz], data.u[:nc + nz], nc, structure=data.structure)

    def _solve_hard_first(self, data, warm, t0) -> QPSolution:
        nc = data.n_eq
        nz, hard = self._hard_view(data)
        if warm is not None and warm[0] is not None:
            warm = (warm[0][:nz], warm[1][:nc + nz])
        sol = self._solve(hard, data, warm, t0)
        if getattr(sol, "fallback", False):
            return sol
        penalty = data.q[nz:]
        if sol.ok:
            y_def = sol.y[:nc]
            if np.all(np.abs(y_def) <= penalty[:nc]):
                x = np.concatenate([sol.x, np.zeros(2 * nc)])
                # multipliers of nu_plus >= 0 and nu_minus >= 0 from stationarity in nu
                y = np.concatenate([sol.y, y_def - penalty[:nc], -penalty[nc:] - y_def])
                return QPSolution(True, x, y, sol.status, sol.iterations, time.perf_counter() - t0)
        # the defects cannot be met within the L1 weight (or at all): the elastic QP decides
        self.elastic_solves += 1
        el = self._elastic(data)
        el.status = f"{self.name} hard {sol.status}; elastic {el.status}"
        el.iterations += sol.iterations
        el.time_s = time.perf_counter() - t0
        return el

    def _elastic(self, data) -> QPSolution:
        """The elastic QP (virtual controls and their L1 weight): Clarabel's answer."""
        return ClarabelBackend().solve(data)


def _leading(matrix, n_rows, n_cols):
    """The leading block of a CSC matrix, in its own type, its entries in storage order."""
    if isinstance(matrix, CSCMatrix):
        return matrix.leading(n_rows, n_cols)
    block = matrix[:n_rows, :n_cols].tocsc()
    block.sort_indices()
    return block


def _data_problem(data, l, u) -> str:
    """Why a QP cannot be handed to a solver (non-finite data, crossed bounds), or ``""``."""
    if not (np.all(np.isfinite(data.P.data)) and np.all(np.isfinite(data.q)) and np.all(np.isfinite(data.A.data))):
        return "non-finite values in P, q or A (the linearisation overflowed)"
    if np.any(np.isnan(l)) or np.any(np.isnan(u)):
        return "NaN in the bounds"
    if np.any(l > u):
        k = int(np.argmax(l - u))
        return f"lower bound above upper bound in row {k} ({l[k]:.3g} > {u[k]:.3g})"
    return ""


class _ConeForm:
    """The QP's rows as ``A_eq x = b_eq`` and ``A_in x <= b_in`` (finite sides only), and back.

    ``A_in`` stacks the finite upper rows and the negated finite lower rows, so one
    nonnegative multiplier per row maps back to OSQP's sign convention in :meth:`duals`.
    """

    def __init__(self, data):
        import scipy.sparse as sp

        A = as_scipy(data.A).tocsr()
        self.n_rows = A.shape[0]
        self.eq = np.flatnonzero(data.l == data.u)
        self.up = np.flatnonzero((data.l != data.u) & np.isfinite(data.u))
        self.lo = np.flatnonzero((data.l != data.u) & np.isfinite(data.l))
        self.A_eq, self.b_eq = A[self.eq], data.u[self.eq]
        self.A_in = sp.vstack([A[self.up], -A[self.lo]], format="csr")
        self.b_in = np.concatenate([data.u[self.up], -data.l[self.lo]])

    def duals(self, z_eq, z_in) -> np.ndarray:
        """Row duals ``y`` (Lagrangian + y'(A x)) from the multipliers of the two blocks."""
        y = np.zeros(self.n_rows)
        y[self.eq] += z_eq
        y[self.up] += z_in[:self.up.size]
        y[self.lo] -= z_in[self.up.size:]
        return y


class ClarabelBackend:
    """Clarabel's interior-point method; robust and accurate, set up each solve.

    Parameters
    ----------
    settings : dict, optional
        Clarabel settings by attribute name (e.g. ``tol_gap_abs``).
    """

    name = "clarabel"

    def __init__(self, settings: dict | None = None):
        self.settings = {"verbose": False, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10,
                         "tol_feas": 1e-10, "max_iter": 200, **(settings or {})}

    def solve(self, data, warm=None) -> QPSolution:
        """Solve the QP ``data``; ``warm`` is ignored (an interior-point method starts inside)."""
        import clarabel

        import scipy.sparse as sp

        t0 = time.perf_counter()
        form = _ConeForm(data)
        A = sp.vstack([form.A_eq, form.A_in], format="csc")
        b = np.concatenate([form.b_eq, form.b_in])
        settings = clarabel.DefaultSettings()
        for k, v in self.settings.items():
            setattr(settings, k, v)
        n_eq = form.eq.size
        cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(form.b_in.size)]
        problem = _data_problem(data, data.l, data.u)
        if problem:
            return QPSolution(False, None, None, f"clarabel refused the QP: {problem}", 0, time.perf_counter() - t0)
        try:
            sol = clarabel.DefaultSolver(as_scipy(data.P), data.q, A, b, cones, settings).solve()
        except Exception as exc:         # Clarabel raises its own (Rust panic) types on bad data
            return QPSolution(False, None, None, f"clarabel error {type(exc).__name__}: {exc}", 0,
                              time.perf_counter() - t0)
        status = str(sol.status)
        ok = status.endswith("Solved") or status.endswith("AlmostSolved")
        x = np.asarray(sol.x) if ok else None
        y = None
        if ok:
            z = np.asarray(sol.z)
            y = form.duals(z[:n_eq], z[n_eq:])
        return QPSolution(ok, x, y, status, int(sol.iterations), time.perf_counter() - t0)


class CvxpyBackend:
    """The same QP stated in cvxpy, solved by Clarabel through cvxpy.

    Parameters
    ----------
    solver : str
        The cvxpy solver name. Default ``"CLARABEL"``.
    extra_constraints : callable, optional
        ``extra_constraints(x) -> list`` of cvxpy constraints on the QP variable ``x``.
    """

    name = "cvxpy"

    def __init__(self, solver: str = "CLARABEL", extra_constraints=None):
        self.solver = solver
        self.extra_constraints = extra_constraints

    def solve(self, data, warm=None) -> QPSolution:
        """Solve the QP ``data`` with cvxpy; ``warm`` is ignored."""
        import cvxpy as cp
        import scipy.sparse as sp

        t0 = time.perf_counter()
        n = data.P.shape[0]
        x = cp.Variable(n)
        P = as_scipy(data.P)
        Pfull = (P + P.T - sp.diags(P.diagonal())).tocsc()
        form = _ConeForm(data)
        cons = [form.A_eq @ x == form.b_eq, form.A_in @ x <= form.b_in]
        if self.extra_constraints is not None:
            cons += list(self.extra_constraints(x))
        prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(Pfull)) + data.q @ x), cons)
        try:
            prob.solve(solver=self.solver)
        except cp.error.SolverError as exc:
            return QPSolution(False, None, None, f"solver error: {exc}", 0, time.perf_counter() - t0)
        ok = prob.status in ("optimal", "optimal_inaccurate") and x.value is not None
        y = None
        if ok:
            y = form.duals(np.asarray(cons[0].dual_value), np.asarray(cons[1].dual_value))
        stats = prob.solver_stats
        iters = int(stats.num_iters) if stats is not None and stats.num_iters is not None else 0
        return QPSolution(ok, np.asarray(x.value) if ok else None, y, prob.status, iters,
                          time.perf_counter() - t0)
