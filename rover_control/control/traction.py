"""Slip estimation and LQ traction control of a wheeled rover (seed 002 section 6).

Pure module (numpy / scipy, no rclpy): ``rover_control.nodes.traction_node`` wraps it, the
benchmark ``rover_bench traction`` runs it against the pybullet plant in-process. Units SI (m, s,
rad, N, N m); vectors in ``base_link`` (REP 103) unless named ``_world``. Per-wheel arrays follow
the rover config's wheel order. The derivations and the reasons for each choice are in
docs/design.md, "Slip and traction control" and "Estimator health and the supervisor".

* The body-velocity estimate: ``rover_control.estimation.body_velocity.BodyVelocityEstimator``
  (the base_link origin's world velocity and the accelerometer bias, ``dv/dt = R (f - b) + g``)
  corrected here per wheel by the rolling constraint (FK-1, ``rover_control.control.kinematics``)
  and by the no-side-slip and no-penetration constraints (``TractionController._correct``);
  slipping wheels are not trusted (``trust_holdoff``, a one-sided chi-square gate). Its verified
  value is ``TractionOutput.body_velocity``, which the node publishes for the odometry.
* ``slip_ratio``: seed 002 eq. (20), ``S = (r omega - v) / (r omega)`` driving and
  ``(r omega - v) / v`` braking, in the direction of travel, the denominator floored at
  ``speed_floor``.
* ``slip_linearisation``: eq. (22), one wheel's slip dynamics (eqs. (18)-(21) with the load
  force the paper leaves out) linearised about ``(S*, tau*)``; ``mu'(S*)`` from the ground law
  (``rover_control.contact``; Coulomb by default, ``friction_slope``).
* ``lq_gains``, ``lq_gains_closed_form``, ``GainSchedule``: LQ with integral action, eqs.
  (24)-(27), weights ``Q (v / v_ref)^2``, gains scheduled on the wheel's ground speed.
* ``WheelLoop``: per wheel a speed PI and a driving and a braking slip limiter joined by a
  min / max selector (``mode``: ``speed_pi`` the PI alone, or ``lq``); ``tau*`` from the
  traction-torque observer ``r F_t = tau - J domega/dt``; back-calculation anti-windup against
  the applied torque; the speed integral split into the body demand along the motion and a
  leaking per-wheel part; the optional feedforward torque added to the PI.
* ``TractionController``: all of it for the whole rover, one ``step`` per joint_states sample
  (with the IMU sample of the same period), with the estimator's health checks and the
  supervisor (``supervise``) that brakes instead of driving on a bad estimate.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field
import math
from typing import Mapping, Optional

import numpy as np
from scipy.linalg import solve_continuous_are

from rover_control.contact import ContactLaw, ground_law, GROUNDS
from rover_control.contact.base import slip_and_direction
from rover_control.estimation.body_velocity import BodyVelocityEstimator, finite_vector
from rover_control.model.description import RoverModel
from rover_control.model.plausibility import PhysicalBounds
from rover_control.model.settings import check, setting
from rover_control.model.spatial import (cross, cross_each,
                                         quaternion_matrix as spatial_quaternion_matrix,
                                         SpatialError)
from rover_control.model.tree import TreeWalk

GRAVITY = 9.81                   # m/s^2
MODES = ('speed_pi', 'lq')
KNOWN_ANGLE_SIGMA = 0.05     # rad, assumed error of a given contact angle
UNKNOWN_ANGLE_SIGMA = 0.5    # rad, of the ground-parallel-to-the-body fallback
TORQUE_DEADBAND = 0.02       # N m: below this a wheel's traction says nothing about its slip
RELEASE_FRACTION = 0.5   # a slip limiter lets go when |S| falls below this share of its set-point
OBSERVER_WARMUP = 3      # ticks before the traction-torque observer is used
MOTION_RATE = 1e-3       # rad/s: rms wheel set-point below which the motion is taken straight
IDLE_RATE = 1e-3         # rad/s: every set-point at most this is no command: brake
RIGID_SLIP_SETPOINT = 0.2   # S* on rigid ground when slip_setpoint is 0 (seed 002 section 7)
MIN_SLIP_SETPOINT = 0.02    # smallest S* an operator may set
SOIL_SLIP_SIGMA = 0.05   # 1-sigma error of the slip a soil law predicts from a wheel's torque
# s of the wheels disagreeing with the estimate before it is in doubt: a contact shock, or an
# IMU sample a period late, makes them disagree for a tick or two
DOUBT_TIME = 0.02
# s the wheels must then agree with a reset or doubted estimate before it is driven on: long
# enough for an IMU still bad to show again (the bias it pushes in passes BIAS_LIMIT)
SETTLE_TIME = 0.1
# m/s: the wheels disagree with the estimate only beyond this. On the demo course the
# estimate lagged or led the wheels by up to 0.03 m/s at every wheel alike as the rover
# started from rest; one 15 m/s^2 glitch makes 0.15 m/s of it.
DISAGREE_SPEED = 0.05
_EPS = 1e-12


class TractionError(ValueError):
    """A traction setting or input is invalid; the message says which and why."""


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TractionParams:
    """Every tunable number of the traction controller: each field is the traction_controller
    node's parameter of that name (``rover_control.model.settings``).

    ``validated()`` returns self or raises TractionError naming the first bad field.
    """

    mode: str = setting('lq', 'speed_pi: per-wheel speed PI (baseline); lq: with LQ slip '
                        'limiters', choices=MODES)
    use_feedforward: bool = setting(False, 'add wheel_torque_feedforward (torque optimiser) to '
                                    'the speed loop when fresh')
    ground: str = setting('rigid', 'the ground the LQ design and S* assume: rigid (Coulomb, '
                          'friction_slope) or a soil preset (rover_control.contact.soils; set it '
                          "to the plant's ground)", choices=GROUNDS, read_only=True)
    slip_setpoint: float = setting(0.0, 'driving slip S* the limiter holds a slipping wheel at; '
                                   "0: the ground's (0.2 on rigid, the slip of peak tractive "
                                   'efficiency on soil)', '', 0.0, 0.8)
    brake_slip_setpoint: float = setting(0.2, 'braking slip magnitude the limiter allows', '',
                                         0.02, 0.8)
    q_slip: float = setting(0.008, 'LQ weight Q11 on the slip error at reference_speed', '',
                            0.0, 1e6)
    q_integral: float = setting(3.3, 'LQ weight Q22 on the slip-error integral at '
                                'reference_speed', '1/s^2', 1e-9, 1e6)
    r_torque: float = setting(1.0, 'LQ weight R on the torque deviation', '1/(N m)^2',
                              1e-6, 1e6)
    friction_slope: float = setting(0.0, "slope mu'(S*) of the Coulomb law the linearisation "
                                    'assumes (rover_control.contact.coulomb; 0 = sliding '
                                    'friction, as in pybullet)', '', 0.0, 100.0)
    reference_speed: float = setting(0.055, 'speed at which the Q weights apply (Q scales with '
                                     '(v/v_ref)^2)', 'm/s', 0.005, 2.0)
    speed_kp: float = setting(0.2, 'wheel speed PI proportional gain', 'N m s/rad', 0.0, 1.0)
    speed_ki: float = setting(1.0, 'wheel speed PI integral gain', 'N m/rad', 0.0, 20.0)
    integral_leak_time: float = setting(1.0, "decay time of the speed integral's push-pull part "
                                        '(torque that moves nothing); the body-space part keeps '
                                        'full integral action', 's', 0.01, 1e6)
    # the node narrows the range to its vehicle's motor limit (TORQUE_LIMIT_RANGE)
    torque_limit: float = setting(3.0, 'motor torque clamp (at most the vehicle file limit)',
                                  'N m', 0.0, 100.0)
    tracking_time: float = setting(0.05, 'anti-windup back-calculation time constant', 's',
                                   1e-3, 10.0)
    observer_time: float = setting(0.02, 'low-pass of the traction-torque observer', 's',
                                   0.0, 1.0)
    speed_floor: float = setting(0.02, 'slip-ratio denominator floor and lowest gain-schedule '
                                 'speed', 'm/s', 1e-3, 0.5)
    max_schedule_speed: float = setting(1.0, 'highest gain-schedule speed', 'm/s', 0.01, 10.0)
    accel_noise: float = setting(0.03, 'velocity filter: IMU specific-force noise per sample',
                                 'm/s^2', 1e-4, 10.0)
    accel_bias_walk: float = setting(2e-4, 'velocity filter: accelerometer bias random walk',
                                     'm/s^2/sqrt(s)', 0.0, 1.0)
    wheel_speed_noise: float = setting(0.002, 'velocity filter: rolling-constraint noise',
                                       'm/s', 1e-5, 1.0)
    slip_gate: float = setting(9.0, 'velocity filter: chi-square gate of a wheel row', '',
                               1.0, 1e4)
    trust_slip: float = setting(0.1, 'velocity filter: |S| above which a wheel is not trusted',
                                '', 0.01, 1.0)
    trust_holdoff: float = setting(0.5, 'velocity filter: time a wheel stays untrusted after '
                                   'slipping', 's', 0.0, 10.0)
    input_timeout: float = setting(0.2, 'wheel_setpoints / imu / joint_states older than this '
                                   'stop the torques', 's', 0.01, 10.0)
    rejection_hold: float = setting(0.2, 'brake this long (data time) after a rejected '
                                    'joint_states, imu or wheel_setpoints message', 's',
                                    0.0, 10.0)
    disagreement_time: float = setting(0.25, 'velocity filter: reset it when every wheel '
                                       'disagrees with it alike, with no traction force to '
                                       'explain it, this long', 's', 0.01, 10.0)
    settled_sigma: float = setting(0.02, 'velocity filter: after a reset, brake until its '
                                   '1-sigma is below this', 'm/s', 1e-4, 1.0)

    def validated(self) -> 'TractionParams':
        check(self, TractionError)
        if 0.0 < self.slip_setpoint < MIN_SLIP_SETPOINT:
            raise TractionError(f'slip_setpoint = {self.slip_setpoint} must be 0 (the '
                                f"ground's) or at least {MIN_SLIP_SETPOINT}")
        if self.speed_floor >= self.max_schedule_speed:
            raise TractionError('speed_floor must be below max_schedule_speed')
        return self


@dataclass(frozen=True)
class WheelSlipModel:
    """The single-wheel model of the slip dynamics: radius (m), spin inertia J (kg m^2), the
    mass the wheel carries (kg), its nominal normal force (N)."""

    radius: float
    inertia: float
    mass: float
    normal_force: float
    width: float = 0.05

    @classmethod
    def from_rover(cls, model: RoverModel) -> 'WheelSlipModel':
        """Wheel radius and spin inertia (about its axle) from the description; each wheel
        carries an equal share of the rover's weight."""
        wheel = model.wheels[0]
        link = model.links[wheel.link]
        axis = np.asarray(model.joints[wheel.joint].axis, dtype=float)
        inertia = float(axis @ link.inertial.inertia @ axis)
        n = len(model.wheels)
        mass = model.total_mass / n
        return cls(radius=float(model.wheel_radius), inertia=inertia, mass=mass,
                   normal_force=mass * GRAVITY, width=float(model.wheel_width))


