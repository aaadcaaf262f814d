"""The default strategy's starts under a bounded pump rate: what each contributes, and when a
running start is given up (glidermpc.glider.pullup)."""
from types import SimpleNamespace

import numpy as np
import pytest

from glidermpc.glider.pullup import (HELD_PUMP_ITERATIONS, PUMP_BOUNDED_STARTS, REACH_CHUNK, _run_while_in_reach,
                                     report_problem, solve_pullup)
from glidermpc.glider.units import U_from_pump_rate_ccps, pump_rate_ccps_from_U
from glidermpc.ocp.status import Status


def test_the_held_pump_leads_to_a_cheaper_branch_even_where_it_cannot_be_flown():
    # 40 cc/s, tf = 150 s: with the speed floor a pump held at its constant rate cannot keep the
    # glider flying (the held problem is infeasible), yet its iterate, freed, converges on a
    # branch 4.6 % cheaper than the shaped start's
    p = report_problem(tf=150.0, pump_max=U_from_pump_rate_ccps(40.0))
    r = solve_pullup(p, strategy="fixed-pump")
    assert r.status == "converged"
    held = next(a for a in r.attempts if a.start == "fixed-pump").steps[0]
    assert held["problem"] == "pump held" and held["status"] != "converged"
    assert held["iterations"] == HELD_PUMP_ITERATIONS
    shaped = solve_pullup(p, strategy="dive-then-climb", fly_out=False)
    assert shaped.status == "converged"
    assert r.cost < 0.97 * shaped.cost
    # what was kept is flyable: the pump within its rate, the speed on or above the floor, and
    # the schedule, flown again, ends where it should
    assert np.abs(pump_rate_ccps_from_U(r.control_at(r.t)[:, 1])).max() <= 40.0 * (1 + 1e-6)
    assert r.X[:, 0].min() >= p.x_lo[0] * (1 - 1e-6)
    err = r.flyout["target_error"]
    assert max(abs(err[n]) / s for n, s in zip(r.model.state_names, r.model.x_scale)) < 1e-6


class _Crawl:
    """A stand-in for a running SCP solver whose cost falls by ``fall`` per iteration."""

    def __init__(self, cost, fall, converge_at, max_iterations=200, defect=1e-9):
        self.z = np.zeros(1)
        self._cost, self.fall, self.converge_at = cost, fall, converge_at
        self.status = Status.RUNNING
        self.counters = SimpleNamespace(iterations=40)
        self.settings = SimpleNamespace(max_iterations=max_iterations)
        self.defect_norm = defect
        self.cost = SimpleNamespace(value=lambda z: self._cost)

        self.history = [SimpleNamespace(iteration=k, cost=cost + (40 - k) * fall) for k in range(1, 41)]

    def step(self):
        self.counters.iterations += 1
        self._cost -= self.fall
        self.history.append(SimpleNamespace(iteration=self.counters.iterations, cost=self._cost))
        if self.counters.iterations >= self.converge_at:
            self.status = Status.CONVERGED


def test_a_start_that_cannot_reach_the_best_at_its_rate_is_stopped():
    # 1.6 % above the best, falling 1e-5 an iteration: 160 iterations left reach 0.0016 of 0.05
    # (judged at once, on its last REACH_CHUNK iterations' history)
    s = _Crawl(cost=3.15, fall=1e-5, converge_at=150)
    why = _run_while_in_reach(s, best_cost=3.10)
    assert s.status is Status.RUNNING and s.counters.iterations == 40
    assert "could not reach" in why and "3.1" in why
    assert REACH_CHUNK == 10


def test_a_start_falling_fast_enough_runs_to_its_end():
    # 2.3 % above, falling 6e-4 an iteration: it might end cheaper, so it runs on
    s = _Crawl(cost=1.2815, fall=6e-4, converge_at=94)
    assert _run_while_in_reach(s, best_cost=1.2603) is None
    assert s.status is Status.CONVERGED and s.counters.iterations == 94


def test_a_trial_in_reach_pauses_at_its_budget():
    # round 1 judges a trial the same way but stops it at the trial budget, still running
    s = _Crawl(cost=1.30, fall=1e-3, converge_at=150)
    assert _run_while_in_reach(s, best_cost=1.26, until=47) is None
    assert s.status is Status.RUNNING and s.counters.iterations == 47


