"""The closed loop: plant, sensors, EKF, controller, actuators, at the flight computer's cycle.

One cycle at the instant ``t_k = k * run.cycle`` (docs/architecture.md)::

    x_hat, P = ekf.step(t_k, y_k, u_applied_{k-1})   # samples taken at t_k, the rates applied
                                                     # over the last cycle
    u_k = controller.step(t_k, x_hat)                # plan on the model part of the estimate
    y_{k+1}, u_applied_k = world.step(u_k)           # actuators clip, plant flies [t_k, t_k+1],
                                                     # sensors sample at t_k+1

The delay is honest: a command computed from the samples of ``t_k`` acts on the plant from
``t_k`` on (computation is taken as instantaneous against a 4 s cycle) and never earlier; the
truth at ``t_k`` does not depend on it. ``delay_cycles = d`` makes it act only from
``t_{k+d}`` (the actuators hold the older commands meanwhile), for a computer that needs a
whole cycle or more to think.

The controller's verb is ``step(t, x_hat) -> (UX [m/s], UW [N/s])`` with ``x_hat`` the model
state (V, alpha, theta, q, W, Xcm) and ``t`` the manoeuvre time (0 at the start of the
pull-up). A controller may have ``plan`` (the latest predicted ``(t, X, U)``) and ``stats``
(a dict; the MPC's ``step_time_s``, ``fallbacks``...): both are recorded.

The truth is recorded at the cycle instants and, densely, at ``dense_step`` inside each cycle
(re-integrated from the cycle's start with the rates actually applied; the plant is
deterministic within a cycle, the turbulence kick comes at its end), so peak angle of attack and
pump work are not aliased by the 4 s cycle.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .scenario import Scenario, estimator_config
from .world import World

__all__ = ["ClosedLoopResult", "run_closed_loop", "calm_scenario", "default_P0", "ESTIMATORS"]

#: Estimators the loop offers: the EKF, or the true model state handed over (tests).
ESTIMATORS = ("ekf", "perfect")


def default_P0(scenario: Scenario) -> np.ndarray:
    """Initial EKF covariance diagonal (AUGMENTED_STATES order) for a scenario.

    The estimate starts on the nominal steady dive. Its uncertainty: speed 2 cm/s, alpha and
    theta 1 deg, q 0.1 deg/s, W 0.05 N, Xcm 0.2 mm, depth 5 cm, vertical water velocity the
    ocean's internal-wave rms (at least 1 cm/s), net-weight bias the pycnocline's weight change
    over 10 m (at least 0.1 N).

    Parameters
    ----------
    scenario : Scenario
        Supplies the ocean and vehicle.
    """
    oc, p = scenario.ocean, scenario.vehicle
    w_sd = max(0.01, oc.iw_rms + abs(oc.w_steady))
    bw_sd = max(0.1, p.g * p.m / oc.rho_surface * (abs(oc.pycnocline_drho) + abs(oc.rho_gradient) * 10.0))
    sd = np.array([0.02, math.radians(1.0), math.radians(1.0), math.radians(0.1), 0.05, 2e-4,
                   0.05, w_sd, bw_sd])
    return sd ** 2


def calm_scenario(scenario: Scenario, noise: bool = False, disturbances: bool = False) -> Scenario:
    """A copy of ``scenario`` with sensor noise and/or ocean disturbances switched off.

    Without disturbances the water is uniform at the flight computer's density ``pump.rho_ref``
    (no pycnocline, gradient, waves, plume, turbulence or current) and the hull incompressible:
    the plant then flies the nominal rigid-body model exactly (model error, if the scenario
    injects any, is kept). Without noise every sensor is exact (no noise, quantisation, drift or
    faults).

    Parameters
    ----------
    scenario : Scenario
        The original.
    noise : bool
        Keep the sensor noise.
    disturbances : bool
        Keep the ocean disturbances.
    """
    sc = scenario
    if not disturbances:
        ocean = dataclasses.replace(sc.ocean, rho_surface=sc.pump.rho_ref, rho_gradient=0.0, pycnocline_drho=0.0,
                                    current_surface=0.0, current_shear=0.0, w_steady=0.0, iw_rms=0.0,
                                    plume_w=0.0, turbulence_rms=0.0)
        sc = dataclasses.replace(sc, ocean=ocean, plant=dataclasses.replace(sc.plant, compressibility=0.0))
    if not noise:
        s = sc.sensors
        quiet = {name: dataclasses.replace(getattr(s, name), noise=0.0, resolution=0.0, drift=0.0, p_missing=0.0,
                                           p_nan=0.0, p_stuck=0.0)
                 for name in ("depth", "pitch", "bladder_volume", "battery_position", "speed")}
        sc = dataclasses.replace(sc, sensors=dataclasses.replace(s, **quiet))
    return sc


@dataclass
class ClosedLoopResult:
    """Everything a closed-loop run recorded (SI units; times are manoeuvre times).

    Attributes
    ----------
    scenario : Scenario
        The scenario flown (after any calming).
    controller : str
        The controller's name.
    seed : int
        World seed.
    estimator : str
        ``"ekf"`` or ``"perfect"``.
    delay_cycles : int
        Cycles between computing a command and its first action.
    duration : float
        Manoeuvre time tf [s]; the run ends at the first cycle instant at or after it.
    t : ndarray
        Cycle instants, shape ``(K + 1,)``.
    x_true : ndarray
        True model state (V, alpha, theta, q, W, Xcm) at the instants, ``(K + 1, 6)``; W is the
        net weight in the local water.
    position : ndarray
        True range and depth [m] at the instants, ``(K + 1, 2)``.
    bladder : ndarray
        True bladder volume [m^3] at the instants.
    w_true : ndarray
        True vertical water velocity [m/s, up] at the instants.
    x_cycle_end : ndarray
        True model state at the end of each cycle's flight, before the turbulence kick the
        world applies at that instant, ``(K, 6)`` (the left limit at ``t[k + 1]``).
    x_hat : ndarray
        The estimate handed to the controller at each instant (model order, W slot = W + b_W),
        ``(K + 1, 6)``; the last row is the estimate after the final samples.
    x_hat_aug : ndarray or None
        The EKF's full estimate (``AUGMENTED_STATES``), ``(K + 1, 9)``.
    P_diag : ndarray or None
        Its covariance diagonal.
    u_cmd : ndarray
        Commands the controller returned at ``t[k]``, ``(K, 2)`` [m/s, N/s].
    u_sent : ndarray
        Commands sent to the actuators over ``[t[k], t[k+1]]`` (``u_cmd`` delayed).
    u_applied : ndarray
        Rates the actuators actually applied over each cycle.
    t_fine, x_fine, position_fine, bladder_fine : ndarray
        Dense truth (cycle instants included).
    plans : list
        ``(t_k, (t, X, U))`` of the controller's plan after each step, if it has one.
    step_time_s : list
        Wall time of each ``controller.step`` call [s].
    controller_stats : dict
        A copy of ``controller.stats`` at the end, if it has one.
    world_counts : dict
        Actuator clip and sensor fault counters.
    ekf_counts : dict or None
        The filter's per-channel counters.
    reference : object or None
        The offline schedule the run is compared with (for plots).
    error : str or None
        Why the loop stopped early (an exception in the controller or the world), else None.
    completed_cycles : int
        Cycles flown.
    draw : sim.uncertainty.Draw or None
        The seed's truth deviations (uncertain scenarios).
    ekf_biases : list
        The filter's ``b_W``, ``b_X`` after each update.
    samples : list of dict
        The sensor samples that reached the estimator at each instant (SI; ``{}`` at t = 0).
    density : ndarray or None
        True water density at the glider at the instants [kg/m^3].
    """

    scenario: Scenario
    controller: str
    seed: int
    estimator: str
    delay_cycles: int
    duration: float
    t: np.ndarray
    x_true: np.ndarray
    position: np.ndarray
    bladder: np.ndarray
    w_true: np.ndarray
    x_cycle_end: np.ndarray
    x_hat: np.ndarray
    x_hat_aug: np.ndarray | None
    P_diag: np.ndarray | None
    u_cmd: np.ndarray
    u_sent: np.ndarray
    u_applied: np.ndarray
    t_fine: np.ndarray
    x_fine: np.ndarray
    position_fine: np.ndarray
    bladder_fine: np.ndarray
    plans: list = field(default_factory=list)
    step_time_s: list = field(default_factory=list)
    controller_stats: dict = field(default_factory=dict)
    world_counts: dict = field(default_factory=dict)
    ekf_counts: dict | None = None
    reference: object = None
    error: str | None = None
    completed_cycles: int = 0
    draw: object = None
    ekf_biases: list = field(default_factory=list)
    samples: list = field(default_factory=list)
    density: np.ndarray | None = None

    def metrics(self) -> dict:
        """The run's metrics and success verdict (:func:`sim.metrics.evaluate`)."""
        from .metrics import evaluate

        return evaluate(self)


