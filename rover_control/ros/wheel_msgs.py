"""Per-wheel arrays on the wire: sensor_msgs/JointState, stamped and named, one entry per wheel.

Only common_interfaces messages are used, so every per-wheel topic is a JointState whose
``name`` holds wheel names (``front_left`` ... in the rover config's order) and whose three
arrays carry the quantities below. The README's topic table repeats this.

=========================  =================  ======================  =====================
topic                      position           velocity                effort
=========================  =================  ======================  =====================
wheel_torque_cmd           (empty)            (empty)                 torque, N m
wheel_setpoints            (empty)            rolling rate, rad/s     (empty)
steering_cmd               angle, rad         (empty)                 (empty)
contact_angles             angle, rad         1.0 observed / 0.0 not  1-sigma, rad
ground_truth/contacts      angle, rad         1.0 in contact / 0.0    normal force, N
slip                       slip ratio         wheel ground speed, m/s  r * omega, m/s
wheel_torque_feedforward   normal force, N    friction used T/N       torque, N m
=========================  =================  ======================  =====================

(steering_cmd names one entry per steering joint: the steered wheel's name, or the joint's
name for a joint that turns several wheels, ``RoverModel.steering_channels``. A
wheel_torque_cmd with an empty effort and velocity 0 for every wheel is a brake request: the
plant holds the wheels at once.)

``read_wheel_array`` validates an incoming message and returns its arrays in the expected
wheel order, or raises WheelArrayError saying what was wrong: unknown or duplicate names,
missing wheels, wrong array lengths, NaN/inf, values beyond given bounds (what the rover can
physically do, ``rover_control.model.plausibility``). ``read_joint_state`` does the same for
joint_states, with each joint's angle range and rate bound.
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping, Optional, Sequence

import numpy as np
from sensor_msgs.msg import JointState

FIELDS = ('position', 'velocity', 'effort')
CONTACT_ANGLE_LIMIT = math.pi / 2   # rad, the physical bound of a contact angle


class WheelArrayError(ValueError):
    """An incoming per-wheel array is malformed; the message says how."""


def wheel_array(names: Sequence[str], stamp, frame_id: str = '',
                position: Optional[Iterable[float]] = None,
                velocity: Optional[Iterable[float]] = None,
                effort: Optional[Iterable[float]] = None) -> JointState:
    """A JointState for ``names`` with the given arrays (each as long as names, or None)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.name = list(names)
    for field, values in (('position', position), ('velocity', velocity),
                          ('effort', effort)):
        if values is None:
            continue
        arr = [float(v) for v in values]
        if len(arr) != len(msg.name):
            raise WheelArrayError(f'{field}: {len(arr)} values for {len(msg.name)} names')
        setattr(msg, field, arr)
    return msg


def read_wheel_array(msg: JointState, expected: Sequence[str],
                     fields: Sequence[str] = ('effort',),
                     bounds: Optional[Mapping[str, tuple]] = None) -> dict:
    """Arrays of ``fields`` from ``msg``, reordered to ``expected`` wheel names.

    Every expected name must appear exactly once and nothing else may; each requested field
    must have one finite value per name, within ``bounds[field] = (lo, hi)`` where given.
    Returns {field: np.ndarray (len(expected),)}.
    """
    names = list(msg.name)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise WheelArrayError(f'duplicate wheel names {dup}')
    unknown = sorted(set(names) - set(expected))
    if unknown:
        raise WheelArrayError(f'unknown wheel names {unknown} (expected {list(expected)})')
    missing = [n for n in expected if n not in names]
    if missing:
        raise WheelArrayError(f'missing wheels {missing}')
    order = [names.index(n) for n in expected]
    out = {}
    for field in fields:
        values = np.asarray(getattr(msg, field), dtype=float)
        if values.shape != (len(names),):
            raise WheelArrayError(f'{field} has {values.size} values for {len(names)} wheels')
        if not np.all(np.isfinite(values)):
            bad = [names[i] for i in np.flatnonzero(~np.isfinite(values))]
            raise WheelArrayError(f'{field} not finite for {bad}')
        if bounds and field in bounds:
            lo, hi = bounds[field]
            bad = [names[i] for i in np.flatnonzero((values < lo) | (values > hi))]
            if bad:
                worst = float(values[np.argmax(np.abs(values))])
                raise WheelArrayError(f'{field} beyond [{lo:.4g}, {hi:.4g}] (what the rover can '
                                      f'do) for {bad}: up to {worst:.4g}')
        out[field] = values[order]
    return out


