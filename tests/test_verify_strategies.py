"""The certificate tells a local optimum from a non-stationary point, on the SCP solution of every
initial-guess shape the pull-up provides (glidermpc.glider.pullup.STRATEGIES), at tf = 30 s and 60 s.

The shapes do not all end in the same place: at tf = 30 s the straight-line guess converges to
the worse local minimum (pump light first, J about 1.44 against 0.41), which is a stationary
point and must pass; at tf = 60 s it stops at the iteration limit far from any optimum, which
must fail. The verdict is checked against SCP's own convergence status, so it stays right
whichever way the engine's convergence moves.
"""
import math

import numpy as np
import pytest

from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.glider.guesses import GUESS_SHAPES
from glidermpc.glider.pullup import STRATEGIES, guess_for_shape, report_problem, solve_pullup
from glidermpc.glider.start_rule import SCANNING_STRATEGIES
from glidermpc.verify import certify, scp_costates

#: Every guess shape at two final times through the certificate: a verification sweep, run with the slow tests.
pytestmark = pytest.mark.slow

SHAPES = tuple(GUESS_SHAPES)               # every initial-guess shape of the registry
#: Strategy starts that are solves of their own (continuation in tf, the held-pump optimum), not
#: guess shapes: their result is a converged schedule, not an initial guess to certify.
SOLVED_STARTS = {"continuation", "fixed-pump"}
#: The scans of a bounded pump's timings: solves of their own too, only under a pump bound.
SCANS = set(SCANNING_STRATEGIES)


def test_every_strategy_shape_is_covered():
    starts = {s for shapes in STRATEGIES.values() for s in shapes}
    assert starts - SOLVED_STARTS - SCANS <= set(SHAPES)     # every shape a strategy tries is tested here
    # multistart tries them all, and the default's pump-timing start where a pump bound makes one
    assert set(STRATEGIES["multistart"]) == set(SHAPES) | SOLVED_STARTS | {"pump-timing"}
    prob = report_problem(tf=30.0)
    disc = MultipleShooting().discretize(prob)
    for name in SOLVED_STARTS | SCANS:
        with pytest.raises(ValueError, match="unknown guess shape"):
            guess_for_shape(name, disc)


@pytest.fixture(scope="module", params=[(tf, s) for tf in (30.0, 60.0) for s in SHAPES],
                ids=lambda p: f"tf{p[0]:g}-{p[1]}")
def run(request):
    tf, shape = request.param
    # without the speed floor: light-first's branch at 60 s would touch it, and the certificate's
    # conditions are those of an arc off the state bounds
    prob = report_problem(tf=tf, speed_min=0.0)
    guess = guess_for_shape(shape, MultipleShooting().discretize(prob))
    sched = solve_pullup(prob, guess=guess, fly_out=False)
    t, lam = scp_costates(sched)
    u = sched.control_at(t)
    return {"prob": prob, "guess": guess, "sched": sched, "t": t, "u": u,
            "dual": certify(prob, t, sched.X, u, lam),       # costates from the QP duals
            "est": certify(prob, t, sched.X, u)}              # costates fitted to the trajectory


def test_certificate_verdict_matches_stationarity(run):
    s = run["sched"]
    converged = s.status == "converged"
    for key in ("dual", "est"):
        c = run[key]
        assert c.passed == converged, (s.status, s.cost, c.summary())
    if converged:
        assert run["est"].stationarity < 2e-3 and run["dual"].stationarity < 2e-3
        assert run["dual"].legendre_clebsch_min > 0


def test_the_initial_guess_is_flagged(run):
    prob, (Xg, Ug), t = run["prob"], run["guess"], run["t"]
    c = certify(prob, t, Xg, Ug)
    assert not c.passed
    assert {"dynamics", "stationarity"} <= set(c.failures)
    if run["sched"].status == "converged":
        assert c.stationarity > 100 * run["est"].stationarity


def test_a_perturbed_history_is_flagged(run):
    from scipy.integrate import solve_ivp

    prob, t, s = run["prob"], run["t"], run["sched"]
    # alpha off by 0.2 deg sin(2 pi t / tf), the states re-simulated so the dynamics hold
    u = run["u"].copy()
    u[:, 0] += math.radians(0.2) * np.sin(2 * math.pi * t / prob.tf)

    def rhs(tt, x):
        return prob.model.f(x, np.array([np.interp(tt, t, u[:, 0]), np.interp(tt, t, u[:, 1])]))

    sim = solve_ivp(rhs, (0.0, prob.tf), prob.x0, t_eval=t, rtol=1e-10, atol=1e-12)
    c = certify(prob, t, sim.y.T, u, thresholds={"boundary": np.inf})   # the end state moved, of course
    assert not c.passed and "stationarity" in c.failures
    if s.status == "converged":
        assert c.stationarity > 100 * run["est"].stationarity, (c.stationarity, run["est"].stationarity)