def _scaled_config(scenario, overrides: dict):
    """:func:`estimator_config` with fields set, or scaled by ``"scale:<f>"`` values."""
    base = estimator_config(scenario)
    kw = {}
    for key, value in overrides.items():
        if not hasattr(base, key):
            raise ValueError(f"ekf_overrides: unknown EKFConfig field {key!r}")
        if isinstance(value, str):
            if not value.startswith("scale:"):
                raise ValueError(f"ekf_overrides[{key!r}] must be a number or 'scale:<factor>', got {value!r}")
            value = getattr(base, key) * float(value[6:])
        kw[key] = value
    return estimator_config(scenario, **kw)


def _controller_name(controller) -> str:
    return getattr(controller, "name", type(controller).__name__)


def run_closed_loop(scenario: Scenario, controller, seed=None, *, duration=None, estimator: str = "ekf",
                    calm: bool = False, noise: bool | None = None, disturbances: bool | None = None,
                    delay_cycles: int = 0, dense_step: float = 0.5, ekf_config=None, ekf_overrides=None, P0=None,
                    reference=None, record_plans: bool = True, catch_errors: bool = True,
                    dropouts=()) -> ClosedLoopResult:
    """Fly a pull-up closed loop and record it.

    Parameters
    ----------
    scenario : Scenario
        The world, vehicle, actuators, sensors and success thresholds.
    controller : object
        Has ``step(t, x_hat) -> (UX, UW)``; see :mod:`sim.controllers`.
    seed : int, optional
        World seed (ocean and sensors); default ``scenario.run.seed``.
    duration : float, optional
        Manoeuvre time [s]; default ``scenario.run.duration``. The loop runs
        ``ceil(duration / cycle)`` cycles.
    estimator : {"ekf", "perfect"}
        The EKF on the sensors, or the true model state handed to the controller (tests).
    calm : bool
        Shorthand for ``noise=False, disturbances=False``.
    noise, disturbances : bool, optional
        Keep sensor noise / ocean disturbances (:func:`calm_scenario`); default True unless
        ``calm``.
    delay_cycles : int
        Extra cycles, >= 0, before a command acts (0: from the instant it is computed).
    dense_step : float
        Longest spacing of the dense truth record [s], > 0.
    ekf_config : EKFConfig, optional
        Default :func:`sim.scenario.estimator_config` of the (calmed) scenario.
    ekf_overrides : dict, optional
        EKFConfig fields to set on that default (ignored with ``ekf_config``), e.g.
        ``{"q_bW": ...}``; the value ``"scale:<f>"`` multiplies the default by ``f``.
    P0 : array_like, optional
        Initial covariance diagonal; default :func:`default_P0`.
    reference : object, optional
        The offline schedule, stored for plots; default ``controller.reference`` or
        ``controller.schedule`` if present.
    record_plans : bool
        Keep a copy of ``controller.plan`` after every step.
    catch_errors : bool
        Record an exception from the controller or the world in ``error`` and stop the run
        (the metrics then say so) instead of raising.
    dropouts : sequence of tuple
        Windows ``(t_start, t_end)`` or ``(t_start, t_end, channels)`` [s, manoeuvre time] in
        which the samples of ``channels`` (default all) never reach the estimator: a telemetry
        or sensor-bus outage on top of the scenario's random faults. Counted in
        ``world_counts["dropped"]``.

    Returns
    -------
    ClosedLoopResult
    """
    cfg = _check(scenario, controller, seed, duration, estimator, calm, noise, disturbances, delay_cycles,
                 dense_step, dropouts)
    world = World(cfg.scenario, seed=cfg.seed)
    ekf = _make_ekf(cfg, ekf_config, ekf_overrides, P0) if cfg.estimator == "ekf" else None
    rec = Recorder(world, cfg, ekf)
    _fly(world, ekf, controller, rec, cfg, record_plans, catch_errors)
    if reference is None:
        reference = getattr(controller, "reference", None) or getattr(controller, "schedule", None)
    return rec.result(controller, reference)


