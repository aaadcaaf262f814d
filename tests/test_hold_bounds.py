"""Bounds held between the nodes (``solve_pullup(hold_bounds=)``, ``--hold-bounds``), and the SCP's
stall test that ends a creep along a flat valley."""
import dataclasses
import math

import numpy as np
import pytest

from glidermpc.cli import main
from glidermpc.glider import continuation as cont
from glidermpc.glider.guesses import pump_arc_guess
from glidermpc.glider.pullup import (HOLD_BOUNDS_TOLERANCE, default_settings, rate_limit_time, report_problem,
                                     solve_pullup)
from glidermpc.glider.units import U_from_pump_rate_ccps
from glidermpc.ocp.scp import SCPSolver
from glidermpc.ocp.shooting import MultipleShooting


@pytest.fixture(scope="module")
def floor_40ccps_120s():
    problem = report_problem(tf=120.0, pump_max=U_from_pump_rate_ccps(40.0))
    return problem, solve_pullup(problem), solve_pullup(problem, hold_bounds=HOLD_BOUNDS_TOLERANCE)


def test_the_speed_floor_holds_between_the_nodes_when_asked(floor_40ccps_120s):
    problem, at_nodes, held = floor_40ccps_120s
    floor = float(problem.x_lo[0])
    tol_mps = HOLD_BOUNDS_TOLERANCE * float(problem.model.x_scale[0])
    # at the nodes only, the path dips well below the floor between two of them (2.7 mm/s)
    assert at_nodes.problem.N == 100 and at_nodes.flyout["between_nodes"]["V"]["excess"] > 1e-3
    assert held.status == "converged" and held.problem.N > 100
    assert np.ptp(np.diff(held.t)) > 0.5          # the grid is finer where the floor is touched
    # the fly-out (an adaptive integration) finds the path at most tol below the floor anywhere
    assert held.flyout["between_nodes"]["V"]["excess"] <= tol_mps
    assert held.X[:, 0].min() >= floor - 1e-9
    # the refined schedule still reaches its end state when flown again
    err = held.flyout["target_error"]
    assert abs(err["V"]) < 1e-6 and abs(err["gamma"]) < 1e-6
    record = held.counters["bounds_between_nodes"]
    assert record["held"] and record["N"][0] == 100 and record["N"][-1] == held.problem.N
    assert record["excess"][0] > 10 * HOLD_BOUNDS_TOLERANCE >= record["excess"][-1]
    # holding the floor on more of the path costs more on the same branch
    assert record["cost_at_nodes_only"] == pytest.approx(at_nodes.cost, rel=1e-12)
    assert at_nodes.cost < held.cost < 1.01 * at_nodes.cost


def test_an_unbounded_problem_is_left_as_it_is():
    problem = report_problem()
    plain, held = solve_pullup(problem), solve_pullup(problem, hold_bounds=HOLD_BOUNDS_TOLERANCE)
    assert held.problem.N == 100 and held.cost == pytest.approx(plain.cost, rel=1e-12)
    assert held.counters["bounds_between_nodes"]["note"] == "no state is bounded"


@pytest.mark.parametrize("value", [0.0, -1e-4, math.nan, math.inf, 0.5])
def test_a_bad_tolerance_is_refused_naming_it(value):
    with pytest.raises(ValueError, match="hold_bounds"):
        solve_pullup(report_problem(), hold_bounds=value)


def test_the_command_line_says_what_holding_the_bounds_did(capsys):
    rc = main(["pullup", "--pump-max-ccps", "40", "--tf", "90", "--hold-bounds"])
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("bounds"))
    assert rc == 0 and line.startswith("bounds      held between the nodes within 0.0001 (scaled): grid N = 100 ->")
    assert "with the bounds at the nodes only" in line
    # at 45 s the floor holds between the nodes of the grid as it is
    rc = main(["pullup", "--pump-max-ccps", "40", "--tf", "45", "--hold-bounds"])
    out = capsys.readouterr().out
    assert rc == 0 and "bounds      held between the nodes within 0.0001 (scaled) on the grid as it is" in out
    rc = main(["pullup", "--hold-bounds"])
    out = capsys.readouterr().out
    assert rc == 0 and "bounds      between the nodes: no state is bounded" in out


def test_a_creep_along_a_flat_valley_ends_by_the_stall_test_where_a_tighter_one_gains_nothing():
    """Coarse pump timings at 40 cc/s, tf = 120 s: the speed floor's touch slides between the
    nodes and the cost creeps down by 1e-8-1e-7 an iteration. Those the stall test ends (cost
    fallen by less than 1e-6 over 10 iterations) end within 1e-6 of where a run without it
    ends, in fewer iterations."""
    problem = report_problem(tf=120.0, pump_max=U_from_pump_rate_ccps(40.0))
    coarse = cont.problem_at_tf(problem, 120.0, N=25)
    tr = MultipleShooting(max_substep=2.0)
    disc = tr.discretize(coarse)
    window = 120.0 - rate_limit_time(problem)
    stalled = 0
    for start in np.linspace(0.0, window, 5):
        runs = []
        for tol_stall in (default_settings(coarse).tol_stall, 1e-15):
            st = dataclasses.replace(default_settings(coarse), max_iterations=400, tol_stall=tol_stall)
            s = SCPSolver(coarse, pump_arc_guess(disc, float(start)), transcription=tr, settings=st,
                          discretization=disc)
            s.run()
            assert s.status.value == "converged", s.message
            runs.append(s)
        stopped, full = runs
        if "the cost changed" in stopped.message:
            stalled += 1
            assert stopped.counters.iterations < full.counters.iterations
            j_stop, j_full = stopped.cost.value(stopped.z), full.cost.value(full.z)
            assert j_full <= j_stop * (1 + 1e-12) and j_stop - j_full <= 1e-6 * j_full
    assert stalled >= 2


def test_the_stall_window_must_be_a_whole_number():
    from glidermpc.ocp.scp import SCPSettings

    with pytest.raises(TypeError, match="stall_iterations"):
        SCPSettings(stall_iterations=2.5)
    with pytest.raises(ValueError, match="stall_iterations"):
        SCPSettings(stall_iterations=0)
    for bad in (0.0, -1e-6, float("nan"), 1.0, 1e300):
        with pytest.raises(ValueError, match="tol_stall"):
            SCPSettings(tol_stall=bad)
