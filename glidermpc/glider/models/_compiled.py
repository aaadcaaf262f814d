"""Compiled single-point kernels of the glider models (numba), for the engine's fast paths.

Imported only when a model's :meth:`~glidermpc.ocp.model.Model.kernels` is first asked for and
numba is installed: ``import glidermpc`` never pays for numba. Each kernel is the same algebra
as the model's numpy ``_evaluate`` (tests hold them to round-off), written for one point so that
the engine's compiled integrators can call it without allocating. The parameters travel as one
float array (see :func:`point_mass_params`, :func:`rigid_body_params`).
"""
from __future__ import annotations

import math

import numpy as np

from glidermpc.ocp.kernels import JAC_SIGNATURE, RHS_SIGNATURE, jit

__all__ = ["point_mass_params", "rigid_body_params", "point_mass_kernels", "rigid_body_kernels",
           "augmented_kernels", "shifted_kernels", "SHIFT_OFFSET"]

#: Where a shifted rigid body's parameters hold its state shift (6 entries) and then its Zcm
#: offset b_Z, after the rigid body's own constants.
SHIFT_OFFSET = 13


def point_mass_params(p) -> np.ndarray:
    """(k = rho S / 2m, CLa, CD0, K) of a :class:`~glidermpc.glider.params.GliderParams`."""
    return np.array([0.5 * p.rho * p.S / p.m, p.CLa, p.CD0, p.K])


def _point_mass_f(x, u, p, f):
    k, CLa, CD0, K = p[0], p[1], p[2], p[3]
    V, gam, Wt = x[0], x[1], x[2]
    CL = CLa * u[0]
    V2 = V * V
    Lt = CL * k * V2
    Dt = (CD0 + K * CL * CL) * k * V2
    f[0] = -Wt * math.sin(gam) - Dt
    f[1] = (Lt - Wt * math.cos(gam)) / V
    f[2] = u[1]


def _point_mass_jac(x, u, p, f, A, B):
    k, CLa, CD0, K = p[0], p[1], p[2], p[3]
    V, gam, Wt = x[0], x[1], x[2]
    CL = CLa * u[0]
    V2 = V * V
    Lt = CL * k * V2
    Dt = (CD0 + K * CL * CL) * k * V2
    sg, cg = math.sin(gam), math.cos(gam)
    f[0] = -Wt * sg - Dt
    f[1] = (Lt - Wt * cg) / V
    f[2] = u[1]
    A[:, :] = 0.0
    B[:, :] = 0.0
    A[0, 0] = -2.0 * Dt / V
    A[0, 1] = -Wt * cg
    A[0, 2] = -sg
    A[1, 0] = 2.0 * Lt / V2 - (Lt - Wt * cg) / V2
    A[1, 1] = Wt * sg / V
    A[1, 2] = -cg / V
    B[0, 0] = -2.0 * K * CLa * CL * k * V2
    B[1, 0] = CLa * k * V
    B[2, 1] = 1.0


def rigid_body_params(p) -> np.ndarray:
    """The rigid body's constants; the last entry is 1 for the printed pitch damping, else 0."""
    return np.array([p.m * p.g, 0.5 * p.rho * p.S, p.c, p.CLa, p.CD0, p.K, p.CMa, p.CMq, p.Iyy, p.Zcm,
                     p.mu, p.mw, 1.0 if p.pitch_damping == "printed" else 0.0])


def _rigid_body_f(x, u, p, f):
    mg, kq, c, CLa, CD0, K, CMa, CMq, Iyy, Zcm, mu, mw, printed = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12])
    V, a, th, q, W, X = x[0], x[1], x[2], x[3], x[4], x[5]
    r = mu / mw - mw / mu
    d = 1.0 / mu - 1.0 / mw
    V2 = V * V
    qS = kq * V2
    CL = CLa * a
    L = CL * qS
    D = (CD0 + K * CL * CL) * qS
    sa, ca, st, ct = math.sin(a), math.cos(a), math.sin(th), math.cos(th)
    sca = sa * ca
    P1 = ca * ca / mu + sa * sa / mw
    P2 = sca * d
    Q1 = (mw / mu) * sa * sa + (mu / mw) * ca * ca
    Q2 = sa * st / mu + ca * ct / mw
    Q3 = sa * sa / mu + ca * ca / mw
    Ma = CMa * qS * c
    Mq = CMq * qS * c if printed > 0.5 else CMq * kq * V * c * c / 2.0
    munk = (mw - mu) * V2 * sca
    f[0] = V * q * sca * r - W * ca * st / mu + W * sa * ct / mw - D * P1 + L * P2
    f[1] = q * Q1 + (W * Q2 + D * P2 - L * Q3) / V
    f[2] = q
    f[3] = (munk + Ma * a + Mq * q - mg * (X * ct + Zcm * st)) / Iyy
    f[4] = u[1]
    f[5] = u[0]


