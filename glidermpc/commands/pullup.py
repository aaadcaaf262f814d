"""``glidermpc pullup``: the optimal open-loop pull-up by SCP."""
from __future__ import annotations

import math
import sys

from ._args import add_point_mass_problem_flags, point_mass_problem

__all__ = ["register", "run"]


def register(sub):
    """Add the ``pullup`` parser.

    Parameters
    ----------
    sub : argparse subparsers
        Where to add it.
    """
    pu = sub.add_parser("pullup", help="the optimal open-loop pull-up by SCP")
    add_point_mass_problem_flags(pu)
    pu.add_argument("--interpolation", choices=("foh", "zoh"), default="foh", help="control hold (default foh)")
    pu.add_argument("--strategy", default="auto", help="initial guess: auto, dive-then-climb, straight, multistart")
    pu.add_argument("--verbose", action="store_true", help="print the SCP iteration table")
    pu.add_argument("--json", metavar="PATH", help="write the schedule as JSON")
    pu.add_argument("--csv", metavar="PATH", help="write the schedule as CSV (units in column names)")
    pu.add_argument("--plot", metavar="PATH", help="write the report-style figure (PNG)")
    pu.set_defaults(run=run)


def run(args) -> int:
    """Solve, print the summary, write the files; exit code (1 infeasible, 3 not converged).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed flags.
    """
    from ..discretize import MultipleShooting
    from ..pullup import solve_pullup
    from ..scp import SCPSettings
    from ..units import pump_rate_ccps_from_U

    problem = point_mass_problem(args)
    sched = solve_pullup(problem, strategy=args.strategy, solver=args.solver,
                         transcription=MultipleShooting(args.interpolation),
                         settings=SCPSettings(verbose=args.verbose))
    X = sched.X
    u = sched.control_at(sched.t)
    err = sched.flyout.get("target_error", {})
    print(f"status      {sched.status}: {sched.message}")
    print(f"cost        {sched.cost:.6g}   (fixed part {sched.cost_fixed:.6g})")
    print(f"iterations  {sched.iterations}   time {sched.solve_time_s * 1e3:.0f} ms   guess {sched.strategy}")
    print(f"peak |alpha| {math.degrees(abs(u[:, 0]).max()):.3f} deg   peak |pump| "
          f"{abs(pump_rate_ccps_from_U(u[:, 1])).max():.1f} cc/s   V {X[:, 0].min():.3f}..{X[:, 0].max():.3f} m/s")
    if err:
        print(f"fly-out (solve_ivp rtol 1e-10) error at tf: V {err['V']:+.2e} m/s, "
              f"gamma {math.degrees(err['gamma']):+.2e} deg, Wt {err['Wt']:+.2e} m/s^2")
    if args.json:
        sched.to_json(args.json)
    if args.csv:
        sched.to_csv(args.csv)
    if args.plot:
        from ..plots import plot_pullups

        plot_pullups(args.plot, [(problem.name, sched)])
    if sched.status == "infeasible":
        v = sched.violation or {}
        print(f"glidermpc pullup: infeasible: cannot reach the final state; least violation "
              f"{v.get('value', float('nan')):.3g} {v.get('unit', '')} in {v.get('state', '?')}", file=sys.stderr)
        return 1
    return 0 if sched.status == "converged" else 3
