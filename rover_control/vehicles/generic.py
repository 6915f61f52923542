"""The generic vehicle layout (``layout: generic``, the default): see ``base.VehicleLayout``."""

from rover_control.vehicles.base import VehicleLayout as Layout

__all__ = ['Layout']
