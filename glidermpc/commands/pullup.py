"""``glidermpc pullup``: the optimal open-loop pull-up by SCP."""
from __future__ import annotations

import math
import sys

from glidermpc.commands._args import (TF_MAX_S, add_point_mass_problem_flags, add_rigid_body_problem_flags,
                                      flag_range, number, problem_from_args)

__all__ = ["register", "run", "SLOCUM_PUMP_CCPS", "SLOCUM_XCM_RATE_MMPS"]

#: A Slocum shallow pump's rate [cc/s]: measured about 39 median, 47 at most on a 100 m pump
#: (docs/sources.md#pump); a schedule faster than this cannot be flown by one.
SLOCUM_PUMP_CCPS = 40.0
#: A Slocum battery's speed as a rate of Xcm [mm/s]: 9 kg of 50 kg at 3.8 mm/s (docs/sources.md#battery).
SLOCUM_XCM_RATE_MMPS = 0.69

def register(sub):
    """Add the ``pullup`` parser to the argparse subparsers ``sub``."""
    pu = sub.add_parser("pullup", help="the optimal open-loop pull-up by SCP")
    add_point_mass_problem_flags(pu)
    add_rigid_body_problem_flags(pu)
    pu.add_argument("--interpolation", choices=("foh", "zoh"), default="foh", help="control hold (default foh)")
    pu.add_argument("--strategy", default="auto",
                    help="initial guess: auto (default), multistart, straight, and each model's named shapes "
                         "(glidermpc.glider.pullup.STRATEGIES, RIGID_STRATEGIES); checked before the solve")
    pu.add_argument("--multistart", action="store_true",
                    help="try every initial guess and keep the cheapest converged (= --strategy multistart): "
                         "each start gets 40 iterations, and goes on only while its cost is within 3 %% of the "
                         "best converged one's; prints every start's status, cost and iterations and the distinct "
                         "branches found (--json: 'attempts' and counters.branches)")
    acc = number("--accuracy", 1e-8, 0.1, hi_open=True, why="a relative tolerance")
    pu.add_argument("--accuracy", type=acc, default=None, metavar="TOL",
                    help=f"relative accuracy asked of the schedule (solve_pullup's accuracy=TOL): the grid is "
                         f"refined where its error is largest until cost and states agree with the next finer "
                         f"grid's to TOL; {flag_range(acc)}")
    pu.add_argument("--hold-bounds", action="store_true",
                    help="hold the state bounds (the speed floor) between the nodes too, not only at them: the "
                         "grid is refined where the path passes one, until it does by no more than 1e-4 of the "
                         "state's typical magnitude (0.05 mm/s of speed; solve_pullup's hold_bounds=)")
    pu.add_argument("--shortest-tf", action="store_true",
                    help="actuator sizing: the shortest tf that converges under the actuator bounds, which it "
                         "needs (--pump-max-ccps; for the rigid body also --xcm-rate-max-mmps). The search "
                         f"starts at the rate-limit bound and grows its upper end from --tf (or the default) "
                         f"by doubling up to {TF_MAX_S:g} s")
    tol = number("--tf-tol", 0.0, 60.0, lo_open=True, unit="s")
    pu.add_argument("--tf-tol", type=tol, default=0.25,
                    help=f"with --shortest-tf: width of the final bracket [s] (default 0.25); {flag_range(tol)}")
    pu.add_argument("--keep-failed", action="store_true",
                    help="write --json/--csv/--plot even when the solve is infeasible or not converged "
                         "(marked so in each file); by default they are written for a converged schedule only")
    pu.add_argument("--verbose", action="store_true", help="print the SCP iteration table")
    pu.add_argument("--json", metavar="PATH", help="write the schedule as JSON (SI, with a units map)")
    pu.add_argument("--csv", metavar="PATH", help="write the schedule as CSV (units in column names)")
    pu.add_argument("--plot", metavar="PATH", help="write the report-style figure (PNG)")
    pu.set_defaults(run=run)


