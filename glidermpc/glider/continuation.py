"""Continuation (homotopy) in the final time for the glider pull-up.

A start shaped for the report's tf = 30-60 s lands on a worse branch, or does not converge, at
tf = 90 s and beyond. The best branch continues smoothly in tf, though: its cost falls slowly
from 0.4117 at 30 s to 0.3426 at 60 s, 0.3410 at 90 s and 0.3384 at 300 s. So a long manoeuvre
is solved by walking tf from a time where the shaped start converges to the time asked for, in
geometric steps, each step started from the last solution stretched to the new tf; the steps run
on a coarse grid with a longer RK4 substep, and only the last solve is on the problem's own grid.

Stretching a trajectory x(t) of duration tf0 to duration tf1 keeps x at equal fractions of the
manoeuvre, x1(s tf1) = x0(s tf0); the states and controls that are rates (the pump and battery
rates, the pitch rate) scale by tf0 / tf1. A fixed constant rate (the held pump) scales the same
way, so the held pump keeps covering the whole change of net weight. An arc where a bounded
rate sits on its bound (a pump at its rate limit) is not stretched: it keeps its duration and
its rate, and the rest of the manoeuvre takes up the change of tf (with a 40 cc/s pump the
stretched start of a step was a cost of 2-3.4 against an optimum of 1.39, and each step took
15-50 iterations; keeping the arc, 7-16).
"""
from __future__ import annotations

import math
import time

import numpy as np

from glidermpc.checks import real
from glidermpc.glider.models import PointMassModel, RigidBodyModel
from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.ocp.status import Status

__all__ = ["rate_indices", "transfer_guess", "secant_guess", "problem_at_tf", "problem_on_own_grid", "walks_down",
           "tf_path", "continue_in_tf", "CONTINUATION_DEFAULTS", "DESCENT_DEFAULTS"]

#: Continuation settings: largest tf ratio of one step, intervals and RK4 substep [s] of the
#: intermediate steps (by model class name), and the iteration budget of each step (unbounded,
#: a step takes 5-10 iterations; with a pump bound of 40 cc/s, 8-16). The ratios
#: are measured: the rigid body (pump held) walks from 90 s to any tf up to 270 s in one step
#: (4-6 iterations on the problem's grid, the same optima to 7 digits as steps of 2), the point
#: mass needs steps of 2 (with 3, tf = 120, 250 and 300 s do not converge).
CONTINUATION_DEFAULTS = {"ratio": {"PointMassModel": 2.0, "RigidBodyModel": 3.0}, "N": 50,
                         "max_substep": {"PointMassModel": 2.0, "RigidBodyModel": 0.25},
                         "max_iterations": 100, "coarse_last": False}

