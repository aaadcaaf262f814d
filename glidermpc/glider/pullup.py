"""The glider pull-up: the report's problem, initial-guess strategies and the functional front.

``solve_pullup(problem) -> Result`` runs SCP from the chosen strategy's guesses, keeps the
best converged answer, flies it out with ``solve_ivp`` and reports which strategy found it.
"""
from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from glidermpc.checks import real
from glidermpc.ocp.shooting import MultipleShooting
from glidermpc.glider.models import PointMassModel, RigidBodyModel, WithPosition
from glidermpc.glider.params import MAX_TF, SLOCUM_REPORT, GliderParams
from glidermpc.glider.start_rule import RIGID_SHORT_TF, SCANNING_STRATEGIES, keeps_the_cheapest, starts_walking_down
from glidermpc.ocp.problem import OptimalControlProblem
from glidermpc.glider.export import GliderEdges
from glidermpc.glider.guesses import GUESS_SHAPES, NEEDS_POINT_MASS, RIGID_GUESS_SHAPES, pump_arc_guess
from glidermpc.ocp.qp.registry import BACKENDS
from glidermpc.ocp.result import Result
from glidermpc.ocp.scp import SCPSettings, SCPSolver
from glidermpc.ocp.status import Status

__all__ = ["report_problem", "solve_pullup", "check_strategy", "ActuatorSizing", "point_mass_solution", "shortest_feasible_tf", "rate_limit_time", "rate_limits", "RateLimit",
           "STRATEGIES", "RIGID_STRATEGIES", "PUMP_BOUNDED_STARTS", "REPORT_BC", "RIGID_SCP_DEFAULTS",
           "PUMP_BOUNDED_SCP_DEFAULTS", "default_settings", "HELD_START_MARGIN", "HELD_PUMP_ITERATIONS",
           "guess_for_shape", "LONG_TF", "ANCHOR_TF", "SHORT_TF", "SHORT_ANCHOR_TF", "ANCHOR_RATE_FACTOR", "anchor_tf", "branches", "MAX_TF", "BC_RANGES", "Attempt",
           "MULTISTART_TRIAL_ITERATIONS", "PULLUP_EDGES", "PullupEdges"]

#: The report's boundary conditions for the point-mass pull-up (section 4.3), SI units.
REPORT_BC = {"V0": 0.77, "gamma0": math.radians(-12.7), "Wt0": 0.124,
             "Vf": 0.77, "gammaf": math.radians(12.7), "Wtf": -0.124}

#: Valid ranges of the boundary conditions (lo, hi, open ends, unit), SI. Speed: buoyancy gliders
#: fly at 0.1-1 m/s (docs/sources.md#glide-pitch), 3 m/s is beyond any; the flight-path angle
#: stays inside the vertical; Wt = W/m up to 2 m/s^2 is about 10 kg of net buoyancy on a 50 kg
#: glider, ten times a deep Slocum's pump range.
BC_RANGES = {"V": (0.0, 3.0, True, "m/s"), "gamma": (-math.pi / 2, math.pi / 2, True, "rad"),
             "Wt": (-2.0, 2.0, False, "m/s^2")}

#: Initial-guess strategies: the starts each one tries, in order. "continuation" walks tf from
#: :data:`ANCHOR_TF` (see :mod:`glidermpc.glider.continuation`); "fixed-pump" starts from the
#: optimum with the pump held at its constant rate.
STRATEGIES = {
    # auto: the shaped guess alone up to LONG_TF (the report's cases); beyond, continuation first
    "auto": ("dive-then-climb", "continuation", "straight"),
    "dive-then-climb": ("dive-then-climb",),
    "straight": ("straight",),
    "continuation": ("continuation",),
    "multistart": ("dive-then-climb", "straight", "shallow-dive", "deep-dive", "light-first", "long-dive",
                   "continuation", "fixed-pump", "pump-timing"),  # keep the best; pump-timing under a pump bound
}
STRATEGIES.update({name: (name,) for name in STRATEGIES["multistart"] if name not in STRATEGIES})
# a bounded pump's timings scanned, each solved to its end (PUMP_ARC_TIMINGS): slower than the
# default, and cheaper in 2 of 16 cases measured, by up to 0.10 % (benchmarks/bench_branch_scan.py)
STRATEGIES["pump-arcs"] = ("pump-arcs",)
# a bounded pump's timings solved at the pull-up's own length, the cheapest stretched to tf
STRATEGIES["pump-timing"] = ("pump-timing",)

#: The starts of the default strategy where the pump's rate is bounded (point mass), run side
#: by side as in multistart, keeping the cheapest converged. Such a pump turns the pull-up into
#: bang-bang arcs with many local optima, a family in when the pump runs and where the speed
#: touches its floor (held at the nodes, each touch point on the grid is a minimum of its own:
#: benchmarks/bench_branch_ipopt.py). ``pump-timing`` searches that family; the shaped start,
#: second, calls an infeasible request so within a few iterations (a 5 cc/s pump at tf = 30 s:
#: 11 iterations, 0.1 s). Measured over 10-40 cc/s and tf up to 300 s, with the forward-flight
#: floor (16 cases, one run alternating with the four starts this replaced, dive-then-climb,
#: continuation, straight and the held pump freed): 10 cheaper by 0.13-0.96 %, 6 equal, 19.3-20.2
#: s in all against 20.2-20.6 s. A scan of nine timings each solved to its end
#: (benchmarks/bench_branch_scan.py, ``pump-arcs``) is cheaper in 2 of the 16, by 0.02-0.10 %
#: (before, in 10, by 0.13-0.86 %), dearer in 2 and equal in 12.
PUMP_BOUNDED_STARTS = ("pump-timing", "dive-then-climb")

#: Starts that, under a bounded pump rate, are solved first on a grid
#: :data:`COARSE_GRID_FACTOR` times coarser over the same tf, then moved onto the problem's
#: grid. From the straight line the bang-bang arcs' ends cross many nodes, about ten iterations
#: a node; on the coarse grid they settle in fewer, and the fine grid only polishes. Measured on
#: 16 cases (10-40 cc/s, tf up to 300 s), alternating runs: the same total time (29.5-31.1 s
#: against 29.7-30.2 s) and a cheaper kept branch in three (40 cc/s, tf = 120 s: 1.2844988
#: against 1.2945153; 10 cc/s at 150 s 3.4080652 against 3.4276289, at 300 s 3.1005834 against
#: 3.1009972), in none dearer. The shaped and held-pump starts coarse-first were dearer in two.
COARSE_FIRST_STARTS = ("straight",)

#: How many times coarser the grid of :data:`COARSE_FIRST_STARTS`' first solve is [-]: at
#: the default N = 100, 25 intervals (the straight line at 40 cc/s, tf = 120 s: 1.2844988 in
#: 0.45 s, where 50 intervals gave 1.2915152 and the fine grid alone 1.2888728 in 1.63 s).
COARSE_GRID_FACTOR = 4

#: Fewest intervals of such a coarse grid [-]; a problem's grid too fine for it to be coarsened
#: that far is used as it is (at N = 3 or 7 a quarter of it had 0 or 1 intervals).
COARSE_GRID_MIN = 10

#: RK4 substep [s] the starts of the pump-bounded default integrate with, where every interval
#: is at least :data:`WORK_MIN_INTERVAL` long; the kept start is then polished on the problem's
#: own transcription (0.1 s). At tf = 300 s an interval of 3 s took 30 substeps, and the
#: starts' linearisations most of the time. Measured over the 16 cases of
#: benchmarks/bench_long_manoeuvres.py, one run each: the same kept costs to 7 digits, the
#: polish in 2-16 iterations, 26.2 s in all against 29-30 s; the starts' costs move by about
#: 1e-7 relative (with 1.0 s by 2.4e-6, more than :data:`BRANCH_RTOL`).
WORK_SUBSTEP = 0.5

#: Shortest interval [s] at which the starts integrate with :data:`WORK_SUBSTEP`: on shorter
#: ones a substep or two of 0.1 s differ little in work, and the polish took 11-20 iterations
#: (tf = 31-62 s at N = 100).
WORK_MIN_INTERVAL = 1.0

#: Pump timings the ``pump-arcs`` strategy tries [-], evenly from 0 to tf less the rate-limit
#: time (:func:`~glidermpc.glider.guesses.pump_arc_guess`), each solved to its end: an
#: exhaustive check of the default's ``pump-timing`` search, 1.5-3x slower.
PUMP_ARC_TIMINGS = 9

#: Iterations of each timing's coarse-grid solve in ``pump-arcs`` and ``pump-timing`` [-]: it
#: only makes a guess (a slow pump's timings at 213 s crawled past 100 under a single L1 weight;
#: with weights by row they take 34-42).
PUMP_ARC_ITERATIONS = 100

#: The ``pump-timing`` start poses the pull-up proper over the rate-limit time plus this [s]
#: (or over tf, if shorter). A bounded pump's optimum beyond it keeps its dive, pump arc and
#: lowest speed, and spends the extra time in a slow climb before the final recovery: the
#: cheapest solutions found at 40 cc/s reach their lowest speed at 50-62 s for tf = 120-300 s.
#: The cheapest timing at tf = 90 s, stretched to 300 s, ended 1.7 % above the one at 120 s.
PUMP_TIMING_CLIMB = 90.0

#: Pump timings the ``pump-timing`` start solves on the coarse grid over that length [-], evenly
#: from 0 to the length less the rate-limit time. Seven, in 8 of the 16 cases measured, made 3
#: cheaper by up to 0.17 % and one (10 cc/s at 300 s) dearer by 0.27 %, and 40 cc/s at 120 s
#: took 2.1 s.
PUMP_TIMING_SAMPLES = 5

#: Where tf is within that length (no stretch follows), the spacing of the timings is halved
#: this many times around the cheapest [-]: 40 cc/s at 90 s 1.3328991 against 1.3371861 with
#: none, at 120 s 1.2764860 against 1.2820056.
PUMP_TIMING_REFINEMENTS = 2

#: Up to this much stretch of the reference [s], the spacing of its timings is also halved once
#: around the cheapest, and that timing goes on too. Without it the cost jumped 0.41 % as tf
#: passed the reference's length (40 cc/s: 1.2759193 at 120.76 s, 1.2811069 at 120.78 s), and
#: rose with tf up to 130 s; with it 40 cc/s costs fall with tf from 120.76 to 180 s (1.2759190
#: to 1.2543752), and rise 0.03 % where the stretch passes 60 s (1.2548063 at 182 s). Beyond
#: that it changed no cost measured (40 cc/s at 200 s, 30 and 20 cc/s at 300 s, 10 cc/s at
#: 300 s), and took 0.2-0.6 s more; within it, 20 cc/s at 200 s took 2.3 s against 1.6 s,
#: 0.08 % cheaper.
PUMP_TIMING_NEAR_STRETCH = 60.0

