"""The receding-horizon controller on a perfect plant: it reproduces the optimum, respects its
bounds, survives solver failures and bad estimates, and rejects bad input."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from glidermpc.ocp.mpc import MPC, MPCSettings
from sim.planning import offline_problem, offline_schedule, plan_duration
from sim.scenario import load_scenario

CYCLE = 4.0


@pytest.fixture(scope="module")
def offline():
    sc = load_scenario("slocum-shallow")
    problem = offline_problem(sc, N=30)
    sched = offline_schedule(sc, problem=problem)
    assert sched.status == "converged"
    return problem, sched


def fly(mpc, model, x0, t_end, perturb=None, delay=0, first=None):
    """The model itself as the plant: each command held over one cycle (solve_ivp, rtol 1e-10),
    acting ``delay`` cycles after it is computed (``first`` flies the cycles before)."""
    x = np.array(x0, float)
    ts, xs, us = [0.0], [x.copy()], []
    queue = [np.asarray(first(k * CYCLE), float) for k in range(delay)]
    t = 0.0
    while t < t_end - 1e-9:
        x_hat = x if perturb is None else perturb(t, x)
        queue.append(mpc.step(t, x_hat))
        u = queue.pop(0)
        sol = solve_ivp(lambda _t, y: model.f(y, u), (t, t + CYCLE), x, rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        t += CYCLE
        ts.append(t)
        xs.append(x.copy())
        us.append(u)
    return np.array(ts), np.array(xs), np.array(us)


@pytest.fixture(scope="module")
def tracked(offline):
    problem, sched = offline
    mpc = MPC(problem, sched, MPCSettings())
    return (mpc,) + fly(mpc, problem.model, problem.x0, problem.tf)


def test_on_a_perfect_plant_it_flies_the_offline_optimum(offline, tracked):
    problem, sched = offline
    mpc, t, X, U = tracked
    ref = sched.state_at(t)
    err = np.abs(X - ref)
    assert err[:, 0].max() < 5e-3                               # V [m/s]
    assert math.degrees(err[:, 1].max()) < 0.5                  # alpha
    assert math.degrees(err[:, 2].max()) < 0.5                  # theta
    final = np.abs(X[-1] - problem.xf)
    assert final[0] < 5e-3 and math.degrees(final[1]) < 0.5 and math.degrees(final[2]) < 0.5
    assert mpc.stats["fallbacks"] == 0


def test_commands_stay_inside_the_actuator_limits(offline, tracked):
    problem, _ = offline
    mpc, t, X, U = tracked
    assert np.all(U >= problem.u_lo - 1e-12) and np.all(U <= problem.u_hi + 1e-12)
    assert np.all(np.abs(X[:, 1]) <= problem.x_hi[1] + math.radians(0.2))   # stall margin (between nodes too)


def test_timers_and_counters_are_recorded(offline, tracked):
    problem, _ = offline
    mpc = tracked[0]
    st = mpc.stats
    n = len(st["step_time_s"])
    # one step a cycle over the plan: slocum-shallow's plan_duration (success.settle, 48 s) / 4 s = 12
    assert problem.tf == pytest.approx(plan_duration(load_scenario("slocum-shallow")))
    assert n == math.ceil(problem.tf / CYCLE - 1e-9) and all(len(v) == n for v in st["timers"].values())
    assert all(i == 1 for i in st["iterations"])                 # real-time iteration
    s = mpc.summary()
    assert 0 < s["median"] <= s["p95"] <= s["max"]


def test_an_injected_solver_failure_falls_back_and_the_flight_continues(offline):
    problem, sched = offline
    mpc = MPC(problem, sched, MPCSettings())
    calls = {"n": 0}

    def inject(t, x):
        calls["n"] += 1
        if calls["n"] == 5:
            mpc.inject_failure(1)
        return x

    t, X, U = fly(mpc, problem.model, problem.x0, problem.tf, perturb=inject)
    assert mpc.stats["fallbacks"] == 1
    assert mpc.stats["fallback_log"][0]["t"] == pytest.approx(16.0)
    assert "injected failure" in mpc.stats["fallback_log"][0]["reason"]
    # the shifted plan flies the cycle, and the next steps bring the glider home
    final = np.abs(X[-1] - problem.xf)
    assert final[0] < 5e-3 and math.degrees(final[2]) < 0.5


def test_a_one_cycle_delay_is_predicted_over_and_the_climb_still_reached(offline):
    problem, sched = offline
    mean_control = lambda t: sched.control_at(np.linspace(t, t + CYCLE, 9)).mean(axis=0)  # noqa: E731
    blind = MPC(problem, sched, MPCSettings())
    aware = MPC(problem, sched, MPCSettings(delay_cycles=1))
    err = {}
    for name, mpc in (("blind", blind), ("aware", aware)):
        t, X, U = fly(mpc, problem.model, problem.x0, problem.tf, delay=1, first=mean_control)
        err[name] = np.abs(X[-1] - problem.xf)
    a = err["aware"]
    assert a[0] < 5e-3 and math.degrees(a[1]) < 0.5 and math.degrees(a[2]) < 0.5
    assert err["blind"][2] > 2 * a[2]            # ignoring the delay is measurably worse


def test_shrinking_horizon_reaches_the_target_climb(offline):
    problem, sched = offline
    mpc = MPC(problem, sched, MPCSettings(objective="shrinking", horizon=15))
    t, X, U = fly(mpc, problem.model, problem.x0, problem.tf)
    final = np.abs(X[-1] - problem.xf)
    assert final[0] < 5e-3 and math.degrees(final[1]) < 0.5 and math.degrees(final[2]) < 0.5


def test_an_estimate_beyond_the_stall_margin_is_handled_not_a_crash(offline):
    problem, sched = offline
    mpc = MPC(problem, sched, MPCSettings())
    x = sched.state_at(20.0).copy()
    x[1] = problem.x_hi[1] + math.radians(2.0)                  # alpha beyond the margin
    u = mpc.step(20.0, x)
    assert np.all(np.isfinite(u)) and np.all(u <= problem.u_hi + 1e-12) and np.all(u >= problem.u_lo - 1e-12)
    # the plan leaves the bound violation behind: alpha comes back inside within the horizon
    tp, Xp, Up = mpc.plan
    assert Xp[0, 1] > problem.x_hi[1] and Xp[-1, 1] <= problem.x_hi[1] + 1e-6


@pytest.mark.parametrize("kwargs", [dict(objective="lqr"), dict(horizon=1), dict(cycle=0.0), dict(iterations=0),
                                    dict(q_track=(1.0, -1.0)), dict(max_substep=float("nan")),
                                    dict(delay_cycles=-1)])
def test_bad_settings_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        MPCSettings(**kwargs)


def test_bad_inputs_raise(offline):
    problem, sched = offline
    with pytest.raises(TypeError):
        MPC("problem", sched)
    with pytest.raises(TypeError):
        MPC(problem, "schedule")
    with pytest.raises(ValueError):
        MPC(problem, sched, MPCSettings(q_track=(1.0, 1.0, 1.0)))
    mpc = MPC(problem, sched)
    with pytest.raises(ValueError):
        mpc.step(0.0, np.full(6, np.nan))
    with pytest.raises(ValueError):
        mpc.step(0.0, np.zeros(3))
    with pytest.raises(ValueError):
        mpc.inject_failure(0)
    with pytest.raises(TypeError):
        MPCSettings(horizon_length=3)


@pytest.mark.slow
def test_a_depth_limit_holds_and_the_climb_is_still_reached(offline):
    """The depth rides along as a state (WithDepth): limit the dive to 60 % of its free depth."""
    from glidermpc.glider.models.depth import WithDepth, depth_limit

    problem, sched = offline
    plant = WithDepth(problem.model)
    x0 = np.append(problem.x0, 0.0)
    free = MPC(problem, sched, MPCSettings(), path=depth_limit(problem.model, 1e3))
    _, X_free, _ = fly(free, plant, x0, problem.tf)
    limit = 0.6 * X_free[:, -1].max()
    mpc = MPC(problem, sched, MPCSettings(), path=depth_limit(problem.model, limit))
    t, X, U = fly(mpc, plant, x0, problem.tf)
    assert X[:, -1].max() <= limit + 0.02 and X_free[:, -1].max() > limit + 0.1
    final = np.abs(X[-1, :-1] - problem.xf)
    assert final[0] < 1e-2 and math.degrees(final[1]) < 1.0 and math.degrees(final[2]) < 1.0
    with pytest.raises(ValueError):
        mpc.step(0.0, problem.x0)                         # the depth is missing


def test_default_prediction_substep_keeps_rk4_stable_on_the_fastest_mode():
    """A stiff linear mode (-5 1/s) beside a slow one: the default substep keeps |lambda h| <= 2,
    inside RK4's stability region (2.785 on the real axis), and never exceeds the cycle."""
    import glidermpc as gm
    from glidermpc.ocp.mpc import RK4_STABLE_STEP, stable_substep

    class Stiff(gm.Model):
        state_names, state_units = ("fast", "slow"), ("-", "-")
        control_names, control_units = ("u",), ("-",)
        x_scale, u_scale = np.array([1.0, 1.0]), np.array([1.0])

        def _evaluate(self, x, u, jacobians):
            f = np.column_stack([-5.0 * x[:, 0] + u[:, 0], x[:, 0] - 0.1 * x[:, 1]])
            if not jacobians:
                return f, None, None
            A = np.tile(np.array([[-5.0, 0.0], [1.0, -0.1]]), (len(x), 1, 1))
            B = np.tile(np.array([[1.0], [0.0]]), (len(x), 1, 1))
            return f, A, B

    class Ref:
        t = np.linspace(0.0, 10.0, 11)

        def state_at(self, t):
            return np.zeros((np.size(t), 2))

        def control_at(self, t):
            return np.zeros((np.size(t), 1))

    h = stable_substep(Stiff(), Ref(), 4.0)
    assert h == pytest.approx(RK4_STABLE_STEP / 5.0) and 5.0 * h < 2.785
    assert stable_substep(Stiff(), Ref(), 0.1) == 0.1