#: The walk down towards a model's shortest tf, by model class name (a model without an entry
#: walks down as it walks up). Near the shortest tf the optimum changes fast with tf (the rigid
#: body's cost rises from 1.05e-3 at 33 s to 1.24e-2 at 30 s and, by IPOPT, 2.1e-1 at 29 s; its
#: multipliers as fast), so each step is sized by how the last one went, starts from the secant through
#: the last two solutions, and starts its L1 weights at a multiple of the last solution's:
#:
#: * ``first``: the first step, as a fraction of tf [-]; ``largest``: the longest [-];
#: * ``least``: the smallest step, a fraction of tf [-]. Within 0.1 s of the shortest tf (the
#:   rigid body's lies near 28.37 s) the cost rises eightfold in 0.06 s: at 0.2 % the walk
#:   stopped at 28.48 s (J = 18), its next step (28.42 s, J = 77) failing; at 0.02 % it walks
#:   on in steps of 0.01-0.02 s to 28.40 s (J = 147.022, IPOPT's);
#: * ``quick`` / ``slow``: a step converged within ``quick`` iterations lengthens the next by
#:   ``grow``, one beyond ``slow`` halves it; a failed step is retried at half the length;
#: * ``rise``: the next step is no longer than the cost's last rate of rise (per second of tf,
#:   on a log scale) predicts for a rise by this factor [-]: with iterations alone, 33.2 ->
#:   30.2 s followed a 7-iteration step, and took 55;
#: * ``carry``: the next step's initial L1 weight over the last step's largest [-]. From the
#:   engine's default weight (1e4) the first step trades the defects for cost, lands far from
#:   the start and crawls back: 31 -> 30 s took 106 iterations, 60 with the weights carried,
#:   38 with the secant as well; at 3 times the last weights the multipliers' rise (8 times
#:   over 31 -> 30 s) is met within a step or two;
#: * ``carry_max``: the carried weight's cap, as a fraction of the settings' ``penalty_max``
#:   [-]: a step keeps room to raise its own weights, so that its infeasibility verdicts
#:   (drawn at ``penalty_max``) are its own, not the carry's. Lower caps cost the steps near
#:   the shortest tf their speed: 29.25 s took 25 s at 0.5, 73 s at 0.1 and 115 s at 0.01;
#: * ``extrapolate``: the longest secant, in steps of the last two optima's spacing [-]; beyond
#:   it the guess is the last optimum stretched;
#: * ``steps``: the most steps of one walk [-] (29.25 s takes 9-11, 28.375 s 35: 0.005 s above
#:   the shortest tf, the cost a million times the anchor's).
DESCENT_DEFAULTS = {"RigidBodyModel": {"first": 0.08, "largest": 0.5, "least": 0.0002, "quick": 12, "slow": 30,
                                       "grow": 1.5, "rise": 1.5, "carry": 3.0, "carry_max": 0.5,
                                       "extrapolate": 2.0, "steps": 40}}


def rate_indices(model):
    """The states and controls of ``model`` that are rates (they scale by tf0 / tf1 on stretching).

    Parameters
    ----------
    model : PointMassModel or RigidBodyModel
        The glider model.

    Returns
    -------
    tuple
        ``(state_indices, control_indices)``.
    """
    if isinstance(model, RigidBodyModel):
        return (3,), (0, 1)          # q; UX = dXcm/dt, UW = dW/dt
    if isinstance(model, PointMassModel):
        return (), (1,)              # U = dWt/dt (alpha is an angle)
    raise TypeError(f"continuation knows the point-mass and rigid-body models, got {type(model).__name__}")


def _interp_columns(s_new, s_old, A):
    return np.stack([np.interp(s_new, s_old, A[:, j]) for j in range(A.shape[1])], axis=1)


#: A rate control within this fraction of its bound's size sits on the bound [-] (a QP's
#: interior-point answer lies within about 1e-10 of it).
ON_BOUND_RTOL = 1e-6


def _held_intervals(result):
    """The intervals of ``result`` over which a bounded rate control sits on its bound.

    A rate on its limit covers a fixed change in a fixed time: stretched with the rest it
    would fall off the bound, and the stretched trajectory would spread that change over an
    arc too long (at 40 cc/s the pump's arc lasts some 30 s whatever tf is).
    """
    prob = result.problem
    U = np.asarray(result.U, float)
    _, controls = rate_indices(prob.model)
    on = np.zeros(U.shape[0], bool)
    for j in controls:
        if j in prob.fixed_controls:
            continue
        for bound in (prob.u_lo[j], prob.u_hi[j]):
            if np.isfinite(bound) and bound != 0.0:
                on |= np.abs(U[:, j] - bound) <= ON_BOUND_RTOL * abs(bound)
    return on[:-1] & on[1:] if U.shape[0] == result.t.size else on


