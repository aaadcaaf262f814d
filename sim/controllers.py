"""Controllers for the closed loop, all with the verb ``step(t, x_hat) -> (UX [m/s], UW [N/s])``.

* :class:`OpenLoopReplay`: the offline optimum's controls replayed by the clock, blind to the
  estimate.
* :class:`SlocumPD`: today's practice (docs/sources.md): the pump at the report's fixed rate all
  along, a pitch set-point change from the dive's to the climb's pitch at the inflexion, held by a
  deadbanded PD loop on the battery position like the Slocum's.
* :class:`MPCController`: the receding-horizon MPC of :mod:`glidermpc.ocp.mpc` behind the same verb.

:func:`make_controller` builds any of them by name for a scenario.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["OpenLoopReplay", "SlocumPD", "MPCController", "OffsetFreeMPC", "ShiftedModel", "make_controller",
           "CONTROLLERS"]

#: Controller names of :func:`make_controller` and ``glidermpc simulate --controller``.
CONTROLLERS = ("mpc", "open-loop", "slocum-pd")

INCH = 0.0254


def _check_cycle(cycle):
    if isinstance(cycle, bool) or not isinstance(cycle, (int, float)) or not math.isfinite(cycle) or cycle <= 0:
        raise ValueError(f"cycle must be a finite number of seconds > 0, got {cycle!r}")
    return float(cycle)


class OpenLoopReplay:
    """Replay a schedule's controls by time, whatever the estimate says.

    The actuators hold a rate over each cycle, so the command at ``t`` is the schedule's mean
    control over ``[t, t + cycle]`` (exact: midpoint rule between the schedule's nodes, where
    its control is linear or constant). Then each cycle ends with the schedule's battery
    position and net weight, as far as the actuators allow. After ``tf`` it commands zero rates.

    Parameters
    ----------
    schedule : Result
        The offline plan (rigid body: controls UX [m/s], UW [N/s]).
    cycle : float
        Flight-computer cycle [s].
    """

    name = "open-loop"

    def __init__(self, schedule, cycle: float):
        if not callable(getattr(schedule, "control_at", None)):
            raise TypeError("schedule must have control_at(t) (a glidermpc Result)")
        self.schedule = schedule
        self.reference = schedule
        self.cycle = _check_cycle(cycle)
        self.tf = float(schedule.t[-1])
        self._nodes = np.asarray(schedule.t, float)

    def mean_control(self, a: float, b: float) -> np.ndarray:
        """The schedule's mean control over ``[a, b]`` (zero outside ``[0, tf]``).

        Parameters
        ----------
        a, b : float
            Window [s], ``a < b``.
        """
        lo, hi = max(a, 0.0), min(b, self.tf)
        if hi <= lo:
            return np.zeros(2)
        inner = self._nodes[(self._nodes > lo) & (self._nodes < hi)]
        br = np.concatenate([[lo], inner, [hi]])
        mid = 0.5 * (br[:-1] + br[1:])
        u = np.asarray(self.schedule.control_at(mid), float).reshape(len(mid), -1)
        return (u * np.diff(br)[:, None]).sum(axis=0) / (b - a)

    def step(self, t, x_hat):
        """The command for the cycle starting at ``t``.

        Parameters
        ----------
        t : float
            Manoeuvre time [s].
        x_hat : array_like
            Ignored (open loop).
        """
        return self.mean_control(float(t), float(t) + self.cycle)


class SlocumPD:
    """Today's practice: pump at a fixed rate to the climb volume, pitch set-point change, deadbanded PD.

    Pump: from t = 0 the bladder is driven at a fixed rate to the commanded climb volume (the
    nominal conversion; the flight computer does not know the density), then held. The default
    rate is the pump's own limit, as a Slocum pumps (docs/sources.md#inflexion: the pump swings
    for 12-18 s); ``pump_rate`` may set another (the report's ``(W_climb - W_dive) / tf``, say).

    Battery: the pitch set-point is the steady dive's pitch before ``switch_time`` (default 0) and
    the steady climb's after. Each cycle, when the pitch error ``e = theta - theta_ref`` exceeds the
    deadband, the battery is moved by ``kp * e + kd * de/dt`` (forward when the nose is too high),
    at most ``max_correction`` per cycle; inside the deadband it stays. The pitch rate is the
    difference of the last two pitch estimates over the cycle (the Slocum has no rate gyro).

    Defaults are the Slocum masterdata's (docs/sources.md): gain 3 in of battery per rad of pitch
    error (``u_pitch_ap_gain = -3`` with the error taken the other way round), D gain 1 in s/rad
    (``u_pitch_ap_dgain``), deadband 3 deg (``u_pitch_ap_deadband``), at most 0.2 in per
    correction (``u_pitch_max_delta_battpos``).

    Parameters
    ----------
    scenario : Scenario
        Supplies the glides, tf, cycle and the battery's mass ratio.
    kp : float
        Battery travel per pitch error [m/rad], >= 0.
    kd : float
        Battery travel per pitch rate [m s/rad], >= 0.
    deadband : float
        Pitch error below which nothing moves [rad], >= 0.
    max_correction : float
        Largest battery move per cycle [m], > 0.
    switch_time : float, optional
        When the set-point changes [s]; default 0: at the inflexion, together with the pump, as
        a Slocum does (docs/sources.md#inflexion).
    pump_rate : float, optional
        Fixed |UW| [N/s]; default the pump's rate limit ``g rho_ref pump.rate_max``.
    """

    name = "slocum-pd"

    def __init__(self, scenario, kp: float = 3.0 * INCH, kd: float = 1.0 * INCH, deadband: float = math.radians(3.0),
                 max_correction: float = 0.2 * INCH, switch_time=None, pump_rate=None):
        for key, v, lo in (("kp", kp, 0.0), ("kd", kd, 0.0), ("deadband", deadband, 0.0)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= lo):
                raise ValueError(f"{key} must be a finite number >= {lo}, got {v!r}")
        if not (isinstance(max_correction, (int, float)) and math.isfinite(max_correction) and max_correction > 0):
            raise ValueError(f"max_correction must be a finite number of metres > 0, got {max_correction!r}")
        self.scenario = scenario
        self.tf = scenario.run.duration
        self.cycle = scenario.run.cycle
        x0, xf = scenario.boundary_states()
        self.theta_dive, self.theta_climb = float(x0[2]), float(xf[2])
        self.kp, self.kd, self.deadband, self.max_correction = float(kp), float(kd), float(deadband), float(max_correction)
        self.switch_time = 0.0 if switch_time is None else float(switch_time)
        k = scenario.vehicle.g * scenario.pump.rho_ref
        self.pump_rate = abs(k * scenario.pump.rate_max if pump_rate is None else float(pump_rate))
        self.W_target = float(xf[4])
        self._W_cmd = float(x0[4])            # the bladder the flight computer has commanded so far
        self.ratio = scenario.battery.mass / scenario.vehicle.m
        self._last = None
        self.stats = {"corrections": 0, "deadband_holds": 0}

    def pitch_reference(self, t: float) -> float:
        """The pitch set-point at ``t`` [rad].

        Parameters
        ----------
        t : float
            Manoeuvre time [s].
        """
        return self.theta_dive if t < self.switch_time else self.theta_climb

    def step(self, t, x_hat):
        """The command for the cycle starting at ``t``.

        Parameters
        ----------
        t : float
            Manoeuvre time [s].
        x_hat : array_like
            Estimated model state; only the pitch ``x_hat[2]`` is used.
        """
        t = float(t)
        theta = float(np.asarray(x_hat, float)[2])
        e = theta - self.pitch_reference(t)
        rate = 0.0 if self._last is None or t <= self._last[0] else (theta - self._last[1]) / (t - self._last[0])
        self._last = (t, theta)
        ux = 0.0
        if abs(e) > self.deadband:
            move = float(np.clip(self.kp * e + self.kd * rate, -self.max_correction, self.max_correction))
            ux = self.ratio * move / self.cycle
            self.stats["corrections"] += 1
        else:
            self.stats["deadband_holds"] += 1
        dW = self.W_target - self._W_cmd
        uw = float(np.clip(dW / self.cycle, -self.pump_rate, self.pump_rate))
        self._W_cmd += uw * self.cycle
        return np.array([ux, uw])


class MPCController:
    """The receding-horizon MPC (:class:`glidermpc.ocp.mpc.MPC`) behind the loop's verb.

    Parameters
    ----------
    mpc : glidermpc.ocp.mpc.MPC
        The controller; its ``step``, ``plan``, ``stats`` and ``inject_failure`` are passed on.
    reference : Result, optional
        The offline schedule it tracks (for plots and metrics).
    """

    name = "mpc"

    def __init__(self, mpc, reference=None):
        self.mpc = mpc
        self.reference = reference if reference is not None else getattr(mpc, "reference", None)

    def step(self, t, x_hat):
        """The MPC's command for the cycle starting at ``t``.

        Parameters
        ----------
        t : float
            Manoeuvre time [s].
        x_hat : array_like
            Estimated model state (V, alpha, theta, q, W, Xcm).
        """
        return np.asarray(self.mpc.step(float(t), np.asarray(x_hat, float)), float)

    @property
    def needs_depth(self) -> bool:
        """True when the MPC has a depth limit: the loop then appends the depth to ``x_hat``."""
        return getattr(self.mpc, "path", None) is not None

    @property
    def plan(self):
        """The MPC's latest plan ``(t, X, U)``, or None."""
        return getattr(self.mpc, "plan", None)

    @property
    def stats(self):
        """The MPC's counters and timers."""
        return getattr(self.mpc, "stats", {})

    def inject_failure(self, n: int = 1):
        """Make the next ``n`` QP solves fail (passed to the MPC).

        Parameters
        ----------
        n : int
            Number of failing solves.
        """
        self.mpc.inject_failure(n=n)


class ShiftedModel:
    """A model translated in state space: ``f(xi, u) = base.f(xi + shift, u)`` (exact).

    The offset-free MPC plans in coordinates in which the estimated vehicle's own steady climb at
    the commanded pitch and bladder sits where the nominal plan's climb is: ``shift`` is the
    difference, updated every cycle from the filter's biases. Built lazily as a subclass of the
    engine's Model (see :func:`_shifted_model`).
    """


def _shifted_model(base):
    from glidermpc.glider.models import RigidBodyModel
    from glidermpc.glider.models.base import GliderModel

    class _Shifted(GliderModel, ShiftedModel):
        state_names = base.state_names
        state_units = base.state_units
        control_names = base.control_names
        control_units = base.control_units

        def __init__(self):
            self.base = base
            self.params = base.params
            self.x_scale = base.x_scale
            self.u_scale = base.u_scale
            kernels = base.kernels() if isinstance(base, RigidBodyModel) else None
            if kernels is not None:
                from glidermpc.glider.models import _compiled

                # the compiled kernels read the shift and b_Z after the rigid body's constants:
                # the controller's in-place updates of shift reach them through this view
                self._parameters = np.concatenate([kernels[2], np.zeros(base.n_x + 1)])
                self.shift = self._parameters[_compiled.SHIFT_OFFSET:_compiled.SHIFT_OFFSET + base.n_x]
                self._kernels = (*_compiled.shifted_kernels(), self._parameters)
            else:
                self._parameters = np.zeros(base.n_x + 1)
                self.shift = self._parameters[:base.n_x]
                self._kernels = None
            self.zcm_offset = 0.0          # b_Z [m]: flown as the centre of mass Xcm + b_Z tan(theta)
            for name in ("default_tracking_weights", "default_terminal_tol"):
                if hasattr(base, name):
                    setattr(self, name, getattr(base, name))

        @property
        def zcm_offset(self):
            return float(self._parameters[-1])

        @zcm_offset.setter
        def zcm_offset(self, value):
            self._parameters[-1] = value

        def kernels(self):
            return self._kernels

        def in_domain(self, x):
            return base.in_domain(np.asarray(x, float) + self.shift)

        def domain_message(self):
            return base.domain_message()

        def project_to_domain(self, X, reference=None):
            ref = None if reference is None else np.asarray(reference, float) + self.shift
            return base.project_to_domain(np.asarray(X, float) + self.shift, ref) - self.shift

        def _evaluate(self, x, u, jacobians):
            xe = x + self.shift
            bz = self.zcm_offset
            if not bz:
                return base._evaluate(xe, u, jacobians)
            tan = np.tan(xe[:, 2])
            xe[:, 5] += bz * tan
            f, A, B = base._evaluate(xe, u, jacobians)
            if A is not None:
                A = A.copy()
                A[:, :, 2] += A[:, :, 5] * (bz * (1.0 + tan * tan))[:, None]
            return f, A, B

        def speed(self, x):
            return base.speed(np.asarray(x, float) + self.shift)

        def flight_path_angle(self, x):
            return base.flight_path_angle(np.asarray(x, float) + self.shift)

        def flight_path_angle_gradient(self):
            return base.flight_path_angle_gradient()

        def net_weight(self, x):
            return base.net_weight(np.asarray(x, float) + self.shift)

    model = _Shifted()
    model.speed_index = base.speed_index
    return model


class OffsetFreeMPC:
    """Offset-free MPC: the MPC on the nominal plan, in coordinates the filter's biases correct.

    The filter learns what the plan got wrong: a net-weight bias ``b_W`` (ballast, density,
    drag, all seen as weight) and a pitch-trim offset ``b_X``. Each cycle this controller

    1. forms the estimated true state ``x = x_b + (0, 0, 0, 0, b_W, b_X)`` (``x_b``: W and Xcm as
       bladder and battery imply them);
    2. finds the estimated vehicle's steady climb ``x*`` at the commanded climb pitch and the
       commanded bladder (W = W_climb + b_W; :func:`sim.trim.steady_at_pitch`);
    3. hands the MPC ``xi = x - s`` with ``s = x* - x_f`` and plans on ``f(xi + s)`` (the
       nominal model translated, exact), so that reaching the plan's climb ``x_f`` in ``xi`` is
       reaching the commanded pitch and bladder on the real vehicle.

    It tracks the plan on the bladder's clock (:meth:`_clock`): the plan's own time while the
    bladder keeps up with it, held back when the pump lags by more than a cycle of its travel, so
    the pitch never runs ahead of the buoyancy. It reads the filter's full estimate
    (``estimate = "augmented"``: the loop hands it ``TRIM_STATES``).

    :func:`make_controller` gives its MPC the stall margin tightened by what the model may be
    wrong by (:func:`sim.planning.robust_alpha_margin`); the offline plan keeps a tube inside that
    (:func:`sim.planning.plan_alpha_margin`).

    Parameters
    ----------
    mpc : glidermpc.ocp.mpc.MPC
        Built on a problem whose model is a :class:`ShiftedModel`.
    scenario : Scenario
        The nominal scenario (commanded climb).
    reference : Result, optional
        The offline schedule.
    """

    name = "mpc"
    estimate = "augmented"

    def __init__(self, mpc, scenario, reference=None):
        if not isinstance(mpc.problem.model, ShiftedModel):
            raise TypeError("OffsetFreeMPC needs an MPC whose problem model is a ShiftedModel")
        self.mpc = mpc
        self.model = mpc.problem.model
        self.reference = reference if reference is not None else getattr(mpc, "reference", None)
        self.xf = np.asarray(mpc.problem.xf, float)
        self.scenario = scenario
        self.bias_log = []
        self.clock_log = []
        self._tau = 0.0
        self._progress = None
        ref = self.reference
        if ref is not None and getattr(ref, "X", None) is not None:
            tt = np.linspace(0.0, float(ref.t[-1]), max(2, int(np.ceil(float(ref.t[-1]) / 0.05)) + 1))
            W = np.atleast_2d(ref.state_at(tt))[:, 4]
            span = float(W[-1] - W[0])
            if abs(span) > 1e-9:
                p = np.maximum.accumulate((W - W[0]) / span)
                # the slack: what the pump moves in one cycle at its rate limit, as a fraction
                slack = abs(float(mpc.problem.u_hi[1])) * mpc.settings.cycle / abs(span)
                self._progress = (tt, p, float(W[0]), span, slack)

    def _clock(self, t, W):
        """The reference time the MPC tracks: ``t``, or, when the bladder lags the plan by more
        than the pump moves in a cycle (a pump slower than the plan's, a target out of reach),
        the plan's time at the bladder's progress plus a cycle, never going back.

        The plan pitches to the climb only as its bladder turns the glider light; tracked by the
        clock with a bladder behind it, the MPC pitches up a glider that is still heavy, which
        then flies at an angle of attack its filter loses (the 2 cc/s pump of
        tests/test_closed_loop.py: 13.4 deg against the 7 deg margin). On the bladder's clock the
        pitch waits for the buoyancy, as a pilot's would."""
        if self._progress is None:
            return t
        tt, p, W0, span, slack = self._progress
        p_now = (W - W0) / span
        if p_now >= float(np.interp(t, tt, p)) - slack:
            tau = t
        else:
            k = int(np.searchsorted(p, p_now, side="left"))
            tau = min(t, float(tt[min(k, tt.size - 1)]) + self.mpc.settings.cycle)
        self._tau = max(self._tau, tau)
        return self._tau

    def _shift(self, bW, bX, bZ=0.0):
        from .trim import steady_at_pitch

        xs = steady_at_pitch(self.model.base, self.xf[2], self.xf[4] + bW, guess=self.xf + [0, 0, 0, 0, bW, bX])
        if xs is None:
            xs = self.xf + np.array([0, 0, 0, 0, bW, bX])
        xs = np.array(xs, float)
        xs[5] -= bZ * np.tan(self.xf[2])         # the battery's Xcm that, with b_Z, balances at the climb pitch
        return xs - self.xf

    def step(self, t, x_aug):
        """The command for the cycle starting at ``t`` from the filter's full estimate.

        Parameters
        ----------
        t : float
            Time at the start of the cycle [s].
        x_aug : array_like
            The filter's estimate in :data:`~glidermpc.glider.estimation.TRIM_STATES` order (V [m/s],
            alpha [rad], theta [rad], q [rad/s], W [N], Xcm [m], z [m], w [m/s], b_W [N], b_X [m]);
            missing biases are taken as 0.
        """
        x_aug = np.asarray(x_aug, float)
        bW = float(x_aug[8]) if x_aug.size > 8 else 0.0
        bX = float(x_aug[9]) if x_aug.size > 9 else 0.0
        bZ = float(x_aug[10]) if x_aug.size > 10 else 0.0         # EKFConfig.zcm_bias
        x = x_aug[:6].copy()
        x[4] += bW
        x[5] += bX
        s = self._shift(bW, bX, bZ)
        self.model.shift[:] = s
        self.model.zcm_offset = bZ
        self.bias_log.append((float(t), bW, bX))
        xi = x - s
        if getattr(self.mpc, "path", None) is not None:
            xi = np.append(xi, x_aug[6])          # a depth-limited MPC plans on the filter's depth too
        tau = self._clock(float(t), float(x_aug[4]))      # W as the bladder reading implies it
        self.clock_log.append((float(t), tau))
        return np.asarray(self.mpc.step(tau, xi), float)

    @property
    def plan(self):
        plan = getattr(self.mpc, "plan", None)
        if plan is None:
            return None
        pt, pX, pU = plan
        pX = np.array(pX, float)
        pX[:, :6] += self.model.shift                          # in the vehicle's coordinates
        return pt, pX, pU

    @property
    def stats(self):
        return getattr(self.mpc, "stats", {})

    def inject_failure(self, n: int = 1):
        """Make the next ``n`` QP solves fail (passed to the MPC).

        Parameters
        ----------
        n : int
            Number of failing solves.
        """
        self.mpc.inject_failure(n=n)


def make_controller(name: str, scenario, schedule=None, problem=None, mpc_settings=None, delay_cycles: int = 0,
                    depth_max=None, offset_free=True):
    """Build a controller by name for a scenario.

    Parameters
    ----------
    name : {"mpc", "open-loop", "slocum-pd"}
        Which controller.
    scenario : Scenario
        The scenario flown.
    schedule : Result, optional
        The offline optimum (needed by ``mpc`` and ``open-loop``; built with
        :func:`sim.planning.offline_schedule` when absent).
    problem : OptimalControlProblem, optional
        The MPC's problem (actuator limits as bounds); default
        :func:`sim.planning.offline_problem`.
    mpc_settings : MPCSettings, optional
        The MPC's settings; default ``MPCSettings(cycle=scenario.run.cycle,
        delay_cycles=delay_cycles)``. Its cycle must be the scenario's.
    delay_cycles : int
        The loop's command delay in cycles, which the default MPC predicts over.
    depth_max : float, optional
        Depth limit [m, positive down] of the default MPC.
    offset_free : bool, optional
        The MPC as :class:`OffsetFreeMPC` (default, with or without a depth limit); False:
        the plain MPC on ``x_hat``.

    The MPC's |alpha| bound is :func:`sim.planning.robust_alpha_margin` at the schedule's lowest
    speed (the stall margin less the lift-slope, weight and turbulence allowances), never below
    the schedule's own peak |alpha| nor above the problem's bound.

    Returns
    -------
    object
        A controller with ``step(t, x_hat)``.
    """
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {name!r}")
    if name == "slocum-pd":
        return SlocumPD(scenario)
    from .planning import offline_problem, offline_schedule

    if problem is None:
        problem = offline_problem(scenario)
    if schedule is None:
        schedule = offline_schedule(scenario, problem=problem)
    if name == "open-loop":
        return OpenLoopReplay(schedule, scenario.run.cycle)
    from glidermpc.glider.models.depth import depth_limit
    from glidermpc.ocp.mpc import MPC, MPCSettings

    settings = mpc_settings if mpc_settings is not None else MPCSettings(cycle=scenario.run.cycle,
                                                                         delay_cycles=delay_cycles)
    if getattr(schedule, "X", None) is not None:
        # the stall margin tightened in the prediction by what the model may be wrong by
        # (sim.planning.robust_alpha_margin), never looser than the problem's own bound
        from .planning import robust_alpha_margin, with_alpha_bound

        a_r = robust_alpha_margin(scenario, float(np.min(np.asarray(schedule.X)[:, 0])))
        a_r = max(a_r, float(np.max(np.abs(np.asarray(schedule.X)[:, 1]))))     # the plan stays flyable
        if a_r < problem.x_hi[1]:
            problem = with_alpha_bound(problem, a_r)
    if abs(settings.cycle - scenario.run.cycle) > 1e-12:
        raise ValueError(f"mpc_settings.cycle = {settings.cycle!r} s must be the scenario's cycle "
                         f"{scenario.run.cycle!r} s (the plan's first interval is the held command)")
    if offset_free:
        shifted = _shifted_model(problem.model)
        path = depth_limit(shifted, depth_max) if depth_max is not None else None
        mpc = MPC(problem.replace(model=shifted), schedule, settings=settings, path=path)
        return OffsetFreeMPC(mpc, scenario, reference=schedule)
    path = depth_limit(problem.model, depth_max) if depth_max is not None else None
    mpc = MPC(problem, schedule, settings=settings, path=path)
    return MPCController(mpc, reference=schedule)
