"""The SCP's weighted L1 merit: each defect row's weight follows its own multiplier (Powell's rule)."""
import dataclasses

import numpy as np
import pytest

from glidermpc.glider import continuation as cont
from glidermpc.glider.guesses import pump_arc_guess
from glidermpc.glider.pullup import default_settings, guess_for_shape, rate_limit_time, report_problem, solve_pullup
from glidermpc.glider.units import U_from_pump_rate_ccps
from glidermpc.ocp.scp import SCPSettings, SCPSolver
from glidermpc.ocp.shooting import MultipleShooting


def _solved(problem, guess, transcription, **settings):
    disc = transcription.discretize(problem)
    st = dataclasses.replace(default_settings(problem), **settings)
    s = SCPSolver(problem, guess(disc), transcription=transcription, settings=st, discretization=disc)
    s.run()
    return s


def test_the_merit_weighs_each_defect_row_by_its_own_weight():
    problem = report_problem()
    tr = MultipleShooting()
    disc = tr.discretize(problem)
    s = SCPSolver(problem, guess_for_shape("straight", disc), transcription=tr, discretization=disc)
    rng = np.random.default_rng(3)
    w = rng.uniform(1.0, 50.0, s.qp.n_c)
    s.qp.set_weights(w)
    expected = s.cost.value(s.z) / s.qp.cost_scale + float(np.sum(w * np.abs(s.c / s.qp.c_scale)))
    assert s.qp.merit(s.z, s.c) == pytest.approx(expected, rel=1e-14)
    assert s.qp.penalty == w.max()
    # the QP's virtual controls carry the same weights
    assert np.array_equal(s.qp.q_nu, np.concatenate([w, w]))


def test_at_the_optimum_the_weights_follow_their_own_rows():
    """Converged from a start whose defects are large, the weights are not one number: the
    rows the cost barely leans on have come down by Powell's rule from their first weight
    towards twice their multipliers (never below ``penalty_min``), the others not."""
    problem = report_problem()
    s = _solved(problem, lambda d: guess_for_shape("dive-then-climb", d), MultipleShooting())
    assert s.status.value == "converged"
    w = s.qp.weights
    assert w.min() >= s.settings.penalty_min
    assert w.min() < s.settings.penalty / 10.0
    assert w.max() / w.min() > 10.0


def test_rejected_steps_do_not_pass_for_a_stall():
    """Steps rejected one after another leave the point, and the cost, as they were: that is
    no flat valley, and the loop goes on shrinking its radius."""
    problem = report_problem()
    tr = MultipleShooting()
    disc = tr.discretize(problem)
    s = SCPSolver(problem, guess_for_shape("dive-then-climb", disc), transcription=tr, discretization=disc)
    while s.defect_norm > s.settings.tol_defect and s.status.value == "running":
        s.step()
    assert s.status.value == "running"
    s._trial = lambda sol: (s.z, None, np.zeros(s.qp.n_c), -np.inf, 1.0, 1.0)
    radius, rejections = s.radius, 3 * s.settings.stall_iterations
    for _ in range(rejections):
        s.step()
    assert s.status.value == "running"
    assert s.radius == pytest.approx(radius * s.settings.shrink ** rejections, rel=1e-12)


def test_an_infeasible_request_is_called_so_after_the_weights_are_raised_tenfold():
    """A 5 cc/s pump cannot do the report's pull-up in 30 s: at the first stationary point whose
    defects are not met the weights are raised tenfold (on top of the step's own update), and
    only when that no longer shrinks the violation is the request called infeasible (the SCP
    alone: ``solve_pullup`` decides this one from the pump's rate limit before any solve)."""
    problem = report_problem(tf=30.0, pump_max=U_from_pump_rate_ccps(5.0))
    disc = MultipleShooting().discretize(problem)
    s = SCPSolver(problem, guess_for_shape("dive-then-climb", disc), discretization=disc)
    s.run()
    assert s.status.value == "infeasible" and "least violation" in s.message
    ratios = [b.penalty / a.penalty for a, b in zip(s.history, s.history[1:])]
    assert max(ratios) >= 10.0


@pytest.fixture(scope="module")
def slow_pump_reference():
    """The coarse-grid pump timing of the 10 cc/s pull-up over its 213 s reference (the one that
    crawled past 100 iterations under a single weight)."""
    problem = report_problem(tf=300.0, pump_max=U_from_pump_rate_ccps(10.0))
    tf_ref = rate_limit_time(problem) + 90.0
    coarse = cont.problem_at_tf(problem, tf_ref, N=25)
    tr = MultipleShooting(max_substep=2.0)
    start = 0.5 * (tf_ref - rate_limit_time(problem))
    return coarse, tr, lambda d: pump_arc_guess(d, start)


def test_weights_that_follow_their_rows_reach_the_single_weights_minimum_in_a_fraction_of_the_iterations(
        slow_pump_reference):
    """Two runs from one guess: the default, and one whose every weight is held at 3000 (the
    peak a single weight had reached there, 2300, from the first, infeasible iterations). They
    end at the same minimum; the held weights take several times the iterations, because each
    step's second-order defect error outweighs its gain in cost."""
    coarse, tr, guess = slow_pump_reference
    free = _solved(coarse, guess, tr, max_iterations=400)
    held = _solved(coarse, guess, tr, max_iterations=400, penalty=3000.0, penalty_min=3000.0)
    assert free.status.value == held.status.value == "converged"
    j_free, j_held = free.cost.value(free.z), held.cost.value(held.z)
    assert j_free == pytest.approx(j_held, rel=1e-7)
    # the same minimum: the states agree to 1e-3 of their magnitudes (along the floor's flat
    # valley they are free to slide that far for a change of cost of 1e-7)
    assert (np.abs(free.X - held.X) / coarse.model.x_scale).max() < 1e-3
    assert free.counters.iterations <= 60
    assert held.counters.iterations >= 3 * free.counters.iterations


def test_penalty_settings_are_checked_against_each_other():
    with pytest.raises(ValueError, match=r"penalty must be in \[penalty_min, penalty_max\] = \[20, 1e\+09\], got 10"):
        SCPSettings(penalty=10.0, penalty_min=20.0)
    with pytest.raises(ValueError, match="penalty_min"):
        SCPSettings(penalty_min=0.0)
    with pytest.raises(ValueError, match="penalty_min must be <= penalty_max"):
        SCPSettings(penalty_min=1e10)


def test_weights_given_to_the_qp_are_checked():
    problem = report_problem()
    tr = MultipleShooting()
    disc = tr.discretize(problem)
    s = SCPSolver(problem, guess_for_shape("straight", disc), transcription=tr, discretization=disc)
    for bad in (np.ones(3), np.zeros(s.qp.n_c), np.full(s.qp.n_c, np.nan), 5.0):
        with pytest.raises(ValueError, match="weights must be"):
            s.qp.set_weights(bad)
