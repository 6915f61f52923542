"""Wheel-ground contact laws: what the controllers and the optimiser assume of the ground.

A law is the module ``rover_control.contact.<name>``, whose ``Law`` class subclasses
``rover_control.contact.base.ContactLaw``; ``contact_law(name, **params)`` builds one. A new
ground law is one module here plus the parameters that select it.
"""

import importlib

from rover_control.contact.base import ContactError, ContactLaw, friction_gauge

__all__ = ['contact_law', 'ContactError', 'ContactLaw', 'friction_gauge']


def contact_law(name: str = 'coulomb', **params) -> ContactLaw:
    """The law ``name`` built with ``params`` (its constructor's keyword arguments).

    Raises ContactError when there is no module ``rover_control/contact/<name>.py``.
    """
    if not name.isidentifier() or name == 'base':
        raise ContactError(f'{name!r} is not a contact-law name')
    try:
        module = importlib.import_module(f'{__name__}.{name}')
    except ModuleNotFoundError as exc:
        if exc.name != f'{__name__}.{name}':
            raise
        raise ContactError(f'no contact law {name!r} (a module rover_control/contact/'
                           f'{name}.py)') from None
    return module.Law(**params)
