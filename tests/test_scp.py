"""The SCP pull-up: convergence, the report's branch and findings, backends, refinement, fly-out."""
import math

import numpy as np

from glidermpc.glider.models.depth import track
import pytest

from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.glider.pullup import report_problem, solve_pullup
from glidermpc.ocp.problem import OptimalControlProblem
from glidermpc.glider.units import U_from_pump_rate_ccps, pump_rate_ccps_from_U

_cache = {}


def pullup(tf=30.0, r_alpha=100.0, fixed_pump=False, N=100, solver="osqp", interp="foh", **kw):
    key = (tf, r_alpha, fixed_pump, N, solver, interp, tuple(sorted(kw.items())))
    if key not in _cache:
        prob = report_problem(tf=tf, r_alpha=r_alpha, fixed_pump=fixed_pump, N=N, **kw)
        _cache[key] = solve_pullup(prob, solver=solver, transcription=MultipleShooting(interp))
    return _cache[key]


REPORT_CASES = [(30, 100, False), (40, 100, False), (50, 100, False), (60, 100, False), (30, 10, False),
                (30, 1, False), (60, 1, False), (60, 10, False), (30, 100, True), (60, 100, True)]


@pytest.mark.parametrize("tf,r_alpha,fixed", REPORT_CASES)
def test_report_cases_converge_within_30_iterations(tf, r_alpha, fixed):
    s = pullup(tf, r_alpha, fixed)
    assert s.status == "converged", s.message
    assert s.iterations <= 30
    assert s.attempts[0]["shape"] == "dive-then-climb" and len(s.attempts) == 1   # from its first start


@pytest.mark.parametrize("tf,r_alpha,fixed", [(30, 10, False), (30, 1, False), (30, 100, True), (60, 100, True)])
def test_the_straight_line_start_converges_where_it_reaches_a_minimum(tf, r_alpha, fixed):
    # from a straight line the long-horizon weight-100 cases crawl in a worse basin (no test);
    # these converge, to the same optimum as the default start
    s = solve_pullup(report_problem(tf=tf, r_alpha=r_alpha, fixed_pump=fixed), strategy="straight", fly_out=False)
    assert s.status == "converged" and s.iterations <= 30
    assert s.cost == pytest.approx(pullup(tf, r_alpha, fixed).cost, rel=1e-6)


def test_small_alpha_weight_case_converges():
    # Ralpha = 1: the exact-Hessian NLP solver's cost, superlinearly now that the Lagrangian's
    # curvature enters the QP whole (it took 60 iterations with the curvature clipped convex)
    s = pullup(30, 1.0)
    assert s.status == "converged", s.message
    assert s.cost == pytest.approx(0.1278893, rel=1e-4)
    assert s.iterations <= 15


def test_report_cost_matches_an_independent_nlp_solution():
    # CasADi + IPOPT on the same multiple-shooting problem (N = 100, RK4, foh): J = 0.4117259
    assert pullup().cost == pytest.approx(0.4117259, rel=1e-6)


def test_default_strategy_finds_the_report_branch():
    peak_speed, depth = [], []
    for tf in (30.0, 40.0, 50.0, 60.0):
        s = pullup(tf)
        u = s.control_at(s.t)
        assert u[0, 1] > 0, "the pump makes the glider heavier first"
        assert pump_rate_ccps_from_U(u[:, 1]).min() < -2 * pump_rate_ccps_from_U(u[:, 1]).max() / 3
        peak_speed.append(s.X[:, 0].max())
        depth.append(track(s)[:, 1].max())
        gamma = s.X[:, 1]
        assert gamma.min() < s.problem.x0[1] - math.radians(20), "dives steeper before pulling up"
        assert math.degrees(np.abs(u[:, 0]).max()) < 1.5, "alpha stays far below stall"
    assert np.all(np.diff(peak_speed) > 0), peak_speed
    assert np.all(np.diff(depth) > 0), depth


