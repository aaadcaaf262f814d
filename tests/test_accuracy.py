"""Accuracy on request and the discretisation error every result reports (issue #15)."""
import numpy as np
import pytest

from glidermpc.glider.pullup import report_problem, solve_pullup
from glidermpc.glider.refinement import end_graded_grid, refine_grid
from glidermpc.glider.rigid_pullup import rigid_body_problem

RIGID_CONVERGED = 6.7369295e-05   # graded grids N = 300 and 600 agree to 5e-9 relative


def test_every_result_reports_its_discretisation_error():
    r = solve_pullup(report_problem(), fly_out=False)
    err = r.counters["discretisation_error"]
    assert 0 <= err["cost_rel"] < 1e-6


def test_rigid_default_within_1e4_of_the_converged_mesh():
    r = solve_pullup(rigid_body_problem(), fly_out=False)
    assert r.status == "converged"
    assert abs(r.cost - RIGID_CONVERGED) / RIGID_CONVERGED < 1e-4
    assert r.counters["discretisation_error"]["cost_rel"] < 1e-3


def test_accuracy_refines_until_two_grids_agree():
    r = solve_pullup(rigid_body_problem(N=50, grid="uniform"), fly_out=False, accuracy=1e-4)
    assert r.counters["accuracy_met"], r.counters["refinement"]
    assert r.problem.N > 50
    assert abs(r.cost - RIGID_CONVERGED) / RIGID_CONVERGED < 2e-4
    assert r.counters["discretisation_error"]["measured_cost_rel"] <= 1e-4


def test_bad_accuracy_is_one_line_error():
    with pytest.raises(ValueError, match="accuracy"):
        solve_pullup(report_problem(), accuracy=-1.0)


def test_grids():
    g = end_graded_grid(60.0, 100)
    assert g[0] == 0.0 and g[-1] == 60.0 and np.all(np.diff(g) > 0)
    assert np.diff(g)[-1] < np.diff(g)[0] / 5
    r = refine_grid(np.linspace(0, 1, 5), np.array([0.0, 0.0, 0.0, 1.0]))
    assert len(r) == 6 and 0.875 in r


def test_an_accuracy_the_grid_cannot_reach_is_reported_not_met(monkeypatch, capsys):
    # 40 cc/s, tf = 120 s: the speed touches its floor between two nodes, and the touch moves as
    # the grid is refined, so the states do not settle; the refinement stops at the cap on the
    # grid's size, and the result, its message and the CLI say the accuracy was not met
    import glidermpc.glider.pullup as pullup
    from glidermpc.cli import main
    from glidermpc.glider.units import U_from_pump_rate_ccps

    monkeypatch.setattr(pullup, "MAX_REFINED_INTERVALS", 300)
    r = solve_pullup(report_problem(tf=120.0, pump_max=U_from_pump_rate_ccps(40.0)), fly_out=False, accuracy=1e-5)
    assert r.status == "converged" and not r.counters["accuracy_met"]
    assert r.problem.N <= 300 < 2 * r.problem.N
    assert "more than 300" in r.counters["accuracy_note"] and "not met" in r.message
    last = r.counters["refinement"][-1]
    assert last["cost_change_rel"] > 1e-5 or last["state_change_scaled"] > 1e-5
    assert main(["pullup", "--accuracy", "1e-6"]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("accuracy"))
    assert "1e-06 met on N = " in line and "against the grid before" in line