@dataclass(frozen=True)
class LoopSettings:
    """A closed loop's checked arguments (SI)."""

    scenario: Scenario
    seed: int
    duration: float
    estimator: str
    delay_cycles: int
    cycle: float
    n_cycles: int
    pieces: int
    windows: tuple


def _check(scenario, controller, seed, duration, estimator, calm, noise, disturbances, delay_cycles, dense_step,
           dropouts) -> LoopSettings:
    """The checks: every argument validated, the (calmed) scenario, the cycle count and recording pieces."""
    from glidermpc.checks import integer, real

    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a sim.scenario.Scenario, got {type(scenario).__name__}")
    if not callable(getattr(controller, "step", None)):
        raise TypeError("controller must have a step(t, x_hat) method")
    windows = []
    for d in dropouts:
        if not isinstance(d, (tuple, list)) or len(d) not in (2, 3):
            raise ValueError(f"dropouts must be (t_start, t_end) or (t_start, t_end, channels) tuples, got {d!r}")
        windows.append((float(d[0]), float(d[1]), None if len(d) == 2 else tuple(d[2])))
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    delay_cycles = integer("delay_cycles", delay_cycles, 0)
    dense_step = real("dense_step", dense_step, 0.0, lo_open=True, unit="s")
    tf = real("duration", scenario.run.duration if duration is None else duration, 0.0, lo_open=True, unit="s")
    noise = (not calm) if noise is None else noise
    disturbances = (not calm) if disturbances is None else disturbances
    sc = calm_scenario(scenario, noise=noise, disturbances=disturbances) if not (noise and disturbances) else scenario
    seed = sc.run.seed if seed is None else int(seed)
    dt = sc.run.cycle
    return LoopSettings(scenario=sc, seed=seed, duration=float(tf), estimator=estimator, delay_cycles=delay_cycles,
                        cycle=dt, n_cycles=max(1, int(math.ceil(tf / dt - 1e-9))),
                        pieces=max(1, int(math.ceil(dt / dense_step - 1e-9))), windows=tuple(windows))


