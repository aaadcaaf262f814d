"""Compiled integrators of the engine (numba), used where a model offers compiled kernels.

A model that has them returns ``(rhs, jac, params)`` from :meth:`Model.kernels
<glidermpc.ocp.model.Model.kernels>`: ``rhs(x, u, p, f)`` writes f(x, u) of one point into
``f``; ``jac(x, u, p, f, A, B)`` also writes df/dx and df/du (see :data:`RHS_SIGNATURE`,
:data:`JAC_SIGNATURE`). The integrators here take them as first-class functions of a fixed
signature, so that numba's on-disk cache keeps one compiled integrator for every model.

numba is optional (the ``fast`` extra). Nothing here imports it before a kernel is first
asked for, so ``import glidermpc`` and the command line start as fast without it; with
``GLIDERMPC_NO_NUMBA=1`` in the environment, or without numba, :func:`numba_available` is
False and the engine runs its numpy paths.
"""
from __future__ import annotations

import os

import numpy as np

from glidermpc.ocp.layout import controls_at_nodes

__all__ = ["numba_available", "use_compiled", "jit", "RHS_SIGNATURE", "JAC_SIGNATURE", "rk4_compiled", "dopri5_nodes",
           "DOPRI5_B"]

_NUMBA = None


def use_compiled(allowed):
    """Allow (True) or forbid (False) the compiled kernels from now on; returns the previous
    setting, which can be given back to restore it.

    numba costs about a second to import and to load its cache, which pays back over a
    closed loop or a campaign, not over one pull-up solve of a tenth of a second: the command
    line's one-shot commands forbid it while they run.
    """
    global _NUMBA
    previous = _NUMBA
    _NUMBA = False if allowed is False else None        # None: found out again on next use
    return previous


def numba_available() -> bool:
    """Whether numba can be used (installed, and not switched off by ``GLIDERMPC_NO_NUMBA``)."""
    global _NUMBA
    if _NUMBA is None:
        if os.environ.get("GLIDERMPC_NO_NUMBA", "") not in ("", "0"):
            _NUMBA = False
        else:
            try:
                import numba  # noqa: F401
                _NUMBA = True
            except ImportError:
                _NUMBA = False
    return _NUMBA


class _Signatures:
    """The kernels' numba signatures, built on first access (they need numba's types)."""

    def __getattr__(self, name):
        from numba import types

        v1, v2 = types.float64[::1], types.float64[:, ::1]
        sigs = {"rhs": types.void(v1, v1, v1, v1), "jac": types.void(v1, v1, v1, v1, v2, v2)}
        if name not in sigs:
            raise AttributeError(name)
        return sigs[name]


_SIG = _Signatures()
#: Name of the signature of a right-hand-side kernel ``rhs(x, u, p, f) -> None``.
RHS_SIGNATURE = "rhs"
#: Name of the signature of a Jacobian kernel ``jac(x, u, p, f, A, B) -> None``.
JAC_SIGNATURE = "jac"


def jit(func, signature):
    """``func`` compiled by numba for a kernel signature (``"rhs"`` or ``"jac"``), cached on disk.

    Returned as a bare function address (numba's wrapper-address protocol): handed to the
    integrators as a dispatcher it would be looked up again on every call (about 0.5 ms).
    Call the compiled function itself from Python as ``kernel.dispatcher``.
    """
    import numba
    from numba.core.types import WrapperAddressProtocol

    sig = getattr(_SIG, signature)
    dispatcher = numba.njit(sig, cache=True)(func)

    class Kernel(WrapperAddressProtocol):
        def __init__(self):
            cres = dispatcher.get_compile_result(sig)
            self._address = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)
            self.dispatcher = dispatcher

        def __wrapper_address__(self):
            return self._address

        def signature(self):
            return sig

    return Kernel()


