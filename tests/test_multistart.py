"""Evidence for the branch (issue #15, item 4): multistart records every start, finds the two
branches of the report's case and keeps the cheaper one, which flies to the end state.

The report's problem at tf = 30 s has two local optima. The best pumps heavier first, dives
steeply (to about -66 deg) to gain speed and pulls up late; the other pumps light at once,
never gets heavier than its start, overshoots the final buoyancy and dives only to about -25 deg.
Each is checked here on its own, independently of the SCP's convergence test: the cost by
quadrature of the controls, the end state by flying the controls again with ``solve_ivp``, the
first-order conditions by the certificate with costates fitted to the trajectory.
"""
import math

import numpy as np
import pytest

from glidermpc.glider.pullup import (MULTISTART_TRIAL_ITERATIONS, STRATEGIES, Attempt, guess_for_shape,
                                     report_problem, solve_pullup)
from glidermpc.glider.start_rule import SCANNING_STRATEGIES
from glidermpc.verify import certify_schedule

R = 100.0          # the report's Ralpha = RU


@pytest.fixture(scope="module")
def multistart30():
    return solve_pullup(report_problem(tf=30.0), strategy="multistart")


def _quadrature_cost(result, n=20001):
    t = np.linspace(0.0, result.problem.tf, n)
    u = result.control_at(t)
    return 0.5 * np.trapezoid(R * u[:, 0] ** 2 + R * u[:, 1] ** 2, t)


def _scaled_target_error(result):
    err = result.flyout["target_error"]
    scale = result.model.x_scale
    return max(abs(err[n]) / s for n, s in zip(result.model.state_names, scale))


def test_every_start_is_recorded(multistart30):
    r = multistart30
    starts = [a.start for a in r.attempts]
    # every start of the table but the pump-timing scan, which needs a pump rate bound
    assert starts == [n for n in STRATEGIES["multistart"] if n not in SCANNING_STRATEGIES] and len(set(starts)) >= 8
    for a in r.attempts:
        assert isinstance(a, Attempt)
        assert a.status in ("converged", "max_iterations", "infeasible", "solver_failed", "guess_failed")
        assert a.iterations >= 0 and a.time_s >= 0.0
        assert a["shape"] == a.start and a["cost"] == a.cost        # it reads as the engine's dicts too
    d = r.to_dict()
    assert [a["start"] for a in d["attempts"]] == starts
    assert d["units"]["attempts.time_s"] == "s"


def test_two_branches_reported_with_both_costs(multistart30):
    r = multistart30
    found = r.counters["branches"]
    assert len(found) >= 2
    cheap, dear = found[0], found[1]
    assert dear["cost"] > 1.5 * cheap["cost"]            # distinct optima, not round-off
    assert "2 branches" in r.message or f"{len(found)} branches" in r.message
    assert f"{cheap['cost']:.6g}" in r.message and f"{dear['cost']:.6g}" in r.message
    # every converged start names its branch, and the branch's cost is the start's
    for a in r.attempts:
        if a.converged:
            assert a.start in found[a.branch]["starts"]
            assert a.cost == pytest.approx(found[a.branch]["cost"], rel=1e-6)
    # several structurally different starts reach the cheaper branch
    assert len(cheap["starts"]) >= 2


def test_the_cheaper_branch_is_kept_and_flies_to_the_end_state(multistart30):
    r = multistart30
    converged = [a.cost for a in r.attempts if a.converged]
    assert r.success and r.strategy in r.counters["branches"][0]["starts"]
    assert r.cost <= min(converged) * (1 + 1e-6)
    assert r.cost == pytest.approx(_quadrature_cost(r), rel=1e-6)
    assert _scaled_target_error(r) < 1e-6                  # flown again by solve_ivp, it arrives


def test_both_branches_are_local_optima_of_different_shape(multistart30):
    r = multistart30
    found = r.counters["branches"]
    by_branch = {}
    for a in r.attempts:
        if a.converged:
            by_branch.setdefault(a.branch, a.result)
    best, other = by_branch[0], by_branch[1]
    for res, b in ((best, found[0]), (other, found[1])):
        assert res.cost == pytest.approx(_quadrature_cost(res), rel=1e-6)
        assert res.cost == pytest.approx(b["cost"], rel=1e-6)
        res.fly_out()
        assert _scaled_target_error(res) < 1e-5             # a real trajectory to the climb too
    cert = certify_schedule(other, costates="estimated")    # costates fitted, not the SCP's duals
    assert cert.passed, cert.summary()
    wt0 = best.problem.x0[2]
    # the best pumps heavier first and dives steeply; the other pumps light at once
    assert best.X[:, 2].max() > wt0 + 0.01 and math.degrees(best.X[:, 1].min()) < -50.0
    assert other.X[:, 2].max() <= wt0 + 1e-9 and math.degrees(other.X[:, 1].min()) > -40.0


def test_cli_prints_the_table_of_starts(multistart30, capsys):
    from glidermpc.commands.pullup import _print_attempts

    _print_attempts(multistart30)
    out = capsys.readouterr().out
    for a in multistart30.attempts:
        assert a.start in out
    for b in multistart30.counters["branches"]:
        assert f"{b['cost']:.6g}" in out
    assert "(kept)" in out


