"""The closed loop (sim.closed_loop), its baselines, metrics and ``glidermpc simulate``.

Measured (printed with ``pytest -s``) on slocum-shallow, figures from the run that wrote this
file, are listed in the docstrings of the tests that print them.
"""
import dataclasses
import json
import math

import numpy as np
import pytest

from sim.closed_loop import calm_scenario, run_closed_loop
from sim.controllers import OpenLoopReplay, SlocumPD
from sim.metrics import evaluate
from sim.planning import actuator_bounds, offline_problem, offline_schedule
from sim.scenario import load_scenario

CC = 1e-6


@pytest.fixture(scope="module")
def shallow():
    return load_scenario("slocum-shallow")


@pytest.fixture(scope="module")
def plan(shallow):
    """The offline optimum of slocum-shallow on 30 intervals (2 s each), and its problem."""
    problem = offline_problem(shallow, N=30)
    sched = offline_schedule(shallow, problem=problem)
    assert sched.status == "converged"
    return problem, sched


class Probe:
    """Records what the loop hands it; returns a fixed command, changed from one cycle on."""

    name = "probe"

    def __init__(self, base, change_at=None, change=(0.0, 0.0)):
        self.base, self.change_at, self.change = np.asarray(base, float), change_at, np.asarray(change, float)
        self.calls = []

    def step(self, t, x_hat):
        self.calls.append((t, np.array(x_hat)))
        k = len(self.calls) - 1
        return self.base + (self.change if self.change_at is not None and k >= self.change_at else 0.0)


def test_offline_problem_bounds_are_the_actuator_limits(shallow, plan):
    problem, sched = plan
    ratio = shallow.battery.mass / shallow.vehicle.m
    k = shallow.vehicle.g * shallow.pump.rho_ref
    assert problem.u_hi[0] == pytest.approx(ratio * 0.15 * 0.0254)
    assert problem.u_hi[1] == pytest.approx(k * 40 * CC)
    assert problem.x_hi[5] == pytest.approx(ratio * 0.0254) and problem.x_lo[4] == pytest.approx(-k * 230 * CC)
    assert problem.x_hi[1] == pytest.approx(math.radians(7.0))
    from sim.planning import plan_duration

    # the plan ends at settle_s (reached by then, held to the end), within run.duration
    assert problem.tf == plan_duration(shallow) == shallow.success.settle <= shallow.run.duration
    np.testing.assert_allclose(problem.x0, shallow.boundary_states()[0])
    np.testing.assert_allclose(problem.xf, shallow.boundary_states()[1])
    # the optimum respects them
    u = sched.control_at(np.linspace(0, problem.tf, 241))
    assert np.all(np.abs(u) <= problem.u_hi * (1 + 1e-6) + 1e-12)
    assert np.all(np.abs(sched.X[:, 1]) <= problem.x_hi[1] + 1e-6)
    assert actuator_bounds(shallow)["pump_rate_max"] == pytest.approx(problem.u_hi[1])


def test_delay_is_honest(shallow):
    """The command computed at t_k acts from t_k on: the truth at t_k does not depend on it."""
    sc = calm_scenario(shallow)
    dt = sc.run.cycle
    j = 5
    runs = {}
    for delay in (0, 1):
        for changed in (False, True):
            p = Probe((0.0, 0.0), change_at=j if changed else None, change=(0.0, -0.05))
            r = run_closed_loop(sc, p, seed=0, estimator="perfect", delay_cycles=delay)
            runs[delay, changed] = (r, p)
    r0, p0 = runs[0, False]
    assert [c[0] for c in p0.calls] == pytest.approx([k * dt for k in range(15)])
    for k, (t, xh) in enumerate(p0.calls):           # the controller sees the state at t_k, not later
        np.testing.assert_allclose(xh, r0.x_true[k], atol=1e-12)
    for delay in (0, 1):
        a, b = runs[delay, False][0], runs[delay, True][0]
        first = j + delay                             # first cycle flown with the changed command
        np.testing.assert_array_equal(a.x_true[:first + 1], b.x_true[:first + 1])
        assert abs(b.x_true[first + 1, 4] - a.x_true[first + 1, 4]) == pytest.approx(0.05 * dt, rel=1e-9)
        assert b.u_applied[first][1] != a.u_applied[first][1]
        np.testing.assert_array_equal(b.u_sent[:first], a.u_sent[:first])


def test_estimate_uses_only_past_samples(shallow):
    """With the EKF, the estimate handed over at t_k is the same whatever is commanded at t_k."""
    runs = []
    for changed in (False, True):
        p = Probe((0.0, 0.0), change_at=6 if changed else None, change=(1e-4, -0.05))
        runs.append(run_closed_loop(shallow, p, seed=4))
    a, b = runs
    np.testing.assert_array_equal(a.x_hat[:7], b.x_hat[:7])
    assert not np.allclose(a.x_hat[7], b.x_hat[7])
    assert a.ekf_counts["depth"]["used"] >= 14