def read_joint_state(msg: JointState, needed: Sequence[str],
                     fields: Sequence[str] = ('position', 'velocity'),
                     limits: Optional[Mapping[str, tuple]] = None) -> dict:
    """From a joint_states message (any order, may hold extra joints): the ``fields`` of the
    ``needed`` joints as {field: {joint: value}}; raises WheelArrayError naming duplicate or
    missing joints, non-finite values, or, with ``limits`` ({joint: (lowest angle, highest
    angle, largest |rate|)}, ``PhysicalBounds.joint_bounds``), angles and rates beyond them.
    A field the message leaves empty counts as missing."""
    index = {n: i for i, n in enumerate(msg.name)}
    if len(index) != len(msg.name):
        dup = sorted({n for n in msg.name if list(msg.name).count(n) > 1})
        raise WheelArrayError(f'joint_states has duplicate joint names {dup}')
    missing = [n for n in needed if n not in index]
    if missing:
        raise WheelArrayError(f'joint_states lacks joints {missing}')
    out = {}
    for field in fields:
        values = getattr(msg, field)
        if len(values) != len(msg.name):
            raise WheelArrayError(f'joint_states {field} has {len(values)} values for '
                                  f'{len(msg.name)} names')
        picked = {n: float(values[index[n]]) for n in needed}
        bad = [n for n, v in picked.items() if not np.isfinite(v)]
        if bad:
            raise WheelArrayError(f'joint_states {field} not finite for {bad}')
        if limits:
            bad = _beyond_limits(field, picked, limits)
            if bad:
                raise WheelArrayError(f'joint_states {field} beyond what the rover can do: '
                                      + ', '.join(bad))
        out[field] = picked
    return out


def _beyond_limits(field: str, values: Mapping[str, float], limits: Mapping[str, tuple]) -> list:
    """'joint value (bound)' for each value of ``field`` outside its joint's limits."""
    out = []
    for name, v in values.items():
        if name not in limits:
            continue
        lo, hi, rate = limits[name]
        if field == 'position' and not lo <= v <= hi:
            out.append(f'{name} {v:.4g} rad (range [{lo:.3g}, {hi:.3g}])')
        elif field == 'velocity' and abs(v) > rate:
            out.append(f'{name} {v:.4g} rad/s (bound {rate:.3g})')
    return out


def observed_contact_angles(msg: JointState, expected: Sequence[str]) -> np.ndarray:
    """A ``contact_angles`` message as (n,) rad in ``expected`` wheel order, NaN where the
    estimator flags the wheel not observed (velocity <= 0.5). The usual message (the
    estimator's own: these names in this order, finite, within +-CONTACT_ANGLE_LIMIT) is read
    in plain floats; anything else goes through ``read_wheel_array``. Raises WheelArrayError
    saying what is wrong (an angle beyond +-90 deg would be ground overhanging the wheel)."""
    n = len(expected)
    lim = CONTACT_ANGLE_LIMIT
    if (list(msg.name) == list(expected) and len(msg.position) == n
            and len(msg.velocity) == n and all(-lim <= p <= lim for p in msg.position)
            and all(map(math.isfinite, msg.velocity))):
        return np.array([p if v > 0.5 else math.nan
                         for p, v in zip(msg.position, msg.velocity)])
    arr = read_wheel_array(msg, expected, ('position', 'velocity'),
                           bounds={'position': (-lim, lim)})
    return np.where(arr['velocity'] > 0.5, arr['position'], np.nan)
