"""Wheel-ground contact laws: what the controllers and the optimiser assume of the ground.

A law is the module ``rover_control.contact.<name>``, whose ``Law`` class subclasses
``rover_control.contact.base.ContactLaw``; ``contact_law(name, **params)`` builds one. A new
ground law is one module here plus the parameters that select it.
"""

from rover_control.contact.base import ContactError, ContactLaw, friction_gauge
from rover_control.model.plugins import plugin

__all__ = ['contact_law', 'ContactError', 'ContactLaw', 'friction_gauge']


def contact_law(name: str = 'coulomb', **params) -> ContactLaw:
    """The law ``name`` built with ``params`` (its constructor's keyword arguments).

    Raises ContactError when there is no module ``rover_control/contact/<name>.py``.
    """
    return plugin(__name__, name, ContactError, 'contact law').Law(**params)
