"""The rigid-body pull-up with added mass (report section 5): BCs, optimum, fly-out, models, baseline, CLI."""
import json
import math

import numpy as np
import pytest

from glidermpc.cli import main
from glidermpc.glider.params import SLOCUM_REPORT
from glidermpc.glider.pullup import report_problem, solve_pullup
from glidermpc.glider.rigid_pullup import REPORT_RU, fixed_shift_baseline, free_pump_ru, rigid_body_problem
from glidermpc.glider.steady import TABLE1


@pytest.fixture(scope="module")
def report():
    return solve_pullup(rigid_body_problem())


@pytest.fixture(scope="module")
def equal():
    return solve_pullup(rigid_body_problem(equal_mass=True))


def test_steady_end_states_reproduce_table1_v_alpha_xcm_and_are_steady():
    prob = rigid_body_problem()
    model = prob.model
    for x, side in ((prob.x0, "initial"), (prob.xf, "final")):
        t1 = TABLE1[side]
        assert x[0] == pytest.approx(t1["V"], abs=1e-12)
        assert x[1] == pytest.approx(t1["alpha"], abs=1e-12)
        assert x[5] * 100 == pytest.approx(t1["Xcm"] * 100, abs=0.05)   # printed to 0.1 cm
        assert x[3] == 0.0
        # a steady glide: every derivative zero with the actuators still
        assert np.abs(model.f(x, [0.0, 0.0])).max() < 1e-12
    # theta and W are the model's steady glide, not Table 1's rounded 3-state values (docs/model.md)
    assert math.degrees(prob.x0[2]) == pytest.approx(-8.132, abs=1e-3)
    assert prob.x0[4] == pytest.approx(6.334, abs=1e-3)
    assert prob.xf == pytest.approx(prob.x0 * np.array([1, -1, -1, 1, -1, -1]))
    eq = rigid_body_problem(equal_mass=True)
    assert eq.x0[5] * 100 == pytest.approx(0.702, abs=1e-3)


def test_table1_option_is_table1_as_printed():
    prob = rigid_body_problem(table1=True)
    names = prob.model.state_names
    assert prob.x0 == pytest.approx([TABLE1["initial"][n] for n in names], abs=0)
    assert prob.xf == pytest.approx([TABLE1["final"][n] for n in names], abs=0)
    assert math.degrees(prob.x0[2]) == pytest.approx(-8.4) and prob.x0[4] == 6.18
    # the printed point is not quite steady: dalpha/dt about -0.1 deg/s
    assert math.degrees(prob.model.f(prob.x0, [0.0, 0.0])[1]) == pytest.approx(-0.1, abs=0.05)
    assert prob.fixed_controls[1] == pytest.approx(-2 * 6.18 / 60)


def test_pump_is_fixed_at_the_report_rate_and_its_cost_is_constant(report):
    prob = report.problem
    rate = (prob.xf[4] - prob.x0[4]) / prob.tf
    assert rate == pytest.approx(-2 * prob.x0[4] / 60)
    assert np.all(report.U[:, 1] == rate)
    assert report.cost_fixed == pytest.approx(0.5 * REPORT_RU * rate ** 2 * 60, rel=1e-12)
    # the same physical pump penalty as the 3-state RU = 100 on U = dWt/dt
    assert report.cost_fixed == pytest.approx(0.5 * 100 * (rate / 50.0) ** 2 * 60, rel=1e-12)


def test_optimum_flies_out_to_the_steady_climb(report):
    assert report.status == "converged", report.message
    err = report.flyout["target_error"]
    assert report.flyout["rtol"] == 1e-10
    assert abs(err["V"]) < 2e-3
    assert abs(math.degrees(err["alpha"])) < 0.1
    assert abs(math.degrees(err["theta"])) < 0.1
    assert abs(math.degrees(err["q"])) < 0.05
    assert abs(err["Xcm"]) < 0.05e-3
    X = report.X
    # physics: the battery moves beyond the final trim to pitch up, alpha stays below stall
    assert X[:, 5].min() < report.problem.xf[5]
    assert np.degrees(np.abs(X[:, 1])).max() < 8.0


