"""Vehicle layouts: what the estimators, the inverse kinematics and the quasi-static model need
to know about a vehicle beyond its tree of links and joints.

A vehicle file (``config/vehicles/<name>.yaml``) names its layout (``layout: rocker_bogie``);
the layout is the module ``rover_control.vehicles.<layout>``, whose ``Layout`` class subclasses
``rover_control.vehicles.base.VehicleLayout``. A new kind of vehicle is one module here plus
its vehicle file. A file that names no layout gets ``generic``.
"""

import importlib

from rover_control.vehicles.base import Side, VehicleError, VehicleLayout

__all__ = ['layout_of', 'Side', 'VehicleError', 'VehicleLayout']


def layout_of(model) -> VehicleLayout:
    """The layout of ``model`` (a ``RoverModel``), checked against its tree.

    Raises VehicleError when the file names a layout that has no module here, or when the tree
    does not have the structure its layout needs.
    """
    name = model.layout
    if not name.isidentifier() or name == 'base':
        raise VehicleError(f'{model.source or model.name}: layout {name!r} is not a layout name')
    try:
        module = importlib.import_module(f'{__name__}.{name}')
    except ModuleNotFoundError as exc:
        if exc.name != f'{__name__}.{name}':
            raise
        raise VehicleError(f'{model.source or model.name}: no vehicle layout {name!r} (a module '
                           f'rover_control/vehicles/{name}.py)') from None
    return module.Layout(model)
