"""The banded interior-point QP method and the numpy fly-out: each against an independent method."""
import numpy as np
import pytest
import scipy.sparse as sp

from glidermpc.ocp.kernels import numba_available
from glidermpc.ocp.qp.assemble import QPData
from glidermpc.ocp.qp.backends import ClarabelBackend
from glidermpc.ocp.qp.ipm_backend import BandedIPMBackend

needs_numba = pytest.mark.skipif(not numba_available(), reason="the banded method is compiled with numba")


def _chain_qp(N=40, nx=3, nu=2, seed=0, bound=None, elastic=False):
    """A random trajectory QP: x_{k+1} = A_k x_k + B_k u_k + c_k, x_0 fixed, a convex stage cost
    coupling neighbours, and optional boxes. Rows: the defects, then one bound row per variable."""
    rng = np.random.default_rng(seed)
    nvar = (N + 1) * nx + N * nu
    xi = lambda k: k * nx + np.arange(nx)                         # noqa: E731
    ui = lambda k: (N + 1) * nx + k * nu + np.arange(nu)          # noqa: E731
    rows, cols, vals = [], [], []
    for k in range(N):
        A = np.eye(nx) + 0.1 * rng.standard_normal((nx, nx))
        B = 0.3 * rng.standard_normal((nx, nu))
        for blk, idx in ((A, xi(k)), (B, ui(k)), (-np.eye(nx), xi(k + 1))):
            r, c = np.nonzero(np.ones_like(blk))
            rows += list(k * nx + r)
            cols += list(idx[c])
            vals += list(blk[r, c])
    J = sp.csc_matrix((vals, (rows, cols)), shape=(N * nx, nvar))
    b = 0.1 * rng.standard_normal(N * nx)
    H = sp.lil_matrix((nvar, nvar))
    for k in range(N):
        idx = np.concatenate([xi(k), ui(k), xi(k + 1)])
        M = rng.standard_normal((idx.size, idx.size))
        H[np.ix_(idx, idx)] += 0.05 * M @ M.T
    H = (H + sp.eye(nvar) * 1e-2).tocsc()
    q = rng.standard_normal(nvar)
    lo, hi = np.full(nvar, -np.inf), np.full(nvar, np.inf)
    lo[xi(0)] = hi[xi(0)] = 0.0
    if bound is not None:
        lo[(N + 1) * nx:], hi[(N + 1) * nx:] = -bound, bound
    m = N * nx
    if not elastic:
        A = sp.vstack([J, sp.eye(nvar)], format="csc")
        return QPData(sp.triu(H, format="csc"), q, A, np.concatenate([b, lo]), np.concatenate([b, hi]), m)
    w = 50.0
    Pfull = sp.block_diag([H, sp.csc_matrix((2 * m, 2 * m))], format="csc")
    Afull = sp.vstack([sp.hstack([J, -sp.eye(m), sp.eye(m)]), sp.eye(nvar + 2 * m)], format="csc")
    l = np.concatenate([b, lo, np.zeros(2 * m)])
    u = np.concatenate([b, hi, np.full(2 * m, np.inf)])
    return QPData(sp.triu(Pfull, format="csc"), np.concatenate([q, np.full(2 * m, w)]), Afull, l, u, m, m)


def _kkt_residual(data, x, y):
    """Largest violation of the QP's optimality conditions (OSQP's sign convention for y)."""
    P = data.P + sp.triu(data.P, 1).T
    stationarity = P @ x + data.q + data.A.T @ y
    Ax = data.A @ x
    primal = np.maximum(np.maximum(data.l - Ax, Ax - data.u), 0.0)
    # y > 0 only on an active upper side, y < 0 only on an active lower side
    gap_u = np.maximum(y, 0) * np.where(np.isfinite(data.u), data.u - Ax, 0.0)
    gap_l = np.maximum(-y, 0) * np.where(np.isfinite(data.l), Ax - data.l, 0.0)
    return max(np.abs(stationarity).max(), primal.max(), np.abs(gap_u).max(), np.abs(gap_l).max())


def _objective(data, x):
    P = data.P + sp.triu(data.P, 1).T
    return 0.5 * x @ (P @ x) + data.q @ x


@needs_numba
@pytest.mark.parametrize("bound", [None, 0.3, 0.05])
def test_banded_ipm_matches_clarabel_on_trajectory_qps(bound):
    data = _chain_qp(bound=bound, seed=3)
    ipm = BandedIPMBackend()
    sol = ipm.solve(data)
    ref = ClarabelBackend().solve(data)
    assert sol.ok and ref.ok and not sol.fallback
    assert ipm._structure(data)[0].bandwidth < 30                 # the band is what makes it cheap
    assert abs(_objective(data, sol.x) - _objective(data, ref.x)) < 1e-8 * (1 + abs(_objective(data, ref.x)))
    assert _kkt_residual(data, sol.x, sol.y) < 1e-7
    assert np.abs(sol.x - ref.x).max() < 1e-4
    if bound is not None and bound < 0.1:
        assert np.any(np.isclose(np.abs(sol.x[-40:]), bound, atol=1e-8))    # bounds are active


