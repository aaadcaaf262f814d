"""A final time shorter than an actuator's rate limit allows is infeasible before any solve."""
import numpy as np
import pytest

from glidermpc.glider.pullup import rate_limit_time, rate_limits, report_problem, solve_pullup
from glidermpc.glider.rigid_pullup import rigid_body_problem
from glidermpc.glider.units import U_from_pump_rate_ccps
from glidermpc.ocp.scp import SCPSolver
from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.ocp.status import Status

PUMP_40_CCPS = U_from_pump_rate_ccps(40.0)


def test_a_pump_too_slow_for_tf_is_infeasible_without_an_iteration_as_the_scp_finds_by_iterating():
    problem = report_problem(tf=25.0, pump_max=PUMP_40_CCPS)
    (limit,) = rate_limits(problem)
    assert (limit.state, limit.control) == ("Wt", "U")
    assert limit.seconds == pytest.approx(abs(problem.xf[2] - problem.x0[2]) / PUMP_40_CCPS, rel=1e-12)
    r = solve_pullup(problem, fly_out=False)
    assert r.status == "infeasible" and r.iterations == 0
    assert "shorter than the 30.77 s that Wt needs" in r.message
    # at its bound the pump leaves Wt short of its end value by change - rate * tf
    assert r.violation["value"] == pytest.approx(limit.change - PUMP_40_CCPS * 25.0, rel=1e-12)
    # the SCP itself, started from the dive-then-climb guess, reaches the same verdict by iterating
    from glidermpc.glider.pullup import guess_for_shape

    disc = MultipleShooting().discretize(problem)
    s = SCPSolver(problem, guess_for_shape("dive-then-climb", disc), discretization=disc)
    assert s.run() is Status.INFEASIBLE and s.counters.iterations > 0


def test_a_battery_too_slow_for_tf_is_infeasible_at_once_and_a_tf_it_allows_is_solved():
    rate = 0.69e-3                                    # a Slocum's battery speed [m/s]
    r = solve_pullup(rigid_body_problem(tf=20.0, xcm_rate_max=rate), fly_out=False)
    assert r.status == "infeasible" and r.iterations == 0
    assert "Xcm needs to change" in r.message and "decided before any solve" in r.message
    bound = rate_limit_time(rigid_body_problem(tf=20.0, xcm_rate_max=rate))
    assert bound == pytest.approx(37.37, abs=0.01)
    ok = solve_pullup(rigid_body_problem(tf=150.0, xcm_rate_max=rate), fly_out=False)
    assert ok.status == "converged" and "decided before any solve" not in ok.message


def test_the_rate_limit_takes_the_bound_in_the_direction_of_the_change():
    # Wt falls from +0.124 to -0.124 m/s^2: only the lower bound of U can carry it
    problem = report_problem(tf=30.0, pump_max=PUMP_40_CCPS)
    lo, hi = np.array(problem.u_lo, float), np.array(problem.u_hi, float)
    hi[1], lo[1] = 10 * PUMP_40_CCPS, -0.5 * PUMP_40_CCPS
    (limit,) = rate_limits(problem.replace(u_lo=lo, u_hi=hi))
    assert limit.rate == pytest.approx(0.5 * PUMP_40_CCPS, rel=1e-12)
    assert limit.seconds == pytest.approx(2 * rate_limit_time(problem), rel=1e-12)