def test_report_qualitative_findings():
    s = pullup()
    u = s.control_at(s.t)
    assert abs(math.degrees(u[0, 0])) < 0.2, "alpha starts near zero although the glide has 4.3 deg"
    assert 0.8 < math.degrees(np.abs(u[:, 0]).max()) < 1.3
    fixed = pullup(fixed_pump=True)
    uf = fixed.control_at(fixed.t)
    assert uf[-5:, 0].min() < 0, "the constant-pump case pushes over (negative alpha) late"
    assert fixed.X[:, 0].max() < s.X[:, 0].max(), "a constant pump rate flies slower"
    assert fixed.cost_fixed == pytest.approx(0.5 * 100 * (0.248 / 30) ** 2 * 30, rel=1e-9)


def test_backends_agree_on_the_cost():
    costs = {name: pullup(solver=name).cost for name in ("osqp", "clarabel", "cvxpy")}
    ref = costs["clarabel"]
    for name, c in costs.items():
        assert c == pytest.approx(ref, rel=1e-4), costs


def test_cost_converges_under_grid_refinement():
    costs = [pullup(N=n).cost for n in (50, 100, 200, 400)]
    d = np.abs(np.diff(costs))
    assert np.all(d[1:] < d[:-1]), costs
    order = math.log2(d[0] / d[1])
    assert order > 1.5, (costs, order)


@pytest.mark.parametrize("interp", ["foh", "zoh"])
def test_flyout_hits_the_end_conditions(interp):
    s = pullup(interp=interp)
    err = s.flyout["target_error"]
    assert abs(err["V"]) < 1e-3
    assert abs(math.degrees(err["gamma"])) < 0.05
    assert abs(err["Wt"]) < 1e-4


def test_schedule_interpolation_is_consistent_with_the_transcription():
    s = pullup()
    t_mid = 0.5 * (s.t[10] + s.t[11])
    x_mid = s.state_at(t_mid)
    assert np.all(np.abs(s.state_at(s.t[37]) - s.X[37]) < 1e-12)
    assert np.all(np.abs(x_mid - 0.5 * (s.X[10] + s.X[11])) < 5e-3)
    np.testing.assert_allclose(s.control_at(t_mid), 0.5 * (s.U[10] + s.U[11]), atol=1e-14)


def test_infeasible_pump_bound_reports_least_violation():
    s = solve_pullup(report_problem(pump_max=float(U_from_pump_rate_ccps(5.0))))
    assert s.status == "infeasible"
    assert s.violation["state"] == "Wt" and s.violation["value"] > 0.05
    # a constant rate alone needs about 41 cc/s
    assert pump_rate_ccps_from_U(0.248 / 30) == pytest.approx(41, abs=1)


def test_alpha_bound_is_respected_and_costs_more():
    free = pullup()
    bounded = pullup(alpha_max=math.radians(0.8))
    assert bounded.status == "converged"
    assert np.abs(bounded.U[:, 0]).max() <= math.radians(0.8) + 1e-9
    assert bounded.cost > free.cost


@pytest.mark.parametrize("kwargs,match", [({"tf": 0.0}, "tf"), ({"tf": -3.0}, "tf"), ({"N": 1}, "N"),
                                          ({"V0": -0.5}, "V"), ({"tf": float("nan")}, "tf"),
                                          ({"Wt0": float("nan")}, "Wt0")])
def test_bad_arguments_raise_clear_errors(kwargs, match):
    # report_problem checks each boundary condition itself (BC_RANGES) and names the argument
    with pytest.raises(ValueError, match=match):
        report_problem(**kwargs)


