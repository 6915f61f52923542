"""Vehicle layouts: what the estimators, the inverse kinematics and the quasi-static model need
to know about a vehicle beyond its tree of links and joints.

A vehicle file (``config/vehicles/<name>.yaml``) names its layout (``layout: rocker_bogie``);
the layout is the module ``rover_control.vehicles.<layout>``, whose ``Layout`` class subclasses
``rover_control.vehicles.base.VehicleLayout``. A new kind of vehicle is one module here plus
its vehicle file. A file that names no layout gets ``generic``.
"""

from rover_control.model.plugins import plugin
from rover_control.vehicles.base import Side, VehicleError, VehicleLayout

__all__ = ['layout_of', 'Side', 'VehicleError', 'VehicleLayout']


def layout_of(model) -> VehicleLayout:
    """The layout of ``model`` (a ``RoverModel``).

    Raises VehicleError when the file names a layout that has no module here; the layout's
    methods raise it where the tree lacks the structure they need.
    """
    where = model.source or model.name
    try:
        module = plugin(__name__, model.layout, VehicleError, 'vehicle layout')
    except VehicleError as exc:
        raise VehicleError(f'{where}: {exc}') from None
    return module.Layout(model)
