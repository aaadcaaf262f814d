"""``glidermpc verify``: prove the optimum, the report's way (figure 7) -- every method side by side."""
from __future__ import annotations

from glidermpc.commands._args import add_point_mass_problem_flags, count, point_mass_problem

#: Most pseudospectral nodes (a global polynomial's dense blocks grow with the square of it).
LGL_NODES_MAX = 401
#: Most pseudospectral segments.
LGL_SEGMENTS_MAX = 100
#: Most SCP iterations.
ITERATIONS_MAX = 1000

__all__ = ["register", "run"]


def register(sub):
    """Add the ``verify`` parser to the argparse subparsers ``sub``."""
    p = sub.add_parser("verify", help="solve by SCP, indirect, indirect shooting, direct shooting and "
                                      "pseudospectral methods; compare and certify")
    add_point_mass_problem_flags(p)
    p.add_argument("--strategy", default="auto",
                   help="SCP initial guess: auto (default), multistart or a named shape "
                        "(glidermpc.glider.pullup.STRATEGIES); checked before the solve")
    p.add_argument("--max-iterations", type=count("--max-iterations", 1, ITERATIONS_MAX), default=100,
                   help=f"SCP iteration limit (default 100); in [1, {ITERATIONS_MAX}]")
    p.add_argument("--lgl-nodes", type=count("--lgl-nodes", 2, LGL_NODES_MAX), default=None,
                   help=f"pseudospectral nodes (default intervals + 1, rounded to whole segments); "
                        f"in [2, {LGL_NODES_MAX}]")
    p.add_argument("--lgl-segments", type=count("--lgl-segments", 1, LGL_SEGMENTS_MAX), default=None,
                   help=f"pseudospectral segments (default about one per 10 nodes; 1 = one global polynomial); "
                        f"in [1, {LGL_SEGMENTS_MAX}]")
    p.add_argument("--json", metavar="PATH", help="write the comparison and the certificate as JSON")
    p.add_argument("--plot", metavar="PATH", help="write the report's figure 7 (PNG): V, gamma, net mass, "
                                                  "alpha, theta against t, one line per method")
    p.add_argument("--no-trajectories", action="store_true", help="leave the trajectories out of the JSON")
    p.set_defaults(run=run)


def run(args) -> int:
    """Compare the methods, print the table, write the files.

    Exit code 0 when every method converged and the certificate passed, else 1.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed flags.
    """
    from glidermpc.glider.pullup import STRATEGIES, check_strategy
    from glidermpc.files import atomic_write_text
    from glidermpc.ocp.scp import SCPSettings
    from glidermpc.verify.compare import compare_methods, default_lgl, format_table, to_jsonable

    if args.strategy not in STRATEGIES:
        raise ValueError(f"--strategy must be one of {sorted(STRATEGIES)}, got {args.strategy!r}")
    if args.no_trajectories and not args.json:
        raise ValueError("--no-trajectories applies only with --json")
    problem = point_mass_problem(args)
    check_strategy(problem, args.strategy)
    lgl = default_lgl(problem.N)
    if args.lgl_nodes is not None or args.lgl_segments is not None:
        from glidermpc.ocp.collocation import LGLCollocation

        n = args.lgl_nodes if args.lgl_nodes is not None else lgl.n_nodes
        k = args.lgl_segments if args.lgl_segments is not None else 1
        if args.lgl_nodes is None:                   # keep the node count near intervals + 1
            n = k * max(2, -(-problem.N // k)) + 1
        if (n - 1) % k:
            raise ValueError(f"--lgl-segments ({k}) must divide --lgl-nodes - 1 ({n - 1})")
        lgl = LGLCollocation(n_nodes=n, segments=k)
    result = compare_methods(problem, solver=args.solver, strategy=args.strategy, lgl=lgl,
                             settings=SCPSettings(max_iterations=args.max_iterations))
    print(f"problem     {problem.name}, {problem.N} intervals; pseudospectral {lgl.n_nodes} LGL nodes "
          f"in {lgl.segments} segment{'s' if lgl.segments > 1 else ''}")
    print(format_table(result))
    if args.json:
        import json

        atomic_write_text(args.json, json.dumps(to_jsonable(result, trajectories=not args.no_trajectories),
                                                indent=1))
    if args.plot:
        from glidermpc.verify.figure import plot_comparison

        plot_comparison(args.plot, result, params=problem.model.params)
    ok = all(e["status"] == "converged" for e in result["methods"].values()) and result["certificate"]["passed"]
    return 0 if ok else 1
