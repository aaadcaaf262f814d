"""The floor of forward flight (issue #15): stall speed, the speed bound of the point-mass
pull-up, and the starts the default runs side by side where the pump's rate is bounded."""
import math

import numpy as np
import pytest

from glidermpc.glider.params import SLOCUM_REPORT
from glidermpc.glider.pullup import BRANCH_RTOL, PUMP_BOUNDED_STARTS, REPORT_BC, report_problem, solve_pullup
from glidermpc.glider.steady import STALL_MARGIN, stall_speed, steady_glide
from glidermpc.glider.units import U_from_pump_rate_ccps


def _model():
    return report_problem().model


@pytest.mark.parametrize("W", [0.5, 6.2, -6.2, 20.0])
def test_stall_speed_is_the_steady_glide_at_the_margin_that_carries_the_weight(W):
    m = _model()
    vs = stall_speed(m, W)
    glide = steady_glide(m, vs, STALL_MARGIN)
    assert glide.W == pytest.approx(abs(W), rel=1e-10)
    # lift and drag scale with V^2: four times the weight needs twice the speed
    assert stall_speed(m, 4 * W) == pytest.approx(2 * vs, rel=1e-12)
    # a larger angle of attack carries the weight slower
    assert stall_speed(m, W, math.radians(10.0)) < vs


def test_the_report_vehicles_floor_lies_below_its_end_speed():
    W = REPORT_BC["Wt0"] * SLOCUM_REPORT.m
    vs = stall_speed(_model(), W)
    assert 0.5 < vs < REPORT_BC["V0"]
    bounded = U_from_pump_rate_ccps(40.0)
    assert report_problem(pump_max=bounded).x_lo[0] == pytest.approx(vs, rel=1e-12)
    assert not np.isfinite(report_problem(pump_max=bounded, speed_min=0.0).x_lo[0])
    # the default floor is where the pump's rate is bounded; unbounded or held, none
    assert not np.isfinite(report_problem().x_lo[0])
    assert not np.isfinite(report_problem(pump_max=bounded, fixed_pump=True).x_lo[0])
    assert report_problem(speed_min=0.65).x_lo[0] == 0.65


@pytest.mark.parametrize("tf", [30.0, 60.0, 300.0])
def test_the_floor_changes_nothing_where_the_pump_is_unbounded(tf):
    vs = stall_speed(_model(), REPORT_BC["Wt0"] * SLOCUM_REPORT.m)
    floored = solve_pullup(report_problem(tf=tf, speed_min=vs), fly_out=False)
    free = solve_pullup(report_problem(tf=tf), fly_out=False)
    assert floored.status == free.status == "converged"
    assert free.X[:, 0].min() > vs + 0.05
    assert floored.cost == pytest.approx(free.cost, rel=1e-9)


def test_a_slow_pump_rides_the_floor_where_without_it_the_glider_all_but_stops():
    # 20 cc/s, tf = 100 s: without the floor the cheapest path found slows to a few cm/s and
    # flips through the vertical (gamma' has V in its denominator); with it, V touches the floor
    p = report_problem(tf=100.0, pump_max=U_from_pump_rate_ccps(20.0))
    r = solve_pullup(p, fly_out=False)
    assert r.status == "converged"
    floor = p.x_lo[0]
    assert r.X[:, 0].min() >= floor * (1 - 1e-6)
    assert r.X[:, 0].min() == pytest.approx(floor, rel=1e-4)
    free = solve_pullup(report_problem(tf=100.0, pump_max=U_from_pump_rate_ccps(20.0), speed_min=0.0),
                        fly_out=False)
    assert free.X[:, 0].min() < 0.5 * floor
    assert free.cost < r.cost              # the floor is a constraint: it costs effort


def test_the_pump_bounded_default_keeps_the_cheapest_of_its_starts():
    r = solve_pullup(report_problem(tf=61.0, pump_max=U_from_pump_rate_ccps(40.0)), fly_out=False)
    assert [a.start for a in r.attempts] == list(PUMP_BOUNDED_STARTS)
    converged = [a for a in r.attempts if a.converged]
    assert converged
    # a start not converged was given up for a reason, at a cost above the kept one's
    for a in r.attempts:
        if not a.converged:
            assert a.stopped_early and ("could not reach" in a.message or "above the best" in a.message)
            assert a.cost > r.cost
    # the kept start is the first in order on the cheapest branch (its starts agree to BRANCH_RTOL)
    assert r.cost == pytest.approx(min(a.cost for a in converged), rel=BRANCH_RTOL)
    assert r.strategy in [a.start for a in converged if a.cost <= r.cost * (1 + BRANCH_RTOL)]
    assert r.counters["branches"][0]["cost"] == pytest.approx(r.cost, rel=1e-9)


