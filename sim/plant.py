"""The truth model: the 6-state rigid body plus range and depth, flown through the ocean.

Plant state ``s = (V, alpha, theta, q, Vb, Xcm, x, z)``: the rigid body's flow-relative speed
[m/s], angle of attack [rad], pitch [rad], pitch rate [rad/s]; the bladder volume [m^3] (positive
displaces water); the centre of mass [m]; range [m] and depth [m, positive down].

The net weight is not a state the controller sets: it comes from the bladder and the local
water,

    W = g * (m - rho(z) * (V_hull * (1 - kappa * p(z)) + Vb)),   p(z) = rho_surface g z,

with ``V_hull`` chosen so that the vehicle is neutral (W = 0) at ``Vb = 0`` at the neutral
depth. With uniform density and kappa = 0 this is W = -g rho Vb exactly, and the plant flies the
rigid-body model exactly (the pump's rate conversion uses the same rho).

The flow-relative dynamics are :class:`glidermpc.glider.models.RigidBodyModel`'s (with the plant's own,
possibly perturbed, coefficients). Kinematics over ground: ``dx/dt = V cos(gamma) + u_c(z)`` and
``dz/dt = -V sin(gamma) - w_c(z, t, x)`` (w_c positive up). A steady uniform current therefore
changes only the track over ground. Integration: fixed-step RK4 with steps of at most
``max_step`` between control instants (controls are constant over a cycle, so this is accurate
to the step's fourth order).

Two copies of that integration, the same RK4 steps on the same algebra: a compiled one (numba,
the ``fast`` extra; the rigid body through the model's own compiled kernel) used when the model
has compiled kernels, and the numpy :meth:`Plant.derivative` loop otherwise (or with
``Plant.compiled = False``). They agree to round-off (tests/test_sim_world.py); the compiled one
is what lets a closed-loop flight run a few hundred times faster than real time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from glidermpc.glider.models import RigidBodyModel
from glidermpc.glider.params import GliderParams

from .ocean import Ocean, unit_field

__all__ = ["PlantConfig", "Plant", "STATE_NAMES"]

STATE_NAMES = ("V", "alpha", "theta", "q", "Vb", "Xcm", "x", "z")
#: The methods whose formulas the compiled integration repeats (a subclass overriding one flies numpy).
_OWN_METHODS = ("derivative", "model_state", "net_weight", "pressure")


@dataclass(frozen=True)
class PlantConfig:
    """Truth-model settings: integration, hull and injected model error."""

    max_step: float = unit_field(0.05, "s", "longest RK4 step of the truth integration (1 ms resolves the "
                                 "fastest pitch mode many times over; 1 s misses it)", 1e-3, 1.0)
    compressibility: float = unit_field(0.0, "1/Pa", "hull compressibility (gliderflight: 5e-10)", 0.0)
    neutral_depth: float = unit_field(0.0, "m", "depth at which Vb = 0 is neutral (defines V_hull)", 0.0)
    scale_CLa: float = unit_field(1.0, "-", "truth lift slope / nominal", 0.0)
    scale_CD0: float = unit_field(1.0, "-", "truth zero-lift drag / nominal", 0.0)
    scale_K: float = unit_field(1.0, "-", "truth induced-drag factor / nominal", 0.0)
    scale_CMa: float = unit_field(1.0, "-", "truth pitch-moment slope / nominal", 0.0)
    scale_CMq: float = unit_field(1.0, "-", "truth pitch damping / nominal", 0.0)
    scale_added_mass: float = unit_field(1.0, "-", "truth added masses (mu - m, mw - m) / nominal", 0.0)
    ballast: float = unit_field(0.0, "kg", "net mass error of the ballasting, positive heavy")
    xcm_offset: float = unit_field(0.0, "m", "pitch-trim error: true Xcm - the battery's nominal Xcm")
    zcm_offset: float = unit_field(0.0, "m", "true Zcm - nominal Zcm")
    neutral_density: float = unit_field(0.0, "kg/m^3", "density that sets V_hull at the neutral depth "
                                                        "(0: the ocean's own there)", 0.0)


class Plant:
    """The truth model.

    Parameters
    ----------
    params : GliderParams
        Nominal vehicle parameters (model error is applied on top from ``config``).
    ocean : Ocean
        The water.
    config : PlantConfig
        Settings.
    """

    #: Integrate with the compiled kernel when the model has one; False (on the class or an instance):
    #: always the numpy loop of :meth:`derivative`.
    compiled = True

    def __init__(self, params: GliderParams, ocean: Ocean, config: PlantConfig = PlantConfig()):
        self.nominal = params
        self.config = config
        c = config
        self.params = params.replace(
            CLa=params.CLa * c.scale_CLa, CD0=params.CD0 * c.scale_CD0, K=params.K * c.scale_K,
            CMa=params.CMa * c.scale_CMa, CMq=params.CMq * c.scale_CMq,
            mu=params.m + (params.mu - params.m) * c.scale_added_mass,
            mw=params.m + (params.mw - params.m) * c.scale_added_mass, Zcm=params.Zcm + c.zcm_offset)
        self.model = RigidBodyModel(self.params)
        self.ocean = ocean
        zn = c.neutral_depth
        rho_n = c.neutral_density if c.neutral_density > 0 else float(ocean.rho(zn))
        self.hull_volume = params.m / (rho_n * (1.0 - c.compressibility * self.pressure(zn)))
        self._fast = None

    def pressure(self, z):
        """Gauge pressure [Pa] at depth ``z`` [m] (hydrostatic with the surface density)."""
        return self.ocean.config.rho_surface * self.nominal.g * np.asarray(z, dtype=float)

    def net_weight(self, z, Vb):
        """Net weight W [N] at depth ``z`` [m] with bladder volume ``Vb`` [m^3]."""
        p = self.nominal
        vol = self.hull_volume * (1.0 - self.config.compressibility * self.pressure(z)) + np.asarray(Vb, float)
        return p.g * (p.m + self.config.ballast - self.ocean.rho(z) * vol)

    def model_state(self, s) -> np.ndarray:
        """The rigid-body model's state (V, alpha, theta, q, W, Xcm) of plant state(s) ``s``."""
        s = np.asarray(s, dtype=float)
        out = s[..., :6].copy()
        out[..., 4] = self.net_weight(s[..., 7], s[..., 4])
        out[..., 5] += self.config.xcm_offset
        return out

    def derivative(self, t: float, s: np.ndarray, rate_xcm: float, rate_vb: float) -> np.ndarray:
        """ds/dt of the plant at time ``t`` with constant actuator rates.

        Parameters
        ----------
        t : float
            Time [s].
        s : ndarray
            Plant state, shape ``(8,)``.
        rate_xcm : float
            dXcm/dt [m/s].
        rate_vb : float
            dVb/dt [m^3/s].
        """
        x6 = self.model_state(s)[None, :]
        f, _, _ = self.model.evaluate(x6, np.array([[rate_xcm, 0.0]]), jacobians=False)
        V, a, th, z = s[0], s[1], s[2], s[7]
        gam = th - a
        ds = np.empty(8)
        ds[:4] = f[0, :4]
        ds[4] = rate_vb
        ds[5] = rate_xcm
        ds[6] = V * math.cos(gam) + float(self.ocean.current(z, t))
        ds[7] = -V * math.sin(gam) - float(self.ocean.w(z, t, s[6]))
        return ds

    def integrate(self, t: float, s: np.ndarray, dt: float, rate_xcm: float, rate_vb: float,
                  pieces: int = 1, path: list | None = None) -> np.ndarray:
        """Integrate from ``t`` over ``dt`` with fixed-step RK4 (steps <= ``max_step``).

        Parameters
        ----------
        t : float
            Start time [s].
        s : ndarray
            Plant state at ``t``.
        dt : float
            Duration [s].
        rate_xcm : float
            Battery (centre-of-mass) rate held over the step [m/s].
        rate_vb : float
            Pump (ballast volume) rate held over the step [m^3/s].
        pieces : int
            Split ``dt`` into this many equal pieces, each integrated with steps <= ``max_step``
            (the same RK4 steps as one piece when ``dt / pieces`` is a multiple of it).
        path : list, optional
            Receives ``(t_end, state)`` at the end of every piece (a dense record).
        """
        s = np.array(s, dtype=float)
        hp = dt / pieces
        n = max(1, int(math.ceil(hp / self.config.max_step - 1e-9)))
        h = hp / n
        fast = self._compiled_integrator() if self.compiled else None
        if fast is not None:
            fn, rhs, p, consts, k, om, ph = fast
            out = np.empty((pieces, 8))
            fn(rhs, p, consts, k, om, ph, s, float(t), float(hp), int(pieces), int(n), float(h), float(rate_xcm),
               float(rate_vb), out)
            if path is not None:
                for j in range(pieces):
                    path.append((t + j * hp + hp, out[j].copy()))
            return out[pieces - 1].copy()
        f = self.derivative
        for j in range(pieces):
            t0 = t + j * hp
            for i in range(n):
                ti = t0 + i * h
                k1 = f(ti, s, rate_xcm, rate_vb)
                k2 = f(ti + h / 2, s + h / 2 * k1, rate_xcm, rate_vb)
                k3 = f(ti + h / 2, s + h / 2 * k2, rate_xcm, rate_vb)
                k4 = f(ti + h, s + h * k3, rate_xcm, rate_vb)
                s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            if path is not None:
                path.append((t0 + hp, s.copy()))
        return s

    def _compiled_integrator(self):
        """``(function, rhs kernel, model parameters, constants, k, omega, phase)``, or None.

        None without numba, when the model has no compiled kernels, or when the water or the plant
        is not this module's own (a subclass of :class:`~sim.ocean.Ocean` with a measured density
        profile, say, or a plant overriding a term): the compiled code knows only their formulas,
        so the numpy loop, which calls the methods, runs.
        """
        if self._fast is None:
            cls = type(self)
            own = type(self.ocean) is Ocean and all(getattr(cls, m) is getattr(Plant, m) for m in _OWN_METHODS)
            kernels = self.model.kernels() if own else None
            if kernels is None:
                self._fast = ()
            else:
                oc, c, p = self.ocean.config, self.config, self.nominal
                o = self.ocean
                consts = np.array([
                    p.g, p.m + c.ballast, self.hull_volume, c.compressibility, oc.rho_surface * p.g, c.xcm_offset,
                    oc.rho_surface, oc.rho_gradient, 0.5 * oc.pycnocline_drho, oc.pycnocline_depth,
                    oc.pycnocline_thickness, oc.current_surface, oc.current_shear, oc.w_steady,
                    1.0 if oc.iw_rms != 0.0 else 0.0, o._amp, oc.plume_w, oc.plume_radius, oc.plume_x])
                self._fast = (_plant_rk4_compiled(), kernels[0], kernels[2], consts,
                              np.ascontiguousarray(o._k, float), np.ascontiguousarray(o._om, float),
                              np.ascontiguousarray(o._ph, float))
        return self._fast or None

    @staticmethod
    def kick(s: np.ndarray, delta_water: np.ndarray) -> np.ndarray:
        """Apply a sudden change of water velocity (horizontal, up) to the flow-relative velocity.

        The body keeps its pitch and its velocity over ground for the instant; the relative
        velocity changes by ``-delta_water`` and V, alpha follow.
        """
        s = np.array(s, dtype=float)
        if not np.any(delta_water):
            return s
        V, a, th = s[0], s[1], s[2]
        gam = th - a
        ur = V * math.cos(gam) - delta_water[0]
        wr = V * math.sin(gam) - delta_water[1]
        s[0] = math.hypot(ur, wr)
        s[1] = th - math.atan2(wr, ur)
        return s


