"""A first-order optimality certificate for point-mass pull-up solutions.

Given any candidate solution ``(t, x, u)`` of a point-mass :class:`OptimalControlProblem`
(from any method: indirect, direct shooting, multiple shooting, SCP...), and optionally its
costates, :func:`certify` checks Pontryagin's necessary conditions (MODEL.md, report
eqs. 17-21) numerically:

* dynamics: x_k+1 - x_k against the trapezoid integral of f(x, u), and the boundary
  conditions;
* stationarity dH/du = 0 for free controls strictly inside their bounds, and at an active
  bound the sign that makes the bound a minimum of H (dH/du >= 0 at a lower bound, <= 0 at an
  upper bound);
* the adjoint equations dlam/dt = -df/dx^T lam (integral form, trapezoid rule);
* transversality lam_i(tf) = 0 for free final state components (none in the default problem);
* the Legendre-Clebsch condition Ralpha - 2 K CLa^2 (qbar S/m) lamV >= 0 (H convex in alpha).

If no costates are given they are estimated (:func:`estimate_costates`): the adjoint equation
is linear in lam, so lam(t) = Phi(t) lam(tf) with Phi integrated backward along the given
trajectory, and lam(tf) is chosen by least squares to make dH/du as small as possible. Three
numbers cannot cancel a generic non-optimal control history, so the stationarity residual of a
sub-optimal solution stays large.

Every residual is normalised by the magnitude of the terms it balances (e.g. the stationarity
residual of alpha by max |R alpha| + max |lam^T df/dalpha|), so it reads as a relative error.
All inputs are SI (s, m/s, rad, m/s^2, m/s^3).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .indirect import PointMassOCP, check_history

__all__ = ["Certificate", "certify", "estimate_costates", "DEFAULT_THRESHOLDS"]

#: Pass thresholds of :func:`certify` (relative residuals; the Legendre-Clebsch margin is
#: min over t of (Ralpha - 2 K CLa^2 qbar S/m lamV) / Ralpha).
DEFAULT_THRESHOLDS = {
    "stationarity": 1e-2,
    "bound_sign": 1e-2,
    "adjoint": 1e-2,
    "dynamics": 1e-2,
    "boundary": 1e-3,
    "transversality": 1e-3,
    "legendre_clebsch_min": 0.0,
}


@dataclass
class Certificate:
    """Normalised residuals of the necessary conditions, and the verdict.

    Attributes
    ----------
    passed : bool
        Every residual within its threshold (``thresholds``).
    stationarity : float
        Max over time and free controls (strictly inside bounds) of |dH/du_j| / scale_j.
    stationarity_per_control : dict
        The same per control name (NaN for fixed controls).
    bound_sign : float
        Largest wrong-signed dH/du at an active bound, normalised like ``stationarity``.
    adjoint : float
        Adjoint equations in integral form on each sample interval (trapezoid rule):
        max |lam_k+1 - lam_k - h/2 (g_k + g_k+1)| / (h max |terms|), g = -df/dx^T lam.
    dynamics : float
        State equations in the same integral form, normalised by h max |f| per component.
    boundary : float
        Max |x(0) - x0|, |x(tf) - xf| (fixed components) in units of the model's x_scale.
    transversality : float
        Max |lam_i(tf)| / max_t |lam_i| over free final components (0 if none).
    legendre_clebsch_min : float
        min over t of (Ralpha - 2 K CLa^2 (qbar S/m) lamV) / Ralpha (NaN if alpha is fixed).
    lam : ndarray
        Costates used, shape ``(M, 3)``.
    lam_estimated : bool
        Whether ``lam`` came from :func:`estimate_costates`.
    thresholds : dict
        The thresholds applied.
    failures : list of str
        Names of the checks that failed.
    """

    passed: bool
    stationarity: float
    stationarity_per_control: dict
    bound_sign: float
    adjoint: float
    dynamics: float
    boundary: float
    transversality: float
    legendre_clebsch_min: float
    lam: np.ndarray
    lam_estimated: bool
    thresholds: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)

    def summary(self) -> str:
        """One line per residual, for logs and reports."""
        lines = [f"certificate {'PASSED' if self.passed else 'FAILED'}"
                 + (f" (failed: {', '.join(self.failures)})" if self.failures else "")]
        for k in ("stationarity", "bound_sign", "adjoint", "dynamics", "boundary",
                  "transversality", "legendre_clebsch_min"):
            lines.append(f"  {k:22s} {getattr(self, k):.3e}  (threshold {self.thresholds[k]:.1e})")
        return "\n".join(lines)


def _check_trajectory(pm, t, x, u):
    t, x, u = check_history(pm.tf, t, {"x": (x, 3), "u": (u, 2)}, min_times=3)
    return t, x, u


def _state_interpolant(t, x):
    from scipy.interpolate import CubicSpline

    return CubicSpline(t, x, axis=0)


def estimate_costates(problem, t, x, u, *, substeps=8, control_hold="linear"):
    """Costates consistent with a given trajectory: adjoint integrated backward, lam(tf) by
    least squares on dH/du.

    Parameters
    ----------
    problem : OptimalControlProblem
        A point-mass problem.
    t : array_like
        Times, shape ``(M,)``, from 0 to tf [s].
    x : array_like
        States at ``t``, shape ``(M, 3)``.
    u : array_like
        Controls at ``t``, shape ``(M, 2)``.
    substeps : int
        RK4 steps per sample interval for the backward integration of the transition matrix.
    control_hold : {"linear", "zoh"}
        How u varies between samples: linearly, or held at the left sample (piecewise
        constant, as in direct shooting).

    Returns
    -------
    lam : ndarray
        Costates at ``t``, shape ``(M, 3)``.
    lam_f : ndarray
        The chosen terminal costates, shape ``(3,)`` (0 for free final components).
    """
    pm = PointMassOCP(problem)
    t, x, u = _check_trajectory(pm, t, x, u)
    if control_hold not in ("linear", "zoh"):
        raise ValueError(f"control_hold must be 'linear' or 'zoh', got {control_hold!r}")
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    xs = _state_interpolant(t, x)
    M = t.size
    # Phi' = -A^T Phi backward from Phi(tf) = I; lam(t) = Phi(t) lam_f
    Phi = np.zeros((M, 3, 3))
    P = np.eye(3)
    Phi[-1] = P

    def G(tq, P, k):
        xq = xs(tq)[None, :]
        if control_hold == "zoh":
            uq = u[k][None, :]
        else:
            s = (tq - t[k]) / (t[k + 1] - t[k])
            uq = ((1 - s) * u[k] + s * u[k + 1])[None, :]
        _, A, _ = pm.model.evaluate(xq, uq, jacobians=True)
        return -A[0].T @ P

    for k in range(M - 2, -1, -1):
        h = (t[k + 1] - t[k]) / substeps
        tc = t[k + 1]
        for _ in range(substeps):
            k1 = G(tc, P, k)
            k2 = G(tc - h / 2, P - h / 2 * k1, k)
            k3 = G(tc - h / 2, P - h / 2 * k2, k)
            k4 = G(tc - h, P - h * k3, k)
            P = P - h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            tc -= h
        Phi[k] = P
    _, _, B = pm.model.evaluate(x, u, jacobians=True)
    # dH/du_j(t_i) = (B_i^T Phi_i lam_f)_j + R_j (u_j - u_nom_j), for free, interior controls;
    # with a piecewise-constant control, its interval average (trapezoid) instead
    cols = [i for i in range(3) if not pm.free_final[i]]
    if control_hold == "zoh":
        _, _, B_r = pm.model.evaluate(x[1:], u[:-1], jacobians=True)
        w = np.diff(t)
        uu = u[:-1]
    else:
        w = np.zeros(M)
        w[:-1] += np.diff(t) / 2
        w[1:] += np.diff(t) / 2
        uu = u
    sw = np.sqrt(w)
    rows, rhs = [], []
    for j in pm.free:
        inside = (uu[:, j] > pm.lo[j] + 1e-12) & (uu[:, j] < pm.hi[j] - 1e-12)
        BtPhi = np.einsum("mi,mik->mk", B[:, :, j], Phi)
        if control_hold == "zoh":
            BtPhi = 0.5 * (BtPhi[:-1] + np.einsum("mi,mik->mk", B_r[:, :, j], Phi[1:]))
        scale = pm.R[j] * pm.model.u_scale[j]
        rows.append((sw * inside)[:, None] * BtPhi[:, cols] / scale)
        rhs.append(-(sw * inside) * pm.R[j] * (uu[:, j] - pm.u_nom[j]) / scale)
    lam_f = np.zeros(3)
    if rows and cols:
        sol, *_ = np.linalg.lstsq(np.concatenate(rows), np.concatenate(rhs), rcond=None)
        lam_f[cols] = sol
    lam = np.einsum("mik,k->mi", Phi, lam_f)
    return lam, lam_f


def certify(problem, t, x, u, lam=None, *, thresholds=None, control_hold="linear"):
    """Check the first-order necessary conditions along a candidate solution.

    Parameters
    ----------
    problem : OptimalControlProblem
        A point-mass problem.
    t : array_like
        Sample times, shape ``(M,)``, M >= 3, from 0 to tf [s]. Dense samples (a few hundred)
        make the finite-difference checks sharper.
    x : array_like
        States at ``t``, shape ``(M, 3)``.
    u : array_like
        Controls at ``t``, shape ``(M, 2)``.
    lam : array_like, optional
        Costates at ``t``, shape ``(M, 3)``. Estimated with :func:`estimate_costates` if
        omitted.
    thresholds : dict, optional
        Overrides of :data:`DEFAULT_THRESHOLDS`.
    control_hold : {"linear", "zoh"}
        How u varies between samples. With ``"zoh"`` (direct shooting) row k is the control
        on [t_k, t_k+1), and stationarity is checked in its discrete form: the interval
        average of dH/du vanishes (a piecewise-constant control cannot make it vanish
        pointwise). Also passed to :func:`estimate_costates`.

    Returns
    -------
    Certificate
        Normalised residuals and the verdict.
    """
    pm = PointMassOCP(problem)
    t, x, u = _check_trajectory(pm, t, x, u)
    if control_hold not in ("linear", "zoh"):
        raise ValueError(f"control_hold must be 'linear' or 'zoh', got {control_hold!r}")
    th = dict(DEFAULT_THRESHOLDS)
    if thresholds is not None:
        unknown = set(thresholds) - set(th)
        if unknown:
            raise ValueError(f"unknown threshold(s) {sorted(unknown)}; valid: {sorted(th)}")
        th.update(thresholds)
    estimated = lam is None
    if estimated:
        lam, _ = estimate_costates(problem, t, x, u, control_hold=control_hold)
    else:
        lam = np.asarray(lam, float)
        if lam.shape != (t.size, 3) or not np.all(np.isfinite(lam)):
            raise ValueError(f"lam must be finite with shape ({t.size}, 3), got {lam.shape}")
    tiny = 1e-300
    zoh = control_hold == "zoh"
    f, A, B = pm.model.evaluate(x, u, jacobians=True)
    # values at the right end of each sample interval with the interval's control
    u_right = u[:-1] if zoh else u[1:]
    f_r, A_r, B_r = pm.model.evaluate(x[1:], u_right, jacobians=True)
    # stationarity and bound signs: pointwise dH/du for a continuous control; for a
    # piecewise-constant one, the interval average (trapezoid) of dH/du must vanish
    dH = np.einsum("mij,mi->mj", B, lam) + pm.R * (u - pm.u_nom)
    if zoh:
        dH_r = np.einsum("mij,mi->mj", B_r, lam[1:]) + pm.R * (u[:-1] - pm.u_nom)
        dH = np.vstack([0.5 * (dH[:-1] + dH_r), dH[-1:]])[:-1]
        u_chk = u[:-1]
    else:
        u_chk = u
    stat = {}
    bound_sign = 0.0
    for j, name in enumerate(pm.model.control_names):
        if j not in pm.free:
            stat[name] = float("nan")
            continue
        terms = np.abs(B[:, :, j] * lam).sum(axis=1)
        scale = max(np.max(np.abs(pm.R[j] * (u[:, j] - pm.u_nom[j]))), np.max(terms), tiny)
        tol_b = 1e-9 * max(1.0, np.max(np.abs(u[:, j])))
        at_lo = u_chk[:, j] <= pm.lo[j] + tol_b
        at_hi = u_chk[:, j] >= pm.hi[j] - tol_b
        inside = ~(at_lo | at_hi)
        stat[name] = float(np.max(np.abs(dH[inside, j])) / scale) if np.any(inside) else 0.0
        wrong = np.concatenate([np.maximum(-dH[at_lo, j], 0.0), np.maximum(dH[at_hi, j], 0.0)])
        if wrong.size:
            bound_sign = max(bound_sign, float(np.max(wrong) / scale))
    free_stats = [v for v in stat.values() if np.isfinite(v)]
    stationarity = max(free_stats) if free_stats else 0.0
    # adjoint and state equations in integral (trapezoid) form on every sample interval:
    # y_{k+1} - y_k = h/2 (g(t_k+) + g(t_{k+1}-)), normalised by h max |g|
    h = np.diff(t)[:, None]
    g_l = -np.einsum("mij,mi->mj", A, lam)
    g_r = -np.einsum("mij,mi->mj", A_r, lam[1:])
    adj_scale = np.maximum(np.max(np.abs(A * lam[:, :, None]).sum(axis=1), axis=0), tiny)
    adj_res = np.diff(lam, axis=0) - 0.5 * h * (g_l[:-1] + g_r)
    adjoint = float(np.max(np.max(np.abs(adj_res) / h, axis=0) / adj_scale))
    dyn_scale = np.maximum(np.max(np.abs(f), axis=0), tiny)
    dyn_res = np.diff(x, axis=0) - 0.5 * h * (f[:-1] + f_r)
    dynamics = float(np.max(np.max(np.abs(dyn_res) / h, axis=0) / dyn_scale))
    xs = pm.model.x_scale
    r0 = np.abs(x[0] - pm.x0) / xs
    rf = np.where(pm.free_final, 0.0, np.abs(x[-1] - pm.xf) / xs)
    boundary = float(max(r0.max(), rf.max()))
    # transversality
    if np.any(pm.free_final):
        lam_scale = np.maximum(np.max(np.abs(lam), axis=0), tiny)
        transversality = float(np.max((np.abs(lam[-1]) / lam_scale)[pm.free_final]))
    else:
        transversality = 0.0
    # Legendre-Clebsch
    if 0 in pm.free:
        lc = float(np.min(pm.legendre_clebsch(x.T, lam.T)) / pm.R[0])
    else:
        lc = float("nan")
    values = {"stationarity": stationarity, "bound_sign": bound_sign, "adjoint": adjoint,
              "dynamics": dynamics, "boundary": boundary, "transversality": transversality}
    failures = [k for k, v in values.items() if not v <= th[k]]
    if np.isfinite(lc) and not lc >= th["legendre_clebsch_min"]:
        failures.append("legendre_clebsch_min")
    return Certificate(passed=not failures, stationarity_per_control=stat,
                       legendre_clebsch_min=lc, lam=lam, lam_estimated=estimated,
                       thresholds=th, failures=failures, **values)
