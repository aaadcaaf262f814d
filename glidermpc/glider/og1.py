"""Glider flights written as OceanGliders OG1 NetCDF (OG-1.0 format, CF-1.8, ACDD-1.3).

The library side only: nothing here imports :mod:`sim`. ``xarray``, ``netCDF4`` and ``gsw`` are
the optional extra ``og1`` and are imported inside the functions that need them.

A flight (:class:`OG1Flight`, or a plain mapping with the same keys) is a set of 1-D numpy
arrays of one length N, SI throughout:

=================== ========= ===================================================================
key                 unit      meaning
=================== ========= ===================================================================
``time``            s         time since ``meta.epoch``, strictly increasing
``depth``           m         depth below the surface, positive down
``pitch``           rad       pitch, positive nose up (the OG1/instrument convention)
``range``           m         horizontal distance over ground along ``meta.heading``
``density``         kg/m^3    in-situ water density at the glider
``pressure``        Pa        optional: sea pressure (absolute minus one atmosphere); when it is
                              not given, PRES is derived from depth and latitude with
                              ``gsw.p_from_z``
``bladder_volume``  m^3       optional: buoyancy-engine volume (positive displaces water); it
                              also tells the pump state to :func:`phase_from_flight`
``battery_position`` m        optional: battery (pitch mass) position, positive forward
``extra``                     optional: ``{NAME: (values, units, long_name)}`` on N_MEASUREMENTS
``truth``                     optional: a finer-step truth channel, ``{"time": t, name: values}``
                              (t in s since the epoch) written on its own dimension ``N_TRUTH``
                              as ``TRUTH_TIME`` and ``TRUTH_<NAME>``
``truth_units``               units of each truth array but ``time`` (required for each)
=================== ========= ===================================================================

The metadata (:class:`OG1Meta`) carries the epoch (a datetime, UTC), the origin's latitude and
longitude, the heading of the range axis and the platform, deployment and contributor
attributes OG1 asks for.

What is written (dimension ``N_MEASUREMENTS``):

* ``TIME`` in seconds since 1970-01-01T00:00:00Z (CF units and calendar, so xarray decodes it to
  datetime64); ``LATITUDE``/``LONGITUDE`` from range and heading about the origin on a flat
  earth (a local tangent plane on a sphere of the mean Earth radius, :data:`EARTH_RADIUS`: good to
  about 1e-3 of the distance over tens of kilometres, not for long missions);
* ``TIME_GPS``, ``LATITUDE_GPS``, ``LONGITUDE_GPS``: NaN underwater, a fix at the first sample
  (``meta.gps_at_start``) and wherever the glider is within ``meta.gps_surface_depth`` of the
  surface;
* ``DEPTH`` [m], ``PRES`` [dbar], ``DENSITY`` [kg m-3], ``PITCH`` [degrees, nose up];
  ``BLADDER_VOLUME`` [m3] and ``BATTERY_POSITION`` [m] when given (these two names are not in
  the OG1 vocabulary; OG1 allows extra variables);
* ``PHASE`` (2 descent, 5 inflexion, 1 ascent, 3 surfacing; :func:`phase_from_flight`),
  ``PHASE_QC`` (0, no QC applied), ``PROFILE_NUMBER``, ``PROFILE_DIRECTION``,
  ``SEGMENT_NUMBER``; a ``<PARAM>_QC`` of zeros (no QC applied) for each geophysical variable;
* scalars ``TRAJECTORY``, ``WMO_IDENTIFIER``, ``PLATFORM_MODEL``, ``PLATFORM_SERIAL_NUMBER``,
  ``PLATFORM_NAME``, ``PLATFORM_MAKER``, ``PLATFORM_DEPTH_RATING``, ``DEPLOYMENT_TIME``,
  ``DEPLOYMENT_LATITUDE``, ``DEPLOYMENT_LONGITUDE``;
* the OG1 global attributes (title, platform, id, Conventions, featureType, geospatial and time
  coverage, contributors, rtqc_method, start_date, date_created...).
"""
from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

__all__ = ["require_og1", "OG1Flight", "OG1Meta", "flight_to_og1", "write_og1", "phase_from_flight", "profile_numbers",
           "flat_earth_latlon", "EARTH_RADIUS", "PHASE_DESCENT", "PHASE_ASCENT", "PHASE_SURFACING",
           "PHASE_INFLEXION"]

#: Mean Earth radius [m] (IUGG) of the flat-earth positions.
EARTH_RADIUS = 6371008.8

#: OG1 PHASE codes (vocabularyCollection/phase.md).
PHASE_ASCENT = 1
PHASE_DESCENT = 2
PHASE_SURFACING = 3
PHASE_INFLEXION = 5