def _rigid_body_jac(x, u, p, f, A, B):
    mg, kq, c, CLa, CD0, K, CMa, CMq, Iyy, Zcm, mu, mw, printed = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12])
    V, a, th, q, W, X = x[0], x[1], x[2], x[3], x[4], x[5]
    r = mu / mw - mw / mu
    d = 1.0 / mu - 1.0 / mw
    V2 = V * V
    qS = kq * V2
    CL = CLa * a
    L = CL * qS
    D = (CD0 + K * CL * CL) * qS
    sa, ca, st, ct = math.sin(a), math.cos(a), math.sin(th), math.cos(th)
    sca = sa * ca
    P1 = ca * ca / mu + sa * sa / mw
    P2 = sca * d
    Q1 = (mw / mu) * sa * sa + (mu / mw) * ca * ca
    Q2 = sa * st / mu + ca * ct / mw
    Q3 = sa * sa / mu + ca * ca / mw
    Ma = CMa * qS * c
    if printed > 0.5:
        Mq = CMq * qS * c
        Mq_V = 2.0 * CMq * kq * V * c
    else:
        Mq = CMq * kq * V * c * c / 2.0
        Mq_V = CMq * kq * c * c / 2.0
    munk = (mw - mu) * V2 * sca
    f[0] = V * q * sca * r - W * ca * st / mu + W * sa * ct / mw - D * P1 + L * P2
    f[1] = q * Q1 + (W * Q2 + D * P2 - L * Q3) / V
    f[2] = q
    f[3] = (munk + Ma * a + Mq * q - mg * (X * ct + Zcm * st)) / Iyy
    f[4] = u[1]
    f[5] = u[0]
    A[:, :] = 0.0
    B[:, :] = 0.0
    L_a = CLa * qS
    D_a = 2.0 * K * CLa * CL * qS
    c2a = ca * ca - sa * sa
    dP1 = -2.0 * sca * d
    dP2 = c2a * d
    dQ1 = -2.0 * r * sca
    dQ2_a = ca * st / mu - sa * ct / mw
    dQ2_t = sa * ct / mu - ca * st / mw
    dQ3 = 2.0 * d * sca
    A[0, 0] = q * sca * r + (2.0 / V) * (L * P2 - D * P1)
    A[0, 1] = (V * q * r * c2a + W * sa * st / mu + W * ca * ct / mw
               - D_a * P1 - D * dP1 + L_a * P2 + L * dP2)
    A[0, 2] = -W * ca * ct / mu - W * sa * st / mw
    A[0, 3] = V * sca * r
    A[0, 4] = -ca * st / mu + sa * ct / mw
    A[1, 0] = (-W * Q2 + D * P2 - L * Q3) / V2
    A[1, 1] = q * dQ1 + (W * dQ2_a + D_a * P2 + D * dP2 - L_a * Q3 - L * dQ3) / V
    A[1, 2] = W * dQ2_t / V
    A[1, 3] = Q1
    A[1, 4] = Q2 / V
    A[2, 3] = 1.0
    A[3, 0] = (2.0 * (mw - mu) * V * sca + 2.0 * Ma * a / V + Mq_V * q) / Iyy
    A[3, 1] = ((mw - mu) * V2 * c2a + Ma) / Iyy
    A[3, 2] = -mg * (-X * st + Zcm * ct) / Iyy
    A[3, 3] = Mq / Iyy
    A[3, 5] = -mg * ct / Iyy
    B[4, 1] = 1.0
    B[5, 0] = 1.0


# compiled at the first call of the accessor below (numba's on-disk cache makes later
# processes load them instead)
_CACHE = {}


def _compiled(name, func, signature):
    if name not in _CACHE:
        _CACHE[name] = jit(func, signature)
    return _CACHE[name]


# the rigid body's one-point functions compiled plainly, for the kernels below to call (set, with
# the kernels' state helpers, by _callable_rigid_body before those are compiled: numba resolves
# them as globals)
_rb_f = None
_rb_jac = None


def _augmented_rigid_state(x, xm):
    """The rigid body's state the EKF's augmented one flies (W + b_W, Xcm + b_X + b_Z tan(theta);
    n_x 9, 10 or 11) into ``xm``; returns tan(theta)."""
    tan = math.tan(x[2])
    for i in range(6):
        xm[i] = x[i]
    xm[4] += x[8]
    if x.size > 9:
        xm[5] += x[9]
    if x.size > 10:
        xm[5] += x[10] * tan
    return tan


