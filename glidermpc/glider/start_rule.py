"""Which pull-ups run their starts side by side and keep the cheapest: one rule on plain values.

The CLI asks it before numpy is imported (such a solve runs several starts, and pays for the
compiled engine); :func:`glidermpc.glider.pullup.solve_pullup` asks it of a built problem.
"""
from __future__ import annotations

__all__ = ["keeps_the_cheapest", "several_solves", "starts_walking_down", "SCANNING_STRATEGIES", "RIGID_SHORT_TF"]

#: Strategies that are one start made of many solves (a scan of the pump's timing).
SCANNING_STRATEGIES = ("pump-arcs", "pump-timing")

#: Below this tf [s] the default strategy walks the rigid body (pump held) down in tf from a
#: longer anchor (:data:`glidermpc.glider.pullup.SHORT_TF`).
RIGID_SHORT_TF = 35.0


def keeps_the_cheapest(strategy: str, point_mass: bool, pump_rate_bounded: bool, pump_held: bool) -> bool:
    """Whether ``strategy`` runs several starts and keeps the cheapest converged one, instead
    of the first that converges.

    Parameters
    ----------
    strategy : str
        The strategy's name; ``multistart`` always does, ``auto`` on a point mass whose free
        pump has a bounded rate (its optimum is bang-bang arcs with several local optima).
    point_mass : bool
        The 3-state model.
    pump_rate_bounded : bool
        The pump's rate has a finite bound.
    pump_held : bool
        The pump is held at its constant rate (then there is no pump arc to time).
    """
    if strategy == "multistart":
        return True
    return strategy == "auto" and point_mass and pump_rate_bounded and not pump_held


def several_solves(strategy: str, point_mass: bool, pump_rate_bounded: bool, pump_held: bool) -> bool:
    """Whether ``strategy`` runs many solves (then the compiled engine pays for its start-up):
    several starts (:func:`keeps_the_cheapest`) or one start that scans
    (:data:`SCANNING_STRATEGIES`).

    Parameters
    ----------
    strategy : str
        The strategy's name.
    point_mass : bool
        The 3-state model.
    pump_rate_bounded : bool
        The pump's rate has a finite bound.
    pump_held : bool
        The pump is held at its constant rate.
    """
    return strategy in SCANNING_STRATEGIES or keeps_the_cheapest(strategy, point_mass, pump_rate_bounded, pump_held)


def starts_walking_down(strategy: str, rigid: bool, pump_held: bool, tf: float, battery_rate_bounded: bool) -> bool:
    """Whether the default strategy walks tf down to the request, one solve a step (the rigid
    body with its pump held below :data:`RIGID_SHORT_TF`; under a bound on the battery's rate
    it starts straight instead).

    Parameters
    ----------
    strategy : str
        The strategy's name.
    rigid : bool
        The rigid-body model.
    pump_held : bool
        The pump is held at its constant rate.
    tf : float
        The final time [s].
    battery_rate_bounded : bool
        The battery's rate has a finite bound.
    """
    return strategy == "auto" and rigid and pump_held and tf < RIGID_SHORT_TF and not battery_rate_bounded
