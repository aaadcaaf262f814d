"""Is the default's pump-bounded schedule a local minimum, and how far are its neighbours? (#15)

    python benchmarks/bench_branch_ipopt.py [--pump-max-ccps 40] [--tf 90 120 300]

For each tf, the default's schedule is handed to CasADi + IPOPT on the same multiple-shooting
NLP (the same RK4 substeps, first-order hold, bounds and quadrature of the cost;
``bench_pullup.casadi_peer``), twice:

* warm: IPOPT's bound push and first barrier parameter at 1e-12 and 1e-8, so that it starts
  where the schedule is. A local minimum stays put (its cost to IPOPT's bound relaxation: 5e-7
  to 1.5e-5 relative over 16 cases, more for a slower pump);
* cold: IPOPT's own start from the same point; its bound push of 1e-2 moves it off the pump's
  and the speed's bounds, and it lands on a neighbouring local minimum.

With the speed floor held at the nodes, the local minima of the grid differ in where the speed
touches the floor; the cold run shows how far the nearest ones lie. Needs ``pip install
'.[bench]'`` (CasADi).
"""
import argparse
import os

import numpy as np

from bench_pullup import casadi_peer
from glidermpc import report_problem, solve_pullup
from glidermpc.commands._args import PUMP_RANGE_CCPS, _tf_type, number
from glidermpc.glider.units import U_from_pump_rate_ccps

#: The flags' types: a bad value is a one-line error naming the flag, as on the CLI.
PUMP_CCPS = number("--pump-max-ccps", *PUMP_RANGE_CCPS, lo_open=True, unit="cc/s")
TF_S = _tf_type()

#: IPOPT started on the given point: no push off the bounds, a small first barrier parameter.
WARM = {"bound_push": 1e-12, "bound_frac": 1e-12, "slack_bound_push": 1e-12, "slack_bound_frac": 1e-12,
        "mu_init": 1e-8, "tol": 1e-10, "max_iter": 3000}
COLD = {"tol": 1e-10, "max_iter": 3000}


def lowest_speed_time(t, X):
    """When the speed is lowest [s]: where a pull-up touches the floor."""
    return float(t[int(np.argmin(X[:, 0]))])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pump-max-ccps", type=PUMP_CCPS, default=40.0, help="bound on |pump rate| [cc/s]")
    ap.add_argument("--tf", type=TF_S, nargs="+", default=[90.0, 120.0, 300.0], help="final times [s]")
    args = ap.parse_args()
    try:
        import casadi  # noqa: F401
    except ImportError:
        raise SystemExit("bench_branch_ipopt: CasADi is not installed (pip install '.[bench]')") from None
    for tf in args.tf:
        problem = report_problem(tf=tf, pump_max=U_from_pump_rate_ccps(args.pump_max_ccps))
        r = solve_pullup(problem, fly_out=False)
        line = (f"{args.pump_max_ccps:g} cc/s, tf {tf:g} s: default {r.status.value} J {r.cost:.7f}, lowest speed at "
                f"{lowest_speed_time(r.t, r.X):.1f} s")
        for name, options in (("warm", WARM), ("cold", COLD)):
            _, run = casadi_peer(problem, r.disc, (r.X, r.U), options)
            seconds, cost, iterations, X = run()[:4]
            line += (f"; IPOPT {name} {cost:.7f} (ratio {cost / r.cost:.7f}, {iterations} iterations, lowest speed at "
                     f"{lowest_speed_time(r.t, X):.1f} s)")
        print(line + f"; load {os.getloadavg()[0]:.2f}", flush=True)


if __name__ == "__main__":
    main()
