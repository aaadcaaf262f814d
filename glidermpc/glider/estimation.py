"""The glider EKF: the engine's generic discrete EKF on the augmented glider model, with the
glider's sensor channels.

The filter is :class:`glidermpc.ocp.ekf.DiscreteEKF` (prediction by the RK4 map the SCP uses,
:func:`glidermpc.ocp.integrate.rk4_interval`, and that map's exact Jacobian). What is glider
here: the augmented model below (which calls :class:`~glidermpc.glider.models.RigidBodyModel`,
so there is no second copy of the dynamics), the sensor channels and their gating.

Estimated state (SI), ``AUGMENTED_STATES``::

    V, alpha, theta, q, W, Xcm,   the rigid body (W: net weight the pump reading implies)
    z,                            depth, positive down            dz/dt = -V sin(gamma) - w
    w,                            vertical water velocity, up     random walk
    b_W                           net-weight bias, random walk    (density error, compressibility)

The rigid body flies with the net weight ``W + b_W``; :attr:`GliderEKF.model_state` reports
that sum in the model's W slot, so a planner sees the weight the vehicle actually has.

With ``EKFConfig.trim_bias`` a tenth state ``b_X`` (a pitch-trim offset, random walk) is
appended: the rigid body then flies with the centre of mass ``Xcm + b_X`` while the battery
reading still measures ``Xcm``. This and ``b_W`` are what an offset-free MPC needs to know about
a vehicle its planner got wrong (ballast, density, drag seen as weight; trim).

Measurement models (each a linear function of the state; every channel has its own noise and
is used only when it arrives):

* ``depth`` = z; ``pitch`` = theta; ``speed`` = V (ADCP, optional);
* ``bladder_volume`` = -W / (g rho_ref)  (the flight computer's conversion);
* ``battery_position`` = (Xcm - Xcm_trim) m / m_batt.

A sample that is NaN, outside its channel's plausible range, stuck (the same reading repeated
while the model predicts the channel moved by more than ``stuck_sigma`` noise stds) or whose
normalised innovation fails a chi-square gate is rejected and counted; the filter carries on.

Observability with the default sensors (depth, pitch, bladder, battery) over a window of
linearised steps: see :func:`observability`. At the report's steady dive the 9-state
observability matrix over 10 cycles of 4 s (rows scaled by sensor noise, columns by typical
state magnitudes) has full rank 9, singular values 1.5e4 down to 0.36 (tests/test_ekf.py). The
weakest directions are the pitch rate q and the angle of attack alpha (seen only through their
slow effect on pitch and depth); w is observable because depth rate is measured and the glider's
own sink rate follows from pitch and the known net weight, and b_W because a weight error changes
speed and flight-path angle, which pitch and depth see. Without a depth sensor, z and w are
unobservable (rank 7). An ADCP speed channel strengthens V and alpha.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import erfinv

from glidermpc.glider.kinematics import position_rate_partials, position_rates
from glidermpc.ocp.ekf import DiscreteEKF
from glidermpc.ocp.model import Model
from glidermpc.glider.models import RigidBodyModel

__all__ = ["AUGMENTED_STATES", "TRIM_STATES", "ZCM_STATES", "CHANNELS", "EKFConfig", "AugmentedGliderModel", "GliderEKF",
           "observability"]

AUGMENTED_STATES = ("V", "alpha", "theta", "q", "W", "Xcm", "z", "w", "b_W")
#: With ``EKFConfig.trim_bias``: the pitch-trim offset appended.
TRIM_STATES = AUGMENTED_STATES + ("b_X",)
#: With ``EKFConfig.trim_bias`` and ``EKFConfig.zcm_bias``: the centre-of-mass depth offset too.
ZCM_STATES = TRIM_STATES + ("b_Z",)
#: Measurement channels the filter understands, in the order of :attr:`EKFConfig.noise`.
CHANNELS = ("depth", "pitch", "bladder_volume", "battery_position", "speed")


def _f(default, doc):
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class EKFConfig:
    """Filter settings: noise models, conversions, gates. SI units.

    Process-noise intensities ``q_*`` are white-noise spectral densities: over a step of dt the
    state receives noise of covariance ``q * dt``.
    """

    q_V: float = _f(1e-8, "speed process noise [(m/s)^2/s]")
    q_alpha: float = _f(1e-8, "angle-of-attack process noise [rad^2/s]")
    q_theta: float = _f(1e-8, "pitch process noise [rad^2/s]")
    q_q: float = _f(1e-8, "pitch-rate process noise [(rad/s)^2/s]")
    q_W: float = _f(1e-6, "net-weight (pump) process noise [N^2/s]")
    q_Xcm: float = _f(1e-12, "centre-of-mass process noise [m^2/s]")
    q_z: float = _f(1e-6, "depth process noise [m^2/s]")
    q_w: float = _f(1e-6, "vertical water velocity random walk [(m/s)^2/s]")
    q_bW: float = _f(1e-5, "net-weight bias random walk [N^2/s]")
    noise_depth: float = _f(0.01, "depth noise std [m]")
    noise_pitch: float = _f(math.radians(0.3), "pitch noise std [rad]")
    noise_bladder: float = _f(0.5e-6, "bladder volume noise std [m^3]")
    noise_battery: float = _f(0.0005 * 0.0254, "battery position noise std [m]")
    noise_speed: float = _f(0.01, "speed-through-water noise std [m/s]")
    rho_ref: float = _f(1027.0, "density of the flight computer's W <-> volume conversion [kg/m^3]")
    battery_mass: float = _f(9.0, "moving battery mass [kg]")
    xcm_trim: float = _f(0.0, "centre of mass with the battery at zero [m]")
    max_substep: float = _f(0.1, "longest RK4 step of the prediction [s]")
    gate_probability: float = _f(0.9999, "chi-square (1 dof) acceptance probability per channel [-]")
    depth_range: tuple = _f((-5.0, 2000.0), "plausible depth readings [m]")
    pitch_range: tuple = _f((-math.pi / 2, math.pi / 2), "plausible pitch readings [rad]")
    bladder_range: tuple = _f((-2e-3, 2e-3), "plausible bladder readings [m^3]")
    battery_range: tuple = _f((-0.2, 0.2), "plausible battery readings [m]")
    speed_range: tuple = _f((0.0, 3.0), "plausible speed readings [m/s]")
    min_speed: float = _f(0.02, "floor on the estimated speed, keeps the model defined [m/s]")
    stuck_sigma: float = _f(4.0, "a repeated reading is stuck once the model says it moved this many noise stds [-]")
    trim_bias: bool = _f(False, "append the pitch-trim offset b_X (random walk) to the state")
    q_bX: float = _f(1e-12, "pitch-trim offset random walk [m^2/s]")
    zcm_bias: bool = _f(False, "with trim_bias, append the centre-of-mass depth offset b_Z (random walk)")
    q_bZ: float = _f(1e-12, "centre-of-mass depth offset random walk [m^2/s]")
    zcm_sd: float = _f(1e-3, "prior std of b_Z when the initial estimate leaves it out [m]")

    def process_intensity(self) -> np.ndarray:
        """Diagonal of the process-noise spectral density, in ``AUGMENTED_STATES`` order."""
        q = [self.q_V, self.q_alpha, self.q_theta, self.q_q, self.q_W, self.q_Xcm, self.q_z, self.q_w, self.q_bW]
        return np.array(q + ([self.q_bX] if self.trim_bias else []) + ([self.q_bZ] if self.has_zcm else []))

    @property
    def has_zcm(self) -> bool:
        """True when the state carries b_Z (``zcm_bias`` with ``trim_bias``)."""
        return bool(self.trim_bias and self.zcm_bias)

    def noise(self) -> dict:
        """Measurement noise std by channel."""
        return dict(zip(CHANNELS, (self.noise_depth, self.noise_pitch, self.noise_bladder,
                                   self.noise_battery, self.noise_speed)))

    def ranges(self) -> dict:
        """Plausible range by channel."""
        return dict(zip(CHANNELS, (self.depth_range, self.pitch_range, self.bladder_range,
                                   self.battery_range, self.speed_range)))


class AugmentedGliderModel(Model):
    """The rigid body plus depth, vertical water velocity, a net-weight bias (and a trim offset).

    The flow-relative dynamics are ``base``'s, evaluated with net weight ``W + b_W`` (and centre
    of mass ``Xcm + b_X`` with ``trim_bias``).

    Parameters
    ----------
    base : RigidBodyModel
        The glider model.
    trim_bias : bool
        Append ``b_X``.
    zcm_bias : bool
        Append ``b_Z`` too (with ``trim_bias``): the rigid body flies with the centre of mass
        ``Zcm + b_Z`` deep. Zcm enters the pitch moment only as ``-m g (Xcm cos(theta) + Zcm
        sin(theta))``, so this is exactly the centre of mass ``Xcm + b_Z tan(theta)`` forward: a
        trim offset whose sign flips from dive to climb, which one ``b_X`` cannot follow.
    """

    state_names = AUGMENTED_STATES
    state_units = ("m/s", "rad", "rad", "rad/s", "N", "m", "m", "m/s", "N")
    control_names = ("UX", "UW")
    control_units = ("m/s", "N/s")

    def __init__(self, base: RigidBodyModel, trim_bias: bool = False, zcm_bias: bool = False):
        self.base = base
        self.params = base.params
        self.trim_bias = bool(trim_bias)
        self.zcm_bias = bool(trim_bias and zcm_bias)
        extra = (1 if trim_bias else 0) + (1 if self.zcm_bias else 0)
        self.x_scale = np.concatenate([base.x_scale, [1.0, 0.01, 0.5], np.full(extra, 1e-3)])
        self.u_scale = base.u_scale
        if trim_bias:
            self.state_names = ZCM_STATES if self.zcm_bias else TRIM_STATES
            self.state_units = AugmentedGliderModel.state_units + ("m",) * extra

    def kernels(self):
        """The compiled kernels of these equations (the rigid body's, augmented), or None."""
        base = self.base.kernels()
        if base is None:
            return None
        from glidermpc.glider.models import _compiled

        return (*_compiled.augmented_kernels(), base[2])

    def _evaluate(self, x, u, jacobians):
        nx = self.n_x
        xm = x[:, :6].copy()
        xm[:, 4] += x[:, 8]
        if self.trim_bias:
            xm[:, 5] += x[:, 9]
        if self.zcm_bias:
            tan = np.tan(x[:, 2])
            xm[:, 5] += x[:, 10] * tan
        f6, A6, B6 = self.base.evaluate(xm, u, jacobians=jacobians)
        n = x.shape[0]
        V, a, th, w = x[:, 0], x[:, 1], x[:, 2], x[:, 7]
        gam = th - a
        f = np.zeros((n, nx))
        f[:, :6] = f6
        f[:, 6] = position_rates(V, gam)[1] - w
        if not jacobians:
            return f, None, None
        A = np.zeros((n, nx, nx))
        A[:, :6, :6] = A6
        A[:, :6, 8] = A6[:, :, 4]
        if self.trim_bias:
            A[:, :6, 9] = A6[:, :, 5]
        if self.zcm_bias:
            A[:, :6, 10] = A6[:, :, 5] * tan[:, None]
            A[:, :6, 2] += A6[:, :, 5] * (x[:, 10] * (1.0 + tan * tan))[:, None]
        dz_dV, dz_dgamma = position_rate_partials(V, gam)[1]
        A[:, 6, 0] = dz_dV
        A[:, 6, 1] = -dz_dgamma               # gamma = theta - alpha
        A[:, 6, 2] = dz_dgamma
        A[:, 6, 7] = -1.0
        B = np.zeros((n, nx, 2))
        B[:, :6] = B6
        return f, A, B


class GliderEKF(DiscreteEKF):
    """The glider's EKF: :class:`~glidermpc.ocp.ekf.DiscreteEKF` on :class:`AugmentedGliderModel`
    with the glider's sensor channels.

    Parameters
    ----------
    model : RigidBodyModel
        The nominal glider model.
    x0 : array_like
        Initial estimate, ``AUGMENTED_STATES`` order (``TRIM_STATES`` with ``config.trim_bias``).
    P0 : array_like
        Initial covariance (or its diagonal).
    config : EKFConfig
        Noise models and gates.
    t0 : float
        Time of the initial estimate [s].

    Attributes
    ----------
    counts : dict
        Per channel: ``used``, ``nan``, ``out_of_range``, ``stuck``, ``gated``.
    """

    def __init__(self, model: RigidBodyModel, x0, P0, config: EKFConfig = EKFConfig(), t0: float = 0.0):
        aug = AugmentedGliderModel(model, trim_bias=config.trim_bias, zcm_bias=config.zcm_bias)
        names = aug.state_names
        if config.has_zcm and np.asarray(x0, float).shape[:1] == (len(TRIM_STATES),):
            # an initial estimate without b_Z (a loop that knows only TRIM_STATES): b_Z = 0 +- zcm_sd
            x0 = np.append(np.asarray(x0, float), 0.0)
            P0 = np.asarray(P0, float)
            P0 = np.append(P0, config.zcm_sd ** 2) if P0.ndim == 1 else \
                np.block([[P0, np.zeros((P0.shape[0], 1))], [np.zeros((1, P0.shape[0])), np.array([[config.zcm_sd ** 2]])]])
        for what, arr in (("x0", x0), ("P0", P0)):
            a = np.asarray(arr, dtype=float)
            if a.ndim < 1 or a.shape[0] != len(names):
                raise ValueError(f"{what} must have {len(names)} states {names} "
                                 f"(EKFConfig.trim_bias={config.trim_bias}, zcm_bias={config.zcm_bias}), "
                                 f"got shape {a.shape}")
        super().__init__(aug, x0, P0, config.process_intensity(), max_substep=config.max_substep, t0=t0)
        self.aug = aug
        self.base_model = model
        self.config = config
        n = aug.n_x
        self._gate = float(2.0 * erfinv(config.gate_probability) ** 2)      # chi-square, 1 dof, quantile
        self.counts = {c: {"used": 0, "nan": 0, "out_of_range": 0, "gated": 0, "stuck": 0} for c in CHANNELS}
        self._run = {c: None for c in CHANNELS}       # (repeated value, predicted h when it began)
        self.n_speed_floor = 0
        p = model.params
        ratio = config.battery_mass / p.m
        # each channel: (row of H, offset): h(x) = H x + offset
        self._H = {c: np.zeros(n) for c in CHANNELS}
        self._off = dict.fromkeys(CHANNELS, 0.0)
        self._H["depth"][6] = 1.0
        self._H["pitch"][2] = 1.0
        self._H["bladder_volume"][4] = -1.0 / (p.g * config.rho_ref)
        self._H["battery_position"][5] = 1.0 / ratio
        self._off["battery_position"] = -config.xcm_trim / ratio
        self._H["speed"][0] = 1.0
        self._R = {c: s * s for c, s in config.noise().items()}
        self._range = config.ranges()

    # -- update ----------------------------------------------------------------------
    def correct(self, y: dict) -> list:
        """Update with the channels of ``y`` that pass the checks; returns the ones used."""
        used = []
        for name, value in y.items():
            if name not in self._H:
                raise KeyError(f"unknown measurement channel {name!r}; known: {CHANNELS}")
            cnt = self.counts[name]
            if value is None or not np.isfinite(value):
                cnt["nan"] += 1
                continue
            lo, hi = self._range[name]
            if not lo <= value <= hi:
                cnt["out_of_range"] += 1
                continue
            Hrow = self._H[name]
            h_pred = Hrow @ self.x + self._off[name]
            run = self._run[name]
            if run is not None and value == run[0]:
                if abs(h_pred - run[1]) > self.config.stuck_sigma * math.sqrt(self._R[name]):
                    cnt["stuck"] += 1          # frozen reading while the vehicle moved
                    continue
            else:
                self._run[name] = (value, h_pred)
            nu = value - h_pred
            S = Hrow @ self.P @ Hrow + self._R[name]
            if nu * nu / S > self._gate:
                cnt["gated"] += 1
                continue
            used.append(name)
        if used:
            H = np.array([self._H[c] for c in used])
            off = np.array([self._off[c] for c in used])
            z = np.array([y[c] for c in used], dtype=float)
            R = np.diag([self._R[c] for c in used])
            self.update(z, H, R, h=H @ self.x + off)
            for c in used:
                self.counts[c]["used"] += 1
        if self.x[0] < self.config.min_speed:
            self.x[0] = self.config.min_speed
            self.n_speed_floor += 1
        return used

    @property
    def model_state(self) -> np.ndarray:
        """The estimate in the rigid-body model's state order, W slot = W + b_W."""
        x = self.x[:6].copy()
        x[4] += self.x[8]
        if self.config.trim_bias:
            x[5] += self.x[9]
        if self.config.has_zcm:
            x[5] += self.x[10] * math.tan(self.x[2])      # the Zcm offset as the Xcm it acts like
        return x

    @property
    def biases(self) -> dict:
        """What the filter learnt the plan got wrong: ``b_W`` [N], ``b_X`` [m] (0 without it) and,
        with ``zcm_bias``, ``b_Z`` [m]."""
        out = {"b_W": float(self.x[8]), "b_X": float(self.x[9]) if self.config.trim_bias else 0.0}
        if self.config.has_zcm:
            out["b_Z"] = float(self.x[10])
        return out

    @property
    def vertical_water_velocity(self) -> float:
        """Estimated vertical water velocity [m/s], positive up."""
        return float(self.x[7])

    def measurement_matrix(self, channels=("depth", "pitch", "bladder_volume", "battery_position")):
        """Rows of H for ``channels``."""
        return np.array([self._H[c] for c in channels])


def observability(ekf: GliderEKF, x, u, dt: float, n_steps: int,
                  channels=("depth", "pitch", "bladder_volume", "battery_position")):
    """Linearised observability over a window of ``n_steps`` cycles along the predicted path.

    The matrix ``O = [H; H F_1; H F_2 F_1; ...]`` is scaled: rows by each channel's noise,
    columns by the augmented model's typical state magnitudes, so singular values compare.

    Parameters
    ----------
    ekf : GliderEKF
        Supplies the discrete map, H and the noise.
    x : array_like
        Augmented state at the window's start.
    u : array_like
        Control held over the window.
    dt : float
        Cycle [s].
    n_steps : int
        Number of cycles.
    channels : tuple of str
        Sensor set.

    Returns
    -------
    rank : int
        Numerical rank (singular values above 1e-8 of the largest).
    singular_values : ndarray
        Of the scaled matrix, descending.
    """
    H = ekf.measurement_matrix(channels)
    sig = np.array([math.sqrt(ekf._R[c]) for c in channels])
    Hs = H / sig[:, None]
    xs = np.asarray(x, float).copy()
    Phi = np.eye(ekf.dim_x)
    blocks = []
    for _ in range(n_steps + 1):
        blocks.append(Hs @ Phi)
        xs, F, _ = ekf.transition(xs, u, dt)
        Phi = F @ Phi
    O = np.vstack(blocks) * ekf.aug.x_scale[None, :]
    s = np.linalg.svd(O, compute_uv=False)
    return int(np.sum(s > 1e-8 * s[0])), s