def test_cost_converges_under_grid_refinement():
    # measured: N = 25..400 gives observed orders 1.6, 2.7, 3.6 (pre-asymptotic, tending to RK4's 4)
    costs = [solve_pullup(rigid_body_problem(N=n), fly_out=False).cost for n in (50, 100, 200)]
    d = np.abs(np.diff(costs))
    assert d[1] < d[0] / 4, costs
    order = math.log2(d[0] / d[1])
    assert order > 2.0, (costs, order)


def _fly_both(sched):
    """Fly the rigid body's controls and, alongside, the 3-state model with the rigid body's
    alpha(t) and U = UW / m: one solve_ivp over the 9 states, rtol 1e-10."""
    from scipy.integrate import solve_ivp

    from glidermpc.glider.models import PointMassModel

    rb = sched.model
    pm = PointMassModel(rb.params)
    m = rb.params.m
    u_of_t = sched.control_function()
    x0 = sched.problem.x0

    def rhs(t, y):
        x, z = y[:6], y[6:]
        u = np.asarray(u_of_t(t), float)
        fr = rb.evaluate(x[None], u[None], False)[0][0]
        fp = pm.evaluate(z[None], np.array([[x[1], u[1] / m]]), False)[0][0]
        return np.concatenate([fr, fp])

    y0 = np.concatenate([x0, [x0[0], x0[2] - x0[1], x0[4] / m]])
    sol = solve_ivp(rhs, (0.0, sched.problem.tf), y0, method="DOP853", rtol=1e-10, atol=1e-12,
                    t_eval=sched.t, max_step=sched.t[1] - sched.t[0])
    assert sol.status == 0
    return sol.y[:6].T, sol.y[6:].T


@pytest.mark.slow
def test_equal_mass_alpha_history_through_the_3_state_model_reproduces_v_and_gamma(equal, report):
    assert equal.status == "converged", equal.message
    Xr, Z = _fly_both(equal)
    assert np.abs(Z[:, 0] - Xr[:, 0]).max() < 1e-6                       # V, m/s
    assert np.abs(Z[:, 1] - (Xr[:, 2] - Xr[:, 1])).max() < 1e-6          # gamma = theta - alpha
    assert np.abs(Z[:, 2] * 50.0 - Xr[:, 4]).max() < 1e-9                # W = m Wt
    # the check can fail: with added mass the translational equations differ measurably
    Xa, Za = _fly_both(report)
    assert np.abs(Za[:, 0] - Xa[:, 0]).max() > 1e-2


@pytest.mark.slow
def test_baseline_ends_off_the_target_and_the_optimum_does_not(report):
    prob = report.problem
    for window in (10.0, 30.0):
        b = fixed_shift_baseline(prob, window)
        e = b.terminal_error
        assert abs(e["V"]) > 0.05                           # > 5 cm/s slow
        assert abs(math.degrees(e["alpha"])) > 1.0
        assert abs(e["Xcm"]) < 1e-12 and abs(e["W"]) < 1e-9  # the actuators reach their final values
        t0, t1 = b.window_times
        assert (t0, t1) == pytest.approx((30 - window / 2, 30 + window / 2))
        inside = (b.t > t0) & (b.t < t1)
        assert np.all(np.diff(b.X[inside, 5]) < 0) and np.all(b.X[b.t <= t0, 5] == prob.x0[5])
    err = report.flyout["target_error"]
    assert abs(err["V"]) < 1e-4 and abs(math.degrees(err["alpha"])) < 1e-3
    # the shorter the shift, the larger the alpha excursion (report section 5)
    fast, slow = fixed_shift_baseline(prob, 2.0), fixed_shift_baseline(prob, 30.0)
    assert fast.X[:, 1].max() > slow.X[:, 1].max() + math.radians(1.0)