def test_open_loop_replay_flies_the_offline_optimum_when_calm(shallow, plan):
    """Calm water, exact sensors, true state: the replayed cycle means keep the optimum's path.

    Measured: largest deviation over the 15 cycles V 1.4 mm/s, alpha 0.15 deg, theta 0.21 deg.
    """
    _, sched = plan
    r = run_closed_loop(shallow, OpenLoopReplay(sched, shallow.run.cycle), seed=0, calm=True, estimator="perfect")
    dev = np.abs(np.asarray(sched.state_at(r.t)) - r.x_true).max(axis=0)
    print(f"\nopen-loop replay vs optimum (calm): V {dev[0] * 1e3:.2f} mm/s, alpha {math.degrees(dev[1]):.3f} deg, "
          f"theta {math.degrees(dev[2]):.3f} deg, W {dev[4]:.2e} N")
    assert dev[0] < 0.005 and dev[1] < math.radians(0.5) and dev[2] < math.radians(0.5)
    assert dev[4] < 1e-9 and dev[5] < 1e-9           # a cycle mean moves the actuators exactly
    m = evaluate(r)
    assert m["success"] and m["climb_reached"] and not m["reasons"]


@pytest.mark.slow
def test_baselines_run_and_report_metrics(shallow, plan):
    """Both baselines fly slocum-shallow with the EKF; the metrics add up independently."""
    _, sched = plan
    g, rho = shallow.vehicle.g, shallow.pump.rho_ref
    x0, xf = shallow.boundary_states()
    for ctrl in (SlocumPD(shallow), OpenLoopReplay(sched, shallow.run.cycle)):
        r = run_closed_loop(shallow, ctrl, seed=2)
        m = r.metrics()
        assert r.error is None and r.completed_cycles == 15
        json.dumps(m, allow_nan=True)
        for key in ("success", "max_abs_alpha_deg", "depth_overshoot_m", "pump_volume_cc", "pump_energy_j",
                    "fallbacks", "terminal_error", "estimation_rmse", "clipping"):
            assert key in m
        assert set(m["terminal_error"]) == {"V_mps", "theta_deg", "alpha_deg", "W_N"}
        # pump volume: the applied rates over the cycles
        vol = np.sum(np.abs(r.u_applied[:, 1]) / (g * rho)) * shallow.run.cycle
        assert m["pump_volume_cc"] == pytest.approx(vol * 1e6, rel=1e-9)
        # pump energy between the shallowest and deepest absolute pressure times the volume pushed out
        out = np.sum(np.maximum(-r.u_applied[:, 1], 0.0) / (g * rho)) * shallow.run.cycle
        z = r.position_fine[:, 1]
        p = 101325.0 + shallow.ocean.rho_surface * g * np.array([z.min(), z.max()])
        assert p[0] * out * (1 - 1e-9) <= m["pump_energy_j"] <= p[1] * out * (1 + 1e-9)
        assert m["max_abs_alpha_deg"] >= math.degrees(abs(x0[1])) - 1e-9
        assert m["depth_overshoot_m"] == pytest.approx(max(0.0, z.max() - shallow.run.z0))
        te = r.x_cycle_end[-1] - xf                  # t = tf is the last cycle instant (before its kick)
        assert m["terminal_error"]["W_N"] == pytest.approx(te[4], abs=1e-12)
        rmse = m["estimation_rmse"]
        assert rmse["theta_deg"] < 1.0 and rmse["z_m"] < 0.05
        print(f"\n{ctrl.name} seed 2: success {m['success']}, peak |alpha| {m['max_abs_alpha_deg']:.2f} deg, "
              f"terminal {m['terminal_error']}, pump {m['pump_volume_cc']:.0f} cc {m['pump_energy_j']:.0f} J")
        if ctrl.name == "slocum-pd":
            # the report's fixed pump rate moves exactly the dive-to-climb volume
            assert m["pump_volume_cc"] == pytest.approx(abs(xf[4] - x0[4]) / (g * rho) * 1e6, rel=1e-6)
            assert ctrl.stats["corrections"] > 0 and ctrl.stats["deadband_holds"] > 0