def _augmented_f(x, u, p, f):
    """The EKF's augmented rigid body (estimation.AugmentedGliderModel): the rigid body at its
    biased state, depth, and constant w and biases."""
    xm = np.empty(6)
    _augmented_rigid_state(x, xm)
    f6 = np.empty(6)
    _rb_f(xm, u, p, f6)
    for i in range(6):
        f[i] = f6[i]
    f[6] = -x[0] * math.sin(x[2] - x[1]) - x[7]
    for i in range(7, x.size):
        f[i] = 0.0


def _augmented_jac(x, u, p, f, A, B):
    nx = x.size
    xm = np.empty(6)
    tan = _augmented_rigid_state(x, xm)
    f6 = np.empty(6)
    A6 = np.empty((6, 6))
    B6 = np.empty((6, 2))
    _rb_jac(xm, u, p, f6, A6, B6)
    A[:, :] = 0.0
    B[:, :] = 0.0
    for i in range(6):
        f[i] = f6[i]
        for j in range(6):
            A[i, j] = A6[i, j]
        A[i, 8] = A6[i, 4]
        if nx > 9:
            A[i, 9] = A6[i, 5]
        if nx > 10:
            A[i, 10] = A6[i, 5] * tan
            A[i, 2] += A6[i, 5] * x[10] * (1.0 + tan * tan)
        for j in range(2):
            B[i, j] = B6[i, j]
    gam = x[2] - x[1]
    s, c = math.sin(gam), math.cos(gam)
    f[6] = -x[0] * s - x[7]
    for i in range(7, nx):
        f[i] = 0.0
    A[6, 0] = -s
    A[6, 1] = x[0] * c
    A[6, 2] = -x[0] * c
    A[6, 7] = -1.0


def _shifted_rigid_state(x, p, xe):
    """The rigid body's state at x + shift, b_Z flown as Xcm + b_Z tan(theta) (shift and b_Z
    follow the constants in p, see SHIFT_OFFSET), into ``xe``; returns tan(theta)."""
    for i in range(6):
        xe[i] = x[i] + p[13 + i]
    tan = math.tan(xe[2])
    xe[5] += p[19] * tan
    return tan


def _shifted_f(x, u, p, f):
    """The rigid body at its shifted state."""
    xe = np.empty(6)
    _shifted_rigid_state(x, p, xe)
    _rb_f(xe, u, p, f)


def _shifted_jac(x, u, p, f, A, B):
    xe = np.empty(6)
    tan = _shifted_rigid_state(x, p, xe)
    _rb_jac(xe, u, p, f, A, B)
    for i in range(6):
        A[i, 2] += A[i, 5] * p[19] * (1.0 + tan * tan)


def _callable_rigid_body():
    global _rb_f, _rb_jac, _augmented_rigid_state, _shifted_rigid_state
    if _rb_f is None:
        import numba

        jit_plain = numba.njit(cache=True)
        _rb_f, _rb_jac = jit_plain(_rigid_body_f), jit_plain(_rigid_body_jac)
        _augmented_rigid_state = jit_plain(_augmented_rigid_state)
        _shifted_rigid_state = jit_plain(_shifted_rigid_state)


def augmented_kernels():
    """``(rhs, jac)`` of the EKF's augmented rigid body, compiled; parameters as the rigid body's."""
    _callable_rigid_body()
    return (_compiled("aug_f", _augmented_f, RHS_SIGNATURE),
            _compiled("aug_jac", _augmented_jac, JAC_SIGNATURE))


def shifted_kernels():
    """``(rhs, jac)`` of the rigid body shifted in state and Zcm, compiled; parameters: the rigid
    body's, then the 6 shifts and b_Z."""
    _callable_rigid_body()
    return (_compiled("sh_f", _shifted_f, RHS_SIGNATURE),
            _compiled("sh_jac", _shifted_jac, JAC_SIGNATURE))


def point_mass_kernels():
    """``(rhs, jac)`` of the point mass, compiled (numba must be installed)."""
    return (_compiled("pm_f", _point_mass_f, RHS_SIGNATURE),
            _compiled("pm_jac", _point_mass_jac, JAC_SIGNATURE))


def rigid_body_kernels():
    """``(rhs, jac)`` of the rigid body, compiled (numba must be installed)."""
    return (_compiled("rb_f", _rigid_body_f, RHS_SIGNATURE),
            _compiled("rb_jac", _rigid_body_jac, JAC_SIGNATURE))