def test_the_problem_checks_its_boundary_states():
    """Below report_problem, the engine's problem refuses a bad x0 and says which state."""
    prob = report_problem()
    x0 = np.array(prob.x0, dtype=float)
    with pytest.raises(ValueError, match="x0"):
        OptimalControlProblem(prob.model, 30.0, np.where(np.arange(x0.size) == 2, np.nan, x0), prob.xf)
    with pytest.raises(ValueError, match=r"x0 must satisfy V > 0 m/s \(state 0\)"):
        OptimalControlProblem(prob.model, 30.0, np.where(np.arange(x0.size) == 0, -0.5, x0), prob.xf)


def test_unknown_fixed_control_and_strategy_raise():
    prob = report_problem()
    with pytest.raises(ValueError, match="fixed_controls"):
        OptimalControlProblem(prob.model, 30.0, prob.x0, prob.xf, fixed_controls={"pump": 0.0})
    with pytest.raises(ValueError, match="strategy"):
        solve_pullup(prob, strategy="psychic")


def test_shortest_tf_brackets_the_actuators_limit():
    """Actuator sizing: with the pump at 40 cc/s the constant rate itself is the limit (alpha does
    the rest), so the rate-limit bound converges; with slocum-shallow's battery and pump the
    shortest converged pull-up lies inside a bracket whose lower end fails."""
    from glidermpc.glider.pullup import rate_limit_time, shortest_feasible_tf

    U = float(U_from_pump_rate_ccps(40.0))
    r = shortest_feasible_tf(lambda tf: report_problem(tf=tf, pump_max=U, N=50), 40.0)
    assert r.outcome == "at_rate_limit" and r.tf == pytest.approx(0.248 / U, rel=1e-12)
    err = r.schedule.flyout["target_error"]
    assert abs(err["V"]) < 1e-6 and abs(err["Wt"]) < 1e-8
    assert rate_limit_time(report_problem()) == 0.0                      # nothing bounded
    with pytest.raises(ValueError, match="bounded actuator rate"):
        shortest_feasible_tf(lambda tf: report_problem(tf=tf), 30.0)   # unbounded: no shortest time
    with pytest.raises(ValueError):
        shortest_feasible_tf(lambda tf: report_problem(tf=tf, pump_max=U), 0.0)


@pytest.mark.slow
def test_shortest_tf_of_slocum_shallow_lies_in_a_converged_over_failed_bracket():
    from glidermpc.glider.pullup import shortest_feasible_tf
    from sim.planning import offline_problem
    from sim.scenario import load_scenario

    sc = load_scenario("slocum-shallow")
    r = shortest_feasible_tf(lambda tf: offline_problem(sc, N=20, tf=tf), 60.0, tol=2.0, strategy="straight")
    assert r.outcome == "found"
    lo, hi = r.bracket
    assert hi - lo <= 2.0 and r.tf == hi and r.schedule.status == "converged"
    status = {tr["tf"]: tr["status"] for tr in r.trials}
    assert status[lo] != "converged" and 10.0 < lo < hi < 40.0


def _bounded_pump_solver(tf=60.0):
    from glidermpc.glider.pullup import guess_for_shape
    from glidermpc.ocp.scp import SCPSolver

    prob = report_problem(tf=tf, pump_max=U_from_pump_rate_ccps(40.0))
    disc = MultipleShooting().discretize(prob)
    s = SCPSolver(prob, guess_for_shape("dive-then-climb", disc), discretization=disc)
    s.run()
    return s