def test_a_start_far_from_feasible_is_not_judged_by_its_cost():
    # its cost may still rise as the defects close: only a nearly feasible start is compared
    s = _Crawl(cost=5.0, fall=0.0, converge_at=120, defect=1e-2)
    assert _run_while_in_reach(s, best_cost=1.0) is None
    assert s.status is Status.CONVERGED


@pytest.mark.slow
@pytest.mark.parametrize("ccps, tf", [(40.0, 300.0), (20.0, 100.0), (20.0, 300.0)])
def test_the_default_is_no_dearer_than_any_of_its_starts_run_to_the_end(ccps, tf):
    # the default gives each start a trial budget and runs on only those that could still win;
    # each of its starts, and each of the four it replaced, run alone to its end must find
    # nothing cheaper
    p = report_problem(tf=tf, pump_max=U_from_pump_rate_ccps(ccps))
    r = solve_pullup(p, fly_out=False)
    assert r.status == "converged"
    for name in PUMP_BOUNDED_STARTS + ("continuation", "straight", "fixed-pump"):
        alone = solve_pullup(p, strategy=name, fly_out=False)
        if alone.status == "converged":
            assert r.cost <= alone.cost * (1 + 1e-6), name


def test_the_straight_line_settles_on_a_coarse_grid_first():
    # its solve on a grid four times coarser comes first, and the problem's grid only polishes
    from glidermpc.glider.pullup import COARSE_GRID_FACTOR

    p = report_problem(tf=61.0, pump_max=U_from_pump_rate_ccps(40.0))
    r = solve_pullup(p, strategy="straight", fly_out=False)
    straight = next(a for a in r.attempts if a.start == "straight")
    coarse = straight.steps[-1]
    assert coarse["problem"] == "coarse grid" and coarse["N"] == p.N // COARSE_GRID_FACTOR
    assert coarse["status"] == "converged"
    # on the fine grid the coarse optimum is near: few iterations, and the same cost to 1 %
    assert straight.iterations < coarse["iterations"]
    assert straight.cost == pytest.approx(coarse["cost"], rel=1e-2)


@pytest.mark.slow
def test_the_coarse_grid_first_reaches_a_cheaper_branch(monkeypatch):
    # 40 cc/s, tf = 120 s: the straight line on the fine grid alone ends at 1.2888728, through
    # the coarse grid at 1.2844988
    import glidermpc.glider.pullup as pullup

    p = report_problem(tf=120.0, pump_max=U_from_pump_rate_ccps(40.0))
    r = solve_pullup(p, strategy="straight", fly_out=False)
    assert r.status == "converged"
    monkeypatch.setattr(pullup, "COARSE_FIRST_STARTS", ())
    fine = solve_pullup(p, strategy="straight", fly_out=False)
    assert fine.status == "converged"
    assert r.cost < fine.cost * (1 - 2e-3)


def test_the_kept_start_is_polished_on_the_problems_own_integration():
    # 40 cc/s, tf = 200 s (2 s intervals): the starts integrate with a 0.5 s substep, the kept
    # one is polished with the transcription's 0.1 s, and the result is a stationary point there
    from glidermpc.glider.pullup import WORK_SUBSTEP
    from glidermpc.ocp.scp import SCPSettings

    p = report_problem(tf=200.0, pump_max=U_from_pump_rate_ccps(40.0))
    r = solve_pullup(p, fly_out=False)
    assert r.status == "converged" and r.disc.transcription.max_substep == 0.1
    kept = next(a for a in r.attempts if a.start == r.strategy)
    polish = kept.steps[-1]
    assert polish["problem"] == "polished" and polish["status"] == "converged" and polish["max_substep"] == 0.1
    assert kept.cost == pytest.approx(r.cost, rel=1e-12)
    others = [a for a in r.attempts if a.converged and a is not kept]
    assert others and all(a.result.disc.transcription.max_substep == WORK_SUBSTEP for a in others)
    again = solve_pullup(p, guess=(r.X, r.U), settings=SCPSettings(second_order_correction=False), fly_out=False)
    assert again.status == "converged" and again.iterations <= 3
    assert again.cost == pytest.approx(r.cost, rel=1e-9)


