"""The default strategy over tf: cost, time and the starts it took (issue #15).

    python benchmarks/bench_long_manoeuvres.py [--pump-max-ccps 40] [--tf 30 60 90 120 200 300] [--multistart]
        [--every-start] [--hold-bounds] [--rigid-body]

The 3-state pull-up at each tf, solved by ``solve_pullup`` with its defaults after one warm-up
solve; with ``--pump-max-ccps`` the pump rate is bounded (the shortest feasible tf with 40 cc/s
is 30.77 s, with 20 cc/s 61.54 s: continuation then anchors just above that bound). Prints
the status, cost, wall time, the strategy and each start's iterations (a continuation's: every
step's, anchor first; the pump-timing search's: its timings', then its stretched and fine
solves'), and the fly-out's largest terminal error. ``--multistart`` also solves each case with
``strategy="multistart"`` (8 starts, 9 under a pump bound) and prints the default's cost over
its. ``--every-start`` runs each of multistart's starts alone, to its own end, and prints the
default's cost over the cheapest that converged: the evidence that the default's trial budgets
and its rule for giving up a running start lose no branch those starts can reach.
"""
import argparse
import math
import os
import time

from glidermpc import report_problem, solve_pullup
from glidermpc.commands._args import PUMP_RANGE_CCPS, _tf_type, number
from glidermpc.commands.pullup import _print_bounds_held
from glidermpc.glider.pullup import HOLD_BOUNDS_TOLERANCE, STRATEGIES, check_strategy
from glidermpc.glider.units import U_from_pump_rate_ccps



#: The flags' types: a bad value is a one-line error naming the flag, as on the CLI.
PUMP_CCPS = number("--pump-max-ccps", *PUMP_RANGE_CCPS, lo_open=True, unit="cc/s")
TF_S = _tf_type()

def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pump-max-ccps", type=PUMP_CCPS, default=None, help="bound on |pump rate| [cc/s]")
    ap.add_argument("--tf", type=TF_S, nargs="+", default=[30, 60, 90, 120, 200, 300], help="final times [s]")
    ap.add_argument("--multistart", action="store_true", help="compare each cost with multistart's")
    ap.add_argument("--every-start", action="store_true",
                    help="compare each cost with the cheapest of multistart's starts, each run alone to its end")
    ap.add_argument("--hold-bounds", action="store_true",
                    help="hold the state bounds between the nodes too (solve_pullup's hold_bounds=); prints the "
                         "refined grid's size and the cost with the bounds at the nodes only")
    ap.add_argument("--rigid-body", action="store_true",
                    help="the rigid body instead (its pump freed under --pump-max-ccps); prints its peak |alpha|")
    args = ap.parse_args()
    if args.rigid_body and (args.multistart or args.every_start):
        ap.error("--rigid-body runs the default strategy only (no --multistart, --every-start)")
    if args.rigid_body:
        from glidermpc.glider.rigid_pullup import rigid_body_problem
        from glidermpc.glider.units import UW_from_pump_rate_ccps

        bound = None if args.pump_max_ccps is None else float(UW_from_pump_rate_ccps(args.pump_max_ccps))

        def problem_at(tf):
            return rigid_body_problem(tf=tf, free_pump=bound is not None, pump_rate_max=bound)
    else:
        pump = None if args.pump_max_ccps is None else U_from_pump_rate_ccps(args.pump_max_ccps)

        def problem_at(tf):
            return report_problem(tf=tf, pump_max=pump)
    solve_pullup(problem_at(61.0))     # the warm-up compiles the bounded paths too
    for tf in args.tf:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        r = solve_pullup(problem_at(tf), hold_bounds=HOLD_BOUNDS_TOLERANCE if args.hold_bounds else None)
        elapsed = time.perf_counter() - t0
        err = max(abs(v) / s for v, s in zip(r.flyout["target_error"].values(), r.model.x_scale))
        alpha = f"  peak |alpha| {math.degrees(float(abs(r.X[:, 1]).max())):.3f} deg" if args.rigid_body else ""
        starts = ", ".join(f"{a.start} {a.status} {a.iterations} it" +
                           (f" [steps {'+'.join(str(st['iterations']) for st in a.steps)}]" if a.steps else "")
                           for a in r.attempts)
        print(f"tf {tf:6.2f} s  {r.status}  J {r.cost:.8g}  {elapsed:5.2f} s  load {load:.2f}  "
              f"strategy {r.strategy} ({starts})  fly-out max scaled error {err:.1e}{alpha}", flush=True)
        if "bounds_between_nodes" in r.counters:
            _print_bounds_held(r)          # the command line's own line
        if args.multistart:
            t0 = time.perf_counter()
            m = solve_pullup(problem_at(tf), strategy="multistart", fly_out=False)
            print(f"           multistart {m.status}  J {m.cost:.7f}  {time.perf_counter() - t0:5.2f} s  "
                  f"strategy {m.strategy}  default / multistart {r.cost / m.cost:.7f}", flush=True)
        if args.every_start:
            alone = {}
            problem = problem_at(tf)
            for name in STRATEGIES["multistart"]:
                try:
                    check_strategy(problem, name)
                except ValueError:
                    continue                  # a pump-timing search needs a bounded pump
                t0 = time.perf_counter()
                a = solve_pullup(problem, strategy=name, fly_out=False)
                alone[name] = (a.status, a.cost, time.perf_counter() - t0)
            conv = {n: v for n, v in alone.items() if v[0] == "converged"}
            cheapest = min(conv, key=lambda n: conv[n][1]) if conv else None
            print("           alone: " + ", ".join(f"{n} {v[0]} {v[1]:.7f} {v[2]:.2f} s" for n, v in alone.items()))
            if cheapest is not None:
                print(f"           cheapest alone {conv[cheapest][1]:.7f} ({cheapest})  "
                      f"default / cheapest alone {r.cost / conv[cheapest][1]:.7f}", flush=True)


if __name__ == "__main__":
    main()