#: The cheapest timings that go on to the problem's grid [-]: with one, 7 of the 16 cases ended
#: dearer, by up to 1.5 % (the coarse grid ranks them only roughly); a third changed no cost in
#: the 6 longest.
PUMP_TIMING_KEPT = 2

#: Where ``pump-timing`` stretches its reference to a longer tf: from this long after the
#: reference's lowest speed [s] ...
STRETCH_AFTER_LOWEST_SPEED = 15.0

#: ... to this long before its end [s] (the final recovery to the end glide keeps its times).
#: The kept cost at 40 cc/s, 300 s, was the same to 7 digits for windows of 60-100, 70-100,
#: 75-95 and 80-90 s of the 120 s reference.
STRETCH_BEFORE_END = 25.0

#: Iterations of the held-pump solve behind the ``fixed-pump`` start [-]. Its iterate is only
#: a guess: measured under pump bounds of 10-40 cc/s (tf 90-300 s), 15 iterations lead the
#: freed solve to the same optima as 40 (or one 2e-4 cheaper) in half the time; beyond about
#: 150 s the held problem is infeasible with the speed floor, and 200 iterations of it took 13-17 s.
HELD_PUMP_ITERATIONS = 15

#: Initial-guess strategies for the rigid body (:mod:`glidermpc.glider.guesses`): the starts each tries.
RIGID_STRATEGIES = {
    # measured on the report's cases: with the pump fixed the straight line converges in 7-14
    # iterations and the mapped 3-state optimum in 56-100; with the pump free only the latter converges
    "auto": ("straight", "point-mass", "continuation"),   # the pump freed: ("point-mass", "straight", ...)
    "point-mass": ("point-mass",),
    "straight": ("straight",),
    "continuation": ("continuation",),
    "multistart": ("point-mass", "straight", "point-mass-quick", "smooth-shift", "early-shift", "late-shift",
                   "baseline", "continuation"),  # keep the best
}

#: Beyond this tf [s] the default strategy starts with continuation in tf (by model class name).
LONG_TF = {"PointMassModel": 60.0, "RigidBodyModel": 90.0}

#: The tf [s] continuation starts from, solved by the model's shaped starts (the default
#: strategy's, in turn, until one converges). The rigid body's is 90 s, where the straight start
#: with the pump held converges in 6 iterations (at 60 s it took 12 on the coarse grid, and the
#: walk to 300 s one step more: 2.4 s against 0.7 s).
ANCHOR_TF = {"PointMassModel": 40.0, "RigidBodyModel": 90.0}

#: With a bounded actuator rate continuation starts no earlier than this multiple of
#: :func:`rate_limit_time` [-]: below the bound the anchor is infeasible (a 20 cc/s pump needs
#: 61.5 s, past the point mass's 40 s). Just above it the pump runs near flat out and the shaped
#: start converges (coarse grid: 10 cc/s 63 iterations, 20 cc/s 31, 30 cc/s 11); at 1.1 times
#: the bound a 10 cc/s pump's shaped starts did not (only the held-pump start did, in 103).
#: A 40 cc/s pump's anchor stays at 40 s (its bound 30.8 s).
ANCHOR_RATE_FACTOR = 1.025


#: Below this tf [s] the default strategy starts the rigid body (pump held) with continuation,
#: walking down from :data:`SHORT_ANCHOR_TF` (by model class name). With alpha on its stall
#: margin the straight start's iterations rise steeply as tf shortens (12 at 40 s, 17 at 36 s,
#: 41 at 34 s, 63 at 33 s, 87 at 31 s, 114 at 30 s, more than 250 at 29.5 s), past the first
#: round's :data:`TRIAL_ITERATIONS` below 34 s; walking down, 30 s takes 0.5 s where it had ended
#: at its iteration limit after 98 s, and the walk converges down to 28.375 s.
SHORT_TF = {"RigidBodyModel": RIGID_SHORT_TF}
SHORT_ANCHOR_TF = {"RigidBodyModel": 40.0}


def _short_held(problem) -> bool:
    """A rigid-body pull-up with its pump held, below :data:`SHORT_TF`."""
    kind = type(problem.model).__name__
    return 1 in problem.fixed_controls and problem.tf < SHORT_TF.get(kind, 0.0)


def anchor_tf(problem) -> float:
    """The tf [s] continuation starts from for ``problem``: :data:`ANCHOR_TF` of its model
    (:data:`SHORT_ANCHOR_TF` below :data:`SHORT_TF`, the pump held), or
    :data:`ANCHOR_RATE_FACTOR` times its rate-limit bound when that is later."""
    kind = type(problem.model).__name__
    anchor = SHORT_ANCHOR_TF[kind] if _short_held(problem) else ANCHOR_TF[kind]
    return max(anchor, ANCHOR_RATE_FACTOR * rate_limit_time(problem))

#: Iterations each start of the default strategy gets in its first round [-] (a strategy of one
#: start runs it to the end). When none converges within them, the starts go on in the same
#: order until one converges: a start that needs more (continuation with the pump bounded, say)
#: is not thrown away for a worse one.
TRIAL_ITERATIONS = 40

#: Scaled defect below which a start of the default strategy still running after its first
#: round is taken as feasible and finished before the next start is tried [-] (continuation's
#: last step with a 40 cc/s pump bound took 50-70 iterations, at 4e-6 and below after 40; since
#: the pump's arc keeps its duration on transfer, 8-10). At 1e-5 the straight start of the rigid
#: body under a Slocum's battery speed at 300 s was left at 1.2e-5, and two starts that could not
#: converge ran for 5.6 s before it was resumed (47 iterations, 7.7 s in all; 1.8 s at 1e-4). The
#: costs, strategies and times of benchmarks/bench_long_manoeuvres.py (with and without a 40 cc/s
#: pump bound) did not change.
FEASIBLE_DEFECT = 1e-4

#: Iterations every start of ``multistart`` gets in its first round [-]. A start still running
#: after them goes on (to the settings' ``max_iterations``) only while its cost is within
#: :data:`HELD_START_MARGIN` of the best converged one's: it might still find a cheaper
#: branch. The others are stopped and reported with the cost they had. Measured on the point
#: mass over tf = 10-300 s (every start, 100 iterations each): the starts that converge do so
#: in 5-38 iterations; the ones that do not are then at 0.71-1.8, far above the best branch
#: (0.34-0.41), and still crawling.
MULTISTART_TRIAL_ITERATIONS = 40

#: A start still running after the trial budget goes on while its cost is within this fraction
#: of the best converged start's [-]. The cost of a running iterate still falls: under pump
#: bounds (10-40 cc/s, tf 90-300 s) the starts that ended cheapest were 0.5-2.3 % above the
#: best converged one at the trial budget (40 cc/s, tf 300 s: the held pump freed, 1.2815 at 40
#: iterations, 1.2521 converged, against 1.2603), and stopped at "above", they were lost.
#: Without the margin (the fall alone judging) the 16 pump-bounded cases of
#: benchmarks/bench_long_manoeuvres.py took 35.4 s instead of 23.7 s (one run each, in turn).
HELD_START_MARGIN = 0.03

#: Costs of two converged starts closer than this (relative) are the same branch.
BRANCH_RTOL = 1e-6

#: The tolerance ``--hold-bounds`` asks of ``solve_pullup(hold_bounds=)``: the largest excess of
#: a state bound between the nodes a result may keep [scaled by the state's typical magnitude;
#: 1e-4 of the speed's 0.5 m/s is 0.05 mm/s]. On a uniform grid of 100 intervals the speed floor under a bounded pump was
#: passed by 2.7 mm/s at tf = 120 s and 14.7 mm/s at 300 s (intervals of 1.2 and 3 s).
HOLD_BOUNDS_TOLERANCE = 1e-4

#: Most passes of that refinement [-]: at 10-40 cc/s (tf 150-300 s) one or two passes, 9-18
#: intervals added, brought the excess below the tolerance.
MAX_BOUND_REFINEMENTS = 5

#: Parts an interval is split into where a bound is passed between its nodes [-] (the excess
#: falls with the square of the interval's length: a sixteenth).
BOUND_SPLIT = 4


@dataclass(eq=False)
class Attempt(Mapping):
    """One start of a solve and where it ended (an entry of ``Result.attempts``).

    It reads as a mapping too (``a["cost"]``; ``a["shape"]`` is :attr:`start`), as the
    attempts of the engine's own results do.

    Attributes
    ----------
    start : str
        The start: a guess shape of :mod:`glidermpc.glider.guesses`, ``"continuation"``,
        ``"fixed-pump"``, or ``"user"`` (a guess given).
    status : str
        The solve's :class:`~glidermpc.ocp.status.Status` value, or ``"guess_failed"`` when the
        start could not be built (a solve of its own behind it did not converge).
    cost : float
        Cost where it ended [-] (NaN when not built).
    iterations : int
        SCP iterations of its solve on the problem (a compound start's own solves are in
        :attr:`steps`).
    time_s : float
        Wall time of the start, its own solves included [s].
    message : str
        Why it ended.
    steps : list of dict
        A compound start's solves: continuation's tf steps (tf, N, status, cost, iterations),
        the held-pump solve of ``fixed-pump``.
    stopped_early : bool
        Stopped while still running, with the reason in :attr:`message`: after
        :data:`MULTISTART_TRIAL_ITERATIONS`, at a cost more than :data:`HELD_START_MARGIN`
        above the best converged start's; or (the pump-bounded default) once, at its cost's
        recent fall, it could not reach that cost in the iterations it had left.
    branch : int or None
        For a converged start, its branch: the index into ``counters["branches"]`` (0 the
        cheapest).
    result : Result or None
        A converged start's schedule, to inspect a branch that was not kept (not flown out;
        under :data:`WORK_SUBSTEP` on its coarser integration, ``result.disc`` says which);
        for the kept start, the result :func:`solve_pullup` returned.
    """

    start: str
    status: str
    cost: float
    iterations: int
    time_s: float
    message: str = ""
    steps: list = field(default_factory=list)
    stopped_early: bool = False
    branch: int | None = None
    result: Result | None = field(default=None, repr=False)

    _ALIASES = {"shape": "start"}

    @classmethod
    def _keys(cls):
        return ["shape"] + [f.name for f in fields(cls) if f.name not in ("start", "result")]

    def __getitem__(self, key):
        name = self._ALIASES.get(key, key)
        if name == "result" or name not in {f.name for f in fields(self)}:
            raise KeyError(key)
        return getattr(self, name)

    def __iter__(self):
        return iter(self._keys())

    def __len__(self):
        return len(self._keys())

    @property
    def converged(self) -> bool:
        """True when this start converged."""
        return self.status == Status.CONVERGED.value

    def to_dict(self) -> dict:
        """A JSON-ready dictionary (SI; without :attr:`result`)."""
        return {"start": self.start, "status": str(self.status), "cost": float(self.cost),
                "iterations": int(self.iterations), "time_s": float(self.time_s), "message": self.message,
                "steps": [dict(s) for s in self.steps], "stopped_early": bool(self.stopped_early),
                "branch": self.branch}