def test_short_intervals_are_not_polished():
    p = report_problem(tf=61.0, pump_max=U_from_pump_rate_ccps(40.0))
    r = solve_pullup(p, fly_out=False)
    assert all(s.get("problem") != "polished" for a in r.attempts for s in a.steps)
    assert all(a.result.disc.transcription.max_substep == 0.1 for a in r.attempts if a.converged)


def test_a_pump_arc_guess_runs_the_pump_flat_out_from_its_start():
    from glidermpc.glider.guesses import pump_arc_guess
    from glidermpc.glider.pullup import rate_limit_time
    from glidermpc.ocp.shooting import MultipleShooting

    bound = U_from_pump_rate_ccps(40.0)
    p = report_problem(tf=120.0, N=240, pump_max=bound)
    disc = MultipleShooting().discretize(p)
    arc = rate_limit_time(p)
    X, U = pump_arc_guess(disc, 30.0)
    assert X[0] == pytest.approx(p.x0) and X[-1] == pytest.approx(p.xf)
    moving = (disc.t > 30.0 + 1.0) & (disc.t < 30.0 + arc - 1.0)
    held = (disc.t < 30.0 - 1.0) | (disc.t > 30.0 + arc + 1.0)
    assert np.allclose(np.abs(U[moving, 1]), bound, rtol=1e-9)      # flat out while it runs
    assert np.allclose(U[held, 1], 0.0, atol=1e-12)
    assert np.all(X[disc.t <= 30.0, 1] == pytest.approx(p.x0[1]))    # diving until the pump starts
    with pytest.raises(ValueError, match="start must be within"):
        pump_arc_guess(disc, 120.0 - arc + 1.0)
    with pytest.raises(ValueError, match="bounded pump rate"):
        pump_arc_guess(MultipleShooting().discretize(report_problem(tf=120.0)), 30.0)


def test_the_pump_timing_scan_needs_a_bounded_free_pump(capsys):
    from glidermpc.cli import main

    for strategy in ("pump-arcs", "pump-timing"):
        for problem in (report_problem(), report_problem(pump_max=U_from_pump_rate_ccps(40.0), fixed_pump=True)):
            with pytest.raises(ValueError, match=strategy):
                solve_pullup(problem, strategy=strategy)
        for command in ("pullup", "verify"):        # verify refused it only after every method failed
            assert main([command, "--strategy", strategy]) == 2
            err = capsys.readouterr().err.strip()
            assert strategy in err and "--pump-max-ccps" in err and "\n" not in err and "Traceback" not in err


@pytest.mark.slow
def test_the_default_reaches_the_branch_of_the_nine_timing_scan():
    # 40 cc/s, tf = 120 s: nine timings, each solved to its end, an independent look for the
    # cheapest branch: the default, with five timings ranked on the coarse grid, ends on it; and
    # it keeps the pump within its rate and the speed floor, and flies out
    p = report_problem(tf=120.0, pump_max=U_from_pump_rate_ccps(40.0))
    default = solve_pullup(p)
    r = solve_pullup(p, strategy="pump-arcs", fly_out=False)
    assert r.status == "converged" and r.strategy == "pump-arcs"
    assert sum(1 for s in r.attempts[0].steps if s["problem"] == "pump arc") == 9
    assert default.status == "converged" and default.cost <= r.cost * (1 + 1e-6)
    assert np.abs(pump_rate_ccps_from_U(default.control_at(default.t)[:, 1])).max() <= 40.0 * (1 + 1e-6)
    assert default.X[:, 0].min() >= p.x_lo[0] * (1 - 1e-6)
    err = default.flyout["target_error"]
    assert max(abs(err[n]) / s for n, s in zip(default.model.state_names, default.model.x_scale)) < 1e-6


