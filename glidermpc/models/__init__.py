"""Glider models: continuous dynamics with analytic Jacobians."""
from .base import Model
from .depth import WithDepth
from .point_mass import PointMassModel
from .rigid_body import RigidBodyModel

__all__ = ["Model", "PointMassModel", "RigidBodyModel", "WithDepth"]
