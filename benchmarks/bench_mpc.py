"""Benchmark the MPC step on slocum-shallow's rigid body against CasADi + IPOPT warm-started.

    python benchmarks/bench_mpc.py [--steps K] [--horizons 20 40 80] [--profile H]

The run: the scenario's offline optimum (``sim.planning.offline_schedule``), then for each
horizon H a calm closed loop of K flight-computer cycles on the model itself (RK4 with 0.05 s
steps as the plant, the estimate the true state plus a small seeded error) driven by
``MPC(problem, schedule, MPCSettings(horizon=H)).step(t, x_hat)``, one real-time iteration per
step. Each estimate is also handed, right after, to the same MPC run to convergence
(``iterations=None``) and to the peer, so that all three are timed under the same machine load.
The first step of each (set-up) is left out of the times.

Reported per horizon: the RTI step's median and p95, split into the MPC's own timers
(``linearise``, ``assemble``, ``solve``) and the rest of the Python step (overhead); the
converged MPC's median; IPOPT's warm median and p95, and the ratio IPOPT / MPC RTI. These are
wall times (the MPC's own ``stats``); on a shared machine the process-time medians printed below
the table, measured around each step call, are the steadier comparison.

The peer, when CasADi is installed (``pip install '.[bench]'``), is the same horizon problem
written independently: the rigid-body equations of docs/model.md in CasADi symbolics (checked
against ``RigidBodyModel.f`` at random points), zero-order hold on the MPC's grid (first
interval one cycle, the later ones ``MPCSettings.interval``), RK4 with the same uniform substeps
as ``MultipleShooting("zoh", max_substep)``, the tracking cost with Q = q_track / x_scale^2 and
R = r_track / u_scale^2 on the trapezoid state quadrature and the zoh control mass (both checked
against the engine's discretisation), the scenario's bounds, and x0 the estimate. Variables and
defects are scaled by the model's scales, as the MPC's QP is. The NLP is built once (timed
apart) with its references and x0 as parameters, and each step is solved by IPOPT (exact
Hessian, default tolerance) warm-started from the previous solution shifted by one cycle, primal
and duals (``lam_x0``, ``lam_g0``, ``warm_start_init_point yes``, small bound pushes and
``mu_init`` 1e-6, see ``IPOPT_WARM``).

Agreement: the converged MPC's plan must match IPOPT's to a tight tolerance (this validates the
peer); the RTI plan's first control and states are reported against IPOPT's as well (one SCP
iteration per step is not a converged answer, so they only come close).
"""
import argparse
import math
import os
import statistics
import time

import numpy as np

from casadi_models import check_dynamics, rigid_body_dynamics
from glidermpc.ocp.integrate import rk4_interval
from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.ocp.mpc import MPC, MPCSettings
from glidermpc.ocp.problem import OptimalControlProblem

PLANT_STEP = 0.05        # plant RK4 step [s]
ESTIMATE_ERROR = 0.02    # estimate error, a fraction of the model's scale of each state (seeded)
EXPAND = True            # IPOPT on the expanded SX graph (slower build, faster evaluations)
#: IPOPT's warm start: the given primal-dual point, barely pushed off the bounds, and a small
#: first barrier parameter (from the default 0.1 it takes 5 iterations instead of 4, 1.5x longer)
IPOPT_WARM = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
              "warm_start_mult_bound_push": 1e-9, "warm_start_slack_bound_push": 1e-9, "mu_init": 1e-6}
TIGHT = 1e-4             # converged MPC vs IPOPT: largest scaled state/control difference allowed


def scenario(name="slocum-shallow"):
    """The scenario, its offline rigid-body problem and its offline optimal schedule."""
    from sim.planning import offline_problem, offline_schedule
    from sim.scenario import load_scenario

    sc = load_scenario(name)
    problem = offline_problem(sc)
    schedule = offline_schedule(sc, problem=problem)
    if schedule.status != "converged":
        raise RuntimeError(f"offline schedule of {name} did not converge: {schedule.status}")
    return sc, problem, schedule


