"""Independent checks that a pull-up solution is optimal ("Prove the optimum").

* :mod:`.indirect` -- Pontryagin's necessary conditions solved as a boundary-value problem
  (:func:`solve_indirect_bvp`, collocation) or by shooting on the initial costates
  (:func:`solve_indirect_shooting`, the report's way);
* :mod:`.direct_shooting` -- POST-like direct single shooting with piecewise-constant controls
  and exact sensitivities (:func:`solve_direct_shooting`);
* :mod:`.certificate` -- residuals of the necessary conditions along any candidate solution
  (:func:`certify`).

Point-mass model only. Imports scipy lazily where used.
"""
from .certificate import DEFAULT_THRESHOLDS, Certificate, certify, estimate_costates
from .direct_shooting import solve_direct_shooting
from .indirect import VerifyResult, control_law, solve_indirect_bvp, solve_indirect_shooting

__all__ = ["VerifyResult", "solve_indirect_bvp", "solve_indirect_shooting", "control_law",
           "solve_direct_shooting", "certify", "estimate_costates", "Certificate",
           "DEFAULT_THRESHOLDS"]
