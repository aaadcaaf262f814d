"""Argument checks shared by the whole package: one message form, naming the argument and its range.

Every check returns the value converted (``float``, ``int`` or a float array) or raises
``TypeError`` (wrong kind) or ``ValueError`` (out of range, NaN, inf) with a one-line message:
``"tf must be a finite number in (0, 3600] s, got -1"``. ``shown`` converts an SI value into
the unit the user typed (degrees for an angle given in degrees) for the message.
"""
from __future__ import annotations

import math
import numbers

__all__ = ["real", "integer", "vector", "interval_text", "require_extra"]


def interval_text(lo, hi, lo_open=False, hi_open=False, unit="") -> str:
    """A range in words: ``in [lo, hi] unit``, ``> lo unit``, ``<= hi unit`` or ``finite``.

    Parameters
    ----------
    lo, hi : float
        The ends (infinite for none).
    lo_open, hi_open : bool
        Whether that end is excluded.
    unit : str
        Appended unit.
    """
    if lo == -math.inf and hi == math.inf:
        text = "finite"
    elif hi == math.inf:
        text = f"{'>' if lo_open else '>='} {lo:g}"
    elif lo == -math.inf:
        text = f"{'<' if hi_open else '<='} {hi:g}"
    else:
        text = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    return f"{text} {unit}".rstrip()


def _is_bool(value) -> bool:
    return isinstance(value, bool) or type(value).__name__ == "bool_"    # numpy's, without importing it


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not _is_bool(value)


def real(name: str, value, lo=-math.inf, hi=math.inf, *, lo_open=False, hi_open=False, unit="",
         shown=None) -> float:
    """``value`` as a finite float in the range, or a one-line error naming ``name``.

    Parameters
    ----------
    name : str
        The argument's name as the user knows it (a flag, a keyword, a TOML key).
    value : object
        What was given.
    lo, hi : float
        The range (infinite for none).
    lo_open, hi_open : bool
        Exclude that end.
    unit : str
        The unit of the range and of the value as shown.
    shown : callable, optional
        Converts ``value`` and the range ends to the user's unit for the message.
    """
    if not _is_real(value):
        raise TypeError(f"{name} must be a real number{' [' + unit + ']' if unit else ''}, "
                        f"got {type(value).__name__} {value!r}")
    v = float(value)
    bad = (not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi))
    if bad:
        f = shown if shown is not None else (lambda x: x)
        if lo == -math.inf and hi == math.inf:       # no range: "finite" is all there is to say
            raise ValueError(f"{name} must be a finite number{' [' + unit + ']' if unit else ''}, got {f(v)!r}")
        raise ValueError(f"{name} must be a finite number "
                         f"{interval_text(f(lo), f(hi), lo_open, hi_open, unit)}, got {f(v)!r}")
    return v


def integer(name: str, value, lo=None, hi=None) -> int:
    """``value`` as an int in ``[lo, hi]``, or a one-line error naming ``name``.

    Parameters
    ----------
    name : str
        The argument's name as the user knows it.
    value : object
        What was given.
    lo, hi : int, optional
        The range's ends (either may be absent).
    """
    if _is_bool(value) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = interval_text(-math.inf if lo is None else lo, math.inf if hi is None else hi)
        raise ValueError(f"{name} must be an integer {rng}, got {v}")
    return v


def vector(name: str, value, n: int | None = None, lo=-math.inf, hi=math.inf, *, unit="",
           allow_inf=False) -> np.ndarray:
    """``value`` as a float array of length ``n`` with every entry in ``[lo, hi]``.

    Parameters
    ----------
    name : str
        The argument's name.
    value : array_like
        What was given (a scalar is broadcast to ``n``).
    n : int, optional
        Required length.
    lo, hi : float
        Range of every entry.
    unit : str
        Unit for the message.
    allow_inf : bool
        Accept infinite entries (bounds that are absent).
    """
    import numpy as np

    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be numbers{' [' + unit + ']' if unit else ''}, got {value!r}") from None
    if n is not None:
        if a.ndim == 0:
            a = np.full(n, float(a))
        if a.shape != (n,):
            raise ValueError(f"{name} must have {n} entries, got shape {a.shape}")
    if np.any(np.isnan(a)) or (not allow_inf and not np.all(np.isfinite(a))):
        raise ValueError(f"{name} must be finite numbers, got {a.tolist()}")
    if np.any(a < lo) or np.any(a > hi):
        raise ValueError(f"{name} must lie {interval_text(lo, hi, unit=unit)}, got {a.tolist()}")
    return a


def require_extra(purpose: str, extra: str, modules) -> None:
    """Refuse, before any work, when an optional extra's packages are missing.

    Parameters
    ----------
    purpose : str
        What needs them, as the message starts ("OG1 output").
    extra : str
        The extra that brings them (``pip install 'glidermpc[extra]'``).
    modules : sequence of str
        The modules to import.

    Raises
    ------
    ValueError
        One line naming the missing module and the extra that brings it.
    """
    for module in modules:
        try:
            __import__(module)
        except ImportError:
            raise ValueError(f"{purpose} needs {module!r}: install the optional extra, "
                             f"pip install 'glidermpc[{extra}]' ({', '.join(modules)})") from None