class PullupEdges(GliderEdges):
    """A pull-up at the edges: the glider's columns and position, and every start tried."""

    def json_blocks(self, result) -> dict:
        out = super().json_blocks(result)
        out["attempts"] = [a.to_dict() if isinstance(a, Attempt) else dict(a) for a in result.attempts]
        out["units"] = {**out.get("units", {}), "attempts.cost": "-", "attempts.time_s": "s",
                        "attempts.steps.tf": "s", "attempts.steps.time_s": "s", "attempts.steps.max_substep": "s", "attempts.steps.pump_start": "s"}
        return out


#: The edges of every result of :func:`solve_pullup`.
PULLUP_EDGES = PullupEdges()

#: SCP settings for the rigid body with the pump held, when none are given. Its cost (the
#: battery's UX^2 alone) is tiny against the defects' multipliers, and an L1 weight that starts
#: low and follows them takes 76-88 iterations on the report's cases; starting at 1e4 takes
#: 6-10, to the same optima. With the pump free the engine's default (100) is the better start:
#: 10 iterations to J = 1.7749e-05, where 1e4 took 29 to a worse local optimum (6.0318e-05).
RIGID_SCP_DEFAULTS = {"penalty": 1e4, "scale_controls_to_guess": True}

#: SCP settings for the point mass whose pump rate is bounded, when none are given. Its optimum
#: rides the rate limit and the speed floor on arcs whose ends move one node at a time, about
#: ten iterations a node: from the straight line at 40 cc/s and tf = 90 s, 102 iterations to
#: the cheapest branch (J = 1.3457652), which the engine's default of 100 cuts off at 1.3457654.
PUMP_BOUNDED_SCP_DEFAULTS = {"max_iterations": 200}


def default_settings(problem, **overrides) -> SCPSettings:
    """The SCP settings :func:`solve_pullup` uses for ``problem`` when none are given.

    Parameters
    ----------
    problem : OptimalControlProblem
        The problem (:data:`RIGID_SCP_DEFAULTS` for the rigid body with its pump held,
        :data:`PUMP_BOUNDED_SCP_DEFAULTS` for the point mass whose pump rate is bounded).
    **overrides
        Further :class:`~glidermpc.ocp.scp.SCPSettings` fields (for example ``verbose=True``).
    """
    rigid_fixed_pump = isinstance(problem.model, RigidBodyModel) and bool(problem.fixed_controls)
    base = dict(RIGID_SCP_DEFAULTS) if rigid_fixed_pump else {}
    if _keeps_the_cheapest(problem, "auto"):
        base.update(PUMP_BOUNDED_SCP_DEFAULTS)
    base.update(overrides)
    return SCPSettings(**base)


def report_problem(tf=30.0, r_alpha=100.0, r_u=100.0, N=100, V0=None, gamma0=None, Wt0=None, Vf=None,
                   gammaf=None, Wtf=None, alpha_max=None, pump_max=None, fixed_pump=False,
                   params: GliderParams = SLOCUM_REPORT, wt_bounds=None, speed_min=None):
    """The report's point-mass pull-up as an :class:`OptimalControlProblem`.

    Parameters
    ----------
    tf : float
        Final time [s].
    r_alpha, r_u : float
        Weights of alpha^2 and U^2 in the cost.
    N : int
        Intervals.
    V0, gamma0, Wt0, Vf, gammaf, Wtf : float, optional
        Boundary conditions [m/s, rad, m/s^2]; default the report's.
    alpha_max : float, optional
        Bound on |alpha| [rad] (stall margin).
    pump_max : float, optional
        Bound on |U| [m/s^3].
    fixed_pump : bool
        Hold U at the constant (Wtf - Wt0) / tf (the report's "alpha only" case).
    params : GliderParams
        Vehicle.
    wt_bounds : tuple, optional
        ``(lo, hi)`` bounds on Wt [m/s^2] (bladder volume).
    speed_min : float, optional
        Floor on V [m/s], at most the end speeds; 0 for none. Default, where ``pump_max``
        bounds a free pump, the speed of forward flight: the stall speed
        (:func:`~glidermpc.glider.steady.stall_speed`, |alpha| within 7 deg) at the larger end
        net weight, 0.600 m/s for the report's vehicle; otherwise none. The report poses the
        pull-up as a transition "while maintaining forward flight", to avoid stall. The floor
        binds where the pump is slow: there the cheapest path without it slows to a few cm/s
        and falls through a vertical flip, where the point-mass model is singular (gamma' has
        V in its denominator), and no optimum exists. With the pump unbounded the optimum
        stays above the end speeds (tf = 30-300 s), and the floor, inactive, would only cost
        the QP: 69 interior-point iterations instead of 18 on the report's case.
    """
    tf = real("tf", tf, 0.0, MAX_TF, lo_open=True, unit="s")
    if not isinstance(fixed_pump, bool):
        raise TypeError(f"fixed_pump must be True or False, got {fixed_pump!r}")
    r_alpha = real("r_alpha", r_alpha, 0.0)
    r_u = real("r_u", r_u, 0.0)
    bc = dict(REPORT_BC)
    for key, value in (("V0", V0), ("gamma0", gamma0), ("Wt0", Wt0), ("Vf", Vf), ("gammaf", gammaf),
                       ("Wtf", Wtf)):
        if value is not None:
            lo, hi, lo_open, unit = BC_RANGES[key[:-1]]
            bc[key] = real(key, value, lo, hi, lo_open=lo_open, hi_open=lo_open, unit=unit)
    if alpha_max is not None:
        alpha_max = real("alpha_max", alpha_max, 0.0, math.pi / 2, lo_open=True, hi_open=True, unit="rad")
    if pump_max is not None:
        pump_max = real("pump_max", pump_max, 0.0, lo_open=True, unit="m/s^3")
    model = PointMassModel(params)
    x0 = [bc["V0"], bc["gamma0"], bc["Wt0"]]
    xf = [bc["Vf"], bc["gammaf"], bc["Wtf"]]
    u_hi = [alpha_max if alpha_max else np.inf, pump_max if pump_max else np.inf]
    fixed = {}
    if fixed_pump:
        fixed = {1: (bc["Wtf"] - bc["Wt0"]) / tf}
    end_speed = min(bc["V0"], bc["Vf"])
    if speed_min is None and (not pump_max or fixed_pump):
        speed_min = 0.0
    if speed_min is None:
        from glidermpc.glider.steady import stall_speed

        model_weight = max(abs(bc["Wt0"]), abs(bc["Wtf"])) * params.m
        speed_min = min(stall_speed(model, model_weight), end_speed)
    else:
        speed_min = real("speed_min", speed_min, 0.0, end_speed, unit="m/s")
    x_lo = [speed_min if speed_min > 0 else -np.inf, -np.inf, -np.inf]
    x_hi = [np.inf, np.inf, np.inf]
    if wt_bounds is not None:
        x_lo[2], x_hi[2] = wt_bounds
    name = f"report tf={tf:g} Ralpha={r_alpha:g} RU={r_u:g}" + (" fixed pump" if fixed_pump else "")
    return OptimalControlProblem(model=model, tf=tf, x0=x0, xf=xf, N=N, R=[r_alpha, r_u],
                                 u_lo=[-u for u in u_hi], u_hi=u_hi, fixed_controls=fixed,
                                 x_lo=x_lo, x_hi=x_hi, name=name)


def guess_for_shape(shape: str, disc, point_mass=None):
    """The initial guess of one strategy shape on a discretisation.

    Parameters
    ----------
    shape : str
        A shape of :data:`~glidermpc.glider.guesses.GUESS_SHAPES` (point mass) or
        :data:`~glidermpc.glider.guesses.RIGID_GUESS_SHAPES` (rigid body).
    disc : Discretization
        The transcription bound to the problem.
    point_mass : Result, optional
        For the rigid-body shapes that start from the 3-state optimum: that optimum, when
        already solved (default :func:`point_mass_solution` of the problem).
    """
    if isinstance(disc.problem.model, RigidBodyModel):
        if shape not in RIGID_GUESS_SHAPES:
            raise ValueError(f"unknown rigid-body guess shape {shape!r}; one of {sorted(RIGID_GUESS_SHAPES)}")
        if shape in NEEDS_POINT_MASS and point_mass is None:
            point_mass = point_mass_solution(disc.problem)
        return RIGID_GUESS_SHAPES[shape](disc, point_mass if shape in NEEDS_POINT_MASS else None)
    if shape not in GUESS_SHAPES:
        raise ValueError(f"unknown guess shape {shape!r}; one of {sorted(GUESS_SHAPES)}")
    return GUESS_SHAPES[shape](disc)


def point_mass_solution(problem: OptimalControlProblem, r_alpha: float = 100.0, intervals: int = 50,
                        settings: SCPSettings | None = None):
    """The 3-state optimum between a rigid-body problem's end glides, over its tf.

    Parameters
    ----------
    problem : OptimalControlProblem
        A rigid-body pull-up.
    r_alpha : float
        Ralpha of the 3-state problem, > 0.
    intervals : int
        Intervals of the 3-state solve, >= 2 (its result is interpolated onto the rigid grid).
    settings : SCPSettings, optional
        SCP settings of the 3-state solve (a smaller ``max_iterations`` gives up sooner).

    Raises
    ------
    RuntimeError
        When the 3-state problem does not converge.
    """
    p = problem.model.params
    x0, xf = problem.x0, problem.xf
    fixed_pump = 1 in problem.fixed_controls and np.ndim(problem.fixed_controls[1]) == 0
    pm = report_problem(tf=problem.tf, N=intervals, r_alpha=r_alpha, V0=x0[0], gamma0=x0[2] - x0[1],
                        Wt0=x0[4] / p.m, Vf=xf[0], gammaf=xf[2] - xf[1], Wtf=xf[4] / p.m,
                        fixed_pump=fixed_pump, params=p)
    sched = solve_pullup(pm, fly_out=False, settings=settings)
    if not sched.success:
        raise RuntimeError(f"the 3-state problem behind the guess did not converge: {sched.message}")
    return sched


