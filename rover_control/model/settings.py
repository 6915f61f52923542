"""One declaration per parameter: name, type, default, range or choices, unit, description.

A pure module's settings dataclass declares each field with ``setting(...)``; from that one
declaration come the node's ROS parameter declarations and descriptors
(``rover_control.ros.node_common.ParamSet``), the validation of a settings object
(``check``), docs/parameters.md (``rover_control.tools.docs``) and the check of the shipped
params files (``test/test_parameters.py``). A node's own parameters (not of a pure module) are
``Param`` objects written in the node.

    @dataclass(frozen=True)
    class Gains:
        kp: float = setting(0.2, 'proportional gain', 'N m s/rad', 0.0, 1.0)
        mode: str = setting('lq', 'controller', choices=('speed_pi', 'lq'))

    params_of(Gains)          # [Param('kp', 0.2, ...), Param('mode', 'lq', ...)]
    check(Gains(kp=2.0))      # ValueError: kp = 2.0 outside [0, 1]

Pure: no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from functools import lru_cache
import math
from typing import Any, Mapping, Optional, Type

_KEY = 'rover_control.setting'


@dataclass(frozen=True)
class Param:
    """A parameter's contract: name, default (its type is the parameter's type), description,
    unit, range [lo, hi] for numbers, allowed values for strings, read-only flag."""

    name: str
    default: Any
    description: str
    unit: str = ''
    lo: Optional[float] = None
    hi: Optional[float] = None
    choices: tuple = ()
    read_only: bool = False

    @property
    def is_double(self) -> bool:
        return isinstance(self.default, float)

    def problem(self, value) -> Optional[str]:
        """Why ``value`` is not allowed (type, finiteness, range, choices), or None."""
        if self.choices:
            return None if value in self.choices else (
                f'{self.name} = {value!r} not one of {list(self.choices)}')
        if isinstance(self.default, bool):
            return None if isinstance(value, bool) else f'{self.name} = {value!r} is not a bool'
        if isinstance(self.default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f'{self.name} = {value!r} is not a number'
            if isinstance(self.default, int) and not isinstance(value, int):
                return f'{self.name} = {value!r} is not an integer'
            if not math.isfinite(value):
                return f'{self.name} = {value!r} is not finite'
            lo = -math.inf if self.lo is None else self.lo
            hi = math.inf if self.hi is None else self.hi
            if not lo <= value <= hi:
                return f'{self.name} = {value!r} outside [{lo:g}, {hi:g}]'
        return None


def setting(default, description: str, unit: str = '', lo: Optional[float] = None,
            hi: Optional[float] = None, choices: tuple = (), read_only: bool = False):
    """A dataclass field declared as a parameter (the field's name is the parameter's)."""
    spec = Param('', default, description, unit, lo, hi, tuple(choices), read_only)
    return field(default=default, metadata={_KEY: spec})


def params_of(cls: Type, ranges: Optional[Mapping[str, tuple]] = None) -> list:
    """The Params of every ``setting`` field of dataclass ``cls``, in field order;
    ``ranges``: {name: (lo, hi)} replacing a declared range (a limit that depends on the
    vehicle, for the default vehicle's docs)."""
    out = list(_declared(cls))
    if ranges:
        out = [replace(p, lo=ranges[p.name][0], hi=ranges[p.name][1]) if p.name in ranges
               else p for p in out]
    return out


@lru_cache(maxsize=None)
def _declared(cls: Type) -> tuple:
    """The Params of ``cls``'s ``setting`` fields (a class's fields do not change)."""
    return tuple(replace(f.metadata[_KEY], name=f.name) for f in fields(cls)
                 if _KEY in f.metadata)


def check(obj, error: Type[Exception] = ValueError):
    """Raise ``error`` naming the first ``setting`` field of ``obj`` whose value is not
    allowed; returns ``obj``."""
    for spec in params_of(type(obj)):
        reason = spec.problem(getattr(obj, spec.name))
        if reason:
            raise error(reason)
    return obj


def from_values(cls: Type, values, **extra):
    """``cls`` built from the ``setting`` fields found as attributes of ``values`` (a
    parameter snapshot), plus ``extra``."""
    kwargs = {p.name: getattr(values, p.name) for p in params_of(cls)}
    kwargs.update(extra)
    return cls(**kwargs)
