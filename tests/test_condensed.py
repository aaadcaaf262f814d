"""The numpy engine's pieces: CSC arrays, the chain scan, the stage Cholesky test and the condensed QP method.

The condensed method eliminates the defects along their chain; its solutions (primal and dual)
must be those of Clarabel's interior-point method on the same QPs, and the SCP must reach the
same optimum with it. The one-shot command must then run without importing scipy.
"""
import math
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


def _bound_sign_violation(data, x, y):
    """How far the row duals have the wrong sign: y <= 0 where only a lower bound can be active,
    y >= 0 where only an upper one can, and y = 0 off every bound."""
    A = sp.csc_matrix((data.A.data, data.A.indices, data.A.indptr), shape=data.A.shape)
    Ax = A @ x
    gap = 1e-9 * (1.0 + np.abs(Ax))
    at_lower = np.abs(Ax - data.l) <= gap
    at_upper = np.abs(Ax - data.u) <= gap
    bad = np.where(at_lower & ~at_upper, np.maximum(y, 0), 0.0)
    bad = np.maximum(bad, np.where(at_upper & ~at_lower, np.maximum(-y, 0), 0.0))
    bad = np.maximum(bad, np.where(~at_lower & ~at_upper, np.abs(y), 0.0))
    return bad.max()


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
    from glidermpc.ocp.qp.condensed import _active_set_qp, _Elimination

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
            w, nu, _ = _active_set_qp(H, g, E, e, np.full(n, -np.inf), np.full(n, np.inf), np.zeros(n, np.int8))
            np.testing.assert_allclose(E @ w, e, atol=1e-12)
            np.testing.assert_allclose(H @ w + g + E.T @ nu, 0.0, atol=1e-10)


