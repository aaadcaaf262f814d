"""The glidermpc command: steady glides and optimal pull-ups from the shell.

Degrees, cc/s and kg appear here, at the edge; everything below is SI.
"""
from __future__ import annotations

import argparse
import math
import sys

__all__ = ["main", "build_parser"]


def _number(name, positive=False):
    """An argparse type: a finite float (and > 0 when ``positive``), with errors naming the flag."""
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or (positive and v <= 0):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number{' > 0' if positive else ''}, "
                                             f"got {text!r}")
        return v
    return parse


def _positive(name):
    return _number(name, positive=True)


def _finite(name):
    return _number(name)


def _intervals(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--intervals must be an integer >= 2, got {text!r}") from None
    if v < 2:
        raise argparse.ArgumentTypeError(f"--intervals must be an integer >= 2, got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``glidermpc`` command."""
    p = argparse.ArgumentParser(prog="glidermpc", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    st = sub.add_parser("steady", help="steady glides of both models (report fig. 2 and Table 1)")
    st.add_argument("--v", type=_positive("--v"), default=0.77, help="speed through water [m/s] (default 0.77)")
    st.add_argument("--alpha-deg", type=_finite("--alpha-deg"), default=4.3,
                    help="angle of attack [deg] (default 4.3)")
    st.add_argument("--plot", metavar="FILE", help="write the figure-2 plot (PNG)")

    pu = sub.add_parser("pullup", help="the optimal open-loop pull-up by SCP")
    pu.add_argument("--tf", type=_positive("--tf"), default=30.0, help="final time [s] (default 30)")
    pu.add_argument("--r-alpha", type=_positive("--r-alpha"), default=100.0, help="alpha weight (default 100)")
    pu.add_argument("--r-u", type=_positive("--r-u"), default=100.0, help="pump weight RU (default 100)")
    pu.add_argument("--intervals", type=_intervals, default=100, help="number of intervals N (default 100)")
    pu.add_argument("--v0", type=_positive("--v0"), default=0.77, help="initial speed [m/s]")
    pu.add_argument("--gamma0-deg", type=_finite("--gamma0-deg"), default=-12.7, help="initial flight-path angle [deg]")
    pu.add_argument("--w0", type=_finite("--w0"), default=0.124, help="initial net weight per mass Wt [m/s^2]")
    pu.add_argument("--vf", type=_positive("--vf"), default=0.77, help="final speed [m/s]")
    pu.add_argument("--gammaf-deg", type=_finite("--gammaf-deg"), default=12.7, help="final flight-path angle [deg]")
    pu.add_argument("--wf", type=_finite("--wf"), default=-0.124, help="final Wt [m/s^2]")
    pu.add_argument("--alpha-max-deg", type=_positive("--alpha-max-deg"), help="bound on |alpha| [deg]")
    pu.add_argument("--pump-max-ccps", type=_positive("--pump-max-ccps"), help="bound on |pump rate| [cc/s]")
    pu.add_argument("--fixed-pump", action="store_true", help="hold the pump at the constant rate (Wtf - Wt0)/tf")
    pu.add_argument("--solver", choices=("osqp", "clarabel", "cvxpy"), default="osqp", help="QP backend")
    pu.add_argument("--interpolation", choices=("foh", "zoh"), default="foh", help="control hold (default foh)")
    pu.add_argument("--strategy", default="auto", help="initial guess: auto, dive-then-climb, straight, multistart")
    pu.add_argument("--verbose", action="store_true", help="print the SCP iteration table")
    pu.add_argument("--json", metavar="PATH", help="write the schedule as JSON")
    pu.add_argument("--csv", metavar="PATH", help="write the schedule as CSV (units in column names)")
    pu.add_argument("--plot", metavar="PATH", help="write the report-style figure (PNG)")
    return p


def _steady(args) -> int:
    from .models import PointMassModel, RigidBodyModel
    from .params import SLOCUM_REPORT
    from .steady import steady_glide

    alpha = math.radians(args.alpha_deg)
    if alpha == 0:
        print("glidermpc steady: --alpha-deg must be nonzero (no steady glide at alpha = 0)", file=sys.stderr)
        return 2
    rows = [("point mass", PointMassModel()), ("rigid body, added mass", RigidBodyModel()),
            ("rigid body, equal mass", RigidBodyModel(SLOCUM_REPORT.equal_mass()))]
    print(f"Steady glides at V = {args.v:g} m/s, alpha = {args.alpha_deg:+g} deg")
    print(f"{'model':<24} {'gamma_deg':>10} {'theta_deg':>10} {'W_N':>8} {'net_mass_kg':>12} {'Xcm_cm':>8}")
    for label, model in rows:
        for sign in (1, -1):
            g = steady_glide(model, args.v, sign * alpha)
            xcm = f"{g.Xcm * 100:8.3f}" if g.Xcm is not None else f"{'-':>8}"
            print(f"{label + (' dive' if sign > 0 else ' climb'):<24} {math.degrees(g.gamma):10.3f} "
                  f"{math.degrees(g.theta):10.3f} {g.W:8.3f} {g.W / model.params.g:12.4f} {xcm}")
    if args.plot:
        from .plots import plot_glide_polar

        plot_glide_polar(args.plot, V=args.v)
        print(f"wrote {args.plot}")
    return 0


def _pullup(args) -> int:
    from .discretize import MultipleShooting
    from .pullup import report_problem, solve_pullup
    from .scp import SCPSettings
    from .units import U_from_pump_rate_ccps, pump_rate_ccps_from_U

    problem = report_problem(
        tf=args.tf, r_alpha=args.r_alpha, r_u=args.r_u, N=args.intervals, V0=args.v0,
        gamma0=math.radians(args.gamma0_deg), Wt0=args.w0, Vf=args.vf, gammaf=math.radians(args.gammaf_deg),
        Wtf=args.wf, alpha_max=math.radians(args.alpha_max_deg) if args.alpha_max_deg else None,
        pump_max=float(U_from_pump_rate_ccps(args.pump_max_ccps)) if args.pump_max_ccps else None,
        fixed_pump=args.fixed_pump)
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
        from .plots import plot_pullups

        plot_pullups(args.plot, [(problem.name, sched)])
    if sched.status == "infeasible":
        v = sched.violation or {}
        print(f"glidermpc pullup: infeasible: cannot reach the final state; least violation "
              f"{v.get('value', float('nan')):.3g} {v.get('unit', '')} in {v.get('state', '?')}", file=sys.stderr)
        return 1
    return 0 if sched.status == "converged" else 3


def main(argv=None) -> int:
    """Run the ``glidermpc`` command.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).
    """
    args = build_parser().parse_args(argv)
    try:
        if args.command == "steady":
            return _steady(args)
        if args.command == "pullup":
            return _pullup(args)
    except (ValueError, TypeError) as exc:
        print(f"glidermpc {args.command}: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader (say, `| head`) closed the pipe: stop quietly, as shell tools do
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    return 2


if __name__ == "__main__":
    sys.exit(main())