def branches(attempts, rtol: float = BRANCH_RTOL) -> list:
    """The distinct local optima among converged starts: cost and the starts that reached it.

    Parameters
    ----------
    attempts : list of dict
        The ``Result.attempts`` of a solve.
    rtol : float
        Relative cost difference below which two starts share a branch.

    Returns
    -------
    list of dict
        ``{"cost", "starts"}``, cheapest first.
    """
    out = []
    for a in sorted((a for a in attempts if a.get("status") == "converged"), key=lambda a: a["cost"]):
        if out and abs(a["cost"] - out[-1]["cost"]) <= rtol * max(abs(out[-1]["cost"]), 1e-300):
            out[-1]["starts"].append(a["shape"])
        else:
            out.append({"cost": float(a["cost"]), "starts": [a["shape"]]})
    return out


def _advance(solver, iterations):
    """Step ``solver`` until it ends or has run ``iterations`` iterations (it may stay running)."""
    while solver.status is Status.RUNNING and solver.counters.iterations < iterations:
        solver.step()


#: Iterations between the checks of :func:`_run_while_in_reach` [-].
REACH_CHUNK = 10

#: Scaled defect below which a running start's cost is taken as comparable with a converged
#: one's [-] (further from feasibility the cost may still rise as the defects close).
REACH_DEFECT = 1e-3


def _out_of_reach(solver, best_cost):
    """Why a running ``solver`` could not reach ``best_cost``, or None: at the fall of its cost
    over its last :data:`REACH_CHUNK` iterations (from its history), kept up for the iterations
    it has left, it would still end above. Only a nearly feasible start is judged (to
    :data:`REACH_DEFECT`): further out its cost may rise as the defects close."""
    history = solver.history
    if solver.defect_norm > REACH_DEFECT or len(history) < 2:
        return None
    now = float(solver.cost.value(solver.z))
    then = history[max(0, len(history) - 1 - REACH_CHUNK)]
    done = history[-1].iteration - then.iteration
    left = solver.settings.max_iterations - solver.counters.iterations
    fall = max(then.cost - now, 0.0)
    if now - best_cost > fall * left / max(done, 1):
        return (f"cost {now:.6g} falling {fall:.2g} in {done} iterations could not reach the best "
                f"converged start's {best_cost:.6g} in the {left} left")
    return None


def _run_while_in_reach(solver, best_cost, until=None):
    """Run ``solver`` on, to ``until`` iterations (default its end), while it could still reach
    ``best_cost`` (:func:`_out_of_reach`, judged every :data:`REACH_CHUNK` iterations). Returns
    why it was stopped, or None (it ended by itself or reached ``until``). Measured under pump
    bounds: a start that ended 1.6 % above the best had fallen 0.03 % in 80 iterations, 1.6 s
    spent."""
    until = solver.settings.max_iterations if until is None else until
    while solver.status is Status.RUNNING and solver.counters.iterations < until:
        why = _out_of_reach(solver, best_cost)
        if why is not None:
            return why
        _advance(solver, min(until, solver.counters.iterations + REACH_CHUNK))
    if solver.status is Status.RUNNING:
        return _out_of_reach(solver, best_cost)
    return None


def _solve_step(label, solver, **extra) -> dict:
    """The record of one of a compound start's own solves (an entry of ``Attempt.steps``)."""
    return {"problem": label, "tf": float(solver.problem.tf), "N": solver.problem.N, **extra,
            "status": solver.status.value, "cost": float(solver.cost.value(solver.z)),
            "iterations": solver.counters.iterations}


def _coarse_intervals(n: int) -> int:
    """Intervals of the coarse grid for a problem of ``n``: :data:`COARSE_GRID_FACTOR` times
    fewer, or ``n`` itself where that would leave fewer than :data:`COARSE_GRID_MIN`."""
    return n // COARSE_GRID_FACTOR if n // COARSE_GRID_FACTOR >= COARSE_GRID_MIN else n


def _standing(solver) -> tuple:
    """How two solves of one problem compare, better first: converged, then finite, then cheaper."""
    cost = float(solver.cost.value(solver.z))
    return solver.status is Status.CONVERGED, np.isfinite(cost), -cost if np.isfinite(cost) else 0.0


def _give_up(a, solver, why):
    """Mark the attempt ``a`` of a still running ``solver`` as stopped early, for ``why``."""
    a.status, a.stopped_early = Status.MAX_ITERATIONS.value, True
    a.message = f"stopped after {a.iterations} iterations: {why} (defect {solver.defect_norm:.1e})"
    if a.steps and a.steps[-1].get("status") == Status.RUNNING.value:
        a.steps[-1]["status"] = a.status


def _attempt(name, solver, time_s, steps):
    """The :class:`Attempt` of a start whose solve is ``solver`` (finished or paused)."""
    a = Attempt(name, solver.status.value, float(solver.cost.value(solver.z)), solver.counters.iterations,
                time_s, solver.message, list(steps))
    if a.steps and a.steps[-1].get("tf") == solver.problem.tf and "problem" not in a.steps[-1]:
        a.steps[-1].update(status=a.status, cost=a.cost, iterations=a.iterations)   # continuation's last step
    return a


def _update_attempt(a, solver, time_s):
    """``a`` after its solver ran on (``time_s`` more)."""
    b = _attempt(a.start, solver, a.time_s + time_s, a.steps)
    a.status, a.cost, a.iterations, a.time_s, a.message, a.steps = b.status, b.cost, b.iterations, b.time_s, \
        b.message, b.steps


def _keeps_the_cheapest(problem, strategy) -> bool:
    """Whether ``strategy`` runs its starts side by side and keeps the cheapest converged one
    (multistart; auto on a point mass whose pump rate is bounded) instead of the first."""
    return keeps_the_cheapest(strategy, isinstance(problem.model, PointMassModel), rate_limit_time(problem) > 0,
                              1 in problem.fixed_controls)


def _start_names(problem, strategy, table):
    rigid = isinstance(problem.model, RigidBodyModel)
    names = list(table[strategy])
    if strategy == "multistart" and not _keeps_the_cheapest(problem, "auto"):
        names = [n for n in names if n not in SCANNING_STRATEGIES]   # no free, bounded pump arc to time
    if strategy != "auto":
        return names
    if _keeps_the_cheapest(problem, strategy):
        return list(PUMP_BOUNDED_STARTS)
    kind = type(problem.model).__name__
    if rigid and 1 not in problem.fixed_controls:
        names = ["point-mass", "straight", "continuation"]
    held = rigid and 1 in problem.fixed_controls
    # under a Slocum's battery speed the held pump's anchors (40 s, 90 s) are infeasible (the
    # shortest tf is 101.5 s), and the straight start converges from there to 300 s in 6-47 iterations
    battery_bound = held and math.isfinite(problem.u_hi[0])
    short = rigid and _short_held(problem)
    if short and battery_bound:
        names.remove("continuation")     # the walk down's 40 s anchor is itself infeasible there
    elif (problem.tf > LONG_TF[kind] and not battery_bound) or \
            starts_walking_down(strategy, rigid, held, problem.tf, battery_bound):
        names.remove("continuation")
        names.insert(0, "continuation")
    return names


def check_strategy(problem: OptimalControlProblem, strategy: str) -> None:
    """Refuse, in one line naming it, a strategy this problem cannot use: one not in its model's
    table, ``fixed-pump`` where the pump is held throughout, or a scan of the pump's timings
    (:data:`~glidermpc.glider.start_rule.SCANNING_STRATEGIES`) without a bounded, free pump.

    Parameters
    ----------
    problem : OptimalControlProblem
        The pull-up.
    strategy : str
        The strategy's name.
    """
    table = RIGID_STRATEGIES if isinstance(problem.model, RigidBodyModel) else STRATEGIES
    if strategy not in table:
        raise ValueError(f"strategy must be one of {sorted(table)} for the {type(problem.model).__name__}, "
                         f"got {strategy!r}")
    if strategy == "fixed-pump" and 1 in problem.fixed_controls:
        raise ValueError("strategy 'fixed-pump' frees a pump held at its constant rate, but this problem's pump "
                         "is held throughout (fixed_pump, --fixed-pump): leave one of them out")
    if strategy in SCANNING_STRATEGIES and not _keeps_the_cheapest(problem, "auto"):
        raise ValueError(f"strategy {strategy!r} scans a bounded pump's timings: give the problem a pump rate "
                         "bound (pump_max, --pump-max-ccps) and a free pump")


