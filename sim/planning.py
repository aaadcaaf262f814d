"""The offline optimal pull-up of a scenario: its rigid-body problem and schedule.

:func:`offline_problem` states the scenario's pull-up on the rigid-body model
(:func:`glidermpc.glider.rigid_pullup.rigid_body_problem`): the scenario's vehicle, its steady dive
and climb at ``run.speed`` and +-``run.alpha``, ``tf = run.duration``, and the actuators'
limits as bounds:

* battery travel -> ``Xcm`` in ``xcm_trim + (m_batt / m) [travel_min, travel_max]``;
* battery speed -> ``|UX| <= (m_batt / m) battery.rate_max``;
* bladder range -> ``W`` in ``-g rho_ref [volume_max, volume_min]`` (the flight computer's
  conversion; more volume is lighter);
* pump speed -> ``|UW| <= g rho_ref pump.rate_max``;
* the stall margin ``success.alpha_margin`` -> ``|alpha| <= alpha_max``.

The pump is free by default (the MPC needs it to correct the net weight the water imposes);
``free_pump=False`` holds it at the report's constant rate. :func:`offline_schedule` solves it
with :func:`glidermpc.glider.pullup.solve_pullup`; a problem the actuators cannot fly (a pump too slow
for tf, say) comes back with the schedule's status ``infeasible`` and its least violation, and
never as a silent answer.
"""
from __future__ import annotations

__all__ = ["offline_problem", "offline_schedule", "actuator_bounds", "plan_duration", "robust_alpha_margin",
           "plan_alpha_margin", "with_alpha_bound", "ALPHA_TUBE", "GUST_SIGMAS"]

import math

import numpy as np

#: The tube between the MPC's stall bound and the plan's [rad]: the room the feedback needs about
#: the plan (a tube MPC's tightening of the nominal plan, Mayne, Seron and Rakovic 2005). 0.5 deg,
#: assumed: about the EKF's own alpha standard deviation through the deep pull-up (0.4-0.6 deg on
#: slocum-deep-uncertain) and ten times what the report's optimum, planned on the 7 deg bound,
#: overshot it by when flown (0.04 deg between the 4 s nodes).
ALPHA_TUBE = math.radians(0.5)


#: Turbulence kicks the stall margin is kept against, in standard deviations of the per-cycle
#: kick: 2 (a kick beyond it, in the direction of stall, comes on 2.3 % of cycles).
GUST_SIGMAS = 2.0


def robust_alpha_margin(scenario, v_min: float) -> float:
    """The largest |alpha| [rad] the nominal model may predict so that the truth stays inside the
    stall margin, given the scenario's ``[uncertainty]`` and its turbulence.

    At the slow bottom of the pull-up the angle of attack is what the lift needs:
    ``CLa alpha qbar S = N`` with N the normal force (weight component plus the turn). The truth
    has a lift slope ``s CLa`` (``s`` in the ``scale_CLa`` range) and a net weight off by up to
    ``dW`` (ballast, density offset times the hull volume, bladder bias, summed root-sum-square:
    independent tolerances), which the filter cannot separate from vertical water velocity in
    steady flight. A predicted ``alpha_p`` then becomes ``alpha_t = (alpha_p CLa qbar S + dW) /
    (s CLa qbar S)``. On top of that the turbulence changes the water velocity by a kick of
    standard deviation ``sigma_k = rms sqrt(2 (1 - exp(-cycle / tau)))`` per cycle (the ocean's
    Ornstein-Uhlenbeck turbulence over one cycle), which turns the flow by ``sigma_k / V``
    before any controller can answer. Keeping ``alpha_t <= alpha_m`` for the least ``s`` and a
    kick of :data:`GUST_SIGMAS` standard deviations (independent of the model error: summed
    root-sum-square) needs

        alpha_p <= s_lo alpha_m - sqrt((dW / (CLa qbar S))^2 + (GUST_SIGMAS sigma_k / V)^2),

    at the plan's lowest speed, where both terms are largest. On slocum-deep-uncertain (s_lo 0.8,
    dW 0.34 N, sigma_k 3.1 mm/s, v_min 0.17 m/s): 5.6 - 2.7 = 2.9 deg of the 7 deg margin.
    Without uncertainty and turbulence it is the margin itself.

    Parameters
    ----------
    scenario : Scenario
        Vehicle, stall margin, ocean and the ``[uncertainty]`` ranges.
    v_min : float
        The plan's lowest speed [m/s], > 0.
    """
    margin = float(scenario.success.alpha_margin)
    ranges = scenario.uncertainty.ranges
    p, oc = scenario.vehicle, scenario.ocean
    v = max(float(v_min), 1e-3)

    def dev(name):
        lo, hi = ranges.get(name, (0.0, 0.0))
        return max(abs(lo), abs(hi))

    s_lo = min(1.0, ranges.get("scale_CLa", (1.0, 1.0))[0])
    hull = p.m / scenario.pump.rho_ref
    dW = p.g * math.sqrt(dev("ballast") ** 2 + (dev("rho_offset") * hull) ** 2
                         + (dev("bladder_bias") * scenario.pump.rho_ref) ** 2)
    lift = p.CLa * 0.5 * p.rho * p.S * v ** 2
    kick = oc.turbulence_rms * math.sqrt(2.0 * (1.0 - math.exp(-scenario.run.cycle / oc.turbulence_time_scale)))
    return max(0.0, s_lo * margin - math.hypot(dW / lift, GUST_SIGMAS * kick / v))


