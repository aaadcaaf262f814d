"""Initial guesses for the glider pull-up, and the strategies that choose among them.

The pull-up is not convex: several of the report's cases have more than one local minimum,
and a straight-line guess can land in the worse one (pumping light first and climbing steeply
early). The physically shaped guess follows what the report's optimal pull-ups do: pump
heavier and dive steeper to gain speed, then pump hard the other way and pull up late.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from glidermpc.glider.models import PointMassModel, RigidBodyModel

__all__ = ["straight_line_guess", "dive_then_climb_guess", "light_first_guess", "long_dive_guess", "pump_arc_guess",
           "GUESS_SHAPES", "rigid_from_point_mass", "point_mass_mapped_guess", "rigid_straight_guess",
           "rigid_shift_guess", "rigid_baseline_guess", "RIGID_GUESS_SHAPES"]


def _controls_for(model, t, X):
    """Controls that make the guess's flight-path equation hold: alpha from dgamma/dt, U = dWt/dt."""
    p = model.params
    V, gam, Wt = X[:, 0], X[:, 1], X[:, 2]
    dgam = np.gradient(gam, t)
    k = 0.5 * p.rho * p.S / p.m
    Lt = V * dgam + Wt * np.cos(gam)
    alpha = np.clip(Lt / (p.CLa * k * V * V), -0.2, 0.2)
    return np.stack([alpha, np.gradient(Wt, t)], axis=1)


def _fit_control_nodes(disc, U_nodes):
    """State-node controls to the discretisation's control nodes (foh: same; zoh: midpoints)."""
    if disc.n_unodes == disc.n_nodes:
        return U_nodes
    return 0.5 * (U_nodes[:-1] + U_nodes[1:])


def _with_fixed_controls(disc, U):
    U = U.copy()
    for j, value in disc.problem.fixed_controls.items():
        U[:, j] = np.broadcast_to(value, (disc.n_unodes,))
    return U


def straight_line_guess(disc):
    """States on the straight line from x0 to xf; controls that hold its flight path.

    Parameters
    ----------
    disc : Discretization
        The discretised point-mass problem.
    """
    prob = disc.problem
    s = (disc.t / prob.tf)[:, None]
    X = (1 - s) * prob.x0 + s * prob.xf
    U = _controls_for(prob.model, disc.t, X)
    return X, _with_fixed_controls(disc, _fit_control_nodes(disc, U))


def dive_then_climb_guess(disc, dive_deg=None, speed_gain=None):
    """A physically shaped pull-up: dive steeper and faster first, then pump light and climb.

    Parameters
    ----------
    disc : Discretization
        The discretised point-mass problem.
    dive_deg : float, optional
        Steepest flight-path angle of the dive [deg]; default grows with tf from about -60 deg.
    speed_gain : float, optional
        Peak speed over the initial speed [-]; default grows with tf from about 1.9.
    """
    prob = disc.problem
    if not isinstance(prob.model, PointMassModel):
        raise TypeError("dive_then_climb_guess is for the point-mass model")
    tf = prob.tf
    if dive_deg is None:
        dive_deg = -min(80.0, 55.0 + 10.0 * math.log(max(tf, 1.0) / 20.0) * 2.0)
    if speed_gain is None:
        speed_gain = 1.0 + 0.9 * (max(tf, 5.0) / 30.0) ** 0.5
    s = disc.t / tf
    x0, xf = prob.x0, prob.xf
    bump = np.sin(np.pi * s) ** 2
    ramp = 0.5 - 0.5 * np.cos(np.pi * s)
    late = np.clip((s - 0.45) / 0.55, 0.0, 1.0)
    late = late * late * (3 - 2 * late)
    V = x0[0] + (xf[0] - x0[0]) * ramp + (speed_gain - 1.0) * x0[0] * bump
    g_dive = math.radians(dive_deg)
    early = np.sin(np.pi * np.clip(s / 0.9, 0.0, 1.0)) ** 2
    gam = x0[1] + (xf[1] - x0[1]) * late + (g_dive - x0[1]) * early * (1 - late)
    heavy = 0.2 * abs(x0[2]) * np.sin(np.pi * np.clip(s / 0.6, 0, 1))
    Wt = x0[2] + (xf[2] - x0[2]) * late + heavy * (1 - late)
    if 1 in prob.fixed_controls:
        # a held pump fixes the whole net-weight history
        rate = np.broadcast_to(prob.fixed_controls[1], (disc.n_unodes,))
        rate_nodes = rate if disc.n_unodes == disc.n_nodes else np.append(rate, rate[-1])
        Wt = x0[2] + np.concatenate([[0.0], np.cumsum(0.5 * (rate_nodes[1:] + rate_nodes[:-1]) * np.diff(disc.t))])
    X = np.stack([V, gam, Wt], axis=1)
    X[0], X[-1] = x0, xf
    U = _controls_for(prob.model, disc.t, X)
    return X, _with_fixed_controls(disc, _fit_control_nodes(disc, U))


