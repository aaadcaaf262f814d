"""The trust-region convex subproblem as sparse QP data, and the solvers that eat it."""
from .assemble import QPData, TrustRegionQP
from .backends import BACKENDS, QPSolution, make_backend

__all__ = ["QPData", "TrustRegionQP", "QPSolution", "BACKENDS", "make_backend"]