def _time_map(result, tf1, window=None):
    """Old times as a function of the new: the intervals where a rate control sits on its
    bound keep their duration and the others share the change of tf; uniform stretching when
    there are none (or they alone would outlast ``tf1``). With ``window`` = (t1, t2) [s of the
    old time], only the free intervals wholly within it share the change (the rest keep their
    times); a window with none, or one that cannot take up the change, is refused. The rates'
    factor goes from 1 to the stretch's over the first and last intervals of the window, so
    the guess starts with a small defect there, which the solve removes.

    Returns ``(new node times, node factor)``: the old grid's nodes on the new time axis, and
    at each old node the ratio d(old time)/d(new time) by which rates scale there.
    """
    t = np.asarray(result.t, float)
    tf0 = float(t[-1])
    dt = np.diff(t)
    held = _held_intervals(result)
    stretched = ~held
    if window is not None:
        stretched &= (t[:-1] >= window[0]) & (t[1:] <= window[1])
        if not stretched.any():
            raise ValueError(f"window ({window[0]:g}, {window[1]:g}) s holds no whole interval off the rate "
                             f"bounds to stretch")
    t_fixed = float(dt[~stretched].sum())
    free = float(dt[stretched].sum())
    stretch = (tf1 - t_fixed) / free if free > 0.0 else -1.0
    if (window is None and t_fixed == 0.0) or tf1 == tf0 or not stretch > 0.0:
        if window is not None:
            raise ValueError(f"window ({window[0]:g}, {window[1]:g}) s cannot take up the change of tf to {tf1:g} s")
        return t * (tf1 / tf0), np.full(t.size, tf0 / tf1)
    new_dt = np.where(stretched, stretch, 1.0) * dt
    t_new = np.concatenate([[0.0], np.cumsum(new_dt)]) * (tf1 / new_dt.sum())
    kept = np.zeros(t.size, bool)            # a node at an end of a kept interval keeps its rate
    kept[:-1] |= ~stretched
    kept[1:] |= ~stretched
    return t_new, np.where(kept, 1.0, 1.0 / stretch)


def transfer_guess(result, disc, window=None):
    """A solved trajectory moved onto another discretisation, stretched to its tf.

    The arcs where a bounded rate control sits on its bound keep their duration (a pump on
    its rate limit); the rest of the manoeuvre is stretched evenly to make up the new tf.

    Parameters
    ----------
    result : Result
        A solution of the same model (any tf, any grid, any transcription).
    disc : Discretization
        The target discretisation; its problem's fixed controls are imposed on the guess.
    window : tuple of float, optional
        ``(t1, t2)`` [s, the result's time]: only this part of the manoeuvre takes up the change
        of tf, and the rest keeps its times (the climb of a long pump-bounded pull-up, whose
        early part and final recovery do not change with tf).

    Returns
    -------
    tuple of ndarray
        States ``(n_nodes, n_x)`` and control nodes ``(n_unodes, n_u)``.
    """
    prob = disc.problem
    tf1 = float(prob.tf)
    t_old = np.asarray(result.t, float)
    if window is not None:
        try:
            t1, t2 = (float(v) for v in window)
        except (TypeError, ValueError):
            raise TypeError(f"window must be a pair (t1, t2) of times [s], got {window!r}") from None
        if not 0.0 <= t1 < t2 <= t_old[-1]:
            raise ValueError(f"window must satisfy 0 <= t1 < t2 <= {t_old[-1]:g} s (the result's tf), got {window!r}")
        window = (t1, t2)
    t_map, factor = _time_map(result, tf1, window)
    s_nodes = np.interp(disc.t, t_map, t_old)            # old time of each new node
    X = _interp_columns(s_nodes, t_old, np.asarray(result.X, float))
    t_u_old = np.asarray(result.disc.t_u, float)
    U_old = np.asarray(result.U, float)
    if U_old.shape[0] != t_u_old.shape[0]:        # zero-order hold: one value per interval
        t_u_old = 0.5 * (t_old[:-1] + t_old[1:])
    t_u_new = np.asarray(disc.t_u, float)
    if disc.n_unodes != disc.n_nodes:
        t_u_new = 0.5 * (disc.t[:-1] + disc.t[1:])
    s_u = np.interp(t_u_new, t_map, t_old)
    U = _interp_columns(s_u, t_u_old, U_old)
    states, controls = rate_indices(prob.model)
    for i in states:
        X[:, i] *= np.interp(s_nodes, t_old, factor)
    for j in controls:
        U[:, j] *= np.interp(s_u, t_old, factor)
    return _with_problem_ends(X, U, disc)