@pytest.mark.slow
def test_sensor_dropouts_mid_manoeuvre_do_not_crash_the_loop(shallow, plan):
    """All samples lost from 16 s to 36 s, and random NaN / missing / stuck readings throughout."""
    _, sched = plan
    s = shallow.sensors
    faulty = {n: dataclasses.replace(getattr(s, n), p_missing=0.15, p_nan=0.1, p_stuck=0.05, stuck_duration=12.0)
              for n in ("depth", "pitch", "bladder_volume", "battery_position")}
    sc = dataclasses.replace(shallow, sensors=dataclasses.replace(s, **faulty))
    for ctrl in (SlocumPD(sc), OpenLoopReplay(sched, sc.run.cycle)):
        r = run_closed_loop(sc, ctrl, seed=5, dropouts=[(16.0, 36.0)])
        m = r.metrics()
        assert r.error is None and r.completed_cycles == 15
        assert np.all(np.isfinite(r.x_hat)) and np.all(np.isfinite(r.u_cmd))
        assert r.world_counts["dropped"] >= 4 * 5
        assert sum(c["nan"] for c in r.ekf_counts.values()) > 0
        assert all(math.isfinite(v) for v in m["terminal_error"].values())
    with pytest.raises(ValueError, match="dropouts"):
        run_closed_loop(sc, SlocumPD(sc), dropouts=[(1.0,)])


@pytest.mark.slow
def test_pump_too_slow_for_tf_never_reports_success(shallow, plan):
    """A 2 cc/s pump cannot move the 295 cc from dive to climb glide in 60 s (it needs 6.1 cc/s by settle)."""
    _, sched = plan
    sc = dataclasses.replace(shallow, pump=dataclasses.replace(shallow.pump, rate_max=2 * CC))
    # both flight computers believe in the 40 cc/s pump: the PD commands its rate, the plan its own
    pd = SlocumPD(sc, pump_rate=shallow.vehicle.g * shallow.pump.rho_ref * shallow.pump.rate_max)
    for ctrl in (pd, OpenLoopReplay(sched, sc.run.cycle)):
        m = run_closed_loop(sc, ctrl, seed=3).metrics()
        assert not m["success"] and not m["climb_reached"]
        # the pilot's buoyancy criterion: the bladder never reaches the commanded climb volume
        assert any("climb not reached" in r and "bladder" in r for r in m["reasons"])
        assert any("pump rate limit" in d for d in m["diagnosis"])
        need = abs(sc.boundary_states()[1][4] - sc.boundary_states()[0][4]) / (sc.vehicle.g * sc.pump.rho_ref) / (2 * CC)
        assert any(f"the pump needs {need:.1f} s at its rate limit" in d for d in m["diagnosis"])
        assert m["clipping"]["pump"]["rate_clipped"] > 0
        assert abs(m["pilot_error"]["bladder_cc"]) > sc.success.buoyancy_tol / CC


def test_calm_scenario_switches_off_what_it_says(shallow):
    sc = calm_scenario(shallow)
    assert sc.ocean.iw_rms == 0 and sc.ocean.pycnocline_drho == 0 and sc.ocean.turbulence_rms == 0
    assert sc.plant.compressibility == 0 and sc.sensors.depth.noise == 0 and sc.sensors.pitch.resolution == 0
    assert sc.ocean.rho_surface == sc.pump.rho_ref
    noisy = calm_scenario(shallow, noise=True)
    assert noisy.sensors == shallow.sensors and noisy.ocean.iw_rms == 0
    r = run_closed_loop(shallow, Probe((0.0, 0.0)), seed=0, calm=True, estimator="perfect")
    x0 = shallow.boundary_states()[0]
    np.testing.assert_allclose(r.x_true[-1], x0, atol=1e-9)      # a steady glide stays steady


def test_bad_arguments_are_named(shallow):
    with pytest.raises(ValueError, match="estimator"):
        run_closed_loop(shallow, SlocumPD(shallow), estimator="magic")
    with pytest.raises(ValueError, match="delay_cycles"):
        run_closed_loop(shallow, SlocumPD(shallow), delay_cycles=-1)
    with pytest.raises(TypeError, match="step"):
        run_closed_loop(shallow, object())
    with pytest.raises(ValueError, match="kp"):
        SlocumPD(shallow, kp=-1.0)


def test_a_controller_returning_nan_ends_the_run_without_success(shallow):
    r = run_closed_loop(shallow, Probe((math.nan, 0.0)), seed=0)
    m = r.metrics()
    assert r.error is not None and "controller returned" in r.error
    assert not m["success"] and any("stopped early" in x for x in m["reasons"])


@pytest.mark.slow
def test_simulate_cli_writes_json_and_plot(tmp_path, capsys):
    from glidermpc.cli import main

    j, png = tmp_path / "m.json", tmp_path / "f.png"
    code = main(["simulate", "--controller", "slocum-pd", "--seed", "2", "--json", str(j), "--plot", str(png)])
    out = capsys.readouterr()
    data = json.loads(j.read_text())
    assert code == (0 if data["success"] else 1)
    assert "peak |alpha|" in out.out
    for key in ("success", "max_abs_alpha_deg", "depth_overshoot_m", "pump_volume_cc", "pump_energy_j", "fallbacks"):
        assert key in data
    assert set(data["terminal_error"]) == {"V_mps", "theta_deg", "alpha_deg", "W_N"}
    assert {"V_mps", "alpha_deg", "theta_deg", "W_N", "z_m", "w_cmps"} <= set(data["estimation_rmse"])
    assert "mpc_step_time_s" in data
    assert len(data["series"]["t_s"]) == 16
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if not data["success"]:
        assert "glidermpc simulate:" in out.err
    assert main(["simulate", "--scenario", "no-such", "--controller", "slocum-pd"]) == 2