# -- RK4 over many intervals, with sensitivities ------------------------------------------------
def _rk4_sens(jac, p, x0, u0, u1, h, substeps, foh, x_out, S_out):
    """RK4 of every interval and the exact derivative of the RK4 map (the numpy
    :func:`~glidermpc.ocp.integrate.rk4_interval`, point by point)."""
    n, nx = x0.shape
    nu = u0.shape[1]
    ncol = S_out.shape[2]
    f = np.empty(nx)
    A = np.empty((nx, nx))
    B = np.empty((nx, nu))
    xs = np.empty(nx)
    xj = np.empty(nx)
    uj = np.empty(nu)
    acc = np.empty(nx)
    kp = np.empty(nx)
    S = np.empty((nx, ncol))
    Sj = np.empty((nx, ncol))
    accS = np.empty((nx, ncol))
    dk = np.empty((nx, ncol))
    stage_c = (0.0, 0.5, 0.5, 1.0)
    weights = (1.0, 2.0, 2.0, 1.0)
    for k in range(n):
        dt = h[k] / substeps
        for i in range(nx):
            xs[i] = x0[k, i]
        S[:, :] = 0.0
        for i in range(nx):
            S[i, i] = 1.0
        for s in range(substeps):
            acc[:] = 0.0
            accS[:, :] = 0.0
            for j in range(4):
                c = stage_c[j]
                if j == 0:
                    xj[:] = xs
                    Sj[:, :] = S
                else:
                    a = dt * c
                    for i in range(nx):
                        xj[i] = xs[i] + a * kp[i]
                    for i in range(nx):
                        for m in range(ncol):
                            Sj[i, m] = S[i, m] + a * dk[i, m]
                sigma = (s + c) / substeps
                for m in range(nu):
                    uj[m] = (1.0 - sigma) * u0[k, m] + sigma * u1[k, m] if foh else u0[k, m]
                jac(xj, uj, p, f, A, B)
                for i in range(nx):
                    for m in range(ncol):
                        v = 0.0
                        for l in range(nx):
                            v += A[i, l] * Sj[l, m]
                        dk[i, m] = v
                    for m in range(nu):
                        if foh:
                            dk[i, nx + m] += (1.0 - sigma) * B[i, m]
                            dk[i, nx + nu + m] += sigma * B[i, m]
                        else:
                            dk[i, nx + m] += B[i, m]
                w = weights[j]
                for i in range(nx):
                    acc[i] += w * f[i]
                    kp[i] = f[i]
                    for m in range(ncol):
                        accS[i, m] += w * dk[i, m]
            g = dt / 6.0
            for i in range(nx):
                xs[i] += g * acc[i]
                for m in range(ncol):
                    S[i, m] += g * accS[i, m]
        for i in range(nx):
            x_out[k, i] = xs[i]
            for m in range(ncol):
                S_out[k, i, m] = S[i, m]


def _rk4_plain(rhs, p, x0, u0, u1, h, substeps, foh, x_out):
    """RK4 of every interval, without sensitivities."""
    n, nx = x0.shape
    nu = u0.shape[1]
    f = np.empty(nx)
    xs = np.empty(nx)
    xj = np.empty(nx)
    uj = np.empty(nu)
    acc = np.empty(nx)
    stage_c = (0.0, 0.5, 0.5, 1.0)
    weights = (1.0, 2.0, 2.0, 1.0)
    for k in range(n):
        dt = h[k] / substeps
        for i in range(nx):
            xs[i] = x0[k, i]
        for s in range(substeps):
            acc[:] = 0.0
            for j in range(4):
                c = stage_c[j]
                if j == 0:
                    xj[:] = xs
                else:
                    for i in range(nx):
                        xj[i] = xs[i] + dt * c * f[i]
                sigma = (s + c) / substeps
                for m in range(nu):
                    uj[m] = (1.0 - sigma) * u0[k, m] + sigma * u1[k, m] if foh else u0[k, m]
                rhs(xj, uj, p, f)
                for i in range(nx):
                    acc[i] += weights[j] * f[i]
            for i in range(nx):
                xs[i] += dt / 6.0 * acc[i]
        for i in range(nx):
            x_out[k, i] = xs[i]


