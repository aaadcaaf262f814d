"""Indirect method (Pontryagin) for the point-mass pull-up: the report's first solution method.

The necessary conditions of docs/model.md ("Necessary conditions", report eqs. 17-21) make a
two-point boundary-value problem in six ODEs: the states ``x = (V, gamma, Wt)`` and their
costates ``lam = (lamV, lamg, lamW)``, with

    dx/dt   = f(x, u*(x, lam)),
    dlam/dt = -df/dx(x, u*)^T lam,

where ``u*`` minimises the Hamiltonian

    H = lam^T f(x, u) + 1/2 (u - u_nom)^T diag(R) (u - u_nom)     (lam0 = 1, normal problem).

For the point-mass model H is quadratic in each control, so

    alpha* = (Ralpha alpha_nom - (lamg / V) CLa qbar S / m) / (Ralpha - 2 K CLa^2 (qbar S / m) lamV)
    U*     = U_nom - lamW / RU

(with u_nom = 0 these are docs/model.md's laws), provided the Legendre-Clebsch condition
``Ralpha - 2 K CLa^2 (qbar S/m) lamV > 0`` holds, which makes H strictly convex in alpha.
With box bounds ``u_lo <= u <= u_hi`` the minimiser of a convex quadratic over an interval is
the stationary point clipped to it, so the clipped law is exact on bounded arcs. The clip is
put inside the ODE right-hand side; the RHS is then only Lipschitz (kinks at the junctions),
which :func:`scipy.integrate.solve_bvp` usually copes with given a good warm start and a few
mesh refinements, but the junction times are not resolved exactly (no switching-structure
is imposed).

A fixed control (``problem.fixed_controls``, e.g. the constant-pump case with U held at
(Wtf - Wt0) / tf) simply replaces its law by the constant: lamW then no longer enters U and
the system keeps six ODEs. One subtlety: with the pump fixed, Wt(tf) = Wt0 + U tf whatever
alpha does, so the boundary condition Wt(tf) = Wtf is redundant (it is checked once, and a
pump rate that cannot reach Wtf raises ``ValueError``), and lamW, which then feeds nothing,
is left undetermined. Keeping both makes the collocation Jacobian singular, so the BVP
replaces Wt(tf) = Wtf by the gauge lamW(tf) = 0, and shooting iterates only on
(lamV(0), lamg(0)) and then shifts lamW to the same gauge.

Free final states (``problem.xf_tol`` = inf for a component) get the transversality
condition lam_i(tf) = 0 instead of x_i(tf) = xf_i. Finite, non-zero tolerances (a terminal
box) are not supported here and raise ``ValueError``.

All quantities are SI (rad, m/s, m/s^2, m/s^3); costates have units of cost per state unit.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from glidermpc.glider.models.point_mass import PointMassModel
from glidermpc.ocp.problem import OptimalControlProblem
from glidermpc.ocp.status import Status

__all__ = ["VerifyResult", "PointMassOCP", "solve_indirect_bvp", "solve_indirect_shooting",
           "control_law", "augmented_rhs"]


def verdict(ok: bool) -> Status:
    return Status.CONVERGED if ok else Status.SOLVER_FAILED


@dataclass
class VerifyResult:
    """Outcome of one verification solve.

    Attributes
    ----------
    method : str
        ``"indirect_bvp"``, ``"indirect_shooting"`` or ``"direct_shooting"``.
    status : Status
        ``converged`` when the solver reports convergence (and, for the indirect methods, the
        boundary conditions are met), else ``solver_failed``; the solver's own code is
        ``info["solver_status"]``.
    success : bool
        Whether the solver reports convergence (and, for the indirect methods, the boundary
        conditions are met).
    message : str
        The solver's message.
    t : ndarray
        Times, shape ``(M,)`` [s].
    x : ndarray
        States at ``t``, shape ``(M, 3)``: V [m/s], gamma [rad], Wt [m/s^2].
    lam : ndarray or None
        Costates at ``t``, shape ``(M, 3)`` (None if the method has none).
    u : ndarray
        Controls at ``t``, shape ``(M, 2)``: alpha [rad], U [m/s^3]. For direct shooting
        (piecewise constant) row k is the control on [t_k, t_k+1); the last row repeats
        the last interval's control.
    cost : float
        Total cost 1/2 ∫ (Ralpha alpha^2 + RU U^2) dt (with ``u_nom`` subtracted if set),
        fixed controls included.
    cost_fixed : float
        The part of ``cost`` due to fixed (non-optimised) controls.
    solve_time_s : float
        Wall-clock time of the solve [s].
    iterations : int
        Solver iterations (solve_bvp: mesh refinements; root: not reported, -1; SLSQP:
        major iterations).
    nfev : int
        Right-hand-side / objective evaluations as the solver counts them.
    info : dict
        Method-specific extras (e.g. ``lam0``, boundary residuals, the scipy solution object).
    """

    method: str
    status: Status
    success: bool
    message: str
    t: np.ndarray
    x: np.ndarray
    lam: np.ndarray | None
    u: np.ndarray
    cost: float
    cost_fixed: float
    solve_time_s: float
    iterations: int
    nfev: int
    info: dict = field(default_factory=dict)

    @property
    def cost_free(self) -> float:
        """Cost of the optimised controls only, ``cost - cost_fixed``."""
        return self.cost - self.cost_fixed


#: A state within this distance of its bound, relative to the state's scale, is on it [-].
ON_STATE_BOUND_RTOL = 1e-6


class PointMassOCP:
    """The data of an :class:`OptimalControlProblem` on the point-mass model, checked.

    Parameters
    ----------
    problem : OptimalControlProblem
        Must use a :class:`PointMassModel`, have no state tracking (Q = 0), strictly positive
        weights on the free controls, constant fixed controls and terminal tolerances that are 0
        (fixed) or inf (free). Its state bounds (the forward-flight floor on V, say) are not
        imposed: the necessary conditions here are those of an optimum that does not touch
        them, and :meth:`bounds_bind` tells whether a trajectory does.

    Raises
    ------
    ValueError
        If the problem is outside that class.
    """

    def __init__(self, problem: OptimalControlProblem):
        if not isinstance(problem, OptimalControlProblem):
            raise ValueError(f"problem must be an OptimalControlProblem, got {type(problem).__name__}")
        model = problem.model
        if not isinstance(model, PointMassModel):
            raise ValueError("the verification tools handle the point-mass model only, got "
                             f"{type(model).__name__}")
        if np.any(problem.Q != 0):
            raise ValueError("state tracking (Q != 0) is not supported by the verification tools")
        tol = problem.xf_tol
        if np.any((tol > 0) & np.isfinite(tol)):
            raise ValueError(f"xf_tol must be 0 (fixed) or inf (free) per component, got {tol}")
        self.problem = problem
        self.model = model
        p = model.params
        self.k = 0.5 * p.rho * p.S / p.m        # qbar S / m = k V^2   [1/m]
        self.CLa, self.CD0, self.K = p.CLa, p.CD0, p.K
        self.R = np.asarray(problem.R, float)
        self.u_nom = np.asarray(problem.u_nom, float)
        self.lo = np.asarray(problem.u_lo, float)
        self.hi = np.asarray(problem.u_hi, float)
        self.fixed = {}
        for j, v in problem.fixed_controls.items():
            v = np.asarray(v, float)
            if v.ndim == 1 and not np.allclose(v, v[0], rtol=0, atol=1e-15 + 1e-12 * abs(v[0])):
                raise ValueError("only constant fixed controls are supported by the verification tools")
            self.fixed[int(j)] = float(v.ravel()[0]) if v.ndim else float(v)
        self.free = tuple(j for j in range(2) if j not in self.fixed)
        for j in self.free:
            if self.R[j] <= 0:
                raise ValueError(f"the weight R[{j}] of a free control must be > 0, got {self.R[j]}")
        self.tf = problem.tf
        self.x0 = np.asarray(problem.x0, float)
        self.xf = np.asarray(problem.xf, float)
        self.free_final = np.isinf(tol)
        # With the pump fixed at a constant, Wt(tf) = Wt0 + U tf whatever alpha does: the
        # terminal condition on Wt is then either redundant or infeasible, and lamW is
        # decoupled from the rest (f has no Wt-dependence in dWt/dt and U no longer depends on
        # lamW), so it is pinned by lamW(tf) = 0 instead.
        self.redundant_final = np.zeros(3, bool)
        if 1 in self.fixed and not self.free_final[2]:
            reach = self.x0[2] + self.fixed[1] * self.tf
            if abs(reach - self.xf[2]) > 1e-9 * max(1.0, abs(self.xf[2])):
                raise ValueError(f"the fixed pump rate U = {self.fixed[1]} m/s^3 reaches Wt(tf) = {reach} "
                                 f"m/s^2, not xf[2] = {self.xf[2]}: the problem is infeasible")
            self.redundant_final[2] = True

    def bounds_bind(self, X) -> bool:
        """Whether the states ``X`` (``(n, 3)``, SI) reach the problem's state bounds anywhere
        but at the fixed end points: then these conditions are not the optimum's.

        Parameters
        ----------
        X : array_like
            States along a trajectory.
        """
        X = np.asarray(X, dtype=float)[1:-1]
        gap = ON_STATE_BOUND_RTOL * self.model.x_scale
        return bool(np.any(X <= self.problem.x_lo + gap) or np.any(X >= self.problem.x_hi - gap))

    # ------------------------------------------------------------------------------
    def legendre_clebsch(self, x, lam):
        """``Ralpha - 2 K CLa^2 (qbar S/m) lamV`` (must be >= 0 on a minimum).

        Parameters
        ----------
        x, lam : ndarray
            States and costates, shape ``(3, M)`` (columns are points).
        """
        return self.R[0] - 2.0 * self.K * self.CLa ** 2 * self.k * x[0] ** 2 * lam[0]

    def control_law(self, x, lam, clip=True):
        """Minimiser of H over the controls, shape ``(2, M)``.

        Parameters
        ----------
        x, lam : ndarray
            States and costates, shape ``(3, M)``.
        clip : bool
            Clip to the control bounds (the exact minimiser of the convex H over the box).
        """
        x = np.asarray(x, float)
        lam = np.asarray(lam, float)
        m = x.shape[1]
        u = np.empty((2, m))
        if 0 in self.fixed:
            u[0] = self.fixed[0]
        else:
            V = x[0]
            denom = self.legendre_clebsch(x, lam)
            u[0] = (self.R[0] * self.u_nom[0] - lam[1] * self.CLa * self.k * V) / denom
        if 1 in self.fixed:
            u[1] = self.fixed[1]
        else:
            u[1] = self.u_nom[1] - lam[2] / self.R[1]
        if clip:
            for j in self.free:
                u[j] = np.clip(u[j], self.lo[j], self.hi[j])
        return u

    def rhs(self, x, lam, u):
        """State and costate rates ``(dx/dt, dlam/dt)``, each shape ``(3, M)``.

        Parameters
        ----------
        x, lam : ndarray
            Shape ``(3, M)``.
        u : ndarray
            Shape ``(2, M)``.
        """
        f, A, _ = self.model.evaluate(x.T, u.T, jacobians=True)
        lamdot = -np.einsum("mij,im->jm", A, lam)
        return f.T, lamdot

    def dH_du(self, x, lam, u):
        """Gradient of H with respect to the controls, shape ``(2, M)``.

        Parameters
        ----------
        x, lam : ndarray
            Shape ``(3, M)``.
        u : ndarray
            Shape ``(2, M)``.
        """
        _, _, B = self.model.evaluate(x.T, u.T, jacobians=True)
        return np.einsum("mij,im->jm", B, lam) + self.R[:, None] * (u - self.u_nom[:, None])

    def running_cost(self, u):
        """Integrand 1/2 R_j (u_j - u_nom_j)^2 per control, shape ``(2, M)``.

        Parameters
        ----------
        u : ndarray
            Shape ``(2, M)``.
        """
        return 0.5 * self.R[:, None] * (u - self.u_nom[:, None]) ** 2

    def split_cost(self, t, u):
        """``(total, fixed part)`` of the cost for controls ``u`` (2, M) at times ``t``, by
        Simpson's rule on the given samples (trapezoid if fewer than 3)."""
        from scipy.integrate import simpson

        L = self.running_cost(u)
        per = np.array([simpson(L[j], x=t) if len(t) >= 3
                        else float(np.sum(0.5 * (L[j][1:] + L[j][:-1]) * np.diff(t))) for j in range(2)])
        fixed = float(sum(per[j] for j in self.fixed))
        return float(per.sum()), fixed

    def bc_residual(self, ya, yb):
        """Boundary conditions of the BVP: x(0) = x0, and x_i(tf) = xf_i or lam_i(tf) = 0.

        Parameters
        ----------
        ya, yb : ndarray, shape (6,)
            States and costates at t = 0 and t = tf.
        """
        r_end = np.where(self.free_final | self.redundant_final, yb[3:], yb[:3] - self.xf)
        return np.concatenate([ya[:3] - self.x0, r_end])