@needs_numba
def test_banded_ipm_elastic_qp_keeps_the_band_and_matches_clarabel():
    """Virtual controls (one equality entry each, no curvature) are eliminated, not banded."""
    data = _chain_qp(bound=0.01, seed=5, elastic=True)
    ipm = BandedIPMBackend()
    kkt = ipm._structure(data)[0]
    assert np.count_nonzero(kkt.single >= 0) == 2 * data.n_eq and kkt.bandwidth < 30
    sol = ipm._elastic(data)
    ref = ClarabelBackend().solve(data)
    assert sol.ok and ref.ok
    assert abs(_objective(data, sol.x) - _objective(data, ref.x)) < 1e-7 * (1 + abs(_objective(data, ref.x)))
    nz = data.P.shape[0] - 2 * data.n_eq
    assert np.abs(sol.x[nz:]).max() > 1e-3          # the tight bounds need the virtual controls


@needs_numba
def test_banded_ipm_reports_an_infeasible_hard_qp_and_the_elastic_one_decides():
    data = _chain_qp(bound=0.01, seed=5, elastic=True)
    ipm = BandedIPMBackend()
    sol = ipm.solve(data)                     # hard first: it stalls, the elastic QP answers
    assert sol.ok and ipm.elastic_solves == 1 and ipm.fallbacks == 0
    ref = ClarabelBackend().solve(data)
    assert abs(_objective(data, sol.x) - _objective(data, ref.x)) < 1e-7 * (1 + abs(_objective(data, ref.x)))


@needs_numba
def test_scp_with_the_banded_method_reaches_the_osqp_optimum():
    from glidermpc import report_problem, solve_pullup

    problem = report_problem()
    a, b = solve_pullup(problem, solver="ipm"), solve_pullup(problem, solver="osqp")
    assert a.status == b.status == "converged"
    assert abs(a.cost - b.cost) < 1e-10 * b.cost
    assert np.abs(a.X - b.X).max() < 1e-7


def _numpy_flyout(result, model, guess_noise=0.0, seed=0):
    from glidermpc.ocp.parallel_flyout import fly_intervals

    n = model.n_x
    extra = n - result.X.shape[1]
    x0 = np.concatenate([result.X[0], np.zeros(extra)])
    Y = np.concatenate([result.X, np.zeros((result.X.shape[0], extra))], axis=1)
    Y = Y + guess_noise * np.random.default_rng(seed).standard_normal(Y.shape) * np.maximum(np.abs(Y), 1e-3)
    return fly_intervals(model, result.t, result.U, result.control_interpolation == "foh", x0, Y)


@pytest.mark.parametrize("hold", ["foh", "zoh"])
def test_numpy_flyout_agrees_with_solve_ivp_and_ignores_the_transcription(hold):
    """All intervals at once, chained by Newton, against scipy's DOP853 interval by interval; a
    first guess 1% off everywhere converges to the same fly-out (it only seeds the Newton)."""
    from glidermpc import report_problem, solve_pullup
    from glidermpc.glider.models.depth import WithPosition
    from glidermpc.ocp.result import _interval_controls, fly_out
    from glidermpc.ocp.shooting import MultipleShooting

    result = solve_pullup(report_problem(N=40), transcription=MultipleShooting(hold))
    for model in (result.model, WithPosition(result.model)):
        X, nfev = _numpy_flyout(result, model)
        x0 = np.concatenate([result.X[0], np.zeros(model.n_x - result.X.shape[1])])
        ref, _ = fly_out(model, result.t, x0, _interval_controls(result))
        scale = np.maximum(np.abs(ref).max(axis=0), 1.0)
        assert np.abs(X - ref).max(axis=0) / scale == pytest.approx(0, abs=1e-9)
        X_far, _ = _numpy_flyout(result, model, guess_noise=1e-2)
        assert np.abs(X_far - ref).max(axis=0) / scale == pytest.approx(0, abs=1e-9)
        assert nfev > 0


def test_numpy_flyout_marks_a_failed_interval():
    """A state that leaves the model's domain (no finite rates) ends the flight with NaN."""
    from glidermpc.ocp.model import Model
    from glidermpc.ocp.parallel_flyout import fly_intervals

    class Blowup(Model):
        state_names, state_units = ("x",), ("m",)
        control_names, control_units = ("u",), ("1",)
        x_scale, u_scale = np.ones(1), np.ones(1)

        def _evaluate(self, x, u, jacobians):
            with np.errstate(invalid="ignore", over="ignore"):
                return np.where(x > 5.0, np.nan, x ** 2), None, None

    t = np.linspace(0.0, 1.0, 11)
    U = np.zeros((11, 1))
    X, _ = fly_intervals(Blowup(), t, U, True, np.array([1.5]), np.full((11, 1), 1.5))
    assert np.isnan(X[-1, 0]) and np.isfinite(X[1, 0])