def horizon_grid(settings):
    """Node times of the track horizon relative to t: one cycle, then ``interval`` each."""
    dt = settings.interval or settings.cycle
    return np.concatenate([[0.0], settings.cycle + dt * np.arange(settings.horizon)])


def reference(problem, schedule, times):
    """Result states and controls at absolute times; past its end the target and zero rates."""
    tf = float(schedule.t[-1])
    inside = times <= tf
    X = np.tile(problem.xf, (times.size, 1))
    U = np.zeros((times.size, problem.model.n_u))
    if inside.any():
        X[inside] = np.atleast_2d(schedule.state_at(times[inside]))
        U[inside] = np.atleast_2d(schedule.control_at(times[inside]))
    return X, U


class Follower:
    """An MPC fed the closed loop's estimates without flying: its plans are kept.

    Parameters
    ----------
    mpc : MPC
        The controller.
    """

    def __init__(self, mpc):
        self.mpc = mpc

    def step(self, t, x_hat):
        """One MPC step; returns its plan (X, U)."""
        self.mpc.step(t, x_hat)
        return self.mpc.plan[1].copy(), self.mpc.plan[2].copy()


def closed_loop(problem, schedule, settings, steps, followers=(), seed=1, profiler=None, on_step=None):
    """The MPC flying the model itself for ``steps`` cycles.

    Each follower (an object with ``step(t, x_hat) -> (X, U)``) gets the same estimate right
    after the MPC, so that all of them are timed under the same machine load. A ``profiler``
    (cProfile.Profile) runs only around the MPC's steps; ``on_step(mpc)`` is called after each.

    Returns
    -------
    tuple
        The MPC, its plans, each follower's plans, and the process (CPU) time of every step
        [s], the MPC's first and then each follower's, shape ``(steps, 1 + len(followers))``.
    """
    model = problem.model
    rng = np.random.default_rng(seed)
    mpc = MPC(problem, schedule, settings)
    x = problem.x0.copy()
    plans, others, cpu = [], [[] for _ in followers], []
    substeps = int(round(settings.cycle / PLANT_STEP))
    for k in range(steps):
        t = k * settings.cycle
        x_hat = x + ESTIMATE_ERROR * model.x_scale * rng.standard_normal(model.n_x)
        if profiler is not None:
            profiler.enable()
        c0 = time.process_time()
        u = mpc.step(t, x_hat)
        row = [time.process_time() - c0]
        if profiler is not None:
            profiler.disable()
        if on_step is not None:
            on_step(mpc)
        plans.append((mpc.plan[1].copy(), mpc.plan[2].copy()))
        for follower, out in zip(followers, others):
            c0 = time.process_time()
            out.append(follower.step(t, x_hat))
            row.append(time.process_time() - c0)
        cpu.append(row)
        x = rk4_interval(model, x[None], u[None], u[None], np.array([settings.cycle]), substeps,
                         foh=False, sensitivities=False)[0][0]
    return mpc, plans, others, np.array(cpu)


