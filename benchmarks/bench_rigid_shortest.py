"""The rigid body near its shortest tf: the default call against IPOPT walking tf down (#15)

    python benchmarks/bench_rigid_shortest.py [--tf 33 32 31 30.5 30 29.75 29.5 29.25 29]

The report's rigid body with its pump held and the angle of attack within the stall margin
(7 deg): its cost climbs steeply as tf shortens towards the shortest the bound allows. For each
tf, longest first:

* the default call, ``solve_pullup(rigid_body_problem(tf=tf))``: its status, cost, start and
  wall time;
* CasADi + IPOPT on the same multiple-shooting NLP (``bench_pullup.casadi_peer``: the same
  graded grid, RK4 substeps, first-order hold, bounds and cost quadrature), tol 1e-10, the
  bounds not relaxed. The
  longest tf starts from the straight line (the default's own first guess at 35 s and above);
  each next one from IPOPT's optimum at the tf before, stretched (``transfer_guess``), so that
  the peer finds its optima on its own path.

The costs are the battery's (the held pump's cost is the same constant for both). Needs
``pip install '.[bench]'`` (CasADi).
"""
import argparse
import copy
import os
import time

from bench_pullup import casadi_peer
from glidermpc.commands._args import _tf_type
from glidermpc.glider.continuation import transfer_guess
from glidermpc.glider.pullup import guess_for_shape, solve_pullup
from glidermpc.glider.rigid_pullup import rigid_body_problem

#: The flag's type: a bad value is a one-line error naming it, as on the CLI.
TF_S = _tf_type()

#: IPOPT's settings: its default bound relaxation (1e-8) lets the angle of attack pass the stall
#: margin by 1e-8 rad, and with the bound's steep multiplier that is a cost 1e-7 to 1e-6 lower
#: than the bound's own optimum; held to the bound the costs agree to 2e-10 at 33 s.
IPOPT = {"tol": 1e-10, "max_iter": 3000, "bound_relax_factor": 0.0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tf", type=TF_S, nargs="+", default=[33.0, 32.0, 31.0, 30.5, 30.0, 29.75, 29.5, 29.25, 29.0],
                    help="final times [s], solved longest first")
    args = ap.parse_args()
    try:
        import casadi  # noqa: F401
    except ImportError:
        raise SystemExit("bench_rigid_shortest: CasADi is not installed (pip install '.[bench]')") from None
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    print(f"{'tf [s]':>7} {'default':>15} {'cost':>15} {'time [s]':>9} {'start':>13}  "
          f"{'IPOPT':>18} {'cost':>15} {'iter':>5} {'time [s]':>9}  {'rel. diff':>9}")
    peer_last = None
    for tf in sorted(args.tf, reverse=True):
        problem = rigid_body_problem(tf=tf)
        t = time.perf_counter()
        r = solve_pullup(problem, fly_out=False)
        ours = time.perf_counter() - t
        if peer_last is None:
            guess = guess_for_shape("straight", r.disc)
        else:
            guess = transfer_guess(peer_last, r.disc)
        _, run = casadi_peer(problem, r.disc, guess, IPOPT)
        peer = run()
        diff = (r.cost - peer.cost) / peer.cost
        print(f"{tf:7.2f} {r.status.value:>15} {r.cost:15.8e} {ours:9.2f} {r.strategy:>13}  "
              f"{peer.status:>18} {peer.cost:15.8e} {peer.iterations:5d} {peer.seconds:9.2f}  {diff:+9.1e}", flush=True)
        if peer.status == "Solve_Succeeded":
            peer_last = copy.copy(r)
            peer_last.X, peer_last.U = peer.X, peer.U


if __name__ == "__main__":
    main()