# -- Dormand-Prince 5(4), adaptive, node to node -------------------------------------------------
#: Weights of the fifth-order solution of Dormand and Prince's RK5(4)7M (stages 1..7).
DOPRI5_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = np.zeros((7, 7))
_A[1, :1] = [1 / 5]
_A[2, :2] = [3 / 40, 9 / 40]
_A[3, :3] = [44 / 45, -56 / 15, 32 / 9]
_A[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
_A[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
_A[6, :6] = DOPRI5_B[:6]
#: Fifth- minus fourth-order weights: the local error estimate.
_E = DOPRI5_B - np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
#: Step-size controller: safety factor, and the limits of one change of the step [-].
_SAFETY, _FAC_MIN, _FAC_MAX = 0.9, 0.2, 10.0


def _dopri5(rhs, p, a_tab, c_tab, e_tab, t, U, foh, x0, rtol, atol, X, st_t, st_x, st_k, st_h):
    """Integrate node to node, never stepping across a node (where the control has a kink).

    The step size carries over from one interval to the next. Every accepted step's first six
    stage states go to ``st_x`` (times ``st_t``, length ``st_h``, interval ``st_k``), so that
    states appended to the model can be integrated afterwards with the same steps. Returns
    ``(steps, nfev, status)``: status 0 done, -1 out of room for steps, -2 step too small or
    not finite.
    """
    N = t.size - 1
    nx = x0.size
    nu = U.shape[1]
    cap = st_h.size
    K = np.empty((7, nx))
    y = x0.copy()
    yn = np.empty(nx)
    ys = np.empty(nx)
    u = np.empty(nu)
    f = np.empty(nx)
    for i in range(nx):
        X[0, i] = y[i]
    span = t[N] - t[0]
    hstep = 1e-3 * span / N
    steps = 0
    nfev = 0
    for iv in range(N):
        ta = t[iv]
        tb = t[iv + 1]
        hint = tb - ta
        tt = ta
        for m in range(nu):
            u[m] = U[iv, m]
        rhs(y, u, p, f)
        nfev += 1
        K[0, :] = f
        while tt < tb:
            last = tt + hstep >= tb - 1e-13 * hint
            hs = tb - tt if last else hstep
            for j in range(1, 7):
                for i in range(nx):
                    v = y[i]
                    for l in range(j):
                        v += hs * a_tab[j, l] * K[l, i]
                    ys[i] = v
                s = (tt + c_tab[j] * hs - ta) / hint
                for m in range(nu):
                    u[m] = U[iv, m] + s * (U[iv + 1, m] - U[iv, m]) if foh else U[iv, m]
                rhs(ys, u, p, f)
                K[j, :] = f
                if j == 6:
                    yn[:] = ys
            nfev += 6
            err = 0.0
            finite = True
            for i in range(nx):
                e = 0.0
                for j in range(7):
                    e += e_tab[j] * K[j, i]
                sc = atol + rtol * max(abs(y[i]), abs(yn[i]))
                r = hs * e / sc
                err += r * r
                if not np.isfinite(yn[i]):
                    finite = False
            err = np.sqrt(err / nx)
            if not finite or not np.isfinite(err):
                return steps, nfev, -2
            if err <= 1.0:
                if steps >= cap:
                    return steps, nfev, -1
                for j in range(6):
                    st_t[steps, j] = tt + c_tab[j] * hs
                    for i in range(nx):
                        v = y[i]
                        for l in range(j):
                            v += hs * a_tab[j, l] * K[l, i]
                        st_x[steps, j, i] = v
                st_h[steps] = hs
                st_k[steps] = iv
                steps += 1
                fac = _FAC_MAX if err == 0.0 else min(_FAC_MAX, max(_FAC_MIN, _SAFETY * err ** -0.2))
                if last and hs < hstep:
                    hstep = max(hstep, hs * fac)      # a step cut short at the node says little
                else:
                    hstep = hs * fac
                tt = tb if last else tt + hs
                y[:] = yn
                K[0, :] = K[6, :]
            else:
                hstep = hs * max(_FAC_MIN, _SAFETY * err ** -0.2)
                if hstep < 1e-12 * hint:
                    return steps, nfev, -2
        for i in range(nx):
            X[iv + 1, i] = y[i]
    return steps, nfev, 0


def _lagrangian_hessians(jac, p, x, u, lam, step, H):
    """Central differences of the Jacobians of lam' f at every node (the numpy
    :func:`~glidermpc.ocp.model.lagrangian_hessians`, node by node)."""
    N, nx = x.shape
    nu = u.shape[1]
    n = nx + nu
    f = np.empty(nx)
    A = np.empty((nx, nx))
    B = np.empty((nx, nu))
    xp = np.empty(nx)
    up = np.empty(nu)
    g = np.empty((2, n))
    for k in range(N):
        for j in range(n):
            for side in range(2):
                sgn = 1.0 if side == 0 else -1.0
                xp[:] = x[k]
                up[:] = u[k]
                if j < nx:
                    xp[j] += sgn * step[j]
                else:
                    up[j - nx] += sgn * step[j]
                jac(xp, up, p, f, A, B)
                for c in range(n):
                    v = 0.0
                    for i in range(nx):
                        v += lam[k, i] * (A[i, c] if c < nx else B[i, c - nx])
                    g[side, c] = v
            for c in range(n):
                H[k, j, c] = (g[0, c] - g[1, c]) / (2.0 * step[j])
        for a in range(n):
            for b in range(a + 1, n):
                m = 0.5 * (H[k, a, b] + H[k, b, a])
                H[k, a, b] = m
                H[k, b, a] = m


def lagrangian_hessians_compiled(kernels, x, u, lam, step):
    """:func:`~glidermpc.ocp.model.lagrangian_hessians` on a model's compiled Jacobian kernel."""
    _, jac, p = kernels
    x = np.ascontiguousarray(x, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    H = np.empty((x.shape[0], x.shape[1] + u.shape[1], x.shape[1] + u.shape[1]))
    _compiled("hessians")(jac, p, x, u, np.ascontiguousarray(lam, dtype=float),
                          np.ascontiguousarray(step, dtype=float), H)
    return H


_COMPILED = {}


def _compiled(name):
    """The named integrator, compiled on first use (numba's cache makes it a load later)."""
    if name not in _COMPILED:
        import numba
        from numba import types

        v1, v2, v3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
        rhs, jac = types.FunctionType(_SIG.rhs), types.FunctionType(_SIG.jac)
        i64, b1 = types.int64, types.boolean
        if name == "rk4_sens":
            sig = types.void(jac, v1, v2, v2, v2, v1, i64, b1, v2, v3)
            fn = _rk4_sens
        elif name == "hessians":
            sig = types.void(jac, v1, v2, v2, v2, v1, v3)
            fn = _lagrangian_hessians
        elif name == "rk4":
            sig = types.void(rhs, v1, v2, v2, v2, v1, i64, b1, v2)
            fn = _rk4_plain
        else:
            sig = types.UniTuple(i64, 3)(rhs, v1, v2, v1, v1, v1, v2, b1, v1, types.float64, types.float64,
                                         v2, v2, v3, types.int64[::1], v1)
            fn = _dopri5
        _COMPILED[name] = numba.njit(sig, cache=True)(fn)
    return _COMPILED[name]


def rk4_compiled(kernels, x0, u0, u1, h, substeps, foh, sensitivities):
    """:func:`~glidermpc.ocp.integrate.rk4_interval` on a model's compiled kernels.

    Parameters
    ----------
    kernels : tuple
        ``(rhs, jac, params)`` from :meth:`Model.kernels`.
    x0, u0, u1, h, substeps, foh, sensitivities
        As for :func:`~glidermpc.ocp.integrate.rk4_interval`, which also gives the returns.
    """
    rhs, jac, p = kernels
    x0 = np.ascontiguousarray(x0, dtype=float)
    u0 = np.ascontiguousarray(u0, dtype=float)
    u1 = u0 if (u1 is None or not foh) else np.ascontiguousarray(u1, dtype=float)
    h = np.ascontiguousarray(h, dtype=float)
    n, nx = x0.shape
    nu = u0.shape[1]
    x1 = np.empty((n, nx))
    if not sensitivities:
        _compiled("rk4")(rhs, p, x0, u0, u1, h, int(substeps), bool(foh), x1)
        return x1, None, None, None
    ncol = nx + (2 * nu if foh else nu)
    S = np.empty((n, nx, ncol))
    _compiled("rk4_sens")(jac, p, x0, u0, u1, h, int(substeps), bool(foh), x1, S)
    if foh:
        return x1, S[:, :, :nx], S[:, :, nx:nx + nu], S[:, :, nx + nu:]
    return x1, S[:, :, :nx], S[:, :, nx:], None


def dopri5_nodes(kernels, t, U, foh, x0, rtol, atol):
    """Fly the held controls from ``x0`` with an adaptive Dormand-Prince 5(4), node to node.

    Parameters
    ----------
    kernels : tuple
        ``(rhs, jac, params)`` of the model.
    t : ndarray
        Node times [s], increasing.
    U : ndarray
        Control nodes: ``len(t)`` of them for ``foh`` (linear between nodes), ``len(t) - 1``
        for a zero-order hold.
    foh : bool
        First-order hold.
    x0 : ndarray
        Initial state.
    rtol, atol : float
        Tolerances of the local error per step (relative, and absolute in the state's units).

    Returns
    -------
    tuple
        ``(X, nfev, stages)``: the states at the nodes (NaN from a failure on), the count of
        right-hand-side evaluations, and ``(t, x, h, interval)`` of the accepted steps' first
        six stages (see :func:`_dopri5`).
    """
    rhs, _, p = kernels
    t = np.ascontiguousarray(t, dtype=float)
    U = np.ascontiguousarray(U, dtype=float)
    if not foh:
        U = np.ascontiguousarray(controls_at_nodes(U, U.shape[0] + 1))  # never read: room for the formula
    x0 = np.ascontiguousarray(x0, dtype=float)
    nx = x0.size
    cap = 64 * (t.size - 1) + 1024
    while True:
        X = np.full((t.size, nx), np.nan)
        st_t, st_x = np.empty((cap, 6)), np.empty((cap, 6, nx))
        st_k, st_h = np.empty(cap, np.int64), np.empty(cap)
        steps, nfev, status = _compiled("dopri5")(rhs, p, _A, _C, _E, t, U, bool(foh), x0, float(rtol),
                                                  float(atol), X, st_t, st_x, st_k, st_h)
        if status != -1 or cap > 1 << 24:
            break
        cap *= 8
    if status != 0:
        last = np.flatnonzero(np.isfinite(X[:, 0]))
        X[(last[-1] + 1 if last.size else 0):] = np.nan
    return X, int(nfev), (st_t[:steps], st_x[:steps], st_h[:steps], st_k[:steps])