def test_one_start_prints_no_table(capsys):
    from glidermpc.commands.pullup import _print_attempts

    r = solve_pullup(report_problem(tf=30.0, N=40), fly_out=False)
    assert len(r.attempts) == 1
    _print_attempts(r)
    assert capsys.readouterr().out == ""


def test_a_short_trial_budget_keeps_the_best_branch(monkeypatch):
    # every start paused after 3 iterations: the cheapest goes on (nothing has converged yet),
    # and after it only the starts that are still below the best converged cost
    import glidermpc.glider.pullup as pullup

    monkeypatch.setattr(pullup, "MULTISTART_TRIAL_ITERATIONS", 3)
    r = solve_pullup(report_problem(tf=30.0, N=50), strategy="multistart", fly_out=False)
    assert r.success
    best = r.counters["branches"][0]["cost"]
    assert best == pytest.approx(solve_pullup(report_problem(tf=30.0, N=50), fly_out=False).cost, rel=1e-6)
    for a in r.attempts:
        if a.stopped_early:
            assert a.iterations == 3 and a.cost >= best and a.status == "max_iterations"
        elif a.status != "guess_failed":
            assert a.iterations > 3 or a.converged
    assert MULTISTART_TRIAL_ITERATIONS == 40        # the module's own value is untouched


@pytest.mark.slow
@pytest.mark.parametrize("tf", [60.0, 90.0, 200.0])
def test_multistart_finds_the_continuation_branch_at_long_tf(tf):
    # the best branch continues smoothly from tf = 30 s (J(90 s) about 0.3410 by IPOPT from a
    # continuation in tf at N = 400, issue #15); the starts that stopped at the trial budget
    # were all above it
    r = solve_pullup(report_problem(tf=tf), strategy="multistart")
    auto = solve_pullup(report_problem(tf=tf), fly_out=False)
    assert r.success and r.cost <= auto.cost * (1 + 1e-6)
    if tf == 90.0:
        assert r.cost == pytest.approx(0.3410, abs=2e-4)
    assert _scaled_target_error(r) < 1e-6
    for a in r.attempts:
        if a.stopped_early:
            assert a.cost > r.cost


@pytest.mark.slow
def test_tf60_two_branches():
    # without the speed floor, which the second branch's slow climb would touch
    r = solve_pullup(report_problem(tf=60.0, speed_min=0.0), strategy="multistart")
    found = r.counters["branches"]
    assert len(found) >= 2 and found[1]["cost"] > 2.0 * found[0]["cost"]
    assert r.cost == pytest.approx(found[0]["cost"], rel=1e-6)
    assert r.cost == pytest.approx(_quadrature_cost(r), rel=1e-6)
    other = next(a.result for a in r.attempts if a.branch == 1)
    assert certify_schedule(other, costates="estimated").passed


@pytest.mark.slow
def test_cli_multistart_json_has_the_attempts(tmp_path, capsys):
    import json

    from glidermpc.cli import main

    path = tmp_path / "p.json"
    assert main(["pullup", "--multistart", "--tf", "30", "--intervals", "50", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "starts      8 tried" in out and "branches    1: J = " in out
    d = json.loads(path.read_text())
    assert len(d["attempts"]) == 8
    assert {a["start"] for a in d["attempts"]} == set(STRATEGIES["multistart"]) - set(SCANNING_STRATEGIES)
    costs = sorted(b["cost"] for b in d["counters"]["branches"])
    assert d["cost"] == pytest.approx(costs[0], rel=1e-6) and len(costs) >= 2


@pytest.mark.slow
def test_tf90_second_branch_exists_above_the_kept_one():
    # at tf = 90 s the starts that multistart stops at the trial budget (light-first at 0.75)
    # sit on a second branch: the light-first optimum of 60 s (0.8407), stretched to 90 s, ends
    # there, at about 0.717 (IPOPT from a straight line: 0.73, issue #15), twice the kept 0.341
    from glidermpc.glider.continuation import transfer_guess
    from glidermpc.ocp.scp import SCPSettings
    from glidermpc.ocp.shooting import MultipleShooting

    # (without the speed floor, which the second branch's slow climb would touch)
    kept = solve_pullup(report_problem(tf=90.0, speed_min=0.0), strategy="multistart", fly_out=False)
    p60 = report_problem(tf=60.0, speed_min=0.0)
    r60 = solve_pullup(p60, guess=guess_for_shape("light-first", MultipleShooting().discretize(p60)), fly_out=False)
    assert r60.success and r60.cost > 2.0 * solve_pullup(report_problem(tf=60.0), fly_out=False).cost
    p90 = report_problem(tf=90.0, speed_min=0.0)
    guess = transfer_guess(r60, MultipleShooting().discretize(p90))
    other = solve_pullup(p90, guess=guess, settings=SCPSettings(max_iterations=200))
    assert other.success
    assert 0.6 < other.cost < 0.8 and other.cost > 2.0 * kept.cost
    assert other.cost == pytest.approx(_quadrature_cost(other), rel=1e-6)
    assert _scaled_target_error(other) < 1e-5
    assert certify_schedule(other, costates="estimated").passed
    stopped = [a for a in kept.attempts if a.stopped_early]
    assert stopped and all(a.cost > kept.cost for a in stopped)
