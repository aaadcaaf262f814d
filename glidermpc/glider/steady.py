"""Steady, wings-level glides (report fig. 2 and Table 1).

At a steady glide the flow-relative forces balance: tan(gamma) = -D/L and W = sqrt(L^2 + D^2),
with the sign of alpha deciding dive (alpha > 0, heavy) or climb (alpha < 0, light). Added
mass plays no part in that balance; it enters the rigid body's Xcm through the Munk moment.
There is no steady glide at alpha = 0 (the equilibrium manifold is discontinuous there).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from glidermpc.checks import real
from glidermpc.ocp.model import Model
from glidermpc.glider.models import PointMassModel, RigidBodyModel

__all__ = ["SteadyGlide", "steady_glide", "steady_state", "steady_control", "glide_polar", "stall_speed",
           "STALL_MARGIN", "TABLE1"]

#: The stall margin on |alpha| [rad]: lift stays near-linear to about 15 deg (Berman 2003), and 7 deg
#: keeps clear of a stall taken at about 12 deg (docs/sources.md#stall, assumed).
STALL_MARGIN = math.radians(7.0)

#: Table 1 of the report, as printed (tf = 60 s): initial and final rigid-body states, SI units.
TABLE1 = {
    "initial": {"V": 0.77, "alpha": math.radians(4.3), "theta": math.radians(-8.4), "q": 0.0,
                "W": 6.18, "Xcm": 0.013},
    "final": {"V": 0.77, "alpha": math.radians(-4.3), "theta": math.radians(8.4), "q": 0.0,
              "W": -6.18, "Xcm": -0.013},
}


@dataclass(frozen=True)
class SteadyGlide:
    """A steady, wings-level glide.

    Attributes
    ----------
    V : float
        Speed through water [m/s].
    alpha : float
        Angle of attack [rad].
    gamma : float
        Flight-path angle [rad], negative in a dive.
    theta : float
        Pitch angle gamma + alpha [rad].
    W : float
        Net weight [N], positive heavy.
    Wt : float
        Net weight per unit mass [m/s^2].
    Xcm : float or None
        Centre-of-mass position that trims the pitch moment [m] (rigid body only).
    """

    V: float
    alpha: float
    gamma: float
    theta: float
    W: float
    Wt: float
    Xcm: float | None = None

    def as_dict(self) -> dict:
        """The glide as a plain dictionary of SI values."""
        return {k: getattr(self, k) for k in ("V", "alpha", "gamma", "theta", "W", "Wt", "Xcm")}


#: Largest speed through water of a steady glide [m/s]: gliders fly 0.2-1 m/s (docs/sources.md#report-vehicle);
#: beyond this the net weight needed exceeds any glider's own weight.
V_MAX = 10.0


def _check_speed_alpha(V, alpha):
    V = real("V", V, 0.0, V_MAX, lo_open=True, unit="m/s")
    alpha = real("alpha", alpha, -math.pi / 2, math.pi / 2, lo_open=True, hi_open=True, unit="rad")
    if alpha == 0:
        raise ValueError("alpha must be nonzero for a steady glide (the equilibria are discontinuous at 0), got 0.0")
    return V, alpha


def steady_glide(model: Model, V: float, alpha: float) -> SteadyGlide:
    """The steady, wings-level glide of ``model`` at speed ``V`` and angle of attack ``alpha``.

    Parameters
    ----------
    model : PointMassModel or RigidBodyModel
        The model whose parameters set lift, drag and trim.
    V : float
        Speed through water [m/s], > 0.
    alpha : float
        Angle of attack [rad], nonzero: positive gives a dive, negative a climb.

    Returns
    -------
    SteadyGlide
    """
    if not isinstance(model, (PointMassModel, RigidBodyModel)):
        raise TypeError(f"model must be a PointMassModel or RigidBodyModel, got {type(model).__name__}")
    V, alpha = _check_speed_alpha(V, alpha)
    p = model.params
    qS = 0.5 * p.rho * V * V * p.S
    CL = p.CLa * alpha
    L = CL * qS
    D = (p.CD0 + p.K * CL * CL) * qS
    gamma = -math.atan(D / L)
    W = L / math.cos(gamma)
    if abs(W) > p.m * p.g:
        raise ValueError(f"V = {V:g} m/s at alpha = {alpha:.4g} rad needs a net weight of {W:.4g} N, more than the "
                         f"vehicle's own weight m g = {p.m * p.g:.4g} N: no steady glide (V too fast)")
    theta = gamma + alpha
    Xcm = None
    if isinstance(model, RigidBodyModel):
        munk = (p.mw - p.mu) * V * V * math.sin(alpha) * math.cos(alpha)
        Ma = p.CMa * qS * p.c * alpha
        Xcm = (munk + Ma) / (p.m * p.g * math.cos(theta)) - p.Zcm * math.tan(theta)
    return SteadyGlide(V=float(V), alpha=float(alpha), gamma=float(gamma), theta=float(theta),
                       W=float(W), Wt=float(W / p.m), Xcm=None if Xcm is None else float(Xcm))


def steady_state(model: Model, V: float, alpha: float) -> np.ndarray:
    """The model's state vector at the steady glide (V, alpha); controls are zero there.

    Parameters
    ----------
    model : PointMassModel or RigidBodyModel
        The model.
    V : float
        Speed through water [m/s], > 0.
    alpha : float
        Angle of attack [rad], nonzero.

    Returns
    -------
    ndarray
        ``(V, gamma, Wt)`` for the point mass; ``(V, alpha, theta, 0, W, Xcm)`` for the rigid body.
    """
    s = steady_glide(model, V, alpha)
    if isinstance(model, RigidBodyModel):
        return np.array([s.V, s.alpha, s.theta, 0.0, s.W, s.Xcm])
    return np.array([s.V, s.gamma, s.Wt])


def stall_speed(model: Model, W: float, alpha_margin: float = STALL_MARGIN) -> float:
    """The slowest steady glide that carries the net weight ``W`` with |alpha| within the margin [m/s].

    Lift and drag both scale with V^2 at a fixed alpha, so the glide at ``alpha_margin`` carries
    W(V) = W(1 m/s) V^2, and the speed that carries |W| is sqrt(|W| / W(1 m/s)). Slower, the wing
    cannot hold the flight path against that weight without stalling: it is the floor of forward
    flight at that weight.

    Parameters
    ----------
    model : PointMassModel or RigidBodyModel
        The model whose lift and drag set the glide.
    W : float
        Net weight [N]; its sign (dive or climb) does not matter.
    alpha_margin : float
        Largest |alpha| [rad] in (0, pi/2); default :data:`STALL_MARGIN`.
    """
    W = real("W", W, unit="N")
    alpha_margin = real("alpha_margin", alpha_margin, 0.0, math.pi / 2, lo_open=True, hi_open=True, unit="rad")
    return math.sqrt(abs(W) / steady_glide(model, 1.0, alpha_margin).W)


def steady_control(model: Model, alpha: float) -> np.ndarray:
    """The control vector that holds a steady glide at angle of attack ``alpha``.

    Parameters
    ----------
    model : PointMassModel or RigidBodyModel
        The model.
    alpha : float
        Angle of attack [rad].

    Returns
    -------
    ndarray
        ``(alpha, 0)`` for the point mass, whose alpha is a control; ``(0, 0)`` for the rigid body.
    """
    if isinstance(model, RigidBodyModel):
        return np.zeros(2)
    return np.array([float(alpha), 0.0])


def glide_polar(model: Model, V: float, alphas) -> dict:
    """gamma, theta, W (and Xcm) of the steady glides over an array of alphas (report fig. 2).

    Parameters
    ----------
    model : PointMassModel or RigidBodyModel
        The model.
    V : float
        Speed through water [m/s].
    alphas : array_like
        Angles of attack [rad]; zero is skipped (no steady glide there).

    Returns
    -------
    dict
        Arrays ``alpha, gamma, theta, W`` (and ``Xcm`` for the rigid body), SI units.
    """
    alphas = np.asarray(alphas, dtype=float)
    glides = [steady_glide(model, V, float(a)) for a in alphas if a != 0.0]
    out = {k: np.array([getattr(g, k) for g in glides]) for k in ("alpha", "gamma", "theta", "W")}
    if isinstance(model, RigidBodyModel):
        out["Xcm"] = np.array([g.Xcm for g in glides])
    return out