def _make_ekf(cfg: LoopSettings, ekf_config, ekf_overrides, P0):
    """The glider EKF on the nominal model, started on the nominal steady dive."""
    from glidermpc.glider.estimation import GliderEKF

    sc = cfg.scenario
    conf = ekf_config if ekf_config is not None else _scaled_config(sc, ekf_overrides or {})
    extra = [0.0] if conf.trim_bias else []
    x0_hat = np.concatenate([sc.boundary_states()[0], [sc.run.z0, 0.0, 0.0], extra])
    if P0 is None:
        P0 = default_P0(sc)
        if conf.trim_bias:
            P0 = np.append(P0, default_trim_sd(sc) ** 2)
    return GliderEKF(sc.model, x0_hat, np.asarray(P0, float), conf)


def default_trim_sd(scenario: Scenario) -> float:
    """Prior std of the EKF's trim offset b_X [m]: the [uncertainty] range's half-width, at least 0.1 mm."""
    lo, hi = scenario.uncertainty.ranges.get("xcm_offset", (0.0, 0.0))
    return max(1e-4, 0.5 * (hi - lo))


class Recorder:
    """The recorder: the truth at the cycle instants and densely, estimates, commands, timings."""

    def __init__(self, world: World, cfg: LoopSettings, ekf):
        self.world, self.cfg, self.ekf = world, cfg, ekf
        self.t = [0.0]
        self.xs = [world.model_state()]
        self.pos = [world.state[6:8].copy()]
        self.bl = [world.state[4]]
        self.ww = [self._water_w()]
        self.rho = [float(world.ocean.rho(world.state[7]))]
        self.samples = [{}]
        self.x_end = []
        self.t_fine, self.x_fine, self.pos_fine, self.bl_fine = [0.0], [self.xs[0]], [self.pos[0]], [self.bl[0]]
        self.x_hat, self.x_aug, self.P_diag, self.biases = [], [], [], []
        self.u_cmd, self.u_sent, self.u_app = [], [], []
        self.plans, self.times = [], []
        self.path = []                        # the plant's dense record of the cycle being flown
        self.n_dropped = 0
        self.error = None

    def _water_w(self):
        w = self.world
        return float(w.ocean.w(w.state[7], w.t, w.state[6]))

    def estimate(self, xh):
        self.x_hat.append(np.array(xh, float))
        if self.ekf is not None:
            self.x_aug.append(self.ekf.x.copy())
            self.P_diag.append(np.diag(self.ekf.P).copy())
            self.biases.append(self.ekf.biases)

    def command(self, u, elapsed, plan):
        self.u_cmd.append(u.copy())
        self.times.append(elapsed)
        if plan is not None:
            pt, pX, pU = plan
            self.plans.append((self.world.t, (np.array(pt, float), np.array(pX, float), np.array(pU, float))))

    def cycle(self, sent, applied):
        """After ``world.step``: the cycle's dense truth (from :attr:`path`) and the new instant."""
        w, plant = self.world, self.world.plant
        self.u_sent.append(np.asarray(sent, float).copy())
        self.u_app.append(applied.copy())
        S = np.array([s for _, s in self.path])       # the cycle's pieces, one model_state call
        X = plant.model_state(S)
        self.x_end.append(X[-1])
        for j in range(len(self.path) - 1):           # the cycle's end comes from the world
            self.t_fine.append(self.path[j][0])
            self.x_fine.append(X[j])
            self.pos_fine.append(S[j, 6:8])
            self.bl_fine.append(S[j, 4])
        self.path.clear()
        self.t.append(w.t)
        self.xs.append(w.model_state())
        self.pos.append(w.state[6:8].copy())
        self.bl.append(w.state[4])
        self.ww.append(self._water_w())
        self.rho.append(float(w.ocean.rho(w.state[7])))
        self.t_fine.append(w.t)
        self.x_fine.append(self.xs[-1])
        self.pos_fine.append(self.pos[-1])
        self.bl_fine.append(self.bl[-1])

    def drop(self, t, y):
        for t0, t1, chans in self.cfg.windows:
            if t0 <= t <= t1:
                keep = {c: v for c, v in y.items() if chans is not None and c not in chans}
                self.n_dropped += len(y) - len(keep)
                y = keep
        return y

    def result(self, controller, reference) -> ClosedLoopResult:
        """The result: every record as arrays, the counters, the controller's statistics."""
        ncyc = len(self.u_app)
        x_hat = list(self.x_hat)
        while len(x_hat) < ncyc + 1:                  # the estimate row of an aborted cycle
            x_hat.append(np.full(6, np.nan))
        stats = {}
        if isinstance(getattr(controller, "stats", None), dict):
            stats = {k_: (list(v) if isinstance(v, list) else (dict(v) if isinstance(v, dict) else v))
                     for k_, v in controller.stats.items()}
        ekf, cfg, w = self.ekf, self.cfg, self.world
        n_aug = ekf.dim_x if ekf is not None else 9
        arr = lambda a, n: np.array(a, float).reshape(-1, n) if len(a) else np.zeros((0, n))  # noqa: E731
        return ClosedLoopResult(
            scenario=cfg.scenario, controller=_controller_name(controller), seed=cfg.seed, estimator=cfg.estimator,
            delay_cycles=cfg.delay_cycles, duration=cfg.duration, t=np.array(self.t), x_true=arr(self.xs, 6),
            position=arr(self.pos, 2), bladder=np.array(self.bl), w_true=np.array(self.ww),
            x_cycle_end=arr(self.x_end, 6), x_hat=arr(x_hat[:ncyc + 1], 6),
            x_hat_aug=arr(self.x_aug[:ncyc + 1], n_aug) if ekf is not None else None,
            P_diag=arr(self.P_diag[:ncyc + 1], n_aug) if ekf is not None else None,
            u_cmd=arr(self.u_cmd[:ncyc], 2), u_sent=arr(self.u_sent, 2), u_applied=arr(self.u_app, 2),
            t_fine=np.array(self.t_fine), x_fine=arr(self.x_fine, 6), position_fine=arr(self.pos_fine, 2),
            bladder_fine=np.array(self.bl_fine), plans=self.plans,
            step_time_s=self.times[:max(ncyc, len(self.times))], controller_stats=stats,
            world_counts={**w.counts(), "dropped": self.n_dropped},
            ekf_counts={c: dict(v) for c, v in ekf.counts.items()} if ekf is not None else None,
            reference=reference, error=self.error, completed_cycles=ncyc, draw=w.draw,
            ekf_biases=list(self.biases), samples=list(self.samples), density=np.array(self.rho))


