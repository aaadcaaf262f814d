"""Long manoeuvres (issue #15): continuation in tf keeps the best branch beyond the report's tf."""
import numpy as np
import pytest

from glidermpc.glider.continuation import problem_at_tf, tf_path
from glidermpc.glider.pullup import ANCHOR_TF, report_problem, solve_pullup
from glidermpc.glider.rigid_pullup import rigid_body_problem


def test_report_case_is_one_start():
    r = solve_pullup(report_problem(tf=30.0), fly_out=False)
    assert r.status == "converged" and r.strategy == "dive-then-climb"
    assert len(r.attempts) == 1
    assert r.cost == pytest.approx(0.4117259, rel=1e-6)


@pytest.mark.parametrize("tf, cost", [(120.0, 0.3400347), (200.0, 0.3388294)])
def test_point_mass_long_tf_converges_on_the_best_branch(tf, cost):
    # measured: 0.3400347 (120 s) and 0.3388294 (200 s); below J(90 s) = 0.34099 and J(60 s) = 0.34258,
    # far below the branches a straight start reaches (0.846 at 120 s, 0.711 at 200 s before)
    r = solve_pullup(report_problem(tf=tf), fly_out=False)
    assert r.status == "converged"
    assert r.strategy == "continuation"
    assert r.cost == pytest.approx(cost, rel=1e-5)
    steps = r.attempts[0]["steps"]
    assert steps[0]["tf"] == 40.0 and steps[-1]["tf"] == tf
    assert all(s["status"] == "converged" for s in steps)


def test_rigid_body_long_tf_by_continuation():
    r = solve_pullup(rigid_body_problem(tf=120.0), fly_out=False)
    assert r.status == "converged" and r.strategy == "continuation"
    assert r.cost == pytest.approx(8.6118e-06, rel=1e-3)
    steps = r.attempts[0].steps
    assert steps[0]["tf"] == ANCHOR_TF["RigidBodyModel"] and steps[-1]["tf"] == 120.0


def _quadrature_cost(result, n=40001):
    """1/2 integral of R u^2 over the free controls, by the trapezoid rule on a fine grid."""
    t = np.linspace(0.0, result.problem.tf, n)
    u = result.control_at(t)
    free = [j for j in range(u.shape[1]) if j not in result.problem.fixed_controls]
    return 0.5 * sum(result.problem.R[j] * np.trapezoid(u[:, j] ** 2, t) for j in free)


