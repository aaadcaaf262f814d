"""Random pump-bounded pull-ups through the default strategy: status, cost, time, kept start (#15).

    python benchmarks/bench_pump_bounded_sweep.py [--seed 1] [--cases 24]

Each case draws a pump bound of 8-60 cc/s and a tf from 0.95 times the rate-limit time up to
300 s. A third of the cases also draw the end glides' angle (the start's between -30 and -8
deg, the end's its mirror), and a third draw the intervals (20-160). Each is solved by
``solve_pullup`` with its defaults after one warm-up solve. The line per case gives the status,
the cost, the wall time, the start kept and the fly-out's largest scaled terminal error. A tf
below the rate-limit time must come back infeasible and every other case should converge; a
case that does neither is marked ``UNEXPECTED``. The last line counts the statuses, the
unexpected cases and the cases over 2 s.
"""
import argparse
import collections
import math
import os
import time

import numpy as np

from _args import count
from glidermpc import report_problem, solve_pullup
from glidermpc.glider.pullup import rate_limit_time
from glidermpc.glider.units import U_from_pump_rate_ccps

#: Range of the pump bound drawn [cc/s]: a deep Slocum's pump to beyond a shallow one's.
PUMP_CCPS = (8.0, 60.0)
#: Longest tf drawn [s].
TF_MAX = 300.0
#: The time a case may take before the last line counts it slow [s] (issue #15's target).
TARGET_S = 2.0


def draw(rng):
    """One case's keyword arguments of ``report_problem``, and its pump bound [cc/s]."""
    ccps = float(rng.uniform(*PUMP_CCPS))
    kw = {"pump_max": float(U_from_pump_rate_ccps(ccps))}
    if rng.random() < 1 / 3:
        kw["gamma0"] = math.radians(rng.uniform(-30.0, -8.0))
        kw["gammaf"] = -kw["gamma0"]
    if rng.random() < 1 / 3:
        kw["N"] = int(rng.integers(20, 161))
    arc = rate_limit_time(report_problem(tf=TF_MAX, **kw))
    return float(rng.uniform(0.95 * arc, TF_MAX)), arc, ccps, kw


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=count(0), default=1, help="random seed")
    ap.add_argument("--cases", type=count(1), default=24, help="cases to draw")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    solve_pullup(report_problem(tf=60.0, pump_max=float(U_from_pump_rate_ccps(40.0))), fly_out=False)
    statuses, slow, unexpected = collections.Counter(), 0, 0
    for i in range(args.cases):
        tf, arc, ccps, kw = draw(rng)
        t0 = time.perf_counter()
        r = solve_pullup(report_problem(tf=tf, **kw))
        seconds = time.perf_counter() - t0
        err = r.flyout.get("target_error", {})
        worst = max(abs(err[n]) / s for n, s in zip(r.model.state_names, r.model.x_scale)) if err else float("nan")
        statuses[r.status.value] += 1
        slow += seconds > TARGET_S
        expected = "infeasible" if tf < arc else "converged"
        unexpected += r.status.value != expected
        print(f"{i:3d}  {ccps:5.1f} cc/s  tf {tf:6.1f} s (rate limit {arc:5.1f} s)  N {r.problem.N:3d}  "
              f"{r.status.value:14s} J {r.cost:.6f}  {seconds:5.2f} s  kept {r.strategy:15s}  "
              f"fly-out {worst:.1e}{'' if r.status.value == expected else '  UNEXPECTED'}", flush=True)
    print(f"{dict(statuses)}; {unexpected} unexpected; {slow} of {args.cases} over {TARGET_S:g} s; "
          f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