# -- the compiled truth integration ---------------------------------------------------------------
def _plant_rhs(rhs, p, c, k, om, ph, t, s, rate_xcm, x6, u2, f6, ds):
    """ds/dt of :meth:`Plant.derivative`, the same algebra in the same order, for one state."""
    g, mb, vh, kappa, rg, xoff = c[0], c[1], c[2], c[3], c[4], c[5]
    rho_s, grad, half_drho, zc, thick = c[6], c[7], c[8], c[9], c[10]
    cur_s, shear, w_steady, iw_on, amp, plume_w, plume_r, plume_x = c[11], c[12], c[13], c[14], c[15], c[16], \
        c[17], c[18]
    z = s[7]
    rho = rho_s + grad * z + half_drho * (1.0 + math.tanh((z - zc) / thick))
    vol = vh * (1.0 - kappa * (rg * z)) + s[4]
    for i in range(6):
        x6[i] = s[i]
    x6[4] = g * (mb - rho * vol)
    x6[5] = s[5] + xoff
    u2[0] = rate_xcm
    u2[1] = 0.0
    rhs(x6, u2, p, f6)
    V, a, th = s[0], s[1], s[2]
    gam = th - a
    w = w_steady
    if iw_on > 0.5:
        acc = 0.0
        for m in range(k.size):
            acc += math.cos(k[m] * z - om[m] * t + ph[m])
        w = w + amp * acc
    if plume_w != 0.0:
        e = (s[6] - plume_x) / plume_r
        w = w + plume_w * math.exp(-(e * e))
    for i in range(4):
        ds[i] = f6[i]
    ds[6] = V * math.cos(gam) + (cur_s + shear * z)
    ds[7] = -V * math.sin(gam) - w