# --------------------------------------------------------------------------------------------
# Slip ratio
# --------------------------------------------------------------------------------------------

def slip_ratio(rim_speed, ground_speed, speed_floor: float = 0.01) -> np.ndarray:
    """Yoshida & Hamano slip ratio (seed 002 eq. (20)), in the direction of travel.

    Args:
        rim_speed: r * omega, m/s (array or scalar), + forward.
        ground_speed: the wheel's travelling speed along the ground, m/s, + forward.
        speed_floor: m/s > 0, the smallest denominator (guard near zero speed).
    Returns:
        S in [-1, 1]: (x - v) / x when driving (|x| > |v|), (x - v) / v when braking, both
        taken in the direction of the larger of the two speeds, so reverse driving gives the
        same signs; never NaN for finite inputs.

    Example::

        >>> slip_ratio([0.1, 0.05, 0.0], [0.05, 0.1, 0.0])
        array([ 0.5, -0.5,  0. ])
    """
    if not speed_floor > 0:
        raise TractionError(f'speed_floor must be > 0, got {speed_floor}')
    x = np.asarray(rim_speed, dtype=float)
    v = np.asarray(ground_speed, dtype=float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise TractionError('slip_ratio needs finite speeds')
    return slip_and_direction(x, v, speed_floor)[0]


# --------------------------------------------------------------------------------------------
# Slip dynamics and LQ design
# --------------------------------------------------------------------------------------------

def slip_linearisation(speed: float, slip: float, wheel: WheelSlipModel,
                       law: Optional[ContactLaw] = None,
                       normal_force: Optional[float] = None) -> tuple:
    """(a, b) of the linearised slip dynamics dS/dt = a (S - S*) + b (tau - tau*), eq. (22).

    Args:
        speed: ground speed magnitude, m/s > 0 (the schedule variable).
        slip: the equilibrium slip S* (> 0 driving, < 0 braking).
        wheel: WheelSlipModel.
        law: the assumed ground law (``rover_control.contact``), whose ``slope`` is mu'(S*);
            default Coulomb (mu'(S*) = 0 while sliding).
        normal_force: N; default the wheel model's nominal share.
    Returns:
        a (1/s), b (1/(N m s)).
    """
    if not speed > 0:
        raise TractionError(f'speed must be > 0 for the slip linearisation, got {speed}')
    if not -1.0 < slip < 1.0:
        raise TractionError(f'equilibrium slip must lie in (-1, 1), got {slip}')
    r, j, m = wheel.radius, wheel.inertia, wheel.mass
    fz = wheel.normal_force if normal_force is None else float(normal_force)
    if slip >= 0.0:
        kappa = (1.0 - slip) ** 2 * r * r / j + (1.0 - slip) / m
        b = (1.0 - slip) ** 2 * r / (j * speed)
    else:
        kappa = r * r / j + (1.0 + slip) / m
        b = r / (j * speed)
    mu_slope = 0.0 if law is None else law.slope(slip, fz)
    a = -kappa * fz * mu_slope / speed
    return a, b


def augmented_system(a: float, b: float) -> tuple:
    """(A, B) of the slip error augmented with its integral: x = (S - S*, int (S - S*) dt)."""
    return np.array([[a, 0.0], [1.0, 0.0]]), np.array([[b], [0.0]])


def _weights(q_slip, q_integral, r_torque):
    if not (q_slip >= 0.0 and q_integral > 0.0 and r_torque > 0.0):
        raise TractionError('LQ weights need q_slip >= 0, q_integral > 0, r_torque > 0; got '
                            f'{q_slip}, {q_integral}, {r_torque}')
    return np.diag([float(q_slip), float(q_integral)]), np.array([[float(r_torque)]])


def lq_gains(a: float, b: float, q_slip: float, q_integral: float, r_torque: float) -> tuple:
    """LQ gains of the augmented slip dynamics from scipy's continuous ARE.

    Returns:
        (K (2,), P (2, 2)): tau - tau* = -K @ (S - S*, z), P the Riccati solution.
    """
    if not (math.isfinite(a) and math.isfinite(b) and b != 0.0):
        raise TractionError(f'need finite a and nonzero finite b, got a={a}, b={b}')
    A, B = augmented_system(a, b)
    Q, R = _weights(q_slip, q_integral, r_torque)
    P = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P).reshape(-1)
    return K, P


def lq_gains_closed_form(a: float, b: float, q_slip: float, q_integral: float,
                         r_torque: float) -> tuple:
    """The same (K, P) from the 2x2 closed form (docs/design.md, "LQ design"; no solver)."""
    _weights(q_slip, q_integral, r_torque)
    if not (math.isfinite(a) and math.isfinite(b) and b != 0.0):
        raise TractionError(f'need finite a and nonzero finite b, got a={a}, b={b}')
    beta = b * b / r_torque
    p2 = math.sqrt(q_integral * r_torque) / abs(b)
    root = math.sqrt(a * a + beta * (q_slip + 2.0 * p2))
    p1 = (a + root) / beta
    p3 = p2 * (beta * p1 - a)
    P = np.array([[p1, p2], [p2, p3]])
    K = np.array([b * p1, b * p2]) / r_torque
    return K, P


@dataclass(frozen=True)
class Gains:
    """LQ gains at one speed: driving (k1, k2) and braking (k1b, k2b) limiters."""

    k1: float
    k2: float
    k1b: float
    k2b: float


