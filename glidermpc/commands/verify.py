"""``glidermpc verify``: prove the optimum, the report's way (figure 7) -- every method side by side."""
from __future__ import annotations

import json

from ._args import add_point_mass_problem_flags, intervals, point_mass_problem

__all__ = ["register", "run"]


def register(sub):
    """Add the ``verify`` parser.

    Parameters
    ----------
    sub : argparse subparsers
        Where to add it.
    """
    p = sub.add_parser("verify", help="solve by SCP, indirect, indirect shooting, direct shooting and "
                                      "pseudospectral methods; compare and certify")
    add_point_mass_problem_flags(p)
    p.add_argument("--strategy", default="auto", help="SCP initial guess: auto, dive-then-climb, straight, multistart")
    p.add_argument("--max-iterations", type=intervals, default=100, help="SCP iteration limit (default 100)")
    p.add_argument("--json", metavar="PATH", help="write the comparison and the certificate as JSON")
    p.add_argument("--plot", metavar="PATH", help="write the report's figure 7 (PNG): V, gamma, net mass, "
                                                  "alpha, theta against t, one line per method")
    p.add_argument("--no-trajectories", action="store_true", help="leave the trajectories out of the JSON")
    p.set_defaults(run=run)


def run(args) -> int:
    """Compare the methods, print the table, write the files.

    Exit code 0 when every method converged and the certificate passed, else 3.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed flags.
    """
    from ..pullup import STRATEGIES
    from ..schedule import atomic_write_text
    from ..scp import SCPSettings
    from ..verify.compare import compare_methods, format_table, to_jsonable

    if args.strategy not in STRATEGIES:
        raise ValueError(f"--strategy must be one of {sorted(STRATEGIES)}, got {args.strategy!r}")
    problem = point_mass_problem(args)
    result = compare_methods(problem, solver=args.solver, strategy=args.strategy,
                             settings=SCPSettings(max_iterations=args.max_iterations))
    print(f"problem     {problem.name}, {problem.N} intervals")
    print(format_table(result))
    if args.json:
        atomic_write_text(args.json, json.dumps(to_jsonable(result, trajectories=not args.no_trajectories),
                                                indent=1))
    if args.plot:
        from ..verify.figure import plot_comparison

        plot_comparison(args.plot, result, params=problem.model.params)
    ok = all(e["status"] == "converged" for e in result["methods"].values()) and result["certificate"]["passed"]
    return 0 if ok else 3
