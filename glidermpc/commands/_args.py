"""Argument types and the problem flags shared by the ``glidermpc`` subcommands.

Degrees, cc/s and kg appear here, at the edge; everything below is SI.
"""
from __future__ import annotations

import argparse
import math

__all__ = ["positive", "finite", "intervals", "add_point_mass_problem_flags", "point_mass_problem"]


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


def positive(name):
    """An argparse type for a finite number > 0; errors name the flag ``name``.

    Parameters
    ----------
    name : str
        The flag, for the error message.
    """
    return _number(name, positive=True)


def finite(name):
    """An argparse type for a finite number; errors name the flag ``name``.

    Parameters
    ----------
    name : str
        The flag, for the error message.
    """
    return _number(name)


def intervals(text):
    """An argparse type for ``--intervals``: an integer >= 2.

    Parameters
    ----------
    text : str
        The flag's text.
    """
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--intervals must be an integer >= 2, got {text!r}") from None
    if v < 2:
        raise argparse.ArgumentTypeError(f"--intervals must be an integer >= 2, got {v}")
    return v


def add_point_mass_problem_flags(p):
    """Add the 3-state pull-up's problem flags (the report's case by default) to a parser.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    """
    p.add_argument("--tf", type=positive("--tf"), default=None, help="final time [s] (default 30)")
    p.add_argument("--r-alpha", type=positive("--r-alpha"), default=100.0, help="alpha weight (default 100)")
    p.add_argument("--r-u", type=positive("--r-u"), default=100.0, help="pump weight RU (default 100)")
    p.add_argument("--intervals", type=intervals, default=100, help="number of intervals N (default 100)")
    p.add_argument("--v0", type=positive("--v0"), default=None, help="initial speed [m/s] (default 0.77)")
    p.add_argument("--gamma0-deg", type=finite("--gamma0-deg"), default=-12.7, help="initial flight-path angle [deg]")
    p.add_argument("--w0", type=finite("--w0"), default=0.124, help="initial net weight per mass Wt [m/s^2]")
    p.add_argument("--vf", type=positive("--vf"), default=0.77, help="final speed [m/s]")
    p.add_argument("--gammaf-deg", type=finite("--gammaf-deg"), default=12.7, help="final flight-path angle [deg]")
    p.add_argument("--wf", type=finite("--wf"), default=-0.124, help="final Wt [m/s^2]")
    p.add_argument("--alpha-max-deg", type=positive("--alpha-max-deg"), help="bound on |alpha| [deg]")
    p.add_argument("--pump-max-ccps", type=positive("--pump-max-ccps"), help="bound on |pump rate| [cc/s]")
    p.add_argument("--fixed-pump", action="store_true", help="hold the pump at the constant rate (Wtf - Wt0)/tf")
    p.add_argument("--solver", choices=("osqp", "clarabel", "cvxpy"), default="osqp", help="QP backend")


def point_mass_problem(args):
    """The :func:`~glidermpc.pullup.report_problem` that the flags of
    :func:`add_point_mass_problem_flags` describe.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed flags.
    """
    from ..pullup import report_problem
    from ..units import U_from_pump_rate_ccps

    return report_problem(
        tf=args.tf if args.tf is not None else 30.0, r_alpha=args.r_alpha, r_u=args.r_u, N=args.intervals,
        V0=args.v0 if args.v0 is not None else 0.77,
        gamma0=math.radians(args.gamma0_deg), Wt0=args.w0, Vf=args.vf, gammaf=math.radians(args.gammaf_deg),
        Wtf=args.wf, alpha_max=math.radians(args.alpha_max_deg) if args.alpha_max_deg else None,
        pump_max=float(U_from_pump_rate_ccps(args.pump_max_ccps)) if args.pump_max_ccps else None,
        fixed_pump=args.fixed_pump)