def _with_problem_ends(X, U, disc):
    """A guess with ``disc``'s problem's end states and fixed controls imposed."""
    prob = disc.problem
    X[0], X[-1] = prob.x0, prob.xf
    for j, value in prob.fixed_controls.items():
        U[:, j] = np.broadcast_to(value, (disc.n_unodes,))
    return X, U


def secant_guess(previous, current, disc):
    """The guess at ``disc``'s tf on the secant through two solutions at other final times.

    Both are moved onto ``disc`` (:func:`transfer_guess`), and the guess goes on from
    ``current`` by the change between them, scaled by the ratio of the tf steps: a first-order
    predictor, where the stretch alone is of order zero.

    Parameters
    ----------
    previous, current : Result
        Solutions of the same model at two different final times (any grids).
    disc : Discretization
        The target discretisation (its problem's fixed controls and end states are imposed).
    """
    tf_a, tf_b, tf = float(previous.problem.tf), float(current.problem.tf), float(disc.problem.tf)
    if tf_a == tf_b:
        raise ValueError(f"secant_guess needs solutions at two different final times, got both at {tf_b:g} s")
    Xa, Ua = transfer_guess(previous, disc)
    Xb, Ub = transfer_guess(current, disc)
    k = (tf - tf_b) / (tf_b - tf_a)
    return _with_problem_ends(Xb + k * (Xb - Xa), Ub + k * (Ub - Ua), disc)


def problem_at_tf(problem, tf, N=None):
    """``problem`` posed over another final time (and optionally another number of intervals).

    Constant fixed controls that are rates (the held pump) scale by problem.tf / tf, so that
    they still cover the same change; a fixed control given as a history is resampled.

    Parameters
    ----------
    problem : OptimalControlProblem
        A point-mass or rigid-body pull-up.
    tf : float
        The new final time [s], > 0.
    N : int, optional
        Intervals (default the problem's); the grid becomes uniform.
    """
    tf = real("tf", tf, 0.0, lo_open=True, unit="s")
    _, rate_controls = rate_indices(problem.model)
    N = problem.N if N is None else int(N)
    fixed = {}
    for j, value in problem.fixed_controls.items():
        v = np.asarray(value, float)
        if v.ndim == 0:
            fixed[j] = float(v) * (problem.tf / tf if j in rate_controls else 1.0)
        else:
            s_old = np.linspace(0.0, 1.0, v.size)
            n_new = N + 1 if v.size == problem.N + 1 else N
            fixed[j] = np.interp(np.linspace(0.0, 1.0, n_new), s_old, v) * (
                problem.tf / tf if j in rate_controls else 1.0)
    changes = {"tf": tf, "N": N, "grid": None, "fixed_controls": fixed,
               "name": f"{problem.name} [continuation at tf={tf:g}]"}
    if problem.u_track is not None:
        changes["u_track"] = None
    return problem.replace(**changes)


def walks_down(problem, tf_from) -> bool:
    """Whether continuation from ``tf_from`` to ``problem.tf`` is a walk down of
    :data:`DESCENT_DEFAULTS` (run on the problem's own grid)."""
    return problem.tf < tf_from and type(problem.model).__name__ in DESCENT_DEFAULTS


def problem_on_own_grid(problem, tf):
    """``problem`` posed over another final time on its own grid, scaled to it
    (:func:`problem_at_tf` otherwise; the walk down of :data:`DESCENT_DEFAULTS` runs on it)."""
    grid = np.asarray(problem.grid, float) * (float(tf) / float(problem.tf))
    return problem_at_tf(problem, tf).replace(grid=grid)