def _strategy(args, rigid):
    from glidermpc.glider.pullup import RIGID_STRATEGIES, STRATEGIES

    strategy = args.strategy
    if args.multistart:
        if strategy not in ("auto", "multistart"):
            raise ValueError(f"--multistart and --strategy {strategy} exclude each other")
        strategy = "multistart"
    table = RIGID_STRATEGIES if rigid else STRATEGIES
    if strategy not in table:
        raise ValueError(f"--strategy must be one of {', '.join(sorted(table))} for --model {args.model}, "
                         f"got {strategy!r}")
    return strategy


def _check_accuracy_supported(solve_pullup):
    import inspect

    params = inspect.signature(solve_pullup).parameters
    if "accuracy" not in params and not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        raise ValueError("--accuracy needs a glidermpc whose solve_pullup takes accuracy= (not this version); "
                         "leave --accuracy out")


def _needed_bounds(args):
    """The actuator-bound flags --shortest-tf needs that were not given."""
    rigid = args.model == "rigid-body"
    missing = []
    if not args.pump_max_ccps:
        missing.append(f"--pump-max-ccps (a Slocum shallow pump: {SLOCUM_PUMP_CCPS:g})")
    if rigid and not args.xcm_rate_max_mmps:
        missing.append(f"--xcm-rate-max-mmps (a Slocum battery: {SLOCUM_XCM_RATE_MMPS:g})")
    return missing


def run(args) -> int:
    """Solve, print the summary, write the files; exit code (0 converged, 1 not, 2 bad input, 130 interrupted).

    ``args`` holds the parsed flags.
    """
    rigid = args.model == "rigid-body"
    if args.shortest_tf:
        missing = _needed_bounds(args)
        if missing:
            raise ValueError("--shortest-tf needs the actuators' limits (without them the shortest time is as "
                             f"short as an unbounded pump makes it): give {' and '.join(missing)}")
    elif args.tf_tol != 0.25:
        raise ValueError("--tf-tol applies only with --shortest-tf")
    problem = problem_from_args(args) if not args.shortest_tf else None

    from glidermpc.ocp.shooting import MultipleShooting
    from glidermpc.glider.pullup import default_settings, solve_pullup

    strategy = _strategy(args, rigid)
    options = dict(strategy=strategy, solver=args.solver, transcription=MultipleShooting(args.interpolation))
    if args.accuracy is not None:
        _check_accuracy_supported(solve_pullup)
        options["accuracy"] = args.accuracy
    if args.hold_bounds:
        from glidermpc.glider.pullup import HOLD_BOUNDS_TOLERANCE

        options["hold_bounds"] = HOLD_BOUNDS_TOLERANCE
    if args.shortest_tf:
        found = _shortest_tf(args, options)
        if found is None:
            return 1
        problem, sched = found
    else:
        options["settings"] = default_settings(problem, verbose=args.verbose)
        sched = solve_pullup(problem, **options)
    if sched.status == "interrupted":
        raise KeyboardInterrupt
    status = str(sched.status)
    message = sched.message
    if message.lower().startswith(status.lower() + ":"):      # "infeasible: infeasible: ..." -> once
        message = message[len(status) + 1:].strip()
    print(f"status      {status}: {message}")
    _print_cost(sched, rigid)
    print(f"iterations  {sched.iterations}   time {sched.solve_time_s * 1e3:.0f} ms   guess {sched.strategy}")
    if "bounds_between_nodes" in sched.counters:
        _print_bounds_held(sched)
    if "accuracy" in sched.counters:
        _print_accuracy(sched)
    _print_attempts(sched)
    ok = status == "converged"
    if rigid:
        _summary_rigid(sched, ok)
    else:
        _summary_point_mass(sched, bounded=bool(args.pump_max_ccps) or not ok)
    if ok or args.keep_failed:
        _write_outputs(args, problem, sched, ok, message)
    elif args.json or args.csv or args.plot:
        asked = ", ".join(f for f, v in (("--json", args.json), ("--csv", args.csv), ("--plot", args.plot)) if v)
        print(f"glidermpc pullup: not written ({status}): {asked}; "
              f"--keep-failed writes them, marked {status}", file=sys.stderr)
    if status == "infeasible":
        v = sched.violation or {}
        hint = ""
        if not args.shortest_tf and (args.pump_max_ccps or getattr(args, "xcm_rate_max_mmps", None)):
            hint = "; the bounds may need a longer manoeuvre: try --shortest-tf (or a longer --tf)"
        print(f"glidermpc pullup: infeasible: cannot reach the final state; least violation "
              f"{v.get('value', float('nan')):.3g} {v.get('unit', '')} in {v.get('state', '?')} "
              f"at t = {v.get('t', float('nan')):.3g} s{hint}", file=sys.stderr)
        return 1
    if not ok:
        h = problem.tf / problem.N
        grid = (f"its intervals are {h:.3g} s long: give more --intervals (or --accuracy)" if h > 1.0
                else "try --multistart or more --intervals")
        print(f"glidermpc pullup: not converged ({status}): {message}; {grid}", file=sys.stderr)
        return 1
    return 0