def solve_pullup(problem: OptimalControlProblem, strategy: str = "auto", guess=None, solver: str = "ipm",
                 transcription=None, settings: SCPSettings | None = None, fly_out: bool = True,
                 progress=None, accuracy: float | None = None,
                 hold_bounds: float | None = None) -> Result:
    """Solve a pull-up by SCP and return its :class:`~glidermpc.ocp.result.Result`.

    Parameters
    ----------
    problem : OptimalControlProblem
        The problem (see :func:`report_problem`).
    strategy : str
        Initial-guess strategy, one of :data:`STRATEGIES` (point mass) or
        :data:`RIGID_STRATEGIES` (rigid body); ignored when ``guess`` is given.

        * ``auto``: up to :data:`LONG_TF` the physically shaped start alone (point mass:
          dive-then-climb; rigid body: the straight line with the pump held, the mapped 3-state
          optimum with it free), then continuation in tf, then the straight line, each tried
          only when the one before has not converged within :data:`TRIAL_ITERATIONS` (a start
          already feasible then, to :data:`FEASIBLE_DEFECT`, is finished first); when none has,
          they go on in the same order until one converges. Beyond :data:`LONG_TF`
          continuation comes first. On a point mass whose pump rate is bounded, the starts of
          :data:`PUMP_BOUNDED_STARTS` (the ``pump-timing`` search, then dive-then-climb) run as
          in ``multistart``, keeping the cheapest converged;
          once one has converged, a start still running is given up as soon as, at its last
          :data:`REACH_CHUNK` iterations' fall, it could not reach that cost in the iterations
          it has left (``Attempt.stopped_early``, with the reason in its message).
        * ``continuation``: solve at :data:`ANCHOR_TF` and walk tf to the problem's
          (:mod:`glidermpc.glider.continuation`).
        * ``multistart``: every start of the table (8 structurally different ones), keeping
          the cheapest converged; ``result.counters["branches"]`` lists the distinct optima
          found, with the starts that reached each, and ``result.message`` names them when
          there are several. Each start first gets :data:`MULTISTART_TRIAL_ITERATIONS`
          iterations; one still running then goes on to ``settings.max_iterations`` only while
          its cost is within :data:`HELD_START_MARGIN` of the best converged start's (it might
          find a cheaper branch), and
          is otherwise stopped (``Attempt.stopped_early``, with the cost it had).
        * a shape name: that start alone.
    guess : tuple of ndarray, optional
        Your own initial states and controls on the transcription's nodes.
    solver : {"ipm", "osqp", "clarabel", "cvxpy"}
        QP backend (see :data:`~glidermpc.ocp.qp.registry.BACKENDS`; default the banded
        interior-point method).
    transcription : optional
        Default :class:`~glidermpc.ocp.shooting.MultipleShooting` with first-order hold.
    settings : SCPSettings, optional
        SCP tuning; default :func:`default_settings` of the problem.
    fly_out : bool
        Re-integrate the result with ``solve_ivp`` (rtol 1e-10) and store the terminal errors.
    progress : callable, optional
        Called with a one-line message as each attempt finishes.
    accuracy : float, optional
        Relative tolerance in (0, 0.1): refine the grid (h-refinement where the estimated
        per-interval error is largest, :mod:`glidermpc.glider.refinement`) until the cost and
        the states agree with the next finer grid's to this tolerance. The result is the
        finest solve; ``counters["refinement"]`` lists the grids. Multiple shooting only.
    hold_bounds : float or None
        Largest excess of a state bound between the nodes that the result may keep, in (0,
        0.1], in units of each state's typical magnitude (``model.x_scale``;
        :data:`HOLD_BOUNDS_TOLERANCE`, 1e-4, which ``--hold-bounds`` asks for, is 0.05 mm/s of
        speed). The transcription holds the bounds at the nodes only; where the path passes
        one by more (the speed floor under a bounded pump), each such interval and its
        neighbours are split in four and the problem is solved again from the last solution,
        up to :data:`MAX_BOUND_REFINEMENTS` times. ``counters["bounds_between_nodes"]`` records
        the grids (with ``accuracy``, the refined grid's too). None (the default) holds the
        bounds at the nodes only. Multiple shooting only (another transcription is left as it
        is, and the record says so).

    Returns
    -------
    Result
        ``strategy`` names the start that found it; ``attempts`` lists every start tried as an
        :class:`Attempt` (start, status, cost, iterations, time, branch; a compound start's own
        solves in ``steps``; a converged start's schedule in ``result``), and the JSON export
        carries them under ``"attempts"``;
        ``counters["branches"]`` the distinct converged optima; ``counters["discretisation_error"]``
        the estimated cost error of the grid (and with ``accuracy`` the measured one).
    """
    import dataclasses

    from glidermpc.glider import continuation as cont

    if not isinstance(problem, OptimalControlProblem):
        raise TypeError(f"problem must be an OptimalControlProblem, got {type(problem).__name__}")
    if accuracy is not None:
        accuracy = real("accuracy", accuracy, 0.0, 0.1, lo_open=True, hi_open=True)
    if hold_bounds is not None:
        hold_bounds = real("hold_bounds", hold_bounds, 0.0, 0.1, lo_open=True)
    if isinstance(solver, str) and solver not in BACKENDS:
        raise ValueError(f"solver must be one of {sorted(BACKENDS)}, got {solver!r}")
    if settings is not None and not isinstance(settings, SCPSettings):
        raise TypeError(f"settings must be an SCPSettings, got {type(settings).__name__}")
    if transcription is not None and not hasattr(transcription, "discretize"):
        raise TypeError(f"transcription must be a transcription (MultipleShooting, LGLCollocation), "
                        f"got {type(transcription).__name__}")
    if guess is not None:
        try:
            X, U = (np.asarray(a, dtype=float) for a in guess)
        except (TypeError, ValueError):
            raise TypeError("guess must be a pair (X, U) of state and control arrays") from None
        if X.ndim != 2 or X.shape[1] != problem.model.n_x or U.ndim != 2 or U.shape[1] != problem.model.n_u:
            raise ValueError(f"guess must be (X, U) with {problem.model.n_x} state and {problem.model.n_u} "
                             f"control columns, got shapes {X.shape} and {U.shape}")
    rigid = isinstance(problem.model, RigidBodyModel)
    table = RIGID_STRATEGIES if rigid else STRATEGIES
    if guess is None:
        check_strategy(problem, strategy)
    pump_bounded = _keeps_the_cheapest(problem, "auto")
    if settings is None:
        settings = default_settings(problem)
    transcription = transcription if transcription is not None else MultipleShooting()
    if accuracy is not None and not isinstance(transcription, MultipleShooting):
        raise ValueError("accuracy needs the multiple-shooting transcription (h-refinement of its grid)")
    disc = transcription.discretize(problem)
    t0 = time.perf_counter()
    if guess is not None:
        names = ["user"]
    elif isinstance(problem.model, (PointMassModel, RigidBodyModel)):
        names = _start_names(problem, strategy, table)
    else:
        raise ValueError("solve_pullup needs a guess for this model; pass guess=(X, U)")
    # an actuator too slow for tf is infeasible whatever the start: one start, no iteration
    too_short = next((r for r in rate_limits(problem) if problem.tf < r.seconds * (1.0 - 1e-9)), None)
    if too_short is not None and guess is None:
        names = ["straight"]
    kind = type(problem.model).__name__
    multistart = guess is None and _keeps_the_cheapest(problem, strategy)
    # the default gives up a running start once it could not reach the best converged one;
    # an explicit multistart runs each to where it converges, to report every branch it finds
    gives_up_early = multistart and strategy == "auto"
    user_transcription, user_disc = transcription, disc
    if (pump_bounded and guess is None and isinstance(transcription, MultipleShooting)
            and float(np.min(disc.h)) >= WORK_MIN_INTERVAL and transcription.max_substep < WORK_SUBSTEP):
        # the starts run integrated more coarsely; the kept one is polished on the problem's own
        transcription = dataclasses.replace(transcription, max_substep=WORK_SUBSTEP)
        disc = transcription.discretize(problem)

    def run(prob, tr, dsc, g, budget=None, pause=None, penalty=None):
        """A solver run to the end, or (``pause``) stepped that many iterations and left running;
        ``penalty``: an initial L1 weight above the settings' (continuation's walk down)."""
        st = settings if budget is None else dataclasses.replace(
            settings, max_iterations=min(settings.max_iterations, budget))
        if penalty is not None and penalty > st.penalty:
            st = dataclasses.replace(st, penalty=min(float(penalty), st.penalty_max))
        s = SCPSolver(prob, g, transcription=tr, solver=solver, settings=st, discretization=dsc)
        # a start's trial on the problem itself, once another has converged, may be given up
        best = min((a.cost for a in attempts if a.converged), default=None) \
            if gives_up_early and pause is not None and prob is problem else None
        with np.errstate(all="ignore"):      # a start that diverges overflows; its status says so
            if pause is None:
                s.run()
            elif best is not None:
                why = _run_while_in_reach(s, best, pause)
                if why is not None:
                    given_up[id(s)] = why
            else:
                _advance(s, pause)
        return s

    def continuation_start(budget, pause=None):
        """Solve at the anchor tf (coarse grid), then walk tf to the problem's."""
        anchor = anchor_tf(problem)
        if abs(math.log(problem.tf / anchor)) < 1e-9:
            raise RuntimeError("continuation needs a tf other than the anchor's")
        d = cont.CONTINUATION_DEFAULTS
        down = cont.walks_down(problem, anchor)
        if down:
            anchor_problem = cont.problem_on_own_grid(problem, anchor)     # as the walk down runs
        else:
            anchor_problem = cont.problem_at_tf(problem, anchor, N=d["N"])
        tr = MultipleShooting(max_substep=d["max_substep"][kind])
        anchor_disc = tr.discretize(anchor_problem)
        tried = []
        shapes = RIGID_GUESS_SHAPES if rigid else GUESS_SHAPES
        firsts = [n for n in _start_names(anchor_problem, "auto", table) if n in shapes]
        firsts += [] if "straight" in firsts else ["straight"]
        if anchor > ANCHOR_TF[kind]:
            # an anchor at the rate limit: the pump runs nearly flat out, which is the straight
            # line's constant pump (10 cc/s, 126 s: 22 iterations, 0.15 s, where the shaped
            # start took 83 to a dearer branch, 1.9 s)
            firsts = ["straight"] + [n for n in firsts if n != "straight"]
        sa = None
        for first in firsts:
            try:
                sa = run(anchor_problem, tr, anchor_disc, guess_for_shape(first, anchor_disc), d["max_iterations"])
            except (RuntimeError, ValueError) as exc:
                tried.append(f"{first}: {exc}")
                continue
            tried.append(f"{first}: {sa.status.value}")
            if sa.status in (Status.CONVERGED, Status.INFEASIBLE):
                break                # (infeasible is the anchor's verdict: another start repeats it)
        if sa is None or sa.status is not Status.CONVERGED:
            raise RuntimeError(f"the anchor at tf = {anchor:g} s did not converge ({'; '.join(tried)})")

        def steps_run(p_, tr_, g_, penalty=None):
            dsc = tr_.discretize(p_)
            return run(p_, tr_, dsc, g_(dsc), d["max_iterations"], penalty=penalty)

        def final(g_, penalty=None):
            return run(problem, transcription, disc, g_(disc), budget, pause, penalty=penalty)

        s, steps = cont.continue_in_tf(problem, sa.result(first), steps_run, final, progress=progress,
                                       max_substep=transcription.max_substep if down else None,
                                       start_weight=float(np.max(sa.qp.weights)), penalty_max=settings.penalty_max)
        steps.insert(0, {"tf": anchor, "N": anchor_problem.N, "status": sa.status.value,
                         "cost": float(sa.cost.value(sa.z)), "iterations": sa.counters.iterations,
                         "start": first, **({"tried": tried} if len(tried) > 1 else {})})
        if s is None:
            raise RuntimeError(f"the continuation did not reach the target tf: {steps[-1]}")
        return s, steps

    def fixed_pump_start(budget, pause=None, prob=None, dsc=None, tr=None):
        """The optimum with the pump held at its constant rate, then the pump freed (on
        ``prob`` discretised as ``dsc`` by ``tr``, default the problem's)."""
        prob, dsc, tr = (problem, disc, transcription) if prob is None else (prob, dsc, tr)
        if 1 in prob.fixed_controls:
            raise RuntimeError("the pump is already held")
        held = prob.replace(fixed_controls={**prob.fixed_controls, 1: (prob.xf[2] - prob.x0[2]) / prob.tf})
        hd = tr.discretize(held)
        # a building block: its iterate is the guess, converged or not (with a speed floor the
        # held pump is infeasible beyond about tf = 150 s, yet its iterate leads to the cheapest
        # branch found there)
        limit = min(n for n in (HELD_PUMP_ITERATIONS, budget, pause) if n)
        sh = run(held, tr, hd, guess_for_shape("dive-then-climb", hd), limit)
        if not np.all(np.isfinite(sh.z)):
            raise RuntimeError(f"the held-pump problem diverged ({sh.status.value} after "
                               f"{sh.counters.iterations} iterations)")
        step = _solve_step("pump held", sh)
        X, U = sh.X, sh.U.copy()
        U[:, 1] = np.gradient(X[:, 2], dsc.t) if U.shape[0] == dsc.n_nodes else np.diff(X[:, 2]) / np.diff(dsc.t)
        return run(prob, tr, dsc, (X, U), budget, pause), [step]

    def coarse_grid(tf=None):
        """The problem on a grid :data:`COARSE_GRID_FACTOR` times coarser over the same tf (or
        ``tf``), with its transcription and discretisation: integrated as coarsely as
        continuation's steps, since its solves only make guesses. A grid of fewer than
        :data:`COARSE_GRID_MIN` intervals keeps its own count."""
        coarse = cont.problem_at_tf(problem, problem.tf if tf is None else tf, N=_coarse_intervals(problem.N))
        tr = transcription
        if isinstance(tr, MultipleShooting):
            substep = max(tr.max_substep, cont.CONTINUATION_DEFAULTS["max_substep"][kind])
            tr = dataclasses.replace(tr, max_substep=substep)
        return coarse, tr, tr.discretize(coarse)

    def pump_arcs_start(budget, pause=None):
        """Every one of :data:`PUMP_ARC_TIMINGS` bang-bang pump timings, solved on the coarse grid
        and then on the problem's; the cheapest converged one."""
        coarse, tr, cd = coarse_grid()
        window = max(problem.tf - rate_limit_time(problem), 0.0)
        best, steps = None, []
        for start in np.linspace(0.0, window, PUMP_ARC_TIMINGS):
            sc = run(coarse, tr, cd, pump_arc_guess(cd, min(float(start), window)), PUMP_ARC_ITERATIONS)
            step = {"problem": "pump arc", "pump_start": float(start), "N": problem.N,
                    "coarse_status": sc.status.value, "coarse_iterations": sc.counters.iterations}
            steps.append(step)
            if not np.all(np.isfinite(sc.z)):
                step["status"] = "guess_failed"
                continue
            sf = run(problem, transcription, disc, cont.transfer_guess(sc.result("pump-arcs"), disc), budget, pause)
            step.update(status=sf.status.value, cost=float(sf.cost.value(sf.z)), iterations=sf.counters.iterations)
            if sf.status is Status.CONVERGED and (best is None or step["cost"] < best[0]):
                best = (step["cost"], sf)
        if best is None:
            raise RuntimeError(f"none of {PUMP_ARC_TIMINGS} pump timings converged")
        return best[1], steps

    def pump_timing_start(budget, pause=None):
        """:data:`PUMP_TIMING_SAMPLES` pump timings solved on the coarse grid over the pull-up's
        own length (:data:`PUMP_TIMING_CLIMB`), the :data:`PUMP_TIMING_KEPT` cheapest stretched
        in their climb to tf and solved to their end on the problem's grid (``pause`` aside: the
        two are compared converged); the cheaper."""
        arc = rate_limit_time(problem)        # solve_pullup has refused a tf shorter than this
        tf_ref = min(problem.tf, arc + PUMP_TIMING_CLIMB)
        coarse, tr, cd = coarse_grid(tf_ref)
        ranked, steps = [], []

        def timing(start):
            sc = run(coarse, tr, cd, pump_arc_guess(cd, float(start)), PUMP_ARC_ITERATIONS)
            step = _solve_step("pump timing", sc, pump_start=float(start))
            steps.append(step)
            if np.all(np.isfinite(sc.z)):
                # a guess only: one still crawling, but nearly feasible, ranks by its cost
                ranked.append((sc.defect_norm > REACH_DEFECT, step["cost"], len(ranked), sc, float(start)))

        # within one coarse interval of the rate limit there is one timing: the pump flat out
        samples = PUMP_TIMING_SAMPLES if tf_ref - arc >= tf_ref / coarse.N else 1
        spacing = (tf_ref - arc) / (samples - 1) if samples > 1 else 0.0
        for start in np.linspace(0.0, tf_ref - arc, samples):
            timing(start)
        stretched = problem.tf > tf_ref
        kept = sorted(ranked)[:PUMP_TIMING_KEPT]
        # a short stretch also takes the reference's own best timing, a halving finer
        near = stretched and problem.tf - tf_ref <= PUMP_TIMING_NEAR_STRETCH
        levels = PUMP_TIMING_REFINEMENTS if not stretched else (1 if near else 0)
        for level in range(levels if spacing > 0.0 else 0):
            # the coarse grid ranks the reference's timings: halve the spacing around the cheapest
            if not ranked:
                break
            half = spacing / 2 ** (level + 1)
            centre = min(ranked)[4]
            for start in (centre - half, centre + half):
                if 0.0 <= start <= tf_ref - arc:
                    timing(start)
        if not ranked:
            raise RuntimeError(f"none of {len(steps)} pump timings could be solved on the coarse grid")
        if not stretched:
            kept = sorted(ranked)[:PUMP_TIMING_KEPT]      # the halved timings compete with the first
        elif near and min(ranked) not in kept:
            kept.append(min(ranked))
        over_tf = coarse_grid() if stretched else None
        best = None
        for _, _, _, sc, _ in kept:
            ref = sc.result("pump-timing")
            if stretched:
                lowest = float(ref.t[np.argmin(ref.X[:, 0])])
                end = tf_ref - STRETCH_BEFORE_END
                # at least two of the reference's intervals, wherever its speed is lowest
                window = (max(min(lowest + STRETCH_AFTER_LOWEST_SPEED, end - 2 * tf_ref / coarse.N), 0.0), end)
                try:
                    # the stretched climb settles on the coarse grid over tf first (10 cc/s,
                    # 300 s: 2.5 s in all, against 3.5 s straight onto the problem's grid)
                    sw = run(*over_tf, cont.transfer_guess(ref, over_tf[2], window), PUMP_ARC_ITERATIONS)
                except ValueError as exc:     # a window its pump arc fills: this timing cannot stretch
                    steps.append({"problem": "stretched", "window": window, "status": "guess_failed",
                                  "message": str(exc)})
                    continue
                steps.append(_solve_step("stretched", sw, window=window))
                if not np.all(np.isfinite(sw.z)):
                    continue
                ref = sw.result("pump-timing")
            sf = run(problem, transcription, disc, cont.transfer_guess(ref, disc), budget)
            steps.append(_solve_step("problem's grid", sf))
            if best is None or _standing(sf) > _standing(best):
                best = sf
        if best is None:
            raise RuntimeError("none of the kept pump timings could be stretched to tf")
        return best, steps

    def coarse_first(name, budget, pause=None):
        """The start ``name`` solved to its end on a coarser grid over the same tf, then moved
        onto the problem's grid."""
        coarse, tr, cd = coarse_grid()
        if name == "fixed-pump":
            sc, steps = fixed_pump_start(None, None, coarse, cd, tr)
        else:
            sc, steps = run(coarse, tr, cd, shape_guess(name, cd)), []
        if not np.all(np.isfinite(sc.z)):
            raise RuntimeError(f"the coarse-grid solve diverged ({sc.status.value})")
        steps.append(_solve_step("coarse grid", sc))
        guess_fine = cont.transfer_guess(sc.result(name), disc)
        return run(problem, transcription, disc, guess_fine, budget, pause), steps

    point_mass = []          # the 3-state optimum behind the rigid body's mapped starts, solved once

    def shape_guess(name, dsc):
        if not (rigid and name in NEEDS_POINT_MASS and dsc.problem is problem):
            return guess_for_shape(name, dsc)
        if not point_mass:
            try:
                # a building block of a trial start: within multistart, the trial budget
                st = SCPSettings(max_iterations=MULTISTART_TRIAL_ITERATIONS) if multistart else None
                point_mass.append(point_mass_solution(problem, settings=st))
            except RuntimeError as exc:
                point_mass.append(exc)
        if isinstance(point_mass[0], Exception):
            raise RuntimeError(str(point_mass[0]))
        return guess_for_shape(name, dsc, point_mass[0])

    def report(a, note=""):
        if progress is not None:
            progress(f"start {a.start!r}: {a.status}, cost {a.cost:.6g}, {a.iterations} iterations{note}")

    # round 1: every start in turn, each for the trial budget only (a single start runs to the end)
    attempts, solvers, held = [], {}, []
    given_up = {}            # id of a trial's solver: why it was stopped before its budget ran out
    # an infeasible verdict, with no start converged, is the problem's (the penalty could not
    # shrink the defects any more), not the start's: another start would only repeat it. Only an
    # explicit multistart runs every start regardless
    verdict_ends_the_run = not multistart or strategy == "auto"

    def problem_infeasible():
        return (verdict_ends_the_run and not any(b.converged for b in attempts)
                and any(b.status == Status.INFEASIBLE.value for b in attempts))

    pause = MULTISTART_TRIAL_ITERATIONS if multistart else (TRIAL_ITERATIONS if len(names) > 1 else None)
    budget = None
    for name in names:
        t_a = time.perf_counter()
        steps = []
        try:
            if too_short is not None:
                s = SCPSolver(problem, guess if name == "user" else shape_guess(name, disc), transcription=transcription,
                              solver=solver, settings=settings, discretization=disc)
                s.stop(Status.INFEASIBLE, too_short.verdict(problem.tf))
            elif name == "user":
                s = run(problem, transcription, disc, guess)
            elif name == "continuation":
                s, steps = continuation_start(budget, pause)
            elif name == "pump-arcs":
                s, steps = pump_arcs_start(budget, pause)
            elif name == "pump-timing":
                s, steps = pump_timing_start(budget, pause)
            elif name in COARSE_FIRST_STARTS and pump_bounded and _coarse_intervals(problem.N) < problem.N:
                s, steps = coarse_first(name, budget, pause)
            elif name == "fixed-pump":
                s, steps = fixed_pump_start(budget, pause)
            else:
                s = run(problem, transcription, disc, shape_guess(name, disc), budget, pause)
        except (RuntimeError, ValueError) as exc:   # a start that needs a solve of its own may fail
            if name == "user":
                raise
            attempts.append(Attempt(name, "guess_failed", float("nan"), 0, time.perf_counter() - t_a, str(exc)))
            if progress is not None:
                progress(f"start {name!r}: could not be built ({exc})")
            continue
        if not multistart and s.status is Status.RUNNING and s.defect_norm <= FEASIBLE_DEFECT:
            # the default strategy takes the first start that converges: one already feasible
            # and still improving is finished before the next is tried
            with np.errstate(all="ignore"):
                s.run()
        a = _attempt(name, s, time.perf_counter() - t_a, steps)
        attempts.append(a)
        solvers[id(a)] = s
        if s.status is Status.RUNNING and id(s) in given_up:
            _give_up(a, s, given_up[id(s)])
            report(a, f" (stopped: {given_up[id(s)]})")
            continue
        if s.status is Status.RUNNING:
            held.append(a)
            report(a, f" (the trial budget; {s.defect_norm:.1e} defect)")
            continue
        report(a)
        if problem_infeasible() or (not multistart and s.status is Status.CONVERGED):
            break
    # round 2: the starts still running. multistart: the nearly feasible and cheapest first, each
    # only while it could still beat the best converged; otherwise in the strategy's order until one converges
    if multistart:
        held.sort(key=lambda a: (solvers[id(a)].defect_norm > 1e-3, a.cost))
    for a in held:
        s = solvers[id(a)]
        best = min((b for b in attempts if b.converged), key=lambda b: b.cost, default=None)
        if multistart and best is not None and a.cost >= best.cost * (1.0 + HELD_START_MARGIN):
            why = f"cost {a.cost:.6g} more than {HELD_START_MARGIN:.0%} above the best converged start's {best.cost:.6g}"
        elif not multistart and best is not None:
            why = f"start {best.start!r} converged"
        elif problem_infeasible():
            why = "the problem is infeasible"
        else:
            t_a = time.perf_counter()
            why = None
            with np.errstate(all="ignore"):
                if gives_up_early and best is not None:
                    why = _run_while_in_reach(s, best.cost)
                else:
                    s.run()
            _update_attempt(a, s, time.perf_counter() - t_a)
            if why is None:
                report(a, " (continued past the trial budget)")
                continue
        _give_up(a, s, why)
        report(a, f" (stopped: {why})")
    if not solvers:
        raise RuntimeError(f"no initial guess could be built: {[a.to_dict() for a in attempts]}")
    # the cheapest branch, from its first start in the table's order (its starts agree to
    # BRANCH_RTOL); when none converged, the first start that called the problem infeasible
    # (the verdict the run ended on), else the first that ran
    ran = [a for a in attempts if id(a) in solvers and not a.stopped_early]
    conv = [a for a in ran if a.converged]
    found = branches(attempts)
    for a in conv:
        a.branch = next(k for k, b in enumerate(found) if a.start in b["starts"])
    chosen = next(a for a in conv if a.branch == 0) if conv else \
        next((a for a in ran if a.status == Status.INFEASIBLE.value), ran[0])
    for a in conv:
        if a is not chosen:                  # the kept start's is the result returned (below)
            a.result = solvers[id(a)].result(a.start)
    if disc is not user_disc and chosen.converged:
        start = solvers[id(chosen)]
        polished = run(problem, user_transcription, user_disc, (start.X, start.U))
        chosen.steps.append(_solve_step("polished", polished, max_substep=user_transcription.max_substep))
        solvers[id(chosen)] = polished
        polished.message += (f"; polished on the transcription's own {user_transcription.max_substep:g} s substep, "
                             f"after {chosen.iterations} iterations at {WORK_SUBSTEP:g} s")
        chosen.cost, chosen.status, chosen.message = chosen.steps[-1]["cost"], polished.status.value, polished.message
    transcription, disc = user_transcription, user_disc
    sched = solvers[id(chosen)].result(chosen.start, attempts)   # its own copy: flown out, refined
    if not conv:
        sched.message += _walk_reach(attempts, problem.tf)
    if too_short is not None:
        sched.violation = too_short.shortfall(problem.tf)
    sched.counters["branches"] = found
    if len(found) > 1:
        sched.message += ("; " + str(len(found)) + " branches: " +
                          ", ".join(f"{b['cost']:.6g} ({', '.join(b['starts'])})" for b in found) +
                          f"; kept the cheapest ({chosen.start})")
    if hold_bounds is not None and sched.success:
        sched = _hold_bounds(sched, problem, transcription, run, hold_bounds, progress)
        problem = sched.problem                     # the accuracy refinement starts from its grid
    if accuracy is not None and sched.success:
        grid_held = sched.problem.N
        sched = _refine(sched, problem, transcription, run, accuracy, progress)
        record = sched.counters.get("bounds_between_nodes", {})
        if "held" in record and sched.problem.N != grid_held:
            # the accuracy's grid is checked again: its refinement keeps no bound in view
            record["N"].append(sched.problem.N)
            record["excess"].append(float(np.max(_excess_between_nodes(sched))))
            record["held"] = bool(record["excess"][-1] <= hold_bounds)
            record["note"] = f"the last grid is the accuracy refinement's (N = {sched.problem.N})"
    from glidermpc.glider.refinement import discretisation_error

    ref = sched.counters.get("refinement")
    reference = ref[-1]["result"] if ref and "result" in ref[-1] else None
    if ref:
        for r in ref:
            r.pop("result", None)
    sched.counters["discretisation_error"] = discretisation_error(sched, reference)
    sched.edges = PULLUP_EDGES
    sched.solve_time_s = time.perf_counter() - t0
    if fly_out:
        sched.fly_out(model=WithPosition(problem.model))
    if chosen.converged:
        chosen.result = sched
    return sched


