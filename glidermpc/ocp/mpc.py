"""Receding-horizon control on the SCP engine: the offline machinery, warm-started and shifted.

Loop verb::

    u = mpc.step(t, x_hat)

``x_hat`` is the estimated model state at time ``t`` (from the EKF); ``u`` the command held over
the next flight-computer cycle. The prediction uses the same transcription, QP assembly and
backend as the offline optimiser: a zero-order hold whose first interval is one cycle, so the
plan's first control is exactly what the actuators are asked to do. One SCP iteration per step
(real-time iteration) by default, or iterations to convergence.

Two objectives:

* ``"track"``: follow the offline optimal schedule (states and controls) over a horizon of
  fixed length that slides with time; past the schedule's end the reference is its final
  state and zero rates. The QP keeps one pattern: OSQP is set up once and then updated.
* ``"shrinking"``: re-optimise the rest of the manoeuvre, from ``t`` to ``tf``, to the target
  climb inside a terminal box, at the offline problem's own cost; the horizon shrinks with
  time (its intervals shorten, its pattern stays).

Constraints are the offline problem's bounds: the stall margin on alpha, the battery's travel
and speed (Xcm and UX), the bladder's range and the pump's speed (W and UW). A state that is
already outside its bounds is not a crash: the QP's virtual control absorbs what cannot be met,
and the violation is reported in :attr:`MPC.stats`. When a QP fails, the controller falls back
to its previous plan, shifted by one cycle, and counts and logs the fallback.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from glidermpc.checks import integer, real, vector
from glidermpc.ocp.integrate import rk4_hold
from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.ocp.problem import OptimalControlProblem
from glidermpc.ocp.qp.backends import QPSolution
from glidermpc.ocp.qp.registry import BACKENDS, make_backend
from glidermpc.ocp.scp import SCPSettings, SCPSolver
from glidermpc.ocp.status import Status

__all__ = ["MPCSettings", "MPC", "PathStates", "OBJECTIVES", "RK4_STABLE_STEP", "stable_substep"]

#: The MPC's objectives.
OBJECTIVES = ("track", "shrinking")

#: |lambda h| the prediction's RK4 substep keeps to (its real-axis stability limit is 2.785).
RK4_STABLE_STEP = 2.0

#: OSQP settings of the MPC's QPs, over :data:`~glidermpc.ocp.qp.backends.OSQP_SETTINGS`.
MPC_OSQP_SETTINGS = {
    "eps_abs": 1e-5,        # absolute residual tolerance (scaled variables)
    "eps_rel": 1e-5,        # relative residual tolerance
    "polishing": False,     # no active-set polish: one factorisation per QP instead of two
}


@dataclass(frozen=True)
class MPCSettings:
    """Tuning of the receding-horizon controller (SI units).

    Parameters
    ----------
    objective : {"track", "shrinking"}
        Track the offline schedule, or re-optimise the rest of the manoeuvre to the target.
    horizon : int
        Intervals in the prediction horizon (>= 2).
    cycle : float
        Flight-computer cycle [s]: the first interval, over which the command is held.
    interval : float or None
        Length of the later intervals in ``track`` [s]; default ``cycle``.
    iterations : int or None
        SCP iterations per step; 1 is the real-time iteration, None runs to convergence.
    rescue_iterations : int
        Further iterations allowed when the last one was rejected or needed virtual control
        (the shifted plan is far from what the state now allows, e.g. an unreachable target).
    q_track : tuple of float
        ``track``: weights of the squared state errors, each divided by the model's scale of
        that state, per second.
    r_track : tuple of float
        ``track``: weights of the squared control deviations from the schedule, scaled alike.
    terminal_tol : tuple of float
        ``shrinking``: half-widths of the terminal box around the target state, in the model's
        state units.
    max_substep : float or None
        Longest RK4 substep of the prediction [s]. None (default): :data:`RK4_STABLE_STEP` over
        the largest |eigenvalue| of df/dx along the reference, at most one cycle. RK4 is stable
        only for |lambda h| below about 2.8 (2.785 on the negative real axis); a longer substep
        amplifies a fast mode the estimate excites instead of damping it (the report's vehicle has
        a pitch mode at -4 1/s: with 1 s substeps its prediction grew by five per second and the
        SCP needed virtual control to explain the state).
    solver : str
        QP backend: ``"osqp"`` (default), ``"clarabel"`` or ``"cvxpy"``.
    delay_cycles : int
        Whole cycles between the estimate's time and the instant the command acts (0: from the
        instant it is computed). The state is predicted over the commands already issued.

    The weights and the terminal box default to the model's ``default_tracking_weights`` and
    ``default_terminal_tol`` where it has them, else to 10 per state and 1% of each state's scale.
    """

    objective: str = "track"          # "track" the offline schedule or "shrinking" horizon to the target
    horizon: int = 20                 # prediction intervals
    cycle: float = 4.0                # flight-computer cycle = first interval [s]
    interval: float | None = None     # later intervals in "track" [s]; None: one cycle
    iterations: int | None = 1        # SCP iterations per step (1: real-time iteration; None: converge)
    rescue_iterations: int = 10       # more iterations when a step is rejected or needs virtual control
    q_track: tuple | None = None      # state-error weights on (x - x_ref)/x_scale, per s; None: the model's
    r_track: tuple | None = None      # control-deviation weights on (u - u_ref)/u_scale, per s; None: 0.01 each
    terminal_tol: tuple | None = None  # "shrinking": terminal box [model units]; None: the model's
    max_substep: float | None = None  # RK4 substep of the prediction [s]; None: from the model's fastest mode
    solver: str = "osqp"              # QP backend
    delay_cycles: int = 0             # cycles before a command acts; the plan starts after them

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.solver not in BACKENDS:
            raise ValueError(f"solver must be one of {sorted(BACKENDS)}, got {self.solver!r}")
        integer("horizon", self.horizon, 2, 10_000)
        for name in ("cycle",) + tuple(n for n in ("max_substep", "interval") if getattr(self, n) is not None):
            real(name, getattr(self, name), 0.0, 3600.0, lo_open=True, unit="s")
        if self.iterations is not None:
            integer("iterations", self.iterations, 1)
        integer("rescue_iterations", self.rescue_iterations, 0)
        integer("delay_cycles", self.delay_cycles, 0, self.horizon)    # a plan must outlast its delay
        for name in ("q_track", "r_track", "terminal_tol"):
            if getattr(self, name) is None:
                continue
            v = np.asarray(getattr(self, name), float)
            if v.ndim != 1 or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"{name} must be a sequence of finite numbers >= 0, got {getattr(self, name)!r}")

    def replace(self, **changes) -> "MPCSettings":
        """A copy with some fields changed, validated again.

        Parameters
        ----------
        **changes
            Field names and new values.
        """
        import dataclasses

        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class PathStates:
    """States appended to the model so that a path limit is a state bound (a depth limit, say).

    Attributes
    ----------
    model : Model
        The augmented model: its first ``n_x`` states are the problem model's, and the appended
        ones do not feed back into them (their rates depend on the base state and controls only).
    lo, hi : tuple of float
        Bounds on the appended states, in their units (``-inf``/``inf`` for none).
    """

    model: object
    lo: tuple
    hi: tuple


class _Injectable:
    """A backend wrapper that fails the next ``pending`` solves (tests and drills)."""

    def __init__(self, backend):
        self.backend = backend
        self.pending = 0
        self.name = getattr(backend, "name", "backend")
        self.last_status = ""

    def solve(self, data, warm=None):
        if self.pending > 0:
            self.pending -= 1
            sol = QPSolution(False, None, None, "injected failure", 0, 0.0)
        else:
            sol = self.backend.solve(data, warm)
        self.last_status = sol.status
        return sol


class MPC:
    """Receding-horizon controller on the SCP engine.

    Parameters
    ----------
    problem : OptimalControlProblem
        The offline problem: model, tf, the target ``xf`` and the bounds (actuator limits and
        stall margin). Its fixed controls are freed: the MPC commands every control.
    reference : Result
        The offline optimal schedule (tracked by ``track``; the first warm start of both).
    settings : MPCSettings, optional
        Tuning.
    path : PathStates, optional
        Appended states with bounds (a path limit). ``x_hat`` then ends with their estimates.

    Attributes
    ----------
    plan : tuple or None
        The latest plan ``(t, X, U)``: node times [s], states and the interval controls.
    stats : dict
        Per-step lists ``step_time_s``, ``iterations``, ``violation`` and ``timers``
        (``linearise``, ``assemble``, ``solve`` [s]); ``fallbacks`` and ``fallback_log``.
    """

    def __init__(self, problem: OptimalControlProblem, reference, settings: MPCSettings | None = None,
                 path: PathStates | None = None):
        if not isinstance(problem, OptimalControlProblem):
            raise TypeError(f"problem must be an OptimalControlProblem, got {type(problem).__name__}")
        settings = settings if settings is not None else MPCSettings()
        if not isinstance(settings, MPCSettings):
            raise TypeError(f"settings must be an MPCSettings, got {type(settings).__name__}")
        for attr in ("state_at", "control_at", "t"):
            if not hasattr(reference, attr):
                raise TypeError("reference must be a Result (with state_at, control_at and t)")
        model = problem.model
        q_track = _sized(settings.q_track, getattr(model, "default_tracking_weights", None), 10.0, model.n_x)
        r_track = _sized(settings.r_track, None, 0.01, model.n_u)
        terminal_tol = _sized(settings.terminal_tol, getattr(model, "default_terminal_tol", None),
                              0.01 * np.asarray(model.x_scale, float), model.n_x)
        for name, v, n in (("q_track", q_track, model.n_x), ("r_track", r_track, model.n_u),
                           ("terminal_tol", terminal_tol, model.n_x)):
            if len(v) != n:
                raise ValueError(f"settings.{name} must have {n} entries for {type(model).__name__}, got {len(v)}")
        self.problem, self.reference, self.settings = problem, reference, settings
        self.path = path
        self._x_lo, self._x_hi, self._xf = problem.x_lo, problem.x_hi, problem.xf
        self._q_track, self._r_track, self._terminal_tol = q_track, r_track, terminal_tol
        if path is not None:
            if not isinstance(path, PathStates):
                raise TypeError(f"path must be a PathStates, got {type(path).__name__}")
            extra = path.model.n_x - model.n_x
            if extra < 1 or tuple(path.model.state_names[:model.n_x]) != tuple(model.state_names) \
                    or len(path.lo) != extra or len(path.hi) != extra:
                raise ValueError("path.model must append states to the problem's model, with a (lo, hi) bound each")
            self.base_model = model
            model = path.model
            self._x_lo = np.append(self._x_lo, np.asarray(path.lo, float))
            self._x_hi = np.append(self._x_hi, np.asarray(path.hi, float))
            self._xf = np.append(self._xf, np.zeros(extra))
            self._q_track = np.append(self._q_track, np.zeros(extra))        # a limit, not a target
            self._terminal_tol = np.append(self._terminal_tol, np.full(extra, np.inf))
        self.model = model
        self.tf = problem.tf
        self.max_substep = settings.max_substep if settings.max_substep is not None else \
            stable_substep(problem.model, reference, settings.cycle)
        self.transcription = MultipleShooting("zoh", max_substep=self.max_substep)
        # an RTI step needs far less than the offline 1e-8: at 1e-5 the plans agree with the
        # polished ones to 1e-3 of each control's scale, and skipping the polish saves a
        # factorisation per QP (a third of the solve)
        options = {"settings": MPC_OSQP_SETTINGS} if settings.solver == "osqp" else {}
        self._backend = _Injectable(make_backend(settings.solver, **options))
        self._scp_settings = SCPSettings(max_iterations=(settings.iterations + settings.rescue_iterations)
                                         if settings.iterations else 100)
        self._solver = None
        self._grid_fixed = None
        if settings.objective == "track":
            dt = settings.interval or settings.cycle
            self._grid_fixed = np.concatenate([[0.0], settings.cycle + dt * np.arange(settings.horizon)])
        self.plan = None
        self._ref_table = None
        self._pending = []
        self.stats = {"t": [], "step_time_s": [], "iterations": [], "violation": [], "status": [],
                      "timers": {"linearise": [], "assemble": [], "solve": []},
                      "fallbacks": 0, "fallback_log": []}

    # -- references and guesses ------------------------------------------------------------
    def _reference(self, times, path_now=None):
        """Result states and controls at absolute ``times``; past tf the target and zero rates.

        The schedule is tabulated once (states integrated from its nodes every 0.05 s) and
        interpolated linearly, so that a step does not integrate the reference again. With path
        states their columns are the schedule's change of them, from ``path_now`` at
        ``times[0]`` (a guess only: their tracking weight is zero).
        """
        if self._ref_table is None:
            ref = self.reference
            tf = float(ref.t[-1])
            tt = np.linspace(0.0, tf, max(2, int(np.ceil(tf / 0.05)) + 1))
            Xt = np.atleast_2d(ref.state_at(tt))
            Ut = np.atleast_2d(ref.control_at(tt))
            nb = Xt.shape[1]
            rate = np.zeros((tt.size, self.model.n_x - nb))
            if rate.shape[1]:
                rate = self.model.f(np.column_stack([Xt, np.zeros_like(rate)]), Ut)[:, nb:]
            dz = np.concatenate([np.zeros((1, rate.shape[1])),
                                 np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(tt)[:, None], axis=0)])
            self._ref_table = (tt, Xt, Ut, dz, rate[-1])
        tt, Xt, Ut, dz, zdot_f = self._ref_table
        inside = times <= tt[-1]
        nb = Xt.shape[1]
        X = np.empty((times.size, self.model.n_x))
        U = np.zeros((times.size, self.model.n_u))
        X[~inside, :nb] = self.problem.xf
        ti = times[inside]
        for i in range(nb):
            X[inside, i] = np.interp(ti, tt, Xt[:, i])
        for j in range(self.model.n_u):
            U[inside, j] = np.interp(ti, tt, Ut[:, j])
        if path_now is None:
            path_now = np.zeros(self.model.n_x - nb)
        for i in range(self.model.n_x - nb):
            z = np.interp(times, tt, dz[:, i]) + zdot_f[i] * np.maximum(times - tt[-1], 0.0)
            X[:, nb + i] = path_now[i] + z - z[0]
        return X, U

    def _shifted_plan(self, times):
        """The last plan evaluated at absolute ``times`` (held at its ends)."""
        tp, Xp, Up = self.plan
        X = np.column_stack([np.interp(times, tp, Xp[:, i]) for i in range(Xp.shape[1])])
        k = np.clip(np.searchsorted(tp, times, side="right") - 1, 0, Up.shape[0] - 1)
        return X, Up[k]

    def _guess(self, times, x_hat):
        if self.plan is not None:
            X, U = self._shifted_plan(times)
        else:
            X, U = self._reference(times, self._path_now(x_hat))
            X, U = self._within_control_bounds(times, X, U, x_hat)
        X = X.copy()
        X[0] = x_hat
        return self.model.project_to_domain(X, x_hat), U[:-1]

    def _within_control_bounds(self, times, X, U, x_hat):
        """The first guess when the reference asks for more than the controls can give (a plan
        made for a faster actuator): its controls clipped to the bounds and the states flown from
        ``x_hat`` on them, so the guess is one the vehicle can fly. Started from the reference
        itself, the trust region keeps the QP from reaching the bounds and it needs virtual
        control to explain the states. Kept as it is when nothing is clipped or the flight leaves
        the model's domain."""
        Uc = np.clip(U, self.problem.u_lo, self.problem.u_hi)
        if not np.any(np.abs(Uc - U) > 1e-3 * np.asarray(self.model.u_scale, float)):
            return X, U                   # inside, or outside by rounding only
        Xr = np.empty_like(X)
        Xr[0] = x_hat
        for k in range(len(times) - 1):
            Xr[k + 1] = rk4_hold(self.model, Xr[k], Uc[k], times[k + 1] - times[k], self.max_substep)
        if not (np.all(np.isfinite(Xr)) and np.all(self.model.in_domain(Xr))):
            return X, Uc
        return Xr, Uc

    def _path_now(self, x_hat):
        return x_hat[self.problem.model.n_x:]

    # -- horizon problems ------------------------------------------------------------------
    def _horizon_problem(self, t, x_hat):
        """The horizon's problem and its node times (absolute)."""
        s, p = self.settings, self.problem
        if self._grid_fixed is not None:
            grid = self._grid_fixed
            X_ref, U_ref = self._reference(t + grid, self._path_now(x_hat))
            R = self._r_track / self.model.u_scale ** 2
            Q = self._q_track / self.model.x_scale ** 2
            xf, xf_tol = X_ref[-1], np.full(self.model.n_x, np.inf)
            extra = dict(Q=Q, x_track=X_ref, u_track=U_ref)
        else:
            remaining = max(self.tf - t, 2.0 * s.cycle)
            later = np.linspace(s.cycle, remaining, s.horizon)
            grid = np.concatenate([[0.0], later])
            R = p.R.copy()
            xf, xf_tol = self._xf, self._terminal_tol
            extra = {}
        x0_inside = np.clip(x_hat, self._x_lo, self._x_hi)
        prob = OptimalControlProblem(
            model=self.model, tf=float(grid[-1]), x0=x0_inside, xf=xf, xf_tol=xf_tol, N=s.horizon,
            grid=grid, R=R, u_lo=p.u_lo, u_hi=p.u_hi, x_lo=self._x_lo, x_hi=self._x_hi,
            name=f"MPC horizon at t = {t:.1f} s", **extra)
        return prob, t + grid

    # -- the loop verb -------------------------------------------------------------------------
    def step(self, t, x_hat) -> np.ndarray:
        """The command to hold over the cycle that starts at ``t``.

        Parameters
        ----------
        t : float
            Manoeuvre time [s].
        x_hat : array_like
            Estimated model state at ``t``, shape ``(n_x,)``; with ``path`` states, their
            estimates follow.

        Returns
        -------
        ndarray
            The controls (for the rigid body ``UX`` [m/s] and ``UW`` [N/s]), inside their bounds.
        """
        t0 = time.perf_counter()
        x_hat = vector("x_hat", x_hat, self.model.n_x)
        # a manoeuvre's clock: from its start to well past its end, and never backwards
        t_last = self.stats["t"][-1] if self.stats["t"] else 0.0
        t = real("t", t, t_last, max(10.0 * self.tf, self.tf + 3600.0), unit="s")
        if not self.model.in_domain(x_hat[None, :])[0]:
            raise ValueError(f"x_hat must satisfy {self.model.domain_message()}, got {x_hat.tolist()}")
        t_estimate = float(t)
        t, x_hat = self._predict_over_pending(t_estimate, x_hat)
        solver = self._solver
        if solver is not None and self._grid_fixed is not None:
            # tracking: same grid and pattern; only x0, the reference and the guess change
            times = float(t) + self._grid_fixed
            X_ref, U_ref = self._reference(times, self._path_now(x_hat))
            guess = self._guess(times, x_hat)
            solver.restart(guess, x0=x_hat, x_track=X_ref, u_track=U_ref)
        else:
            prob, times = self._horizon_problem(float(t), x_hat)
            guess = self._guess(times, x_hat)
            solver = SCPSolver(prob, guess, transcription=self.transcription, solver=self._backend,
                               settings=self._scp_settings)
            if np.any(prob.x0 != x_hat):
                # the problem holds x_hat moved into the bounds; the QP starts from x_hat itself
                solver.restart(guess, x0=x_hat)
            self._solver = solver
        self._iterate(solver)
        cnt = solver.counters
        solved = cnt.accepted > 0 or (cnt.qp_failures == 0 and solver.status is not Status.SOLVER_FAILED)
        if solved and np.all(np.isfinite(solver.z)):
            X, U = solver.X.copy(), solver.U.copy()
            self.plan = (times, X, U)
            violation = max([r.virtual_control for r in solver.history if np.isfinite(r.virtual_control)],
                            default=0.0)
        else:
            reason = f"QP failed ({self._backend.last_status}); SCP {solver.status.value}: {solver.message}"
            X, U = self._fallback(times, guess, reason, float(t))
            violation = float("nan")
        u = np.clip(U[0], self.problem.u_lo, self.problem.u_hi)
        if self.settings.delay_cycles:
            self._pending = (self._pending + [u.copy()])[-self.settings.delay_cycles:]
        st = self.stats
        st["t"].append(t_estimate)
        st["step_time_s"].append(time.perf_counter() - t0)
        st["iterations"].append(cnt.iterations)
        st["violation"].append(violation)
        st["status"].append(solver.status.value)
        st["timers"]["linearise"].append(cnt.linearize_s)
        st["timers"]["assemble"].append(cnt.assemble_s)
        st["timers"]["solve"].append(cnt.qp_s)
        return u

    def _iterate(self, solver) -> None:
        """The step's SCP iterations: the set number, then rescue iterations while in trouble."""
        n = self.settings.iterations
        while solver.status is Status.RUNNING:
            solver.step()
            if n is None or solver.counters.iterations < n:
                continue
            if solver.counters.qp_failures:
                break                     # a failed QP is the fallback's business, not a rescue's
            last = solver.history[-1]
            trouble = not last.accepted or not (last.virtual_control <= 1e-6)
            if not trouble:
                break

    def _predict_over_pending(self, t, x):
        """Time and state at which the command now computed will act: ``delay_cycles`` cycles
        ahead, flown on the model (RK4) with the commands already issued (the schedule's at first)."""
        d = self.settings.delay_cycles
        if not d:
            return t, x
        cycle = self.settings.cycle
        pending = list(self._pending)
        if len(pending) < d:
            _, U_ref = self._reference(t + cycle * np.arange(d))
            pending = [U_ref[k] for k in range(d - len(pending))] + pending
        for u in pending:
            x = rk4_hold(self.model, x, u, cycle, self.max_substep)
        if not (np.all(np.isfinite(x)) and self.model.in_domain(x[None, :])[0]):
            raise ValueError("the state predicted over the pending commands left the model's domain")
        return t + d * cycle, x

    def _fallback(self, times, guess, reason, t):
        """Keep flying the previous plan, shifted by a cycle; count and log it."""
        X, U = guess[0], guess[1]
        self.plan = (times, X, U)
        self.stats["fallbacks"] += 1
        self.stats["fallback_log"].append({"t": t, "reason": reason})
        return X, U

    def inject_failure(self, n: int = 1) -> None:
        """Make the next ``n`` QP solves fail, as a solver failure would (for drills and tests).

        Parameters
        ----------
        n : int
            Number of failing solves, >= 1.
        """
        self._backend.pending += integer("n", n, 1)

    def summary(self) -> dict:
        """Step-time percentiles [s], fallbacks and the largest reported violation."""
        st = self.stats
        times = np.asarray(st["step_time_s"])
        out = {"steps": int(times.size), "fallbacks": st["fallbacks"]}
        if times.size:
            out.update(median=float(np.median(times)), p95=float(np.percentile(times, 95)), max=float(times.max()))
        v = np.asarray(st["violation"], float)
        out["max_violation"] = float(np.nanmax(v)) if np.isfinite(v).any() else 0.0
        return out


