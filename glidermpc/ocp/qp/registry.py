"""The QP backends by name."""
from __future__ import annotations

from glidermpc.ocp.qp.backends import ClarabelBackend, CvxpyBackend, OSQPBackend
from glidermpc.ocp.qp.ipm_backend import BandedIPMBackend

__all__ = ["BACKENDS", "make_backend"]


#: QP backends by name; ``auto`` is the banded method, which hands what it cannot take to OSQP.
BACKENDS = {"auto": BandedIPMBackend, "ipm": BandedIPMBackend, "osqp": OSQPBackend, "clarabel": ClarabelBackend,
            "cvxpy": CvxpyBackend}


def make_backend(name: str, **options):
    """A fresh backend by name: one of ``auto`` (= ``ipm``), ``ipm``, ``osqp``, ``clarabel``, ``cvxpy``.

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