def control_law(problem, x, lam, clip=True):
    """Pontryagin control law of ``problem`` at states ``x`` and costates ``lam``.

    Parameters
    ----------
    problem : OptimalControlProblem
        A point-mass problem.
    x, lam : array_like
        Shape ``(M, 3)``.
    clip : bool
        Clip to the control bounds.

    Returns
    -------
    ndarray
        Controls, shape ``(M, 2)``: alpha [rad], U [m/s^3].
    """
    pm = PointMassOCP(problem)
    x = np.atleast_2d(np.asarray(x, float))
    lam = np.atleast_2d(np.asarray(lam, float))
    if x.shape != lam.shape or x.shape[1] != 3:
        raise ValueError(f"x and lam must both have shape (M, 3), got {x.shape} and {lam.shape}")
    return pm.control_law(x.T, lam.T, clip=clip).T


def augmented_rhs(pm: PointMassOCP):
    """The six-ODE right-hand side ``F(t, y)`` with ``y = (x, lam)``, vectorised over columns.

    Parameters
    ----------
    pm : PointMassOCP
        The checked problem data.
    """
    def F(t, y):
        y = np.asarray(y, float)
        single = y.ndim == 1
        Y = y[:, None] if single else y
        x, lam = Y[:3], Y[3:]
        u = pm.control_law(x, lam)
        xd, ld = pm.rhs(x, lam, u)
        out = np.concatenate([xd, ld])
        return out[:, 0] if single else out
    return F


