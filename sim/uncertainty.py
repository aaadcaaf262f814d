"""Uncertain gliders: the ``[uncertainty]`` table of a scenario, drawn once per seed.

The planner and the EKF keep the scenario's nominal vehicle and ocean; only the truth (plant,
ocean, sensors) of the world is drawn. Every entry is a closed range ``[lo, hi]`` drawn uniformly
and independently per seed (docs/sources.md#uncertainty gives the ranges' origins), the unit in
the key's suffix:

=============================== ======== ===========================================================
key                             unit     what the truth gets
=============================== ======== ===========================================================
``scale_CD0``, ``scale_K``,     -        factor on the zero-lift drag, induced drag, lift slope,
``scale_CLa``, ``scale_CMa``,            pitch-moment slope, pitch damping, added masses (multiplies
``scale_CMq``,                           the scenario's ``[plant]`` factor)
``scale_added_mass``
``ballast_g``                   g        net mass error, positive heavy (mis-ballasting)
``xcm_offset_mm``               mm       pitch-trim offset: true Xcm - the battery's nominal Xcm
``zcm_offset_mm``               mm       true Zcm - nominal Zcm
``rho_offset_kgm3``             kg/m^3   density of the water - the nominal profile, at the neutral depth
``rho_gradient_error_kgm4``     kg/m^4   true density gradient - nominal (pivoting about the neutral depth)
``depth_bias_m``, ``pitch_bias_deg``,    constant sensor offsets
``bladder_bias_cc``, ``battery_bias_mm``
=============================== ======== ===========================================================

The hull volume stays the one the nominal water gives at the neutral depth, so a density
offset makes the vehicle heavy or light as the ballasting would (docs/sources.md#density).

The density offset is the error at the neutral depth ``plant.neutral_depth`` (the inflexion the
scenario is ballasted for) and the gradient error pivots about that depth: true density
``rho(z) = rho_nominal(z) + rho_offset + rho_gradient_error (z - z_neutral)``. The profile a
pilot expects at the inflexion comes from the glider's own CTD on the previous profiles, so the
error there is the offset's; a gradient error is a wrong local slope, not an error accumulated
from the surface. (Pivoting at the surface instead made the 600 m water of
``slocum-deep-uncertain`` up to 0.005 kg/m^4 x 600 m = 3 kg/m^3 off, 175 g of net mass, ten times
its own stated +-0.3 kg/m^3 at 600 m and six times its +-30 g ballast: six of the ten failures
of the MPC on seeds 0-9 had 127-173 g of it.)

``size`` of a draw is the RMS over the entries of ``|draw - centre| / half-width`` (0: the
nominal vehicle, 1: every entry at an end of its range): the x axis of "success against the
size of the uncertainty".
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["UNCERTAINTY_KEYS", "UncertaintyConfig", "Draw", "parse_uncertainty", "draw_uncertainty", "NO_DRAW"]

#: key -> (field, factor to SI) of the [uncertainty] table.
UNCERTAINTY_KEYS = {
    "scale_CD0": ("scale_CD0", 1.0), "scale_K": ("scale_K", 1.0), "scale_CLa": ("scale_CLa", 1.0),
    "scale_CMa": ("scale_CMa", 1.0), "scale_CMq": ("scale_CMq", 1.0),
    "scale_added_mass": ("scale_added_mass", 1.0),
    "ballast_g": ("ballast", 1e-3), "xcm_offset_mm": ("xcm_offset", 1e-3), "zcm_offset_mm": ("zcm_offset", 1e-3),
    "rho_offset_kgm3": ("rho_offset", 1.0), "rho_gradient_error_kgm4": ("rho_gradient_error", 1.0),
    "depth_bias_m": ("depth_bias", 1.0), "pitch_bias_deg": ("pitch_bias", math.pi / 180.0),
    "bladder_bias_cc": ("bladder_bias", 1e-6), "battery_bias_mm": ("battery_bias", 1e-3),
}
_SCALES = ("scale_CD0", "scale_K", "scale_CLa", "scale_CMa", "scale_CMq", "scale_added_mass")
_FIELDS = tuple(f for f, _ in UNCERTAINTY_KEYS.values())
_NEUTRAL = {f: (1.0 if f in _SCALES else 0.0) for f in _FIELDS}


@dataclass(frozen=True)
class UncertaintyConfig:
    """Ranges ``field -> (lo, hi)`` (SI) to draw the truth from; empty: the nominal vehicle."""

    ranges: dict = field(default_factory=dict)

    @property
    def enabled(self) -> bool:
        return bool(self.ranges)


@dataclass(frozen=True)
class Draw:
    """One seed's truth deviations (SI), with the ``size`` of the draw."""

    values: dict
    size: float = 0.0

    def get(self, name: str) -> float:
        """The drawn value of a field (SI), or its neutral value (1 for a scale, else 0) if not drawn.

        Parameters
        ----------
        name : str
            An :class:`UncertaintyConfig` field name (e.g. ``"ballast"``, ``"scale_CD0"``).
        """
        return float(self.values.get(name, _NEUTRAL[name]))

    def row(self) -> dict:
        """Edge-unit columns (``unc_<key>``) for a campaign's table."""
        out = {}
        for key, (fname, factor) in UNCERTAINTY_KEYS.items():
            out[f"unc_{key}"] = self.get(fname) / factor
        out["unc_size"] = self.size
        return out