def test_free_pump_uses_the_pump_and_a_balanced_weight():
    prob = rigid_body_problem(free_pump=True)
    assert prob.fixed_controls == {}
    assert prob.R[1] == pytest.approx(free_pump_ru(prob.x0, prob.xf, 1.0))
    assert prob.R[1] == pytest.approx((2 * prob.x0[5] / (2 * prob.x0[4])) ** 2)


@pytest.mark.slow
def test_actuator_bounds_are_respected():
    # slocum-shallow-like actuators on the report's glide, scaled so that they bind but can be met
    prob = rigid_body_problem(xcm_rate_max=3.0e-3, alpha_max=math.radians(5.0))
    s = solve_pullup(prob)
    assert s.status == "converged", s.message
    u = s.control_at(s.t)
    assert np.abs(u[:, 0]).max() <= 3.0e-3 + 1e-12
    assert np.abs(s.X[:, 1]).max() <= math.radians(5.0) + 1e-9
    assert np.abs(u[:, 0]).max() > 3.0e-3 - 1e-9 or np.abs(s.X[:, 1]).max() > math.radians(5.0) - 1e-6
    assert s.cost > solve_pullup(rigid_body_problem(), fly_out=False).cost


def test_slocum_shallow_actuators_free_pump_converges_within_its_limits():
    # sim/scenarios/slocum-shallow.toml: Zcm 8 mm, V 0.40 m/s, Xcm within +-4.57 mm at <= 0.686 mm/s,
    # pump <= 40 cc/s (0.40 N/s), +-230 cc (about +-2.32 N). With the pump held at its constant rate
    # these limits cannot be met (SCP says infeasible, least violation about 4 cm/s in V near tf);
    # with the pump free the optimum stays inside them.
    w_max = 230e-6 * SLOCUM_REPORT.rho * SLOCUM_REPORT.g
    prob = rigid_body_problem(params=SLOCUM_REPORT.replace(Zcm=0.008), V=0.40, free_pump=True,
                              xcm_bounds=(-4.57e-3, 4.57e-3), xcm_rate_max=0.686e-3, pump_rate_max=0.40,
                              w_bounds=(-w_max, w_max))
    s = solve_pullup(prob, strategy="straight")
    assert s.status == "converged", s.message
    u = s.control_at(s.t)
    assert np.abs(s.X[:, 5]).max() <= 4.57e-3 + 1e-12 and np.abs(u[:, 0]).max() <= 0.686e-3 + 1e-12
    assert np.abs(u[:, 1]).max() <= 0.40 + 1e-12 and np.abs(s.X[:, 4]).max() <= w_max + 1e-9
    err = s.flyout["target_error"]
    assert abs(err["V"]) < 2e-3 and abs(math.degrees(err["theta"])) < 0.1 and abs(err["Xcm"]) < 0.05e-3
    # the pump does the work: it overshoots the final net weight, so the battery is left slack
    assert s.X[:, 4].min() < prob.xf[4] - 0.1


def test_cli_rigid_body_json_fields_and_units(tmp_path, capsys):
    j = tmp_path / "r.json"
    assert main(["pullup", "--model", "rigid-body", "--intervals", "40", "--json", str(j)]) == 0
    out = capsys.readouterr().out
    assert "converged" in out and "peak |Xcm rate|" in out and "theta" in out
    d = json.loads(j.read_text())
    assert d["model"] == "RigidBodyModel" and d["tf"] == 60.0 and d["N"] == 40
    assert set(d["states"]) == {"V", "alpha", "theta", "q", "W", "Xcm"} and set(d["controls"]) == {"UX", "UW"}
    units = d["units"]
    assert [units[f"states.{n}"] for n in ("V", "alpha", "theta", "q", "W", "Xcm")] == \
        ["m/s", "rad", "rad", "rad/s", "N", "m"]
    assert units["controls.UX"] == "m/s" and units["controls.UW"] == "N/s"
    for key in ("cost", "cost_fixed", "iterations", "strategy", "flyout", "position", "t"):
        assert key in d
    assert d["cost_fixed"] > 0 and d["states"]["Xcm"][0] == pytest.approx(0.01289, abs=1e-5)
    assert d["controls"]["UW"][0] == pytest.approx(-2 * d["states"]["W"][0] / 60)


