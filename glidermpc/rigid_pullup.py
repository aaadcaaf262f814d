"""The rigid-body pull-up with added mass (report section 5, Table 1, figures 8-10).

:func:`rigid_body_problem` builds the 6-state pull-up as an
:class:`~glidermpc.problem.OptimalControlProblem` on the general SCP engine: controls
UX = dXcm/dt [m/s] and UW = dW/dt [N/s], cost 1/2 ∫ (RX UX^2 + RU UW^2) dt, end states the
exact steady glides of :func:`~glidermpc.steady.steady_glide` (or Table 1 as printed), the
pump held at the report's constant rate unless freed. :func:`fixed_shift_baseline` flies the
report's "fixed cg shift at half time".

Weights. The report (section 5) holds the pump constant and prints no weights; MODEL.md sets
RX = 1. With the pump fixed, RU only sets the constant ``cost_fixed``: the default
:data:`REPORT_RU` = 100 / m^2 is the 3-state problem's RU = 100 on U = dWt/dt carried over to
UW = m U, so that ``cost_fixed`` equals the 3-state "alpha only" case's fixed cost for the same
pump history. For a freed pump that weight makes pump effort about 1e5 times dearer than
battery effort and the pump would stay all but constant, so :func:`free_pump_ru` balances the
two: RU = RX (dXcm / dW)^2, the weight at which moving each actuator through its whole change
at a uniform rate over tf costs the same.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .models import RigidBodyModel
from .params import SLOCUM_REPORT, GliderParams
from .problem import OptimalControlProblem

__all__ = ["rigid_body_problem", "rigid_end_states", "free_pump_ru", "REPORT_RU", "RIGID_DEFAULTS"]

#: RU of the fixed-pump (report) case [1/(N/s)^2]: the 3-state RU = 100 on U = dWt/dt, for UW = m U.
REPORT_RU = 100.0 / SLOCUM_REPORT.m ** 2

#: Defaults of the rigid-body pull-up (report section 5, MODEL.md), SI units.
RIGID_DEFAULTS = {"tf": 60.0, "r_x": 1.0, "V": 0.77, "alpha0": math.radians(4.3),
                  "alphaf": math.radians(-4.3), "N": 100}


def _real(name, value, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, unit=""):
    """``value`` as a float in the range; ValueError/TypeError naming ``name`` and the range."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number{' [' + unit + ']' if unit else ''}, "
                        f"got {type(value).__name__}")
    v = float(value)
    bad = (not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi))
    if bad:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ValueError(f"{name} must be finite and in {left}{lo:g}, {hi:g}{right}"
                         f"{' ' + unit if unit else ''}, got {value!r}")
    return v


def _pair(name, value, unit):
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (lo, hi) [{unit}], got {value!r}") from None
    lo = _real(f"{name}[0]", lo, unit=unit)
    hi = _real(f"{name}[1]", hi, unit=unit)
    if not lo < hi:
        raise ValueError(f"{name} must have lo < hi [{unit}], got {value!r}")
    return lo, hi


def rigid_end_states(model: RigidBodyModel, V0: float, alpha0: float, Vf: float, alphaf: float,
                     table1: bool = False):
    """Initial and final states of the pull-up: exact steady glides, or Table 1 as printed.

    Parameters
    ----------
    model : RigidBodyModel
        The model (its parameters set the steady glides).
    V0, Vf : float
        Speeds of the initial and final glides [m/s].
    alpha0, alphaf : float
        Angles of attack of the initial (dive, > 0) and final (climb, < 0) glides [rad].
    table1 : bool
        Return Table 1's printed states instead (V, alpha, theta, q, W, Xcm); then the speeds
        and angles are ignored.

    Returns
    -------
    tuple of ndarray
        ``(x0, xf)``, each ``(V, alpha, theta, q, W, Xcm)`` in SI units.
    """
    from .steady import TABLE1, steady_state

    if table1:
        names = model.state_names
        return (np.array([TABLE1["initial"][n] for n in names]),
                np.array([TABLE1["final"][n] for n in names]))
    return steady_state(model, V0, alpha0), steady_state(model, Vf, alphaf)


