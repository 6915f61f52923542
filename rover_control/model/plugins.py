"""Plug-in modules found by name: a vehicle layout (``rover_control.vehicles.<name>``) or a
contact law (``rover_control.contact.<name>``) is a module of its package, loaded on demand."""

import importlib
from types import ModuleType
from typing import Type


def plugin(package: str, name: str, error: Type[Exception], what: str) -> ModuleType:
    """The module ``<package>.<name>``.

    Raises ``error`` when ``name`` is not an identifier, names the interface module ``base``,
    or has no module in ``package`` (``what`` names the kind in the message); an import error
    inside the module itself propagates unchanged.
    """
    if not name.isidentifier() or name == 'base':
        raise error(f'{name!r} is not a {what} name')
    full = f'{package}.{name}'
    try:
        return importlib.import_module(full)
    except ModuleNotFoundError as exc:
        if exc.name != full:
            raise
        folder = package.replace('.', '/')
        raise error(f'no {what} {name!r} (a module {folder}/{name}.py)') from None
