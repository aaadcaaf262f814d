"""The numpy engine's pieces: CSC arrays, the chain scan, the stage Cholesky test and the condensed QP method.

The condensed method eliminates the defects along their chain; its solutions (primal and dual)
must be those of Clarabel's interior-point method on the same QPs, and the SCP must reach the
same optimum with it. The one-shot command must then run without importing scipy.
"""
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from glidermpc import report_problem, solve_pullup
from glidermpc.glider.units import U_from_pump_rate_ccps
from glidermpc.ocp import kernels
from glidermpc.ocp.qp.backends import ClarabelBackend, OSQPBackend
from glidermpc.ocp.qp.condensed import CondensedBackend
from glidermpc.ocp.qp.convexity import StageCholesky
from glidermpc.ocp.qp.csc import CSCMatrix
from glidermpc.ocp.scan import LinearChain


def test_csc_arrays_match_scipy():
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, 7, 40), rng.integers(0, 5, 40)     # with repeated entries
    vals = rng.normal(size=40)
    ours = CSCMatrix.from_coo(rows, cols, vals, (7, 5))
    ref = sp.coo_matrix((vals, (rows, cols)), shape=(7, 5)).tocsc()
    ref.sum_duplicates()
    ref.sort_indices()
    np.testing.assert_array_equal(ours.indptr, ref.indptr)
    np.testing.assert_array_equal(ours.indices, ref.indices)
    np.testing.assert_allclose(ours.data, ref.data, rtol=1e-15, atol=1e-15)
    x = rng.normal(size=5)
    np.testing.assert_allclose(ours @ x, ref @ x, rtol=1e-13, atol=1e-13)
    lead = ours.leading(4, 3)
    np.testing.assert_allclose(lead.to_scipy().toarray(), ref[:4, :3].toarray(), rtol=0, atol=0)
    coo = ours.tocoo()
    np.testing.assert_allclose(sp.coo_matrix((coo.data, (coo.row, coo.col)), shape=(7, 5)).toarray(), ref.toarray())