class GainSchedule:
    """K(v) for the driving and braking slip limiters on a log-spaced grid of ground speeds.

    The weights follow Q(v) = Q (v / reference_speed)^2 (docs/design.md, "LQ design") and the
    Riccati equation is solved at every grid speed; ``gains(v)`` interpolates linearly in v,
    clamping v to the grid.

    solver: 'care' solves every grid point with scipy's ``solve_continuous_are``; the default
    'closed_form' uses the 2x2 closed form there (equal to scipy's to 1e-8, see the tests) and
    checks it against scipy's CARE at ``reference_speed`` here, raising TractionError if they
    disagree. The reason: scipy takes 5-20 ms per solve, so 50 of them would stall a live
    parameter change by up to a second of the 100 Hz loop; the closed form takes microseconds.
    """

    def __init__(self, params: TractionParams, wheel: WheelSlipModel,
                 normal_force: Optional[float] = None, points: int = 25,
                 solver: str = 'closed_form'):
        if solver not in ('closed_form', 'care'):
            raise TractionError(f"solver must be 'closed_form' or 'care', got {solver!r}")
        p = params.validated()
        self.params = p
        self.wheel = wheel
        self.normal_force = normal_force
        self.law = ground_law(p.ground, wheel.radius, wheel.width, wheel.normal_force,
                              p.friction_slope)
        suggested = self.law.setpoint_slip()
        # S* of the driving limiter: the operator's, else the ground law's (docs/design.md,
        # "What the controllers take from a soil law")
        self.slip_setpoint = (p.slip_setpoint if p.slip_setpoint > 0.0 else
                              RIGID_SLIP_SETPOINT if suggested is None else
                              min(max(suggested, MIN_SLIP_SETPOINT), 0.8))
        self.speeds = np.geomspace(p.speed_floor, p.max_schedule_speed, points)
        design = lq_gains if solver == 'care' else lq_gains_closed_form
        self.table = np.array([self._design(v, design) for v in self.speeds])  # k1 k2 k1b k2b
        self._columns = tuple(self.table[:, c].copy() for c in range(4))
        self._speed_list = self.speeds.tolist()
        self._rows = [tuple(row) for row in self.table.tolist()]
        if solver == 'closed_form':
            check = self._design(p.reference_speed, lq_gains)
            ours = self._design(p.reference_speed, lq_gains_closed_form)
            if not np.allclose(ours, check, rtol=1e-6, atol=1e-12):
                raise TractionError(f'closed-form LQ gains {ours} differ from scipy CARE {check}')

    def _design(self, v: float, design) -> list:
        p = self.params
        scale = (v / p.reference_speed) ** 2
        row = []
        for slip in (self.slip_setpoint, -p.brake_slip_setpoint):
            a, b = slip_linearisation(v, slip, self.wheel, self.law, self.normal_force)
            k, _ = design(a, b, p.q_slip * scale, p.q_integral * scale, p.r_torque)
            row.extend(k)
        return row

    def gains(self, speed) -> np.ndarray:
        """(n, 4) gains (k1, k2, k1b, k2b) at ground speeds ``speed`` (m/s, any sign)."""
        return np.stack(self.gain_columns(np.atleast_1d(np.asarray(speed, dtype=float))),
                        axis=-1)

    def gains_at(self, speed: float) -> tuple:
        """(k1, k2, k1b, k2b) at one ground speed (m/s, any sign), as ``gain_columns``
        (np.interp's formula, the same floats) for a plain float: the wheel loop's path."""
        x = abs(speed)
        xs, rows = self._speed_list, self._rows
        if x <= xs[0]:
            return rows[0]
        if x >= xs[-1]:
            return rows[-1]
        j = bisect_right(xs, x) - 1          # xs[j] <= x < xs[j + 1]
        x0 = xs[j]
        if x0 == x:
            return rows[j]
        dx = xs[j + 1] - x0
        return tuple((hi - lo) / dx * (x - x0) + lo for lo, hi in zip(rows[j], rows[j + 1]))

    def gain_columns(self, speed: np.ndarray) -> tuple:
        """(k1, k2, k1b, k2b), each (n,), at ground speeds ``speed`` (m/s array, any sign);
        np.interp holds the end values beyond the grid (the clamp)."""
        v = np.abs(speed)
        return tuple(np.interp(v, self.speeds, col) for col in self._columns)

    def closed_loop_matrix(self, speed: float, braking: bool = False) -> np.ndarray:
        """A - B K (2x2) of the linearised slip loop at ``speed`` for the assumed law."""
        p = self.params
        g = self.gains(speed)[0]
        k = g[2:] if braking else g[:2]
        slip = -p.brake_slip_setpoint if braking else self.slip_setpoint
        v = float(np.clip(abs(speed), self.speeds[0], self.speeds[-1]))
        a, b = slip_linearisation(v, slip, self.wheel, self.law, self.normal_force)
        A, B = augmented_system(a, b)
        return A - B @ k.reshape(1, 2)


# --------------------------------------------------------------------------------------------
# The wheel loop: speed PI + slip limiters, anti-windup, motor clamp
# --------------------------------------------------------------------------------------------

@dataclass
class WheelLoopOutput:
    """One tick of the wheel loop, per wheel.

    torque: applied (clamped) torque, N m. request: before the clamp, N m. slip: S (-).
    limited: +1 where the driving-slip limiter sets the torque, -1 the braking one, 0 the
    speed PI. saturated: the request exceeded the torque limit. direction: +1 / -1, the
    direction of travel S is taken in.
    """

    torque: np.ndarray
    request: np.ndarray
    slip: np.ndarray
    limited: np.ndarray
    saturated: np.ndarray
    direction: np.ndarray