NO_DRAW = Draw({}, 0.0)


def parse_uncertainty(table) -> UncertaintyConfig:
    """The ``[uncertainty]`` table as an :class:`UncertaintyConfig`; errors name the key."""
    if not isinstance(table, dict):
        raise ValueError(f"uncertainty must be a table, got {type(table).__name__}")
    ranges = {}
    for key, value in table.items():
        if key not in UNCERTAINTY_KEYS:
            raise ValueError(f"unknown key 'uncertainty.{key}'; known: {', '.join(UNCERTAINTY_KEYS)}")
        if (not isinstance(value, list) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value)):
            raise ValueError(f"uncertainty.{key} must be a range [lo, hi] of two finite numbers, got {value!r}")
        lo, hi = float(value[0]), float(value[1])
        if lo > hi:
            raise ValueError(f"uncertainty.{key} = {value!r}: lo is above hi")
        fname, factor = UNCERTAINTY_KEYS[key]
        if fname in _SCALES and lo <= 0:
            raise ValueError(f"uncertainty.{key} = {value!r}: a scale factor must be > 0")
        ranges[fname] = (lo * factor, hi * factor)
    return UncertaintyConfig(ranges)


def draw_uncertainty(config: UncertaintyConfig, rng: np.random.Generator) -> Draw:
    """Draw one truth from ``config`` (uniform, independent entries; fixed order, so reproducible).

    Parameters
    ----------
    config : UncertaintyConfig
        The ranges (SI) to draw from.
    rng : numpy.random.Generator
        Random source (one uniform per drawn field).
    """
    values, terms = {}, []
    for fname in _FIELDS:
        if fname not in config.ranges:
            continue
        lo, hi = config.ranges[fname]
        u = rng.random()
        values[fname] = lo + (hi - lo) * u
        if hi > lo:
            centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            terms.append(((values[fname] - centre) / half) ** 2)
    return Draw(values, math.sqrt(sum(terms) / len(terms)) if terms else 0.0)


def truth_scenario(scenario, draw: Draw):
    """The scenario the world's truth flies: plant factors, ballast, trim, Zcm and water drawn.

    Parameters
    ----------
    scenario : Scenario
        The nominal scenario (what planner and EKF know).
    draw : Draw
        The seed's deviations.
    """
    if not draw.values:
        return scenario
    pl, oc = scenario.plant, scenario.ocean
    plant = dataclasses.replace(
        pl, **{f: getattr(pl, f) * draw.get(f) for f in _SCALES},
        ballast=pl.ballast + draw.get("ballast"), xcm_offset=pl.xcm_offset + draw.get("xcm_offset"),
        zcm_offset=pl.zcm_offset + draw.get("zcm_offset"),
        neutral_density=pl.neutral_density or float(_nominal_rho(oc, pl.neutral_depth)))
    grad_err = draw.get("rho_gradient_error")
    ocean = dataclasses.replace(oc, rho_surface=oc.rho_surface + draw.get("rho_offset") - grad_err * pl.neutral_depth,
                                rho_gradient=oc.rho_gradient + grad_err)
    return dataclasses.replace(scenario, plant=plant, ocean=ocean)


def sensor_bias(draw: Draw) -> dict:
    """Constant offsets by sensor channel (SI)."""
    return {"depth": draw.get("depth_bias"), "pitch": draw.get("pitch_bias"),
            "bladder_volume": draw.get("bladder_bias"), "battery_position": draw.get("battery_bias"), "speed": 0.0}


def _nominal_rho(oc, z):
    from .ocean import Ocean

    return Ocean(dataclasses.replace(oc, iw_rms=0.0, turbulence_rms=0.0), rng=0).rho(z)