class StubMPC:
    """A stand-in with the MPC's verb and bookkeeping: replays a schedule, 'fails' on request."""

    name = "stub-mpc"

    def __init__(self, sched, cycle):
        self.inner = OpenLoopReplay(sched, cycle)
        self.reference = sched
        self.stats = {"step_time_s": [], "fallbacks": 0, "iterations": [], "violation": []}
        self.plan = None
        self._fail = 0

    def inject_failure(self, n=1):
        self._fail += n

    def step(self, t, x_hat):
        u = self.inner.step(t, x_hat)
        if self._fail:
            self._fail -= 1
            self.stats["fallbacks"] += 1
        self.stats["step_time_s"].append(1e-3 * (1 + len(self.stats["step_time_s"])))
        self.stats["violation"].append(0.0)
        tt = np.linspace(t, t + 8.0, 3)
        self.plan = (tt, np.asarray(self.reference.state_at(np.minimum(tt, 60.0))), np.zeros((3, 2)))
        return u


@pytest.mark.slow
def test_controller_bookkeeping_reaches_the_metrics(shallow, plan, tmp_path):
    """Step times, fallbacks and plans of an MPC-like controller are recorded and summarised."""
    from sim.figures import plot_closed_loop

    _, sched = plan
    stub = StubMPC(sched, shallow.run.cycle)
    stub.inject_failure(2)
    r = run_closed_loop(shallow, stub, seed=1, estimator="perfect")
    m = r.metrics()
    assert m["fallbacks"] == 2 and any("fell back" in d for d in m["diagnosis"])
    st = m["mpc_step_time_s"]
    assert st["max"] == pytest.approx(15e-3) and st["median"] == pytest.approx(8e-3)
    assert st["p95"] == pytest.approx(np.percentile(np.arange(1, 16) * 1e-3, 95))
    assert len(r.plans) == 15 and r.plans[3][0] == pytest.approx(12.0)
    assert m["controller_step_time_s"]["max"] > 0
    plot_closed_loop(tmp_path / "stub.png", r, m)
    assert (tmp_path / "stub.png").stat().st_size > 10_000


@pytest.mark.slow
def test_campaign_summary_is_the_per_seed_metrics(shallow, plan):
    from sim.campaign import format_summary, run_campaign

    problem, sched = plan
    seen = []
    camp = run_campaign(shallow, controllers=("open-loop", "slocum-pd"), seeds=[0, 1], schedule=sched,
                        problem=problem, progress=lambda *a: seen.append(a[:4]))
    assert seen == [(1, 4, "open-loop", 0), (2, 4, "slocum-pd", 0), (3, 4, "open-loop", 1), (4, 4, "slocum-pd", 1)]
    for name, runs in camp["per_run"].items():
        s = camp["summary"][name]
        assert s["n"] == 2 and s["success_rate"] == np.mean([r["success"] for r in runs])
        assert s["max_abs_alpha_deg"]["max"] == max(r["max_abs_alpha_deg"] for r in runs)
        assert [r["seed"] for r in runs] == [0, 1]
    # the same seed flies the same world: open-loop seed 0 again gives the same metrics
    again = run_closed_loop(shallow, OpenLoopReplay(sched, shallow.run.cycle), seed=0).metrics()
    assert again["terminal_error"] == camp["per_run"]["open-loop"][0]["terminal_error"]
    assert "open-loop" in format_summary(camp)
    with pytest.raises(ValueError, match="controllers"):
        run_campaign(shallow, controllers=("pid",), seeds=[0])


# -- the MPC (glidermpc.ocp.mpc) in the loop ------------------------------------------------------

N_SEEDS = 20


@pytest.fixture(scope="module")
def make_mpc(shallow, plan):
    from glidermpc.ocp.mpc import MPC, MPCSettings
    from sim.controllers import MPCController

    problem, sched = plan

    def make(problem=problem, depth_max=None, offset_free=True, **settings):
        """The MPC make_controller flies (offset-free: it reads the filter's biases), or the plain one."""
        from glidermpc.glider.models.depth import depth_limit
        from sim.controllers import make_controller

        settings.setdefault("cycle", 4.0)
        if offset_free:
            return make_controller("mpc", shallow, schedule=sched, problem=problem,
                                   mpc_settings=MPCSettings(**settings), depth_max=depth_max)
        path = depth_limit(problem.model, depth_max) if depth_max is not None else None
        return MPCController(MPC(problem, sched, settings=MPCSettings(**settings), path=path), reference=sched)

    return make


def _normalised_terminal_error(m):
    """Largest terminal error as a fraction of its tolerance."""
    return max(abs(m["terminal_error"][k]) / m["terminal_tolerance"][k] for k in m["terminal_error"])