@pytest.mark.parametrize("value", [0.9, -0.1, float("nan")])
def test_a_floor_outside_its_range_is_refused_naming_it(value):
    with pytest.raises(ValueError, match="speed_min") as e:
        report_problem(speed_min=value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("extra", [["--speed-min", "0.9"], ["--speed-min", "-1"], ["--speed-min", "fast"],
                                   ["--speed-min", "nan"], ["--speed-min", "1e9"],
                                   ["--speed-min", "0.7", "--vf", "0.5"],          # above an end speed
                                   ["--speed-min", "0", "--model", "rigid-body"]])  # a point-mass flag
def test_the_cli_refuses_a_bad_floor_in_one_line(extra, capsys, tmp_path):
    from glidermpc.cli import main

    out = tmp_path / "p.json"
    assert main(["pullup", *extra, "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--speed-min" in err
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_every_start_called_converged_is_stationary():
    # 20 cc/s, tf = 100 s: the held-pump start, freed, once passed for converged after one
    # rejected step (a second-order correction whose model predicted a rise, at 3.5196 where the
    # free optimum is 1.8533). Restarted from each converged start without corrections, the SCP
    # must stay put
    from glidermpc.ocp.scp import SCPSettings

    p = report_problem(tf=100.0, pump_max=U_from_pump_rate_ccps(20.0))
    r = solve_pullup(p, fly_out=False)
    converged = [a for a in r.attempts if a.converged]
    assert converged
    plain = SCPSettings(max_iterations=200, second_order_correction=False)
    for a in converged:
        # on the transcription it converged on (the pump-bounded default's starts integrate
        # more coarsely where the intervals are long, and only the kept one is polished)
        again = solve_pullup(p, guess=(a.result.X, a.result.U), settings=plain, fly_out=False,
                             transcription=a.result.disc.transcription)
        assert again.status == "converged" and again.iterations <= 3, (a.start, again.iterations)
        assert again.cost == pytest.approx(a.cost, rel=1e-8), a.start


@pytest.mark.parametrize("W, margin, name", [(float("nan"), STALL_MARGIN, "W"), (float("inf"), STALL_MARGIN, "W"),
                                             (6.2, 0.0, "alpha_margin"), (6.2, -0.1, "alpha_margin"),
                                             (6.2, 2.0, "alpha_margin")])
def test_stall_speed_refuses_what_no_glide_can_carry(W, margin, name):
    with pytest.raises(ValueError, match=name) as e:
        stall_speed(_model(), W, margin)
    assert "\n" not in str(e.value) and "finite finite" not in str(e.value)


def test_the_path_between_the_nodes_is_checked_against_the_floor(capsys):
    # 40 cc/s, tf = 120 s: the floor holds at the nodes, where the transcription puts it, and the
    # speed dips a few mm/s below it between two of them; the check finds the dip that an
    # independent integration (DOP853 over that interval, 2001 points) finds, to 1e-7 m/s
    from scipy.integrate import solve_ivp

    from glidermpc.cli import main

    p = report_problem(tf=120.0, pump_max=U_from_pump_rate_ccps(40.0))
    r = solve_pullup(p)
    floor = p.x_lo[0]
    assert r.X[:, 0].min() >= floor * (1 - 1e-9)
    dip = r.flyout["between_nodes"]["V"]
    assert dip["bound"] == "lower" and dip["limit"] == floor
    assert 1e-4 < dip["excess"] < 1e-2
    k = int(np.searchsorted(r.t, dip["t"]) - 1)
    sol = solve_ivp(lambda t, x: r.model.f(x[None, :], r.control_at(t)[None, :])[0], (r.t[k], r.t[k + 1]), r.X[k],
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    lowest = sol.sol(np.linspace(r.t[k], r.t[k + 1], 2001))[0].min()
    assert dip["extreme"] == pytest.approx(lowest, abs=1e-7)
    for bad in (1, 0, -3, 2.5, float("nan"), True, "20", 10 ** 9):
        with pytest.raises(ValueError, match="subdivisions"):
            r.between_nodes(bad)
    # the report's pull-up has no state bound: nothing to check
    assert "between_nodes" not in solve_pullup(report_problem(tf=30.0)).flyout
    assert main(["pullup", "--tf", "120", "--pump-max-ccps", "40"]) == 0
    assert "holds at the nodes; between them V falls to 0.5977 m/s at t = 51.0 s (2.69 mm/s below)" in \
        capsys.readouterr().out
