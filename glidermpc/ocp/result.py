"""The one result of an optimisation: a schedule to interpolate, export, plot and fly again.

:meth:`SCPSolver.result <glidermpc.ocp.scp.SCPSolver.result>` builds it. Its fly-out
re-integrates the controls with an accurate adaptive integrator, independent of the
transcription, on the problem's model or on a model that appends states to it (a glider's
range and depth, say): the appended states' histories land in :attr:`Result.flown`.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field

import numpy as np

from glidermpc.files import atomic_write_text, write_json

from glidermpc.ocp.layout import controls_at_nodes
from glidermpc.ocp.status import Status

__all__ = ["Result", "Edges", "fly_out"]

#: Absolute tolerance of the fly-out's integrator, in each state's SI unit.
FLYOUT_ATOL = 1e-12

#: Parts each interval is split into where a result's path between the nodes is checked against
#: the state bounds [-] (the transcription holds them at the nodes only; the 19 points inside are
#: checked). At 40 cc/s, tf = 120 s, 20 and 200 found the same lowest speed to 1e-7 m/s.
BETWEEN_NODES_SUBDIVISIONS = 20

#: Most parts of an interval that check may take [-]: 10^4 parts of 2000 intervals are 2e7
#: points of three states, 0.5 GB; more would exhaust the memory rather than refine anything.
BETWEEN_NODES_SUBDIVISIONS_MAX = 10_000


def _check_subdivisions(subdivisions) -> None:
    """Refuse, in one line, a count of parts of an interval outside [2, BETWEEN_NODES_SUBDIVISIONS_MAX]."""
    if (isinstance(subdivisions, bool) or not isinstance(subdivisions, (int, np.integer))
            or not 2 <= subdivisions <= BETWEEN_NODES_SUBDIVISIONS_MAX):
        raise ValueError(f"subdivisions must be an integer in [2, {BETWEEN_NODES_SUBDIVISIONS_MAX}] (parts of "
                         f"each interval), got {subdivisions!r}")


def _interval_controls(result):
    """The result's control history as u(t), with ``by_interval(k)``: the hold of interval k
    alone (a two-point formula instead of an interpolation over every node)."""
    u_of_t = result.control_function()
    if result.control_interpolation not in ("foh", "zoh"):
        return u_of_t                     # another transcription's controls (LGL polynomials)
    t, U = result.t, np.asarray(result.U, float)
    foh = result.control_interpolation == "foh"

    def by_interval(k):
        if not foh:
            return lambda tq, u=U[k]: u
        t0, dt, u0, du = t[k], t[k + 1] - t[k], U[k], U[k + 1] - U[k]
        return lambda tq: u0 + ((tq - t0) / dt) * du

    u_of_t.by_interval = by_interval
    return u_of_t


def fly_out(model, t_nodes, x0, control_function, rtol=1e-10, atol=1e-12):
    """Integrate the controls from ``x0`` with scipy's ``solve_ivp`` (DOP853).

    The controls have kinks at the nodes, so each interval is integrated on its own: the
    integrator then never steps across a discontinuity of the control's derivative. This is the
    numpy path; :meth:`Result.fly_out` takes a compiled one where the model offers kernels.

    Parameters
    ----------
    model : Model
        The dynamics.
    t_nodes : ndarray
        Node times [s]; the result is given at these times.
    x0 : ndarray
        Initial state, shape ``(model.n_x,)``.
    control_function : callable
        ``u(t)`` for scalar t; or ``(k, t) -> u`` on interval k when it has ``by_interval``.
    rtol, atol : float
        Integrator tolerances.

    Returns
    -------
    tuple
        ``(X, nfev)``: states at the nodes, and the count of right-hand-side evaluations.
    """
    from scipy.integrate import solve_ivp

    n = model.n_x
    evaluate = model.evaluate
    by_interval = getattr(control_function, "by_interval", None)
    y = np.asarray(x0, float)
    out = np.empty((len(t_nodes), n))
    out[0] = y
    nfev = 0
    for k in range(len(t_nodes) - 1):
        if by_interval is not None:
            u_k = by_interval(k)

            def rhs(t, y, u_k=u_k):
                return evaluate(y[None, :], u_k(t)[None, :], False)[0][0]
        else:
            def rhs(t, y):
                return evaluate(y[None, :], np.asarray(control_function(t), float)[None, :], False)[0][0]
        sol = solve_ivp(rhs, (t_nodes[k], t_nodes[k + 1]), y, method="DOP853", rtol=rtol, atol=atol)
        if sol.status != 0:
            out[k + 1:] = np.nan
            break
        y = sol.y[:, -1]
        out[k + 1] = y
        nfev += sol.nfev
    return out, nfev


def _fly_compiled(kernels, flyer, n, t, U, foh, x0, rtol, atol):
    """The fly-out on the problem model's compiled kernels; the states ``flyer`` appends are then
    integrated with the very steps taken (their rates must not depend on them: they are
    evaluated with the appended states at 0). None when the appended states feed back."""
    from glidermpc.ocp.kernels import DOPRI5_B, dopri5_nodes

    X, nfev, (st_t, st_x, st_h, st_k) = dopri5_nodes(kernels, t, U, foh, x0[:n], rtol, atol)
    m = flyer.n_x - n
    if m == 0:
        return X, nfev
    steps = st_h.size
    k = np.repeat(st_k, 6)
    tq = st_t.ravel()
    if foh:
        s = ((tq - t[k]) / (t[k + 1] - t[k]))[:, None]
        Uq = U[k] + s * (U[k + 1] - U[k])
    else:
        Uq = U[k]
    Xq = np.concatenate([st_x.reshape(-1, n), np.zeros((k.size, m))], axis=1)
    rates = flyer.evaluate(Xq, Uq, False)[0][:, n:]
    probe = Xq[:min(12, k.size)].copy()
    probe[:, n:] = flyer.x_scale[n:]
    if not np.allclose(flyer.evaluate(probe, Uq[:probe.shape[0]], False)[0][:, n:], rates[:probe.shape[0]],
                       rtol=1e-13, atol=0.0):
        return None
    dz = st_h[:, None] * np.einsum("sjm,j->sm", rates.reshape(steps, 6, m), DOPRI5_B[:6])
    z = np.vstack([np.zeros((1, m)), np.cumsum(dz, axis=0)])
    ends = np.searchsorted(st_k, np.arange(len(t) - 1), side="right")     # steps done by each node
    Z = np.vstack([z[0], z[ends]])
    out = np.concatenate([X, Z + x0[n:]], axis=1)
    out[np.isnan(X[:, 0])] = np.nan
    return out, nfev + steps * 6


class Edges:
    """How a result is shown at the edges by a caller that knows what the states mean."""

    def columns(self, result) -> dict:
        """Named columns at the node times, each name carrying its unit (CSV, plots)."""
        raise NotImplementedError

    def json_blocks(self, result) -> dict:
        """Further top-level entries of the JSON export, with their units under ``"units"``."""
        return {}


@dataclass
class Result:
    """An optimal control history, its trajectory and how it was found.

    Attributes
    ----------
    problem : OptimalControlProblem
        The problem solved.
    disc : Discretization
        The transcription used (for consistent interpolation).
    t : ndarray
        Node times [s].
    X : ndarray
        States at the nodes.
    U : ndarray
        Control nodes (N + 1 for foh, N for zoh).
    status : Status
        ``converged``, ``max_iterations``, ``infeasible``, ``solver_failed`` or ``interrupted``.
    message : str
        Why the solver stopped.
    cost : float
        The optimised part of the cost (fixed controls left out).
    cost_fixed : float
        The constant cost of the fixed controls.
    cost_terms : dict
        The cost split by component.
    iterations : int
        SCP iterations.
    history : list
        The iteration records.
    solve_time_s : float
        Wall time of the solve [s].
    strategy : str
        The name of the start that found this answer (``"user"`` for a guess given).
    costates : ndarray or None
        Costate estimates from the QP duals at the interval ends, shape ``(N, n_x)``.
    flyout : dict
        Terminal errors of the controls re-integrated at rtol 1e-10 (see :meth:`fly_out`), and the method.
    flown : dict or None
        Histories at the nodes of the states a fly-out model appended, by name (SI units).
    edges : Edges or None
        How the caller that knows the vehicle shows the result at the edges (CSV and plot
        columns in its units, extra JSON blocks); None gives SI columns.
    counters : dict
        Work counters.
    violation : dict or None
        For an infeasible problem, the least violation found.
    attempts : list
        Every start tried, as mappings with its name, status, cost and iterations (for a
        pull-up, :class:`~glidermpc.glider.pullup.Attempt` records, with their branch).
    """

    problem: object
    disc: object
    t: np.ndarray
    X: np.ndarray
    U: np.ndarray
    status: Status
    message: str
    cost: float
    cost_fixed: float
    cost_terms: dict
    iterations: int
    history: list
    solve_time_s: float
    strategy: str = "user"
    costates: np.ndarray | None = None
    flyout: dict = field(default_factory=dict)
    counters: dict = field(default_factory=dict)
    violation: dict | None = None
    attempts: list = field(default_factory=list)
    flown: dict | None = None
    flown_units: dict | None = None
    edges: object = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        """True when the solver converged."""
        return Status(self.status).success

    @property
    def model(self):
        """The model of the problem."""
        return self.problem.model

    @property
    def control_interpolation(self) -> str:
        """``"foh"`` or ``"zoh"``."""
        return self.disc.control_interpolation

    def control_function(self):
        """The control history u(t), as the transcription integrates it."""
        return self.disc.control_function(self.U)

    def control_at(self, t):
        """Controls at times ``t`` [s].

        Parameters
        ----------
        t : float or array_like
            Times in [0, tf].
        """
        return self.control_function()(np.asarray(t, float))

    def state_at(self, t):
        """States at times ``t`` [s], integrated from the node before each time.

        Parameters
        ----------
        t : float or array_like
            Times in [0, tf].
        """
        out = self.disc.state_function(self.X, self.U)(t)
        return out[0] if np.ndim(t) == 0 else out

    def fly_out(self, rtol=1e-10, model=None):
        """Re-integrate the controls from x0 with an adaptive integrator and store the terminal errors.

        The integrator is independent of the transcription: Dormand-Prince 5(4) on the model's
        compiled kernels where it has them, else on numpy over all intervals at once (see
        :mod:`glidermpc.ocp.parallel_flyout`), else scipy's DOP853 interval by interval.

        Parameters
        ----------
        rtol : float
            Relative tolerance of the integrator.
        model : Model, optional
            A model whose first states are the problem's and whose further states start at 0
            (their histories go to :attr:`flown`); default the problem's model.

        Returns
        -------
        dict
            ``{state_name: x(tf) - X[-1]}`` in SI units, plus ``target_error`` against xf.
        """
        u_of_t = self.control_function()
        flyer = model if model is not None else self.model
        n = self.model.n_x
        if tuple(flyer.state_names[:n]) != tuple(self.model.state_names):
            raise ValueError("model must append states to the problem's model")
        x0 = np.concatenate([self.X[0], np.zeros(flyer.n_x - n)])
        flown = None
        hold = self.control_interpolation
        kernels = (flyer if flyer.n_x == n else self.model).kernels() if hold in ("foh", "zoh") else None
        foh = self.control_interpolation == "foh"
        method = "dopri5 (compiled, node to node)"
        if kernels is not None:
            flown = _fly_compiled(kernels, flyer, n, self.t, np.asarray(self.U, float), foh, x0, rtol, FLYOUT_ATOL)
        elif hold in ("foh", "zoh"):
            from glidermpc.ocp.parallel_flyout import fly_intervals

            method = "dopri5 (all intervals at once, chained by Newton)"
            flown = fly_intervals(flyer, self.t, np.asarray(self.U, float), foh, x0, self._seed(flyer), rtol,
                                  FLYOUT_ATOL)
        if flown is None:
            method = "dop853 (scipy solve_ivp, interval by interval)"
            flown = fly_out(flyer, self.t, x0, _interval_controls(self), rtol=rtol, atol=FLYOUT_ATOL)
        X_all, nfev = flown
        X = X_all[:, :n]
        self.flown = {name: X_all[:, n + i] for i, name in enumerate(flyer.state_names[n:])}
        self.flown_units = dict(zip(flyer.state_names[n:], flyer.state_units[n:]))
        names = self.model.state_names
        self.flyout = {
            "rtol": rtol,
            "method": method,
            "nfev": nfev,
            "terminal_error": {n: float(X[-1, i] - self.X[-1, i]) for i, n in enumerate(names)},
            "target_error": {n: float(X[-1, i] - self.problem.xf[i]) for i, n in enumerate(names)},
            "max_node_error": {n: float(np.abs(X[:, i] - self.X[:, i]).max()) for i, n in enumerate(names)},
        }
        between = self.between_nodes()
        if between:
            self.flyout["between_nodes"] = between
        return self.flyout

    def between_nodes(self, subdivisions: int = BETWEEN_NODES_SUBDIVISIONS) -> dict:
        """How the path between the nodes meets the state bounds, which the transcription holds
        at the nodes only: for each state with a finite bound, its lowest (or highest) value
        along the path between the nodes (:meth:`state_at`: multiple shooting's own integration
        from each node, or a collocation's polynomial), when, and by how much it passes the bound
        (``excess`` > 0; SI units). A state that is not finite there is reported with
        ``extreme`` and ``excess`` NaN.

        Parameters
        ----------
        subdivisions : int
            Parts each interval is split into; the points between them are checked.
        """
        prob = self.problem
        lo, hi = np.asarray(prob.x_lo, float), np.asarray(prob.x_hi, float)
        bounded = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
        if bounded.size == 0:
            _check_subdivisions(subdivisions)
            return {}
        tq, Xq = self.path_between_nodes(subdivisions)
        tq, Xq = tq.ravel(), Xq.reshape(tq.size, -1)

        def entry(bound, limit, k, extreme, excess):
            return {"bound": bound, "limit": float(limit), "extreme": float(extreme), "t": float(tq[k]),
                    "excess": float(excess)}

        out = {}
        for i in bounded:
            name, x = self.model.state_names[i], Xq[:, i]
            found = []
            if not np.all(np.isfinite(x)):
                k = int(np.flatnonzero(~np.isfinite(x))[0])
                bound, limit = ("lower", lo[i]) if np.isfinite(lo[i]) else ("upper", hi[i])
                out[name] = entry(bound, limit, k, np.nan, np.nan)
                continue
            if np.isfinite(lo[i]):
                k = int(np.argmin(x))
                found.append(entry("lower", lo[i], k, x[k], lo[i] - x[k]))
            if np.isfinite(hi[i]):
                k = int(np.argmax(x))
                found.append(entry("upper", hi[i], k, x[k], x[k] - hi[i]))
            out[name] = max(found, key=lambda e: e["excess"])    # the lower one on a tie
        return out

    def path_between_nodes(self, subdivisions: int = BETWEEN_NODES_SUBDIVISIONS):
        """The times strictly inside each interval where the path is checked, and the states
        there (:meth:`state_at`), interval by interval.

        Parameters
        ----------
        subdivisions : int
            Parts each interval is split into, in [2, :data:`BETWEEN_NODES_SUBDIVISIONS_MAX`];
            the ``subdivisions - 1`` points between them are returned.

        Returns
        -------
        tuple
            ``(t, X)``: shapes ``(N, subdivisions - 1)`` and ``(N, subdivisions - 1, n_x)``.
        """
        _check_subdivisions(subdivisions)
        frac = np.arange(1, subdivisions) / subdivisions
        tq = self.t[:-1, None] + np.diff(self.t)[:, None] * frac[None, :]
        with np.errstate(all="ignore"):
            Xq = self.state_at(tq.ravel())
        return tq, Xq.reshape(tq.shape + (-1,))

    def _seed(self, flyer):
        """The fly-out's first guess at the nodes: the transcription's states, and the appended
        ones (range, depth) by the trapezoid rule on their rates there. From zeros, the first
        pass only finds where they are and a third pass confirms the second."""
        n = self.model.n_x
        seed = np.concatenate([self.X, np.zeros((self.X.shape[0], flyer.n_x - n))], axis=1)
        if flyer.n_x == n:
            return seed
        U_nodes = controls_at_nodes(self.U, self.X.shape[0])
        with np.errstate(all="ignore"):
            rates = flyer.evaluate(seed, U_nodes, jacobians=False)[0][:, n:]
        if not np.all(np.isfinite(rates)):
            return seed
        h = np.diff(self.t)[:, None]
        seed[1:, n:] = np.cumsum(0.5 * h * (rates[1:] + rates[:-1]), axis=0)
        return seed

    # -- export --------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-ready dictionary: SI values, with a ``units`` map for every field."""
        model = self.model
        states = {n: self.X[:, i].tolist() for i, n in enumerate(model.state_names)}
        controls = {n: self.U[:, j].tolist() for j, n in enumerate(model.control_names)}
        units = {"t": "s", "cost": "-", "cost_fixed": "-", "solve_time_s": "s", "iterations": "-"}
        units.update({f"states.{n}": u for n, u in zip(model.state_names, model.state_units)})
        units.update({f"controls.{n}": u for n, u in zip(model.control_names, model.control_units)})
        flown = self.flown or {}
        out = {
            "status": self.status,
            "message": self.message,
            "model": type(model).__name__,
            "cost": self.cost,
            "cost_fixed": self.cost_fixed,
            "cost_terms": self.cost_terms,
            "iterations": self.iterations,
            "solve_time_s": self.solve_time_s,
            "strategy": self.strategy,
            "tf": self.problem.tf,
            "N": self.problem.N,
            "control_interpolation": self.control_interpolation,
            "t": self.t.tolist(),
            "states": states,
            "controls": controls,
            "flown": {k: np.asarray(v).tolist() for k, v in flown.items()},
            "flyout": self.flyout,
            "violation": self.violation,
            "counters": self.counters,
            "units": {**units, **{f"flown.{k}": u for k, u in (self.flown_units or {}).items()}},
        }
        if self.edges is not None:
            blocks = self.edges.json_blocks(self)
            out["units"].update(blocks.pop("units", {}))
            out.update(blocks)
        return out

    def to_json(self, path) -> None:
        """Write :meth:`to_dict` as JSON, atomically.

        Parameters
        ----------
        path : str or os.PathLike
            Destination.
        """
        write_json(path, self.to_dict())

    def table(self) -> dict:
        """Columns for CSV and plots at the node times, each name carrying its unit.

        :attr:`edges` where set (a glider's: degrees, cc/s, kg), else every state and control
        in SI as ``name_unit``.
        """
        if self.edges is not None:
            return self.edges.columns(self)
        u = self.control_at(self.t)
        cols = {"t_s": self.t}
        for i, (n, unit) in enumerate(zip(self.model.state_names, self.model.state_units)):
            cols[f"{n}_{_slug(unit)}"] = self.X[:, i]
        for j, (n, unit) in enumerate(zip(self.model.control_names, self.model.control_units)):
            cols[f"{n}_{_slug(unit)}"] = u[:, j]
        return cols

    def to_csv(self, path) -> None:
        """Write :meth:`table` as CSV, atomically.

        Parameters
        ----------
        path : str or os.PathLike
            Destination.
        """
        cols = self.table()
        buf = io.StringIO()
        w = csv.writer(buf)
        names = list(cols)
        w.writerow(names)
        for row in zip(*(cols[n] for n in names)):
            w.writerow([f"{v:.10g}" for v in row])
        atomic_write_text(path, buf.getvalue())


def _slug(unit: str) -> str:
    """A unit as a column-name suffix: ``m/s`` -> ``mps``, ``m/s^2`` -> ``mps2``, ``-`` -> ``1``."""
    return unit.replace("/", "p").replace("^", "").replace(" ", "").replace("-", "1") or "1"