def _walk_reach(attempts, tf) -> str:
    """Where a walk in tf that stopped short of ``tf`` last converged, as a note for a result
    that did not converge ("" when no walk stopped short): near the shortest feasible tf the
    walk down converges to within a step or two of it."""
    reached = [(s["tf"], s["cost"]) for a in attempts if a.start == "continuation" for s in a.steps
               if s.get("status") == Status.CONVERGED.value and s.get("tf", tf) != tf]
    if not reached:
        return ""
    nearest, cost = min(reached, key=lambda r: abs(r[0] - tf))
    return (f"; the continuation converged at tf = {nearest:.6g} s (cost {cost:.6g}) and no nearer"
            + (": the shortest feasible tf may lie between" if nearest > tf else ""))


def _excess_between_nodes(result) -> np.ndarray:
    """Each interval's largest excess of a state bound between its nodes, scaled by the states'
    typical magnitudes (0 where every bound holds, NaN where the path is not finite)."""
    prob = result.problem
    X = result.path_between_nodes()[1]
    with np.errstate(all="ignore"):
        scale = np.asarray(prob.model.x_scale, float)
        over = np.maximum(np.asarray(prob.x_lo, float) - X, X - np.asarray(prob.x_hi, float)) / scale
        return np.max(np.maximum(over, 0.0), axis=(1, 2))