class WheelLoop:
    """Per-wheel torque from wheel-speed set-points, slip, optional feedforward (see the module
    docstring: speed PI, traction-torque observer, driving and braking slip limiters,
    selector, back-calculation anti-windup).

    Args:
        n: number of wheels.
        params: TractionParams (mode, gains, set-points, limits).
        wheel: WheelSlipModel (radius, inertia, mass share, normal force) for the LQ design.
    """

    def __init__(self, n: int, params: TractionParams, wheel: WheelSlipModel):
        if n < 1:
            raise TractionError(f'need at least one wheel, got {n}')
        self.n = n
        self.wheel = wheel
        self.params = params.validated()
        self.schedule = GainSchedule(self.params, wheel)
        self.reset()

    def configure(self, params: TractionParams):
        """New parameters; re-designs the gain schedule (integrator states are kept)."""
        self.params = params.validated()
        self.schedule = GainSchedule(self.params, self.wheel)
        if self.params.mode != 'lq':
            self._active_hi[:] = False
            self._active_lo[:] = False

    def reset(self):
        """Zero every integrator and release the limiters."""
        n = self.n
        self._i_common = np.zeros(n)      # speed PI integral, body-space part, N m
        self._i_wheel = np.zeros(n)       # speed PI integral, push-pull part (leaks), N m
        self._z_hi = np.zeros(n)          # driving limiter slip-error integral, s
        self._z_lo = np.zeros(n)          # braking limiter slip-error integral, s
        self._active_hi = np.zeros(n, dtype=bool)
        self._active_lo = np.zeros(n, dtype=bool)
        self._direction = np.ones(n)
        self._applied = np.zeros(n)       # torque applied the tick before, N m
        self._omega = None                # wheel rates of the tick before, rad/s
        self.traction_torque = np.zeros(n)   # observed r F_t, N m
        self._observed = 0                # observer updates since the reset

    @property
    def observer_ready(self) -> bool:
        """The traction-torque observer has settled since the last reset (OBSERVER_WARMUP)."""
        return self._observed >= OBSERVER_WARMUP

    @property
    def applied(self) -> np.ndarray:
        """The torque applied on the last tick, N m."""
        return self._applied.copy()

    @property
    def integral(self) -> np.ndarray:
        """(n,) the speed PI's integral per wheel, N m: common (body-space) + per-wheel part."""
        return self._i_common + self._i_wheel

    @property
    def integral_parts(self) -> tuple:
        """(common, per-wheel) parts of the speed integral, (n,) N m each (docs/design.md,
        "Integral action")."""
        return self._i_common.copy(), self._i_wheel.copy()

    def _observe(self, dt: float, omega: np.ndarray):
        """Traction-torque observer: over the last period the applied torque tau minus the
        torque that changed the wheel's spin, r F_t = tau - J domega/dt, low-passed."""
        if dt > 0.0 and self._omega is not None:
            raw = self._applied - self.wheel.inertia * (omega - self._omega) / dt
            alpha = dt / (self.params.observer_time + dt)
            self.traction_torque += alpha * (raw - self.traction_torque)
            self._observed += 1
        self._omega = omega.copy()

    def step(self, dt: float, omega_sp, omega, ground_speed, feedforward=None,
             speed_uncertainty: float = 0.0, body_map=None, load=None) -> WheelLoopOutput:
        """One control tick.

        Args:
            dt: s since the last tick (0: outputs only, no integration).
            omega_sp: (n,) wheel rolling-rate set-points, rad/s.
            omega: (n,) measured wheel rates, rad/s.
            ground_speed: (n,) each wheel's estimated travelling speed, m/s.
            feedforward: (n,) N m or None (no feedforward).
            speed_uncertainty: 1-sigma of the ground speeds, m/s: the slip ratio's floor is
                ``speed_floor + 2 sigma``, so an uncertain standstill reads as small slip
                rather than as braking or spinning.
            body_map: (n, k) G, wheel rates per unit motion (docs/design.md, "Integral
                action"; k = 1: g); None: (n, 1) ones, the wheels' common mode.
            load: (n,) load shares w_i >= 0 (e.g. predicted normal forces, N); None: equal.
        Returns:
            WheelLoopOutput.
        """
        n = self.n
        w_sp = _vector('omega_sp', omega_sp, n)
        w = _vector('omega', omega, n)
        v = _vector('ground_speed', ground_speed, n)
        ff = None if feedforward is None else _vector('feedforward', feedforward, n)
        if not (math.isfinite(dt) and dt >= 0.0):
            raise TractionError(f'dt must be finite and >= 0, got {dt}')
        if body_map is not None:
            body_map = np.asarray(body_map, dtype=float).reshape(n, -1)
            if not np.isfinite(body_map).all():
                raise TractionError('body_map must be finite')
        if load is not None:
            load = _vector('load', load, n)
        return self.step_checked(dt, w_sp, w, v, ff, float(speed_uncertainty), body_map, load)

    def step_checked(self, dt: float, w_sp: np.ndarray, w: np.ndarray, v: np.ndarray,
                     ff: Optional[np.ndarray], speed_uncertainty: float,
                     body_map: Optional[np.ndarray] = None,
                     load: Optional[np.ndarray] = None) -> WheelLoopOutput:
        """``step`` on inputs already validated ((n,) finite float arrays, dt >= 0).

        Wheel by wheel on plain floats (the same IEEE operations as the array form, a few
        times faster for six wheels: this is on the loop's path); only the speed integral's
        body projection couples the wheels."""
        p = self.params
        n = self.n
        self._observe(dt, w)
        r = self.wheel.radius
        floor = p.speed_floor + 2.0 * max(speed_uncertainty, 0.0)
        lq = p.mode == 'lq'
        ready = self._observed >= OBSERVER_WARMUP
        star_src = (self.traction_torque if ready else self._applied).tolist()
        kp, ki, limit = p.speed_kp, p.speed_ki, p.torque_limit
        s_hi, s_lo = self.schedule.slip_setpoint, p.brake_slip_setpoint
        release_hi, release_lo = RELEASE_FRACTION * s_hi, -RELEASE_FRACTION * s_lo
        tt = max(p.tracking_time, dt)
        active_hi, active_lo = self._active_hi.tolist(), self._active_lo.tolist()
        z_hi, z_lo = self._z_hi.tolist(), self._z_lo.tolist()
        direction = self._direction.tolist()
        i_common, i_wheel = self._i_common.tolist(), self._i_wheel.tolist()
        ffl = ff.tolist() if ff is not None else None
        gains_at = self.schedule.gains_at
        slip, request, applied, limited, saturated, u = ([0.0] * n for _ in range(6))
        for i, (w_i, v_i, sp_i) in enumerate(zip(w.tolist(), v.tolist(), w_sp.tolist())):
            # slip_ratio in the direction of travel (contact.base.slip_and_direction)
            rim = r * w_i
            ax, av = abs(rim), abs(v_i)
            d = -1.0 if (rim if ax >= av else v_i) < 0.0 else 1.0
            s_i = min(max(d * (rim - v_i) / max(max(ax, av), floor), -1.0), 1.0)
            if d != direction[i]:
                active_hi[i] = active_lo[i] = False
                direction[i] = d
            e_w = sp_i - w_i
            tau_spd = kp * e_w + i_common[i] + i_wheel[i]
            if ffl is not None:
                tau_spd += ffl[i]
            tau_d = d * tau_spd
            lim = 0
            if lq:
                k1, k2, k1b, k2b = gains_at(max(av, p.speed_floor))
                # tau*: the observed traction torque, once the observer has settled (until
                # then the torque applied the tick before, which makes engaging bumpless)
                star_d = d * star_src[i]
                e_hi = s_i - s_hi
                e_lo = s_i + s_lo
                if not active_hi[i] and e_hi >= 0.0:
                    z_hi[i], active_hi[i] = 0.0, True
                if not active_lo[i] and e_lo <= 0.0:
                    z_lo[i], active_lo[i] = 0.0, True
                # A wheel that grips again (slip back below half its set-point) is the speed
                # PI's once more: a sticking wheel's slip says nothing about its torque.
                hi = active_hi[i] and s_i > release_hi
                lo = active_lo[i] and s_i < release_lo
                tau_hi = star_d - k1 * e_hi - k2 * z_hi[i]
                tau_lo = star_d - k1b * e_lo - k2b * z_lo[i]
                # Release a limiter once the speed PI asks for less than it allows.
                hi = hi and tau_d > tau_hi
                lo = lo and tau_d < tau_lo
                if hi:
                    tau_d = min(tau_d, tau_hi)
                if lo:
                    tau_d = max(tau_d, tau_lo)
                active_hi[i], active_lo[i] = hi, lo
                lim = -1 if lo else (1 if hi else 0)
            req = d * tau_d
            a_i = min(max(req, -limit), limit)
            if dt > 0.0:
                u[i] = dt * (ki * e_w + (a_i - tau_spd) / tt)
                if lq:
                    a_d = d * a_i
                    if hi:
                        z_hi[i] += dt * (e_hi - (a_d - tau_hi) / (k2 * tt))
                    if lo:
                        z_lo[i] += dt * (e_lo - (a_d - tau_lo) / (k2b * tt))
            slip[i], request[i], applied[i] = s_i, req, a_i
            limited[i], saturated[i] = lim, abs(req) > limit
        self._active_hi, self._active_lo = np.array(active_hi), np.array(active_lo)
        self._z_hi, self._z_lo = np.array(z_hi), np.array(z_lo)
        self._direction = np.array(direction)
        applied = np.array(applied)
        if dt > 0.0:
            self._integrate(dt, np.array(u), body_map, load)
        self._applied = applied
        return WheelLoopOutput(torque=applied.copy(), request=np.array(request),
                               slip=np.array(slip), limited=np.array(limited),
                               saturated=np.array(saturated), direction=self._direction.copy())

    def _integrate(self, dt: float, u: np.ndarray, body_map, load):
        """Add the speed integral's increment u (N m per wheel): body-space part by the
        load-weighted projection, the rest to the per-wheel part, which leaks (module
        docstring, "Integral action")."""
        total = self._i_common + u
        common = body_projection(body_map, load, total) if self.n > 1 else total
        self._i_wheel = (self._i_wheel + total - common) * math.exp(
            -dt / self.params.integral_leak_time)
        self._i_common = common


def body_projection(body_map: Optional[np.ndarray], load: Optional[np.ndarray],
                    torque: np.ndarray) -> np.ndarray:
    """``Pi tau = W G (G' W G)^+ G' tau``: the load-proportional torques (W = diag(load)) that
    drive the motions G as ``tau`` does (``G' Pi tau = G' tau``); see docs/design.md,
    "Integral action".

    Args:
        body_map: (n, k) G (g, k = 1, in the controller), or None for (n, 1) ones.
        load: (n,) w_i >= 0 or None (equal); negative entries count as 0, all zero as equal.
        torque: (n,) N m.
    Returns:
        (n,) N m. Rank-deficient ``G' W G`` (e.g. every loaded wheel on one line) uses the
        pseudo-inverse: the directions the loaded wheels cannot act in are left out.
    """
    n = len(torque)
    w = np.ones(n) if load is None else np.maximum(load, 0.0)
    total = float(w.sum())
    if not total > 0.0:
        w = np.ones(n)
        total = float(n)
    w = w / total
    if body_map is None:
        return w * float(torque.sum())
    G = body_map
    wg = w[:, None] * G
    M = G.T @ wg
    return wg @ (_psd_pinv(M) @ (G.T @ torque))