# -- the peer ----------------------------------------------------------------------------------
class IpoptPeer:
    """The MPC's track horizon problem as one NLP, solved by IPOPT warm-started step to step.

    Parameters
    ----------
    problem : OptimalControlProblem
        The offline problem (model and bounds).
    schedule : Result
        The tracked schedule.
    settings : MPCSettings
        Horizon, cycle, interval, weights and RK4 substep, each given (an MPC's as resolved:
        :func:`resolved_settings`).
    """

    def __init__(self, problem, schedule, settings):
        import casadi as ca

        model = problem.model
        self.problem, self.schedule, self.settings = problem, schedule, settings
        nx, nu, H = model.n_x, model.n_u, settings.horizon
        self.nx, self.nu, self.H = nx, nu, H
        self.grid = horizon_grid(settings)
        h = np.diff(self.grid)
        self.ns = max(1, int(math.ceil(h.max() / settings.max_substep - 1e-9)))
        Q = np.asarray(settings.q_track) / model.x_scale ** 2
        R = np.asarray(settings.r_track) / model.u_scale ** 2
        w = np.zeros(H + 1)                 # trapezoid state weights
        w[:-1] += h / 2
        w[1:] += h / 2
        self.h, self.w, self.Q, self.R = h, w, Q, R
        self._check_quadrature(problem, model)
        f = rigid_body_dynamics(model.params)
        self.f = f
        # one interval: ns RK4 steps on the scaled state with the control held
        xs, us, hh = ca.SX.sym("xs", nx), ca.SX.sym("us", nu), ca.SX.sym("h")
        xsc, usc = ca.DM(model.x_scale), ca.DM(model.u_scale)
        xx, uu, dt = xs * xsc, us * usc, hh / self.ns
        for _ in range(self.ns):
            k1 = f(xx, uu)
            k2 = f(xx + dt / 2 * k1, uu)
            k3 = f(xx + dt / 2 * k2, uu)
            k4 = f(xx + dt * k3, uu)
            xx = xx + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        F = ca.Function("F", [xs, us, hh], [xx / xsc]).map(H)
        Xs = ca.MX.sym("X", nx, H + 1)
        Us = ca.MX.sym("U", nu, H)
        x0 = ca.MX.sym("x0", nx)
        Xr = ca.MX.sym("Xr", nx, H + 1)
        Ur = ca.MX.sym("Ur", nu, H)
        X, U = Xs * ca.repmat(xsc, 1, H + 1), Us * ca.repmat(usc, 1, H)
        g = ca.vertcat((X[:, 0] - x0) / xsc, ca.vec(F(Xs[:, :H], Us, ca.DM(h).T) - Xs[:, 1:]))
        dX, dU = X - Xr, U - Ur
        J = 0.5 * ca.sum2(ca.DM(w).T * ca.sum1(ca.DM(Q) * dX ** 2)) \
            + 0.5 * ca.sum2(ca.DM(h).T * ca.sum1(ca.DM(R) * dU ** 2))
        z = ca.vertcat(ca.vec(Xs), ca.vec(Us))
        par = ca.vertcat(x0, ca.vec(Xr), ca.vec(Ur))
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "expand": EXPAND,
                **{f"ipopt.{k}": v for k, v in IPOPT_WARM.items()}}
        t0 = time.perf_counter()
        self.solver = ca.nlpsol("peer", "ipopt", {"x": z, "f": J, "g": g, "p": par}, opts)
        self.build_s = time.perf_counter() - t0
        xs_lo = np.tile(problem.x_lo / model.x_scale, (H + 1, 1))
        xs_hi = np.tile(problem.x_hi / model.x_scale, (H + 1, 1))
        xs_lo[0], xs_hi[0] = -np.inf, np.inf       # node 0 is pinned to the estimate by g
        self.lbx = np.concatenate([xs_lo.ravel(), np.tile(problem.u_lo / model.u_scale, H)])
        self.ubx = np.concatenate([xs_hi.ravel(), np.tile(problem.u_hi / model.u_scale, H)])
        self.nlp_size = (int(z.numel()), int(g.numel()))
        self.last = None
        self.times, self.iterations, self.statuses = [], [], []

    def _check_quadrature(self, problem, model):
        """The weights and substeps equal the engine's zoh discretisation of the same grid."""
        prob = OptimalControlProblem(model=model, tf=float(self.grid[-1]), x0=problem.x0, xf=problem.xf,
                                     xf_tol=np.inf, N=self.H, grid=self.grid)
        disc = MultipleShooting("zoh", max_substep=self.settings.max_substep).discretize(prob)
        same = (disc.substeps == self.ns and np.allclose(disc.state_weights, self.w, rtol=1e-14)
                and np.allclose(disc.control_mass.to_scipy().diagonal(), self.h, rtol=1e-14))
        if not same:
            raise RuntimeError("the peer's quadrature or substeps differ from MultipleShooting('zoh')")

    def _guess(self, times, x_hat):
        """The previous solution shifted to the new node times (the MPC's own rule), or the reference."""
        model = self.problem.model
        if self.last is None:
            X, U = reference(self.problem, self.schedule, times)
            U = U[:-1]
            lam_x = lam_g = None
        else:
            tp, Xp, Up, lam_xp, lam_gp = self.last
            X = np.column_stack([np.interp(times, tp, Xp[:, i]) for i in range(self.nx)])
            k = np.clip(np.searchsorted(tp, times, side="right") - 1, 0, self.H)
            ku = np.minimum(k[:-1], self.H - 1)
            U = Up[ku]
            lx, lu = lam_xp[:(self.H + 1) * self.nx].reshape(-1, self.nx), lam_xp[(self.H + 1) * self.nx:]
            lam_x = np.concatenate([lx[k].ravel(), lu.reshape(-1, self.nu)[ku].ravel()])
            lg = lam_gp.reshape(-1, self.nx)           # row 0: x0 pin, then one row per interval
            lam_g = np.concatenate([lg[0], lg[1:][ku].ravel()])
        X = X.copy()
        X[0] = x_hat
        z0 = np.concatenate([(X / model.x_scale).ravel(), (U / model.u_scale).ravel()])
        return z0, lam_x, lam_g

    def step(self, t, x_hat):
        """Solve the horizon at ``t`` from the estimate ``x_hat``; returns the plan (X, U)."""
        model = self.problem.model
        times = t + self.grid
        Xr, Ur = reference(self.problem, self.schedule, times)
        par = np.concatenate([x_hat, Xr.ravel(), Ur[:-1].ravel()])
        z0, lam_x, lam_g = self._guess(times, x_hat)
        args = dict(x0=z0, p=par, lbx=self.lbx, ubx=self.ubx, lbg=0, ubg=0)
        if lam_x is not None:
            args.update(lam_x0=lam_x, lam_g0=lam_g)
        t0 = time.perf_counter()
        r = self.solver(**args)
        self.times.append(time.perf_counter() - t0)
        st = self.solver.stats()
        self.iterations.append(st["iter_count"])
        self.statuses.append(st["return_status"])
        z = np.asarray(r["x"]).ravel()
        nX = (self.H + 1) * self.nx
        X = z[:nX].reshape(-1, self.nx) * model.x_scale
        U = z[nX:].reshape(-1, self.nu) * model.u_scale
        self.last = (times, X, U, np.asarray(r["lam_x"]).ravel(), np.asarray(r["lam_g"]).ravel())
        return X, U