def _held_pump_wt(disc, Wt):
    """The net-weight history a held pump fixes (unchanged when the pump is free)."""
    prob = disc.problem
    if 1 not in prob.fixed_controls:
        return Wt
    rate = np.broadcast_to(prob.fixed_controls[1], (disc.n_unodes,))
    rate_nodes = rate if disc.n_unodes == disc.n_nodes else np.append(rate, rate[-1])
    return prob.x0[2] + np.concatenate([[0.0], np.cumsum(0.5 * (rate_nodes[1:] + rate_nodes[:-1]) * np.diff(disc.t))])


def light_first_guess(disc):
    """The other branch's shape: pump light and climb in the first 40 % of tf, then glide up.

    Parameters
    ----------
    disc : Discretization
        The discretised point-mass problem.
    """
    prob = disc.problem
    s = disc.t / prob.tf
    x0, xf = prob.x0, prob.xf
    early = np.clip(s / 0.4, 0.0, 1.0)
    early = early * early * (3 - 2 * early)
    V = x0[0] + (xf[0] - x0[0]) * s - 0.2 * x0[0] * np.sin(np.pi * s) ** 2
    gam = x0[1] + (xf[1] - x0[1]) * early
    Wt = _held_pump_wt(disc, x0[2] + (xf[2] - x0[2]) * early)
    X = np.stack([V, gam, Wt], axis=1)
    X[0], X[-1] = x0, xf
    U = _controls_for(prob.model, disc.t, X)
    return X, _with_fixed_controls(disc, _fit_control_nodes(disc, U))


def long_dive_guess(disc, dive_deg=-60.0, entry_s=12.0, exit_s=18.0):
    """Dive within ``entry_s`` seconds, hold a steep fast dive, pull up in the last ``exit_s``
    seconds: times in seconds, not fractions of tf, so the shape changes with tf.

    Parameters
    ----------
    disc : Discretization
        The discretised point-mass problem.
    dive_deg : float
        Flight-path angle of the held dive [deg].
    entry_s, exit_s : float
        Durations of the entry and of the pull-up [s] (shrunk to fit a short tf).
    """
    prob = disc.problem
    tf, t = prob.tf, disc.t
    x0, xf = prob.x0, prob.xf
    a = min(entry_s, 0.3 * tf)
    b = min(exit_s, 0.4 * tf)
    up = np.clip(t / a, 0.0, 1.0)
    down = np.clip((tf - t) / b, 0.0, 1.0)
    up, down = up * up * (3 - 2 * up), down * down * (3 - 2 * down)
    hold = up * down
    g_dive = math.radians(dive_deg)
    late = 1.0 - down
    gam = (x0[1] * (1 - up) + g_dive * up) * down + xf[1] * late
    V = x0[0] + (xf[0] - x0[0]) * late + 0.9 * x0[0] * hold
    Wt = _held_pump_wt(disc, x0[2] * down + xf[2] * late)
    X = np.stack([V, gam, Wt], axis=1)
    X[0], X[-1] = x0, xf
    U = _controls_for(prob.model, disc.t, X)
    return X, _with_fixed_controls(disc, _fit_control_nodes(disc, U))


def pump_arc_guess(disc, start):
    """A bang-bang pump: held until ``start``, then flat out at its rate bound until the net
    weight has changed, then held; the glider dives while heavy and climbs once light, at the
    end glides' speed. Its one parameter spans the family of pump timings a bounded pump allows.

    Parameters
    ----------
    disc : Discretization
        The discretised point-mass problem, its pump rate bounded.
    start : float
        When the pump starts [s], within [0, tf - the rate-limit time].
    """
    prob = disc.problem
    rate = min(abs(prob.u_lo[1]), abs(prob.u_hi[1]))
    x0, xf = prob.x0, prob.xf
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError("pump_arc_guess needs a bounded pump rate (pump_max)")
    arc = abs(xf[2] - x0[2]) / rate
    if not 0.0 <= start <= prob.tf - arc:
        raise ValueError(f"start must be within [0, {prob.tf - arc:.6g}] s (tf less the pump's "
                         f"{arc:.6g} s at its rate), got {start!r}")
    t = disc.t
    done = np.clip((t - start) / arc, 0.0, 1.0) if arc > 0 else (t >= start).astype(float)
    Wt = x0[2] + (xf[2] - x0[2]) * done
    turn = done * done * (3 - 2 * done)
    gam = x0[1] + (xf[1] - x0[1]) * turn
    V = x0[0] + (xf[0] - x0[0]) * t / prob.tf
    X = np.stack([V, gam, Wt], axis=1)
    X[0], X[-1] = x0, xf
    U = _controls_for(prob.model, disc.t, X)
    return X, _with_fixed_controls(disc, _fit_control_nodes(disc, U))


