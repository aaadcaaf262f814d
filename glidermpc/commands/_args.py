"""Argument types and the problem flags shared by the ``glidermpc`` subcommands.

Degrees, cc/s, mm and kg appear here, at the edge (docs/units.md); everything below is SI.
Every number a flag takes has a stated range, shown in ``--help`` and enforced here with
:mod:`glidermpc.checks`, so that a value out of it is refused in the flag's own unit before any
work. The ranges, and where they come from:

- sizes: ``--tf`` up to :data:`TF_MAX_S` (an hour: a deep pump's pull-up takes minutes,
  docs/sources.md#deep-pump), ``--intervals`` up to :data:`INTERVALS_MAX`;
- speed through water: :data:`SPEED_RANGE_MPS` (gliders fly 0.2-1 m/s, the report 0.77 m/s,
  docs/sources.md#report-vehicle);
- flight-path angle: :data:`GAMMA_RANGE_DEG` (a glide, not a fall; the report's vehicle glides
  at -7.9 deg to -73 deg, fig. 2);
- angle of attack: :data:`ALPHA_RANGE_DEG` (fig. 2's span; the lift is linear to about 15 deg,
  docs/sources.md#stall);
- net buoyancy mass: :data:`NET_MASS_RANGE_KG` (10 % of the 50 kg vehicle; the report's
  0.632 kg, a Slocum shallow pump's +-0.23 kg, docs/sources.md#pump);
- pump rate: :data:`PUMP_RANGE_CCPS` (a 30 m Slocum pump's 126 cc/s, the report scenario's
  300 cc/s, docs/sources.md#pump);
- battery: :data:`XCM_RANGE_MM`, :data:`XCM_RATE_RANGE_MMPS` (a Slocum's +-25.4 mm at
  0.69 mm/s of Xcm, the report scenario's 127 mm, docs/sources.md#battery).
"""
from __future__ import annotations

import argparse
import math

__all__ = ["number", "count", "positive", "finite", "integer", "intervals", "add_point_mass_problem_flags",
           "point_mass_problem", "add_rigid_body_problem_flags", "rigid_body_problem_from_args", "MODELS",
           "POINT_MASS_ONLY", "RIGID_BODY_ONLY", "problem_from_args", "TF_MAX_S", "INTERVALS_MAX",
           "SPEED_RANGE_MPS", "GAMMA_RANGE_DEG", "ALPHA_RANGE_DEG", "NET_MASS_RANGE_KG", "PUMP_RANGE_CCPS",
           "XCM_RANGE_MM", "XCM_RATE_RANGE_MMPS", "WEIGHT_MAX", "REPORT_START", "flag_range"]

#: Longest manoeuvre [s]: an hour.
TF_MAX_S = 3600.0
#: Most intervals of a grid (the work of one SCP iteration grows linearly with it).
INTERVALS_MAX = 2000
#: Speed through water [m/s].
SPEED_RANGE_MPS = (0.05, 2.0)
#: Flight-path angle [deg].
GAMMA_RANGE_DEG = (-85.0, 85.0)
#: Angle of attack [deg].
ALPHA_RANGE_DEG = (-30.0, 30.0)
#: Net buoyancy mass [kg].
NET_MASS_RANGE_KG = (-5.0, 5.0)
#: Pump rate bound [cc/s].
PUMP_RANGE_CCPS = (0.0, 1000.0)
#: Xcm bound [mm].
XCM_RANGE_MM = (0.0, 200.0)
#: Xcm rate bound [mm/s].
XCM_RATE_RANGE_MMPS = (0.0, 100.0)
#: Largest cost weight (Ralpha, RU, RX; SI, docs/units.md).
WEIGHT_MAX = 1e8

#: The report's point-mass start and end (section 4.3), as the flags give them: rounded values
#: of the steady glide at V = 0.77 m/s, alpha = +-4.3 deg (``glidermpc steady`` shows both).
REPORT_START = {"v0": 0.77, "gamma0_deg": -12.7, "Wt0": 0.124, "vf": 0.77, "gammaf_deg": 12.7, "Wtf": -0.124}

#: The models of ``--model``.
MODELS = ("point-mass", "rigid-body")

