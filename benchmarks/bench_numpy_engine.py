"""The numpy engine (no numba, no scipy): the condensed QP method against OSQP on the same pull-ups.

    python benchmarks/bench_numpy_engine.py [--repeats 5]

With the compiled kernels switched off, as the one-shot commands run, each case is solved by
``solve_pullup`` with ``solver="condensed"`` and with ``solver="osqp"`` in one process (a first
solve of each is left out: imports and pattern set-up). Prints the median wall times, their
ratio, the QPs the condensed method solved itself, and the difference of the optima's costs,
which must be round-off. Set ``OPENBLAS_NUM_THREADS=1`` as the command line does.
"""
import argparse
import math
import os
import time

import numpy as np

from glidermpc import report_problem, solve_pullup
from glidermpc.glider.units import U_from_pump_rate_ccps
from glidermpc.ocp import kernels
from glidermpc.ocp.qp.condensed import CondensedBackend

from _args import count

CASES = {
    "report (tf 30 s, N 100)": lambda: report_problem(),
    "tf 60 s": lambda: report_problem(tf=60.0),
    "tf 120 s": lambda: report_problem(tf=120.0),
    "R_alpha 1": lambda: report_problem(r_alpha=1.0),
    "R_alpha 1, |alpha| <= 5 deg": lambda: report_problem(r_alpha=1.0, alpha_max=math.radians(5.0)),
    "40 cc/s pump, tf 60 s": lambda: report_problem(tf=60.0, pump_max=U_from_pump_rate_ccps(40.0)),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=count(), default=5, help="timed solves per case and method")
    args = ap.parse_args()
    kernels.use_compiled(False)
    solve_pullup(report_problem(), solver="condensed")
    solve_pullup(report_problem(), solver="osqp")
    print(f"load {os.getloadavg()[0]:.2f}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"{'case':30s} {'condensed ms':>12s} {'osqp ms':>9s} {'ratio':>6s} {'QPs condensed':>14s}  cost difference")
    for name, make in CASES.items():
        problem = make()
        times, costs, taken = {}, {}, 0
        for solver in ("condensed", "osqp"):
            runs = []
            for _ in range(args.repeats):
                backend = CondensedBackend() if solver == "condensed" else solver
                t0 = time.perf_counter()
                r = solve_pullup(problem, solver=backend)
                runs.append(time.perf_counter() - t0)
                if solver == "condensed":
                    taken = backend.condensed_solves
            times[solver] = 1e3 * float(np.median(runs))
            costs[solver] = (r.status.value, r.cost)
        d = costs["condensed"][1] - costs["osqp"][1]
        print(f"{name:30s} {times['condensed']:12.1f} {times['osqp']:9.1f} {times['condensed'] / times['osqp']:6.2f} "
              f"{taken:14d}  {d:+.1e} ({costs['condensed'][0]} / {costs['osqp'][0]}, J = {costs['osqp'][1]:.10g})")


if __name__ == "__main__":
    main()