#: Named guess shapes for the point-mass pull-up.
GUESS_SHAPES = {
    "straight": straight_line_guess,
    "dive-then-climb": dive_then_climb_guess,
    "shallow-dive": functools.partial(dive_then_climb_guess, dive_deg=-35.0, speed_gain=1.4),
    "deep-dive": functools.partial(dive_then_climb_guess, dive_deg=-80.0, speed_gain=2.4),
    "light-first": light_first_guess,
    "long-dive": long_dive_guess,
}


# -- the rigid body ----------------------------------------------------------------------


def _check_rigid(disc, who):
    if not isinstance(disc.problem.model, RigidBodyModel):
        raise TypeError(f"{who} is for the rigid-body model, got {type(disc.problem.model).__name__}")


def _rigid_controls(disc, X):
    """Control nodes that make the guess's Xcm and W histories hold, with fixed controls kept."""
    t = disc.t
    U = np.stack([np.gradient(X[:, 5], t), np.gradient(X[:, 4], t)], axis=1)
    return _with_fixed_controls(disc, _fit_control_nodes(disc, U))


def rigid_from_point_mass(params, t, V, gamma, alpha, W):
    """Rigid-body states that fly a point-mass history: theta = gamma + alpha, q = dtheta/dt, and
    the Xcm that makes the pitch-moment equation hold exactly (Munk, Ma, Mq and Iyy dq/dt).

    Parameters
    ----------
    params : GliderParams
        The rigid body's parameters.
    t : ndarray
        Times [s], shape ``(n,)``, increasing.
    V, gamma, alpha, W : ndarray
        Speed [m/s], flight-path angle [rad], angle of attack [rad] and net weight [N] at ``t``.

    Returns
    -------
    ndarray
        States ``(V, alpha, theta, q, W, Xcm)``, shape ``(n, 6)``.
    """
    p = params
    t, V, gamma, alpha, W = (np.asarray(a, float) for a in (t, V, gamma, alpha, W))
    theta = gamma + alpha
    q = np.gradient(theta, t)
    qdot = np.gradient(q, t)
    qS = 0.5 * p.rho * p.S * V * V
    if p.pitch_damping == "printed":
        Mq = p.CMq * qS * p.c
    else:
        Mq = p.CMq * qS * p.c * p.c / (2.0 * V)
    moment = (p.mw - p.mu) * V * V * np.sin(alpha) * np.cos(alpha) + p.CMa * qS * p.c * alpha + Mq * q
    Xcm = (moment - p.Iyy * qdot) / (p.m * p.g * np.cos(theta)) - p.Zcm * np.tan(theta)
    return np.stack([V, alpha, theta, q, W, Xcm], axis=1)


def point_mass_mapped_guess(disc, point_mass, blend_s=2.0):
    """The 3-state optimum of the same manoeuvre, mapped onto the rigid body's six states.

    ``point_mass`` is the solved 3-state problem with the rigid problem's end glides (see
    :func:`glidermpc.glider.pullup.point_mass_solution`); its alpha(t), gamma(t), V(t), W(t)
    are mapped by :func:`rigid_from_point_mass`. alpha, a control there and a state here,
    jumps at the ends; it is blended into the rigid body's end values over ``blend_s`` seconds.

    Parameters
    ----------
    disc : Discretization
        The discretised rigid-body problem.
    point_mass : Result
        The converged 3-state solution over the same tf.
    blend_s : float
        Time constant of the blend of alpha into its end values [s], > 0.

    Returns
    -------
    tuple of ndarray
        States ``(N + 1, 6)`` and control nodes.
    """
    _check_rigid(disc, "point_mass_mapped_guess")
    if not (math.isfinite(blend_s) and blend_s > 0):
        raise ValueError(f"blend_s must be a finite number of seconds > 0, got {blend_s!r}")
    prob = disc.problem
    p = prob.model.params
    x0, xf, tf = prob.x0, prob.xf, prob.tf
    sched = point_mass
    t = disc.t
    Xp = sched.state_at(t)
    alpha = sched.control_at(t)[:, 0]
    alpha = (alpha + (x0[1] - alpha[0]) * np.exp(-t / blend_s)
             + (xf[1] - alpha[-1]) * np.exp(-(tf - t) / blend_s))
    if 1 in prob.fixed_controls:
        rate = np.broadcast_to(prob.fixed_controls[1], (disc.n_unodes,))
        rate_nodes = rate if disc.n_unodes == disc.n_nodes else np.append(rate, rate[-1])
        W = x0[4] + np.concatenate([[0.0], np.cumsum(0.5 * (rate_nodes[1:] + rate_nodes[:-1]) * np.diff(t))])
    else:
        W = Xp[:, 2] * p.m
    X = rigid_from_point_mass(p, t, Xp[:, 0], Xp[:, 1], alpha, W)
    X[0], X[-1] = x0, xf
    return X, _rigid_controls(disc, X)