def tf_path(tf_from, tf_to, ratio=1.5):
    """Final times from ``tf_from`` to ``tf_to`` in equal geometric steps no larger than ``ratio``.

    Parameters
    ----------
    tf_from, tf_to : float
        First (already solved, not included) and last (included) final times [s], > 0.
    ratio : float
        Largest ratio of consecutive times, > 1.

    Returns
    -------
    list of float
    """
    tf_from = real("tf_from", tf_from, 0.0, lo_open=True, unit="s")
    tf_to = real("tf_to", tf_to, 0.0, lo_open=True, unit="s")
    ratio = real("ratio", ratio, 1.0, lo_open=True)
    span = abs(math.log(tf_to / tf_from))
    n = max(1, int(math.ceil(span / math.log(ratio) - 1e-9)))
    return [float(tf_from * (tf_to / tf_from) ** (k / n)) for k in range(1, n + 1)]


def continue_in_tf(problem, start, solve_step, final_step, ratio=None, N=None, max_substep=None,
                   progress=None, start_weight=None, penalty_max=1e9):
    """Walk a solution from its tf to ``problem.tf``; return the final solver and the steps.

    Parameters
    ----------
    problem : OptimalControlProblem
        The target problem (its own grid and transcription are used for the last solve).
    start : Result
        A converged solution at another tf (any grid).
    solve_step : callable
        ``solve_step(problem, transcription, guess_fn, penalty=None) -> SCPSolver`` (run) for
        an intermediate step; ``guess_fn(disc)`` builds the guess, and ``penalty`` (the walk
        down of :data:`DESCENT_DEFAULTS`) is the initial L1 weight.
    final_step : callable
        ``final_step(guess_fn, penalty=None) -> SCPSolver`` (run) on the target problem.
    ratio : float, optional
        Largest tf ratio per step (default :data:`CONTINUATION_DEFAULTS`).
    N : int, optional
        Intervals of the intermediate steps.
    max_substep : float, optional
        RK4 substep of the intermediate steps [s].
    progress : callable, optional
        Called with a one-line message after each step.
    start_weight : float, optional
        The largest L1 weight of ``start``'s solve (the walk down carries it to its first step).
    penalty_max : float
        The steps' ``SCPSettings.penalty_max`` (the walk down caps the carried weights below it).

    A model of :data:`DESCENT_DEFAULTS` walks down in steps of its own rule, on the problem's own
    grid: ``ratio`` and ``N`` are then not used.

    Returns
    -------
    tuple
        ``(solver, steps)``; ``solver`` is None when an intermediate step failed (walking down:
        when none converged), and ``steps``
        lists ``{"tf", "N", "status", "cost", "iterations", "time_s"}`` of every step.
    """
    d = CONTINUATION_DEFAULTS
    kind = type(problem.model).__name__
    if walks_down(problem, start.problem.tf):
        return _descend(problem, start, solve_step, final_step, DESCENT_DEFAULTS[kind],
                        d["max_substep"][kind] if max_substep is None else max_substep, progress, start_weight,
                        penalty_max)
    if ratio is None:
        ratio = d["ratio"][kind] if isinstance(d["ratio"], dict) else d["ratio"]
    N = d["N"] if N is None else N
    if max_substep is None:
        max_substep = d["max_substep"][kind]
    steps = []
    current = start
    path = tf_path(start.problem.tf, problem.tf, ratio)
    if not d["coarse_last"]:
        path = path[:-1]
    for tf in path:
        t0 = time.perf_counter()
        step_problem = problem_at_tf(problem, tf, N=N)
        solver = solve_step(step_problem, MultipleShooting(max_substep=max_substep),
                            lambda disc, cur=current: transfer_guess(cur, disc))
        steps.append(_step_record(solver, tf, N, t0))
        _announce(progress, steps[-1], "{:.4g}")
        if solver.status is not Status.CONVERGED:
            return None, steps
        current = solver.result("continuation")
    t0 = time.perf_counter()
    solver = final_step(lambda disc, cur=current: transfer_guess(cur, disc))
    steps.append(_step_record(solver, problem.tf, problem.N, t0))
    _announce(progress, steps[-1], "{:.4g}", " (final grid)")
    return solver, steps