#: Flags (argparse dests) that only the 3-state problem reads, with their flag spelling.
POINT_MASS_ONLY = {"r_alpha": "--r-alpha", "gamma0_deg": "--gamma0-deg", "net_mass0_kg": "--net-mass0-kg",
                   "gammaf_deg": "--gammaf-deg", "net_massf_kg": "--net-massf-kg", "speed_min": "--speed-min"}

#: Flags that only the rigid-body problem reads.
RIGID_BODY_ONLY = {"equal_mass": "--equal-mass", "table1": "--table1", "free_pump": "--free-pump",
                   "r_x": "--r-x", "alpha0_deg": "--alpha0-deg", "alphaf_deg": "--alphaf-deg",
                   "xcm_max_mm": "--xcm-max-mm", "xcm_rate_max_mmps": "--xcm-rate-max-mmps",
                   "net_mass_max_kg": "--net-mass-max-kg"}


def number(name, lo=-math.inf, hi=math.inf, *, lo_open=False, hi_open=False, unit="", nonzero=False, why=""):
    """An argparse type: a finite float in the range, errors naming the flag in its own unit.

    Parameters
    ----------
    name : str
        The flag, for the message.
    lo, hi : float
        The range, in the flag's unit.
    lo_open, hi_open : bool
        Exclude that end.
    unit : str
        The flag's unit.
    nonzero : bool
        Refuse 0 too.
    why : str
        Where the range comes from, added to the message.
    """
    def parse(text):
        from glidermpc.checks import real

        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number{' [' + unit + ']' if unit else ''}, "
                                             f"got {text!r}") from None
        try:
            real(name, v, lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{exc}{' (' + why + ')' if why else ''}") from None
        if nonzero and v == 0:
            raise argparse.ArgumentTypeError(f"{name} must be nonzero{' (' + why + ')' if why else ''}")
        return v

    parse.range_text = _range_text(lo, hi, lo_open, hi_open, unit) + (", nonzero" if nonzero else "")
    parse.why = why
    parse.__name__ = f"{name} number"
    parse.__doc__ = (f"Parse {name}: a number {parse.range_text}.\n\nParameters\n----------\n"
                     f"text : str\n    The flag's text.")
    return parse


def _range_text(lo, hi, lo_open, hi_open, unit):
    """The range in words, as every error message writes it (:func:`glidermpc.checks.interval_text`)."""
    from glidermpc.checks import interval_text

    return interval_text(lo, hi, lo_open, hi_open, unit)


def count(name, lo, hi, why=""):
    """An argparse type: an integer in ``[lo, hi]``, errors naming the flag.

    Parameters
    ----------
    name : str
        The flag, for the message.
    lo, hi : int
        The range (``hi`` None for no upper bound).
    why : str
        Where the range comes from, added to the message.
    """
    def parse(text):
        from glidermpc.checks import integer as check_integer

        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer {_int_range(lo, hi)}, got {text!r}") from None
        try:
            return check_integer(name, v, lo, hi)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{exc}{' (' + why + ')' if why else ''}") from None

    parse.range_text = _int_range(lo, hi)
    parse.why = why
    parse.__name__ = f"{name} integer"
    parse.__doc__ = (f"Parse {name}: an integer {parse.range_text}.\n\nParameters\n----------\n"
                     f"text : str\n    The flag's text.")
    return parse


def _int_range(lo, hi):
    return f">= {lo}" if hi is None else f"in [{lo}, {hi}]"


def flag_range(parse) -> str:
    """The range a type of :func:`number` or :func:`count` accepts, and why, as text for ``--help``.

    Parameters
    ----------
    parse : callable
        The argparse type.
    """
    rng = getattr(parse, "range_text", "")
    why = getattr(parse, "why", "")
    return f"{rng} ({why})".replace("%", "%%") if rng and why else rng


def positive(name, hi=math.inf, unit=""):
    """An argparse type for a finite number > 0; errors name the flag.

    Parameters
    ----------
    name : str
        The flag, for the message.
    hi : float
        Largest valid value.
    unit : str
        The flag's unit.
    """
    return number(name, 0.0, hi, lo_open=True, unit=unit)


def finite(name, lo=-math.inf, hi=math.inf, unit=""):
    """An argparse type for a finite number; errors name the flag.

    Parameters
    ----------
    name : str
        The flag, for the message.
    lo, hi : float
        The range.
    unit : str
        The flag's unit.
    """
    return number(name, lo, hi, unit=unit)


def integer(name, minimum, maximum=None):
    """An argparse type: an integer in a range, with errors naming the flag.

    Parameters
    ----------
    name : str
        The flag, for the message.
    minimum : int
        Smallest valid value.
    maximum : int, optional
        Largest valid value (default none).
    """
    return count(name, minimum, maximum)


#: ``--intervals``: an integer in [2, INTERVALS_MAX].
intervals = count("--intervals", 2, INTERVALS_MAX, why="the work grows with the grid")


def _add(p, flag, parse, help, **kw):
    rng = flag_range(parse)
    p.add_argument(flag, type=parse, help=f"{help}; {rng}" if rng else help, **kw)


def _tf_type():
    return number("--tf", 0.0, TF_MAX_S, lo_open=True, unit="s", why="an hour at most")


def _speed(flag):
    return number(flag, *SPEED_RANGE_MPS, unit="m/s", why="gliders fly 0.2-1 m/s through water")


def _weight(flag):
    return number(flag, 0.0, WEIGHT_MAX, lo_open=True, why="a cost weight")


def add_vehicle_flag(p):
    """Add ``--vehicle FILE|PRESET`` (a vehicle TOML file, or ``report`` / ``slocum-ammonite``)."""
    p.add_argument("--vehicle", metavar="FILE", default=None,
                   help="vehicle file (TOML, units in the keys) or preset: report (the 2008 vehicle, default) "
                        "or slocum-ammonite (calibrated on a real flight)")


def vehicle_params(args):
    """The GliderParams that ``--vehicle`` names (the report's vehicle when absent)."""
    from glidermpc.glider.params import SLOCUM_REPORT

    name = getattr(args, "vehicle", None)
    if name is None:
        return SLOCUM_REPORT
    from glidermpc.glider.vehicle_file import load_vehicle

    try:
        return load_vehicle(name)
    except FileNotFoundError as exc:
        raise ValueError(f"--vehicle: {exc}") from None


def add_point_mass_problem_flags(p):
    """Add the 3-state pull-up's problem flags (the report's case by default) to a parser.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    """
    _add(p, "--tf", _tf_type(), "final time [s] (default 30)", default=None)
    _add(p, "--r-alpha", _weight("--r-alpha"), "weight Ralpha of alpha^2 [1/rad^2] (default 100)", default=None)
    _add(p, "--r-u", _weight("--r-u"), "pump weight RU (default 100 on U [m/s^3])", default=None)
    _add(p, "--intervals", intervals, "number of intervals N (default 100)", default=100)
    _add(p, "--v0", _speed("--v0"), "initial speed [m/s] (default 0.77)", default=None)
    _add(p, "--gamma0-deg", number("--gamma0-deg", *GAMMA_RANGE_DEG, unit="deg", why="a glide, not a fall"),
         "initial flight-path angle [deg] (default the report's -12.7)", default=None)
    _add(p, "--net-mass0-kg", number("--net-mass0-kg", *NET_MASS_RANGE_KG, unit="kg",
                                     why="10% of the 50 kg vehicle"),
         "initial net buoyancy mass [kg], + heavy (default the report's Wt 0.124 m/s^2 = 0.632 kg)", default=None)
    _add(p, "--vf", _speed("--vf"), "final speed [m/s] (default 0.77)", default=None)
    _add(p, "--gammaf-deg", number("--gammaf-deg", *GAMMA_RANGE_DEG, unit="deg", why="a glide, not a fall"),
         "final flight-path angle [deg] (default 12.7)", default=None)
    _add(p, "--net-massf-kg", number("--net-massf-kg", *NET_MASS_RANGE_KG, unit="kg",
                                     why="10% of the 50 kg vehicle"),
         "final net buoyancy mass [kg] (default -0.632)", default=None)
    _add(p, "--alpha-max-deg", number("--alpha-max-deg", 0.0, ALPHA_RANGE_DEG[1], lo_open=True, unit="deg",
                                      why="the lift is linear to about 15 deg"),
         "bound on |alpha| [deg] (rigid body: default the 7 deg stall margin)")
    _add(p, "--pump-max-ccps", number("--pump-max-ccps", *PUMP_RANGE_CCPS, lo_open=True, unit="cc/s",
                                      why="a Slocum shallow pump gives about 40 cc/s"),
         "bound on |pump rate| [cc/s] (a Slocum shallow pump: 40)")
    _add(p, "--speed-min", number("--speed-min", 0.0, SPEED_RANGE_MPS[1], unit="m/s",
                                  why="0 for none; at most the end speeds"),
         "floor on the speed V [m/s], 0 for none (default with --pump-max-ccps the stall speed of "
         "forward flight, |alpha| within 7 deg at the larger end net weight: 0.60 for the report's "
         "vehicle; without it none)", default=None)
    p.add_argument("--fixed-pump", action="store_true", help="hold the pump at the constant rate (Wtf - Wt0)/tf")
    p.add_argument("--solver", choices=("auto", "ipm", "condensed", "osqp", "clarabel", "cvxpy"), default="auto",
                   help="QP backend: auto (default: the banded interior-point method where numba runs, which a "
                        "one-shot command skips for its start-up, else the condensed method), ipm (the banded "
                        "method, compiled), condensed (numpy: the defects eliminated; QPs with inequality bounds "
                        "go to OSQP), osqp, clarabel, cvxpy")
    add_vehicle_flag(p)


def _wt(args, key, net_mass_dest, params):
    from glidermpc.glider.units import Wt_from_net_mass_kg

    value = getattr(args, net_mass_dest, None)
    return REPORT_START[key] if value is None else float(Wt_from_net_mass_kg(value, params))


def _pick(args, dest, default):
    value = getattr(args, dest, None)
    return default if value is None else value


def point_mass_problem(args):
    """The :func:`~glidermpc.glider.pullup.report_problem` that the flags of
    :func:`add_point_mass_problem_flags` describe.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed flags.
    """
    from glidermpc.glider.pullup import report_problem
    from glidermpc.glider.units import U_from_pump_rate_ccps

    p = vehicle_params(args)
    Wt0 = _wt(args, "Wt0", "net_mass0_kg", p)
    Wtf = _wt(args, "Wtf", "net_massf_kg", p)
    V0, Vf = _pick(args, "v0", REPORT_START["v0"]), _pick(args, "vf", REPORT_START["vf"])
    speed_min = getattr(args, "speed_min", None)
    if speed_min is not None and speed_min > min(V0, Vf):
        raise ValueError(f"--speed-min {speed_min:g} m/s is above the end speeds: it must be at most "
                         f"{min(V0, Vf):g} m/s (the smaller of --v0 {V0:g} and --vf {Vf:g})")
    return report_problem(
        tf=_pick(args, "tf", 30.0), r_alpha=_pick(args, "r_alpha", 100.0), r_u=_pick(args, "r_u", 100.0),
        N=args.intervals, V0=V0,
        gamma0=math.radians(_pick(args, "gamma0_deg", REPORT_START["gamma0_deg"])), Wt0=Wt0,
        Vf=Vf,
        gammaf=math.radians(_pick(args, "gammaf_deg", REPORT_START["gammaf_deg"])), Wtf=Wtf,
        alpha_max=math.radians(args.alpha_max_deg) if args.alpha_max_deg else None,
        pump_max=float(U_from_pump_rate_ccps(args.pump_max_ccps)) if args.pump_max_ccps else None,
        fixed_pump=bool(getattr(args, "fixed_pump", False)), params=p, speed_min=speed_min)


def add_rigid_body_problem_flags(p, shared=True, baseline=False):
    """Add the rigid-body pull-up's own flags (report section 5) to a parser.

    With ``shared`` the parser already has the 3-state flags of
    :func:`add_point_mass_problem_flags` (``--tf``, ``--r-u``, ``--intervals``, ``--v0``,
    ``--vf``, ``--alpha-max-deg``, ``--pump-max-ccps``, ``--solver``), which the rigid body reads
    too; their defaults are None so that each model keeps its own. Without ``shared`` those
    flags are added here, and ``--model`` is not (the command flies the rigid body only).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    shared : bool
        Whether the 3-state flags are on the parser already.
    baseline : bool
        For the baseline: no flag that only an optimiser reads (``--free-pump``,
        ``--alpha-max-deg``, ``--r-x``, ``--r-u``).
    """
    if not shared:
        _add(p, "--tf", _tf_type(), "final time [s] (default 60)", default=None)
        if not baseline:
            _add(p, "--r-u", _weight("--r-u"), "pump weight RU (see --r-x)", default=None)
        _add(p, "--intervals", intervals, "number of intervals N (default 100)", default=100)
        _add(p, "--v0", _speed("--v0"), "speed of the initial steady glide [m/s] (default 0.77)", default=None)
        _add(p, "--vf", _speed("--vf"), "speed of the final steady glide [m/s] (default --v0)", default=None)
        if not baseline:
            _add(p, "--alpha-max-deg", number("--alpha-max-deg", 0.0, ALPHA_RANGE_DEG[1], lo_open=True,
                                              unit="deg"), "bound on |alpha| [deg] (default the 7 deg stall margin)")
            _add(p, "--pump-max-ccps", number("--pump-max-ccps", *PUMP_RANGE_CCPS, lo_open=True, unit="cc/s"),
                 "bound on |pump rate| [cc/s]")
        p.set_defaults(model="rigid-body")
    else:
        p.add_argument("--model", choices=MODELS, default="point-mass",
                       help="point-mass (3 states, alpha a control; default) or rigid-body (6 states, added mass)")
    p.add_argument("--equal-mass", action="store_true", help="rigid body: mu = mw = m (no added mass)")
    p.add_argument("--table1", action="store_true", help="rigid body: Table 1's printed end states")
    if not baseline:
        p.add_argument("--free-pump", action="store_true",
                       help="rigid body: optimise the pump too (default: held at (Wf - W0)/tf)")
        _add(p, "--r-x", _weight("--r-x"), "rigid body: weight RX of UX^2 [1/(m/s)^2] (default 1)", default=None)
    _add(p, "--alpha0-deg", number("--alpha0-deg", 0.0, ALPHA_RANGE_DEG[1], lo_open=True, unit="deg",
                                   why="the initial glide is a dive"),
         "rigid body: angle of attack of the initial steady dive [deg] (default 4.3)", default=None)
    _add(p, "--alphaf-deg", number("--alphaf-deg", ALPHA_RANGE_DEG[0], 0.0, hi_open=True, unit="deg",
                                   why="the final glide is a climb"),
         "rigid body: angle of attack of the final steady climb [deg] (default -4.3)", default=None)
    if not baseline:
        _add(p, "--xcm-max-mm", number("--xcm-max-mm", *XCM_RANGE_MM, lo_open=True, unit="mm",
                                       why="a Slocum's battery moves Xcm by about 4.6 mm"),
             "rigid body: bound on |Xcm| [mm] (battery travel)", default=None)
        _add(p, "--xcm-rate-max-mmps", number("--xcm-rate-max-mmps", *XCM_RATE_RANGE_MMPS, lo_open=True,
                                              unit="mm/s", why="a Slocum's battery moves Xcm at about 0.69 mm/s"),
             "rigid body: bound on |dXcm/dt| [mm/s] (battery speed)", default=None)
        _add(p, "--net-mass-max-kg", number("--net-mass-max-kg", 0.0, NET_MASS_RANGE_KG[1], lo_open=True,
                                            unit="kg", why="10% of the 50 kg vehicle"),
             "rigid body: bound on |net buoyancy mass| [kg] (pump volume)", default=None)


def _reject(args, flags, model):
    # by identity: a flag given as 0 is given (0.0 == False would let it pass unseen)
    given = [flag for dest, flag in flags.items() if getattr(args, dest, None) is not None
             and getattr(args, dest) is not False]
    if given:
        raise ValueError(f"{', '.join(given)} {'does' if len(given) == 1 else 'do'} not apply to --model {model}")


def _check_end_states_in_edge_units(args, x0, xf, params, free_pump, tf):
    """The bounds must hold at the end glides: checked here so that the message is in the flags' units."""
    from glidermpc.glider.units import pump_rate_ccps_from_UW

    checks = []
    if getattr(args, "xcm_max_mm", None):
        checks.append(("--xcm-max-mm", args.xcm_max_mm, max(abs(x0[5]), abs(xf[5])) * 1e3, "mm", "Xcm"))
    if getattr(args, "net_mass_max_kg", None):
        checks.append(("--net-mass-max-kg", args.net_mass_max_kg, max(abs(x0[4]), abs(xf[4])) / params.g, "kg",
                       "net buoyancy mass"))
    if getattr(args, "alpha_max_deg", None):
        checks.append(("--alpha-max-deg", args.alpha_max_deg, math.degrees(max(abs(x0[1]), abs(xf[1]))), "deg",
                       "alpha"))
    for flag, given, needed, unit, what in checks:
        if given < needed:
            raise ValueError(f"{flag} {given:g} {unit} is below the end glides' |{what}| = {needed:.4g} {unit}: "
                             f"give at least that")
    if getattr(args, "pump_max_ccps", None) and not free_pump:
        rate = abs(float(pump_rate_ccps_from_UW((xf[4] - x0[4]) / tf, params)))
        if rate > args.pump_max_ccps:
            raise ValueError(f"--pump-max-ccps {args.pump_max_ccps:g} cc/s is below the held pump's rate "
                             f"{rate:.4g} cc/s over --tf {tf:g} s: add --free-pump or lengthen --tf")


def rigid_body_problem_from_args(args):
    """The :func:`~glidermpc.glider.rigid_pullup.rigid_body_problem` that the flags describe.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed flags of :func:`add_point_mass_problem_flags` and :func:`add_rigid_body_problem_flags`.
    """
    from glidermpc.glider.models import RigidBodyModel
    from glidermpc.glider.rigid_pullup import RIGID_DEFAULTS, rigid_body_problem, rigid_end_states
    from glidermpc.glider.units import UW_from_pump_rate_ccps

    _reject(args, POINT_MASS_ONLY, "rigid-body")
    if getattr(args, "fixed_pump", False):
        raise ValueError("--fixed-pump does not apply to --model rigid-body: its pump is held at the constant "
                         "rate already (--free-pump frees it)")
    alpha0 = math.radians(args.alpha0_deg) if args.alpha0_deg is not None else RIGID_DEFAULTS["alpha0"]
    alphaf = math.radians(args.alphaf_deg) if args.alphaf_deg is not None else RIGID_DEFAULTS["alphaf"]
    vehicle = vehicle_params(args)
    g = vehicle.g
    tf = _pick(args, "tf", RIGID_DEFAULTS["tf"])
    V = _pick(args, "v0", RIGID_DEFAULTS["V"])
    free_pump = bool(getattr(args, "free_pump", False))
    params = vehicle.equal_mass() if args.equal_mass else vehicle
    x0, xf = rigid_end_states(RigidBodyModel(params), V, alpha0, _pick(args, "vf", V), alphaf, table1=args.table1)
    _check_end_states_in_edge_units(args, x0, xf, params, free_pump, tf)
    xcm_max = getattr(args, "xcm_max_mm", None)
    rate_max = getattr(args, "xcm_rate_max_mmps", None)
    w_max = getattr(args, "net_mass_max_kg", None)
    alpha_max = getattr(args, "alpha_max_deg", None)
    pump_max = getattr(args, "pump_max_ccps", None)
    return rigid_body_problem(
        tf=tf, r_x=_pick(args, "r_x", RIGID_DEFAULTS["r_x"]), r_u=getattr(args, "r_u", None), N=args.intervals,
        V=V, Vf=getattr(args, "vf", None), alpha0=alpha0, alphaf=alphaf,
        params=vehicle, equal_mass=args.equal_mass, table1=args.table1, free_pump=free_pump,
        alpha_max=math.radians(alpha_max) if alpha_max else None,
        pump_rate_max=float(UW_from_pump_rate_ccps(pump_max)) if pump_max else None,
        xcm_bounds=(-xcm_max / 1e3, xcm_max / 1e3) if xcm_max else None,
        xcm_rate_max=rate_max / 1e3 if rate_max else None,
        w_bounds=(-w_max * g, w_max * g) if w_max else None)


def problem_from_args(args):
    """The pull-up problem of ``--model`` (point mass by default) that the flags describe.

    ``args`` holds the parsed flags.
    """
    if getattr(args, "model", "point-mass") == "rigid-body":
        return rigid_body_problem_from_args(args)
    _reject(args, RIGID_BODY_ONLY, "point-mass")
    return point_mass_problem(args)
