"""The SCP's QP methods on the same pull-ups: the banded interior-point method against OSQP.

    python benchmarks/bench_qp_methods.py [--repeats 3]

Each case is solved by ``solve_pullup`` with ``solver="ipm"`` and with ``solver="osqp"`` in the
same process (the first solve of each is left out: numba's cache load, OSQP's import); the
table gives the median wall time of each, their ratio, and the difference of the optima's costs,
which must be round-off.
"""
import argparse
import os
import time

import numpy as np

from glidermpc import report_problem, rigid_body_problem, solve_pullup

from _args import count

CASES = {
    "report (tf 30 s, N 100)": lambda: report_problem(),
    "tf 60 s": lambda: report_problem(tf=60.0),
    "tf 120 s": lambda: report_problem(tf=120.0),
    "N 200": lambda: report_problem(N=200),
    "rigid body (tf 60 s)": lambda: rigid_body_problem(),
    "rigid body, free pump, rate limits": lambda: rigid_body_problem(free_pump=True, xcm_rate_max=7e-4,
                                                                    pump_rate_max=0.4),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=count(), default=3, help="timed solves per case and method")
    args = ap.parse_args()
    solve_pullup(report_problem(), solver="ipm")
    solve_pullup(report_problem(), solver="osqp")
    print(f"load {os.getloadavg()[0]:.2f}")
    print(f"{'case':38s} {'ipm ms':>9s} {'osqp ms':>9s} {'ratio':>6s}  cost difference")
    for name, make in CASES.items():
        problem = make()
        times, costs = {}, {}
        for solver in ("ipm", "osqp"):
            runs = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                result = solve_pullup(problem, solver=solver)
                runs.append(time.perf_counter() - t0)
            times[solver], costs[solver] = 1e3 * float(np.median(runs)), (str(result.status), result.cost)
        d = costs["ipm"][1] - costs["osqp"][1]
        print(f"{name:38s} {times['ipm']:9.1f} {times['osqp']:9.1f} {times['ipm'] / times['osqp']:6.2f}  "
              f"{d:+.1e} ({costs['ipm'][0]} / {costs['osqp'][0]}, J = {costs['osqp'][1]:.10g})")


if __name__ == "__main__":
    main()
