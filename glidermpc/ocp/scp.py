"""Sequential convex programming: linearise, solve a trust-region QP, accept or reject, repeat.

The engine knows nothing about gliders: a problem on a model with f and Jacobians, a
transcription and a QP backend are all it needs. Use :func:`solve` for the functional front,
or drive :class:`SCPSolver` with :meth:`~SCPSolver.step` to watch it work.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, fields

import numpy as np

from glidermpc.checks import integer
from glidermpc.ocp.cost import QuadraticCost
from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.ocp.problem import OptimalControlProblem
from glidermpc.ocp.qp import TrustRegionQP, make_backend
from glidermpc.ocp.qp.assemble import MAX_CONTROL_SCALE
from glidermpc.ocp.status import Status

__all__ = ["SCPSettings", "SCPSolver", "control_scale", "IterationRecord", "ITERATION_COLUMNS",
           "update_trust_region", "solve", "format_iteration_header", "format_iteration"]


#: A variable is on a bound when it lies within this distance of it [scaled units]...
ACTIVE_BOUND_GAP = 1e-8
#: ... and the QP's multiplier of that bound exceeds this [normalised cost per scaled unit].
ACTIVE_BOUND_MULTIPLIER = 1e-8
#: Curvature added on the diagonal of a variable the last two accepted QPs both held on a
#: bound [normalised cost per scaled unit squared; the cost's largest is 1, the trust term at
#: most 1e-2]. It keeps the variable where the bound holds it, so that the Hessian need only be
#: definite on the other variables (1e2 is the least that does it for the pump on its rate
#: limit at tf = 300 s) ...
ACTIVE_BOUND_CURVATURE = 1e3
#: ... raised tenfold, up to this, while the Hessian cannot be convexified with it [same unit]:
#: a state held on its bound couples to its neighbours through the dynamics (V on a floor at
#: two nodes of a touch point needed 1e4; at 1e3 every step was first order, 111 iterations
#: against 14). The least that does keeps the pinning gentle, so that a variable an arc of the
#: bound is about to release is not held back.
ACTIVE_BOUND_CURVATURE_MAX = 1e6
#: ... once the scaled defects are below this [-]: near a solution, where the bounds that hold
#: are settled. Before, the variable is free to cross to another bound (a terminal box on
#: gamma(tf): held from the second iteration at 5e-3, it stayed on the steeper, dearer edge).
HELD_BOUND_DEFECT = 1e-4
#: A defect row whose multiplier is at least this fraction of the weight its QP was solved with
#: is held by the weight [-] (at 1 its virtual control is in play): at a stationary point whose
#: defects are not met, the weights are raised tenfold while any row is.
SATURATED_WEIGHT = 0.75
#: The defects' L1 weights follow each row's own multiplier only once the scaled defects are
#: below this [-] (see :meth:`SCPSolver._update_weights`).
WEIGHT_DECAY_DEFECT = 1e-3
#: A trust region that closes at ``penalty_max`` (raised there by this run), with
#: :data:`FLAT_PREDICTIONS` QPs at that weight predicting no decrease of the merit and the last
#: one's virtual controls still carrying at least this fraction of the defects [-], closes on a
#: stationary point of the violation: the request is called infeasible there. The rigid body
#: under a Slocum's battery speed (0.69 mm/s) at tf = 100.5-101 s ended so, the virtual control
#: equal to the defect (1.6e-3) and some 25 predictions flat, where IPOPT detects the same NLP
#: infeasible. At 31 s without the second-order correction (feasible) the region closes on
#: steps each predicted to help, and accepted, however little they do.
LINEARISED_INFEASIBLE = 0.5
#: Rejected QPs that predicted no decrease of the merit, since the last accepted step or raise
#: of the weights, for that verdict [-] (at 30 s under the battery bound one of the last two
#: predicted a decrease the step did not deliver: counted in a row, the verdict was missed).
FLAT_PREDICTIONS = 3
#: Below this trust radius [scaled] a small step or predicted reduction says only that the region
#: has closed, not that the point is stationary: no verdict (converged, infeasible) is drawn from
#: it, and the loop goes on to its radius limit. Without the second-order correction, the rigid
#: body at tf = 31 s (feasible) was called infeasible at a radius of 9e-9, every step rejected
#: by the defects' second-order error.
STATIONARY_RADIUS = 1e-6


@dataclass(frozen=True)
class SCPSettings:
    """Tuning of the SCP loop. Radii and tolerances apply to variables scaled by the model.

    Parameters
    ----------
    max_iterations : int
        SCP iterations before giving up.
    radius0 : float
        Initial trust radius.
    radius_min, radius_max : float
        Limits of the trust radius.
    rho_accept, rho_shrink, rho_grow : float
        Thresholds of the ratio of actual to predicted merit reduction.
    shrink, grow : float
        Factors applied to the radius.
    penalty : float
        Initial weight of the L1 penalty on each scaled defect.
    penalty_dual_factor : float
        Each defect row has its own weight (a weighted L1 merit). After each accepted step,
        while the defects are being closed, every row is raised to this multiple of the
        largest QP multiplier; once they are nearly closed, each row's weight moves towards
        this multiple of its own multiplier, just above what makes the penalty exact: up to it
        at once, down to it by halves (Powell's rule). A weight far above its row's multiplier
        makes the merit all defect, and the steps crawl.
    penalty_min : float
        Least weight of a row, whatever its multiplier.
    penalty_max : float
        Largest penalty before a problem is called infeasible.
    tol_step : float
        Converged when the scaled step's infinity norm is below this.
    tol_defect : float
        ... and the scaled defects' infinity norm is below this.
    tol_cost : float
        ... or when the predicted merit reduction is below ``tol_cost * (1 + |merit|)``.
    tol_stall : float
        ... or when the cost has changed by less than ``tol_stall * |cost|`` over the last
        ``stall_iterations`` accepted steps, the defects met at every one of them: a flat valley
        the steps still creep along (where a bound touches between two nodes, the touch
        slides), stopped as IPOPT stops at an "acceptable" point.
    stall_iterations : int
        The window of that test [accepted steps], >= 1.
    max_qp_failures : int
        Consecutive failed QPs (each retried with a smaller radius) before SOLVER_FAILED.
    second_order_correction : bool
        When a step's ratio is poor, solve the same QP once more with the step's second-order
        defect error on the right-hand side, and keep the better of the two steps.
    second_order : bool
        Add the curvature of the dynamics, weighted by the last QP's duals, to the subproblem,
        convexified by a Gauss-Newton term sigma J'J that vanishes on the linearised defects
        (an SQP step; superlinear convergence where the plain SCP step converges linearly).
    scale_controls_to_guess : bool
        Scale each free control by its root-mean-square over the guess wherever that exceeds the
        model's typical magnitude (``model.u_scale``), fixed for the solver's life (restarts
        keep it). A guess whose controls run far above their typical size makes the normalised
        cost huge, and the L1 weights then far below exact: the first QP trades the defects for
        cost, and the steps crawl back.
    verbose : bool
        Print the iteration table while solving.
    """

    max_iterations: int = 100    # SCP iterations before the loop stops with MAX_ITERATIONS
    radius0: float = 10.0        # initial trust radius (scaled step; proximal weight 1/radius^2)
    radius_min: float = 1e-9     # radius below which the loop stops (SOLVER_FAILED: no progress)
    radius_max: float = 1e3      # largest trust radius
    rho_accept: float = 1e-4     # accept a step when actual/predicted merit reduction exceeds this
    rho_shrink: float = 0.25     # below this ratio the radius shrinks
    rho_grow: float = 0.75       # above this ratio, with the step on the boundary, the radius grows
    shrink: float = 0.5          # radius factor on shrinking
    grow: float = 2.0            # radius factor on growing
    penalty: float = 100.0       # initial L1 weight on scaled defects, per unit of normalised cost
    penalty_dual_factor: float = 2.0  # each row's L1 weight tends to this times its defect multiplier
    penalty_min: float = 1.0     # least L1 weight of a row [normalised cost per scaled defect]
    penalty_max: float = 1e9     # largest penalty before a problem is called infeasible
    tol_step: float = 1e-6       # convergence: inf-norm of the scaled step
    tol_defect: float = 1e-8     # convergence: inf-norm of the scaled defects
    tol_cost: float = 1e-9       # convergence: predicted merit reduction relative to 1 + |merit|
    tol_stall: float = 1e-6      # convergence: the cost's change over stall_iterations steps, relative to |cost|
    stall_iterations: int = 5    # window of the stall test [accepted steps]
    max_qp_failures: int = 4     # consecutive QP failures before SOLVER_FAILED
    second_order_correction: bool = True  # on a poor ratio, re-solve once with the defects' curvature error
    second_order: bool = True    # add the dynamics' curvature, weighted by the QP duals, to the QP
    scale_controls_to_guess: bool = False  # a free control's scale: max(model.u_scale, its RMS over the guess)
    verbose: bool = False        # print the iteration table

    def __post_init__(self):
        integer("SCPSettings.stall_iterations", self.stall_iterations, 1, 10 ** 6)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("verbose", "second_order", "second_order_correction", "scale_controls_to_guess"):
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"SCPSettings.{f.name} must be True or False, got {v!r}")
                continue
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"SCPSettings.{f.name} must be finite and > 0, got {v!r}")
        if not (0 < self.rho_accept <= self.rho_shrink < self.rho_grow < 1):
            raise ValueError("SCPSettings needs 0 < rho_accept <= rho_shrink < rho_grow < 1")
        if not (0 < self.shrink < 1 < self.grow):
            raise ValueError("SCPSettings needs 0 < shrink < 1 < grow")
        if not self.tol_stall < 1.0:
            raise ValueError(f"SCPSettings.tol_stall must be in (0, 1) (a relative change of the cost), "
                             f"got {self.tol_stall:g}")
        if not self.penalty_min <= self.penalty_max:
            raise ValueError(f"SCPSettings.penalty_min must be <= penalty_max = {self.penalty_max:g}, "
                             f"got {self.penalty_min:g}")
        if not self.penalty_min <= self.penalty <= self.penalty_max:
            raise ValueError(f"SCPSettings.penalty must be in [penalty_min, penalty_max] = [{self.penalty_min:g}, "
                             f"{self.penalty_max:g}], got {self.penalty:g}")
        if not self.radius_min <= self.radius0 <= self.radius_max:
            raise ValueError("SCPSettings needs radius_min <= radius0 <= radius_max")


def update_trust_region(rho: float, radius: float, s: SCPSettings, may_grow: bool = True):
    """The trust-region rule: returns ``(new_radius, accept)``.

    A poor ratio of actual to predicted reduction rejects the step and shrinks the region; a
    fair one accepts and shrinks; a good one accepts and grows, unless ``may_grow`` is false.

    Parameters
    ----------
    rho : float
        Ratio of the actual to the predicted merit reduction.
    radius : float
        Current trust radius.
    s : SCPSettings
        Thresholds and factors.
    may_grow : bool
        False right after a rejected step: the radius it was rejected at is known to be too
        large, and growing back to it would repeat the rejection.
    """
    if rho < s.rho_accept:
        return max(s.shrink * radius, s.radius_min * 0.1), False
    if rho < s.rho_shrink:
        return max(s.shrink * radius, s.radius_min * 0.1), True
    if rho > s.rho_grow and may_grow:
        return min(s.grow * radius, s.radius_max), True
    return radius, True


def control_scale(problem: OptimalControlProblem, U) -> np.ndarray:
    """The controls' typical magnitudes for a guess: each free control's root-mean-square over
    ``U`` where that exceeds ``model.u_scale``, else the model's (a held control keeps it).

    Parameters
    ----------
    problem : OptimalControlProblem
        The problem.
    U : array_like
        The guess's controls, shape ``(n_unodes, n_u)``.
    """
    base = np.asarray(problem.model.u_scale, float)
    U = np.asarray(U, float)
    if U.ndim != 2 or U.shape[1] != base.size or not np.all(np.abs(U) <= MAX_CONTROL_SCALE):
        raise ValueError(f"U must be controls of shape (nodes, {base.size}), each of magnitude at most "
                         f"{MAX_CONTROL_SCALE:g}, got shape {U.shape}")
    scale = base.copy()
    free = list(problem.free_controls)
    scale[free] = np.maximum(base[free], np.sqrt(np.mean(U[:, free] ** 2, axis=0)))
    return scale


@dataclass
class IterationRecord:
    """One row of the iteration table."""

    iteration: int
    cost: float
    defect: float
    virtual_control: float
    radius: float
    rho: float
    step: float
    accepted: bool
    penalty: float
    qp_iterations: int
    linearize_s: float
    assemble_s: float
    qp_s: float


@dataclass(frozen=True)
class Column:
    """A column of the iteration table: the record field, its header and its format."""

    field: str
    header: str
    fmt: str


#: The iteration table, declared as data: printing and the history both follow it.
ITERATION_COLUMNS = (
    Column("iteration", "iter", "{:>4d}"),
    Column("cost", "cost", "{:>13.6e}"),
    Column("defect", "defect", "{:>9.2e}"),
    Column("virtual_control", "vc", "{:>9.2e}"),
    Column("radius", "radius", "{:>9.2e}"),
    Column("rho", "ratio", "{:>8.3f}"),
    Column("step", "step", "{:>9.2e}"),
    Column("accepted", "ok", "{!s:>5}"),
    Column("qp_iterations", "qp_it", "{:>6d}"),
    Column("qp_s", "qp_ms", "{:>7.2f}"),
)


def format_iteration_header() -> str:
    """The iteration table's header line."""
    widths = [len(c.fmt.format(0 if "d" in c.fmt else (True if "!s" in c.fmt else 0.0)))
              for c in ITERATION_COLUMNS]
    return " ".join(f"{c.header:>{w}}" for c, w in zip(ITERATION_COLUMNS, widths))


def format_iteration(rec: IterationRecord) -> str:
    """One iteration as a table line.

    Parameters
    ----------
    rec : IterationRecord
        The record.
    """
    out = []
    for c in ITERATION_COLUMNS:
        v = getattr(rec, c.field)
        out.append(c.fmt.format(v * 1e3 if c.field == "qp_s" else v))
    return " ".join(out)


@dataclass
class SCPCounters:
    """Work counters of one solve."""

    iterations: int = 0
    accepted: int = 0
    rejected: int = 0
    qp_failures: int = 0
    qp_iterations: int = 0
    penalty_raises: int = 0
    corrections: int = 0
    linearize_s: float = 0.0
    assemble_s: float = 0.0
    qp_s: float = 0.0


class SCPSolver:
    """The SCP loop as a state machine (in the manner of scipy's ``OdeSolver``).

    Parameters
    ----------
    problem : OptimalControlProblem
        The problem.
    guess : tuple of ndarray
        Initial states ``(n_nodes, n_x)`` and controls ``(n_unodes, n_u)`` on the
        discretisation's nodes. They are moved into the bounds first.
    transcription : MultipleShooting or other transcription, optional
        Default multiple shooting with first-order hold.
    solver : str or backend, optional
        ``"ipm"`` (default: the banded interior-point method, which hands QPs it does not fit to
        OSQP), ``"osqp"``, ``"clarabel"``, ``"cvxpy"``, or a backend object.
    settings : SCPSettings, optional
        Tuning.
    discretization : Discretization, optional
        A discretisation already bound to ``problem`` (reused by receding-horizon control).

    Attributes
    ----------
    status : Status
        RUNNING until the loop ends.
    message : str
        Why it ended.
    z : ndarray
        The current iterate (states and controls stacked).
    history : list of IterationRecord
        One record per iteration.
    """

    def __init__(self, problem, guess, transcription=None, solver="ipm", settings=None,
                 discretization=None):
        if not isinstance(problem, OptimalControlProblem):
            raise TypeError(f"problem must be an OptimalControlProblem, got {type(problem).__name__}")
        self.problem = problem
        self.settings = settings if settings is not None else SCPSettings()
        if not isinstance(self.settings, SCPSettings):
            raise TypeError("settings must be an SCPSettings")
        self.transcription = transcription if transcription is not None else MultipleShooting()
        self.disc = discretization if discretization is not None else self.transcription.discretize(problem)
        self.cost = QuadraticCost(self.disc)
        u_scale = control_scale(problem, self._checked(guess)[1]) if self.settings.scale_controls_to_guess else None
        self.qp = TrustRegionQP(self.disc, self.cost, self.settings.penalty, second_order=self.settings.second_order,
                                u_scale=u_scale)
        self.backend = make_backend(solver) if isinstance(solver, str) else solver
        self.qp.adapt_to(self.backend)
        self._hess_diag = np.flatnonzero(self.disc.hess_rows == self.disc.hess_cols)
        self._hess_diag_var = self.disc.hess_rows[self._hess_diag]
        self.solve_time_s = 0.0
        self._begin(guess)
        if self.settings.verbose:
            print(format_iteration_header())

    def restart(self, guess, x0=None, x_track=None, u_track=None) -> None:
        """Start a new solve on the same transcription and QP pattern (receding horizon).

        The backend keeps its set-up factorisation pattern and is only updated. ``problem``
        keeps its original ``x0`` for reference; the QP takes the new one.

        Parameters
        ----------
        guess : tuple of ndarray
            Initial states and controls on the nodes (for example the last plan, shifted).
        x0 : array_like, optional
            New initial state; it may lie outside the state bounds (the bounds then act on
            the later nodes only).
        x_track : ndarray, optional
            New tracked states at the nodes.
        u_track : ndarray, optional
            New control reference at the nodes.
        """
        if x0 is not None:
            self.qp.set_initial_state(x0)
        if x_track is not None or u_track is not None:
            self.cost.set_reference(self.problem.x_track if x_track is None else x_track, u_track)
        self._begin(guess)

    def _checked(self, guess):
        """``guess`` as finite states and controls of the discretisation's shapes."""
        X, U = (np.asarray(a, dtype=float) for a in guess)
        disc = self.disc
        if X.shape != (disc.n_nodes, disc.n_x) or U.shape != (disc.n_unodes, disc.n_u):
            raise ValueError(f"guess must be states of shape {(disc.n_nodes, disc.n_x)} and controls "
                             f"of shape {(disc.n_unodes, disc.n_u)}, got {X.shape} and {U.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            raise ValueError("guess must be finite")
        return X, U

    def _begin(self, guess) -> None:
        """Check and project ``guess``, reset the run's state, and integrate the starting point."""
        X, U = self._checked(guess)
        disc = self.disc
        self.z = self.qp.project(disc.pack(X, U))
        Xp = disc.unpack(self.z)[0]
        model = self.problem.model
        if not np.all(model.in_domain(Xp)):
            raise ValueError(f"guess must satisfy {model.domain_message()} at every node")
        self.radius = self.settings.radius0
        self.penalty = self.settings.penalty
        self.qp.set_penalty(self.penalty)
        self.status = Status.RUNNING
        self.message = "running"
        self.history: list[IterationRecord] = []
        self.counters = SCPCounters()
        self.duals = None
        self._last_virtual = np.inf
        self._defect_at_raise = None
        self._warm = None
        self._active = None          # variables the last accepted QP held on a bound
        self._held = None            # ... and the one before it too
        self._consecutive_failures = 0
        self._just_rejected = False   # the last step was rejected: the next good one does not grow the radius
        self._flat = 0                # rejected QPs that predicted no decrease, since the last accepted step or raise
        self._t_start = time.perf_counter()
        # the first iteration linearises at this very point: integrate once, with sensitivities
        X, U = disc.unpack(self.z)
        with np.errstate(all="ignore"):
            self.c, jac = disc.constraints(X, U, jacobian=True)
        self._linearization = (self.z, self.c, jac)
        self.counters.linearize_s += time.perf_counter() - self._t_start
        self.merit = self._merit(self.z, self.c)

    # -- helpers ------------------------------------------------------------------
    def _defects(self, z):
        X, U = self.disc.unpack(z)
        with np.errstate(all="ignore"):
            return self.disc.constraints(X, U, jacobian=False)[0]

    def _merit(self, z, c):
        return self.qp.merit(z, c)

    @property
    def defect_norm(self) -> float:
        """Infinity norm of the scaled defects at the current iterate."""
        return float(np.abs(self.c / self.qp.c_scale).max()) if self.c.size else 0.0

    def _finish(self, status, message):
        self.status = status
        self.message = message
        self.solve_time_s = time.perf_counter() - self._t_start

    def _set_weights(self, weights):
        """New L1 weights of the defect rows; the merit of the current point follows."""
        if np.max(weights, initial=0.0) > self.qp.penalty:
            self.counters.penalty_raises += 1
            self._flat = 0                # the flat predictions were the lighter weights'
        self.qp.set_weights(weights)
        self.penalty = self.qp.penalty
        self.merit = self._merit(self.z, self.c)

    def _update_weights(self, y_defects):
        """The defect rows' L1 weights after an accepted step.

        Near feasibility (the linearised defects met, the defects below
        :data:`WEIGHT_DECAY_DEFECT`), Powell's rule: each row's weight up to
        ``penalty_dual_factor`` times its multiplier at once, down towards it by halves, never
        below ``penalty_min``. Before, every row is raised to that multiple of the largest
        multiplier: a row whose multiplier is small while the defects are still being closed
        may need a large one at the solution, and a light weight lets the steps trade its
        defect for cost.
        """
        s = self.settings
        target = s.penalty_dual_factor * np.abs(y_defects)
        target = np.where(np.isfinite(target), target, 0.0)     # a NaN multiplier sets no target
        w = self.qp.weights
        if self._last_virtual <= s.tol_defect and self.defect_norm <= WEIGHT_DECAY_DEFECT:
            new = np.maximum(target, 0.5 * (w + target))
        else:
            new = np.maximum(w, target.max(initial=0.0))
        new = np.clip(new, s.penalty_min, s.penalty_max)
        if not np.array_equal(new, w):
            self._set_weights(new)

    # -- the loop -----------------------------------------------------------------
    def step(self) -> Status:
        """Run one SCP iteration; returns the status afterwards."""
        if self.status is not Status.RUNNING:
            raise RuntimeError(f"the solver has finished ({self.status.value}); make a new one")
        s = self.settings
        disc = self.disc
        t0 = time.perf_counter()
        X, U = disc.unpack(self.z)
        cached = self._linearization
        if cached is not None and cached[0] is self.z:
            c, jac = cached[1], cached[2]
        else:
            # a diverging iterate overflows here; its non-finite QP data is then refused and counted
            with np.errstate(over="ignore", invalid="ignore"):
                c, jac = disc.constraints(X, U, jacobian=True)
        self._linearization = None
        t1 = time.perf_counter()
        curvature = None
        if self.settings.second_order and self.duals is not None and self._last_virtual <= s.tol_defect:
            # only while the linearised defects can be met: with a virtual control in play the
            # Gauss-Newton term that convexifies the curvature would also weigh the violation
            curvature = disc.lagrangian_hessian(X, U, self.duals)
        if curvature is not None and self._held is not None and self.defect_norm <= HELD_BOUND_DEFECT:
            # the curvature is only needed definite where the bounds let the step move, but the
            # QP's test takes the defects' null space whole: with the pump on its rate limit it
            # fails, and every step would be a first-order one (linear convergence)
            where = self._hess_diag[self._held[self._hess_diag_var]]
            unit = 1.0 / self.qp.z_scale[disc.hess_rows[where]] ** 2
            pinned = curvature.copy()
            weight = ACTIVE_BOUND_CURVATURE
            while True:
                pinned[where] = curvature[where] + weight * unit
                data = self.qp.data(self.z, c, jac, self.radius, pinned)
                if self.qp.sigma > 0.0 or not 0.0 < weight < ACTIVE_BOUND_CURVATURE_MAX:
                    break
                weight *= 10.0
        else:
            data = self.qp.data(self.z, c, jac, self.radius, curvature)
        t2 = time.perf_counter()
        sol = self.backend.solve(data, self._warm)
        cnt = self.counters
        cnt.iterations += 1
        cnt.linearize_s += t1 - t0
        cnt.assemble_s += t2 - t1
        cnt.qp_s += sol.time_s
        cnt.qp_iterations += sol.iterations
        it = cnt.iterations
        if not sol.ok:
            cnt.qp_failures += 1
            self._consecutive_failures += 1
            self._warm = None
            self.radius = max(self.radius * s.shrink, s.radius_min * 0.1)
            self._record(it, np.nan, np.nan, False, np.nan, sol, t1 - t0, t2 - t1)
            if self._consecutive_failures >= s.max_qp_failures:
                self._finish(Status.SOLVER_FAILED,
                             f"the QP solver failed {self._consecutive_failures} times in a row "
                             f"(last status: {sol.status})")
            elif it >= s.max_iterations:
                self._finish(Status.MAX_ITERATIONS, f"stopped after {it} iterations")
            return self.status
        self._consecutive_failures = 0
        z_new, c_new, nu, rho, predicted, step_norm = self._trial(sol)
        if s.second_order_correction and rho < s.rho_grow and c_new is not None:
            # re-solve with the defects' second-order error moved to the right-hand side
            error = c_new - (c + self.qp.jacobian_times(jac, z_new - self.z))
            data = self.qp.with_defects(data, c + error)
            sol2 = self.backend.solve(data, (sol.x, sol.y))
            cnt.qp_s += sol2.time_s
            cnt.qp_iterations += sol2.iterations
            if sol2.ok:
                trial2 = self._trial(sol2)
                # a corrected step the model itself calls no decrease is no candidate: its ratio
                # is a placeholder, and taken, it would pass for a stationary point
                if trial2[3] > rho and trial2[4] > s.tol_cost * (1.0 + abs(self.merit)):
                    z_new, c_new, nu, rho, predicted, step_norm = trial2
                    sol = sol2
                    cnt.corrections += 1
        weights_solved = self.qp.weights          # the step's own update may change them (below)
        self.radius, accepted = update_trust_region(rho, self.radius, s, may_grow=not self._just_rejected)
        self._just_rejected = not accepted
        if accepted:
            self.z, self.c = z_new, c_new
            self.merit = self._merit(self.z, self.c)
            self._warm = (sol.x, sol.y)
            self.duals = sol.y[:self.qp.n_c] / self.qp.c_scale
            active = self._active_bounds(sol.y)
            # held: on its bound in this step's QP and the last one's (a variable that just
            # reached or is leaving its bound keeps its own curvature)
            held = active & self._active if active is not None and self._active is not None else None
            self._held = held if held is not None and held.any() else None
            self._active = active
            self._last_virtual = float(np.abs(nu).max()) if nu.size else 0.0
            self._update_weights(sol.y[:self.qp.n_c])
            cnt.accepted += 1
        else:
            cnt.rejected += 1
        self._record(it, rho, step_norm, accepted, float(np.abs(nu).max()) if nu.size else 0.0, sol,
                     t1 - t0, t2 - t1)
        self._check_convergence(step_norm, predicted, s.tol_cost * (1.0 + abs(self.merit)), accepted, sol,
                                weights_solved)
        return self.status

    def _active_bounds(self, y):
        """The variables the last accepted QP held on a bound of ``z``: at the bound, with a
        multiplier (None when there are none)."""
        qp = self.qp
        nc, nz = qp.n_c, qp.n_z
        y_box = y[nc:nc + nz]
        gap = ACTIVE_BOUND_GAP * qp.z_scale
        at_bound = (np.abs(self.z - qp.z_lo) <= gap) | (np.abs(self.z - qp.z_hi) <= gap)
        active = at_bound & ~qp.z_fixed & (np.abs(y_box) > ACTIVE_BOUND_MULTIPLIER)
        return active if active.any() else None

    def _trial(self, sol):
        """The step of a QP solution: new point, its defects, ratio and predicted reduction."""
        s = self.settings
        dz, nu = self.qp.step(sol.x)
        z_new = self.qp.project(self.z + dz)
        step_norm = float(np.abs(dz / self.qp.z_scale).max())
        predicted = self.merit - self.qp.model_merit(z_new, nu)
        X_new = self.disc.unpack(z_new)[0]
        c_new = None
        actual = -np.inf
        if np.all(np.isfinite(X_new)) and np.all(self.problem.model.in_domain(X_new)):
            c_new = self._defects(z_new)
            if np.all(np.isfinite(c_new)):
                actual = self.merit - self._merit(z_new, c_new)
            else:
                c_new = None
        tiny = s.tol_cost * (1.0 + abs(self.merit))
        if predicted <= tiny:
            rho = 1.0 if actual >= -tiny else -1.0
        else:
            rho = actual / predicted
        return z_new, c_new, nu, rho, predicted, step_norm

    def _record(self, it, rho, step_norm, accepted, vc, sol, lin, asm):
        rec = IterationRecord(it, self.cost.value(self.z), self.defect_norm, vc, self.radius, rho,
                              step_norm, accepted, self.penalty, sol.iterations, lin, asm, sol.time_s)
        self.history.append(rec)
        if self.settings.verbose:
            print(format_iteration(rec))

    def _check_convergence(self, step_norm, predicted, tiny, accepted, sol, weights):
        s = self.settings
        if accepted:
            self._flat = 0
        elif predicted <= tiny:
            self._flat += 1
        # a step the trust region has all but closed is small whatever the point is
        open_region = self.radius >= STATIONARY_RADIUS
        stationary = (step_norm <= s.tol_step or predicted <= tiny) and open_region
        if not accepted and abs(predicted) <= tiny and self.defect_norm <= s.tol_defect and open_region:
            # the model predicts no decrease from the current point: it is stationary whatever
            # the trial's merit did (a rise by round-off of the penalised defects rejects it).
            # A clearly negative prediction is a QP answer worse than no step, not stationarity
            self._finish(Status.CONVERGED,
                         f"converged in {self.counters.iterations} iterations "
                         f"(predicted reduction {max(predicted, 0.0):.1e}, defect {self.defect_norm:.1e})")
            return
        if stationary and accepted:
            if self.defect_norm <= s.tol_defect:
                self._finish(Status.CONVERGED,
                             f"converged in {self.counters.iterations} iterations "
                             f"(step {step_norm:.1e}, defect {self.defect_norm:.1e})")
                return
            y = np.abs(sol.y[:self.qp.n_c]) if sol.y is not None else np.zeros(self.qp.n_c)
            # a raised penalty that no longer shrinks the violation means the defects cannot be
            # met: stop there instead of climbing to penalty_max
            shrinking = self._defect_at_raise is None or self.defect_norm < 0.9 * self._defect_at_raise
            # a row whose multiplier is near the weight the QP was solved with leans on its
            # virtual control
            if self.penalty < s.penalty_max and np.any(y >= SATURATED_WEIGHT * weights) and shrinking:
                self._defect_at_raise = self.defect_norm
                self._set_weights(np.minimum(10.0 * self.qp.weights, s.penalty_max))
            else:
                self._finish(Status.INFEASIBLE,
                             f"infeasible: the dynamics cannot be met within the bounds; {self._least_violation()}")
                return
        if self._stalled():
            window = self._stall_window()
            change = (window[-1].cost - window[0].cost) / max(abs(window[-1].cost), 1e-300)
            self._finish(Status.CONVERGED,
                         f"converged in {self.counters.iterations} iterations (the cost changed {change:+.1e} "
                         f"over the last {s.stall_iterations} accepted steps, defect {self.defect_norm:.1e})")
            return
        if self.radius < s.radius_min:
            last = self.history[-1] if self.history else None
            if (self.penalty >= s.penalty_max and self.counters.penalty_raises > 0
                    and self.defect_norm > s.tol_defect and last is not None
                    and last.virtual_control >= LINEARISED_INFEASIBLE * self.defect_norm
                    and self._flat >= FLAT_PREDICTIONS):
                # at the largest weight the model predicts no decrease and its defects cannot
                # be reduced: a stationary point of the violation, which no smaller step leaves
                self._finish(Status.INFEASIBLE,
                             f"infeasible (locally: at the largest penalty the linearised defects could not be "
                             f"reduced, and the trust region closed); {self._least_violation()}")
                return
            window = self._stall_window()[-2:]
            if (self.defect_norm <= s.tol_defect and len(window) == 2 and window[1].radius >= STATIONARY_RADIUS
                    and self._cost_unchanged(window)):
                # feasible, and the last accepted step, taken in an open region, left the cost as
                # it was: the steps the region then rejected were the QPs' round-off, which L1
                # weights of 1e7-1e8 magnify (a step accepted in a closed region proves nothing)
                self._finish(Status.CONVERGED,
                             f"converged to the QPs' accuracy in {self.counters.iterations} iterations (the trust "
                             f"region closed at a feasible point, defect {self.defect_norm:.1e}, the cost unchanged "
                             f"by the last accepted step)")
                return
            self._finish(Status.SOLVER_FAILED,
                         f"no progress: the trust region collapsed to {self.radius:.1e} "
                         f"(defect {self.defect_norm:.1e})")
        elif self.counters.iterations >= s.max_iterations and self.status is Status.RUNNING:
            self._finish(Status.MAX_ITERATIONS,
                         f"stopped after {self.counters.iterations} iterations "
                         f"(step {step_norm:.1e}, defect {self.defect_norm:.1e})")

    def _stall_window(self) -> list:
        """The records of the last ``stall_iterations`` accepted steps and of the point they
        started from (a rejected step leaves the point, and its record, as they were)."""
        accepted = [r for r in self.history if r.accepted]
        return accepted[-self.settings.stall_iterations - 1:]

    def _stalled(self) -> bool:
        """Whether this iteration's accepted step ends ``stall_iterations`` accepted steps over
        which the cost changed by less than ``tol_stall`` (relative), the defects met at each."""
        s = self.settings
        if not (self.history and self.history[-1].accepted):
            return False
        window = self._stall_window()
        if len(window) <= s.stall_iterations or any(not r.defect <= s.tol_defect for r in window):
            return False
        return self._cost_unchanged(window)

    def _cost_unchanged(self, window) -> bool:
        """Whether the cost changed by at most ``tol_stall`` (relative) from the first record of
        ``window`` to its last."""
        first, last = window[0].cost, window[-1].cost
        return bool(np.isfinite(first) and np.isfinite(last)
                    and abs(first - last) <= self.settings.tol_stall * abs(last))

    def _least_violation(self) -> str:
        """The largest remaining defect, as the infeasible verdicts report it."""
        worst = self.worst_violation()
        return f"least violation {worst['value']:.3g} {worst['unit']} in {worst['state']} at t = {worst['t']:.3g} s"

    def worst_violation(self) -> dict:
        """The largest remaining defect: its state, unit, time and value."""
        disc, model = self.disc, self.problem.model
        c = np.abs(self.c / self.qp.c_scale).reshape(-1, disc.n_x)
        k, i = np.unravel_index(int(np.argmax(c)), c.shape)
        raw = np.abs(self.c).reshape(-1, disc.n_x)
        # the time each defect block belongs to: the end of its interval for multiple shooting
        times = getattr(disc, "constraint_times", None)
        t_k = float(times[k]) if times is not None else float(disc.t[min(k + 1, disc.n_nodes - 1)])
        return {"state": model.state_names[i], "unit": model.state_units[i],
                "t": t_k, "value": float(raw[k, i]),
                "max_by_state": {n: float(raw[:, j].max()) for j, n in enumerate(model.state_names)}}

    def stop(self, status: Status, message: str) -> None:
        """End a running solve at its current iterate with a verdict drawn outside the loop (a
        check on the problem that needs no iteration, say).

        Parameters
        ----------
        status : Status
            The verdict, not RUNNING.
        message : str
            Why, in one line.
        """
        if self.status is not Status.RUNNING:
            raise RuntimeError(f"the solver has finished ({self.status.value})")
        if status is Status.RUNNING:
            raise ValueError("status must be a verdict, not running")
        self._finish(status, message)

    def run(self) -> Status:
        """Step until the loop ends; returns the final status."""
        while self.status is Status.RUNNING:
            self.step()
        return self.status

    def result(self, strategy: str = "user", attempts=None):
        """The current iterate as a :class:`~glidermpc.ocp.result.Result` (not flown out).

        Parameters
        ----------
        strategy : str
            Name of the start this solve came from.
        attempts : list of dict, optional
            The starts tried (default: this one).
        """
        from glidermpc.ocp.result import Result

        disc, cnt = self.disc, self.counters
        costates = None
        if self.duals is not None:
            costates = (self.duals * self.qp.cost_scale).reshape(-1, disc.n_x)
        if attempts is None:
            attempts = [{"shape": strategy, "status": self.status, "cost": self.cost.value(self.z),
                         "iterations": cnt.iterations}]
        return Result(problem=self.problem, disc=disc, t=disc.t.copy(), X=self.X.copy(), U=self.U.copy(),
                      status=self.status, message=self.message, cost=self.cost.value(self.z),
                      cost_fixed=self.cost.fixed(self.z), cost_terms=self.cost.terms(self.z),
                      iterations=cnt.iterations, history=list(self.history), solve_time_s=self.solve_time_s,
                      strategy=strategy, costates=costates, counters=dict(vars(cnt)),
                      violation=self.worst_violation() if self.status is Status.INFEASIBLE else None,
                      attempts=list(attempts))

    @property
    def X(self):
        """Current node states."""
        return self.disc.unpack(self.z)[0]

    @property
    def U(self):
        """Current control nodes."""
        return self.disc.unpack(self.z)[1]


def solve(problem, guess, transcription=None, solver="ipm", settings=None, fly_out=True):
    """Solve ``problem`` by SCP from ``guess``; the :class:`~glidermpc.ocp.result.Result`.

    Parameters
    ----------
    problem : OptimalControlProblem
        The problem.
    guess : tuple of ndarray
        Initial states and controls on the discretisation's nodes.
    transcription : optional
        Default :class:`~glidermpc.ocp.shooting.MultipleShooting`.
    solver : str or backend
        QP backend.
    settings : SCPSettings, optional
        Tuning.
    fly_out : bool
        Re-integrate the answer with an adaptive integrator and store its errors.
    """
    s = SCPSolver(problem, guess, transcription=transcription, solver=solver, settings=settings)
    s.run()
    result = s.result()
    if fly_out:
        result.fly_out()
    return result