def _plant_rk4(rhs, p, c, k, om, ph, s0, t, hp, pieces, n, h, rate_xcm, rate_vb, out):
    """:meth:`Plant.integrate`'s RK4 steps; the state at the end of piece ``j`` goes to ``out[j]``."""
    x6 = np.empty(6)
    u2 = np.empty(2)
    f6 = np.empty(6)
    s = s0.copy()
    y = np.empty(8)
    k1 = np.empty(8)
    k2 = np.empty(8)
    k3 = np.empty(8)
    k4 = np.empty(8)
    for kk in (k1, k2, k3, k4):
        kk[4] = rate_vb
        kk[5] = rate_xcm
    h2 = h / 2
    h6 = h / 6.0
    for j in range(pieces):
        t0 = t + j * hp
        for i in range(n):
            ti = t0 + i * h
            _plant_rhs(rhs, p, c, k, om, ph, ti, s, rate_xcm, x6, u2, f6, k1)
            for q in range(8):
                y[q] = s[q] + h2 * k1[q]
            _plant_rhs(rhs, p, c, k, om, ph, ti + h2, y, rate_xcm, x6, u2, f6, k2)
            for q in range(8):
                y[q] = s[q] + h2 * k2[q]
            _plant_rhs(rhs, p, c, k, om, ph, ti + h2, y, rate_xcm, x6, u2, f6, k3)
            for q in range(8):
                y[q] = s[q] + h * k3[q]
            _plant_rhs(rhs, p, c, k, om, ph, ti + h, y, rate_xcm, x6, u2, f6, k4)
            for q in range(8):
                s[q] = s[q] + h6 * (k1[q] + 2 * k2[q] + 2 * k3[q] + k4[q])
        for q in range(8):
            out[j, q] = s[q]


_COMPILED_PLANT = []


def _plant_rk4_compiled():
    """:func:`_plant_rk4` compiled by numba (cached on disk: a load after the first time)."""
    if not _COMPILED_PLANT:
        global _plant_rhs
        import numba
        from numba import types

        v1, v2 = types.float64[::1], types.float64[:, ::1]
        rhs = types.FunctionType(types.void(v1, v1, v1, v1))          # glidermpc.ocp.kernels' "rhs"
        f8, i8 = types.float64, types.int64
        # _plant_rk4 calls the module's _plant_rhs: compiled first, so that it calls compiled code
        _plant_rhs = numba.njit(types.void(rhs, v1, v1, v1, v1, v1, f8, v1, f8, v1, v1, v1, v1),
                                cache=True)(_plant_rhs)
        _COMPILED_PLANT.append(numba.njit(types.void(rhs, v1, v1, v1, v1, v1, v1, f8, f8, i8, i8, f8, f8, f8, v2),
                                          cache=True)(_plant_rk4))
    return _COMPILED_PLANT[0]