def test_a_pump_held_on_its_rate_limit_keeps_the_curvature_of_the_other_variables(monkeypatch):
    # with the pump on its 40 cc/s bound the Lagrangian's curvature is indefinite on the defects'
    # null space but definite once the pump stays put; without the held bounds' curvature the QP
    # dropped it at every iteration and the SCP converged linearly (44 iterations, now 13)
    import glidermpc.ocp.scp as scp

    s = _bounded_pump_solver()
    assert s.status == "converged", s.message
    assert s.qp.sigma > 0                              # the last QP had the dynamics' curvature
    held = np.flatnonzero(s._held)
    n_states = s.disc.n_nodes * s.disc.n_x
    assert held.size > 0 and np.all(held >= n_states)   # only controls: the pump on its bound
    pump = s.disc.unpack(s.z)[1][:, 1]
    assert np.allclose(np.abs(pump[(held - n_states) // s.disc.n_u]), U_from_pump_rate_ccps(40.0), rtol=1e-9)
    assert s.counters.iterations <= 20
    monkeypatch.setattr(scp, "ACTIVE_BOUND_CURVATURE", 0.0)
    first_order = _bounded_pump_solver()
    assert first_order.status == "converged" and first_order.qp.sigma == 0.0
    assert s.cost.value(s.z) <= first_order.cost.value(first_order.z) * (1 + 1e-9)
    assert s.cost.value(s.z) == pytest.approx(first_order.cost.value(first_order.z), rel=1e-6)


def test_a_region_closing_at_a_feasible_point_the_last_step_left_unchanged_is_converged():
    """At the report's optimum, with the step and prediction tests out of play, every step the
    QPs propose is round-off and the radius closes: converged to the QPs' accuracy, at the
    optimum's cost, when the last accepted step left the cost as it was (within tol_stall), and
    no verdict but "no progress" when it must not have changed at all."""
    from glidermpc.ocp.scp import SCPSettings, SCPSolver
    from glidermpc.ocp.status import Status

    problem = report_problem()
    optimum = solve_pullup(problem, fly_out=False)
    verdicts = {}
    for tol_stall in (1e-6, 1e-300):
        settings = SCPSettings(tol_step=1e-300, tol_cost=1e-300, tol_stall=tol_stall, radius_min=1e-2,
                               radius0=1.0)
        s = SCPSolver(problem, (optimum.X, optimum.U), settings=settings)
        s.run()
        verdicts[tol_stall] = s
    closed = verdicts[1e-6]
    assert closed.status is Status.CONVERGED and "QPs' accuracy" in closed.message
    assert closed.defect_norm <= closed.settings.tol_defect
    assert closed.cost.value(closed.z) == pytest.approx(optimum.cost, rel=1e-9)
    assert verdicts[1e-300].status is Status.SOLVER_FAILED
    assert "collapsed" in verdicts[1e-300].message


def test_a_region_closing_on_steps_accepted_in_a_closed_region_is_no_convergence(monkeypatch):
    """The same test must not pass a point that is merely feasible: started from another
    problem's optimum (R changed tenfold each way, cost 2.40 against the optimum's 0.41), with
    each accepted step shrinking the radius, the accepted steps become tiny because the region
    is, and the cost stops changing far from the optimum: no progress, not converged."""
    import glidermpc.ocp.scp as scp
    from glidermpc.ocp.scp import SCPSettings, SCPSolver
    from glidermpc.ocp.status import Status

    problem = report_problem()
    other = solve_pullup(problem.replace(R=np.asarray(problem.R) * np.array([10.0, 0.1])), fly_out=False)
    rule = scp.update_trust_region

    def shrinking(rho, radius, s, may_grow=True):
        new, accept = rule(rho, radius, s, may_grow)
        return (max(0.3 * radius, 0.1 * s.radius_min), True) if accept else (new, False)

    monkeypatch.setattr(scp, "update_trust_region", shrinking)
    s = SCPSolver(problem, (other.X, other.U),
                  settings=SCPSettings(radius0=1e-3, tol_step=1e-300, tol_cost=1e-300, stall_iterations=50))
    s.run()
    assert s.counters.accepted > 0 and s.defect_norm <= s.settings.tol_defect
    assert s.cost.value(s.z) > 2.0                       # far from the optimum's 0.41
    assert s.status is Status.SOLVER_FAILED, s.message


def test_controls_far_above_their_typical_size_are_scaled_to_the_guess():
    """At tf = 29 s the rigid body's battery runs at 0.3 m/s RMS against its typical 0.5 mm/s.
    Scaled by the model, the normalised cost is 3e6 and the L1 weights (1e4) are far from exact:
    from the optimum itself, the first QP trades the defects for cost. Scaled to the guess, the
    optimum is a fixed point of the SCP."""
    from glidermpc.glider.pullup import default_settings
    from glidermpc.glider.rigid_pullup import rigid_body_problem
    from glidermpc.ocp.scp import SCPSolver, control_scale

    optimum = solve_pullup(rigid_body_problem(tf=29.0), fly_out=False)
    assert optimum.status == "converged", optimum.message
    problem, base = optimum.problem, optimum.model.u_scale
    scale = control_scale(problem, optimum.U)
    assert scale[0] == pytest.approx(np.sqrt(np.mean(optimum.U[:, 0] ** 2)), rel=1e-12)
    assert scale[0] > 100 * base[0]
    assert scale[1] == base[1]                               # the pump is held: its scale stays
    runs = {}
    for scaled in (True, False):
        s = SCPSolver(problem, (optimum.X, optimum.U),
                      settings=default_settings(problem, scale_controls_to_guess=scaled, max_iterations=3))
        s.run()
        runs[scaled] = s
    assert runs[True].status == "converged" and runs[True].counters.iterations <= 2
    assert runs[True].cost.value(runs[True].z) == pytest.approx(optimum.cost, rel=1e-9)
    first = runs[False].history[0]
    assert first.accepted and first.defect > 1e-2            # the defects traded for cost
    assert first.cost < 1e-2 * optimum.cost


def test_a_control_scale_needs_controls_of_the_problems_shape():
    from glidermpc.ocp.qp import TrustRegionQP
    from glidermpc.ocp.cost import QuadraticCost
    from glidermpc.ocp.scp import control_scale

    problem = report_problem()
    for bad in (np.zeros((problem.N + 1, 3)), np.full((problem.N + 1, 2), np.nan),
                np.full((problem.N + 1, 2), -np.inf), np.full((problem.N + 1, 2), 1e300)):
        with pytest.raises(ValueError, match=r"U must be controls of shape \(nodes, 2\), each of magnitude at most 1e\+100"):
            control_scale(problem, bad)
    disc = MultipleShooting().discretize(problem)
    for bad in ([0.02, 0.0], [0.02, -1.0], [np.nan, 0.02], [1e300, 0.02], [0.02]):
        with pytest.raises(ValueError, match=r"u_scale must be 2 typical magnitudes in \(0, 1e\+100\]"):
            TrustRegionQP(disc, QuadraticCost(disc), 100.0, u_scale=bad)


def test_a_solve_is_stopped_only_while_running_and_only_with_a_verdict():
    from glidermpc.ocp.scp import SCPSolver
    from glidermpc.ocp.status import Status
    from glidermpc.glider.pullup import guess_for_shape

    problem = report_problem()
    disc = MultipleShooting().discretize(problem)
    s = SCPSolver(problem, guess_for_shape("dive-then-climb", disc), discretization=disc)
    with pytest.raises(ValueError, match="status must be a verdict"):
        s.stop(Status.RUNNING, "still going")
    s.stop(Status.INFEASIBLE, "decided elsewhere")
    assert s.status is Status.INFEASIBLE and s.message == "decided elsewhere" and s.counters.iterations == 0
    with pytest.raises(RuntimeError, match="has finished"):
        s.stop(Status.CONVERGED, "again")
    with pytest.raises(RuntimeError, match="has finished"):
        s.step()


@pytest.mark.parametrize("flag", ["verbose", "second_order", "second_order_correction", "scale_controls_to_guess"])
def test_a_switch_of_the_settings_takes_only_true_or_false(flag):
    from glidermpc.ocp.scp import SCPSettings

    with pytest.raises(ValueError, match=f"SCPSettings.{flag} must be True or False, got 'yes'"):
        SCPSettings(**{flag: "yes"})
    assert getattr(SCPSettings(**{flag: True}), flag) is True
