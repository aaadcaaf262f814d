"""The banded interior-point method as a QP backend: the hard QP first, the elastic one by the
same method, and OSQP or Clarabel for what it cannot take (see :mod:`glidermpc.ocp.qp.banded_ipm`)."""
from __future__ import annotations

import time

import numpy as np

from glidermpc.ocp.qp.backends import ClarabelBackend, OSQPBackend, QPSolution, _data_problem

__all__ = ["BandedIPMBackend", "ELASTIC_ACTIVE"]


#: Size of a scaled virtual control above which the defects needed it (the hard QP was
#: infeasible), rather than an interior-point method's residue.
ELASTIC_ACTIVE = 1e-7


class BandedIPMBackend(OSQPBackend):
    """A compiled interior-point method on the banded KKT matrix of a trajectory QP.

    It takes QPs whose rows are equalities followed by one bound row per variable (the SCP's
    trust-region subproblem; with virtual controls it solves the hard QP first, as
    :class:`OSQPBackend` does). Anything else, a band wider than
    :data:`~glidermpc.ocp.qp.banded_ipm.MAX_BANDWIDTH`, or a run without numba goes to OSQP; a
    QP the method cannot solve goes to Clarabel (counted in ``fallbacks``).

    Parameters
    ----------
    fallback : bool
        Hand a QP it cannot solve to Clarabel. Default True.
    """

    name = "ipm"

    def __init__(self, fallback: bool = True):
        super().__init__(fallback=fallback)
        self._patterns = {}
        self._hard_infeasible = False
        self.ipm_iterations = 0

    def _structure(self, data):
        """The band pattern of ``data``'s family, or False when it does not fit this method (its
        first ``n_eq`` rows must be equalities, which the values, not the pattern, say)."""
        nc = data.n_eq
        if not np.array_equal(data.l[:nc], data.u[:nc]):
            return False
        return self._pattern_of(data)

    def _pattern_of(self, data):
        """The band pattern of rows ``[J; I]`` (the equalities, one bound row per variable), by
        the pattern's sizes; False when the rows are otherwise or the band too wide."""
        from glidermpc.ocp.kernels import numba_available
        from glidermpc.ocp.qp.banded_ipm import BandedKKT

        key = data.family()
        if key in self._patterns:
            return self._patterns[key]
        found = False
        equalities = data.equality_entries() if numba_available() else None
        if equalities is not None:
            j_rows, j_cols, j_positions = equalities
            Pc = data.P.tocoo()
            kkt = BandedKKT.for_pattern(data.P.shape[0], data.n_eq, Pc.row, Pc.col, j_rows, j_cols)
            if kkt.suitable:
                found = (kkt, j_positions)
        self._patterns[key] = found
        return found

    def _solve_hard_first(self, data, warm, t0) -> QPSolution:
        if not self._hard_infeasible:
            return super()._solve_hard_first(data, warm, t0)
        # the last hard QP could not meet the defects: the next one rarely can, and proving it
        # costs as much as the elastic solve
        self.elastic_solves += 1
        sol = self._elastic(data)
        sol.time_s = time.perf_counter() - t0
        return sol

    def _elastic(self, data) -> QPSolution:
        """The elastic QP by the same method (its virtual controls keep the band); Clarabel's
        answer if that fails. Remembers whether the defects needed their virtual controls."""
        t0 = time.perf_counter()
        structure = self._structure(data)
        sol = None
        if structure and not _data_problem(data, data.l, data.u):
            sol = self._ipm(data, structure, t0, feasible=True)
        if sol is None or not sol.ok:
            sol = ClarabelBackend().solve(data)
        if sol.ok:
            nz = data.P.shape[0] - 2 * data.n_virtual
            self._hard_infeasible = bool(np.abs(sol.x[nz:]).max() > ELASTIC_ACTIVE)
        return sol

    def _solve(self, data, elastic, warm, t0) -> QPSolution:
        structure = self._structure(data)
        if not structure:
            return super()._solve(data, elastic, warm, t0)
        problem = _data_problem(data, data.l, data.u)
        if problem:
            return self._failed(f"ipm refused the QP: {problem}", elastic, t0)
        sol = self._ipm(data, structure, t0)
        if sol.ok or (sol.status.startswith("ipm: defects infeasible") and elastic is not data):
            return sol           # (an infeasible hard QP goes on to the elastic one)
        return self._failed(sol.status, elastic, t0, sol.iterations)

    def _ipm(self, data, structure, t0, feasible=False) -> QPSolution:
        """One solve by the method on a QP of a known band pattern (``feasible``: an elastic QP)."""
        kkt, j_entries = structure
        nc = data.n_eq
        # multipliers start at the size of the linear term (the L1 weight of an elastic QP):
        # from 1 they first overshoot, and it takes twice the iterations
        z0 = max(1.0, float(np.abs(data.q).max()))
        status, iterations, d, lam, y_box = kkt.solve(data.P.data, data.A.data[j_entries], data.q, data.u[:nc],
                                                      data.l[nc:], data.u[nc:], feasible=feasible, z0=z0)
        self.ipm_iterations += iterations
        if status == 3:
            return QPSolution(False, None, None, "ipm: defects infeasible against the bounds", iterations,
                              time.perf_counter() - t0)
        if status != 0:
            text = "iteration limit" if status == 1 else "numerical failure"
            return QPSolution(False, None, None, f"ipm {text} after {iterations} iterations", iterations,
                              time.perf_counter() - t0)
        return QPSolution(True, d, np.concatenate([lam, y_box]), "solved", iterations, time.perf_counter() - t0)
