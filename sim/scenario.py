"""Scenarios as TOML files, validated when loaded.

A scenario file has the sections ``[scenario]``, ``[vehicle]``, ``[run]``, ``[pump]``,
``[battery]``, ``[sensors.<channel>]``, ``[ocean]``, ``[plant]`` and ``[success]`` (the
thresholds a closed-loop run must meet, :class:`SuccessConfig`). Every key but the
vehicle's names its unit in its suffix (``rate_max_ccps``, ``travel_max_in``, ``alpha_deg``,
``noise_cm``...); values are converted to SI on loading. ``[vehicle]`` takes
:class:`~glidermpc.glider.params.GliderParams` field names with SI values. An unknown key, a known
quantity with a unit it does not accept, a wrong type or a value below its minimum (a negative
rate, say) raises ``ValueError`` naming the key.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from glidermpc.glider.models import RigidBodyModel
from glidermpc.glider.params import GliderParams
from glidermpc.glider.steady import steady_glide, steady_state

from .actuators import BatteryConfig, PumpConfig
from .ocean import OceanConfig, unit_field
from .plant import PlantConfig
from .sensors import SensorsConfig
from .uncertainty import UncertaintyConfig, parse_uncertainty

__all__ = ["RunConfig", "SuccessConfig", "Scenario", "load_scenario", "scenario_from_dict", "estimator_config", "SCENARIO_DIR",
           "UNIT_SUFFIXES"]

SCENARIO_DIR = Path(__file__).parent / "scenarios"

#: For each SI unit, the key suffixes accepted in TOML files and their factor to SI.
UNIT_SUFFIXES = {
    "m": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "in": 0.0254},
    "m/s": {"mps": 1.0, "cmps": 1e-2, "mmps": 1e-3, "inps": 0.0254},
    "m^3": {"m3": 1.0, "l": 1e-3, "cc": 1e-6},
    "m^3/s": {"m3ps": 1.0, "ccps": 1e-6},
    "rad": {"rad": 1.0, "deg": math.pi / 180.0},
    "rad/s": {"radps": 1.0, "degps": math.pi / 180.0},
    "s": {"s": 1.0},
    "kg": {"kg": 1.0, "g": 1e-3},
    "kg/m^3": {"kgm3": 1.0},
    "kg/m^4": {"kgm4": 1.0},
    "1/s": {"ps": 1.0},
    "1/Pa": {"ppa": 1.0},
    "N": {"N": 1.0},
}


@dataclass(frozen=True)
class RunConfig:
    """What is flown: the steady glides, where, for how long, with which flight-computer cycle."""

    speed: float = unit_field(0.77, "m/s", "speed of the steady glides before and after", 1e-6)
    alpha: float = unit_field(math.radians(4.3), "rad", "dive angle of attack; the climb uses -alpha")
    xcm_trim: float = unit_field(0.0, "m", "centre of mass with the battery at zero")
    z0: float = unit_field(20.0, "m", "initial depth (the deepest ocean is 11 km)", 0.0, 11_000.0)
    x0: float = unit_field(0.0, "m", "initial range")
    cycle: float = unit_field(4.0, "s", "flight-computer cycle", 1e-6)
    duration: float = unit_field(60.0, "s", "manoeuvre time tf", 0.0)
    seed: int = unit_field(0, "int", "random seed of ocean and sensors", 0)


@dataclass(frozen=True)
class SuccessConfig:
    """What a closed-loop pull-up must achieve to count as a success (all must hold).

    As a pilot means it (docs/sources.md#success): no stall (|alpha| beyond ``alpha_margin`` for
    at most ``time_beyond_margin_max``), the commanded climb pitch and bladder volume (the steady
    climb of ``[run]`` on the nominal vehicle: what the flight computer is told) reached by
    ``settle`` and held to tf within ``theta_tol`` and ``buoyancy_tol``, and the depth overshoot
    bounded. V, alpha and W are outcomes on a vehicle the planner got wrong: reported, and only
    required when their optional tolerances are set.
    """

    alpha_margin: float = unit_field(math.radians(7.0), "rad",
                                     "stall margin: |alpha| must stay at or below it (docs/sources.md#stall, assumed)", 1e-6)
    time_beyond_margin_max: float = unit_field(0.0, "s", "time |alpha| may spend beyond the margin", 0.0)
    theta_tol: float = unit_field(math.radians(2.0), "rad",
                                  "largest |theta - theta_climb| about the commanded climb pitch, from settle to tf", 0.0)
    buoyancy_tol: float = unit_field(10e-6, "m^3",
                                     "largest |bladder - commanded climb bladder|, from settle to tf", 0.0)
    settle: float = unit_field(math.inf, "s", "time from which pitch and bladder must hold (default: at tf only)",
                               0.0)
    depth_overshoot_max: float = unit_field(1000.0, "m", "largest depth below the start depth", 0.0)
    V_tol: float = unit_field(math.inf, "m/s", "largest |V(tf) - V_climb| (optional; off by default)", 0.0)
    alpha_tol: float = unit_field(math.inf, "rad", "largest |alpha(tf) - alpha_climb| (optional; off)", 0.0)
    W_tol: float = unit_field(math.inf, "N", "largest |W(tf) - W_climb| of the true net weight (optional; off)",
                              0.0)


@dataclass(frozen=True)
class OG1Config:
    """Where and when the simulated flight happens, for its OG1 file (docs/sources.md#og1)."""

    epoch: str = unit_field("2024-06-01T00:00:00Z", "str", "UTC time of the manoeuvre's start (ISO 8601)")
    origin_lat: float = unit_field(math.radians(54.0), "rad", "latitude of the start")
    origin_lon: float = unit_field(math.radians(7.0), "rad", "longitude of the start")
    heading: float = unit_field(0.0, "rad", "heading of the glide, clockwise from north")
    platform_depth_rating: float = unit_field(200.0, "m", "the glider's depth rating", 0.0)

    def meta(self, name: str = "", serial: str = "unit_000"):
        """An :class:`glidermpc.glider.og1.OG1Meta` for this scenario."""
        from datetime import datetime

        from glidermpc.glider.og1 import OG1Meta

        epoch = datetime.fromisoformat(self.epoch.replace("Z", "+00:00"))
        return OG1Meta(epoch=epoch, origin_lat=math.degrees(self.origin_lat), origin_lon=math.degrees(self.origin_lon),
                       heading=math.degrees(self.heading), platform_serial=serial,
                       platform_depth_rating=int(round(self.platform_depth_rating)),
                       internal_mission_identifier=name, comment=f"glidermpc scenario {name}")


@dataclass(frozen=True)
class Scenario:
    """A complete closed-loop setting (all SI)."""

    name: str = "default"
    description: str = ""
    vehicle: GliderParams = field(default_factory=GliderParams)
    run: RunConfig = field(default_factory=RunConfig)
    pump: PumpConfig = field(default_factory=PumpConfig)
    battery: BatteryConfig = field(default_factory=BatteryConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    ocean: OceanConfig = field(default_factory=OceanConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    success: SuccessConfig = field(default_factory=SuccessConfig)
    uncertainty: UncertaintyConfig = field(default_factory=UncertaintyConfig)
    og1: "OG1Config" = None

    def __post_init__(self):
        if self.og1 is None:
            object.__setattr__(self, "og1", OG1Config())

    @property
    def model(self) -> RigidBodyModel:
        """The nominal rigid-body model."""
        return RigidBodyModel(self.vehicle)

    def glide(self, which: str = "dive"):
        """The steady glide at the start (``"dive"``) or the end (``"climb"``)."""
        a = self.run.alpha if which == "dive" else -self.run.alpha
        return steady_glide(self.model, self.run.speed, a)

    def boundary_states(self):
        """Model states (V, alpha, theta, q, W, Xcm) of the initial and final steady glides."""
        return (steady_state(self.model, self.run.speed, self.run.alpha),
                steady_state(self.model, self.run.speed, -self.run.alpha))

    def check_reachable(self) -> None:
        """Raise ValueError if pump or battery cannot reach either steady glide."""
        ratio = self.battery.mass / self.vehicle.m
        for which in ("dive", "climb"):
            gl = self.glide(which)
            vb = -gl.W / (self.vehicle.g * self.pump.rho_ref)
            xb = (gl.Xcm - self.run.xcm_trim) / ratio
            if not self.pump.volume_min <= vb <= self.pump.volume_max:
                raise ValueError(f"scenario {self.name!r}: the {which} glide needs bladder {vb * 1e6:.1f} cc, "
                                 f"outside pump.volume [{self.pump.volume_min * 1e6:.1f}, "
                                 f"{self.pump.volume_max * 1e6:.1f}] cc")
            if not self.battery.travel_min <= xb <= self.battery.travel_max:
                raise ValueError(f"scenario {self.name!r}: the {which} glide needs battery {xb / 0.0254:.3f} in, "
                                 f"outside battery.travel [{self.battery.travel_min / 0.0254:.3f}, "
                                 f"{self.battery.travel_max / 0.0254:.3f}] in")


def _build(cls, table, where: str):
    """Build dataclass ``cls`` from a TOML table, converting units; errors name the key."""
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table, got {type(table).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    base = None
    for key, value in table.items():
        name = f"{where}.{key}"
        if cls is GliderParams and key == "preset":
            from glidermpc.glider.vehicle_file import load_vehicle

            try:
                base = load_vehicle(_plain(value, name, str))
            except (FileNotFoundError, KeyError, ValueError) as exc:
                raise ValueError(f"{name} = {value!r}: {exc}") from None
            continue
        if cls is GliderParams:
            if key not in fields:
                raise ValueError(f"unknown key {name!r} (vehicle keys are GliderParams fields, SI values: "
                                 f"{sorted(fields)})")
            values[key] = _plain(value, name, str if key == "pitch_damping" else float)
            continue
        fname, factor = _resolve(fields, key, name)
        f = fields[fname]
        unit = f.metadata.get("unit", "-")
        if unit == "section":
            values[fname] = _build(type(f.default), value, name)
            continue
        kind = {"int": int, "bool": bool, "str": str}.get(unit, float)
        if fname == "platform_depth_rating" and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        v = _plain(value, name, kind)
        if kind is float:
            v = v * factor
            lo, hi = f.metadata.get("min"), f.metadata.get("max")
            if not math.isfinite(v):
                raise ValueError(f"{name} = {value!r} must be finite ({unit}, SI)")
            if lo is not None and v < lo:
                raise ValueError(f"{name} = {value!r} is below its minimum ({lo} {unit}, SI): "
                                 f"{f.metadata.get('doc', '')}")
            if hi is not None and v > hi:
                raise ValueError(f"{name} = {value!r} is above its maximum ({hi} {unit}, SI): "
                                 f"{f.metadata.get('doc', '')}")
        elif kind is int:
            lo, hi = f.metadata.get("min"), f.metadata.get("max")
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                raise ValueError(f"{name} = {value!r} must lie in [{lo}, {hi}]: {f.metadata.get('doc', '')}")
        values[fname] = v
    try:
        if base is not None:
            return base.replace(**values)
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from exc


def _resolve(fields, key, name):
    for fname, f in fields.items():
        unit = f.metadata.get("unit", "-")
        if unit in UNIT_SUFFIXES:
            if key.startswith(fname + "_") and key[len(fname) + 1:] in UNIT_SUFFIXES[unit]:
                return fname, UNIT_SUFFIXES[unit][key[len(fname) + 1:]]
        elif key == fname:
            return fname, 1.0
    for fname, f in fields.items():              # a known quantity with a wrong or missing unit
        unit = f.metadata.get("unit", "-")
        if unit in UNIT_SUFFIXES and (key == fname or key.startswith(fname + "_")):
            ok = ", ".join(f"{fname}_{s}" for s in UNIT_SUFFIXES[unit])
            raise ValueError(f"key {name!r} has a wrong or missing unit: {f.metadata.get('doc', '')} "
                             f"is in {unit}; write one of {ok}")
    known = []
    for fname, f in fields.items():
        unit = f.metadata.get("unit", "-")
        known.append(f"{fname}_{next(iter(UNIT_SUFFIXES[unit]))}" if unit in UNIT_SUFFIXES else fname)
    raise ValueError(f"unknown key {name!r}; known keys: {', '.join(known)}")


def _plain(value, name, kind):
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
        return float(value)
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if kind is bool and not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise ValueError(f"{name} must be a string, got {value!r}")
    return value


_SECTIONS = {"vehicle": GliderParams, "run": RunConfig, "pump": PumpConfig, "battery": BatteryConfig,
             "sensors": SensorsConfig, "ocean": OceanConfig, "plant": PlantConfig, "success": SuccessConfig, "og1": OG1Config}


def scenario_from_dict(data: dict, default_name: str = "scenario") -> Scenario:
    """Build and validate a :class:`Scenario` from parsed TOML.

    Parameters
    ----------
    data : dict
        Parsed TOML.
    default_name : str
        Name used when ``[scenario] name`` is absent.
    """
    kwargs = {}
    meta = data.get("scenario", {})
    for key in meta:
        if key not in ("name", "description"):
            raise ValueError(f"unknown key 'scenario.{key}' (known: name, description)")
    kwargs["name"] = _plain(meta.get("name", default_name), "scenario.name", str)
    kwargs["description"] = _plain(meta.get("description", ""), "scenario.description", str)
    for key, value in data.items():
        if key == "scenario":
            continue
        if key == "uncertainty":
            kwargs[key] = parse_uncertainty(value)
            continue
        if key not in _SECTIONS:
            raise ValueError(f"unknown section {key!r}; known: scenario, uncertainty, {', '.join(_SECTIONS)}")
        kwargs[key] = _build(_SECTIONS[key], value, key)
    sc = Scenario(**kwargs)
    if sc.pump.volume_min > sc.pump.volume_max:
        raise ValueError("pump.volume_min is above pump.volume_max")
    if sc.battery.travel_min > sc.battery.travel_max:
        raise ValueError("battery.travel_min is above battery.travel_max")
    sc.check_reachable()
    return sc


def load_scenario(name_or_path, vehicle=None) -> Scenario:
    """Load a scenario by name (a file in :data:`SCENARIO_DIR`) or from a path.

    Parameters
    ----------
    name_or_path : str or Path
        ``"report"``, ``"slocum-shallow"``, or a path to a ``.toml`` file.
    vehicle : str or Path, optional
        A vehicle file or preset (:func:`glidermpc.glider.vehicle_file.load_vehicle`) that
        replaces the scenario's ``[vehicle]`` table.

    Returns
    -------
    Scenario

    Raises
    ------
    ValueError
        On any invalid content, naming the offending key.
    """
    p = Path(name_or_path)
    if not p.suffix:
        p = SCENARIO_DIR / f"{name_or_path}.toml"
    if not p.exists():
        known = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
        raise FileNotFoundError(f"no scenario {str(name_or_path)!r} (shipped: {known})")
    with open(p, "rb") as fh:
        data = tomllib.load(fh)
    if vehicle is not None:
        data["vehicle"] = {"preset": str(vehicle)}
    return scenario_from_dict(data, default_name=p.stem)


def estimator_config(scenario: Scenario, **overrides):
    """An :class:`glidermpc.glider.estimation.EKFConfig` matched to a scenario's sensors and vehicle.

    Measurement noise is the sensor noise with the quantisation's variance (step^2 / 12) added.
    Process noise on V, alpha, w and b_W is sized from the scenario's turbulence, internal waves
    and pycnocline (a rough match of the filter's random walks to the ocean's variability). A
    scenario whose [uncertainty] table draws a Zcm offset gets the filter's Zcm-offset state.

    Parameters
    ----------
    scenario : Scenario
    **overrides
        EKFConfig fields to set explicitly.
    """
    from glidermpc.glider.estimation import EKFConfig

    s = scenario.sensors

    def eff(ch):
        return math.sqrt(ch.noise ** 2 + ch.resolution ** 2 / 12.0)

    # process noise from the ocean: turbulence kicks the flow-relative velocity by
    # 2 sigma^2 (1 - exp(-dt/tau)) per cycle; internal waves make w wander with time and depth;
    # crossing the pycnocline changes the net weight by g V_hull drho over about its thickness.
    oc, run, p = scenario.ocean, scenario.run, scenario.vehicle
    dt = run.cycle
    var_kick = 2.0 * oc.turbulence_rms ** 2 * (1.0 - math.exp(-dt / oc.turbulence_time_scale))
    q_V = max(1e-8, var_kick / dt)
    q_alpha = max(1e-8, var_kick / (run.speed ** 2 * dt))
    sink = run.speed * abs(math.sin(scenario.glide("dive").gamma))
    q_w = max(1e-6, 2.0 * oc.iw_rms ** 2 * (2 * math.pi / oc.iw_time_scale
                                             + 2 * math.pi * sink / oc.iw_vertical_scale))
    dW = p.g * p.m / oc.rho_surface * (abs(oc.pycnocline_drho) + abs(oc.rho_gradient) * 10.0)
    crossing = 2.0 * oc.pycnocline_thickness / max(sink, 1e-3)
    # a tenth of the walk that would cover the whole pycnocline's weight in one crossing at the
    # dive's sink rate: the pull-up itself moves about a metre vertically, and with the full walk
    # the bias soaks up the turbulence kicks (applied just before each sample), so the W estimate
    # zigzags cycle to cycle (0.115 N rms against 0.026 N in calm water) and a controller chases it
    q_bW = max(1e-5, 0.1 * dW ** 2 / crossing)
    kw = dict(q_V=q_V, q_alpha=q_alpha, q_w=q_w, q_bW=q_bW, noise_depth=eff(s.depth), noise_pitch=eff(s.pitch), noise_bladder=eff(s.bladder_volume),
              noise_battery=eff(s.battery_position), noise_speed=eff(s.speed),
              rho_ref=scenario.pump.rho_ref, battery_mass=scenario.battery.mass,
              xcm_trim=scenario.run.xcm_trim, trim_bias=True, max_substep=0.5, q_bX=1e-10)
    # trim_bias: the offset-free MPC needs the pitch-trim offset (q_bX: a drift of 0.08 mm over a
    # minute, a battery's slow creep); max_substep 0.5 s: the
    # fastest mode (about -2 1/s) needs no finer RK4 step over a 4 s cycle (docs/sources.md#numerics)
    lo, hi = scenario.uncertainty.ranges.get("zcm_offset", (0.0, 0.0))
    if hi > lo:
        # a Zcm error acts on the pitch balance as a trim offset whose sign flips from dive to
        # climb: the filter estimates it as a state of its own (prior: the range's standard
        # deviation, uniform), so that b_X's walk need not cover the flip
        kw.update(zcm_bias=True, zcm_sd=(hi - lo) / math.sqrt(12.0))
    kw.update(overrides)
    return EKFConfig(**kw)