def plan_alpha_margin(scenario, v_min: float) -> float:
    """The offline plan's |alpha| bound [rad]: :func:`robust_alpha_margin` (the stall margin itself
    without uncertainty and turbulence) less :data:`ALPHA_TUBE`, at least a tenth of the margin.

    The tube is needed without uncertainty too: the plan's bound holds at its nodes, the MPC's
    at its 4 s nodes, and the flight between them and the estimate's noise go a little further
    (the report's optimum rides the 7 deg margin: flown closed loop it reached 7.00-7.04 deg and
    spent 0.8-2.7 s "beyond" it on 10 of 10 open-loop and 4 of 10 MPC seeds).

    Parameters
    ----------
    scenario : Scenario
        Supplies the stall margin, the uncertainty ranges and the turbulence.
    v_min : float
        The plan's slowest speed [m/s].
    """
    return max(0.1 * scenario.success.alpha_margin, robust_alpha_margin(scenario, v_min) - ALPHA_TUBE)


def with_alpha_bound(problem, alpha_max: float):
    """``problem`` with its |alpha| bound (state 1) set to ``alpha_max`` [rad]."""
    lo, hi = np.array(problem.x_lo, float), np.array(problem.x_hi, float)
    lo[1], hi[1] = -alpha_max, alpha_max
    return problem.replace(x_lo=lo, x_hi=hi)


def plan_duration(scenario) -> float:
    """The offline plan's tf [s]: by ``success.settle`` the climb must be reached and then held
    (a pilot's "reached and held by the end"), so the plan ends there; without a settle time it
    is ``run.duration``."""
    return float(min(scenario.success.settle, scenario.run.duration))


def actuator_bounds(scenario) -> dict:
    """The scenario's actuator limits in the rigid-body model's terms (SI).

    Parameters
    ----------
    scenario : Scenario
        Supplies pump, battery, vehicle mass and gravity.

    Returns
    -------
    dict
        ``xcm_bounds`` (lo, hi) [m], ``xcm_rate_max`` [m/s], ``w_bounds`` (lo, hi) [N],
        ``pump_rate_max`` [N/s].
    """
    p, b, pump = scenario.vehicle, scenario.battery, scenario.pump
    ratio = b.mass / p.m
    k = p.g * pump.rho_ref
    return {"xcm_bounds": (scenario.run.xcm_trim + ratio * b.travel_min, scenario.run.xcm_trim + ratio * b.travel_max),
            "xcm_rate_max": ratio * b.rate_max,
            "w_bounds": (-k * pump.volume_max, -k * pump.volume_min),
            "pump_rate_max": k * pump.rate_max}