PHASE_VOCABULARY = ("https://github.com/OceanGlidersCommunity/OG-format-user-manual/blob/main/"
                    "vocabularyCollection/phase.md")
TIME_UNITS = "seconds since 1970-01-01T00:00:00Z"
OG1_VOCAB = "https://vocab.nerc.ac.uk/collection/OG1/current/"
_FILL_INT = -9999
_FILL_FLOAT = -9999.9
_QC_ATTRS = {
    "long_name": "quality flag",
    "valid_min": np.int8(0), "valid_max": np.int8(4),
    "flag_values": np.array([0, 1, 2, 3, 4], dtype=np.int8),
    "flag_meanings": "no_qc_performed good_data probably_good_data probably_bad_data bad_data",
    "comment": "0: no QC has been applied (simulated or unchecked data)",
}


def _need(module: str):
    try:
        return __import__(module)
    except ImportError as exc:                          # pragma: no cover - depends on the install
        raise ImportError(f"OG1 output needs {module!r}: install the optional extra, "
                          f"pip install 'glidermpc[og1]' (xarray, netCDF4, gsw)") from exc


def require_og1() -> None:
    """Refuse, before any work, when the OG1 writer's packages are missing.

    Raises
    ------
    ValueError
        One line naming the missing package and the extra that brings it.
    """
    from glidermpc.checks import require_extra

    require_extra("OG1 output", "og1", ("xarray", "netCDF4", "gsw"))