def _announce(progress, step, tf_format, where=""):
    """One step's line to ``progress`` (when given), its tf in ``tf_format``."""
    if progress is not None:
        progress(f"continuation tf = {tf_format.format(step['tf'])} s{where}: {step['status']}, "
                 f"cost {step['cost']:.6g}, {step['iterations']} iterations")


def _step_record(solver, tf, N, t0):
    return {"tf": float(tf), "N": int(N), "status": solver.status.value, "cost": float(solver.cost.value(solver.z)),
            "iterations": solver.counters.iterations, "time_s": time.perf_counter() - t0}


def _descend(problem, start, solve_step, final_step, rule, max_substep, progress, start_weight, penalty_max):
    """:func:`continue_in_tf` down towards the shortest tf, in steps sized by ``rule`` (an
    entry of :data:`DESCENT_DEFAULTS`), on the problem's own grid scaled to each tf, down to
    the target tf itself; then the target problem from there. The steps integrate with
    ``max_substep``: the caller's own, as :func:`solve_pullup` passes it (near the shortest tf
    the optimum is that sensitive to the integration: at 28.5 s the cost is 5.87 with 0.25 s
    substeps and 12.15 with 0.1 s). A coarser grid's shortest tf is longer (the rigid body's on
    N = 50 about 30.4 s, where IPOPT converges on N = 100 at 29 s), so it cannot lead the way.
    When the steps cannot reach the target tf, the target problem is solved from the last one
    that converged. ``penalty_max`` is the steps' settings' (the carried weights stay below it)."""
    steps = []
    previous, current = None, start
    fraction = rule["first"]
    target = float(problem.tf)

    def guess_from(prev, cur):
        def guess(disc):
            tf_b = float(cur.problem.tf)
            if prev is not None and float(disc.problem.tf) != tf_b:
                k = (float(disc.problem.tf) - tf_b) / (tf_b - float(prev.problem.tf))
                if abs(k) <= rule["extrapolate"]:
                    X, U = secant_guess(prev, cur, disc)
                    if np.all(disc.problem.model.in_domain(X)):
                        return X, U
            return transfer_guess(cur, disc)
        return guess

    def carried(solver_weights):
        return min(rule["carry"] * float(np.max(solver_weights)), rule["carry_max"] * penalty_max)

    weight = None if start_weight is None else carried(start_weight)
    while float(current.problem.tf) > target * (1.0 + 1e-9) and len(steps) < rule["steps"]:
        tf = max(target, float(current.problem.tf) * (1.0 - fraction))
        t0 = time.perf_counter()
        solver = solve_step(problem_on_own_grid(problem, tf), MultipleShooting(max_substep=max_substep),
                            guess_from(previous, current), penalty=weight)
        steps.append(_step_record(solver, tf, problem.N, t0))
        _announce(progress, steps[-1], "{:.5g}")
        if solver.status is not Status.CONVERGED:
            fraction *= 0.5
            if fraction < rule["least"]:
                break
            continue
        iterations = solver.counters.iterations
        if iterations <= rule["quick"]:
            fraction = min(rule["largest"], fraction * rule["grow"])
        elif iterations > rule["slow"]:
            fraction *= 0.5
        cost_before, cost = float(current.cost), float(solver.cost.value(solver.z))
        if cost > cost_before > 0.0:
            per_second = math.log(cost / cost_before) / (float(current.problem.tf) - tf)
            fraction = min(fraction, math.log(rule["rise"]) / per_second / tf)
        fraction = max(fraction, rule["least"])
        previous, current = current, solver.result("continuation")
        weight = carried(solver.qp.weights)
    if current is start:
        return None, steps
    t0 = time.perf_counter()
    solver = final_step(guess_from(previous, current), penalty=weight)
    steps.append(_step_record(solver, target, problem.N, t0))
    _announce(progress, steps[-1], "{:.5g}", " (final grid)")
    return solver, steps