def _psd_pinv(M: np.ndarray, rcond: float = 1e-9) -> np.ndarray:
    """Pseudo-inverse of a small symmetric positive semi-definite matrix (eigenvalues below
    rcond times the largest are treated as zero)."""
    if M.shape == (1, 1):
        m = float(M[0, 0])
        return np.array([[1.0 / m if m > 0.0 else 0.0]])
    vals, vecs = np.linalg.eigh(M)
    keep = vals > rcond * max(float(vals[-1]), 0.0)
    inv = np.where(keep, 1.0 / np.where(keep, vals, 1.0), 0.0)
    return (vecs * inv) @ vecs.T


def _vector(name: str, values, n: int) -> np.ndarray:
    """``estimation.body_velocity.finite_vector``, raising TractionError."""
    return finite_vector(name, values, n, TractionError)


# --------------------------------------------------------------------------------------------
# Wheel contact geometry and ground speeds (rigid-body transfer along each wheel's chain)
# --------------------------------------------------------------------------------------------

def quaternion_matrix(q) -> np.ndarray:
    """3x3 rotation (body -> world) of a quaternion (x, y, z, w); normalised here. Raises
    TractionError for a non-finite or zero one."""
    try:
        return spatial_quaternion_matrix(_vector('orientation', q, 4))
    except SpatialError:
        raise TractionError('orientation quaternion has zero length') from None


@dataclass
class ContactRows:
    """Per-wheel contact geometry at one instant, base_link frame, wheel order.

    tangent: (n, 3) rolling direction along the ground (+ forward); normal: (n, 3) contact
    normals (ground to wheel); axle: (n, 3); point: (n, 3) contact points, m; carried: (n, 3)
    velocity of each contact point due to the suspension and steering joint rates (everything
    on the wheel's chain but its own axle), m/s; centre, centre_carried: the same for the wheel
    centres; carrier_rate: (n,) rad/s, the joint rates' share of the carrier's angular velocity
    about the axle; known: (n,) the contact angle was given.
    """

    tangent: np.ndarray
    normal: np.ndarray
    axle: np.ndarray
    point: np.ndarray
    carried: np.ndarray
    centre: np.ndarray
    centre_carried: np.ndarray
    carrier_rate: np.ndarray
    known: np.ndarray
    radius: float

    _motion_cache: Optional[tuple] = field(default=None, repr=False, compare=False)

    def _motion(self, w_body) -> tuple:
        """The parts of the rolling model that depend on w_b only, for one w_b at a time (one
        tick evaluates them at the prior and the posterior body velocity with the same gyro):
        (contact-point velocity (n, 3), g along the tangent (n,), centre velocity (n, 3),
        carrier spin about the axle (n,))."""
        w_b = np.asarray(w_body, dtype=float)
        key = (float(w_b[0]), float(w_b[1]), float(w_b[2]))
        cache = self._motion_cache
        if cache is not None and cache[0] == key:
            return cache[1]
        c_dot = cross_each(w_b, self.point) + self.carried
        g = np.einsum('ij,ij->i', c_dot, self.tangent)
        o_dot = cross_each(w_b, self.centre) + self.centre_carried
        spin = self.axle @ w_b + self.carrier_rate
        value = (c_dot, g, o_dot, spin)
        self._motion_cache = (key, value)
        return value

    def ground_speeds(self, v_body, w_body) -> np.ndarray:
        """(n,) m/s: t_i . (v_b + w_b x c_i + carried_i), each wheel's travelling speed."""
        return self.tangent @ np.asarray(v_body, dtype=float) + self._motion(w_body)[1]

    def offsets(self, w_body) -> np.ndarray:
        """(n,) m/s: the part of ground_speeds that does not depend on v_b."""
        return self._motion(w_body)[1].copy()

    def rolling_model(self, v_ref, w_body, rim_speed, min_speed: float) -> tuple:
        """Each wheel's travelling speed as an affine function of v_b, ``h_i . v_b + g_i``.

        Known contact angle, or a wheel moving slower than ``min_speed``: the contact frame's
        tangent, ``h_i = t_i``, ``g_i = t_i . (w_b x c_i + carried_i)`` (as ground_speeds).
        Unknown angle: a wheel centre in contact moves parallel to the ground (seed 002's own
        premise for contact angles), so the tangent is the direction of the centre's motion in
        the wheel plane at the reference body velocity ``v_ref``,
        ``t_i = s_i P o_dot_i / |P o_dot_i|``, and the speed the encoder compares with is

            v_i = t_i . o_dot_i - r (w_b + joint rates) . a_i     (= t_i . c_dot_i, carried)

        with ``s_i`` the sign of the body-parallel tangent's component, or of the rim speed when
        the motion is nearly perpendicular to it (a wheel going up or down a wall).

        Returns (h (n, 3), g (n,), inferred (n,) bool).
        """
        v_ref = np.asarray(v_ref, dtype=float)
        _, g, carried_o, spin = self._motion(w_body)
        h = self.tangent
        inferred = np.zeros(len(g), dtype=bool)
        if self.known.all():
            return h.copy(), g.copy(), inferred
        o_dot = v_ref[None, :] + carried_o
        in_plane = o_dot - np.einsum('ij,ij->i', o_dot, self.axle)[:, None] * self.axle
        speed = _norm_rows(in_plane)
        inferred = ~self.known & (speed > min_speed)
        if not inferred.any():
            return h.copy(), g.copy(), inferred
        along = np.einsum('ij,ij->i', in_plane, self.tangent)
        sign = np.where(np.abs(along) > 0.3 * speed, np.sign(along),
                        np.where(np.asarray(rim_speed) < 0.0, -1.0, 1.0))
        t_inf = sign[:, None] * in_plane / np.maximum(speed, _EPS)[:, None]
        g_inf = np.einsum('ij,ij->i', t_inf, carried_o) - self.radius * spin
        return (np.where(inferred[:, None], t_inf, h), np.where(inferred, g_inf, g), inferred)

    def travel_speeds(self, v_body, w_body, rim_speed, min_speed: float) -> tuple:
        """Ground speeds, with each unknown-angle wheel's tangent taken from its own motion
        (``rolling_model`` at v_ref = v_body). Returns (speeds (n,) m/s, inferred (n,))."""
        h, g, inferred = self.rolling_model(v_body, w_body, rim_speed, min_speed)
        return h @ np.asarray(v_body, dtype=float) + g, inferred