def _fly(world: World, ekf, controller, rec: Recorder, cfg: LoopSettings, record_plans: bool,
         catch_errors: bool) -> None:
    """The loop: ``ekf.step`` -> ``controller.step`` -> ``world.step``, once per cycle."""
    dt = cfg.cycle
    wants_aug = getattr(controller, "estimate", "model") == "augmented"
    needs_depth = getattr(controller, "needs_depth", False)
    pending = [np.zeros(2)] * cfg.delay_cycles
    y, applied = {}, np.zeros(2)

    def estimate(t):
        if ekf is None:
            xh = world.model_state()
            rec.estimate(xh)
            return xh, None
        ekf.step(t, y, applied)
        xh = ekf.model_state
        rec.estimate(xh)
        return xh, ekf.x.copy()

    k = 0
    try:
        for k in range(cfg.n_cycles):
            t = k * dt
            xh, xa = estimate(t)
            c0 = time.perf_counter()
            if wants_aug:
                # an offset-free controller reads the filter's biases too (the truth's when perfect)
                arg = xa if xa is not None else _perfect_augmented(world)
            elif needs_depth:
                # a depth-limited MPC plans on the depth too: the filter's, or the truth's
                arg = np.append(xh, xa[6] if xa is not None else world.state[7])
            else:
                arg = xh
            u = np.asarray(controller.step(t, np.array(arg, float)), dtype=float)
            elapsed = time.perf_counter() - c0
            if u.shape != (2,) or not np.all(np.isfinite(u)):
                raise ValueError(f"controller returned {u!r} at t = {t:g} s; expected two finite rates (UX, UW)")
            rec.command(u, elapsed, getattr(controller, "plan", None) if record_plans else None)
            pending.append(u)
            sent = pending.pop(0)
            y, applied = world.step(sent, pieces=cfg.pieces, path=rec.path)
            y = rec.drop(world.t, y)
            rec.cycle(sent, applied)
            rec.samples.append(dict(y))
        else:
            k = cfg.n_cycles
        estimate(world.t)
    except Exception as exc:                          # noqa: BLE001 - recorded, the run reports it
        if not catch_errors:
            raise
        rec.error = f"{type(exc).__name__} at cycle {k} (t = {k * dt:g} s): {exc}"


def _perfect_augmented(world: World) -> np.ndarray:
    """The true state in the trim-augmented EKF's order (W, Xcm as the instruments imply them)."""
    x = world.model_state()
    tr = world.plant.config
    xcm_b = x[5] - tr.xcm_offset
    W_b = -world.scenario.vehicle.g * world.scenario.pump.rho_ref * world.state[4]
    return np.array([x[0], x[1], x[2], x[3], W_b, xcm_b, world.state[7],
                     float(world.ocean.w(world.state[7], world.t, world.state[6])), x[4] - W_b, tr.xcm_offset])