@pytest.mark.slow
@pytest.mark.parametrize("tf", [200.0, 300.0])
def test_rigid_body_long_tf_is_the_branch_every_path_reaches(tf, monkeypatch):
    import glidermpc.glider.continuation as cont
    import glidermpc.glider.pullup as pullup

    r = solve_pullup(rigid_body_problem(tf=tf))
    assert r.status == "converged" and r.strategy == "continuation"
    assert r.cost == pytest.approx(_quadrature_cost(r), rel=1e-6)
    err = r.flyout["target_error"]
    assert max(abs(err[n]) / s for n, s in zip(r.model.state_names, r.model.x_scale)) < 1e-6
    # another path to the same tf: from 60 s in steps of at most 1.5 (3-5 solves instead of 1-2)
    monkeypatch.setitem(pullup.ANCHOR_TF, "RigidBodyModel", 60.0)
    monkeypatch.setitem(cont.CONTINUATION_DEFAULTS, "ratio", {"PointMassModel": 1.5, "RigidBodyModel": 1.5})
    other = solve_pullup(rigid_body_problem(tf=tf), strategy="continuation", fly_out=False)
    assert other.status == "converged" and len(other.attempts[0].steps) >= 4
    assert other.cost == pytest.approx(r.cost, rel=1e-6)
    # the straight start alone (what the default did up to 90 s) ends no cheaper
    straight = solve_pullup(rigid_body_problem(tf=tf), strategy="straight", fly_out=False)
    assert straight.cost >= r.cost * (1 - 1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("tf", [150.0, 300.0])
def test_rigid_body_free_pump_long_tf_converges(tf):
    # the anchor tries the default's starts in turn (the mapped 3-state optimum fails there)
    r = solve_pullup(rigid_body_problem(tf=tf, free_pump=True))
    assert r.status == "converged" and r.strategy == "continuation"
    assert r.cost == pytest.approx(_quadrature_cost(r), rel=1e-6)
    err = r.flyout["target_error"]
    assert max(abs(err[n]) / s for n, s in zip(r.model.state_names, r.model.x_scale)) < 1e-6


def test_held_pump_rate_scales_with_tf():
    p = report_problem(tf=30.0, fixed_pump=True)
    q = problem_at_tf(p, 60.0, N=50)
    assert float(q.fixed_controls[1]) == pytest.approx(float(p.fixed_controls[1]) / 2)
    assert q.N == 50 and q.tf == 60.0


def test_tf_path_is_geometric():
    path = tf_path(40.0, 300.0, 2.0)
    assert path[-1] == pytest.approx(300.0)
    assert all(b / a <= 2.0 + 1e-12 for a, b in zip([40.0] + path[:-1], path))


def _continuation_attempt(result):
    return next(a for a in result.attempts if a.start == "continuation")


@pytest.mark.slow
@pytest.mark.parametrize("tf", [90.0, 300.0])
def test_point_mass_long_tf_with_a_bounded_pump(tf):
    # a Slocum pump's 40 cc/s (shortest feasible tf 30.77 s): the default runs the pump-bounded
    # starts side by side and keeps the cheapest; the schedule keeps the pump within its rate,
    # the speed on or above the floor, and flies out to its end state
    from glidermpc.glider.units import U_from_pump_rate_ccps, pump_rate_ccps_from_U

    bound = U_from_pump_rate_ccps(40.0)
    p = report_problem(tf=tf, pump_max=bound)
    r = solve_pullup(p)
    assert r.status == "converged"
    assert float(np.abs(pump_rate_ccps_from_U(r.control_at(r.t)[:, 1])).max()) <= 40.0 * (1 + 1e-6)
    assert r.X[:, 0].min() >= p.x_lo[0] * (1 - 1e-6)
    assert r.cost == pytest.approx(_quadrature_cost(r), rel=1e-6)
    err = r.flyout["target_error"]
    assert max(abs(err[n]) / s for n, s in zip(r.model.state_names, r.model.x_scale)) < 1e-6
    assert r.cost > solve_pullup(report_problem(tf=tf), fly_out=False).cost     # the bound costs effort
    converged = [a.cost for a in r.attempts if a.converged]
    assert r.cost == pytest.approx(min(converged), rel=1e-6)


@pytest.mark.parametrize("tf, cost", [(61.0, 1.4155542), (90.0, 1.3328991), (150.0, 1.2617416), (300.0, 1.2466734)])
def test_bounded_pump_long_tf_costs(tf, cost):
    # measured with a 40 cc/s pump and the speed floor: the cost falls slowly with tf (the four
    # starts this replaced ran alone to their ends are checked no cheaper in
    # test_pump_bounded_portfolio's slow test)
    from glidermpc.glider.pullup import PUMP_BOUNDED_STARTS, PUMP_TIMING_CLIMB, rate_limit_time
    from glidermpc.glider.units import U_from_pump_rate_ccps

    p = report_problem(tf=tf, pump_max=U_from_pump_rate_ccps(40.0))
    r = solve_pullup(p, fly_out=False)
    assert r.status == "converged" and r.strategy == "pump-timing"
    assert r.cost == pytest.approx(cost, rel=1e-6)
    assert [a.start for a in r.attempts] == list(PUMP_BOUNDED_STARTS)
    # the timings are solved over the pull-up's own length; a longer tf stretches their climb
    timing = next(a for a in r.attempts if a.start == "pump-timing")
    tf_ref = min(tf, rate_limit_time(p) + PUMP_TIMING_CLIMB)
    scanned = [s for s in timing.steps if s["problem"] == "pump timing"]
    assert len(scanned) >= 5 and all(s["tf"] == pytest.approx(tf_ref) for s in scanned)
    stretched = [s for s in timing.steps if s["problem"] == "stretched"]
    assert bool(stretched) == (tf > tf_ref)
    assert all(0.0 < s["window"][0] < s["window"][1] < tf_ref and s["tf"] == tf for s in stretched)


def test_a_window_stretches_only_its_part_of_the_manoeuvre():
    # 40 cc/s, 120 s onto 200 s with the window 50-90 s, where the pump is off its bound: before
    # and after it the guess keeps its times (the same states at the same times from the start,
    # and from the end), inside it the 40 s take 120 s, and the pump's rate falls by that factor
    from glidermpc.glider.continuation import transfer_guess
    from glidermpc.glider.units import U_from_pump_rate_ccps
    from glidermpc.ocp.shooting import MultipleShooting

    bound = U_from_pump_rate_ccps(40.0)
    r = solve_pullup(report_problem(tf=120.0, N=120, pump_max=bound), strategy="pump-timing", fly_out=False)
    window = (r.t >= 50.0) & (r.t <= 90.0)
    assert np.all(np.abs(r.U[window, 1]) < bound * (1 - 1e-3))
    disc = MultipleShooting().discretize(report_problem(tf=200.0, N=200, pump_max=bound))
    X, U = transfer_guess(r, disc, window=(50.0, 90.0))
    early, late = disc.t < 50.0, disc.t > 90.0 + 80.0
    assert np.allclose(X[early][1:], r.X[1:50], rtol=0, atol=1e-12)
    assert np.allclose(X[late][:-1], r.X[91:-1], rtol=0, atol=1e-12)
    assert np.allclose(U[late][:, 1], r.U[91:, 1], rtol=0, atol=1e-15)
    inside = (disc.t > 51.0) & (disc.t < 90.0 + 79.0)
    old_time = 50.0 + (disc.t[inside] - 50.0) * 40.0 / 120.0
    assert np.allclose(X[inside], np.stack([np.interp(old_time, r.t, r.X[:, i]) for i in range(3)], 1),
                       rtol=0, atol=1e-12)
    # the rate's factor changes over the old interval at each edge of the window (3 s here)
    within = (disc.t[inside] > 53.0) & (disc.t[inside] < 167.0)
    assert np.allclose(U[inside, 1][within], np.interp(old_time, r.t, r.U[:, 1])[within] * 40.0 / 120.0,
                       rtol=0, atol=1e-15)
    assert X[0] == pytest.approx(disc.problem.x0) and X[-1] == pytest.approx(disc.problem.xf)


def test_transfer_keeps_the_arc_where_the_pump_sits_on_its_bound():
    from glidermpc.glider.continuation import transfer_guess
    from glidermpc.glider.units import U_from_pump_rate_ccps
    from glidermpc.ocp.shooting import MultipleShooting

    bound = U_from_pump_rate_ccps(40.0)
    r = solve_pullup(report_problem(tf=60.0, pump_max=bound), fly_out=False)
    U = r.U[:, 1]
    on = np.abs(np.abs(U) - bound) <= 1e-6 * bound
    arc = r.t[on].max() - r.t[on].min()
    assert 20.0 < arc < 40.0            # some 30 s: the net-weight change at the pump's rate
    disc = MultipleShooting().discretize(report_problem(tf=240.0, N=400, pump_max=bound))
    X, Ug = transfer_guess(r, disc)
    on_new = np.abs(np.abs(Ug[:, 1]) - bound) <= 1e-6 * bound
    # the same arc at the same rate, on the new grid's spacing (0.6 s); not stretched fourfold
    assert disc.t[on_new].max() - disc.t[on_new].min() == pytest.approx(arc, abs=2 * 0.6)
    assert np.all(np.abs(Ug[:, 1]) <= bound * (1 + 1e-12))
    # the states at the new grid follow the same path: the end of the arc at the same Wt
    assert X[0] == pytest.approx(r.X[0]) and X[-1] == pytest.approx(r.X[-1])
    assert X[:, 2].max() == pytest.approx(r.X[:, 2].max(), rel=1e-2)


def test_transfer_without_a_bound_on_it_stretches_evenly():
    from glidermpc.glider.continuation import transfer_guess
    from glidermpc.ocp.shooting import MultipleShooting

    r = solve_pullup(report_problem(tf=60.0), fly_out=False)
    disc = MultipleShooting().discretize(report_problem(tf=120.0, N=100))
    X, U = transfer_guess(r, disc)
    assert np.allclose(X[1:-1], r.X[1:-1], rtol=0, atol=1e-12)       # the same fractions of tf
    assert np.allclose(U[:, 1], r.U[:, 1] / 2, rtol=0, atol=1e-15)   # the pump's rate halves
    assert np.allclose(U[:, 0], r.U[:, 0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("ccps, tf, cost", [(20.0, 100.0, 1.8532589), (20.0, 62.2, 3.7238552), (10.0, 150.0, 3.4276289)])
def test_slow_pump_continuation_anchors_above_the_rate_limit(ccps, tf, cost):
    # a 20 cc/s pump needs 61.5 s (10 cc/s: 123 s), past the 40 s anchor: continuation starts
    # just above the bound, from the straight line (its constant pump is the bound's flat-out
    # one) and converges there; measured costs, with the floor, no cheaper than the default's
    from glidermpc.glider.pullup import ANCHOR_RATE_FACTOR, rate_limit_time
    from glidermpc.glider.units import U_from_pump_rate_ccps

    p = report_problem(tf=tf, pump_max=U_from_pump_rate_ccps(ccps))
    r = solve_pullup(p, strategy="continuation", fly_out=False)
    assert r.status == "converged"
    assert r.cost == pytest.approx(cost, rel=1e-6)
    steps = _continuation_attempt(r).steps
    assert steps[0]["tf"] == pytest.approx(ANCHOR_RATE_FACTOR * rate_limit_time(p))
    assert steps[0]["start"] == "straight"
    assert all(s["status"] == "converged" for s in steps)
    assert solve_pullup(p, fly_out=False).cost <= r.cost * (1 + 1e-7)


@pytest.mark.slow
def test_slow_pump_default_is_no_worse_than_multistart():
    from glidermpc.glider.units import U_from_pump_rate_ccps

    p = report_problem(tf=100.0, pump_max=U_from_pump_rate_ccps(20.0))
    r = solve_pullup(p, fly_out=False)
    best = solve_pullup(p, strategy="multistart", fly_out=False)
    assert r.status == "converged" and best.status == "converged"
    assert r.cost <= best.cost * (1 + 1e-6)


@pytest.mark.parametrize("window, error", [((90.0, 50.0), ValueError), ((-1.0, 50.0), ValueError),
                                           ((50.0, 121.0), ValueError), ((float("nan"), 50.0), ValueError),
                                           ("50-90", TypeError), ((50.0,), TypeError),
                                           ((50.2, 50.7), ValueError)])      # no whole interval inside
def test_a_bad_window_is_refused_naming_it(window, error):
    from glidermpc.glider.continuation import transfer_guess
    from glidermpc.ocp.shooting import MultipleShooting

    r = solve_pullup(report_problem(tf=120.0), fly_out=False)
    disc = MultipleShooting().discretize(report_problem(tf=200.0))
    with pytest.raises(error, match="window"):
        transfer_guess(r, disc, window=window)
