"""An independent look for cheaper branches under a bounded pump (issue #15): a scan of the
pump arc's timing.

    python benchmarks/bench_branch_scan.py [--pump-max-ccps 40] [--tf 120 300] [--starts 9]

For each tf, the default strategy's cost beside the cheapest of ``--starts`` bang-bang pump
starts (``glidermpc.glider.guesses.pump_arc_guess``, the pump flat out from an evenly spaced
start time), each solved on a grid four times coarser and then on the problem's grid, as the
default treats its straight line. The scan shares none of the default's starts: a cost below the
default's would be a branch the default misses.
"""
import argparse
import os
import time

import numpy as np

from _args import count
from glidermpc import report_problem, solve_pullup
from glidermpc.commands._args import PUMP_RANGE_CCPS, _tf_type, number
from glidermpc.glider.continuation import transfer_guess
from glidermpc.glider.guesses import pump_arc_guess
from glidermpc.glider.pullup import rate_limit_time
from glidermpc.glider.units import U_from_pump_rate_ccps
from glidermpc.ocp.shooting import MultipleShooting



#: The flags' types: a bad value is a one-line error naming the flag, as on the CLI.
PUMP_CCPS = number("--pump-max-ccps", *PUMP_RANGE_CCPS, lo_open=True, unit="cc/s")
TF_S = _tf_type()

def scan(problem, starts):
    """The pump-arc starts' results (start time [s], status, cost), each coarse grid first."""
    arc = rate_limit_time(problem)
    coarse = report_problem(tf=problem.tf, N=problem.N // 4, pump_max=problem.u_hi[1])
    coarse_tr = MultipleShooting(max_substep=2.0)
    fine_disc = MultipleShooting().discretize(problem)
    out = []
    for start in np.linspace(0.0, problem.tf - arc, starts):
        g = pump_arc_guess(coarse_tr.discretize(coarse), float(start))
        c = solve_pullup(coarse, guess=g, transcription=coarse_tr, fly_out=False)
        f = solve_pullup(problem, guess=transfer_guess(c, fine_disc), fly_out=False)
        out.append((float(start), str(f.status), float(f.cost)))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pump-max-ccps", type=PUMP_CCPS, default=40.0, help="bound on |pump rate| [cc/s]")
    ap.add_argument("--tf", type=TF_S, nargs="+", default=[120.0, 300.0], help="final times [s]")
    ap.add_argument("--starts", type=count(2), default=9, help="pump start times scanned (at least 2)")
    args = ap.parse_args()
    pump = U_from_pump_rate_ccps(args.pump_max_ccps)
    for tf in args.tf:
        problem = report_problem(tf=tf, pump_max=pump)
        t0 = time.perf_counter()
        default = solve_pullup(problem, fly_out=False)
        t1 = time.perf_counter()
        found = scan(problem, args.starts)
        conv = [f for f in found if f[1] == "converged"]
        best = min(conv, key=lambda f: f[2]) if conv else None
        print(f"{args.pump_max_ccps:g} cc/s, tf {tf:g} s: default {default.status} J {default.cost:.7f} "
              f"({t1 - t0:.2f} s); scan {len(conv)}/{len(found)} converged in {time.perf_counter() - t1:.1f} s, "
              f"load {os.getloadavg()[0]:.2f}", flush=True)
        print("    " + ", ".join(f"{s:.0f} s: {c:.7f}" if st == "converged" else f"{s:.0f} s: {st}"
                                  for s, st, c in found))
        if best is not None:
            print(f"    cheapest of the scan {best[2]:.7f} (pump from {best[0]:.1f} s); "
                  f"default / scan {default.cost / best[2]:.7f}", flush=True)


if __name__ == "__main__":
    main()