def test_mpc_reproduces_the_offline_optimum_when_calm(shallow, plan, make_mpc):
    """No noise, no disturbances, the true state: the MPC flies the optimum's path.

    Measured: largest deviation V 0.36 mm/s, alpha 0.063 deg, theta 0.023 deg, W 0.026 N,
    Xcm 0.026 mm; no fallback.
    """
    _, sched = plan
    r = run_closed_loop(shallow, make_mpc(), seed=0, calm=True, estimator="perfect")
    dev = np.abs(np.asarray(sched.state_at(r.t)) - r.x_true).max(axis=0)
    m = r.metrics()
    print(f"\nMPC vs optimum (calm, true state): V {dev[0] * 1e3:.2f} mm/s, alpha {math.degrees(dev[1]):.3f} deg, "
          f"theta {math.degrees(dev[2]):.3f} deg, W {dev[4]:.4f} N, Xcm {dev[5] * 1e3:.3f} mm; "
          f"step median {m['mpc_step_time_s']['median'] * 1e3:.2f} ms, fallbacks {m['fallbacks']}")
    assert r.error is None and m["fallbacks"] == 0
    assert dev[0] < 0.005 and dev[1] < math.radians(0.5) and dev[2] < math.radians(0.5)
    assert dev[4] < 0.05 and dev[5] < 2e-4
    assert m["success"]


#: The EKF of the seeds tests: estimator_config's own (its net-weight-bias walk is a tenth of the
#: one that covers the whole pycnocline in one crossing; with the full one the W estimate zigzags
#: cycle to cycle and the MPC, chasing it, missed the climb on seed 11: theta +2.15 deg vs 2).
EKF_SEEDS = {}


@pytest.fixture(scope="module")
def shallow_seeds(shallow, plan, make_mpc):
    """MPC and open-loop replay flown on the same 20 slocum-shallow worlds."""
    _, sched = plan
    mpc_m, ol_m = [], []
    for seed in range(N_SEEDS):
        mpc_m.append(run_closed_loop(shallow, make_mpc(), seed=seed, ekf_overrides=EKF_SEEDS).metrics())
        ol_m.append(run_closed_loop(shallow, OpenLoopReplay(sched, shallow.run.cycle), seed=seed,
                                    ekf_overrides=EKF_SEEDS).metrics())
    e_mpc = np.array([_normalised_terminal_error(m) for m in mpc_m])
    e_ol = np.array([_normalised_terminal_error(m) for m in ol_m])
    rate = lambda ms: np.mean([m["success"] for m in ms])  # noqa: E731
    steps = np.concatenate([[m["mpc_step_time_s"]["median"]] for m in mpc_m])
    print(f"\nslocum-shallow, {N_SEEDS} seeds: success MPC {100 * rate(mpc_m):.0f}%, open loop {100 * rate(ol_m):.0f}%; "
          f"peak |alpha| MPC {max(m['max_abs_alpha_deg'] for m in mpc_m):.2f} deg, open loop "
          f"{max(m['max_abs_alpha_deg'] for m in ol_m):.2f} deg; terminal error / tolerance (median, max) "
          f"MPC {np.median(e_mpc):.2f}, {e_mpc.max():.2f}; open loop {np.median(e_ol):.2f}, {e_ol.max():.2f}; "
          f"MPC better on {int(np.sum(e_mpc < e_ol))} of {N_SEEDS} seeds; fallbacks "
          f"{sum(m['fallbacks'] for m in mpc_m)}; MPC step median of medians {np.median(steps) * 1e3:.1f} ms")
    return mpc_m, ol_m, e_mpc, e_ol


@pytest.mark.slow
def test_mpc_keeps_the_margin_and_reaches_the_climb_on_every_seed(shallow_seeds):
    """slocum-shallow, EKF in the loop, 20 seeds (see EKF_SEEDS for the filter's tuning).

    Measured: MPC 100 % success, peak |alpha| 6.66 deg (margin 7), no fallbacks, step median
    4.4 ms (median over seeds, 2 shared cores).
    """
    mpc_m = shallow_seeds[0]
    for m in mpc_m:
        assert m["time_beyond_margin_s"] == 0.0, (m["seed"], m["reasons"])
        assert m["climb_reached"], (m["seed"], m["reasons"], m["diagnosis"])


@pytest.mark.slow
def test_open_loop_replay_does_as_well_as_the_mpc_when_the_plan_is_right(shallow_seeds):
    """slocum-shallow without uncertainty: the plan's vehicle is the truth's, so open loop
    succeeds as often as the MPC; the claim "measurably worse" is tested on the uncertain
    scenario below. Measured: both succeed on the 20 seeds."""
    mpc_m, ol_m, e_mpc, e_ol = shallow_seeds
    assert np.mean([m["success"] for m in ol_m]) >= 0.9


