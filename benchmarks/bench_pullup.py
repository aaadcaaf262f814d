"""Benchmark the report's pull-up (tf = 30 s, Ralpha = RU = 100, N = 100) against CasADi + IPOPT.

    python benchmarks/bench_pullup.py [--repeats 7]

Times (medians over repeats): the SCP cold solve from the default shaped guess, a warm re-solve
from the converged answer, and the time per SCP iteration split into linearisation, QP
assembly and QP solve. The peer, when CasADi is installed (``pip install '.[bench]'``), is the
same multiple-shooting problem (RK4 with the same substeps, first-order hold, the same
quadrature of the cost) built once as an NLP, timed apart from its build, solved by IPOPT at its
default tolerance from the same initial guess. Both must reach the same optimum (cost to 1e-4).
"""
import argparse
import statistics
import time
from typing import NamedTuple

import numpy as np

from casadi_models import check_dynamics, dynamics_for
from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.glider.guesses import dive_then_climb_guess
from glidermpc.glider.pullup import report_problem, solve_pullup


class PeerRun(NamedTuple):
    """One IPOPT solve of :func:`casadi_peer`: wall time [s], cost (the free controls' part, as
    ``Result.cost``), iterations, states and controls at the nodes, and IPOPT's return status."""

    seconds: float
    cost: float
    iterations: int
    X: np.ndarray
    U: np.ndarray
    status: str


def casadi_peer(problem, disc, guess, ipopt_options=None):
    """The problem's multiple-shooting NLP in CasADi, solved by IPOPT: ``(build seconds, run)``.

    ``run()`` solves from ``guess`` and returns a :class:`PeerRun`. The state and
    control bounds are the problem's own (the first and last nodes fixed, a held control pinned);
    ``ipopt_options`` are added to IPOPT's (``{"bound_push": ...}``). Either glider model
    (:mod:`casadi_models`, checked against the model's own f), first-order hold.
    """
    import casadi as ca

    model = problem.model
    f = dynamics_for(model)
    err, mag = check_dynamics(f, model)
    if err > 1e-10 * max(1.0, mag):
        raise RuntimeError(f"the CasADi model differs from {type(model).__name__}.f by {err:.1e}")
    nx, nu = model.n_x, model.n_u
    N, h = problem.N, disc.h
    substeps = np.broadcast_to(disc.substeps, (N,))
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", nu, N + 1)
    u_nom = np.broadcast_to(problem.u_nom, (nu,))
    g, J = [X[:, 0] - problem.x0, X[:, N] - problem.xf], 0
    for i in range(N):
        xx, ns = X[:, i], int(substeps[i])
        dt = h[i] / ns
        for s in range(ns):
            ui = [(1 - (s + c) / ns) * U[:, i] + (s + c) / ns * U[:, i + 1] for c in (0, 0.5, 1)]
            k1 = f(xx, ui[0]); k2 = f(xx + dt / 2 * k1, ui[1]); k3 = f(xx + dt / 2 * k2, ui[1]); k4 = f(xx + dt * k3, ui[2])
            xx = xx + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        g.append(xx - X[:, i + 1])
        for j in (j for j in range(nu) if j not in problem.fixed_controls):   # a held control's cost is fixed
            a, b = U[j, i] - u_nom[j], U[j, i + 1] - u_nom[j]
            J += 0.5 * problem.R[j] * h[i] * (a * a + a * b + b * b) / 3
    z = ca.vertcat(ca.vec(X), ca.vec(U))
    finite = lambda v: np.clip(np.asarray(v, float), -1e20, 1e20)  # noqa: E731
    lbx = np.concatenate([np.tile(finite(problem.x_lo), N + 1), np.tile(finite(problem.u_lo), N + 1)])
    ubx = np.concatenate([np.tile(finite(problem.x_hi), N + 1), np.tile(finite(problem.u_hi), N + 1)])
    for j, value in problem.fixed_controls.items():      # a held control: its nodes pinned
        k = nx * (N + 1) + np.arange(N + 1) * nu + j
        lbx[k] = ubx[k] = np.broadcast_to(value, (N + 1,))
    options = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes"}
    options.update({f"ipopt.{key}": value for key, value in (ipopt_options or {}).items()})
    t0 = time.perf_counter()
    solver = ca.nlpsol("peer", "ipopt", {"x": z, "f": J, "g": ca.vertcat(*g)}, options)
    build = time.perf_counter() - t0
    z0 = np.concatenate([guess[0].ravel(), guess[1].ravel()])

    def run():
        t = time.perf_counter()
        r = solver(x0=z0, lbg=0, ubg=0, lbx=lbx, ubx=ubx)
        sol = np.asarray(r["x"]).ravel()
        stats = solver.stats()
        return PeerRun(time.perf_counter() - t, float(r["f"]), stats["iter_count"],
                       sol[:nx * (N + 1)].reshape(N + 1, nx), sol[nx * (N + 1):].reshape(N + 1, nu),
                       stats["return_status"])

    return build, run


def main(repeats=7):
    problem = report_problem()
    disc = MultipleShooting().discretize(problem)
    guess = dive_then_climb_guess(disc)
    cold, warm, iters, split = [], [], [], []
    for _ in range(repeats):
        t = time.perf_counter()
        s = solve_pullup(problem, guess=guess, fly_out=False)
        cold.append(time.perf_counter() - t)
        c = s.counters
        iters.append(s.iterations)
        split.append((c["linearize_s"] / c["iterations"], c["assemble_s"] / c["iterations"], c["qp_s"] / c["iterations"]))
        t = time.perf_counter()
        solve_pullup(problem, guess=(s.X, s.U), fly_out=False)
        warm.append(time.perf_counter() - t)
    med = statistics.median
    print(f"SCP (osqp), report case N = {problem.N}: cost {s.cost:.7f}, {med(iters)} iterations")
    print(f"  cold solve   median {med(cold) * 1e3:8.2f} ms")
    print(f"  warm re-solve median {med(warm) * 1e3:8.2f} ms")
    lin, asm, qp = (med(v) * 1e3 for v in zip(*split))
    print(f"  per iteration: linearise {lin:.2f} ms, assemble {asm:.2f} ms, QP {qp:.2f} ms")
    try:
        build, run = casadi_peer(problem, disc, (guess[0], guess[1]))
    except ImportError:
        print("CasADi not installed: pip install '.[bench]' for the IPOPT peer")
        return
    runs = [run() for _ in range(repeats)]
    t_ipopt = med(r[0] for r in runs)
    cost_ipopt = runs[0][1]
    print(f"CasADi + IPOPT: build {build * 1e3:.1f} ms, solve median {t_ipopt * 1e3:.2f} ms, "
          f"cost {cost_ipopt:.7f}, {runs[0][2]} iterations")
    same = abs(cost_ipopt - s.cost) <= 1e-4 * abs(s.cost)
    print(f"same optimum (cost to 1e-4): {same}")
    print(f"ratio SCP cold / IPOPT: {med(cold) / t_ipopt:.2f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    main(ap.parse_args().repeats)