class WheelGeometry:
    """Contact frames, contact-point velocities and ground speeds of a RoverModel's wheels.

    The contact frames (seed 002 contact frame C_i: tangent, normal, axle, contact point, with
    the ground taken parallel to the body where a contact angle is unknown) are those of
    ``rover_control.control.kinematics.RoverKinematics.contact_geometry``, computed here for all
    wheels at once (the 100 Hz path; the tests assert both give the same ground speeds). What this
    adds is each contact point's velocity carried by the suspension and steering joints (every
    joint on the wheel's chain but its own axle), ``sum_j qdot_j k_j x (c_i - p_j)``, as a
    3-vector, which the velocity filter needs for its side-slip and normal rows. A wheel's
    travelling speed is then ``t_i . (v_b + w_b x c_i + carried_i)``, the same number as
    ``kinematics.wheel_ground_speeds`` (asserted in the tests): rolling without slip makes it
    ``r omega_i``, the ``v`` of seed 002's slip ratio.

    Cost: which joints carry which wheel is derived once here; ``rows`` walks the tree once
    (``rover_control.model.tree.TreeWalk``, plain floats) and does the rest as (n, 3) array
    algebra.
    """

    def __init__(self, model: RoverModel):
        self.model = model
        self.n = len(model.wheels)
        self.radius = float(model.wheel_radius)
        chains = [tuple(j.name for j in model.chain(w.link)
                        if j.kind != 'fixed' and j.name != w.joint) for w in model.wheels]
        self._tree = TreeWalk(model)
        self._wheel_joints = tuple(w.joint for w in model.wheels)
        self._carrier_joints = tuple(dict.fromkeys(j for chain in chains for j in chain))
        self._on_chain = np.zeros((self.n, len(self._carrier_joints)))   # (n, joints): 0 / 1
        for k, chain in enumerate(chains):
            for j in chain:
                self._on_chain[k, self._carrier_joints.index(j)] = 1.0
        self._e_z = np.array([0.0, 0.0, 1.0])

    def frames(self, q: Mapping[str, float]) -> dict:
        """Per joint: (origin point, unit axis) as 3-tuples in base_link at joint angles q
        (rad), as ``RoverModel.joint_frames`` (``rover_control.model.tree.TreeWalk``; a
        wheel's own spin angle does not matter). Raises TractionError for a non-finite angle."""
        try:
            return self._tree.at(q).frames
        except ValueError as exc:
            raise TractionError(str(exc)) from None

    def rows(self, q: Mapping[str, float], qdot: Mapping[str, float], rotation: np.ndarray,
             contact_angles=None) -> ContactRows:
        """ContactRows at joint angles q (rad), joint rates qdot (rad/s), attitude ``rotation``
        (base_link -> world), contact angles (n,) rad with NaN for unknown (or None)."""
        n = self.n
        rho = None
        if contact_angles is not None:
            rho = np.asarray(contact_angles, dtype=float).reshape(-1)
            if rho.shape != (n,):
                raise TractionError(f'contact_angles: need {n} values, got {rho.size}')
        frames = self.frames(q)
        centre = np.array([frames[j][0] for j in self._wheel_joints])
        axle = np.array([frames[j][1] for j in self._wheel_joints])
        # the normal: ground parallel to the base x-y plane, or tilted by the contact angle
        # about the axle from the world-level direction (kinematics.contact_geometry)
        normal = self._e_z[None, :] - axle[:, 2:3] * axle
        normal /= np.maximum(_norm_rows(normal), 1e-12)[:, None]
        known = np.zeros(n, dtype=bool) if rho is None else np.isfinite(rho)
        if known.any():
            z_world = np.asarray(rotation, dtype=float)[2]     # world up in base_link
            f = cross(axle, np.broadcast_to(z_world, (n, 3)))
            f /= np.maximum(_norm_rows(f), 1e-12)[:, None]
            u = cross(f, axle)
            angle = np.where(known, rho, 0.0)
            tilted = -np.sin(angle)[:, None] * f + np.cos(angle)[:, None] * u
            normal = np.where(known[:, None], tilted, normal)
        point = centre - self.radius * normal
        tangent = cross(axle, normal)
        tangent /= np.maximum(_norm_rows(tangent), 1e-12)[:, None]
        # velocities carried by the joints on each wheel's chain (but its own axle): with
        # Omega_i = sum_j qdot_j k_j and M_i = sum_j qdot_j k_j x p_j over the chain,
        # sum_j qdot_j k_j x (c - p_j) = Omega_i x c - M_i for any point c of the wheel
        joints = self._carrier_joints
        rates = np.array([float(qdot.get(j, 0.0)) for j in joints])
        spin = rates[:, None] * np.array([frames[j][1] for j in joints])      # qdot_j k_j
        moment = cross(spin, np.array([frames[j][0] for j in joints]))   # qdot_j k_j x p_j
        omega = self._on_chain @ spin
        carried_m = self._on_chain @ moment
        both = cross(np.concatenate([omega, omega]), np.concatenate([point, centre]))
        carried = both[:n] - carried_m
        centre_carried = both[n:] - carried_m
        carrier_rate = np.einsum('ij,ij->i', omega, axle)
        return ContactRows(tangent=tangent, normal=normal, axle=axle, point=point,
                           carried=carried, centre=centre, centre_carried=centre_carried,
                           carrier_rate=carrier_rate, known=known, radius=self.radius)


def _norm_rows(a: np.ndarray) -> np.ndarray:
    """(n,) Euclidean norms of the rows of an (n, 3) array."""
    return np.sqrt(np.einsum('ij,ij->i', a, a))


# --------------------------------------------------------------------------------------------
# The whole controller
# --------------------------------------------------------------------------------------------

@dataclass
class ImuReading:
    """orientation (x, y, z, w: base_link -> world), angular_velocity (rad/s, body),
    linear_acceleration (specific force, m/s^2, body; +9.81 up at rest)."""

    orientation: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray


@dataclass
class TractionOutput:
    """One tick of the traction controller, per wheel unless said otherwise.

    torque: N m to command (finite, within the limit). slip: S (-). ground_speed: estimated
    travelling speed, m/s. rim_speed: r omega, m/s. limited: +1 / -1 / 0 (driving limiter,
    braking limiter, speed PI in charge). saturated: the request exceeded the limit.
    trusted: the wheel's rolling constraint corrected the velocity estimate this tick.
    body_velocity: (3,) base_link origin velocity in base_link, m/s; velocity_sigma: m/s (its
    largest axis); velocity_covariance: (3, 3) m^2/s^2 in base_link.
    dt: s since the previous tick. brake: why the wheels are to be braked this tick ('' to
    drive on ``torque``; else ``supervise``'s kind: 'estimate', 'input' or 'idle', with the
    text in brake_reason; torque is then zero). settling: the velocity estimate is being
    re-established after a reset (it says nothing yet).
    """

    torque: np.ndarray
    slip: np.ndarray
    ground_speed: np.ndarray
    rim_speed: np.ndarray
    limited: np.ndarray
    saturated: np.ndarray
    trusted: np.ndarray
    body_velocity: np.ndarray
    velocity_sigma: float
    dt: float
    brake: str = ''
    brake_reason: str = ''
    settling: bool = False
    velocity_covariance: Optional[np.ndarray] = None


def supervise(setpoints, settling: bool, hold: Optional[str] = None,
              reset_reason: str = '') -> tuple:
    """The traction controller's supervisor: (kind, reason) why the wheels must be braked this
    tick, or ('', '') to drive. In order of precedence:

    * 'estimate': the body-velocity estimate is being re-established (``settling``: it failed
      its plausibility check or an innovation gate, or the controller started or restarted):
      driving on it would drive on nothing; ``reset_reason`` says why.
    * 'input': ``hold``, the node's reason not to drive on its inputs (a required input was
      rejected within ``rejection_hold``).
    * 'idle': every wheel set-point at most ``IDLE_RATE`` rad/s (the kinematics sends zeros when
      no command came, it timed out or the steering is settling): whatever the estimator says,
      no command means stand still.

    Braking means the plant's brake request (the wheels held at zero speed); it is released on
    the first tick none of these holds.
    """
    if settling:
        return 'estimate', ('velocity estimate settling'
                            + (f' ({reset_reason})' if reset_reason else ' (start-up or restart)'))
    if hold:
        return 'input', hold
    w = np.asarray(setpoints, dtype=float)
    if float(np.max(np.abs(w))) <= IDLE_RATE:
        return 'idle', 'idle: no wheel set-point'
    return '', ''


