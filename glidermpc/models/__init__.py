"""Glider models: continuous dynamics with analytic Jacobians."""
from .base import Model
from .point_mass import PointMassModel
from .rigid_body import RigidBodyModel

__all__ = ["Model", "PointMassModel", "RigidBodyModel"]
