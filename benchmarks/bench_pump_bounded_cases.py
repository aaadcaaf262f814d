"""The sixteen pump-bounded pull-ups of issue #15 through the default strategy, against another checkout.

    python benchmarks/bench_pump_bounded_cases.py [--against DIR] [--rounds 2]

The cases are 40 cc/s at tf = 31-300 s, 30 cc/s at 100 and 300 s, 20 cc/s at 62.2 (just above
its rate limit), 100 and 300 s, and 10 cc/s at 124.5 (likewise), 150 and 300 s, each solved by
``solve_pullup(report_problem(tf=..., pump_max=...))`` with its defaults, after one warm-up
solve, and the report's own case last. Each round runs them all in a fresh process of this
checkout, and, with ``--against DIR`` (the root of another checkout, for example a ``git
worktree`` of an older commit), in one of that checkout too, alternately, so that both see the
same machine. Prints each case's cost and its times in every round, and the totals.
"""
import argparse
import json
import os
import subprocess
import sys

from _args import count

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

#: (pump bound [cc/s], tf [s]): the cases the notes of issue #15 measure.
CASES = [(40, 31), (40, 45), (40, 61), (40, 90), (40, 120), (40, 150), (40, 200), (40, 300), (30, 100),
         (30, 300), (20, 62.2), (20, 100), (20, 300), (10, 124.5), (10, 150), (10, 300)]

#: What each process runs: the warm-up, then every case, then the report's case; JSON on stdout.
WORKER = """
import json, sys, time
from glidermpc import report_problem, solve_pullup
from glidermpc.glider.units import U_from_pump_rate_ccps
cases = json.loads(sys.argv[1])
solve_pullup(report_problem(tf=61.0, pump_max=U_from_pump_rate_ccps(40.0)))
solve_pullup(report_problem())
out = []
for ccps, tf in cases + [[None, 30.0]]:
    problem = report_problem(tf=tf) if ccps is None else report_problem(tf=tf, pump_max=U_from_pump_rate_ccps(ccps))
    t0 = time.perf_counter()
    r = solve_pullup(problem)
    out.append([str(r.status), float(r.cost), time.perf_counter() - t0])
print(json.dumps(out))
"""


def checkout(text):
    """An argparse type: the root of a checkout of glidermpc."""
    path = os.path.abspath(text)
    if not os.path.isfile(os.path.join(path, "glidermpc", "__init__.py")):
        raise argparse.ArgumentTypeError(f"must be the root of a glidermpc checkout (with glidermpc/__init__.py), "
                                         f"got {text!r}")
    return path


def run_in(root):
    """The cases solved in a fresh process that imports glidermpc from ``root``."""
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run([sys.executable, "-c", WORKER, json.dumps(CASES)], env=env, cwd=root,
                          capture_output=True, text=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or [f"exit {done.returncode}"])[-1]
        sys.exit(f"bench_pump_bounded_cases: the run in {root} failed: {last}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", type=checkout, default=None, help="root of another checkout to compare with")
    ap.add_argument("--rounds", type=count(1), default=2, help="rounds (each runs every checkout once)")
    args = ap.parse_args()
    roots = [ROOT] + ([args.against] if args.against else [])
    runs = {root: [] for root in roots}
    for _ in range(args.rounds):
        for root in roots:
            runs[root].append(run_in(root))
    labels = [(CASES[k][0], CASES[k][1]) for k in range(len(CASES))] + [("report", 30.0)]
    head = "pump [cc/s]  tf [s]  status      J this       time this [s]"
    if args.against:
        head += "      J against    this/against  time against [s]"
    print(head)
    for k, (ccps, tf) in enumerate(labels):
        this = runs[ROOT]
        line = (f"{ccps!s:>11}  {tf:6.1f}  {this[0][k][0]:<10}  {this[0][k][1]:.7f}  "
                f"{' / '.join(f'{r[k][2]:.2f}' for r in this):>14}")
        if args.against:
            other = runs[args.against]
            line += (f"  {other[0][k][1]:.7f}  {this[0][k][1] / other[0][k][1]:12.7f}  "
                     f"{' / '.join(f'{r[k][2]:.2f}' for r in other):>14}")
        print(line)
    for root in roots:
        totals = " / ".join(f"{sum(case[2] for case in r[:len(CASES)]):.2f}" for r in runs[root])
        print(f"the {len(CASES)} cases took {totals} s in {'this checkout' if root == ROOT else root}")


if __name__ == "__main__":
    main()
