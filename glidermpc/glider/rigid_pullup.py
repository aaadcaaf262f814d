"""The rigid-body pull-up with added mass (report section 5, Table 1, figures 8-10).

:func:`rigid_body_problem` builds the 6-state pull-up as an
:class:`~glidermpc.ocp.problem.OptimalControlProblem` on the general SCP engine: controls
UX = dXcm/dt [m/s] and UW = dW/dt [N/s], cost 1/2 ∫ (RX UX^2 + RU UW^2) dt, end states the
exact steady glides of :func:`~glidermpc.glider.steady.steady_glide` (or Table 1 as printed), the
pump held at the report's constant rate unless freed. :func:`fixed_shift_baseline` flies the
report's "fixed cg shift at half time".

Weights. The report (section 5) holds the pump constant and prints no weights; docs/model.md sets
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

from glidermpc.checks import real
from glidermpc.glider.kinematics import position_rates
from glidermpc.glider.models import RigidBodyModel
from glidermpc.glider.params import MAX_TF, SLOCUM_REPORT, GliderParams
from glidermpc.ocp.problem import OptimalControlProblem

__all__ = ["rigid_body_problem", "rigid_end_states", "free_pump_ru", "REPORT_RU", "RIGID_DEFAULTS",
           "fixed_shift_baseline", "BaselineResult"]

#: RU of the fixed-pump (report) case [1/(N/s)^2]: the 3-state RU = 100 on U = dWt/dt, for UW = m U.
REPORT_RU = 100.0 / SLOCUM_REPORT.m ** 2

#: Defaults of the rigid-body pull-up (report section 5, docs/model.md), SI units.
RIGID_DEFAULTS = {"tf": 60.0, "r_x": 1.0, "V": 0.77, "alpha0": math.radians(4.3),
                  "alphaf": math.radians(-4.3), "N": 100}


def _pair(name, value, unit):
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (lo, hi) [{unit}], got {value!r}") from None
    lo = real(f"{name}[0]", lo, unit=unit)
    hi = real(f"{name}[1]", hi, unit=unit)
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
    from glidermpc.glider.steady import TABLE1, steady_state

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
                       pump_rate_max=None, w_bounds=None, V0=None, Vf=None, name=None,
                       grid="graded") -> OptimalControlProblem:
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
        Use Table 1's printed end states instead of the exact steady glides (docs/model.md: its
        theta and W are not this model's steady glide; its point is not quite steady).
    free_pump : bool
        Let the optimiser choose UW; by default UW is fixed at (Wf - W0) / tf.
    xcm_bounds : tuple of float, optional
        ``(lo, hi)`` bounds on Xcm [m] (battery travel).
    xcm_rate_max : float, optional
        Bound on |UX| [m/s], > 0 (battery speed).
    alpha_max : float, optional
        Bound on |alpha| [rad] in [0, pi/2), a state bound; 0 for none. Default the stall
        margin (:data:`~glidermpc.glider.steady.STALL_MARGIN`, 7 deg) where both end glides fly
        within it, otherwise none. The report poses the pull-up "while maintaining forward
        flight"; on its own the optimum slows and flies past the margin as tf grows (9.0 deg at
        tf = 300 s, 10.5 deg with a 10 cc/s pump, which then did not converge in 100
        iterations), while at the report's tf = 60 s it stays at 5.2 deg and the bound changes
        nothing but the solve's time (0.12 to 0.24 s).
    pump_rate_max : float, optional
        Bound on |UW| [N/s], > 0. With the pump fixed, the constant rate must respect it.
    w_bounds : tuple of float, optional
        ``(lo, hi)`` bounds on the net weight W [N] (pump volume).
    V0, Vf : float, optional
        Speeds of the initial and final glides [m/s] when they differ from ``V``.
    name : str, optional
        Label of the problem.
    grid : {"graded", "uniform"} or array_like
        Node times. ``"graded"`` (default) refines towards tf
        (:func:`~glidermpc.glider.refinement.end_graded_grid`): the battery rate has a boundary
        layer of the pitch mode's time constant (about 0.25 s) before tf, and this grid puts
        the N = 100 cost within 5e-6 relative of the converged-mesh value, where the uniform
        grid is 6e-3 above it. An array gives the N + 1 node times.

    Returns
    -------
    OptimalControlProblem
        On a :class:`~glidermpc.glider.models.RigidBodyModel`; ``fixed_controls`` holds UW unless
        ``free_pump``.
    """
    if not isinstance(params, GliderParams):
        raise TypeError(f"params must be a GliderParams, got {type(params).__name__}")
    tf = real("tf", tf, 0.0, MAX_TF, lo_open=True, unit="s")
    r_x = real("r_x", r_x, 0.0, lo_open=True)
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)):
        raise TypeError(f"N must be an integer number of intervals >= 2, got {N!r}")
    if N < 2:
        raise ValueError(f"N must be an integer >= 2 intervals, got {N}")
    V = real("V", V, 0.0, lo_open=True, unit="m/s")
    V0 = V if V0 is None else real("V0", V0, 0.0, lo_open=True, unit="m/s")
    Vf = V if Vf is None else real("Vf", Vf, 0.0, lo_open=True, unit="m/s")
    alpha0 = real("alpha0", alpha0, 0.0, math.pi / 4, lo_open=True, hi_open=True, unit="rad")
    alphaf = real("alphaf", alphaf, -math.pi / 4, 0.0, lo_open=True, hi_open=True, unit="rad")
    for flag in ("equal_mass", "table1", "free_pump"):
        if not isinstance({"equal_mass": equal_mass, "table1": table1, "free_pump": free_pump}[flag], bool):
            raise TypeError(f"{flag} must be True or False")
    if equal_mass:
        params = params.equal_mass()
    model = RigidBodyModel(params)
    x0, xf = rigid_end_states(model, V0, alpha0, Vf, alphaf, table1=table1)
    if r_u is None:
        r_u = free_pump_ru(x0, xf, r_x) if free_pump else REPORT_RU
    r_u = real("r_u", r_u, 0.0)
    if free_pump and r_u == 0.0:
        raise ValueError("r_u must be > 0 with free_pump (an unpenalised pump makes the problem singular)")

    x_lo = np.full(6, -np.inf)
    x_hi = np.full(6, np.inf)
    u_lo = np.full(2, -np.inf)
    u_hi = np.full(2, np.inf)
    if alpha_max is None:
        from glidermpc.glider.steady import STALL_MARGIN

        ends_within = max(abs(x0[1]), abs(xf[1])) <= STALL_MARGIN
        alpha_max = STALL_MARGIN if ends_within else 0.0
    a = real("alpha_max", alpha_max, 0.0, math.pi / 2, hi_open=True, unit="rad")
    if a > 0.0:
        x_lo[1], x_hi[1] = -a, a
    if xcm_bounds is not None:
        x_lo[5], x_hi[5] = _pair("xcm_bounds", xcm_bounds, "m")
    if w_bounds is not None:
        x_lo[4], x_hi[4] = _pair("w_bounds", w_bounds, "N")
    if xcm_rate_max is not None:
        r = real("xcm_rate_max", xcm_rate_max, 0.0, lo_open=True, unit="m/s")
        u_lo[0], u_hi[0] = -r, r
    if pump_rate_max is not None:
        r = real("pump_rate_max", pump_rate_max, 0.0, lo_open=True, unit="N/s")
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
    if isinstance(grid, str):
        if grid not in ("graded", "uniform"):
            raise ValueError(f"grid must be 'graded', 'uniform' or an array of node times, got {grid!r}")
        if grid == "graded":
            from glidermpc.glider.refinement import end_graded_grid

            grid = end_graded_grid(tf, int(N))
        else:
            grid = None
    return OptimalControlProblem(model=model, tf=tf, x0=x0, xf=xf, N=int(N), R=[r_x, r_u], u_lo=u_lo,
                                 u_hi=u_hi, x_lo=x_lo, x_hi=x_hi, fixed_controls=fixed, name=name, grid=grid)