def check_history(tf, t, arrays, t_name="t", min_times=2, speed_index=0):
    """Validate a time grid from 0 to ``tf`` and the histories sampled on it.

    Parameters
    ----------
    tf : float
        Final time [s].
    t : array_like
        Times, 1-D, finite, strictly increasing, from 0 to ``tf``.
    arrays : dict
        Name -> ``(array, width)``: each must be finite with shape ``(len(t), width)``. The first
        one's column ``speed_index`` is the speed V and must be positive.
    t_name : str
        Name of ``t`` in error messages.
    min_times : int
        Fewest times accepted.
    speed_index : int
        Column of the speed V in the first array.

    Returns
    -------
    list of ndarray
        ``t`` and the arrays, as float arrays.
    """
    t = np.asarray(t, float)
    if t.ndim != 1 or t.size < min_times:
        raise ValueError(f"{t_name} must be 1-D with at least {min_times} times, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"{t_name} must be finite and strictly increasing")
    if abs(t[0]) > 1e-9 * max(1.0, tf) or abs(t[-1] - tf) > 1e-6 * max(1.0, tf):
        raise ValueError(f"{t_name} must run from 0 to tf = {tf} s, got {t[0]} .. {t[-1]}")
    out = [t]
    for name, (value, width) in arrays.items():
        a = np.asarray(value, float)
        if a.shape != (t.size, width) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite with shape ({t.size}, {width}), got {a.shape}")
        out.append(a)
    first = next(iter(arrays))
    if np.any(out[1][:, speed_index] <= 0):
        raise ValueError(f"{first}[:, {speed_index}] (V) must be > 0 m/s")
    return out


def _check_guess(guess_t, guess_x, guess_lam, tf):
    t, x, lam = check_history(tf, guess_t, {"guess_x": (guess_x, 3), "guess_lam": (guess_lam, 3)},
                              t_name="guess_t")
    t = t.copy()
    t[0], t[-1] = 0.0, tf
    return t, x, lam


def solve_indirect_bvp(problem, guess_t, guess_x, guess_lam, *, tol=1e-8, max_nodes=20000,
                       n_out=601, verbose=0):
    """Solve the Pontryagin boundary-value problem with :func:`scipy.integrate.solve_bvp`.

    Parameters
    ----------
    problem : OptimalControlProblem
        A point-mass problem (see :class:`PointMassOCP` for the supported class).
    guess_t : array_like
        Initial mesh, shape ``(M,)``, from 0 to ``problem.tf`` [s].
    guess_x : array_like
        State guess on the mesh, shape ``(M, 3)`` (e.g. a direct solution).
    guess_lam : array_like
        Costate guess on the mesh, shape ``(M, 3)`` (e.g. from
        :func:`glidermpc.verify.certificate.estimate_costates`, or NLP multipliers).
    tol : float
        solve_bvp's relative collocation-residual tolerance.
    max_nodes : int
        Mesh-size limit.
    n_out : int
        Number of uniform output times in the result.
    verbose : int
        solve_bvp verbosity (0, 1, 2).

    Returns
    -------
    VerifyResult
        ``info`` holds ``lam0`` (initial costates), ``bc_residual`` and ``sol`` (the scipy
        solution with a ``sol`` interpolant), ``max_rms_residual``.

    Notes
    -----
    The BVP is very sensitive to the costate guess away from the optimum and has a worse
    local solution (pump negative first, J about 1.44 for the report case), so start it from a
    good trajectory.
    """
    from scipy.integrate import solve_bvp

    pm = PointMassOCP(problem)
    if not (isinstance(tol, (int, float)) and tol > 0):
        raise ValueError(f"tol must be > 0, got {tol!r}")
    if not (isinstance(n_out, (int, np.integer)) and n_out >= 3):
        raise ValueError(f"n_out must be an integer >= 3, got {n_out!r}")
    t, x, lam = _check_guess(guess_t, guess_x, guess_lam, pm.tf)
    F = augmented_rhs(pm)
    y0 = np.concatenate([x, lam], axis=1).T
    t0 = time.perf_counter()
    sol = solve_bvp(F, lambda ya, yb: pm.bc_residual(ya, yb), t, y0, tol=tol,
                    max_nodes=max_nodes, verbose=verbose)
    elapsed = time.perf_counter() - t0
    tt = np.linspace(0.0, pm.tf, n_out)
    Y = sol.sol(tt)
    u = pm.control_law(Y[:3], Y[3:])
    # cost on the final mesh refined 4x (Simpson), for accuracy independent of n_out
    tq = np.unique(np.concatenate([np.linspace(a, b, 5) for a, b in zip(sol.x[:-1], sol.x[1:])]))
    Yq = sol.sol(tq)
    cost, cost_fixed = pm.split_cost(tq, pm.control_law(Yq[:3], Yq[3:]))
    bc = pm.bc_residual(sol.y[:, 0], sol.y[:, -1])
    return VerifyResult(
        method="indirect_bvp", status=verdict(bool(sol.success)), success=bool(sol.success),
        message=str(sol.message), t=tt, x=Y[:3].T.copy(), lam=Y[3:].T.copy(), u=u.T.copy(),
        cost=cost, cost_fixed=cost_fixed, solve_time_s=elapsed, iterations=int(sol.niter),
        nfev=-1,
        info={"lam0": sol.y[3:, 0].copy(), "bc_residual": bc, "sol": sol, "solver_status": int(sol.status),
              "max_rms_residual": float(np.max(sol.rms_residuals)) if sol.rms_residuals.size else 0.0,
              "n_mesh": int(sol.x.size)})


def _integrate(pm, lam0, rtol, atol, t_eval=None, dense=False, guard=True):
    """Forward integration of states, costates and the two running-cost quadratures.

    With ``guard`` the integration stops (status 1) when the trajectory leaves a generous
    flight envelope (V outside [0.02, 20] m/s, |gamma| > pi) or the Legendre-Clebsch
    denominator falls to 1e-3 Ralpha, where alpha* blows up; this keeps bad shooting
    iterates cheap.
    """
    from scipy.integrate import solve_ivp

    def F_cost(t, y):
        x, lam = y[:3, None], y[3:6, None]
        u = pm.control_law(x, lam)
        xd, ld = pm.rhs(x, lam, u)
        return np.concatenate([xd[:, 0], ld[:, 0], pm.running_cost(u)[:, 0]])

    events = None
    if guard:
        def ev_slow(t, y):
            return y[0] - 0.02

        def ev_fast(t, y):
            return 20.0 - y[0]

        def ev_gamma(t, y):
            return np.pi - abs(y[1])

        events = [ev_slow, ev_fast, ev_gamma]
        if 0 in pm.free:
            def ev_lc(t, y):
                return pm.legendre_clebsch(y[:3, None], y[3:6, None])[0] - 1e-3 * pm.R[0]
            events.append(ev_lc)
        for e in events:
            e.terminal = True
    y0 = np.concatenate([pm.x0, np.asarray(lam0, float), [0.0, 0.0]])
    return solve_ivp(F_cost, (0.0, pm.tf), y0, method="DOP853", rtol=rtol, atol=atol,
                     t_eval=t_eval, dense_output=dense, events=events)


def solve_indirect_shooting(problem, lam0_guess, *, rtol=1e-10, atol=1e-12, xtol=1e-12,
                            n_out=601, method="hybr", maxfev=200):
    """Solve the Pontryagin BVP by single shooting on the three initial costates.

    The report's way: guess lam(0), integrate the six ODEs forward with
    :func:`scipy.integrate.solve_ivp` (DOP853, ``rtol``), and drive the terminal conditions
    x(tf) - xf (or lam_i(tf) for free final components) to zero with
    :func:`scipy.optimize.root`.

    Parameters
    ----------
    problem : OptimalControlProblem
        A point-mass problem (see :class:`PointMassOCP`).
    lam0_guess : array_like
        Initial costates (lamV, lamg, lamW) at t = 0, shape ``(3,)``.
    rtol, atol : float
        Integrator tolerances.
    xtol : float
        Root-finder tolerance.
    n_out : int
        Number of uniform output times.
    method : str
        :func:`scipy.optimize.root` method (default ``"hybr"``, MINPACK's Powell hybrid with a
        finite-difference Jacobian over the 3 unknowns).
    maxfev : int
        Limit on shooting integrations for ``"hybr"``.

    Returns
    -------
    VerifyResult
        ``info`` holds ``lam0`` and the terminal residual ``bc_residual`` (in state units).

    Notes
    -----
    Shooting over 30-60 s is sensitive: the costate-to-terminal-state map is strongly
    nonlinear, so the guess must be close (e.g. from a direct solution's costate estimate).
    An integration that leaves the flight envelope or loses the Legendre-Clebsch condition
    (see :func:`_integrate`) returns a large residual so the root-finder backs off.
    """
    from scipy.optimize import root

    pm = PointMassOCP(problem)
    lam0_guess = np.asarray(lam0_guess, float)
    if lam0_guess.shape != (3,) or not np.all(np.isfinite(lam0_guess)):
        raise ValueError(f"lam0_guess must be 3 finite numbers, got {lam0_guess!r}")
    if not (isinstance(n_out, (int, np.integer)) and n_out >= 3):
        raise ValueError(f"n_out must be an integer >= 3, got {n_out!r}")
    scale = pm.model.x_scale
    counter = {"nfev": 0}

    active = ~pm.redundant_final      # shoot only on the costates that matter

    def full(p):
        lam0 = lam0_guess.copy()
        lam0[active] = p
        return lam0

    def residual(p):
        lam0 = full(p)
        counter["nfev"] += 1
        try:
            with np.errstate(all="ignore"):
                s = _integrate(pm, lam0, rtol, atol)
        except (ValueError, FloatingPointError):
            return np.full(int(active.sum()), 1e3)
        if s.status != 0 or not np.all(np.isfinite(s.y[:, -1])):
            return np.full(int(active.sum()), 1e3)
        yb = s.y[:6, -1]
        r = np.where(pm.free_final, yb[3:], (yb[:3] - pm.xf) / scale)
        return r[active]

    t0 = time.perf_counter()
    opts = {"xtol": xtol, "maxfev": int(maxfev)} if method == "hybr" else None
    r = root(residual, lam0_guess[active], method=method, options=opts)
    elapsed = time.perf_counter() - t0
    lam0 = full(np.asarray(r.x, float))
    if np.any(~active):
        # a decoupled costate (lamW with the pump held) feeds nothing: shift it to the BVP's
        # gauge lam_i(tf) = 0, so both indirect methods return the same costates
        with np.errstate(all="ignore"):
            s = _integrate(pm, lam0, rtol, atol, guard=False)
        if s.status == 0 and np.all(np.isfinite(s.y[:6, -1])):
            lam0[~active] -= s.y[3:6, -1][~active]
    tt = np.linspace(0.0, pm.tf, n_out)
    s = _integrate(pm, lam0, rtol, atol, t_eval=tt, guard=not r.success)
    Y, tt = s.y, s.t           # shorter than n_out if a failed solution left the envelope
    u = pm.control_law(Y[:3], Y[3:6])
    cost = float(Y[6, -1] + Y[7, -1])
    cost_fixed = float(sum(Y[6 + j, -1] for j in pm.fixed))
    bc = pm.bc_residual(Y[:6, 0], Y[:6, -1])
    met = s.status == 0 and s.t[-1] == pm.tf and bool(np.all(np.abs(bc[3:]) < 1e-6))
    # MINPACK's "no progress" at a residual that is integrator noise is a solution, not a failure
    stalled_at_noise = not r.success and met and float(np.abs(r.fun).max()) < 1e-8
    ok = (bool(r.success) or stalled_at_noise) and met
    message = str(r.message) if not stalled_at_noise else \
        f"terminal conditions met to {float(np.abs(r.fun).max()):.1e} (the root finder stalled at the integrator's noise)"
    return VerifyResult(
        method="indirect_shooting", status=verdict(ok), success=ok, message=message,
        t=tt, x=Y[:3].T.copy(), lam=Y[3:6].T.copy(), u=u.T.copy(), cost=cost,
        cost_fixed=cost_fixed, solve_time_s=elapsed, iterations=-1, nfev=int(counter["nfev"]),
        info={"lam0": lam0, "bc_residual": bc, "root": r, "solver_status": int(r.status)})