def _shortest_tf(args, options):
    """Find the shortest tf; returns (problem, schedule) or None (reported) when even TF_MAX_S fails."""
    import argparse

    from glidermpc.glider.pullup import default_settings, rate_limit_time, shortest_feasible_tf

    def at(tf):
        return problem_from_args(argparse.Namespace(**{**vars(args), "tf": tf}))

    probe = at(TF_MAX_S)
    options = dict(options, settings=default_settings(probe, verbose=args.verbose))
    bound = rate_limit_time(probe)
    hi = args.tf if args.tf is not None and args.tf > bound + args.tf_tol else None
    print(f"  the rate-limit bound is {bound:.3f} s: the search starts above it and grows up to {TF_MAX_S:g} s")
    found = shortest_feasible_tf(at, hi, tf_lo=max(bound, args.tf_tol), tol=args.tf_tol, tf_max=TF_MAX_S,
                                 progress=lambda m: print(f"  {m}"), **options)
    if not found.success:
        print(f"glidermpc pullup: --shortest-tf: even tf = {TF_MAX_S:g} s (the search's limit) does not converge "
              f"under these bounds: relax them", file=sys.stderr)
        return None
    if found.outcome == "at_rate_limit":
        note = " (an actuator runs flat out: the rate-limit bound)"
    else:
        below = [str(tr["status"]) for tr in found.trials if tr["tf"] < found.tf]
        kinds = ", ".join(f"{below.count(k)} {k}" for k in sorted(set(below)))
        note = f" (bracket {found.bracket[0]:.3f}..{found.bracket[1]:.3f} s; shorter trials: {kinds})"
    print(f"shortest converged tf {found.tf:.3f} s{note}")
    return at(found.tf), found.schedule


def _print_attempts(sched):
    """The starts tried and where each ended, when there was more than one (how the branch was chosen)."""
    attempts = list(sched.attempts)
    if len(attempts) < 2:
        return
    found = sched.counters.get("branches", [])
    conv = sum(1 for a in attempts if str(a["status"]) == "converged")
    print(f"starts      {len(attempts)} tried, {conv} converged on {len(found)} branch"
          f"{'es' if len(found) != 1 else ''}; kept {sched.strategy}"
          + (" (the cheapest converged)" if conv > 1 else ""))
    print(f"  {'start':<16} {'status':<15} {'cost':>12} {'iterations':>10} {'time s':>7}  branch")
    for a in attempts:
        branch = a.get("branch")
        if branch is not None:
            note = f"{branch + 1}" + (" (kept)" if a["shape"] == sched.strategy else "")
        elif a.get("stopped_early"):
            note = "- (stopped, below)"
        elif str(a["status"]) == "guess_failed":
            note = f"- ({a.get('message', '')})"
        else:
            note = "-"
        cost = a["cost"]
        cost_text = f"{cost:12.6g}" if math.isfinite(cost) else f"{'-':>12}"
        print(f"  {a['shape']:<16} {str(a['status']):<15} {cost_text} {a['iterations']:>10d} "
              f"{a.get('time_s', float('nan')):7.2f}  {note}")
    for a in attempts:
        if a.get("stopped_early"):
            print(f"  {a['shape']:<16} {a.get('message', 'stopped early')}")
    if len(found) > 1:
        print("branches    " + "; ".join(f"{k + 1}: J = {b['cost']:.6g} ({', '.join(b['starts'])})"
                                       for k, b in enumerate(found)))