@dataclass
class BaselineResult:
    """The report's "fixed cg shift at half time", flown with ``solve_ivp`` (rtol 1e-10).

    It has the attributes a :class:`~glidermpc.ocp.result.Result` has for export and plots
    (``model``, ``t``, ``X``, ``control_at``, ``position``, ``table``).

    Attributes
    ----------
    problem : OptimalControlProblem
        The rigid-body problem whose end states and tf it uses.
    window : float
        Length of the Xcm shift [s], centred at tf / 2.
    t : ndarray
        Output times [s]: the problem's nodes and the window's edges.
    X : ndarray
        States at ``t``, shape ``(n, 6)``.
    pump_rate : float
        The constant UW [N/s].
    xcm_rate : float
        UX inside the window [m/s].
    terminal_error : dict
        ``x(tf) - xf`` by state name, SI units.
    nfev : int
        Right-hand-side evaluations of the integration.
    """

    problem: OptimalControlProblem
    window: float
    t: np.ndarray
    X: np.ndarray
    pump_rate: float
    xcm_rate: float
    terminal_error: dict
    nfev: int
    flown: dict = field(repr=False, default=None)

    @property
    def model(self):
        """The rigid-body model flown."""
        return self.problem.model

    @property
    def window_times(self) -> tuple:
        """Start and end of the Xcm shift [s]."""
        tf = self.problem.tf
        return 0.5 * (tf - self.window), 0.5 * (tf + self.window)

    def control_at(self, t):
        """Controls ``(UX, UW)`` at times ``t`` [s] (inside the window at its rate, else 0).

        Parameters
        ----------
        t : float or array_like
            Times in [0, tf].
        """
        t = np.asarray(t, float)
        t0, t1 = self.window_times
        ux = np.where((t >= t0) & (t < t1), self.xcm_rate, 0.0)
        return np.stack([ux, np.full_like(ux, self.pump_rate)], axis=-1)

    def position(self):
        """Range and depth [m] at ``t``, depth positive down."""
        return np.column_stack([self.flown["x"], self.flown["z"]])

    def table(self) -> dict:
        """Columns with units in their names, as :meth:`Result.table` gives them."""
        from glidermpc.glider.export import edge_columns

        return edge_columns(self)

    def to_dict(self) -> dict:
        """A JSON-ready dictionary: SI values, with a ``units`` map."""
        model = self.model
        U = self.control_at(self.t)
        pos = self.position()
        t0, t1 = self.window_times
        units = {"t": "s", "window": "s", "window_start": "s", "window_end": "s", "pump_rate": "N/s",
                 "xcm_rate": "m/s", "position.x": "m", "position.z": "m"}
        units.update({f"states.{n}": u for n, u in zip(model.state_names, model.state_units)})
        units.update({f"controls.{n}": u for n, u in zip(model.control_names, model.control_units)})
        units.update({f"terminal_error.{n}": u for n, u in zip(model.state_names, model.state_units)})
        return {
            "kind": "fixed_shift_baseline",
            "model": type(model).__name__,
            "problem": self.problem.name,
            "tf": self.problem.tf,
            "window": self.window,
            "window_start": t0,
            "window_end": t1,
            "pump_rate": self.pump_rate,
            "xcm_rate": self.xcm_rate,
            "t": self.t.tolist(),
            "states": {n: self.X[:, i].tolist() for i, n in enumerate(model.state_names)},
            "controls": {n: U[:, j].tolist() for j, n in enumerate(model.control_names)},
            "position": {"x": pos[:, 0].tolist(), "z": pos[:, 1].tolist()},
            "x0": self.problem.x0.tolist(),
            "xf": self.problem.xf.tolist(),
            "terminal_error": self.terminal_error,
            "rtol": 1e-10,
            "nfev": self.nfev,
            "units": units,
        }

    def to_json(self, path) -> None:
        """Write :meth:`to_dict` as JSON, atomically.

        Parameters
        ----------
        path : str or os.PathLike
            Destination.
        """
        from glidermpc.files import write_json

        write_json(path, self.to_dict())


