"""Initial guesses for the glider pull-up, and the strategies that choose among them.

The pull-up is not convex: several of the report's cases have more than one local minimum,
and a straight-line guess can land in the worse one (pumping light first and climbing steeply
early). The physically shaped guess follows what the report's optimal pull-ups do: pump
heavier and dive steeper to gain speed, then pump hard the other way and pull up late.
"""
from __future__ import annotations

import math

import numpy as np

from .models import PointMassModel, RigidBodyModel

__all__ = ["straight_line_guess", "dive_then_climb_guess", "GUESS_SHAPES"]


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


#: Named guess shapes for the point-mass pull-up.
GUESS_SHAPES = {"straight": straight_line_guess, "dive-then-climb": dive_then_climb_guess}