@pytest.mark.slow
def test_open_loop_replay_fails_or_does_measurably_worse_on_the_same_seeds_when_uncertain():
    """slocum-shallow-uncertain (a glider the planner got wrong, drawn per seed), 40 paired seeds,
    rates from the recorded runs (sim.campaign.run_one rows): open-loop replay and slocum-pd
    succeed measurably less often than the offset-free MPC (exact McNemar, p < 0.01).

    Measured (``glidermpc campaign --scenario slocum-shallow-uncertain --seeds 100``): MPC 99 %
    (Wilson 94.6-99.8 %; seed 50 misses the climb pitch by 2.46 deg), open loop 24 %, slocum-pd
    26 %; McNemar p 5e-23 and 2e-22.
    """
    from sim.campaign import mcnemar_exact, run_one

    sc = load_scenario("slocum-shallow-uncertain")
    problem = offline_problem(sc)
    sched = offline_schedule(sc, problem=problem)
    rows = {c: [run_one(sc, c, seed, sched, problem) for seed in range(40)] for c in ("mpc", "open-loop", "slocum-pd")}
    ok = {c: np.array([r["success"] for r in rs]) for c, rs in rows.items()}
    print(f"\nslocum-shallow-uncertain, 40 seeds: success " + ", ".join(f"{c} {v.mean():.0%}" for c, v in ok.items()))
    for other in ("open-loop", "slocum-pd"):
        b = int(np.sum(ok["mpc"] & ~ok[other]))
        c = int(np.sum(~ok["mpc"] & ok[other]))
        assert b > c and mcnemar_exact(b, c) < 0.01, (other, b, c)
    assert all(not r["error"] for rs in rows.values() for r in rs)


@pytest.mark.slow
def test_injected_solver_failure_falls_back_and_the_flight_continues(shallow, make_mpc):
    class FailAt:
        name = "mpc"

        def __init__(self, ctrl, k, n):
            self.ctrl, self.k, self.n, self.calls = ctrl, k, n, 0
            self.reference = ctrl.reference

        def step(self, t, x_hat):
            if self.calls == self.k:
                self.ctrl.inject_failure(n=self.n)
            self.calls += 1
            return self.ctrl.step(t, x_hat)

        @property
        def stats(self):
            return self.ctrl.stats

        @property
        def plan(self):
            return self.ctrl.plan

    r = run_closed_loop(shallow, FailAt(make_mpc(), k=5, n=2), seed=3)
    m = r.metrics()
    print(f"\ninjected 2 QP failures at cycle 5: fallbacks {m['fallbacks']}, success {m['success']}, "
          f"terminal {m['terminal_error']}")
    assert r.error is None and r.completed_cycles == 15
    assert 1 <= m["fallbacks"] <= 2
    assert any("fell back" in d for d in m["diagnosis"])
    assert np.all(np.isfinite(r.u_cmd))


@pytest.mark.slow
def test_mpc_with_a_pump_too_slow_for_tf_never_reports_success(shallow, plan, make_mpc):
    """The MPC holds the pump at its 2 cc/s limit and, when the climb is out of reach, keeps the
    stall margin rather than pitch up while heavy: it tracks the plan on the bladder's clock (the
    plan's time at the bladder's progress, OffsetFreeMPC._clock), so the pitch waits for the
    buoyancy; its first plans need virtual control (the 40 cc/s plan's pump rates), which it
    reports. Measured: peak |alpha| 3.60 deg, the clock at 14.1 s on the last cycle (t = 56 s). Tracked by the clock
    instead the MPC pitched the still heavy glider to the climb and reached 13.4 deg (15.2 deg
    with the unstable 1 s prediction substep; with one iteration per step and no rescue, 37 deg)."""
    sc = dataclasses.replace(shallow, pump=dataclasses.replace(shallow.pump, rate_max=2 * CC))
    ctrl = make_mpc(problem=offline_problem(sc, N=30))
    r = run_closed_loop(sc, ctrl, seed=3)
    m = r.metrics()
    t_last, tau_last = ctrl.clock_log[-1]
    print(f"\nbladder clock at t = {t_last:g} s: {tau_last:.1f} s")
    assert tau_last < t_last - 4 * sc.run.cycle                 # far behind the plan, and said so
    print(f"\nMPC, 2 cc/s pump: peak |alpha| {m['max_abs_alpha_deg']:.2f} deg, reported violation "
          f"{m['max_violation']}; reasons {m['reasons']}; diagnosis {m['diagnosis']}")
    assert not m["success"] and not m["climb_reached"]
    assert any("bladder" in x for x in m["reasons"])            # the pilot's buoyancy criterion
    assert m["max_abs_alpha_deg"] < math.degrees(sc.success.alpha_margin)
    assert m["time_beyond_margin_s"] == 0.0
    assert m["max_violation"] is not None and m["max_violation"] > 1e-3