def fixed_shift_baseline(problem: OptimalControlProblem, window: float, rtol: float = 1e-10) -> BaselineResult:
    """Fly the report's baseline: constant pump, Xcm shifted at a constant rate at half time.

    The pump runs at (Wf - W0) / tf from 0 to tf; Xcm moves from x0's to xf's value at a
    constant rate over ``window`` seconds centred at tf / 2, and is held otherwise. The
    result is integrated from x0 with ``solve_ivp`` (DOP853), piece by piece so that the
    integrator never steps across the rate's jumps.

    Parameters
    ----------
    problem : OptimalControlProblem
        A rigid-body problem (see :func:`rigid_body_problem`): its model, x0, xf, tf and grid.
    window : float
        Length of the shift [s], in (0, tf].
    rtol : float
        Relative tolerance of the integrator, in (0, 1e-3].

    Returns
    -------
    BaselineResult
        Trajectory and ``terminal_error`` = x(tf) - xf.
    """
    from scipy.integrate import solve_ivp

    if not isinstance(problem, OptimalControlProblem) or not isinstance(problem.model, RigidBodyModel):
        raise TypeError("problem must be an OptimalControlProblem on a RigidBodyModel "
                        f"(see rigid_body_problem), got {type(problem).__name__}")
    tf = problem.tf
    window = real("window", window, 0.0, tf, lo_open=True, unit="s")
    rtol = real("rtol", rtol, 0.0, 1e-3, lo_open=True)
    x0, xf = problem.x0, problem.xf
    pump = (xf[4] - x0[4]) / tf
    rate = (xf[5] - x0[5]) / window
    t0, t1 = 0.5 * (tf - window), 0.5 * (tf + window)
    t = np.union1d(problem.grid, [t0, t1])
    t = t[np.concatenate([[True], np.diff(t) > 1e-9 * tf])]
    model = problem.model
    X = np.empty((len(t), 6))
    pos = np.empty((len(t), 2))
    X[0], pos[0] = x0, 0.0
    y = np.concatenate([x0, [0.0, 0.0]])
    nfev = 0
    for lo, hi, ux in ((0.0, t0, 0.0), (t0, t1, rate), (t1, tf, 0.0)):
        if hi - lo <= 1e-9 * tf:
            continue
        u = np.array([[ux, pump]])

        def rhs(_t, yy, u=u):
            x = yy[:6]
            f = model.evaluate(x[None, :], u, False)[0][0]
            return np.concatenate([f, position_rates(x[0], x[2] - x[1])])

        sel = (t > lo) & (t <= hi)
        sol = solve_ivp(rhs, (lo, hi), y, method="DOP853", rtol=rtol, atol=1e-12, t_eval=t[sel])
        nfev += sol.nfev
        if sol.status != 0:
            X[sel], pos[sel] = np.nan, np.nan
            break
        X[sel], pos[sel] = sol.y[:6].T, sol.y[6:].T
        y = sol.y[:, -1]
    err = {n: float(X[-1, i] - xf[i]) for i, n in enumerate(model.state_names)}
    return BaselineResult(problem=problem, window=window, t=t, X=X, pump_rate=float(pump), xcm_rate=float(rate),
                          terminal_error=err, nfev=nfev, flown={"x": pos[:, 0], "z": pos[:, 1]})
