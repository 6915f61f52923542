"""What the rover can physically do, and the checks every input is held to before it is used.

Pure module (numpy, no rclpy): the nodes call it on every message, and a message that fails is
rejected with the reason (``node_common.Diagnostics.reject``) and never reaches an estimator or
a controller. Units SI: m, s, rad, N m; rates rad/s, accelerations m/s^2.

Bounds from the vehicle file (``PhysicalBounds.from_rover``)
=============================================================
Every bound is an upper limit of what the rover described in ``config/<vehicle>.yaml`` can do,
with ``MARGIN`` (20 %) for noise, overshoot and the approximations below; a value beyond it is
a fault (a glitch, a unit mistake, a corrupted message), not a state of the rover. For the six-
wheel rocker-bogie (r = 0.06 m, 15 rad/s, 3 N m per wheel, 12.7 kg, base_link 0.20 m above flat
ground) the figures are in brackets.

* ``wheel_rate`` = MARGIN * omega_max: the wheel joint's velocity limit is the motors' no-load
  speed; the plant enforces it (measured at most 15.01 rad/s). [18 rad/s]
* ``speed`` = MARGIN * (r omega_max + sqrt(2 g h)), the fastest any point of the rover moves
  relative to the ground or to another part of it: the wheels' top rim speed plus the speed of a
  fall from h, the height of base_link above flat ground (the farthest the body can drop before
  it lies on the ground). Also the plausibility bound of the body-velocity estimate. [3.46 m/s]
* ``joint_rate`` = speed / lever: a passive (rocker, bogie) or steering joint turns at most as
  fast as a wheel it carries can move relative to the body, over the shortest distance from
  such a joint's axis to a wheel centre it carries (the rocker to the middle wheel). Steering
  joints are position-controlled at ``steering.rate_limit``, but the ground can back-drive them
  against their motor, so they share this bound. [0.14 m: 24.7 rad/s]
* ``angular_rate`` = 2 speed / d: a rigid body two of whose points, d apart, move at most at
  ``speed`` each, opposite ways, turns at most at 2 speed / d; d is the smallest distance between
  two wheel centres (front to middle wheel). [0.26 m: 26.6 rad/s]
* ``specific_force`` = g + speed / T_STOP: the hardest stop is from ``speed`` to rest within
  ``T_STOP`` (10 ms, one 100 Hz sample: a rigid impact, as pybullet's contacts are); an IMU
  averaging over a longer sample reports less. The plant's impacts reached 99 m/s^2 driving off
  a 0.2 m step at 0.5 m/s. [356 m/s^2]
* ``acceleration`` = n tau_max / (m r): the most the motors can accelerate the rover. Faster
  changes of velocity do happen (impacts) but last a sample or so; the velocity filter does not
  integrate an IMU sample beyond this bound (its innovation gate, ``traction``). [23.6 m/s^2]
* ``torque`` = tau_max; ``joint_limits``: each passive and steering joint's range from the file,
  widened by ``JOINT_LIMIT_MARGIN`` (pybullet's limits are soft; measured within them).

Not from the vehicle file: ``QUATERNION_TOLERANCE`` (an orientation is a unit quaternion to
float32 precision and any filter's normalisation; 0.01 is generous, and a quaternion outside it
is rejected, never normalised silently) and ``ATTITUDE_NOISE`` (the attitude may jump by this
on top of ``angular_rate`` times the time between two samples: sensor noise, 0.002 rad on the
plant).

Stamps
======
Every node takes its "now" (data time) from the ``joint_states`` stamps. ``Timeline`` keeps that
clock monotonic: a stamp before the latest ("from the past") or more than ``MAX_STAMP_STEP``
after it is rejected, unless ``RESTART_CONFIRM`` messages in a row continue such a stamp with
increasing stamps and none continues the old clock in between: then it is a new clock (a
restarted simulation, a replayed bag) and the node restarts on it. A burst of zero-stamped or
stale messages amid the real ones never qualifies, since the real stream keeps continuing the
old clock. Every other input (``StampOrder``): not older than the previous accepted message of
that stream (equal is a repeat), and not more than ``STAMP_AHEAD`` ahead of the data time (a
message cannot be about a state that has not been measured; without that bound a single forged
far-future stamp would make every real message look old). The bound is wide because the data
time is the latest ``joint_states`` this node has processed: a node descheduled on a busy
machine wakes to its other inputs stamped with states it has not seen yet (the traction
controller 0.16 s behind the kinematics node's set-points, with two CPU-bound processes
beside the suite). It is above the controllers' input timeout (0.2 s), after which a node that
lags stops by itself, and a genuine stamp is a real state's time, so accepting it early moves
no deadline.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import itertools
import math
from typing import Mapping, Optional, Sequence

import numpy as np

from rover_control.model.spatial import quaternion_angle

GRAVITY = 9.81              # m/s^2
MARGIN = 1.2                # on every bound derived from the vehicle file
T_STOP = 0.01               # s, the shortest stop from full speed (a rigid impact)
JOINT_LIMIT_MARGIN = 0.1    # rad, beyond the passive / steering joint limits
QUATERNION_TOLERANCE = 0.01  # | |q| - 1 | above this: not an orientation
ATTITUDE_NOISE = 0.05       # rad, attitude jump allowed on top of angular_rate * dt
MAX_STAMP_STEP = 1.0        # s, the largest forward step of the data time taken at once
RESTART_CONFIRM = 3         # messages in a row that establish a new clock
STAMP_AHEAD = 0.5           # s, how far another input's stamp may lead the data time
_EPS = 1e-9                 # s, stamp comparisons


@dataclass(frozen=True)
class PhysicalBounds:
    """Upper bounds of what the rover can do (module docstring); build with ``from_rover``.

    wheel_rate, joint_rate, angular_rate: rad/s. speed: m/s. specific_force, acceleration:
    m/s^2. torque: N m. joint_limits: {joint: (lower, upper)} rad for the passive and steering
    joints (wheel joints turn without limit). The ``*_source`` values record what each bound
    was derived from (lever, wheel distance, fall height: m).
    """

    wheel_rate: float
    speed: float
    joint_rate: float
    angular_rate: float
    specific_force: float
    acceleration: float
    torque: float
    joint_limits: Mapping[str, tuple] = field(default_factory=dict)
    lever: float = math.nan
    wheel_distance: float = math.nan
    fall_height: float = math.nan

    @classmethod
    def from_rover(cls, model) -> 'PhysicalBounds':
        """The bounds of a ``geometry.RoverModel`` (derivation in the module docstring)."""
        r = float(model.wheel_radius)
        omega = float(model.wheel_max_speed)
        centres = model.wheel_centres()
        fall = float(r - centres[:, 2].min())          # base_link height above flat ground
        speed = MARGIN * (r * omega + math.sqrt(2.0 * GRAVITY * fall))
        frames = model.joint_frames()
        levers = []
        for wheel, centre in zip(model.wheels, centres):
            for joint in model.chain(wheel.link):
                if joint.kind in ('passive', 'steering'):
                    origin, axis = frames[joint.name]
                    d = float(np.linalg.norm(np.cross(axis, centre - origin)))
                    if d > 1e-6:        # a steering axis through the wheel centre: no lever
                        levers.append(d)
        lever = min(levers) if levers else math.inf
        pairs = [float(np.linalg.norm(a - b)) for a, b in itertools.combinations(centres, 2)]
        distance = min(pairs) if pairs else math.inf
        limits = {name: (j.lower - JOINT_LIMIT_MARGIN, j.upper + JOINT_LIMIT_MARGIN)
                  for name, j in model.joints.items() if j.kind in ('passive', 'steering')}
        n = len(model.wheels)
        tau = float(model.wheel_torque_limit)
        return cls(wheel_rate=MARGIN * omega, speed=speed,
                   joint_rate=speed / lever if lever < math.inf else MARGIN * omega,
                   angular_rate=2.0 * speed / distance if distance < math.inf else math.inf,
                   specific_force=GRAVITY + speed / T_STOP,
                   acceleration=n * tau / (model.total_mass * r), torque=tau,
                   joint_limits=limits, lever=lever, wheel_distance=distance,
                   fall_height=fall)

    def joint_bounds(self, model) -> dict:
        """{movable joint: (lowest angle, highest angle, largest |rate|)} in rad, rad/s: what a
        joint_states message may report (wheel angles are unbounded)."""
        out = {}
        for name in model.movable_joints:
            if model.joints[name].kind == 'wheel':
                out[name] = (-math.inf, math.inf, self.wheel_rate)
            else:
                lo, hi = self.joint_limits.get(name, (-math.inf, math.inf))
                out[name] = (lo, hi, self.joint_rate)
        return out

    def as_dict(self) -> dict:
        """The bounds as plain numbers (diagnostics, docs)."""
        return {'wheel_rate': self.wheel_rate, 'speed': self.speed,
                'joint_rate': self.joint_rate, 'angular_rate': self.angular_rate,
                'specific_force': self.specific_force, 'acceleration': self.acceleration,
                'torque': self.torque}


def beyond(values, lo: float, hi: float) -> list:
    """Indices of ``values`` outside [lo, hi] (NaN counts as outside)."""
    return [i for i, v in enumerate(values) if not lo <= v <= hi]


def quaternion_problem(q: Sequence[float]) -> Optional[str]:
    """Why (x, y, z, w) is not an orientation (non-finite, or its norm not within
    QUATERNION_TOLERANCE of 1), or None."""
    if len(q) != 4 or not all(map(math.isfinite, q)):
        return f'orientation not finite: {tuple(q)}'
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        return (f'orientation quaternion norm {norm:.4g}, not a unit quaternion (within '
                f'{QUATERNION_TOLERANCE:g})')
    return None


class StampOrder:
    """The stamps of one input stream (module docstring, "Stamps"): ``check(stamp, now)``
    returns why a stamp is refused, or None and remembers it. ``now``: the data time (s) or
    None when there is none yet."""

    def __init__(self, what: str, ahead: float = STAMP_AHEAD):
        self.what = what
        self.ahead = ahead
        self.last = None

    def check(self, stamp: float, now: Optional[float]) -> Optional[str]:
        if not math.isfinite(stamp):
            return f'{self.what} stamp not finite'
        if self.last is not None and stamp < self.last - _EPS:
            return (f'{self.what} stamp {stamp:.3f} s is {self.last - stamp:.3f} s before the '
                    'previous one (out of order or from the past)')
        if now is not None and stamp > now + self.ahead + _EPS:
            return (f'{self.what} stamp {stamp:.3f} s is {stamp - now:.3f} s ahead of the '
                    f'latest state at {now:.3f} s (from the future)')
        self.last = stamp
        return None

    def reset(self):
        self.last = None


class Timeline:
    """Monotonic data time from a stream's stamps, with restarts (module docstring, "Stamps").

    ``check(t)`` says whether a message stamped ``t`` continues the clock: ('ok', ''), ('restart',
    why) when it confirms a new clock, or ('reject', why); ``commit(t)`` makes an accepted stamp
    the latest (call it once the message's content has passed too, so a malformed message never
    moves the clock). Equal stamps are repeats (accepted).
    """

    def __init__(self, what: str = 'joint_states', max_step: float = MAX_STAMP_STEP,
                 confirm: int = RESTART_CONFIRM):
        self.what = what
        self.max_step = max_step
        self.confirm = confirm
        self.latest = None
        self._candidate = None     # (latest stamp of a would-be new clock, messages on it)

    def check(self, t: float) -> tuple:
        if not math.isfinite(t):
            return 'reject', f'{self.what} stamp not finite'
        last = self.latest
        if last is None or last - _EPS <= t <= last + self.max_step:
            return 'ok', ''
        cand = self._candidate
        if cand is not None and cand[0] + _EPS < t <= cand[0] + self.max_step:
            cand = (t, cand[1] + 1)
        else:
            cand = (t, 1)
        self._candidate = cand
        if cand[1] >= self.confirm:
            return 'restart', (f'{self.what} restarted its clock: {self.confirm} messages in a '
                               f'row from {t:.3f} s, after {last:.3f} s')
        if t < last:
            return 'reject', (f'{self.what} stamp {t:.3f} s went backwards {last - t:.3f} s '
                              f'from {last:.3f} s (from the past)')
        return 'reject', (f'{self.what} stamp {t:.3f} s jumps {t - last:.3f} s ahead of '
                          f'{last:.3f} s (more than {self.max_step:g} s)')

    def commit(self, t: float):
        self.latest = t
        self._candidate = None

    def reset(self):
        self.latest = None
        self._candidate = None


class ImuCheck:
    """Validation of a stream of imu samples against ``PhysicalBounds``: finite, a unit
    quaternion (or none, REP 145), angular rate, specific force and the attitude's change since
    the last accepted sample within what the rover can do, stamps in order. ``check`` returns
    why a sample is refused, or None and remembers it."""

    def __init__(self, bounds: PhysicalBounds, ahead: float = STAMP_AHEAD):
        self.bounds = bounds
        self.order = StampOrder('imu', ahead)
        self._attitude = None      # (stamp, quaternion) of the last accepted sample

    def check(self, stamp: float, orientation: Optional[Sequence[float]],
              angular_velocity: Sequence[float], linear_acceleration: Sequence[float],
              now: Optional[float]) -> Optional[str]:
        """orientation (x, y, z, w) or None (the message carries none); angular_velocity
        rad/s; linear_acceleration (specific force) m/s^2; stamp and now (data time) s."""
        b = self.bounds
        rates = tuple(angular_velocity)
        force = tuple(linear_acceleration)
        if not all(map(math.isfinite, rates + force)):
            return 'angular velocity or linear acceleration not finite'
        if orientation is not None:
            problem = quaternion_problem(tuple(orientation))
            if problem:
                return problem
        w = math.sqrt(sum(c * c for c in rates))
        if w > b.angular_rate:
            return (f'angular velocity {w:.4g} rad/s beyond the {b.angular_rate:.3g} rad/s the '
                    'rover can turn at')
        f = math.sqrt(sum(c * c for c in force))
        if f > b.specific_force:
            return (f'linear acceleration {f:.4g} m/s^2 beyond the {b.specific_force:.3g} '
                    'm/s^2 the rover can feel (an impact from full speed)')
        previous = self._attitude
        if orientation is not None and previous is not None:
            dt = stamp - previous[0]
            if dt >= -_EPS:
                turned = quaternion_angle(previous[1], orientation)
                allowed = b.angular_rate * max(dt, 0.0) + ATTITUDE_NOISE
                if turned > allowed:
                    return (f'attitude turned {turned:.3g} rad in {max(dt, 0.0):.3g} s, beyond '
                            f'the {b.angular_rate:.3g} rad/s the rover can turn at')
        problem = self.order.check(stamp, now)
        if problem:
            return problem
        if orientation is not None:
            self._attitude = (stamp, tuple(orientation))
        return None

    def reset(self):
        self.order.reset()
        self._attitude = None