@dataclass
class OG1Flight:
    """A flight as 1-D arrays of one length, SI (see the module docstring for each name).

    Attributes
    ----------
    time : ndarray
        Time since the epoch [s], strictly increasing.
    depth : ndarray
        Depth [m], positive down.
    pitch : ndarray
        Pitch [rad], positive nose up.
    range : ndarray
        Horizontal distance over ground along the heading [m].
    density : ndarray
        In-situ water density [kg/m^3].
    pressure : ndarray or None
        Sea pressure [Pa]; derived from depth with gsw when None.
    bladder_volume : ndarray or None
        Buoyancy-engine volume [m^3], positive displaces water.
    battery_position : ndarray or None
        Battery position [m], positive forward.
    extra : dict or None
        ``{NAME: (values, units, long_name)}``: further variables on N_MEASUREMENTS.
    truth : dict or None
        A finer-step truth channel: ``{"time": t [s since the epoch], name: values, ...}``.
    truth_units : dict or None
        ``{name: units}`` for every truth array but ``time``.
    """

    time: np.ndarray
    depth: np.ndarray
    pitch: np.ndarray
    range: np.ndarray
    density: np.ndarray
    pressure: np.ndarray | None = None
    bladder_volume: np.ndarray | None = None
    battery_position: np.ndarray | None = None
    extra: dict | None = None
    truth: dict | None = None
    truth_units: dict | None = None

    _REQUIRED = ("time", "depth", "pitch", "range", "density")
    _OPTIONAL = ("pressure", "bladder_volume", "battery_position")

    @classmethod
    def from_mapping(cls, flight) -> "OG1Flight":
        """An :class:`OG1Flight` from another one or from a mapping with the documented keys."""
        if isinstance(flight, cls):
            return flight
        if not isinstance(flight, Mapping):
            raise TypeError(f"flight must be an OG1Flight or a mapping, got {type(flight).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = set(flight) - known
        if unknown:
            raise ValueError(f"unknown flight key(s) {sorted(unknown)}; known: {sorted(known)} "
                             f"(further variables go in 'extra')")
        missing = [k for k in cls._REQUIRED if flight.get(k) is None]
        if missing:
            raise ValueError(f"flight lacks {missing} (required: {list(cls._REQUIRED)})")
        return cls(**dict(flight))

    def __post_init__(self):
        n = None
        for name in self._REQUIRED + self._OPTIONAL:
            v = getattr(self, name)
            if v is None:
                continue
            a = np.asarray(v, dtype=float)
            if a.ndim != 1:
                raise ValueError(f"flight {name!r} must be 1-D, got shape {a.shape}")
            if n is None:
                n = a.size
            elif a.size != n:
                raise ValueError(f"flight {name!r} has {a.size} samples, time has {n}")
            setattr(self, name, a)
        if n is None or n < 3:
            raise ValueError("a flight needs at least 3 samples")
        if not np.all(np.isfinite(self.time)) or np.any(np.diff(self.time) <= 0):
            raise ValueError("flight 'time' must be finite and strictly increasing")
        for name, (vals, units, _long) in (self.extra or {}).items():
            if np.asarray(vals).shape != (n,):
                raise ValueError(f"extra {name!r} must have shape ({n},)")
            if not isinstance(units, str) or not units:
                raise ValueError(f"extra {name!r} needs units")
        if self.truth is not None:
            if "time" not in self.truth:
                raise ValueError("the truth channel needs its own 'time'")
            tt = np.asarray(self.truth["time"], dtype=float)
            units = self.truth_units or {}
            for name, vals in self.truth.items():
                if name == "time":
                    continue
                if np.asarray(vals).shape != tt.shape:
                    raise ValueError(f"truth {name!r} has shape {np.shape(vals)}, truth time {tt.shape}")
                if not units.get(name):
                    raise ValueError(f"truth {name!r} has no units (give truth_units[{name!r}])")

    @property
    def size(self) -> int:
        """Number of measurements N."""
        return self.time.size


@dataclass
class OG1Meta:
    """Mission metadata of an OG1 file.

    Only ``epoch`` and the origin are needed; the rest defaults to a simulated Slocum G2. Naive
    datetimes are taken as UTC.
    """

    epoch: datetime
    origin_lat: float
    origin_lon: float
    heading: float = 0.0                   # deg clockwise from north of the range axis
    platform_model: str = "Teledyne Webb Research Slocum G2"
    platform_model_vocabulary: str = "http://vocab.nerc.ac.uk/collection/B76/current/B7600001/"
    platform_maker: str = "Teledyne Webb Research"
    platform_maker_vocabulary: str = "http://vocab.nerc.ac.uk/collection/B75/current/ORG01077/"
    platform_serial: str = "unit_000"
    platform_name: str = "glidermpc-sim"
    platform_depth_rating: int = 200       # m
    wmo_id: str = "n/a"
    data_mode: str = "R"                   # OG1 data_mode vocabulary: R, P, A, D, M
    trajectory: str | None = None          # default <platform_serial>_<start YYYYmmddTHHMMSS>
    deployment_time: datetime | None = None  # default: epoch
    deployment_lat: float | None = None    # default: origin
    deployment_lon: float | None = None
    title: str = "OceanGliders trajectory file"
    summary: str = "Simulated underwater-glider flight (glidermpc closed-loop world)"
    institution: str = ""
    naming_authority: str = "glidermpc"
    internal_mission_identifier: str = ""
    project: str = ""
    program: str = ""
    network: str = ""
    site: str = ""
    contributor_name: str = ""
    contributor_email: str = ""
    contributor_id: str = ""
    contributor_role: str = "principal investigator"
    contributor_role_vocabulary: str = "https://vocab.nerc.ac.uk/collection/W08/current/"
    contributing_institutions: str = ""
    contributing_institutions_vocabulary: str = ""
    contributing_institutions_role: str = "operator"
    contributing_institutions_role_vocabulary: str = "https://vocab.nerc.ac.uk/collection/W08/current/"
    rtqc_method: str = "No QC applied"
    rtqc_method_doi: str = "n/a"
    comment: str = ""
    source: str = "glidermpc simulation"
    gps_at_start: bool = True              # a GPS fix at the first sample
    gps_surface_depth: float = 0.3         # m: a fix wherever depth <= this
    extra_attrs: dict = field(default_factory=dict)   # further global attributes

    def epoch_utc(self) -> datetime:
        """``epoch`` (time of t = 0) as an aware UTC datetime (a naive one is taken as UTC)."""
        return _utc(self.epoch)

    def start_string(self) -> str:
        """The UTC epoch as ``YYYYmmddTHHMMSS``."""
        return self.epoch_utc().strftime("%Y%m%dT%H%M%S")

    def trajectory_name(self) -> str:
        """``trajectory``, or by default ``<platform_serial>_<start YYYYmmddTHHMMSS>``."""
        return self.trajectory or f"{self.platform_serial}_{self.start_string()}"

    def dataset_id(self) -> str:
        """The dataset id ``<platform_serial>_<start YYYYmmddTHHMMSS>_<data_mode>``."""
        return f"{self.platform_serial}_{self.start_string()}_{self.data_mode}"


def _utc(dt: datetime) -> datetime:
    if not isinstance(dt, datetime):
        raise TypeError(f"expected a datetime, got {type(dt).__name__}")
    return dt.replace(tzinfo=timezone.utc) if dt.tzinfo is None else dt.astimezone(timezone.utc)


def flat_earth_latlon(range_m, heading_deg: float, lat0: float, lon0: float):
    """Latitude and longitude [deg] of points ``range_m`` along ``heading_deg`` from (lat0, lon0).

    Flat earth: a local tangent plane at the origin on a sphere of :data:`EARTH_RADIUS`.
    """
    r = np.asarray(range_m, dtype=float)
    h = math.radians(heading_deg)
    north, east = r * math.cos(h), r * math.sin(h)
    lat = lat0 + np.degrees(north / EARTH_RADIUS)
    lon = lon0 + np.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
    return lat, lon


def _window_slope(t, z, window):
    """Least-squares slope dz/dt over a centred window of ``window`` seconds (at least 3 samples)."""
    if window <= 0:
        return np.gradient(z, t)
    n = t.size
    c = np.concatenate(([0.0], np.cumsum(t)))
    cz = np.concatenate(([0.0], np.cumsum(z)))
    ctt = np.concatenate(([0.0], np.cumsum(t * t)))
    ctz = np.concatenate(([0.0], np.cumsum(t * z)))
    lo = np.searchsorted(t, t - window / 2, side="left")
    hi = np.searchsorted(t, t + window / 2, side="right")
    lo = np.minimum(lo, np.maximum(np.arange(n) - 1, 0))
    hi = np.maximum(hi, np.minimum(np.arange(n) + 2, n))
    m = hi - lo
    st, sz, stt, stz = c[hi] - c[lo], cz[hi] - cz[lo], ctt[hi] - ctt[lo], ctz[hi] - ctz[lo]
    var = stt - st * st / m
    return (stz - st * sz / m) / var


def phase_from_flight(time, depth, bladder_volume=None, *, rate_threshold: float = 0.01,
                      rate_window: float = 0.0, pump_rate_threshold: float = 1e-7,
                      surface_depth: float = 0.3) -> np.ndarray:
    """OG1 PHASE of each sample from the depth rate and, when known, the pump state.

    * within ``surface_depth`` [m] of the surface: 3 (surfacing);
    * while the pump moves (|dVb/dt| > ``pump_rate_threshold`` [m^3/s]): 5 (inflexion);
    * otherwise the commanded direction is the last pump movement's (pumping out, dVb > 0, is a
      climb; pumping in a dive) or, before any pump movement or without bladder data, the sign
      of the depth rate; the phase is 2 (descent) or 1 (ascent) while the depth rate exceeds
      ``rate_threshold`` [m/s] in the commanded direction, else 5 (inflexion: slowing, or still
      moving the old way after the pump reversed).

    Parameters
    ----------
    time, depth : array_like
        Time [s], depth [m, positive down].
    bladder_volume : array_like or None
        Buoyancy-engine volume [m^3].
    rate_threshold : float
        Smallest |dz/dt| [m/s] of a profile.
    rate_window : float
        Window [s] of the least-squares depth rate (0: centred differences).
    pump_rate_threshold : float
        Smallest |dVb/dt| [m^3/s] counted as pumping (1e-7 is 0.1 cc/s).
    surface_depth : float
        Depth [m] above which the glider is at the surface.

    Returns
    -------
    ndarray of int8
    """
    t = np.asarray(time, dtype=float)
    z = np.asarray(depth, dtype=float)
    rate = _window_slope(t, z, rate_window)
    pumping = np.zeros(t.size, dtype=bool)
    pump_dir = np.zeros(t.size)
    if bladder_volume is not None:
        dvb = np.gradient(np.asarray(bladder_volume, dtype=float), t)
        pumping = np.abs(dvb) > pump_rate_threshold
        pump_dir = np.where(pumping, np.sign(dvb), 0.0)
    phase = np.empty(t.size, dtype=np.int8)
    commanded = 0                          # +1 climb, -1 dive, 0 not yet known
    for i in range(t.size):
        if pumping[i]:
            commanded = int(pump_dir[i])
            phase[i] = PHASE_SURFACING if z[i] <= surface_depth else PHASE_INFLEXION
            continue
        if z[i] <= surface_depth:
            phase[i] = PHASE_SURFACING
            continue
        if commanded == 0:                 # no pump movement yet (or no bladder data)
            want = -1 if rate[i] > rate_threshold else (1 if rate[i] < -rate_threshold else 0)
        else:
            want = commanded
        if want == -1 and rate[i] > rate_threshold:
            phase[i] = PHASE_DESCENT
        elif want == 1 and rate[i] < -rate_threshold:
            phase[i] = PHASE_ASCENT
        else:
            phase[i] = PHASE_INFLEXION
    return phase


def profile_numbers(phase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PROFILE_NUMBER, PROFILE_DIRECTION and SEGMENT_NUMBER from PHASE (OG1 definitions).

    PROFILE_NUMBER is 1 at the first ascent or descent and grows by one each time a profile
    starts in the other direction, or in any direction after a surfacing; samples in neither
    state get the fill value -9999. PROFILE_DIRECTION is 1 descending, -1 ascending, else 0.
    SEGMENT_NUMBER is 1 at the start and grows by one each time the glider enters PHASE 3.
    """
    phase = np.asarray(phase)
    n = phase.size
    prof = np.full(n, _FILL_INT, dtype=np.int32)
    direction = np.zeros(n, dtype=np.int8)
    seg = np.empty(n, dtype=np.int32)
    current, last_dir, surfaced, segment = 0, 0, False, 1
    prev = None
    for i, p in enumerate(phase):
        if p == PHASE_SURFACING:
            if prev != PHASE_SURFACING and i > 0:
                segment += 1
            surfaced = True
        elif p in (PHASE_DESCENT, PHASE_ASCENT):
            d = 1 if p == PHASE_DESCENT else -1
            if d != last_dir or surfaced:
                current += 1
                last_dir, surfaced = d, False
            prof[i] = current
            direction[i] = d
        seg[i] = segment
        prev = p
    return prof, direction, seg


def _var(values, long_name, units=None, standard_name=None, **attrs):
    a = {"long_name": long_name}
    if standard_name:
        a["standard_name"] = standard_name
    if units is not None:
        a["units"] = units
    a.update(attrs)
    return ("N_MEASUREMENTS", values, a)


def flight_to_og1(flight, meta: OG1Meta, *, phase_kwargs: dict | None = None):
    """An OG1 :class:`xarray.Dataset` of a flight.

    Parameters
    ----------
    flight : OG1Flight or mapping
        The flight (keys and units in the module docstring).
    meta : OG1Meta
        Mission metadata (epoch, origin, heading, platform, deployment...).
    phase_kwargs : dict or None
        Keyword arguments of :func:`phase_from_flight`; ``surface_depth`` defaults to
        ``meta.gps_surface_depth``.

    Returns
    -------
    xarray.Dataset
        TIME, TIME_GPS and DEPLOYMENT_TIME are datetime64 in memory and are written as seconds
        since 1970-01-01 (their CF units sit in ``.encoding``).
    """
    xr = _need("xarray")
    gsw = _need("gsw")
    f = OG1Flight.from_mapping(flight)
    if not isinstance(meta, OG1Meta):
        raise TypeError(f"meta must be an OG1Meta, got {type(meta).__name__}")
    epoch = meta.epoch_utc()
    t_unix = epoch.timestamp() + f.time
    time64 = _datetime64(t_unix)
    lat, lon = flat_earth_latlon(f.range, meta.heading, meta.origin_lat, meta.origin_lon)
    if f.pressure is not None:
        pres = f.pressure / 1e4
        pres_comment = "sea pressure given by the flight (Pa / 1e4)"
    else:
        pres = np.asarray(gsw.p_from_z(-f.depth, lat), dtype=float)
        pres_comment = "derived from DEPTH and LATITUDE with gsw.p_from_z (TEOS-10)"
    pk = {"surface_depth": meta.gps_surface_depth}
    pk.update(phase_kwargs or {})
    phase = phase_from_flight(f.time, f.depth, f.bladder_volume, **pk)
    prof, direction, seg = profile_numbers(phase)

    fix = f.depth <= meta.gps_surface_depth
    if meta.gps_at_start:
        fix[0] = True
    lat_gps = np.where(fix, lat, np.nan)
    lon_gps = np.where(fix, lon, np.nan)
    time_gps = np.where(fix, time64, np.datetime64("NaT", "ns"))

    coords = "TIME LONGITUDE LATITUDE DEPTH"
    data = {
        "TIME": _var(time64, "Time elapsed since 1970-01-01T00:00:00Z", None, "time",
                     axis="T", ancillary_variables="TIME_QC", vocabulary=OG1_VOCAB + "TIME/",
                     comment=f"simulation time plus the epoch {epoch.isoformat()}"),
        "LATITUDE": _var(lat, "Latitude north (WGS84)", "degrees_north", "latitude", axis="Y",
                         valid_min=-90.0, valid_max=90.0, ancillary_variables="LATITUDE_QC",
                         vocabulary=OG1_VOCAB + "LAT/",
                         interpolation_methodology=(f"flat earth: range along heading "
                                                    f"{meta.heading:g} deg from the origin, "
                                                    f"sphere of radius {EARTH_RADIUS:g} m")),
        "LONGITUDE": _var(lon, "Longitude east (WGS84)", "degrees_east", "longitude", axis="X",
                          valid_min=-180.0, valid_max=180.0, ancillary_variables="LONGITUDE_QC",
                          vocabulary=OG1_VOCAB + "LON/",
                          interpolation_methodology=(f"flat earth: range along heading "
                                                     f"{meta.heading:g} deg from the origin, "
                                                     f"sphere of radius {EARTH_RADIUS:g} m")),
        "DEPTH": _var(f.depth, "Depth below surface of the water body", "m", "depth", axis="Z",
                      positive="down", valid_min=0.0, valid_max=10000.0, ancillary_variables="DEPTH_QC",
                      vocabulary=OG1_VOCAB + "DEPTH/"),
        "TIME_GPS": _var(time_gps, "time of each GPS location", None, "time",
                         ancillary_variables="TIME_GPS_QC",
                         comment="NaT underwater; a fix at the start and at the surface"),
        "LATITUDE_GPS": _var(lat_gps, "latitude of each GPS location", "degrees_north", "latitude",
                             valid_min=-90.0, valid_max=90.0, ancillary_variables="LATITUDE_GPS_QC"),
        "LONGITUDE_GPS": _var(lon_gps, "longitude of each GPS location", "degrees_east", "longitude",
                              valid_min=-180.0, valid_max=180.0, ancillary_variables="LONGITUDE_GPS_QC"),
        "PRES": _var(pres, "Pressure (spatial coordinate) exerted by the water body, zero at sea level",
                     "dbar", "sea_water_pressure", positive="down", ancillary_variables="PRES_QC",
                     vocabulary=OG1_VOCAB + "PRES/", coordinates=coords, comment=pres_comment),
        "DENSITY": _var(f.density, "In-situ density of the water body", "kg m-3", "sea_water_density",
                        ancillary_variables="DENSITY_QC", vocabulary=OG1_VOCAB + "DENSITY/",
                        coordinates=coords),
        "PITCH": _var(np.degrees(f.pitch), "Orientation (pitch) of measurement platform", "degrees",
                      "platform_pitch", ancillary_variables="PITCH_QC", vocabulary=OG1_VOCAB + "PITCH/",
                      coordinates=coords, comment="positive nose up"),
        "PHASE": _var(phase, "behavior of the glider at sea", None, None,
                      phase_vocabulary=PHASE_VOCABULARY, ancillary_variables="PHASE_QC",
                      phase_calculation_method=(
                          "3 within the surface depth; 5 while the pump moves; otherwise 2/1 while "
                          "the depth rate exceeds the threshold in the direction commanded by the last "
                          "pump movement (or by the depth rate before any), else 5 "
                          "(glidermpc.glider.og1.phase_from_flight)"),
                      phase_calculation_method_vocabulary="", coordinates=coords),
        "PHASE_QC": ("N_MEASUREMENTS", np.zeros(f.size, dtype=np.int8), dict(_QC_ATTRS)),
        "PROFILE_NUMBER": _var(prof, "Identifier of numbered profile within the dataset", None, None,
                               profile_number_calculation_method=profile_numbers.__doc__.split("\n\n")[1]
                               .replace("\n    ", " ").strip(), coordinates=coords),
        "PROFILE_DIRECTION": _var(direction, "Vertical direction of profile", None, None,
                                  profile_direction_calculation_method=(
                                      "PROFILE_DIRECTION is 1 when a glider is descending and -1 when "
                                      "the glider is ascending. Otherwise it is 0"), coordinates=coords),
        "SEGMENT_NUMBER": _var(seg, "Identifier of numbered segment within the dataset", None, None,
                               segment_number_calculation_method=(
                                   "SEGMENT_NUMBER is 1 at the start of a deployment and increments by 1 "
                                   "each time the glider enters the surface phase (PHASE=3)"),
                               coordinates=coords),
    }
    if f.bladder_volume is not None:
        data["BLADDER_VOLUME"] = _var(f.bladder_volume, "buoyancy-engine volume, positive displaces water",
                                      "m3", None, coordinates=coords,
                                      comment="not an OG1 vocabulary name (Slocum m_de_oil_vol, in m3)")
    if f.battery_position is not None:
        data["BATTERY_POSITION"] = _var(f.battery_position, "battery (pitch mass) position, positive forward",
                                        "m", None, coordinates=coords,
                                        comment="not an OG1 vocabulary name (Slocum m_battpos, in m)")
    for name, (vals, units, long_name) in (f.extra or {}).items():
        data[name] = _var(np.asarray(vals), long_name, units, None, coordinates=coords)
    for name in ("TIME", "LATITUDE", "LONGITUDE", "DEPTH", "TIME_GPS", "LATITUDE_GPS", "LONGITUDE_GPS",
                 "PRES", "DENSITY", "PITCH"):
        data[f"{name}_QC"] = ("N_MEASUREMENTS", np.zeros(f.size, dtype=np.int8), dict(_QC_ATTRS))

    dep_time = _utc(meta.deployment_time) if meta.deployment_time is not None else epoch
    dep_lat = meta.origin_lat if meta.deployment_lat is None else meta.deployment_lat
    dep_lon = meta.origin_lon if meta.deployment_lon is None else meta.deployment_lon
    scalars = {
        "TRAJECTORY": ((), np.array(meta.trajectory_name(), dtype=object),
                       {"cf_role": "trajectory_id", "long_name": "trajectory name"}),
        "WMO_IDENTIFIER": ((), np.array(meta.wmo_id, dtype=object), {"long_name": "wmo id"}),
        "PLATFORM_MODEL": ((), np.array(meta.platform_model, dtype=object),
                           {"long_name": "model of the glider",
                            "platform_model_vocabulary": meta.platform_model_vocabulary}),
        "PLATFORM_SERIAL_NUMBER": ((), np.array(meta.platform_serial, dtype=object),
                                   {"long_name": "glider serial number"}),
        "PLATFORM_NAME": ((), np.array(meta.platform_name, dtype=object),
                          {"long_name": "Local or nickname of the glider"}),
        "PLATFORM_MAKER": ((), np.array(meta.platform_maker, dtype=object),
                           {"long_name": "glider manufacturer",
                            "platform_maker_vocabulary": meta.platform_maker_vocabulary}),
        "PLATFORM_DEPTH_RATING": ((), np.int32(meta.platform_depth_rating),
                                  {"long_name": "depth limit in meters of the glider for this mission",
                                   "units": "m", "convention": "positive value expected - e.g. 100m depth = 100"}),
        "DEPLOYMENT_TIME": ((), _datetime64(np.array(dep_time.timestamp())),
                            {"long_name": "date of deployment", "standard_name": "time"}),
        "DEPLOYMENT_LATITUDE": ((), float(dep_lat), {"long_name": "latitude of deployment",
                                                     "standard_name": "latitude", "units": "degrees_north"}),
        "DEPLOYMENT_LONGITUDE": ((), float(dep_lon), {"long_name": "longitude of deployment",
                                                      "standard_name": "longitude", "units": "degrees_east"}),
    }
    data.update(scalars)

    if f.truth is not None:
        tt = np.asarray(f.truth["time"], dtype=float)
        data["TRUTH_TIME"] = ("N_TRUTH", _datetime64(epoch.timestamp() + tt),
                              {"long_name": "time of the simulated truth channel", "standard_name": "time"})
        for name, vals in f.truth.items():
            if name == "time":
                continue
            data[f"TRUTH_{name.upper()}"] = ("N_TRUTH", np.asarray(vals, dtype=float),
                                             {"long_name": f"simulated truth: {name}",
                                              "units": f.truth_units[name],
                                              "comment": "the simulation's true state at a finer step "
                                                         "(not an OG1 variable)"})

    ds = xr.Dataset(data)
    ds = ds.set_coords(["TIME", "LATITUDE", "LONGITUDE", "DEPTH"])
    for name in ("TIME", "TIME_GPS", "DEPLOYMENT_TIME") + (("TRUTH_TIME",) if f.truth is not None else ()):
        ds[name].encoding.update({"units": TIME_UNITS, "calendar": "gregorian", "dtype": "float64",
                                  "_FillValue": np.nan})
    for name in ("LATITUDE", "LONGITUDE", "DEPTH", "LATITUDE_GPS", "LONGITUDE_GPS"):
        ds[name].encoding["_FillValue"] = _FILL_FLOAT
    for name in ("PRES", "DENSITY", "PITCH") + tuple(k for k in ("BLADDER_VOLUME", "BATTERY_POSITION") if k in ds):
        ds[name].encoding["_FillValue"] = np.nan
    ds["PHASE"].encoding.update({"_FillValue": np.int8(0), "dtype": "int8"})
    ds["PROFILE_NUMBER"].encoding.update({"_FillValue": np.int32(_FILL_INT), "dtype": "int32"})
    ds["SEGMENT_NUMBER"].encoding.update({"_FillValue": np.int32(_FILL_INT), "dtype": "int32"})
    ds["PROFILE_DIRECTION"].encoding.update({"_FillValue": np.int8(0), "dtype": "int8"})

    now = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S")
    start = datetime.fromtimestamp(float(t_unix[0]), timezone.utc).strftime("%Y%m%dT%H%M%S")
    end = datetime.fromtimestamp(float(t_unix[-1]), timezone.utc).strftime("%Y%m%dT%H%M%S")
    attrs = {
        "title": meta.title,
        "summary": meta.summary,
        "platform": "sub-surface gliders",
        "platform_vocabulary": "http://vocab.nerc.ac.uk/collection/L06/current/27/",
        "id": meta.dataset_id(),
        "naming_authority": meta.naming_authority,
        "institution": meta.institution,
        "internal_mission_identifier": meta.internal_mission_identifier,
        "geospatial_lat_min": float(np.min(lat)), "geospatial_lat_max": float(np.max(lat)),
        "geospatial_lon_min": float(np.min(lon)), "geospatial_lon_max": float(np.max(lon)),
        "geospatial_vertical_min": float(np.min(f.depth)), "geospatial_vertical_max": float(np.max(f.depth)),
        "geospatial_vertical_positive": "down", "geospatial_vertical_units": "m",
        "geospatial_bounds_crs": "EPSG:4326",
        "time_coverage_start": start, "time_coverage_end": end,
        "site": meta.site, "site_vocabulary": "", "program": meta.program, "program_vocabulary": "",
        "project": meta.project, "network": meta.network,
        "contributor_name": meta.contributor_name, "contributor_email": meta.contributor_email,
        "contributor_id": meta.contributor_id, "contributor_role": meta.contributor_role,
        "contributor_role_vocabulary": meta.contributor_role_vocabulary,
        "contributing_institutions": meta.contributing_institutions,
        "contributing_institutions_vocabulary": meta.contributing_institutions_vocabulary,
        "contributing_institutions_role": meta.contributing_institutions_role,
        "contributing_institutions_role_vocabulary": meta.contributing_institutions_role_vocabulary,
        "uri": "", "data_url": "", "doi": "",
        "rtqc_method": meta.rtqc_method, "rtqc_method_doi": meta.rtqc_method_doi,
        "web_link": "", "comment": meta.comment,
        "start_date": meta.start_string(),
        "date_created": now,
        "featureType": "trajectory",
        "Conventions": "CF-1.8, ACDD-1.3, OG-1.0",
        "standard_name_vocabulary": "CF Standard Name Table v85",
        "source": meta.source,
        "processing_level": "simulated data, no QC applied",
        "history": f"{now}: written by glidermpc.glider.og1.flight_to_og1",
    }
    attrs.update(meta.extra_attrs)
    ds.attrs.update(attrs)
    return ds


def _datetime64(seconds_since_1970):
    s = np.asarray(seconds_since_1970, dtype=float)
    ns = np.round(s * 1e9).astype("int64")
    return ns.astype("datetime64[ns]")


def _seconds_since_1970(ds):
    """A copy with datetime64 variables as float seconds since 1970 carrying the OG1 units text.

    (xarray's own encoder would rewrite the units as "...T00:00:00+00:00".)
    """
    out = ds.copy()
    for name, var in ds.variables.items():
        if np.issubdtype(var.dtype, np.datetime64):
            v = var.values.astype("datetime64[ns]")
            sec = np.where(np.isnat(v), np.nan, v.astype("int64") / 1e9)
            attrs = dict(var.attrs)
            attrs.update({"units": TIME_UNITS, "calendar": "gregorian"})
            new = var.copy(data=sec)
            new.attrs = attrs
            new.encoding = {k: val for k, val in var.encoding.items() if k not in ("units", "calendar", "dtype")}
            new.encoding.setdefault("_FillValue", np.nan)
            out[name] = new
    return out


def _check_writable_folder(path: Path) -> Path:
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.exists():
        raise FileNotFoundError(f"cannot write {path}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise NotADirectoryError(f"cannot write {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise PermissionError(f"cannot write {path}: the folder {folder} is not writable")
    if path.is_dir():
        raise IsADirectoryError(f"cannot write {path}: it is a folder")
    return folder


def write_og1(dataset_or_flight, path, meta: OG1Meta | None = None, **kwargs) -> Path:
    """Write an OG1 dataset (or a flight, with ``meta``) to NetCDF-4 at ``path``, atomically.

    The folder is checked (it must exist and be writable, and a temporary file is created in it)
    before the dataset is built; the file is written to that temporary file and moved over
    ``path`` with :func:`os.replace`, so ``path`` is either the old file or the whole new one.

    Parameters
    ----------
    dataset_or_flight : xarray.Dataset or OG1Flight or mapping
        What to write.
    path : str or Path
        Output file (OG1 names it ``<id>.nc``).
    meta : OG1Meta or None
        Required when a flight is given.
    **kwargs
        Passed to :func:`flight_to_og1` when a flight is given.

    Returns
    -------
    Path
    """
    path = Path(path)
    folder = _check_writable_folder(path)
    xr = _need("xarray")
    _need("netCDF4")
    is_flight = not isinstance(dataset_or_flight, xr.Dataset)   # a Dataset is a Mapping too
    if is_flight and meta is None:
        raise ValueError("write_og1 of a flight needs meta (an OG1Meta)")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)      # mkstemp makes it 0600; give it an ordinary file's mode
        ds = flight_to_og1(dataset_or_flight, meta, **kwargs) if is_flight else dataset_or_flight
        if not isinstance(ds, xr.Dataset):
            raise TypeError(f"expected an xarray.Dataset or a flight, got {type(ds).__name__}")
        _seconds_since_1970(ds).to_netcdf(tmp, engine="netcdf4", format="NETCDF4",
                                          unlimited_dims=["N_MEASUREMENTS"])
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path
