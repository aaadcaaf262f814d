"""The glider models' right-hand sides as CasADi functions f(x, u), for the IPOPT peers.

Written from docs/model.md's equations (not generated from the engine's code), so that a peer
that agrees with the engine checks the engine's model too; :func:`check_dynamics` compares
the two at random points before a peer is trusted.
"""
import numpy as np

from glidermpc.glider.models import PointMassModel, RigidBodyModel


def point_mass_dynamics(params):
    """The 3-state point mass: x = (V, gamma, Wt), u = (alpha, dWt/dt)."""
    import casadi as ca

    p = params
    k = 0.5 * p.rho * p.S / p.m
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    CL = p.CLa * u[0]
    return ca.Function("f", [x, u], [ca.vertcat(-x[2] * ca.sin(x[1]) - (p.CD0 + p.K * CL ** 2) * k * x[0] ** 2,
                                                (CL * k * x[0] ** 2 - x[2] * ca.cos(x[1])) / x[0], u[1])])


def rigid_body_dynamics(params):
    """The rigid body with added mass: x = (V, alpha, theta, q, W, Xcm), u = (dXcm/dt, dW/dt)."""
    import casadi as ca

    p = params
    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", 2)
    V, a, th, q, W, Xcm = (x[i] for i in range(6))
    mu, mw = p.mu, p.mw
    qS = 0.5 * p.rho * p.S * V ** 2
    CL = p.CLa * a
    L = CL * qS
    D = (p.CD0 + p.K * CL ** 2) * qS
    sa, cs, st, ct = ca.sin(a), ca.cos(a), ca.sin(th), ca.cos(th)
    Ma = p.CMa * qS * p.c
    Mq = p.CMq * qS * p.c if p.pitch_damping == "printed" else p.CMq * qS * p.c * p.c / (2.0 * V)
    dV = (V * q * sa * cs * (mu / mw - mw / mu) - W / mu * cs * st + W / mw * sa * ct
          - D * (cs ** 2 / mu + sa ** 2 / mw) + L * sa * cs * (1 / mu - 1 / mw))
    da = (q * (mw / mu * sa ** 2 + mu / mw * cs ** 2) + W / V * (sa * st / mu + cs * ct / mw)
          + D / V * sa * cs * (1 / mu - 1 / mw) - L / V * (sa ** 2 / mu + cs ** 2 / mw))
    dq = ((mw - mu) * V ** 2 * sa * cs + Ma * a + Mq * q - p.m * p.g * (Xcm * ct + p.Zcm * st)) / p.Iyy
    return ca.Function("f", [x, u], [ca.vertcat(dV, da, q, dq, u[1], u[0])])


#: Each model class's CasADi right-hand side, and the half-open boxes its check samples
#: states (SI, rad) and controls from: over and beyond the pull-up's range.
DYNAMICS = {PointMassModel: (point_mass_dynamics,
                             (np.array([0.1, -0.8, -8.0]), np.array([1.2, 0.8, 8.0])),
                             (np.array([-0.3, -0.5]), np.array([0.3, 0.5]))),
            RigidBodyModel: (rigid_body_dynamics,
                             (np.array([0.1, -0.3, -0.8, -0.1, -8.0, -0.02]), np.array([1.2, 0.3, 0.8, 0.1, 8.0, 0.02])),
                             (np.array([-1e-3, -0.5]), np.array([1e-3, 0.5])))}


def dynamics_for(model):
    """``model``'s right-hand side as a CasADi function."""
    try:
        return DYNAMICS[type(model)][0](model.params)
    except KeyError:
        raise TypeError(f"no CasADi model of {type(model).__name__}") from None


def check_dynamics(f, model, n=20, seed=0):
    """Largest |f_casadi - model.f| over random points of :data:`DYNAMICS`' boxes, and the
    largest |model.f| there."""
    rng = np.random.default_rng(seed)
    _, (x_lo, x_hi), (u_lo, u_hi) = DYNAMICS[type(model)]
    X = x_lo + (x_hi - x_lo) * rng.random((n, x_lo.size))
    U = u_lo + (u_hi - u_lo) * rng.random((n, u_lo.size))
    ref = model.f(X, U)
    got = np.array([np.asarray(f(X[i], U[i])).ravel() for i in range(n)])
    return float(np.abs(got - ref).max()), float(np.abs(ref).max())