def test_cli_baseline_json(tmp_path, capsys):
    j = tmp_path / "b.json"
    assert main(["baseline", "--model", "rigid-body", "--window", "10", "--json", str(j)]) == 0
    assert "terminal error" in capsys.readouterr().out
    d = json.loads(j.read_text())
    assert d["window"] == 10.0 and d["window_start"] == 25.0 and d["units"]["terminal_error.V"] == "m/s"
    assert set(d["terminal_error"]) == {"V", "alpha", "theta", "q", "W", "Xcm"}
    assert d["terminal_error"]["V"] < -0.05


@pytest.mark.parametrize("argv", [["pullup", "--model", "rigid-body", "--gamma0-deg", "-10"],
                                  ["pullup", "--free-pump"], ["pullup", "--model", "rigid-body", "--fixed-pump",
                                                              "--free-pump"],
                                  ["pullup", "--model", "rigid-body", "--alphaf-deg", "3"],
                                  ["pullup", "--model", "rigid-body", "--xcm-max-cm", "1"],
                                  ["baseline", "--window", "90"]])
def test_cli_rejects_flags_that_do_not_apply(argv, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err


@pytest.mark.parametrize("kwargs,match", [
    ({"tf": 0.0}, "tf"), ({"tf": float("nan")}, "tf"), ({"N": 1}, "N"), ({"r_x": 0.0}, "r_x"),
    ({"r_u": -1.0}, "r_u"), ({"V": -0.3}, "V"), ({"alpha0": -0.05}, "alpha0"), ({"alphaf": 0.05}, "alphaf"),
    ({"xcm_bounds": (-0.005, 0.005)}, "xcm_bounds"), ({"xcm_bounds": (0.01, -0.01)}, "xcm_bounds"),
    ({"alpha_max": math.radians(3.0)}, "alpha_max"), ({"pump_rate_max": 0.1}, "pump_rate_max"),
    ({"xcm_rate_max": 0.0}, "xcm_rate_max"), ({"w_bounds": (-5.0, 5.0)}, "w_bounds"),
    ({"free_pump": True, "r_u": 0.0}, "r_u")])
def test_bad_arguments_raise_naming_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        rigid_body_problem(**kwargs)


def test_bad_baseline_and_types_raise():
    prob = rigid_body_problem(N=10)
    for window in (0.0, -1.0, 61.0, float("inf")):
        with pytest.raises(ValueError, match="window"):
            fixed_shift_baseline(prob, window)
    with pytest.raises(TypeError, match="problem"):
        fixed_shift_baseline(report_problem(N=10), 10.0)
    with pytest.raises(TypeError, match="params"):
        rigid_body_problem(params="slocum")
    with pytest.raises(ValueError, match="strategy"):
        solve_pullup(prob, strategy="dive-then-climb")


def test_the_rigid_body_keeps_its_stall_margin_by_default():
    # at tf = 300 s the optimum slows and flies past 7 deg; by default the margin holds, at a cost
    from glidermpc.glider.steady import STALL_MARGIN

    p = rigid_body_problem(tf=300.0)
    assert p.x_hi[1] == pytest.approx(STALL_MARGIN) and p.x_lo[1] == pytest.approx(-STALL_MARGIN)
    r = solve_pullup(p, fly_out=False)
    free = solve_pullup(rigid_body_problem(tf=300.0, alpha_max=0.0), fly_out=False)
    assert r.status == "converged" and free.status == "converged"
    assert np.abs(r.X[:, 1]).max() <= STALL_MARGIN * (1 + 1e-6)
    assert np.abs(free.X[:, 1]).max() > 1.2 * STALL_MARGIN
    assert r.cost > free.cost


def test_the_stall_margin_is_no_default_where_an_end_glide_flies_beyond_it():
    p = rigid_body_problem(alpha0=math.radians(8.0), alphaf=math.radians(-8.0))
    assert np.all(np.isinf(p.x_hi[1])) and np.all(np.isinf(p.x_lo[1]))
    with pytest.raises(ValueError, match="alpha_max must contain"):
        rigid_body_problem(alpha0=math.radians(8.0), alpha_max=math.radians(7.0))


@pytest.mark.parametrize("value", [-0.1, float("nan"), math.pi / 2])
def test_a_stall_margin_outside_its_range_is_refused_naming_it(value):
    with pytest.raises(ValueError, match="alpha_max") as e:
        rigid_body_problem(alpha_max=value)
    assert "\n" not in str(e.value)


@pytest.mark.slow
def test_a_slow_pump_at_long_tf_converges_within_the_stall_margin():
    # 10 cc/s at tf = 300 s: without the margin the optimum flies at 10.5 deg and the default
    # strategy stopped after 100 iterations; with it, converged on 7 deg
    from glidermpc.glider.steady import STALL_MARGIN
    from glidermpc.glider.units import UW_from_pump_rate_ccps

    bound = UW_from_pump_rate_ccps(10.0)
    r = solve_pullup(rigid_body_problem(tf=300.0, free_pump=True, pump_rate_max=bound))
    assert r.status == "converged"
    assert np.abs(r.X[:, 1]).max() <= STALL_MARGIN * (1 + 1e-6)
    assert np.abs(r.control_at(r.t)[:, 1]).max() <= bound * (1 + 1e-6)
    err = r.flyout["target_error"]
    assert max(abs(err[n]) / s for n, s in zip(r.model.state_names, r.model.x_scale)) < 1e-6


#: The rigid body's optima near its shortest tf (|alpha| <= 7 deg), from CasADi + IPOPT on the
#: same multiple-shooting NLP (the graded grid of 100 intervals, the same RK4 substeps, first-order
#: hold and cost quadrature; tol 1e-10, the bounds not relaxed), walking tf down from the straight
#: line at 33 s, each tf started from the optimum before: ``python
#: benchmarks/bench_rigid_shortest.py``. The cost rises 200-fold from 33 s to 29 s, and 1.4e5-fold to 28.4 s.
RIGID_NEAR_SHORTEST_IPOPT = {33.0: 1.04979649e-3, 32.0: 1.60206081e-3, 31.0: 3.19923376e-3,
                             30.0: 1.23702275e-2, 29.5: 3.86841675e-2, 29.25: 8.24352270e-2,
                             29.0: 2.13097532e-1, 28.75: 7.97472880e-1, 28.5: 1.21467303e1,
                             28.4: 1.47022198e2, 28.38: 2.77494965e2}
#: IPOPT detects 28.36 s infeasible and stops at its "acceptable" level at 28.37 s; the default
#: converges at 28.375 s: the shortest tf lies near 28.37 s. There two IPOPT runs from
#: neighbouring optima differ by 3e-6 (28.4 s: 147.022198 and 147.021748), so the comparison is
#: looser below this.
IPOPT_SPREAD_BELOW = 28.6


@pytest.mark.slow
@pytest.mark.parametrize("tf", sorted(RIGID_NEAR_SHORTEST_IPOPT))
def test_near_its_shortest_tf_the_rigid_body_converges_to_ipopts_optimum(tf):
    """With the angle of attack on its bound for most of the manoeuvre, the multipliers reach
    2e6-1e8 and the dynamics' curvature needs a Gauss-Newton weight of 1e7-1e9 to be kept. The
    straight start's iterations climb past any budget towards the shortest tf (114 at 30 s,
    more than 250 at 29.5 s): the default walks tf down from 40 s instead."""
    r = solve_pullup(rigid_body_problem(tf=tf))
    assert r.status == "converged", r.message
    assert r.cost == pytest.approx(RIGID_NEAR_SHORTEST_IPOPT[tf], rel=1e-6 if tf > IPOPT_SPREAD_BELOW else 1e-5)
    assert np.abs(r.X[:, 1]).max() <= math.radians(7.0) + 1e-9
    assert math.degrees(np.abs(r.X[:, 1]).max()) > 6.999          # the bound is what limits it
    # flown again by the adaptive integrator it ends on the climb; the RK4 substep's error grows
    # as the manoeuvre sharpens (scaled: 1.3e-6 at 29.5 s, 7.1e-6 at 29 s, 1.0e-5 at 28.75 s and
    # 1.2e-4 at 28.4 s and 1.7e-4 at 28.38 s, where the battery peaks at 5, 123 and 161 m/s)
    err = r.flyout["target_error"]
    bound = 1e-6 if tf >= 30.0 else 1e-5 if tf >= 29.0 else 3e-4
    assert max(abs(err[k]) / s for k, s in zip(err, r.model.x_scale)) < bound


@pytest.mark.slow
def test_a_collapsed_trust_region_is_no_verdict_of_infeasibility():
    """Without the second-order correction every step at tf = 31 s (feasible: IPOPT's optimum
    above) is rejected by the defects' second-order error, and the radius closes. The steps are
    then tiny because the region is, not because the point is stationary: the solver says it
    made no progress, where it had called the request infeasible."""
    import dataclasses

    from glidermpc.glider.pullup import default_settings, guess_for_shape
    from glidermpc.ocp.scp import SCPSolver
    from glidermpc.ocp.shooting import MultipleShooting

    problem = rigid_body_problem(tf=31.0)
    tr = MultipleShooting()
    disc = tr.discretize(problem)
    settings = dataclasses.replace(default_settings(problem), second_order_correction=False)
    s = SCPSolver(problem, guess_for_shape("straight", disc), transcription=tr, settings=settings,
                  discretization=disc)
    s.run()
    assert s.status.value != "infeasible", s.message
    if s.status.value == "solver_failed":
        assert "trust region collapsed" in s.message
    if s.status.value == "converged":
        assert s.cost.value(s.z) == pytest.approx(RIGID_NEAR_SHORTEST_IPOPT[31.0], rel=1e-6)


@pytest.mark.slow
def test_below_its_short_tf_the_rigid_body_walks_down_from_the_short_anchor():
    """The record of the walk: the anchor, tf falling at every converged step down to the
    target, and the target solved again on the problem's own integration."""
    from glidermpc.glider.pullup import SHORT_ANCHOR_TF

    r = solve_pullup(rigid_body_problem(tf=31.0), fly_out=False)
    assert r.status == "converged" and r.strategy == "continuation"
    steps = [s for s in r.attempts[0].steps if s["status"] == "converged"]
    tfs = [s["tf"] for s in steps]
    assert tfs[0] == SHORT_ANCHOR_TF["RigidBodyModel"]
    assert all(later < earlier for earlier, later in zip(tfs[:-2], tfs[1:-1]))
    assert tfs[-2] == tfs[-1] == 31.0
    assert steps[-1]["cost"] == pytest.approx(r.cost, rel=1e-12)


@pytest.mark.slow
def test_the_secant_through_two_optima_predicts_the_next_better_than_the_stretch():
    """A first-order predictor: from the optima at 33 and 32 s, the guess at 31 s lies nearer
    the optimum there than the 32 s optimum stretched (its largest defect is no smaller: the
    end node is pinned to the climb, and the fast pitch mode magnifies any state error)."""
    from glidermpc.glider.continuation import secant_guess, transfer_guess

    r33, r32, r31 = (solve_pullup(rigid_body_problem(tf=tf), fly_out=False) for tf in (33.0, 32.0, 31.0))
    disc, scale = r31.disc, r31.model.x_scale

    def distance(guess):
        return float(np.abs((guess[0] - r31.X) / scale).max())

    secant, stretch = secant_guess(r33, r32, disc), transfer_guess(r32, disc)
    assert distance(secant) < 0.6 * distance(stretch)


#: A Slocum's battery moves the centre of mass at 0.69 mm/s (docs/sources.md). With it and the
#: pump held, CasADi + IPOPT on the same NLP (tol 1e-10, bounds not relaxed, from the straight
#: line; at 30 s walking down from there) detects the pull-up infeasible at 30, 100.5 and 101 s
#: and solves it at 101.5 s (J = 2.01991973e-5) and 102 s (1.84581991e-5): the shortest feasible
#: tf lies in (101, 101.5] s.
SLOCUM_XCM_RATE = 0.69e-3
SLOCUM_RATE_IPOPT = {101.5: 2.01991973e-5, 102.0: 1.84581991e-5}


@pytest.mark.slow
@pytest.mark.parametrize("tf, why", [(30.0, "shorter than the 37.37 s that Xcm needs"), (101.0, "least violation")])
def test_under_a_slocum_battery_speed_the_rigid_body_is_infeasible_where_ipopt_says_so(tf, why):
    # below 37.37 s the battery cannot cover Xcm's change at all (decided before any solve);
    # above, the SCP finds the least violation
    r = solve_pullup(rigid_body_problem(tf=tf, xcm_rate_max=SLOCUM_XCM_RATE), fly_out=False)
    assert r.status == "infeasible", r.message
    assert why in r.message


@pytest.mark.slow
@pytest.mark.parametrize("tf", sorted(SLOCUM_RATE_IPOPT))
def test_just_above_its_shortest_tf_under_a_slocum_battery_speed_the_rigid_body_converges(tf):
    """No dearer than IPOPT's optimum from the straight line, which its tolerance leaves 3.4e-5
    above ours (the cost is tiny, 2e-5: started from ours at tol 1e-12 IPOPT stays within 4e-7
    of it), with the battery on its rate limit; flown again, it ends on the climb."""
    r = solve_pullup(rigid_body_problem(tf=tf, xcm_rate_max=SLOCUM_XCM_RATE))
    assert r.status == "converged", r.message
    assert SLOCUM_RATE_IPOPT[tf] * (1 - 1e-4) <= r.cost <= SLOCUM_RATE_IPOPT[tf] * (1 + 1e-6)
    ux = np.abs(r.control_at(r.t)[:, 0])
    assert ux.max() <= SLOCUM_XCM_RATE * (1 + 1e-6)
    assert ux.max() >= SLOCUM_XCM_RATE * (1 - 1e-6)          # the limit is what sets the shortest tf
    err = r.flyout["target_error"]
    assert max(abs(err[k]) / s for k, s in zip(err, r.model.x_scale)) < 1e-5


#: IPOPT's optima of long pull-ups under a Slocum's battery speed (the same NLP, from the straight
#: line, tol 1e-10, bounds not relaxed; ``python benchmarks/bench_rigid_shortest.py
#: --xcm-rate-max-mmps 0.69 --tf 300 150``). At 300 s its tolerance leaves it 9.7e-6 above ours.
SLOCUM_RATE_LONG_IPOPT = {150.0: 5.13499933e-6, 300.0: 1.89094473e-6}


@pytest.mark.parametrize("tf", sorted(SLOCUM_RATE_LONG_IPOPT))
def test_under_a_slocum_battery_speed_a_long_pull_up_goes_straight_to_ipopts_optimum(tf):
    """The held pump's continuation anchor (90 s) would be infeasible under the battery bound;
    the straight start converges alone (at 300 s after its trial budget, feasible to 1.2e-5
    then), no dearer than IPOPT's optimum and within its tolerance, the battery within its rate."""
    r = solve_pullup(rigid_body_problem(tf=tf, xcm_rate_max=SLOCUM_XCM_RATE), fly_out=False)
    assert r.status == "converged", r.message
    assert [a.start for a in r.attempts] == ["straight"]
    ipopt = SLOCUM_RATE_LONG_IPOPT[tf]
    assert ipopt * (1 - 2e-5) <= r.cost <= ipopt * (1 + 1e-6)
    assert np.abs(r.control_at(r.t)[:, 0]).max() <= SLOCUM_XCM_RATE * (1 + 1e-9)