def _check_box_kkt(H, g, E, e, lower, upper, solved):
    w, nu, active = solved
    mu = -(H @ w + g + E.T @ nu)                       # the bounds' multipliers
    np.testing.assert_allclose(E @ w, e, atol=1e-10)
    assert np.all(w >= lower - 1e-12) and np.all(w <= upper + 1e-12)
    np.testing.assert_allclose(w[active < 0], lower[active < 0], atol=0)
    np.testing.assert_allclose(w[active > 0], upper[active > 0], atol=0)
    np.testing.assert_allclose(mu[active == 0], 0.0, atol=1e-9)
    assert np.all(mu[active < 0] <= 1e-12) and np.all(mu[active > 0] >= -1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_active_set_meets_the_kkt_conditions_or_declines(seed):
    from glidermpc.ocp.qp.condensed import _active_set_qp

    rng = np.random.default_rng(seed)
    n, m = 40, 2
    # a trajectory-like Hessian: a definite band (neighbouring inputs coupled)
    H = np.diag(rng.uniform(1.0, 2.0, n)) - 0.3 * (np.eye(n, k=1) + np.eye(n, k=-1))
    E = rng.normal(size=(m, n))
    lower, upper = np.full(n, -0.2), np.full(n, 0.2)
    e = E @ rng.uniform(-0.1, 0.1, n)
    g = rng.normal(size=n)
    solved = _active_set_qp(H, g, E, e, lower, upper, np.zeros(n, np.int8))
    assert solved is not None and np.count_nonzero(solved[2]) > 0
    _check_box_kkt(H, g, E, e, lower, upper, solved)
    # started from that answer's active set, it settles at once on the same point
    again = _active_set_qp(H, g, E, e, lower, upper, solved[2])
    np.testing.assert_allclose(again[0], solved[0], atol=1e-12)
    # a Hessian definite only on E's null space, where the passes may go round: an answer, if
    # any, is the optimum (else the QP goes to OSQP)
    basis = np.linalg.svd(E)[2][m:].T
    H2 = basis @ np.diag(np.linspace(0.2, 3.0, n - m)) @ basis.T + E.T @ np.diag([-4.0, 2.0]) @ E
    tough = _active_set_qp(H2, 5 * g, E, e, lower / 2, upper / 2, np.zeros(n, np.int8))
    if tough is not None:
        _check_box_kkt(H2, 5 * g, E, e, lower / 2, upper / 2, tough)


@pytest.mark.parametrize("speed_min", [0.0, 0.6])
@pytest.mark.parametrize("r_alpha", [100.0, 1.0])
def test_condensed_scp_reaches_the_same_optimum_without_numba(r_alpha, speed_min):
    # R_alpha = 1: the controls' Hessian is indefinite off the fixed final states' null space, so a
    # test on the whole input space would drop the curvature at every iteration (64 iterations).
    # Without a floor on V the family is unbounded and gets the null-space test; with one at the
    # stall speed (never reached here) the whole Hessian is tested, as OSQP needs it
    previous = kernels.use_compiled(False)
    try:
        problem = report_problem(r_alpha=r_alpha, speed_min=speed_min)
        ref = solve_pullup(problem, solver="osqp", fly_out=False)
        ours = solve_pullup(problem, solver="auto", fly_out=False)
    finally:
        kernels.use_compiled(previous)
    assert ours.status == ref.status == "converged"
    assert abs(ours.cost - ref.cost) <= 1e-10 * abs(ref.cost)
    assert ours.iterations <= ref.iterations
    np.testing.assert_allclose(ours.X, ref.X, rtol=0, atol=1e-7)
    np.testing.assert_allclose(ours.U, ref.U, rtol=0, atol=1e-7)


def test_bounded_controls_by_the_active_set_as_clarabel_solves_them():
    # alpha within 5 deg at R_alpha = 1: the optimum rides the bound, so the QPs have active bounds
    recorder = _Recorder()
    problem = report_problem(r_alpha=1.0, alpha_max=math.radians(5.0), N=50)
    r = solve_pullup(problem, solver=recorder, fly_out=False, strategy="dive-then-climb")
    assert r.status == "converged"
    active_seen = 0
    for data in recorder.qps:
        ours = CondensedBackend().solve(data)
        ref = ClarabelBackend().solve(data)
        assert ours.ok and ref.ok and not ours.fallback, ours.status
        n_c = data.n_eq
        box = ours.y[n_c:n_c + data.P.shape[0] - 2 * data.n_virtual]
        active_seen += int(np.count_nonzero(box[data.l[n_c:n_c + box.size] != data.u[n_c:n_c + box.size]]))
        # Clarabel, an interior-point method, stops a few 1e-7 inside an active bound; ours lies on
        # it, and its own optimality conditions are held far tighter below
        np.testing.assert_allclose(ours.x, ref.x, rtol=0, atol=2e-6 * (1.0 + np.abs(ref.x).max()))
        np.testing.assert_allclose(ours.y[:n_c], ref.y[:n_c], rtol=0, atol=1e-5 * (1.0 + np.abs(ref.y[:n_c]).max()))
        stationarity, violation = _kkt_residual(data, ours.x, ours.y)
        assert stationarity < 1e-8 * (1.0 + np.abs(data.q).max()) and violation < 1e-9
        signs = _bound_sign_violation(data, ours.x, ours.y)
        assert signs < 1e-9 * (1.0 + np.abs(data.q).max())
    assert active_seen > 0
    backend = CondensedBackend()
    ours = solve_pullup(problem, solver=backend, fly_out=False, strategy="dive-then-climb")
    assert backend.condensed_solves > 0 and backend.setups == 0 and backend.fallbacks == 0
    assert abs(ours.cost - r.cost) <= 1e-9 * r.cost


def test_an_infeasible_request_is_called_so_as_with_osqp():
    # a 40 cc/s pump cannot change the net buoyancy in 30 s: the hard QPs have no solution, the
    # active set declines them, and the elastic QPs decide
    problem = report_problem(pump_max=U_from_pump_rate_ccps(40.0), N=40)
    backend, osqp = CondensedBackend(), OSQPBackend()
    r = solve_pullup(problem, solver=backend, fly_out=False, strategy="dive-then-climb")
    ref = solve_pullup(problem, solver=osqp, fly_out=False, strategy="dive-then-climb")
    assert r.status == ref.status == "infeasible"
    assert r.violation is not None and ref.violation is not None
    assert abs(r.cost - ref.cost) <= 1e-8 * ref.cost


@pytest.mark.parametrize("alpha_max_deg, binds", [(6.0, False), (4.5, True)])
def test_a_binding_state_bound_goes_to_osqp(alpha_max_deg, binds):
    # the rigid body's alpha peaks at 5.16 deg unbounded: a 6 deg bound never binds, and the
    # condensed method solves every QP; at 4.5 deg it binds, and OSQP takes those QPs
    from glidermpc.glider.rigid_pullup import rigid_body_problem

    bound = math.radians(alpha_max_deg)
    problem = rigid_body_problem(N=30, alpha_max=bound)
    backend, osqp = CondensedBackend(), OSQPBackend()
    r = solve_pullup(problem, solver=backend, fly_out=False)
    ref = solve_pullup(problem, solver=osqp, fly_out=False)
    assert r.status == ref.status == "converged"
    assert abs(r.cost - ref.cost) <= 1e-8 * abs(ref.cost)
    assert float(np.abs(r.X[:, 1]).max()) <= bound * (1 + 1e-9)
    if binds:
        assert backend.setups >= 1 and float(np.abs(r.X[:, 1]).max()) >= bound * (1 - 1e-6)
    else:
        assert backend.setups == 0 and backend.condensed_solves > 0


def test_the_one_shot_pullup_runs_without_scipy():
    code = ("import sys; from glidermpc.cli import main; code = main(['pullup', '--quiet']); "
            "print(code, sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'osqp', 'numba')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "0 []", out.stdout


def test_an_unreachable_fixed_state_is_retried_convexified_whole():
    # the pump held, yet the net buoyancy asked to change: no step meets the final Wt; the family's
    # QPs were convex only on the defects' null space, so one step is retried (a QP failure,
    # counted) and the elastic QPs then get the whole Hessian convex
    previous = kernels.use_compiled(False)
    try:
        problem = report_problem(N=40, speed_min=0.0).replace(fixed_controls={1: 0.0})
        backend = CondensedBackend()
        r = solve_pullup(problem, solver=backend, strategy="dive-then-climb", fly_out=False)
        ref = solve_pullup(problem, solver=OSQPBackend(), strategy="dive-then-climb", fly_out=False)
    finally:
        kernels.use_compiled(previous)
    assert r.status == ref.status == "infeasible"
    assert r.counters["qp_failures"] == 1 and backend.elastic_solves > 0 and backend.fallbacks == 0
    assert abs(r.cost - ref.cost) <= 1e-9 * ref.cost