@pytest.mark.slow
def test_in_slocum_pycnocline_the_mpc_keeps_the_margin_and_succeeds_at_least_as_often_as_open_loop():
    """Inflecting above a sharp pycnocline, 20 seeds, the same worlds, the EKF of EKF_SEEDS.

    On the rebuilt scenario (the calibrated Slocum, success as a pilot means it: the commanded
    climb pitch and bladder) open-loop replay sets the bladder exactly and succeeds too, so the
    old claim "the MPC succeeds more often here" no longer holds; it is tested where the plan is
    wrong, on slocum-shallow-uncertain (the slow paired test above). Here the offset-free MPC must
    succeed on every seed, never leave the stall margin, and do at least as well as open loop
    (campaign of 100 seeds: both 100 %, slocum-pd 69 %).
    """
    from glidermpc.ocp.mpc import MPCSettings
    from sim.controllers import make_controller

    sc = load_scenario("slocum-pycnocline")
    problem = offline_problem(sc, N=30)
    sched = offline_schedule(sc, problem=problem)
    mpc_m, ol_m = [], []
    for seed in range(N_SEEDS):
        ctrl = make_controller("mpc", sc, schedule=sched, problem=problem, mpc_settings=MPCSettings(cycle=sc.run.cycle))
        mpc_m.append(run_closed_loop(sc, ctrl, seed=seed, ekf_overrides=EKF_SEEDS).metrics())
        ol_m.append(run_closed_loop(sc, OpenLoopReplay(sched, sc.run.cycle), seed=seed,
                                    ekf_overrides=EKF_SEEDS).metrics())
    n_mpc, n_ol = sum(m["success"] for m in mpc_m), sum(m["success"] for m in ol_m)
    print(f"\nslocum-pycnocline, {N_SEEDS} seeds: success MPC {n_mpc}, open loop {n_ol}; peak |alpha| MPC "
          f"{max(m['max_abs_alpha_deg'] for m in mpc_m):.2f} deg; failed MPC seeds "
          f"{[(m['seed'], m['reasons']) for m in mpc_m if not m['success']]}")
    assert all(m["time_beyond_margin_s"] == 0.0 for m in mpc_m)
    assert n_mpc == N_SEEDS and n_mpc >= n_ol


@pytest.mark.slow
def test_mpc_that_predicts_over_a_one_cycle_delay_still_reaches_the_climb(shallow, plan):
    """A command that acts one cycle late: the MPC plans from the state predicted over the command
    already issued. Blind to the delay it over-corrects and leaves the stall margin."""
    from glidermpc.ocp.mpc import MPCSettings
    from sim.controllers import make_controller

    problem, sched = plan

    def mpc(**kw):          # the offset-free MPC (what make_controller flies): the pilot's bladder
        return make_controller("mpc", shallow, schedule=sched, problem=problem,
                               mpc_settings=MPCSettings(cycle=shallow.run.cycle, **kw))

    seeds = range(5)
    aware = [run_closed_loop(shallow, mpc(delay_cycles=1), seed=s, delay_cycles=1).metrics() for s in seeds]
    blind = run_closed_loop(shallow, mpc(), seed=0, delay_cycles=1).metrics()
    print(f"\none-cycle delay: aware success {sum(m['success'] for m in aware)}/5, peak |alpha| "
          f"{max(m['max_abs_alpha_deg'] for m in aware):.2f} deg; blind peak |alpha| {blind['max_abs_alpha_deg']:.2f} deg")
    assert all(m["success"] and m["time_beyond_margin_s"] == 0.0 for m in aware)
    assert not blind["success"] and blind["max_abs_alpha_deg"] > max(m["max_abs_alpha_deg"] for m in aware)


@pytest.mark.slow
def test_a_depth_limited_mpc_keeps_the_limit_in_the_loop(shallow, make_mpc):
    """The loop hands a depth-limited MPC the filter's depth too; the true dive stops short of it."""
    free = run_closed_loop(shallow, make_mpc(), seed=3)
    limit = shallow.run.z0 + 0.6 * free.metrics()["depth_overshoot_m"]
    r = run_closed_loop(shallow, make_mpc(depth_max=limit), seed=3)
    m = r.metrics()
    print(f"\ndepth limit {limit:.2f} m: deepest {r.position[:, 1].max():.3f} m (free {free.position[:, 1].max():.3f} m), "
          f"success {m['success']}")
    assert r.position[:, 1].max() <= limit + 0.05 < free.position[:, 1].max()
    assert m["success"]


