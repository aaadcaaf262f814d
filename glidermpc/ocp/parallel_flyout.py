"""The fly-out on numpy alone: every interval integrated at once, then chained by Newton.

Flying a schedule from x0 is a chain of interval maps, x_{k+1} = Phi_k(x_k), each an adaptive
Dormand-Prince 5(4) integration of the held controls over one interval. A sequential
integration calls the right-hand side point by point, and in numpy that costs a Python call per
stage. Here all intervals are integrated together, each with its own adaptive steps, in batched
right-hand-side calls, from a set of start states Y_k; the same batch carries finite-difference
perturbations of each start, which give the maps' sensitivities S_k. The chain is then solved as
a Newton (parareal) iteration:

    x_0 = x0,   x_{k+1} = Phi_k(Y_k) + S_k (x_k - Y_k)

(a log-depth scan of affine maps, with no loop over the intervals), and the intervals are flown
again from the corrected starts until the starts move by less than the integrator's tolerance.
The transcription's node states are only the first Y: the answer is the fly-out from x0 to the
tolerance, whatever the transcription got wrong; a transcription that is right to 1e-8 makes the
linear chain exact to about 1e-16 on the first pass, and a second pass confirms it.
"""
from __future__ import annotations

import numpy as np

from glidermpc.ocp.kernels import _A as DP_A, _C as DP_C, _E as DP_E, DOPRI5_B as DP_B
from glidermpc.ocp.layout import controls_at_nodes
from glidermpc.ocp.scan import affine_scan

__all__ = ["fly_intervals"]

#: Relative size of the finite-difference perturbations of the start states (of each state's
#: typical magnitude): the sensitivities are then good to about 1e-7, which makes each Newton
#: pass contract the chain's error by that factor.
PERTURBATION = 1e-7
#: Newton passes before the fly-out gives up (two suffice for a converged transcription).
MAX_PASSES = 8
#: Largest count of adaptive steps in one interval before that interval is declared failed.
MAX_STEPS = 100_000


def _interval_maps(model, t, U, foh, Y, scale, rtol, atol):
    """Phi_k(Y_k) and S_k = dPhi_k/dx for every interval k, integrated together.

    Returns ``(end, S, nfev, ok)``: the end states ``(N, n)``, the sensitivities ``(N, n, n)``,
    the count of right-hand-side evaluations of the nominal trajectories, and a mask of the
    intervals that finished with finite states.
    """
    N, n = Y.shape
    H = np.diff(t)
    delta = PERTURBATION * scale
    # batch layout: interval k, copy j (0 nominal, 1..n perturbed in state j-1)
    x = np.repeat(Y[:, None, :], n + 1, axis=1)
    x[:, 1:, :] += np.diag(delta)[None, :, :]
    tau = np.zeros(N)
    h = np.minimum(H, H * rtol ** 0.2 * 20.0)
    done = np.zeros(N, bool)
    ok = np.ones(N, bool)
    steps = np.zeros(N, np.int64)
    nfev = 0
    u0 = U[:N]
    du = (U[1:] - U[:-1]) if foh else np.zeros_like(u0)
    m = U.shape[1]
    k_stage = np.empty((7, N, n + 1, n))
    while not np.all(done):
        act = np.flatnonzero(~done)
        ha = h[act]
        xa = x[act]
        ks = k_stage[:, :act.size]
        for s in range(7):
            xs = xa + np.einsum("j,jkcn->kcn", DP_A[s, :s], ks[:s]) * ha[:, None, None] if s else xa
            frac = (tau[act] + DP_C[s] * ha) / H[act]
            us = u0[act] + frac[:, None] * du[act]
            f = model.evaluate(xs.reshape(-1, n), np.repeat(us, n + 1, axis=0).reshape(-1, m), False)[0]
            ks[s] = f.reshape(act.size, n + 1, n)
        nfev += 7 * act.size
        x_new = xa + ha[:, None, None] * np.einsum("j,jkcn->kcn", DP_B, ks)
        err_vec = ha[:, None] * np.einsum("j,jkn->kn", DP_E, ks[:, :, 0, :])
        size = atol + rtol * np.maximum(np.abs(xa[:, 0, :]), np.abs(x_new[:, 0, :]))
        err = np.sqrt(np.mean((err_vec / size) ** 2, axis=1))
        finite = np.all(np.isfinite(x_new.reshape(act.size, -1)), axis=1) & np.isfinite(err)
        accept = finite & (err <= 1.0)
        acc = act[accept]
        x[acc] = x_new[accept]
        tau[acc] += ha[accept]
        steps[act] += 1
        with np.errstate(divide="ignore"):
            factor = np.where(err > 0, 0.9 * err ** -0.2, 5.0)
        factor = np.clip(np.where(finite, factor, 0.2), 0.2, 5.0)
        factor[~accept] = np.minimum(factor[~accept], 1.0)      # a rejected step only shrinks
        remaining = H[act] - tau[act]
        h[act] = np.minimum(ha * factor, remaining)
        finished = remaining <= 1e-14 * H[act]
        failed = (~finite & (ha < 1e-12 * H[act])) | (steps[act] > MAX_STEPS)
        done[act[finished | failed]] = True
        ok[act[failed]] = False
    end = x[:, 0, :]
    S = ((x[:, 1:, :] - end[:, None, :]) / delta[None, :, None]).transpose(0, 2, 1)
    return end, S, nfev, ok


def _chain(x0, end, S, Y):
    """x_{k+1} = end_k + S_k (x_k - Y_k) from x_0 = x0, by a log-depth scan of affine maps."""
    c = end - np.einsum("kij,kj->ki", S, Y)
    c[0] += S[0] @ x0
    return np.vstack([x0[None, :], affine_scan(S, c)])


def fly_intervals(model, t, U, foh, x0, Y, rtol=1e-10, atol=1e-12):
    """Fly held controls from ``x0``: the states at the nodes, and the right-hand-side count.

    Parameters
    ----------
    model : Model
        The dynamics (batched :meth:`~glidermpc.ocp.model.Model.evaluate`).
    t : ndarray
        Node times [s], increasing, ``N + 1`` of them.
    U : ndarray
        Controls: ``N + 1`` nodes with a first-order hold (linear between nodes), ``N`` values
        with a zero-order hold.
    foh : bool
        First-order hold.
    x0 : ndarray
        Initial state.
    Y : ndarray
        A first guess of the states at the nodes (the transcription's), shape ``(N + 1, n)``.
    rtol, atol : float
        Local error tolerances of the integrator (relative; absolute in each state's unit).

    Returns
    -------
    tuple
        ``(X, nfev)``, X NaN from the first interval that failed, or None if the Newton passes
        did not settle (the caller then integrates sequentially).
    """
    t = np.asarray(t, float)
    U = np.asarray(U, float)
    x0 = np.asarray(x0, float)
    N = t.size - 1
    if not foh:
        U = controls_at_nodes(U[:N], N + 1)
    scale = np.maximum(np.asarray(model.x_scale, float), np.abs(np.asarray(Y, float)).max(axis=0))
    starts = np.array(Y, float)[:N]
    starts[0] = x0
    total = 0
    for _ in range(MAX_PASSES):
        end, S, nfev, ok = _interval_maps(model, t, U, foh, starts, scale, rtol, atol)
        total += nfev
        X = _chain(x0, end, S, starts)
        if not np.all(ok):
            X[int(np.argmin(ok)) + 1:] = np.nan
            return X, total
        moved = np.abs(X[:N] - starts) / (atol + rtol * np.abs(X[:N]))
        starts = X[:N].copy()
        if np.all(moved <= 1.0):
            return X, total
    return None