def free_pump_ru(x0, xf, r_x: float) -> float:
    """RU for a freed pump: RX (dXcm / dW)^2, so both actuators' uniform-rate costs are equal.

    Parameters
    ----------
    x0, xf : array_like
        Initial and final rigid-body states (Xcm is index 5, W index 4).
    r_x : float
        The weight RX of UX^2.
    """
    dX = float(xf[5] - x0[5])
    dW = float(xf[4] - x0[4])
    if dW == 0.0:
        raise ValueError("free_pump_ru needs a change of net weight W between the end states")
    ratio = dX / dW if dX != 0.0 else 1e-3   # a pure pump manoeuvre: 1 mm per newton
    return float(r_x) * ratio * ratio


def rigid_body_problem(tf=60.0, r_x=1.0, r_u=None, N=100, V=0.77, alpha0=math.radians(4.3),
                       alphaf=math.radians(-4.3), params: GliderParams = SLOCUM_REPORT, equal_mass=False,
                       table1=False, free_pump=False, xcm_bounds=None, xcm_rate_max=None, alpha_max=None,
                       pump_rate_max=None, w_bounds=None, V0=None, Vf=None, name=None) -> OptimalControlProblem:
    """The rigid-body pull-up with added mass (report section 5) as an :class:`OptimalControlProblem`.

    minimise 1/2 ∫ (RX UX^2 + RU UW^2) dt from the steady dive to the steady climb in tf.

    Parameters
    ----------
    tf : float
        Final time [s], > 0. Default 60 (the report's).
    r_x : float
        Weight RX of UX^2 [1/(m/s)^2], > 0. Default 1.
    r_u : float, optional
        Weight RU of UW^2 [1/(N/s)^2], >= 0. Default :data:`REPORT_RU` with the pump fixed
        (it only sets ``cost_fixed``), :func:`free_pump_ru` with ``free_pump``.
    N : int
        Intervals, >= 2.
    V : float
        Speed of both steady glides [m/s], > 0. Default 0.77.
    alpha0, alphaf : float
        Angles of attack of the initial dive (> 0) and final climb (< 0) [rad], each within
        (0, pi/4) in magnitude. Default +-4.3 deg.
    params : GliderParams
        Vehicle (the report's Slocum by default).
    equal_mass : bool
        Use mu = mw = m (no added mass): ``params.equal_mass()``.
    table1 : bool
        Use Table 1's printed end states instead of the exact steady glides (MODEL.md: its
        theta and W are not this model's steady glide; its point is not quite steady).
    free_pump : bool
        Let the optimiser choose UW; by default UW is fixed at (Wf - W0) / tf.
    xcm_bounds : tuple of float, optional
        ``(lo, hi)`` bounds on Xcm [m] (battery travel).
    xcm_rate_max : float, optional
        Bound on |UX| [m/s], > 0 (battery speed).
    alpha_max : float, optional
        Bound on |alpha| [rad] in (0, pi/2), a state bound (stall margin).
    pump_rate_max : float, optional
        Bound on |UW| [N/s], > 0. With the pump fixed, the constant rate must respect it.
    w_bounds : tuple of float, optional
        ``(lo, hi)`` bounds on the net weight W [N] (pump volume).
    V0, Vf : float, optional
        Speeds of the initial and final glides [m/s] when they differ from ``V``.
    name : str, optional
        Label of the problem.

    Returns
    -------
    OptimalControlProblem
        On a :class:`~glidermpc.models.RigidBodyModel`; ``fixed_controls`` holds UW unless
        ``free_pump``.
    """
    if not isinstance(params, GliderParams):
        raise TypeError(f"params must be a GliderParams, got {type(params).__name__}")
    tf = _real("tf", tf, 0.0, lo_open=True, unit="s")
    r_x = _real("r_x", r_x, 0.0, lo_open=True)
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)):
        raise TypeError(f"N must be an integer number of intervals >= 2, got {N!r}")
    if N < 2:
        raise ValueError(f"N must be an integer >= 2 intervals, got {N}")
    V = _real("V", V, 0.0, lo_open=True, unit="m/s")
    V0 = V if V0 is None else _real("V0", V0, 0.0, lo_open=True, unit="m/s")
    Vf = V if Vf is None else _real("Vf", Vf, 0.0, lo_open=True, unit="m/s")
    alpha0 = _real("alpha0", alpha0, 0.0, math.pi / 4, lo_open=True, hi_open=True, unit="rad")
    alphaf = _real("alphaf", alphaf, -math.pi / 4, 0.0, lo_open=True, hi_open=True, unit="rad")
    for flag in ("equal_mass", "table1", "free_pump"):
        if not isinstance({"equal_mass": equal_mass, "table1": table1, "free_pump": free_pump}[flag], bool):
            raise TypeError(f"{flag} must be True or False")
    if equal_mass:
        params = params.equal_mass()
    model = RigidBodyModel(params)
    x0, xf = rigid_end_states(model, V0, alpha0, Vf, alphaf, table1=table1)
    if r_u is None:
        r_u = free_pump_ru(x0, xf, r_x) if free_pump else REPORT_RU
    r_u = _real("r_u", r_u, 0.0)
    if free_pump and r_u == 0.0:
        raise ValueError("r_u must be > 0 with free_pump (an unpenalised pump makes the problem singular)")

    x_lo = np.full(6, -np.inf)
    x_hi = np.full(6, np.inf)
    u_lo = np.full(2, -np.inf)
    u_hi = np.full(2, np.inf)
    if alpha_max is not None:
        a = _real("alpha_max", alpha_max, 0.0, math.pi / 2, lo_open=True, hi_open=True, unit="rad")
        x_lo[1], x_hi[1] = -a, a
    if xcm_bounds is not None:
        x_lo[5], x_hi[5] = _pair("xcm_bounds", xcm_bounds, "m")
    if w_bounds is not None:
        x_lo[4], x_hi[4] = _pair("w_bounds", w_bounds, "N")
    if xcm_rate_max is not None:
        r = _real("xcm_rate_max", xcm_rate_max, 0.0, lo_open=True, unit="m/s")
        u_lo[0], u_hi[0] = -r, r
    if pump_rate_max is not None:
        r = _real("pump_rate_max", pump_rate_max, 0.0, lo_open=True, unit="N/s")
        u_lo[1], u_hi[1] = -r, r
    names = model.state_names
    bound_of = {1: "alpha_max", 4: "w_bounds", 5: "xcm_bounds"}
    for label, x in (("initial", x0), ("final", xf)):
        for i in (1, 4, 5):
            if not x_lo[i] <= x[i] <= x_hi[i]:
                raise ValueError(f"{bound_of[i]} must contain the {label} steady state's {names[i]} = "
                                 f"{x[i]:.6g} {model.state_units[i]}; got [{x_lo[i]:.6g}, {x_hi[i]:.6g}]")
    fixed = {}
    if not free_pump:
        rate = (xf[4] - x0[4]) / tf
        if abs(rate) > u_hi[1]:
            raise ValueError(f"pump_rate_max must be >= the fixed pump rate |(Wf - W0)/tf| = {abs(rate):.6g} N/s, "
                             f"got {u_hi[1]:.6g} N/s (free the pump or lengthen tf)")
        fixed = {"UW": rate}
    if name is None:
        name = (f"rigid body tf={tf:g} RX={r_x:g} RU={r_u:.3g}" + (" equal mass" if equal_mass else "")
                + (" Table 1" if table1 else "") + (" free pump" if free_pump else " fixed pump"))
    return OptimalControlProblem(model=model, tf=tf, x0=x0, xf=xf, N=int(N), R=[r_x, r_u], u_lo=u_lo,
                                 u_hi=u_hi, x_lo=x_lo, x_hi=x_hi, fixed_controls=fixed, name=name)