def _solved_on_grid(grid, problem, transcription, run, last):
    """``problem`` on the node times ``grid``, solved by ``run`` from the result ``last``."""
    from glidermpc.glider.continuation import transfer_guess

    fine_problem = problem.replace(N=grid.size - 1, grid=grid)
    fd = transcription.discretize(fine_problem)
    return run(fine_problem, transcription, fd, transfer_guess(last, fd)).result(last.strategy, last.attempts)


def _hold_bounds(sched, problem, transcription, run, tol, progress):
    """Refine the grid where the path passes a state bound between the nodes by more than
    ``tol`` (scaled), and solve again from the last solution, until it does nowhere."""
    record = {"tolerance": tol}
    sched.counters["bounds_between_nodes"] = record
    if not isinstance(transcription, MultipleShooting):
        record["note"] = "not checked: the grid is refined for multiple shooting only"
        return sched
    if not (np.any(np.isfinite(problem.x_lo)) or np.any(np.isfinite(problem.x_hi))):
        record["note"] = "no state is bounded"
        return sched
    cur = sched
    excess = _excess_between_nodes(cur)
    record.update(N=[problem.N], excess=[float(np.max(excess))])
    for _ in range(MAX_BOUND_REFINEMENTS):
        over = np.flatnonzero(~(excess <= tol))
        if over.size == 0:
            break
        k = np.unique(np.clip(np.concatenate([over - 1, over, over + 1]), 0, cur.t.size - 2))
        parts = (np.arange(1, BOUND_SPLIT) / BOUND_SPLIT)[None, :]
        grid = np.unique(np.concatenate([cur.t, (cur.t[k, None] + np.diff(cur.t)[k, None] * parts).ravel()]))
        if grid.size - 1 > MAX_REFINED_INTERVALS:
            record["note"] = f"stopped: the next grid would have {grid.size - 1} intervals"
            break
        fine = _solved_on_grid(grid, problem, transcription, run, cur)
        fine_problem = fine.problem
        if not fine.success:
            record["note"] = f"stopped: the solve on N = {fine_problem.N} ended {fine.status}"
            break
        cur = fine
        excess = _excess_between_nodes(cur)
        record["N"].append(fine_problem.N)
        record["excess"].append(float(np.max(excess)))
        if progress is not None:
            progress(f"bounds between nodes: N = {fine_problem.N}, cost {cur.cost:.8g}, "
                     f"largest excess {record['excess'][-1]:.1e} (scaled)")
    if cur is sched:
        return sched
    record["held"] = bool(record["excess"][-1] <= tol)
    if not record["held"] and "note" not in record:
        record["note"] = f"stopped after {MAX_BOUND_REFINEMENTS} refinements"
    record["cost_at_nodes_only"] = float(sched.cost)
    cur.counters.update({k: v for k, v in sched.counters.items() if k not in cur.counters})
    cur.counters["bounds_between_nodes"] = record
    cur.message = (sched.message + f"; the grid refined where the path passed a state bound between the nodes "
                   f"(N = {record['N'][0]} -> {record['N'][-1]}, largest excess {record['excess'][0]:.1e} -> "
                   f"{record['excess'][-1]:.1e} scaled)")
    return cur


#: Most refinement passes of ``accuracy=`` (each bisects the intervals with most of the error).
MAX_REFINEMENTS = 12

#: Most intervals a refined grid may have [-]. Beyond it a pass takes tens of seconds, and where
#: a bound on a state touches between two nodes (the speed floor under a bounded pump) the touch
#: moves as the grid is refined, so the states do not settle: at 40 cc/s, tf = 120 s, N = 1412
#: took 0.7 s, 2748 15 s and 5485 21 s, with the states still changing by 3-24 % (scaled).
MAX_REFINED_INTERVALS = 2000