def offline_problem(scenario, N: int = 60, free_pump: bool = True, r_x: float = 1.0, r_u=None, tf=None,
                    alpha_max=None):
    """The scenario's pull-up as a rigid-body :class:`~glidermpc.ocp.problem.OptimalControlProblem`.

    Parameters
    ----------
    scenario : Scenario
        Vehicle, glides, duration, actuator limits and stall margin.
    N : int
        Intervals, >= 2 (default 60: one second each over the 60 s manoeuvre).
    free_pump : bool
        Let the optimiser choose the pump rate (default); else the report's constant rate.
    r_x : float
        Weight of UX^2, > 0.
    r_u : float, optional
        Weight of UW^2, >= 0; default the rigid-body problem's (balanced for a free pump).
    tf : float, optional
        Manoeuvre time [s]; default :func:`plan_duration` (``success.settle``, at most
        ``run.duration``).
    alpha_max : float, optional
        Bound on |alpha| [rad]; default ``scenario.success.alpha_margin``.
    """
    from glidermpc.glider.rigid_pullup import rigid_body_problem

    lim = actuator_bounds(scenario)
    if lim["xcm_rate_max"] <= 0 or lim["pump_rate_max"] <= 0:
        raise ValueError(f"scenario {scenario.name!r}: battery.rate_max and pump.rate_max must be > 0 for a "
                         "pull-up to be planned")
    run = scenario.run
    if tf is None:
        tf = plan_duration(scenario)
    return rigid_body_problem(
        tf=tf, r_x=r_x, r_u=r_u, N=N, V=run.speed, alpha0=run.alpha,
        alphaf=-run.alpha, params=scenario.vehicle, free_pump=free_pump,
        alpha_max=scenario.success.alpha_margin if alpha_max is None else alpha_max,
        name=f"{scenario.name} offline pull-up tf={tf:g}"
             + (" free pump" if free_pump else " fixed pump"),
        **lim)


def offline_schedule(scenario, problem=None, strategy: str = "straight", fly_out: bool = False, robust: bool = True,
                     **problem_options):
    """Solve the scenario's offline pull-up.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    problem : OptimalControlProblem, optional
        Default :func:`offline_problem` ``(scenario, **problem_options)``.
    strategy : str
        Initial-guess strategy of :func:`glidermpc.glider.pullup.solve_pullup`. Default
        ``"straight"``: on slocum-shallow it converges in 8 iterations (0.4 s at N = 60), while
        ``"auto"`` first tries the mapped point-mass guess, which does not converge there, and
        lands on the same answer about ten times later.
    fly_out : bool
        Re-integrate the answer with ``solve_ivp`` (slower; stores terminal errors).
    robust : bool
        Keep the plan's |alpha| inside :func:`plan_alpha_margin` at its own lowest speed (the
        stall margin tightened by what an ``[uncertainty]`` table says the model may be wrong by,
        and by :data:`ALPHA_TUBE`): solved once at the problem's bound, then again from that answer
        with the tighter bound when the first exceeds it (default).
    **problem_options
        Passed to :func:`offline_problem` when ``problem`` is None.

    Returns
    -------
    Result
        Check ``.status``: ``converged``, or ``infeasible`` (with ``.violation``) when the
        actuators cannot fly the manoeuvre in tf.
    """
    from glidermpc.glider.pullup import solve_pullup

    if problem is None:
        problem = offline_problem(scenario, **problem_options)
    elif problem_options:
        raise TypeError(f"problem options {sorted(problem_options)} given together with a problem")
    result = solve_pullup(problem, strategy=strategy, fly_out=fly_out)
    if not (robust and result.status == "converged"):
        return result
    alpha_plan = plan_alpha_margin(scenario, float(np.min(result.X[:, 0])))
    if float(np.max(np.abs(result.X[:, 1]))) <= alpha_plan * (1 + 1e-6):
        return result
    tight = with_alpha_bound(problem, alpha_plan)
    X = np.array(result.X, float)
    X[:, 1] = np.clip(X[:, 1], -alpha_plan, alpha_plan)
    again = solve_pullup(tight, guess=(X, np.array(result.U, float)), fly_out=fly_out)
    return again if again.status == "converged" else result