# -- the report ---------------------------------------------------------------------------------
def percentiles(values):
    """Median and p95 of ``values`` [s] in ms."""
    v = np.asarray(values) * 1e3
    return float(np.median(v)), float(np.percentile(v, 95))


def plan_difference(model, plans_a, plans_b):
    """Largest scaled state and control differences over the steps, and the first control's
    absolute difference per control (median and max over the steps)."""
    dx = max(float(np.abs((a[0] - b[0]) / model.x_scale).max()) for a, b in zip(plans_a, plans_b))
    du = max(float(np.abs((a[1] - b[1]) / model.u_scale).max()) for a, b in zip(plans_a, plans_b))
    du0 = np.array([np.abs(a[1][0] - b[1][0]) for a, b in zip(plans_a, plans_b)])
    return dx, du, (np.median(du0, axis=0), du0.max(axis=0))


def resolved_settings(mpc):
    """``mpc``'s settings with the defaults it chose (weights, RK4 substep) written in."""
    return mpc.settings.replace(q_track=tuple(mpc._q_track), r_track=tuple(mpc._r_track),
                                max_substep=mpc.max_substep)


def bench_horizon(problem, schedule, H, steps, peer=True):
    """All runs at one horizon, interleaved step by step; returns a dict of figures."""
    model = problem.model
    rti_settings = MPCSettings(horizon=H)
    conv = Follower(MPC(problem, schedule, rti_settings.replace(iterations=None)))
    followers = [conv]
    if peer:
        ipopt = IpoptPeer(problem, schedule, resolved_settings(conv.mpc))
        followers.append(ipopt)
    rti, rti_plans, others, cpu = closed_loop(problem, schedule, rti_settings, steps, followers)
    cpu_ms = np.median(cpu[1:], axis=0) * 1e3
    conv_plans = others[0]
    st, cst = rti.stats, conv.mpc.stats
    step_t = np.asarray(st["step_time_s"][1:])
    split = {k: np.asarray(v[1:]) for k, v in st["timers"].items()}
    overhead = step_t - split["linearise"] - split["assemble"] - split["solve"]
    total = step_t.sum()
    share = {k: 100 * v.sum() / total for k, v in split.items()}
    share["other"] = 100 * overhead.sum() / total
    out = {"H": H, "rti": percentiles(step_t), "split": {k: percentiles(v)[0] for k, v in split.items()},
           "overhead": percentiles(overhead)[0], "share": share, "conv": percentiles(cst["step_time_s"][1:]),
           "conv_iterations": statistics.median(cst["iterations"][1:]),
           "conv_status": sorted(set(cst["status"])), "fallbacks": st["fallbacks"] + cst["fallbacks"],
           "rti_vs_conv": plan_difference(model, rti_plans, conv_plans), "cpu": cpu_ms}
    if peer:
        ip_plans = others[1]
        out.update(ipopt=percentiles(ipopt.times[1:]), ipopt_build=ipopt.build_s, nlp_size=ipopt.nlp_size,
                   ipopt_iterations=statistics.median(ipopt.iterations[1:]),
                   ipopt_status=sorted(set(ipopt.statuses)),
                   conv_vs_ipopt=plan_difference(model, conv_plans, ip_plans),
                   rti_vs_ipopt=plan_difference(model, rti_plans, ip_plans))
    return out