def _print_bounds_held(sched):
    """Whether ``--hold-bounds`` refined the grid, to how many intervals, and what it cost."""
    c = sched.counters["bounds_between_nodes"]
    if "held" not in c:
        if "note" in c:
            print(f"bounds      between the nodes: {c['note']}")
        else:
            print(f"bounds      held between the nodes within {c['tolerance']:g} (scaled) on the grid as it is "
                  f"(largest excess {c['excess'][0]:.1e})")
        return
    print(f"bounds      {'held' if c['held'] else 'NOT held'} between the nodes within {c['tolerance']:g} "
          f"(scaled): grid N = {c['N'][0]} -> {c['N'][-1]}, largest excess {c['excess'][0]:.1e} -> "
          f"{c['excess'][-1]:.1e}; cost {c['cost_at_nodes_only']:.7g} with the bounds at the nodes only"
          + (f" ({c['note']})" if "note" in c else ""))


def _print_accuracy(sched):
    """Whether the refined grid met ``--accuracy``, on how many intervals, and what it measured."""
    c = sched.counters
    last = c["refinement"][-1]
    if c["accuracy_met"]:
        print(f"accuracy    {c['accuracy']:g} met on N = {sched.problem.N}: cost change {last['cost_change_rel']:.1e}, "
              f"states {last['state_change_scaled']:.1e} (scaled) against the grid before")
    else:
        print(f"accuracy    {c['accuracy_note']}")


def _print_cost(sched, rigid):
    if sched.cost_fixed and rigid:
        print(f"cost        {sched.cost:.6g}   (the battery's; the held pump adds a constant "
              f"{sched.cost_fixed:.6g} that no schedule can change)")
    elif sched.cost_fixed:
        print(f"cost        {sched.cost:.6g}   (of which {sched.cost_fixed:.6g} from the held pump, a constant)")
    else:
        print(f"cost        {sched.cost:.6g}")


def _write_outputs(args, problem, sched, ok, message):
    from glidermpc.files import atomic_write_text

    mark = None if ok else f"{str(sched.status).upper()}: {message} -- not a flyable schedule"
    if args.json:
        import json

        d = sched.to_dict()
        d["flyable"] = ok
        if mark:
            d["warning"] = mark
        atomic_write_text(args.json, json.dumps(_json_safe(d), indent=1))
    if args.csv:
        from glidermpc.glider.export import csv_text

        atomic_write_text(args.csv, csv_text(sched.table(), comment=mark))
    if args.plot:
        if args.model == "rigid-body":
            from glidermpc.plots import plot_rigid_pullups

            plot_rigid_pullups(args.plot, [(problem.name, sched)])
        else:
            from glidermpc.plots import plot_pullups

            plot_pullups(args.plot, [(problem.name, sched)])


def _json_safe(obj):
    """Non-finite floats as null (strict JSON), StrEnums as their values."""
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, str):
        return str(obj)
    try:
        import numpy as np

        if isinstance(obj, np.ndarray):
            return _json_safe(obj.tolist())
        if isinstance(obj, np.generic):
            return _json_safe(obj.item())
    except ImportError:                                  # pragma: no cover
        pass
    return obj


def _flyout_label(sched) -> str:
    """``fly-out (<integrator>, rtol <tol>)`` as the result's fly-out records it."""
    method = sched.flyout.get("method", "adaptive").split(" (")[0]
    return f"fly-out ({method}, rtol {sched.flyout.get('rtol', 1e-10):g})"