@pytest.mark.slow
def test_simulate_cli_mpc_with_a_depth_limit(tmp_path, capsys):
    """The CLI's --depth-max-m reaches the MPC: a limit at 60 % of the free dive's overshoot holds
    (the limit is drawn from the free run, as the in-loop test above does, since the rebuilt
    scenario's dive is not the old one's)."""
    from glidermpc.cli import main

    free_json, j = tmp_path / "free.json", tmp_path / "m.json"
    base = ["simulate", "--controller", "mpc", "--seed", "3", "--intervals", "30"]
    assert main(base + ["--json", str(free_json)]) == 0
    free = json.loads(free_json.read_text())["depth_overshoot_m"]
    limit = 20.0 + 0.6 * free                                     # z0 = 20 m
    code = main(base + ["--depth-max-m", f"{limit:.3f}", "--json", str(j)])
    data = json.loads(j.read_text())
    assert code == 0 and data["success"]
    assert data["depth_overshoot_m"] < 0.6 * free + 0.05 < free
    assert data["mpc_step_time_s"]["median"] > 0 and data["fallbacks"] == 0


def test_the_stall_margin_is_tightened_by_what_the_model_may_be_wrong_by():
    """robust_alpha_margin: the nominal margin in calm water without uncertainty; with them,
    s_lo alpha_m less the root-sum-square of the weight error over the lift slope and a
    two-sigma turbulence kick over the speed, at the plan's slowest speed (tighter the slower);
    the plan's bound a tube below that."""
    import dataclasses

    from sim.planning import ALPHA_TUBE, GUST_SIGMAS, plan_alpha_margin, robust_alpha_margin

    nominal, unc = load_scenario("slocum-shallow"), load_scenario("slocum-deep-uncertain")
    calm = calm_scenario(nominal)
    assert robust_alpha_margin(calm, 0.1) == calm.success.alpha_margin
    assert plan_alpha_margin(calm, 0.1) == pytest.approx(calm.success.alpha_margin - ALPHA_TUBE)
    m = unc.success.alpha_margin
    p, r, oc = unc.vehicle, unc.uncertainty.ranges, unc.ocean
    s_lo = r["scale_CLa"][0]
    dW = p.g * math.sqrt(max(map(abs, r["ballast"])) ** 2 + (max(map(abs, r["rho_offset"])) * p.m / unc.pump.rho_ref) ** 2
                         + (max(map(abs, r["bladder_bias"])) * unc.pump.rho_ref) ** 2)
    kick = oc.turbulence_rms * math.sqrt(2 * (1 - math.exp(-unc.run.cycle / oc.turbulence_time_scale)))
    v = 0.2
    lift = p.CLa * 0.5 * p.rho * p.S * v ** 2
    assert robust_alpha_margin(unc, v) == pytest.approx(s_lo * m - math.hypot(dW / lift, GUST_SIGMAS * kick / v),
                                                        rel=1e-9)
    assert robust_alpha_margin(unc, 0.15) < robust_alpha_margin(unc, 0.2) < robust_alpha_margin(unc, 0.4) < s_lo * m
    still = dataclasses.replace(unc, ocean=dataclasses.replace(oc, turbulence_rms=0.0))
    assert robust_alpha_margin(still, v) == pytest.approx(s_lo * m - dW / lift, rel=1e-9)


@pytest.mark.slow
def test_on_the_uncertain_deep_slocum_the_mpc_keeps_the_margin_where_open_loop_fails():
    """slocum-deep-uncertain (the calibrated ammonite hull at 600 m, 4 cc/s pump, drawn per seed),
    20 paired seeds from the recorded runs: the MPC never leaves the stall margin and reaches the
    commanded climb on at least 19; open-loop replay succeeds measurably less often (exact
    McNemar, p < 0.01). Before the margin was tightened in the prediction (and the density
    error pivoted at the inflexion) the MPC succeeded on 4 of seeds 0-9, every failure past the
    7 deg margin. Measured (``glidermpc campaign --scenario slocum-deep-uncertain --seeds 100``):
    MPC 99 % (Wilson 94.6-99.8 %; seed 85, 7.38 deg for 0.5 s), open loop 23 %, slocum-pd 0 %."""
    from sim.campaign import mcnemar_exact, run_one

    sc = load_scenario("slocum-deep-uncertain")
    problem = offline_problem(sc)
    sched = offline_schedule(sc, problem=problem)
    rows = {c: [run_one(sc, c, seed, sched, problem) for seed in range(20)] for c in ("mpc", "open-loop")}
    ok = {c: np.array([r["success"] for r in rs]) for c, rs in rows.items()}
    print(f"\nslocum-deep-uncertain, 20 seeds: success " + ", ".join(f"{c} {v.mean():.0%}" for c, v in ok.items())
          + f"; MPC peak |alpha| {max(r['max_abs_alpha_deg'] for r in rows['mpc']):.2f} deg")
    assert ok["mpc"].sum() >= 19
    assert all(r["time_beyond_margin_s"] == 0.0 for r in rows["mpc"])
    b, c = int(np.sum(ok["mpc"] & ~ok["open-loop"])), int(np.sum(~ok["mpc"] & ok["open-loop"]))
    assert b > c and mcnemar_exact(b, c) < 0.01, (b, c)
