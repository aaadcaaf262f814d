"""The QP backends by name."""
from __future__ import annotations

from glidermpc.ocp.qp.backends import ClarabelBackend, CvxpyBackend, OSQPBackend
from glidermpc.ocp.qp.condensed import CondensedBackend
from glidermpc.ocp.qp.ipm_backend import BandedIPMBackend

__all__ = ["BACKENDS", "make_backend", "auto_backend"]


def auto_backend(**options):
    """The banded interior-point method where the compiled engine runs, else the condensed method
    (numpy alone: no scipy to import); each hands what it cannot take to OSQP."""
    from glidermpc.ocp.kernels import numba_available

    return BandedIPMBackend(**options) if numba_available() else CondensedBackend(**options)


#: QP backends by name (each a class or a factory of backends).
BACKENDS = {"auto": auto_backend, "ipm": BandedIPMBackend, "condensed": CondensedBackend, "osqp": OSQPBackend,
            "clarabel": ClarabelBackend, "cvxpy": CvxpyBackend}


def make_backend(name: str, **options):
    """A fresh backend by name: one of ``auto``, ``ipm``, ``condensed``, ``osqp``, ``clarabel``, ``cvxpy``.

    Parameters
    ----------
    name : str
        Backend name.
    **options
        Passed to the backend's constructor.
    """
    if name not in BACKENDS:
        raise ValueError(f"solver must be one of {sorted(BACKENDS)}, got {name!r}")
    return BACKENDS[name](**options)