#: A speed below the floor by more than this is reported [m/s] (0.01 mm/s; an --accuracy grid's
#: dips are about 1e-5 m/s).
BETWEEN_NODES_REPORTED = 1e-5


def _summary_point_mass(sched, bounded):
    from glidermpc.glider.units import pump_rate_ccps_from_U

    X = sched.X
    u = sched.control_at(sched.t)
    err = sched.flyout.get("target_error", {})
    peak_pump = float(abs(pump_rate_ccps_from_U(u[:, 1])).max())
    print(f"peak |alpha| {math.degrees(abs(u[:, 0]).max()):.3f} deg   peak |pump| "
          f"{peak_pump:.1f} cc/s   V {X[:, 0].min():.3f}..{X[:, 0].max():.3f} m/s")
    _pump_note(peak_pump, bounded)
    floor = sched.flyout.get("between_nodes", {}).get("V")
    if floor and floor["bound"] == "lower" and floor["excess"] > BETWEEN_NODES_REPORTED:
        held = X[1:-1, 0].min() >= floor["limit"] - BETWEEN_NODES_REPORTED if len(X) > 2 else True
        print(f"speed floor {floor['limit']:.3f} m/s {'holds at the nodes; between them' if held else 'is passed:'} "
              f"V falls to {floor['extreme']:.4f} m/s at t = {floor['t']:.1f} s "
              f"({floor['excess'] * 1e3:.2f} mm/s below)")
    if err:
        print(f"{_flyout_label(sched)} error at tf: V {err['V']:+.2e} m/s, "
              f"gamma {math.degrees(err['gamma']):+.2e} deg, Wt {err['Wt']:+.2e} m/s^2")


def _summary_rigid(sched, ok=True):
    from glidermpc.glider.units import pump_rate_ccps_from_UW

    X = sched.X
    u = sched.control_at(sched.t)
    p = sched.model.params
    err = sched.flyout.get("target_error", {})
    peak_xcm_rate = float(abs(u[:, 0]).max()) * 1e3
    print(f"peak |alpha| {math.degrees(abs(X[:, 1]).max()):.3f} deg   peak |Xcm rate| "
          f"{peak_xcm_rate:.3f} mm/s   Xcm {X[:, 5].min() * 1e3:.2f}..{X[:, 5].max() * 1e3:.2f} mm")
    peak_pump = float(abs(pump_rate_ccps_from_UW(u[:, 1], p)).max())
    print(f"peak |pump| {peak_pump:.1f} cc/s   "
          f"V {X[:, 0].min():.3f}..{X[:, 0].max():.3f} m/s")
    _pump_note(peak_pump, bounded=bool(sched.problem.u_hi[1] < math.inf) or not ok)
    if peak_xcm_rate > SLOCUM_XCM_RATE_MMPS * 1.001 and sched.problem.u_hi[0] == math.inf and ok:
        print(f"note        the peak Xcm rate is beyond a Slocum battery's (about {SLOCUM_XCM_RATE_MMPS:g} mm/s): "
              f"add --xcm-rate-max-mmps {SLOCUM_XCM_RATE_MMPS:g} --pump-max-ccps {SLOCUM_PUMP_CCPS:g} --shortest-tf "
              f"to find the shortest tf it can fly")
    if err:
        print(f"{_flyout_label(sched)} error at tf: V {err['V']:+.2e} m/s, "
              f"alpha {math.degrees(err['alpha']):+.2e} deg, theta {math.degrees(err['theta']):+.2e} deg, "
              f"q {math.degrees(err['q']):+.2e} deg/s, W {err['W']:+.2e} N, Xcm {err['Xcm'] * 1e3:+.2e} mm")


def _pump_note(peak_pump_ccps, bounded=False):
    if peak_pump_ccps > SLOCUM_PUMP_CCPS * 1.001 and not bounded:
        print(f"note        the peak pump rate is beyond a Slocum shallow pump (about {SLOCUM_PUMP_CCPS:g} cc/s): "
              f"add --pump-max-ccps {SLOCUM_PUMP_CCPS:g} --shortest-tf to find the shortest tf it can fly")