def _refine(sched, problem, transcription, run, tol, progress):
    """h-refinement until two successive grids agree in cost and states to ``tol``.

    The returned result is the finer of the last pair; the measured difference to the coarser
    one is kept for its error report (the finer one is at least as accurate).
    """
    from glidermpc.glider.refinement import flyout_agreement, interval_errors, refine_grid

    history = [{"N": problem.N, "cost": float(sched.cost), "status": str(sched.status)}]
    stopped = f"after {MAX_REFINEMENTS} refinements"
    cur = sched
    prev = None
    flagged = np.empty(0)
    for _ in range(MAX_REFINEMENTS):
        grid = refine_grid(cur.t, interval_errors(cur))
        if flagged.size:
            # also bisect the intervals around nodes where the last two grids' states disagreed
            k = np.clip(np.searchsorted(cur.t, flagged) - 1, 0, cur.t.size - 2)
            k = np.unique(np.concatenate([k, np.minimum(k + 1, cur.t.size - 2)]))
            grid = np.unique(np.concatenate([grid, 0.5 * (cur.t[k] + cur.t[k + 1])]))
        if grid.size - 1 > MAX_REFINED_INTERVALS:
            stopped = f"the next grid would have {grid.size - 1} intervals, more than {MAX_REFINED_INTERVALS}"
            break
        fine = _solved_on_grid(grid, problem, transcription, run, cur)
        fine_problem = fine.problem
        if not fine.success:
            history.append({"N": fine_problem.N, "cost": float(fine.cost), "status": str(fine.status)})
            stopped = f"the solve on N = {fine_problem.N} ended {fine.status}"
            break
        d_cost = abs(fine.cost - cur.cost) / max(abs(fine.cost), 1e-300)
        d_state = flyout_agreement(cur, fine)
        Xf = np.asarray(fine.state_at(cur.t), float)
        node_diff = np.max(np.abs(Xf - cur.X) / np.asarray(cur.model.x_scale, float), axis=1)
        # states are refined once the cost is near its tolerance (before, the cost marker leads)
        flagged = cur.t[node_diff > tol] if d_cost <= 10 * tol else np.empty(0)
        history.append({"N": fine_problem.N, "cost": float(fine.cost), "status": str(fine.status),
                        "cost_change_rel": d_cost, "state_change_scaled": d_state})
        if progress is not None:
            progress(f"refinement N = {fine_problem.N}: cost {fine.cost:.8g}, change {d_cost:.2e}, "
                     f"states {d_state:.2e}")
        prev, cur = cur, fine
        if d_cost <= tol and d_state <= tol:
            break
    cur.counters.update({k: v for k, v in sched.counters.items() if k not in cur.counters})
    cur.counters["branches"] = sched.counters.get("branches", [])
    cur.message = sched.message if cur is sched else cur.message
    if prev is not None:
        history[-1]["result"] = prev
    cur.counters["refinement"] = history
    cur.counters["accuracy"] = tol
    converged = len(history) > 1 and history[-1].get("cost_change_rel", np.inf) <= tol \
        and history[-1].get("state_change_scaled", np.inf) <= tol
    cur.counters["accuracy_met"] = bool(converged)
    if not converged:
        last = next((h for h in reversed(history) if "cost_change_rel" in h), {})
        change = (f"; against the grid before, the cost changed {last['cost_change_rel']:.1e} and the states "
                  f"{last['state_change_scaled']:.1e} (scaled)") if "cost_change_rel" in last else ""
        cur.counters["accuracy_note"] = f"{tol:g} not met on N = {cur.problem.N} ({stopped}){change}"
        cur.message += "; accuracy " + cur.counters["accuracy_note"]
    return cur


@dataclass(frozen=True)
class RateLimit:
    """A state that only integrates one control with a bounded rate (dW/dt = UW, dXcm/dt = UX:
    the pump and the battery), and the least time its change from x0 to xf takes.

    Attributes
    ----------
    state, control : str
        Their names.
    change : float
        The change the end box leaves the state to make [the state's unit], >= 0.
    rate : float
        The control's bound in the direction of that change [the control's unit], > 0.
    seconds : float
        ``change / rate`` [s].
    unit, rate_unit : str
        The state's unit and the control's.
    """

    state: str
    control: str
    change: float
    rate: float
    seconds: float
    unit: str
    rate_unit: str

    def shortfall(self, tf: float) -> dict:
        """The least violation at ``tf`` [s], in the shape of ``Result.violation``: at its bound
        the state still misses its end box by ``change - rate * tf`` at tf."""
        return {"state": self.state, "unit": self.unit, "t": float(tf),
                "value": max(self.change - self.rate * float(tf), 0.0)}

    def verdict(self, tf: float) -> str:
        """Why a final time ``tf`` [s] shorter than :attr:`seconds` is infeasible, in one line."""
        return (f"infeasible: tf = {tf:g} s is shorter than the {self.seconds:.4g} s that {self.state} needs to "
                f"change by {self.change:.4g} {self.unit} with |{self.control}| at most {self.rate:.4g} "
                f"{self.rate_unit} (decided before any solve)")


def rate_limits(problem: OptimalControlProblem) -> list:
    """The problem's :class:`RateLimit` s, one per state that integrates a rate-bounded control.

    Parameters
    ----------
    problem : OptimalControlProblem
        The problem; its ``u_lo``/``u_hi`` hold the rate limits.
    """
    model = problem.model
    A, B = model.jacobians(problem.x0, np.zeros(model.n_u))
    tol = np.asarray(problem.xf_tol, float)
    out = []
    for j in range(model.n_u):
        for i in np.flatnonzero(B[:, j]):
            if not (B[i, j] == 1.0 and np.count_nonzero(B[i]) == 1 and not np.any(A[i])):
                continue
            delta = float(problem.xf[i] - problem.x0[i])
            rate = float(problem.u_hi[j] if delta > 0 else -problem.u_lo[j])
            change = max(abs(delta) - float(tol[i]), 0.0)
            if np.isfinite(rate) and rate > 0:
                out.append(RateLimit(model.state_names[i], model.control_names[j], change, rate, change / rate,
                                     model.state_units[i], model.control_units[j]))
    return out


def rate_limit_time(problem: OptimalControlProblem) -> float:
    """A lower bound on tf from the actuators' rate limits [s]: the longest of
    :func:`rate_limits` (0 without one).

    A state that only integrates one control (dW/dt = UW, dXcm/dt = UX: the pump and the
    battery) cannot cover its change from x0 to xf faster than that control's bound allows.

    Parameters
    ----------
    problem : OptimalControlProblem
        The problem; its ``u_lo``/``u_hi`` hold the rate limits.
    """
    return float(max((r.seconds for r in rate_limits(problem)), default=0.0))


@dataclass
class ActuatorSizing:
    """What tf the actuators can do: the outcome of :func:`shortest_feasible_tf`.

    Attributes
    ----------
    outcome : str
        ``"found"`` (bisected to ``tol``), ``"at_rate_limit"`` (the rate-limit bound itself
        converges: an actuator runs flat out) or ``"infeasible"`` (nothing up to ``tf_max``).
    status : Status
        ``converged`` when a tf was found, else ``infeasible``.
    tf : float or None
        The shortest converged final time [s].
    bracket : tuple
        (longest failed, shortest converged) [s]; None where there is none.
    schedule : Result or None
        The pull-up at ``tf``, flown out.
    trials : list of dict
        Every trial: tf [s], status, cost.
    message : str
        The outcome in words.
    """

    outcome: str
    status: Status
    tf: float | None
    bracket: tuple
    schedule: Result | None
    trials: list
    message: str

    @property
    def success(self) -> bool:
        """True when a shortest tf was found."""
        return self.status.success


def shortest_feasible_tf(make_problem, tf_hi: float | None = None, tf_lo: float | None = None, tol: float = 0.25,
                         tf_max: float = 3600.0, progress=None, **solve_options) -> ActuatorSizing:
    """The shortest final time whose pull-up converges, by bisection (actuator sizing: what tf can
    this pump and this battery do?).

    Feasibility is taken as monotone in tf (a longer manoeuvre needs less actuator rate). Each
    trial is a full :func:`solve_pullup`; an infeasible verdict is quick (the penalty stops
    shrinking the violation), a trial that does not converge counts as not feasible. Without a
    bound on an actuator's rate there is no meaningful shortest time (the unbounded report case
    converges at 1.4 s with a 3930 cc/s pump), so such a problem is refused.

    Parameters
    ----------
    make_problem : callable
        ``make_problem(tf) -> OptimalControlProblem``, with a bounded pump or battery rate.
    tf_hi : float, optional
        A time at which the problem may converge [s]; default 1.5 times the rate-limit bound.
        While it does not converge it is doubled, up to ``tf_max``.
    tf_lo : float, optional
        A time too short [s]; default :func:`rate_limit_time` of ``make_problem(tf_hi)``.
    tol : float
        Width of the final bracket [s], > 0.
    tf_max : float
        Longest tf the search tries [s].
    progress : callable, optional
        Called with a one-line message after each trial.
    **solve_options
        Passed to :func:`solve_pullup` (``strategy``, ``solver``, ``settings``, ...).
    """
    tol = real("tol", tol, 0.0, 600.0, lo_open=True, unit="s")
    tf_max = real("tf_max", tf_max, 0.0, MAX_TF, lo_open=True, unit="s")
    bound = rate_limit_time(make_problem(tf_max))
    if bound <= 0.0:
        raise ValueError("shortest_feasible_tf needs a bounded actuator rate (pump_max, or the rigid body's "
                         "xcm_rate_max/pump_rate_max): without one the manoeuvre can be made arbitrarily short")
    lo = real("tf_lo", tf_lo, 0.0, tf_max, lo_open=True, unit="s") if tf_lo is not None else max(bound, tol)
    hi = real("tf_hi", tf_hi, lo, tf_max, lo_open=True, unit="s") if tf_hi is not None \
        else min(tf_max, max(1.5 * lo, lo + 2.0 * tol))
    trials = []

    def attempt(tf):
        sched = solve_pullup(make_problem(float(tf)), fly_out=False, **solve_options)
        trials.append({"tf": float(tf), "status": sched.status, "cost": sched.cost})
        if progress is not None:
            progress(f"tf = {tf:8.3f} s: {sched.status}")
        if sched.status == Status.INTERRUPTED:
            raise KeyboardInterrupt
        return sched if sched.success else None

    def flown(sched):
        sched.fly_out(model=WithPosition(sched.model))
        return sched

    best = attempt(hi)
    while best is None and hi < tf_max:
        lo, hi = hi, min(tf_max, 2.0 * hi)
        best = attempt(hi)
    if best is None:
        return ActuatorSizing("infeasible", Status.INFEASIBLE, None, (hi, None), None, trials,
                              f"no tf up to {tf_max:g} s converges under these bounds")
    low = attempt(lo) if not trials or trials[0]["tf"] != lo else None
    if low is not None:
        return ActuatorSizing("at_rate_limit", Status.CONVERGED, lo, (None, lo), flown(low), trials,
                              f"tf = {lo:.6g} s, the rate-limit bound: an actuator runs flat out")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        sched = attempt(mid)
        if sched is None:
            lo = mid
        else:
            hi, best = mid, sched
    return ActuatorSizing("found", Status.CONVERGED, hi, (lo, hi), flown(best), trials,
                          f"tf = {hi:.6g} s (bracket {lo:.6g}..{hi:.6g} s)")
