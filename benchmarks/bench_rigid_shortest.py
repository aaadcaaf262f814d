"""The rigid body near its shortest tf: the default call against IPOPT walking tf down (#15)

    python benchmarks/bench_rigid_shortest.py [--tf 33 32 31 30 29.5 29.25 29 28.75 28.5 28.4 28.38]
        [--xcm-rate-max-mmps R] [--peer-only]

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

The costs are the battery's (the held pump's cost is the same constant for both).
``--xcm-rate-max-mmps`` bounds the battery's rate (a Slocum's: 0.69); ``--peer-only`` runs
IPOPT alone, to probe how far its walk goes. Needs ``pip install '.[bench]'`` (CasADi).
"""
import argparse
import os
import time
from dataclasses import dataclass

import numpy as np

from bench_pullup import casadi_peer
from glidermpc.commands._args import XCM_RATE_RANGE_MMPS, _tf_type, number
from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.glider.continuation import transfer_guess
from glidermpc.glider.pullup import guess_for_shape, solve_pullup
from glidermpc.glider.rigid_pullup import rigid_body_problem

#: The flags' types: a bad value is a one-line error naming the flag, as on the CLI.
TF_S = _tf_type()
XCM_RATE_MMPS = number("--xcm-rate-max-mmps", *XCM_RATE_RANGE_MMPS, lo_open=True, unit="mm/s")

#: IPOPT's settings: its default bound relaxation (1e-8) lets the angle of attack pass the stall
#: margin by 1e-8 rad, and with the bound's steep multiplier that is a cost 1e-7 to 1e-6 lower
#: than the bound's own optimum; held to the bound the costs agree to 2e-10 at 33 s.
IPOPT = {"tol": 1e-10, "max_iter": 3000, "bound_relax_factor": 0.0}


@dataclass
class PeerSolution:
    """IPOPT's optimum at one tf, in the shape :func:`transfer_guess` reads."""

    problem: object
    disc: object
    X: np.ndarray
    U: np.ndarray

    @property
    def t(self):
        return self.disc.t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tf", type=TF_S, nargs="+", default=[33.0, 32.0, 31.0, 30.0, 29.5, 29.25, 29.0, 28.75, 28.5, 28.4, 28.38],
                    help="final times [s], solved longest first")
    ap.add_argument("--xcm-rate-max-mmps", type=XCM_RATE_MMPS, default=None, help="bound on |dXcm/dt| [mm/s]")
    ap.add_argument("--peer-only", action="store_true", help="IPOPT alone (no default calls)")
    args = ap.parse_args()
    rate = None if args.xcm_rate_max_mmps is None else args.xcm_rate_max_mmps * 1e-3
    try:
        import casadi  # noqa: F401
    except ImportError:
        raise SystemExit("bench_rigid_shortest: CasADi is not installed (pip install '.[bench]')") from None
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    print(f"{"tf [s]":>7} {'default':>15} {'cost':>15} {'time [s]':>9} {'start':>13}  "
          f"{'IPOPT':>18} {'cost':>15} {'iter':>5} {'time [s]':>9}  {'rel. diff':>9}")
    peer_last = None
    for tf in sorted(args.tf, reverse=True):
        problem = rigid_body_problem(tf=tf, xcm_rate_max=rate)
        disc = MultipleShooting().discretize(problem)       # the default call's own
        line = f"{tf:7.3f} "
        if args.peer_only:
            line += f"{'-':>15} {'-':>15} {'-':>9} {'-':>13}  "
        else:
            t = time.perf_counter()
            r = solve_pullup(problem, fly_out=False)
            ours = time.perf_counter() - t
            line += f"{r.status.value:>15} {r.cost:15.8e} {ours:9.2f} {r.strategy:>13}  "
        guess = guess_for_shape("straight", disc) if peer_last is None else transfer_guess(peer_last, disc)
        _, run = casadi_peer(problem, disc, guess, IPOPT)
        peer = run()
        line += f"{peer.status:>18} {peer.cost:15.8e} {peer.iterations:5d} {peer.seconds:9.2f}  "
        line += f"{'-':>9}" if args.peer_only else f"{(r.cost - peer.cost) / peer.cost:+9.1e}"
        print(line, flush=True)
        if peer.status == "Solve_Succeeded":
            peer_last = PeerSolution(problem, disc, peer.X, peer.U)


if __name__ == "__main__":
    main()