def rigid_straight_guess(disc, point_mass=None):
    """States on the straight line from x0 to xf (q = 0); controls that hold Xcm and W.

    Parameters
    ----------
    disc : Discretization
        The discretised rigid-body problem.
    point_mass : Result, optional
        Not used (the registry's builders share one signature).
    """
    _check_rigid(disc, "rigid_straight_guess")
    prob = disc.problem
    s = (disc.t / prob.tf)[:, None]
    X = (1 - s) * prob.x0 + s * prob.xf
    X[:, 3] = np.gradient(X[:, 2], disc.t)
    return X, _rigid_controls(disc, X)


def rigid_shift_guess(disc, point_mass=None, start=0.0, end=1.0):
    """Straight lines in V, W; alpha, theta and Xcm moved smoothly from x0 to xf between the
    fractions ``start`` and ``end`` of tf (q follows theta).

    Parameters
    ----------
    disc : Discretization
        The discretised rigid-body problem.
    point_mass : Result, optional
        Not used.
    start, end : float
        Fractions of tf where the shift starts and ends, 0 <= start < end <= 1.
    """
    _check_rigid(disc, "rigid_shift_guess")
    prob = disc.problem
    s = disc.t / prob.tf
    x0, xf = prob.x0, prob.xf
    r = np.clip((s - start) / (end - start), 0.0, 1.0)
    r = 0.5 - 0.5 * np.cos(np.pi * r)
    X = (1 - s)[:, None] * x0 + s[:, None] * xf
    for i in (1, 2, 5):
        X[:, i] = x0[i] + (xf[i] - x0[i]) * r
    X[:, 3] = np.gradient(X[:, 2], disc.t)
    X[0], X[-1] = x0, xf
    return X, _rigid_controls(disc, X)


def rigid_baseline_guess(disc, point_mass=None, window_fraction=1.0 / 6.0):
    """The report's fixed-cg-shift baseline, flown, as a start (it misses xf; the SCP closes it).

    Parameters
    ----------
    disc : Discretization
        The discretised rigid-body problem.
    point_mass : Result, optional
        Not used.
    window_fraction : float
        Length of the Xcm shift as a fraction of tf, centred at tf / 2.
    """
    from glidermpc.glider.rigid_pullup import fixed_shift_baseline

    _check_rigid(disc, "rigid_baseline_guess")
    prob = disc.problem
    base = fixed_shift_baseline(prob, window_fraction * prob.tf)
    if not np.all(np.isfinite(base.X)):
        raise RuntimeError("the baseline flight behind the guess failed")
    X = np.stack([np.interp(disc.t, base.t, base.X[:, i]) for i in range(6)], axis=1)
    if not np.all(X[:, 0] > 0.05):
        raise RuntimeError("the baseline flight behind the guess stalls")
    X[0], X[-1] = prob.x0, prob.xf
    return X, _rigid_controls(disc, X)


#: Named guess shapes for the rigid-body pull-up: ``builder(disc, point_mass)``.
RIGID_GUESS_SHAPES = {
    "point-mass": point_mass_mapped_guess,
    "point-mass-quick": functools.partial(point_mass_mapped_guess, blend_s=0.5),
    "straight": rigid_straight_guess,
    "smooth-shift": rigid_shift_guess,
    "early-shift": functools.partial(rigid_shift_guess, start=0.0, end=0.35),
    "late-shift": functools.partial(rigid_shift_guess, start=0.6, end=0.95),
    "baseline": rigid_baseline_guess,
}

#: The rigid-body shapes that start from the 3-state optimum.
NEEDS_POINT_MASS = frozenset({"point-mass", "point-mass-quick"})