class TractionController:
    """Body-velocity estimate, slip ratios and the wheel loop for a whole rover.

    Call ``step`` once per joint_states sample. Args: model (RoverModel), params
    (TractionParams). ``configure`` swaps parameters (gains re-designed at once).

    Example::

        >>> ctl = TractionController(load_rover('rocker_bogie_6w'))
        >>> out = ctl.step(0.0, q, qdot, imu, setpoints=[0.9] * 6)
        >>> out.torque          # N m, wheel order
    """

    MAX_GAP = 0.5   # s: a longer pause between ticks restarts the loop and the estimator

    def __init__(self, model: RoverModel, params: TractionParams = TractionParams(),
                 bounds: Optional[PhysicalBounds] = None):
        self.model = model
        self.wheel_names = model.wheel_names
        self.wheel_joints = tuple(w.joint for w in model.wheels)
        self.n = len(model.wheels)
        self.params = params.validated()
        self.bounds = bounds if bounds is not None else PhysicalBounds.from_rover(model)
        self.wheel_model = WheelSlipModel.from_rover(model)
        self.geometry = WheelGeometry(model)
        self.loop = WheelLoop(self.n, self.params, self.wheel_model)
        self.estimator = self._make_estimator()
        self._t = None
        self._last_slip_time = np.full(self.n, -math.inf)   # s, last tick a wheel slipped
        # estimator health (docs/design.md, "Estimator health")
        self.settling = True           # re-establishing the estimate (start-up, reset)
        self._settle_reason = ''       # why ('' after a start or restart)
        self._settle_time = 0.0        # s it must agree with the wheels before it is used
        self._doubted = -math.inf      # s, when it was last put in doubt
        self._agree_since = -math.inf  # s since the wheels agree with it (inf: they do not)
        self.resets = 0                # resets for an implausible or inconsistent estimate
        self.reset_reason = ''         # why the last of them
        self.reset_time = -math.inf    # s, when
        self.gated_samples = 0         # IMU samples not integrated (acceleration gate)
        self._disagree_since = None    # s, start of the current wheel disagreement
        self._held = False             # the last tick braked: the plant holds the wheels now

    def _make_estimator(self) -> BodyVelocityEstimator:
        p = self.params
        return BodyVelocityEstimator(accel_noise=p.accel_noise, bias_walk=p.accel_bias_walk)

    def configure(self, params: TractionParams):
        """New parameters, effective from the next step; re-designs the LQ gains."""
        params = params.validated()
        old = self.params
        self.params = params
        self.loop.configure(params)
        self.estimator.accel_noise = params.accel_noise
        self.estimator.bias_walk = params.accel_bias_walk
        if params.mode != old.mode:
            self._last_slip_time[:] = -math.inf

    def reset(self):
        """Forget all state (integrators, limiters, velocity estimate): a restart, which the
        estimate then settles from as at start-up."""
        self.loop.reset()
        self.estimator.reset()
        self._t = None
        self._last_slip_time[:] = -math.inf
        self.settling = True
        self._settle_reason = ''
        self._settle_time = 0.0
        self._disagree_since = None
        self._agree_since = -math.inf
        self._held = False

    def _reset_estimate(self, t: float, reason: str):
        """The estimate failed its health checks: start it again from the sensors still
        trusted. The velocity goes back to zero with the start-up uncertainty, so the wheels'
        rows (every wheel: the slip history was judged against the bad estimate) set it at
        the next correction; the IMU's attitude and gyro, validated, stay in use."""
        self.estimator.reset()
        self._unverified(reason)
        self.resets += 1
        self.reset_reason = reason
        self.reset_time = t
        self._disagree_since = None

    def _unverified(self, reason: str):
        """Settle the estimate again (``supervise`` brakes meanwhile), until the wheels have
        agreed with it for SETTLE_TIME: whether a wheel slipped was judged against an estimate
        now in doubt, so every wheel's rows are taken again."""
        self._last_slip_time[:] = -math.inf
        self.settling = True
        self._settle_reason = reason
        self._settle_time = SETTLE_TIME
        self._doubted = self._t if self._t is not None else -math.inf

    def step(self, t: float, position: Mapping[str, float], velocity: Mapping[str, float],
             imu: ImuReading, setpoints, feedforward=None, contact_angles=None,
             normal_forces=None, hold: Optional[str] = None) -> TractionOutput:
        """One control tick at time ``t`` (s).

        Args:
            position, velocity: joint angles (rad) and rates (rad/s) by joint name; must hold
                every wheel joint (other joints missing count as 0).
            imu: ImuReading.
            setpoints: (n,) wheel rolling-rate set-points, rad/s.
            feedforward: (n,) N m or None; used only when params.use_feedforward.
            contact_angles: (n,) rad, NaN = unknown, or None (ground parallel to the body).
            normal_forces: (n,) N, the torque optimiser's predicted normal forces, or None;
                used only with the feedforward, as the load shares the speed integral's body
                demand is distributed by (else equal shares).
            hold: the caller's reason not to drive this tick (its inputs), or None
                (``supervise``).
        Returns:
            TractionOutput; with ``brake`` set the torques are zero, the wheel loop is reset
            and the caller asks the plant for its brake; the estimator runs either way.
        Raises:
            TractionError for missing or non-finite inputs (nothing is changed then).
        """
        n = self.n
        if not math.isfinite(t):
            raise TractionError(f't must be finite, got {t}')
        try:
            omega = np.array([velocity[j] for j in self.wheel_joints], dtype=float)
        except KeyError:
            missing = [j for j in self.wheel_joints if j not in velocity]
            raise TractionError(f'joint velocities lack wheel joints {missing}') from None
        for name, values in (('joint position', position), ('joint velocity', velocity)):
            if not math.isfinite(sum(values.values())):   # one pass; the names only if not
                bad = [k for k, v in values.items() if not math.isfinite(v)]
                if bad:
                    raise TractionError(f'{name} not finite for {bad}')
        w_sp = _vector('setpoints', setpoints, n)
        ff = load = None
        if feedforward is not None and self.params.use_feedforward:
            ff = _vector('feedforward', feedforward, n)
            if normal_forces is not None:
                load = _vector('normal_forces', normal_forces, n)
        rot = quaternion_matrix(imu.orientation)
        gyro = _vector('angular_velocity', imu.angular_velocity, 3)
        accel = _vector('linear_acceleration', imu.linear_acceleration, 3)

        dt = 0.0 if self._t is None else t - self._t
        if dt < 0.0 or dt > self.MAX_GAP:
            self.reset()
            dt = 0.0
        self._t = t
        rows = self.geometry.rows(position, velocity, rot, contact_angles)
        est = self.estimator
        p = self.params
        if est.predict(dt, rot, accel, self.bounds.acceleration):
            # an impact or a glitch: the estimate is unverified until the wheels confirm it
            self.gated_samples += 1
            self._unverified('IMU acceleration beyond what the motors can give: not integrated')
        r = self.wheel_model.radius
        rim = r * omega
        model_slip = self._model_slip(rim, load)
        disagree = ''
        if dt > 0.0:
            trusted, disagree = self._correct(rows, rot, gyro, rim, self._held, model_slip)
            problem = est.problem(self.bounds.speed)     # the corrected state
            if problem:      # reset, and re-anchored on the wheels at once
                self._reset_estimate(t, problem)
                trusted, disagree = self._correct(rows, rot, gyro, rim, self._held, model_slip)
                disagree = ''
            elif not disagree:
                self._disagree_since = None
            elif self._disagree_since is None:
                self._disagree_since = t
            elif t - self._disagree_since >= p.disagreement_time:
                self._reset_estimate(t, f'the wheels disagreed with it for {p.disagreement_time:g}'
                                     f' s with no traction force to explain it ({disagree})')
                disagree = ''
            elif t - self._disagree_since >= DOUBT_TIME - 1e-9 and not self.settling:
                self._unverified(f'the wheels disagree with it, no traction force explains it '
                                 f'({disagree})')
        else:
            trusted = np.zeros(n, dtype=bool)
        sigma = est.speed_sigma
        if disagree:
            self._agree_since = math.inf
        elif self._agree_since == math.inf:
            self._agree_since = t
        if (self.settling and sigma <= p.settled_sigma
                and t - max(self._agree_since, self._doubted) >= self._settle_time):
            self.settling = False
        v_body = rot.T @ est.x[:3]
        ground, _ = rows.travel_speeds(v_body, gyro, rim, self._motion_floor(sigma))
        brake, reason = supervise(w_sp, self.settling, hold, self._settle_reason)
        self._held = bool(brake)
        if brake:
            # the plant holds the wheels: no loop runs, so nothing winds up meanwhile
            self.loop.reset()
            slip, direction = slip_and_direction(rim, ground, p.speed_floor + 2.0 * sigma)
            zeros = np.zeros(n)
            limited, saturated, torque = zeros.copy(), np.zeros(n, dtype=bool), zeros
        else:
            # g: the wheel rates along the rover's free motion (docs/design.md, "Integral
            # action"): the set-points' direction, straight ahead when they are zero
            if float(w_sp @ w_sp) > n * MOTION_RATE ** 2:
                body_map = w_sp[:, None]
            else:
                body_map = rows.tangent[:, :1]
            out = self.loop.step_checked(dt, w_sp, omega, ground, ff, sigma, body_map, load)
            slip, direction = out.slip, out.direction
            limited, saturated, torque = out.limited, out.saturated, out.torque
        # a wheel slips when its slip has the sign of its traction force (r F_t = tau - J
        # domega/dt, the loop's observer): "braking" slip of a wheel that pushes forward is a
        # wrong estimate, not slip
        # (not judged while the estimate settles: against what it says, nothing can be)
        if not self.settling:
            pushed = direction * self.loop.traction_torque
            contradicted = (np.abs(pushed) > TORQUE_DEADBAND) & (slip * pushed < 0.0)
            excess = np.abs(slip - model_slip)
            if self.loop.schedule.law.expects_slip:
                # on soil every wheel slips: judged against the slip its torque makes, less the
                # estimate's own uncertainty in it (else a drifting estimate would distrust
                # the wheels that could correct it)
                excess = excess - 3.0 * sigma / np.maximum(np.abs(rim), p.speed_floor)
            slipping = (excess > p.trust_slip) & ~contradicted
            self._last_slip_time[slipping] = t
        if not np.isfinite(torque).all():   # cannot happen with finite inputs; never send NaN
            torque = np.zeros(n)
            self.loop.reset()
        return TractionOutput(torque=torque, slip=slip, ground_speed=ground, rim_speed=rim,
                              limited=limited, saturated=saturated, trusted=trusted,
                              body_velocity=v_body, velocity_sigma=sigma, dt=dt, brake=brake,
                              brake_reason=reason, settling=self.settling,
                              velocity_covariance=rot.T @ est.P[:3, :3] @ rot)

    def _model_slip(self, rim: np.ndarray, load) -> np.ndarray:
        """The slip each wheel's traction torque makes on the assumed ground (docs/design.md,
        "The velocity filter on soil"): ``ContactLaw.expected_slip`` of r F_t / (N r) in the
        direction of the rim's motion (N: ``load``, else the nominal share); 0 on rigid ground
        and while the braked wheels are held."""
        law = self.loop.schedule.law
        if self._held or not law.expects_slip:
            return np.zeros(self.n)
        r = self.wheel_model.radius
        n_load = np.full(self.n, self.wheel_model.normal_force) if load is None else np.maximum(
            load, 1e-3 * self.wheel_model.normal_force)
        d = np.where(rim < 0.0, -1.0, 1.0)     # S is taken in the direction of travel
        return law.expected_slip(d * self.loop.traction_torque / (n_load * r))

    def _correct(self, rows: ContactRows, rot: np.ndarray, gyro: np.ndarray,
                 rim: np.ndarray, held: bool = False, model_slip=None) -> tuple:
        """Kalman corrections from the wheels; returns which wheels' rolling rows were used.

        Per wheel, with c_dot_i = v_b + carried_i (base_link) the contact point's velocity:

        * rolling ``t_i . c_dot_i = r omega_i``, on soil ``r omega_i (1 - S_i)`` with S_i the
          slip its traction torque makes there (``model_slip``, ``_model_slip``; braking
          ``r omega_i / (1 + S_i)``), its variance grown by (r omega_i SOIL_SLIP_SIGMA)^2
          (``ContactRows.rolling_model``: where the contact
          angle is unknown and the wheel moves, the tangent is the direction of its predicted
          motion, an extended-Kalman linearisation of ``|P o_dot_i| = ...``). Left out for a
          wheel that slipped within ``trust_holdoff`` s (|S| > trust_slip, unless the sign of
          its traction force, observed as ``r F_t = tau - J domega/dt``, contradicts it: a
          sliding wheel's slip always has the sign of the friction it transmits). Gated
          one-sided: an innovation
          the way the wheel's traction would make it slip may be slip and must pass the gate;
          one the other way cannot be slip and is always taken, which is how a wrong estimate
          (every wheel apparently braking while pushing forward) corrects itself.
          On soil the no-penetration row is taken for every wheel (below).
        * no side slip ``a_i . c_dot_i = 0``, and no penetration ``n_i . c_dot_i = 0`` where
          the normal is not inferred from the motion itself; its variance grows with the
          contact-angle uncertainty times the speed (at least ``reference_speed``, so a wrong
          fallback normal cannot pin the velocity at low speed). Both hold however much a wheel
          slips along its track. Gated.

        The rows go to the filter wheel by wheel (rolling, side, normal), the order in which
        ties of consistency are broken.

        ``held``: the plant holds the wheels (the supervisor braked the last tick). Held wheels
        do not roll, so the rover stands unless it skids: every row is taken, ungated, which
        pins the estimate to them (a braked rover's filter must not drift off on the IMU
        because its gate refuses the wheels it is standing on).

        Returns (trusted (n,), disagree): disagree (what they say, or '') when every wheel's
        rolling constraint, against the corrected estimate, fails the gate by more than
        ``DISAGREE_SPEED`` without a traction force to explain it (a wheel slips only the way it
        pushes: ``r F_t`` above the deadband with the sign of the innovation), and all tell one
        story: innovations of one sign, the smallest at least half the largest (a rigid rover
        whose estimate is off by dv sees about -t_i . dv at every wheel; some wheels
        disagreeing, or disagreeing with each other, are the terrain, slip or the contact
        model: a pair of wheels against a step face). Slipping wheels, taken out of the rows,
        count too: whether a wheel slips was judged against the estimate, so that judgement
        cannot clear it. Held wheels do not slip, so none is explained then; otherwise it is
        not judged while the traction-torque observer warms up (what the wheels push is not
        known).
        """
        p = self.params
        est = self.estimator
        n = self.n
        v_prior = rot.T @ est.x[:3]
        speed = math.sqrt(float(v_prior @ v_prior))
        h_roll, g_roll, inferred = rows.rolling_model(v_prior, gyro, rim,
                                                      self._motion_floor(est.speed_sigma))
        carried = rows._motion(gyro)[0]
        normal_sigma = np.where(rows.known, speed * KNOWN_ANGLE_SIGMA,
                                max(speed, p.reference_speed) * UNKNOWN_ANGLE_SIGMA)
        noise2 = p.wheel_speed_noise ** 2
        use = self._t - self._last_slip_time > p.trust_holdoff
        traction = self.loop.traction_torque      # r F_t: its sign is the way a wheel slips
        side = np.where(np.abs(traction) > TORQUE_DEADBAND, np.sign(traction), 0.0)
        gate = p.slip_gate
        if held:
            use = np.ones(n, dtype=bool)
            gate = math.inf
        # candidate rows per wheel: (rolling, side slip, normal), kept by `take`
        h = np.stack([h_roll, rows.axle, rows.normal], axis=1)              # (n, 3, 3)
        rolled = rim
        var = np.empty((n, 3))
        var[:, :2] = noise2
        var[:, 2] = noise2 + normal_sigma ** 2
        if model_slip is not None and np.any(model_slip):
            s_m = np.clip(model_slip, -0.5, 0.95)
            rolled = np.where(s_m >= 0.0, rim * (1.0 - s_m), rim / (1.0 + s_m))
            var[:, 0] += (rim * SOIL_SLIP_SIGMA) ** 2
        y = np.stack([rolled - g_roll, -np.einsum('ij,ij->i', rows.axle, carried),
                      -np.einsum('ij,ij->i', rows.normal, carried)], axis=1)
        sides = np.zeros((n, 3))
        sides[:, 0] = side
        take = np.ones((n, 3), dtype=bool)
        take[:, 0] = use
        # the no-penetration row of a wheel whose tangent is inferred from the estimated
        # motion is left out (it would say nothing new), except on soil, where every wheel
        # slips and the estimated motion is too loosely held to infer it from: there the
        # fallback normal's row, with its wide variance, keeps the estimate on the ground
        take[:, 2] = ~inferred | (model_slip is not None and bool(np.any(model_slip)))
        take = take.reshape(-1)
        accepted = est.update(h.reshape(-1, 3)[take] @ rot.T, y.reshape(-1)[take],
                              var.reshape(-1)[take], gate, sides.reshape(-1)[take])
        trusted = np.zeros(3 * n, dtype=bool)
        trusted[np.flatnonzero(take)] = accepted
        # the rolling constraints against the corrected estimate: the innovation gate of the
        # state itself (docs/design.md, "Estimator health")
        h_world = h_roll @ rot.T
        nu = y[:, 0] - h_world @ est.x[:3]
        s = np.einsum('ij,jk,ik->i', h_world, est.P[:3, :3], h_world) + var[:, 0]
        explained = (side != 0.0) & (nu * side > 0.0)
        unexplained = (nu * nu > p.slip_gate * s) & (np.abs(nu) > DISAGREE_SPEED) & ~explained
        disagree = ''
        # held wheels do not slip; else what they push must be known (the observer settled)
        if held:
            unexplained = (nu * nu > p.slip_gate * s) & (np.abs(nu) > DISAGREE_SPEED)
        if (held or self.loop.observer_ready) and unexplained.all():
            size = np.abs(nu)
            if (np.all(nu > 0.0) or np.all(nu < 0.0)) and (
                    float(size.min()) >= 0.5 * float(size.max())):
                disagree = (f'every wheel {float(nu.min()):+.3f} to {float(nu.max()):+.3f} m/s '
                            'from it')
        return trusted.reshape(n, 3)[:, 0] & use, disagree

    def _motion_floor(self, sigma: float) -> float:
        """m/s: slower than this a wheel's direction of motion is noise, not the ground (sigma:
        the velocity estimate's 1-sigma, m/s)."""
        return max(0.5 * self.params.speed_floor, 3.0 * sigma)


def straight_setpoints(model: RoverModel, speed: float) -> np.ndarray:
    """Wheel rolling-rate set-points (rad/s) for straight driving at ``speed`` m/s with the
    steering at zero: v / r on every wheel (what the kinematics node sends on level ground)."""
    return np.full(len(model.wheels), float(speed) / float(model.wheel_radius))