def test_freeing_a_pump_the_problem_holds_is_refused(capsys, tmp_path):
    from glidermpc.cli import main

    with pytest.raises(ValueError, match="fixed-pump"):
        solve_pullup(report_problem(fixed_pump=True), strategy="fixed-pump")
    out = tmp_path / "s.json"
    assert main(["pullup", "--fixed-pump", "--strategy", "fixed-pump", "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--fixed-pump" in err and "\n" not in err and "Traceback" not in err and not out.exists()
    assert main(["verify", "--fixed-pump", "--strategy", "fixed-pump"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--fixed-pump" in err and "\n" not in err and "Traceback" not in err


def test_the_pump_timing_search_at_and_below_the_rate_limit():
    # below the 30.77 s a 40 cc/s pump needs there is no timing, and the request is infeasible
    # before any start runs; just above it there is one timing, flat out
    from glidermpc.glider.pullup import rate_limit_time

    p = report_problem(tf=25.0, pump_max=U_from_pump_rate_ccps(40.0))
    r = solve_pullup(p, strategy="pump-timing", fly_out=False)
    assert r.status == "infeasible" and "shorter than the 30.77 s" in r.message and r.iterations == 0
    tf = rate_limit_time(p) * (1 + 1e-5)
    r = solve_pullup(report_problem(tf=tf, pump_max=U_from_pump_rate_ccps(40.0)))
    assert r.status == "converged"
    timing = next(a for a in r.attempts if a.start == "pump-timing")
    assert [s["pump_start"] for s in timing.steps if s["problem"] == "pump timing"] == [0.0]
    assert np.abs(pump_rate_ccps_from_U(r.control_at(r.t)[:, 1])).max() <= 40.0 * (1 + 1e-6)
    err = r.flyout["target_error"]
    assert max(abs(err[n]) / s for n, s in zip(r.model.state_names, r.model.x_scale)) < 1e-6


def test_every_kept_timing_stretches_and_a_small_grid_is_searched_as_it_is(monkeypatch):
    # 60 cc/s, tf = 300 s, all five timings kept: the latest reaches its lowest speed near the
    # reference's end, yet its window still spans two of the reference's intervals (a window of
    # none had failed the whole start); and the gentle branch, near the unbounded optimum
    # (0.3383), is kept far below the climbing one (about 1.04)
    import glidermpc.glider.pullup as pullup
    from glidermpc.glider.pullup import COARSE_GRID_MIN, PUMP_TIMING_CLIMB, rate_limit_time

    monkeypatch.setattr(pullup, "PUMP_TIMING_KEPT", 5)
    p = report_problem(tf=300.0, pump_max=U_from_pump_rate_ccps(60.0))
    r = solve_pullup(p, strategy="pump-timing", fly_out=False)
    assert r.status == "converged" and r.cost < 0.35
    tf_ref = rate_limit_time(p) + PUMP_TIMING_CLIMB
    windows = [s["window"] for s in r.attempts[0].steps if s["problem"] == "stretched"]
    assert len(windows) == 5
    assert all(w[1] - w[0] >= 2 * tf_ref / (p.N // 4) * (1 - 1e-12) for w in windows)
    # seven intervals cannot be coarsened fourfold: the timings are solved on the seven
    small = solve_pullup(report_problem(tf=120.0, N=7, pump_max=U_from_pump_rate_ccps(40.0)), fly_out=False)
    assert 7 // 4 < COARSE_GRID_MIN and small.status == "converged"
    assert all(s["N"] == 7 for s in small.attempts[0].steps if s["problem"] == "pump timing")


@pytest.mark.slow
def test_the_cost_does_not_jump_where_the_search_starts_to_stretch():
    # 40 cc/s: just below the reference's length the timings are searched at tf itself, just
    # above they are stretched to it; a longer manoeuvre must cost no more (it jumped 0.41 %
    # there before the short stretch also took the reference's finer timing)
    from glidermpc.glider.pullup import PUMP_TIMING_CLIMB, rate_limit_time

    bound = U_from_pump_rate_ccps(40.0)
    ref = rate_limit_time(report_problem(tf=100.0, pump_max=bound)) + PUMP_TIMING_CLIMB
    costs = [solve_pullup(report_problem(tf=tf, pump_max=bound), fly_out=False).cost
             for tf in (ref - 0.01, ref + 0.01, ref + 9.0)]
    assert costs[1] <= costs[0] * (1 + 1e-5) and costs[2] <= costs[1] * (1 + 1e-5)