def profile(problem, schedule, H, steps):
    """cProfile of the RTI steps (only) at horizon H, and the work counted per step."""
    import cProfile
    import pstats

    pr = cProfile.Profile()
    work = []

    def count(mpc):
        c = getattr(mpc, "_solver", None)           # the MPC's SCP solver (a private member)
        if c is not None:
            c = c.counters
            work.append((c.qp_iterations, c.corrections, c.accepted))

    mpc = closed_loop(problem, schedule, MPCSettings(horizon=H), steps, profiler=pr, on_step=count)[0]
    t = np.asarray(mpc.stats["step_time_s"])
    print(f"\ncProfile of {steps} RTI steps at H = {H} (the MPC's step only; median step "
          f"{np.median(t) * 1e3:.2f} ms under the profiler)")
    if work:
        w = np.asarray(work[1:], float)
        print(f"per step after the first: OSQP iterations median {np.median(w[:, 0]):.0f} (max {w[:, 0].max():.0f}), "
              f"second-order corrections {w[:, 1].mean():.2f}, accepted steps {w[:, 2].mean():.2f}")
    stats = pstats.Stats(pr)
    stats.sort_stats("tottime").print_stats(15)
    stats.sort_stats("cumulative").print_stats(30)


def main(steps=20, horizons=(20, 40, 80), profile_horizon=None):
    t_start = time.perf_counter()
    sc, problem, schedule = scenario()
    model = problem.model
    print(f"{sc.name}: rigid body, {model.n_x} states, controls {model.control_names}; offline optimum "
          f"N = {problem.N}, tf = {problem.tf:g} s ({time.perf_counter() - t_start:.1f} s)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} CPUs, load average {load:.1f} (wall times; other processes slow them)")
    print(f"closed loop on the model: {steps} cycles of {sc.run.cycle:g} s, estimate error "
          f"{ESTIMATE_ERROR:g} x_scale; the first step (set-up) left out of the times")
    try:
        import casadi
        f = rigid_body_dynamics(model.params)
        err, mag = check_dynamics(f, model)
        print(f"CasADi {casadi.__version__}: f vs RigidBodyModel.f at 20 random points: max |diff| {err:.1e} "
              f"(|f| up to {mag:.2g}) -> {'ok' if err <= 1e-10 else 'MISMATCH'}")
        peer = err <= 1e-10
        if not peer:
            print("the CasADi model does not match: peer left out")
    except ImportError:
        print("CasADi not installed (pip install '.[bench]'): MPC only, no IPOPT peer")
        peer = False
    rows = []
    for H in horizons:
        r = bench_horizon(problem, schedule, H, steps, peer)
        rows.append(r)
        line = (f"H = {H:3d}: RTI {r['rti'][0]:.2f}/{r['rti'][1]:.2f} ms, converged {r['conv'][0]:.1f} ms "
                f"({r['conv_iterations']} SCP iterations, {r['conv_status']}), fallbacks {r['fallbacks']}")
        if peer:
            n_z, n_g = r["nlp_size"]
            line += (f"; IPOPT build {r['ipopt_build'] * 1e3:.0f} ms ({n_z} variables, {n_g} constraints), "
                     f"{r['ipopt_iterations']} iterations, {r['ipopt_status']}")
        print(line, flush=True)
    print()
    head = (f"{'H':>4} {'RTI med':>8} {'RTI p95':>8} {'lin':>6} {'asm':>6} {'QP':>7} {'other':>6} "
            f"{'conv med':>9}")
    if peer:
        head += f" {'IPOPT med':>10} {'IPOPT p95':>10} {'IPOPT/RTI':>10}"
    print(head + "   [ms]")
    for r in rows:
        s = r["split"]
        line = (f"{r['H']:>4} {r['rti'][0]:>8.2f} {r['rti'][1]:>8.2f} {s['linearise']:>6.2f} {s['assemble']:>6.2f} "
                f"{s['solve']:>7.2f} {r['overhead']:>6.2f} {r['conv'][0]:>9.1f}")
        if peer:
            line += f" {r['ipopt'][0]:>10.2f} {r['ipopt'][1]:>10.2f} {r['ipopt'][0] / r['rti'][0]:>10.2f}"
        print(line)
    print("(lin, asm, QP, other: medians of the RTI step's split; other = the rest of step())")
    for r in rows:
        sh = r["share"]
        print(f"  H = {r['H']:3d}: share of the summed RTI step time: linearise {sh['linearise']:.0f}%, "
              f"assemble {sh['assemble']:.0f}%, QP {sh['solve']:.0f}%, other {sh['other']:.0f}%")
    print("CPU (process) time medians, less sensitive to other processes than wall time [ms]:")
    for r in rows:
        c = r["cpu"]
        line = f"  H = {r['H']:3d}: RTI {c[0]:.2f}, converged {c[1]:.1f}"
        if peer:
            line += f", IPOPT {c[2]:.2f}, IPOPT/RTI {c[2] / c[0]:.2f}"
        print(line)
    print("\nagreement over all steps (states / controls: max |difference| / model scale):")
    for r in rows:
        dx, du, du0 = r["rti_vs_conv"]
        print(f"  H = {r['H']:3d}  RTI vs converged MPC: states {dx:.1e}, controls {du:.1e}")
        if peer:
            dx, du, du0 = r["conv_vs_ipopt"]
            ok = dx <= TIGHT and du <= TIGHT
            print(f"         converged MPC vs IPOPT: states {dx:.1e}, controls {du:.1e} "
                  f"-> {'same optimum' if ok else 'DIFFERENT'} (tolerance {TIGHT:g})")
            dx, du, du0 = r["rti_vs_ipopt"]
            med, big = du0
            print(f"         RTI vs IPOPT: states {dx:.1e}, controls {du:.1e}; first control median/max UX "
                  f"{med[0] * 1e6:.2f}/{big[0] * 1e6:.2f} um/s, UW {med[1] * 1e3:.2f}/{big[1] * 1e3:.2f} mN/s "
                  f"(limits {problem.u_hi[0] * 1e6:.0f} um/s, {problem.u_hi[1] * 1e3:.0f} mN/s)")
    if profile_horizon is not None:
        profile(problem, schedule, profile_horizon, steps)
    print(f"\ntotal {time.perf_counter() - t_start:.1f} s")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20, help="MPC steps (cycles) per horizon, >= 3")
    ap.add_argument("--horizons", type=int, nargs="+", default=[20, 40, 80], help="horizons [intervals], >= 2")
    ap.add_argument("--profile", type=int, default=None, metavar="H",
                    help="also run cProfile on the RTI loop at horizon H")
    a = ap.parse_args()
    if a.steps < 3:
        ap.error(f"--steps must be >= 3, got {a.steps}")
    if min(a.horizons) < 2:
        ap.error(f"--horizons must be >= 2 intervals, got {a.horizons}")
    main(a.steps, tuple(a.horizons), a.profile)