def stable_substep(model, reference, longest: float) -> float:
    """The longest RK4 substep [s] that keeps :data:`RK4_STABLE_STEP` over the fastest mode of
    ``model`` along ``reference``'s nodes (the largest |eigenvalue| of df/dx), at most ``longest``.

    Parameters
    ----------
    model : Model
        The prediction model.
    reference : Result
        Its nodes ``t`` and ``state_at``/``control_at`` give the points.
    longest : float
        Upper bound [s] (a cycle).
    """
    t = np.asarray(reference.t, float)
    X = np.atleast_2d(reference.state_at(t))
    U = np.atleast_2d(reference.control_at(t))
    _, A, _ = model.evaluate(X, U, jacobians=True)
    lam = max((float(np.max(np.abs(np.linalg.eigvals(a)))) for a in A if np.all(np.isfinite(a))), default=0.0)
    return float(longest) if lam <= 0 else float(min(longest, RK4_STABLE_STEP / lam))


def _sized(value, model_default, fallback, n) -> np.ndarray:
    """A per-state (or per-control) setting: the user's, else the model's, else ``fallback``."""
    if value is not None:
        return np.asarray(value, float)
    if model_default is not None:
        return np.asarray(model_default, float)
    return np.broadcast_to(np.asarray(fallback, float), (n,)).copy()
