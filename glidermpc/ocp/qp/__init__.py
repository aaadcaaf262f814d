"""The trust-region convex subproblem as sparse QP data, and the solvers that eat it."""
from glidermpc.ocp.qp.assemble import QPData, TrustRegionQP
from glidermpc.ocp.qp.backends import QPSolution
from glidermpc.ocp.qp.registry import BACKENDS, make_backend

__all__ = ["QPData", "TrustRegionQP", "QPSolution", "BACKENDS", "make_backend"]