@pytest.mark.parametrize("K", [1, 2, 7, 64, 101])
def test_linear_chain_matches_the_recurrence(K):
    rng = np.random.default_rng(K)
    A = rng.normal(size=(K, 3, 3)) * 0.6
    B = rng.normal(size=(K, 3, 4))
    y = np.zeros((K, 3, 4))
    prev = np.zeros((3, 4))
    for k in range(K):
        prev = A[k] @ prev + B[k] if k else B[k]
        y[k] = prev
    chain = LinearChain(A)
    np.testing.assert_allclose(chain.solve(B), y, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(chain.solve(B[:, :, 0]), y[:, :, 0], rtol=1e-12, atol=1e-12)


def _block_tridiagonal(rng, S, b, shift):
    """A random symmetric block-tridiagonal matrix over S nodes of b variables, as its upper triangle."""
    n = S * b
    M = np.zeros((n, n))
    for s in range(S):
        blk = rng.normal(size=(b, b))
        M[s * b:(s + 1) * b, s * b:(s + 1) * b] = blk @ blk.T
        if s + 1 < S:
            M[s * b:(s + 1) * b, (s + 1) * b:(s + 2) * b] = rng.normal(size=(b, b))
    M = np.triu(M) + np.triu(M, 1).T + shift * np.eye(n)
    r, c = np.nonzero(np.triu(M))
    return M, CSCMatrix.from_coo(r, c, M[r, c], (n, n)), np.repeat(np.arange(S), b)


@pytest.mark.parametrize("S", [1, 2, 5, 33])
def test_stage_cholesky_decides_definiteness_as_the_eigenvalues_do(S):
    rng = np.random.default_rng(S)
    for shift in (-2.0, 0.5, 3.0, 8.0):
        M, P, stages = _block_tridiagonal(rng, S, 4, shift)
        test = StageCholesky(P, M.shape[0], stages)
        assert test.suitable
        definite = np.linalg.eigvalsh(M).min() > 1e-10
        assert test.positive_definite(P.data) == definite, (S, shift)


def test_stage_cholesky_refuses_a_pattern_beyond_neighbours():
    _, P, stages = _block_tridiagonal(np.random.default_rng(1), 4, 2, 1.0)
    far = CSCMatrix.from_coo(np.r_[P.tocoo().row, 0], np.r_[P.tocoo().col, 7], np.r_[P.data, 0.1], P.shape)
    assert not StageCholesky(far, 8, stages).suitable


class _Recorder:
    """OSQP that keeps a copy of every QP it is given."""

    def __init__(self):
        self.inner = OSQPBackend()
        self.qps = []

    def solve(self, data, warm=None):
        from dataclasses import replace
        P = data.P.copy()
        A = data.A.copy()
        self.qps.append(replace(data, P=P, A=A, q=data.q.copy(), l=data.l.copy(), u=data.u.copy()))
        return self.inner.solve(data, warm)


def _kkt_residual(data, x, y):
    P = sp.csc_matrix((data.P.data, data.P.indices, data.P.indptr), shape=data.P.shape)
    A = sp.csc_matrix((data.A.data, data.A.indices, data.A.indptr), shape=data.A.shape)
    Pf = P + sp.triu(P, 1).T
    stationarity = Pf @ x + data.q + A.T @ y
    Ax = A @ x
    return np.abs(stationarity).max(), max(np.maximum(data.l - Ax, 0).max(), np.maximum(Ax - data.u, 0).max())


def test_condensed_solves_the_scps_own_qps_as_clarabel_does():
    recorder = _Recorder()
    r = solve_pullup(report_problem(), solver=recorder, fly_out=False)
    assert r.status == "converged" and len(recorder.qps) >= 5
    for data in recorder.qps:
        ours = CondensedBackend().solve(data)
        ref = ClarabelBackend().solve(data)
        assert ours.ok and ref.ok and not ours.fallback, ours.status
        scale = 1.0 + np.abs(ref.x).max()
        np.testing.assert_allclose(ours.x, ref.x, rtol=0, atol=1e-7 * scale)
        n_c = data.n_eq
        np.testing.assert_allclose(ours.y[:n_c], ref.y[:n_c], rtol=0, atol=1e-6 * (1.0 + np.abs(ref.y[:n_c]).max()))
        stationarity, violation = _kkt_residual(data, ours.x, ours.y)
        assert stationarity < 1e-8 * (1.0 + np.abs(data.q).max()) and violation < 1e-9


def test_elimination_tests_definiteness_on_the_constraints_null_space():
    from glidermpc.ocp.qp.condensed import _Elimination

    rng = np.random.default_rng(3)
    n, m = 12, 3
    E = rng.normal(size=(m, n))
    basis = np.linalg.svd(E)[2][m:].T                 # orthonormal null space of E
    for lowest in (-0.5, 0.2):
        # indefinite on the whole space, and on E's null space with the lowest eigenvalue given
        inside = basis @ np.diag(np.linspace(lowest, 3.0, n - m)) @ basis.T
        H = inside + E.T @ np.diag([-4.0, 1.0, 2.0]) @ E
        elim = _Elimination(E)
        H_E = elim.reduce(H)
        assert (np.linalg.eigvalsh(H_E).min() > 0) == (lowest > 0)
        if lowest > 0:
            g, e = rng.normal(size=n), rng.normal(size=m)
            w, nu = elim.solve(H, H_E, g, e)
            np.testing.assert_allclose(E @ w, e, atol=1e-12)
            np.testing.assert_allclose(H @ w + g + E.T @ nu, 0.0, atol=1e-10)


@pytest.mark.parametrize("r_alpha", [100.0, 1.0])
def test_condensed_scp_reaches_the_same_optimum_without_numba(r_alpha):
    # R_alpha = 1: the controls' Hessian is indefinite off the fixed final states' null space, so a
    # test on the whole input space would drop the curvature at every iteration (64 iterations)
    previous = kernels.use_compiled(False)
    try:
        ref = solve_pullup(report_problem(r_alpha=r_alpha), solver="osqp")
        ours = solve_pullup(report_problem(r_alpha=r_alpha), solver="auto")
    finally:
        kernels.use_compiled(previous)
    assert ours.status == ref.status == "converged"
    assert abs(ours.cost - ref.cost) <= 1e-10 * abs(ref.cost)
    assert ours.iterations <= ref.iterations
    np.testing.assert_allclose(ours.X, ref.X, rtol=0, atol=1e-7)
    np.testing.assert_allclose(ours.U, ref.U, rtol=0, atol=1e-7)


def test_bounded_qps_go_to_osqp_and_still_converge():
    problem = report_problem(pump_max=U_from_pump_rate_ccps(40.0), tf=60.0)
    backend, osqp = CondensedBackend(), OSQPBackend()
    r = solve_pullup(problem, solver=backend)
    ref = solve_pullup(problem, solver=osqp)
    assert r.status == ref.status == "converged"
    assert backend.condensed_solves == 0 and backend.setups == osqp.setups        # OSQP took them all
    assert abs(r.cost - ref.cost) <= 1e-8 * abs(ref.cost)


def test_the_one_shot_pullup_runs_without_scipy():
    code = ("import sys; from glidermpc.cli import main; code = main(['pullup', '--quiet']); "
            "print(code, sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'osqp', 'numba')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "0 []", out.stdout
