"""The ``traction_controller`` node: slip estimation and LQ traction control -> wheel torques.

A thin wrapper of ``rover_control.control.traction`` (seed 002 section 6; the derivation and the
structure are in docs/design.md). Event-driven: every ``joint_states`` message triggers one tick,
and the ``wheel_torque_cmd`` of that tick carries the ``joint_states`` stamp (the plant may run
lock-step on it; the pipeline benchmark measures latency by it). Ages of the other inputs are
measured on those stamps (data time), so the node behaves the same with sim time or wall time.

Inputs:

* ``joint_states``: every movable joint's angle and rate (wheel rates for the slip, rocker /
  bogie / steering angles and rates for the contact geometry).
* ``wheel_setpoints`` (JointState, wheel names, velocity = rolling rate rad/s): from the
  kinematics node. Required.
* ``imu`` (sensor_msgs/Imu: orientation, angular velocity, specific force): the velocity
  filter's propagation and the attitude. Required.
* ``contact_angles`` (JointState, position = angle, velocity = 1 observed / 0 not): optional;
  unobserved wheels, or all when absent or stale, take their tangent from their own motion (or
  the ground parallel to the body at standstill).
* ``wheel_torque_feedforward`` (effort = torque N m, position = predicted normal force N):
  optional; with ``use_feedforward`` and fresh, the torques are added to the speed loop and the
  normal forces are the load shares its integral's body demand is distributed by; otherwise
  ignored (diagnostics say so).
* ``odom`` (nav_msgs/Odometry), only with ``compare_odom`` (default off: every subscription
  costs the executor about 0.35 ms of CPU per message): the kinematics node's odometry. Not
  used for control; its forward speed is compared with the filter's in the diagnostics
  (``odom_speed_minus_estimate``). With the kinematics node's ``velocity_source: wheels`` its
  twist is the wheels' FK, which trusts every wheel, and the difference is the slip-induced
  odometry error; with the default (``estimate``) its twist is this node's own
  ``body_velocity`` and the difference is zero.

Outputs, at the joint_states rate:

* ``wheel_torque_cmd`` (JointState, the six wheel names, effort = torque N m): never NaN, within
  ``torque_limit``; or the brake request (no effort, velocity 0 for every wheel) when the
  supervisor brakes.
* ``slip`` (JointState, wheel names): position = slip ratio S, velocity = the wheel's estimated
  ground speed m/s, effort = r * omega m/s.
* ``body_velocity`` (geometry_msgs/TwistWithCovarianceStamped, ``base_frame_id``; the format is
  ``rover_control.ros.velocity_msgs``): the velocity filter's estimate with its covariance,
  stamped with the state it answers, for the kinematics node's odometry; only while the
  estimate is verified (not while it settles after a start or a reset).
* ``diagnostics``: mode, which wheels the slip limiters hold, saturation, the velocity estimate
  and its sigma, the wheels trusted by the filter, input states, cycle time. The key/values
  are refreshed every ``DIAG_EVERY`` ticks (the status is published at 1 Hz) and at once when
  the level changes.

Time. Every age is measured on message stamps (data time: the latest ``joint_states`` stamp is
the node's "now") or, for joint_states themselves stopping, on the steady clock (a watchdog at
``WATCHDOG_PERIOD``), never on the ROS clock: the node behaves the same with ``use_sim_time``
true or false. Its config sets it true (one ``/clock`` message more per period) so that its
diagnostics, stamped on the node's clock, are on the plant's sim time like everything else.

Stale or missing input. When ``wheel_setpoints`` or ``imu`` is older than ``input_timeout``
(data time), or joint_states stop arriving for ``input_timeout`` (steady clock, so it works when
/clock stops too), the node stops commanding: it publishes ONE brake request (a
``wheel_torque_cmd`` with no effort and velocity 0 for every wheel, see wheel_msgs), so the plant
holds the wheels at once instead of after its own command timeout, and then nothing until the
inputs return. Publishing zero torque instead would leave the wheels free and let the rover roll
down a slope. The diagnostics go to ERROR naming the stale inputs;
the controller's integrators and filter are reset, so commanding resumes from a clean state when
the inputs return.

Bad input. Every message is validated before it is stored (``rover_control.model.plausibility``,
bounds derived from the vehicle file): names and lengths matching the vehicle, finite values,
joint angles within their limits and rates within what the rover can do, wheel set-points
within the motors' speed, a unit quaternion (not normalised silently), angular rate, specific
force and attitude change within what the rover can do, feedforward torques within the motor
limit, contact angles within +-90 deg; ``joint_states`` stamps continue the data time
(``plausibility.Timeline``: from the past or far ahead is rejected, a restarted clock is
accepted after a few messages and restarts the controller), every other input's stamps are in
order and not ahead of the data time. A rejected message is counted in diagnostics with its
reason (``rejected.<topic>``, ``last_rejection``) and never used.

Supervisor (``traction.supervise``, each tick). Instead of torques the node sends the brake
request, every tick (so a lock-stepped plant still gets its answer), and the diagnostics say
why: while the velocity estimate settles after a reset (ERROR after a failed health check:
implausible state, or the wheels disagreeing with it; ``estimate_resets``,
``last_estimate_reset``), for ``rejection_hold`` after a rejected ``joint_states``, ``imu`` or
``wheel_setpoints`` message (WARN), and whenever every set-point is zero (idle: OK). The first
tick none holds drives again, from a clean wheel loop.

Parameters: every ``TractionParams`` field (ranges as declared; live: a change takes effect on the
next tick and re-designs the LQ gains), plus ``vehicle`` (read-only).
"""

from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from rover_control.control.traction import (ImuReading, TractionController, TractionError,
                                            TractionParams)
from rover_control.model.description import DEFAULT_VEHICLE, load_rover
from rover_control.model.plausibility import (GRAVITY, ImuCheck, PhysicalBounds, StampOrder,
                                              Timeline)
from rover_control.model.settings import from_values, params_of
from rover_control.ros.node_common import (Diagnostics, ERROR, imu_values, OK, Param, ParamSet,
                                           REALTIME_PRIORITY, run, stamp_seconds, WARN)
from rover_control.ros.velocity_msgs import body_velocity_msg, imu_angular_covariance
from rover_control.ros.wheel_msgs import (observed_contact_angles, read_joint_state,
                                          read_wheel_array, wheel_array, WheelArrayError)

IMU_WAIT_WINDOW = 0.1   # s: an imu this far behind a joint_states is waited for (same period)
IMU_WAIT_LIMIT = 0.03   # s (steady clock): longest wait for it once no joint_states follows
# s: steady-clock checks; they only catch joint_states stopping and a lost imu, and a 100 Hz
# timer would cost one more executor callback per control period
WATCHDOG_PERIOD = 0.05
DIAG_EVERY = 10         # ticks between refreshes of the diagnostics key/values
RESET_REPORT_TIME = 5.0  # s (data time): diagnostics stay WARN this long after an estimate reset
REQUIRED = ('joint_states', 'imu', 'wheel_setpoints')   # inputs a rejection of which brakes
PARAMS = [
    Param('vehicle', DEFAULT_VEHICLE, 'vehicle description: a file name in config/vehicles/ '
          '(without .yaml) or a path to one', read_only=True),
    Param('compare_odom', False, 'subscribe to odom and report its forward speed minus the '
          "filter's in diagnostics (read at start; zero while the odometry integrates this "
          "node's body_velocity)", read_only=True),
    Param('base_frame_id', 'base_link', 'frame of the body_velocity estimate (the rover body)',
          read_only=True),
    REALTIME_PRIORITY,
    # torque_limit's range: the default vehicle's motor limit here (the docs); the node's own
    # vehicle's when it declares it
] + params_of(TractionParams, ranges={'torque_limit': (0.0, load_rover().wheel_torque_limit)})
_FLOAT_FIELDS = ('position', 'velocity', 'effort')


def params_from(v) -> TractionParams:
    """TractionParams from a parameter snapshot."""
    return from_values(TractionParams, v)


class TractionNode(Node):
    """Thin ROS wrapper of TractionController (module docstring)."""

    def __init__(self):
        super().__init__('traction_controller')
        self._torque_cap = math.inf

        def vehicle_ranges(read_only):
            self.model = load_rover(read_only['vehicle'])
            self._torque_cap = self.model.wheel_torque_limit
            return {'torque_limit': (0.0, self._torque_cap)}
        self.params = ParamSet(self, PARAMS, validate=self._validate, ranges=vehicle_ranges)
        v = self.params.values
        self.bounds = PhysicalBounds.from_rover(self.model)
        self.ctl = TractionController(self.model, params_from(v), self.bounds)
        self._params_seen = self.params.version
        self.wheel_names = self.model.wheel_names
        self._names = list(self.wheel_names)
        self.joints = self.model.movable_joints
        self._joint_list = list(self.joints)
        # input validation by physics (rover_control.model.plausibility)
        b = self.bounds
        self._joint_limits = b.joint_bounds(self.model)
        limits = [self._joint_limits[j] for j in self._joint_list]
        self._rate_floor = min(rate for _, _, rate in limits)   # fast path: one comparison
        self._bounded = [(i, lo, hi) for i, (lo, hi, _) in enumerate(limits)
                         if math.isfinite(lo) or math.isfinite(hi)]
        self._setpoint_bounds = {'velocity': (-b.wheel_rate, b.wheel_rate)}
        weight = self.model.total_mass * GRAVITY
        self._ff_bounds = {'effort': (-b.torque, b.torque),
                           'position': (-0.01 * weight, self.model.total_mass * b.specific_force)}
        self._timeline = Timeline('joint_states')
        self._imu_check = ImuCheck(b)
        self._orders = {k: StampOrder(k) for k in ('wheel_setpoints', 'contact_angles',
                                                   'wheel_torque_feedforward')}
        self._rejected_at = {}     # required input -> (data time, reason) of its last rejection

        self.pub_cmd = self.create_publisher(JointState, 'wheel_torque_cmd', 10)
        self.pub_slip = self.create_publisher(JointState, 'slip', 10)
        self.pub_velocity = self.create_publisher(TwistWithCovarianceStamped, 'body_velocity', 10)
        self.diag = Diagnostics(self)
        # joint_states and imu first: the executor runs the ready callbacks in the order the
        # subscriptions were made, so the tick (on the second of the two) comes before the
        # other inputs that arrived in the same wake-up
        self.create_subscription(JointState, 'joint_states', self._on_joints, 10)
        self.create_subscription(Imu, 'imu', self._on_imu, 10)
        # Depth 1 for the refining inputs: only the newest set-point / angles matter, and a
        # backlog would be a lag.
        self.create_subscription(JointState, 'wheel_setpoints', self._on_setpoints, 1)
        self.create_subscription(JointState, 'contact_angles', self._on_contact_angles, 1)
        self.create_subscription(JointState, 'wheel_torque_feedforward', self._on_feedforward,
                                 1)
        if v.compare_odom:
            self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        # joint_states stopping also stops /clock when the plant dies: watch on a steady clock
        self.create_timer(WATCHDOG_PERIOD, self._watchdog,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

        self._data_time = None     # latest joint_states stamp, s: the node's "now"
        self._js_wall = None       # steady time of the latest joint_states, s
        self._setpoints = None     # (data time, (n,) rad/s)
        self._imu = None           # (data time, ImuReading)
        self._contact = None       # (data time, (n,) rad with NaN where unobserved)
        self._ff = None            # (data time, ((n,) N m, (n,) N predicted normal forces))
        self._odom = None          # (data time, forward speed m/s)
        self._imu_stamp = None     # stamp of the latest imu, s
        self._gyro_cov = None      # (3, 3) rad^2/s^2 the latest imu gives its gyro, or None
        self._pending = None       # a joint_states waiting for the imu of its own period
        self._pending_t = 0.0
        self._pending_wall = 0.0
        self._commanding = False   # a non-zero command is standing at the plant
        self._stale_reason = 'waiting for inputs'
        self._last_status = None   # (level, message) last reported by a tick
        self._braking = ''         # the supervisor's kind of brake on the last tick
        self._ticks = 0
        self.get_logger().info(
            f'traction_controller: {self.model.name}, mode {v.mode}, feedforward '
            f'{v.use_feedforward}, ground {v.ground} ({self.ctl.loop.schedule.law.name} law), S* '
            f'{self.ctl.loop.schedule.slip_setpoint:.3f}, torque limit {v.torque_limit} N m')

    def _validate(self, v):
        try:
            params_from(v).validated()
        except TractionError as exc:
            return str(exc)
        if v.torque_limit > self._torque_cap + 1e-12:
            return (f'torque_limit {v.torque_limit} N m above the motor limit '
                    f'{self._torque_cap} N m of the rover config')
        return None

    # -- inputs (validate and store) -----------------------------------------------------------
    def _now(self) -> float:
        return self._data_time if self._data_time is not None else -math.inf

    def _reject(self, kind: str, reason: str):
        """Count and report a rejected input; a required one also holds the wheels braked for
        ``rejection_hold`` (the supervisor, ``traction.supervise``)."""
        self.diag.reject(kind, reason)
        if kind in REQUIRED:
            self._rejected_at[kind] = (self._now(), reason)

    def _wheel_values(self, msg: JointState, fields_: tuple, bounds: dict) -> dict:
        """``read_wheel_array`` with a fast path for the usual message: exactly the wheel
        names in the config order, finite values within ``bounds`` (anything else goes the
        checked way, which names the fault). Raises WheelArrayError."""
        if msg.name == self._names:
            out = {}
            for f in fields_:
                values = np.array(getattr(msg, f), dtype=float)
                lo, hi = bounds.get(f, (-math.inf, math.inf))
                if (values.shape != (len(self._names),) or not math.isfinite(values.sum())
                        or not lo <= values.min() <= values.max() <= hi):
                    break
                out[f] = values
            else:
                return out
        return read_wheel_array(msg, self.wheel_names, fields_, bounds)

    def _joint_values(self, msg: JointState) -> dict:
        """``read_joint_state`` (position, velocity of the movable joints, within what the
        rover can do) with a fast path for a message holding exactly those joints in the
        model's order. Raises WheelArrayError."""
        if msg.name == self._joint_list:
            pos, vel = msg.position, msg.velocity
            n = len(self._joint_list)
            floor = self._rate_floor
            if (len(pos) == n and len(vel) == n and math.isfinite(sum(pos) + sum(vel))
                    and -floor <= min(vel) and max(vel) <= floor
                    and all(lo <= pos[i] <= hi for i, lo, hi in self._bounded)):
                return {'position': dict(zip(self._joint_list, pos)),
                        'velocity': dict(zip(self._joint_list, vel))}
        return read_joint_state(msg, self.joints, ('position', 'velocity'), self._joint_limits)

    def _checked_stamp(self, kind: str, msg) -> bool:
        """Whether ``msg``'s stamp is in order for its stream (plausibility.StampOrder); if not,
        it is rejected."""
        reason = self._orders[kind].check(stamp_seconds(msg.header.stamp), self._data_time)
        if reason:
            self._reject(kind, reason)
            return False
        return True

    def _on_setpoints(self, msg: JointState):
        try:
            arr = self._wheel_values(msg, ('velocity',), self._setpoint_bounds)
        except WheelArrayError as exc:
            self._reject('wheel_setpoints', str(exc))
            return
        if self._checked_stamp('wheel_setpoints', msg):
            self._setpoints = (self._now(), arr['velocity'])

    def _on_imu(self, msg: Imu):
        stamp, quat, gyro, accel = imu_values(msg)
        if quat is None:
            self._reject('imu', 'no orientation estimate (REP 145)')
            return
        reason = self._imu_check.check(stamp, quat, gyro, accel, self._data_time)
        if reason:
            self._reject('imu', reason)
            return
        self._imu = (self._now(), ImuReading(np.array(quat), np.array(gyro), np.array(accel)))
        self._gyro_cov = imu_angular_covariance(msg)
        self._imu_stamp = stamp
        if self._pending is not None and self._imu_stamp >= self._pending_t - 1e-9:
            self._flush_pending()

    def _on_contact_angles(self, msg: JointState):
        try:
            angles = observed_contact_angles(msg, self.wheel_names)
        except WheelArrayError as exc:
            self._reject('contact_angles', str(exc))
            return
        if self._checked_stamp('contact_angles', msg):
            self._contact = (self._now(), angles)

    def _on_feedforward(self, msg: JointState):
        try:
            arr = self._wheel_values(msg, ('effort', 'position'), self._ff_bounds)
        except WheelArrayError as exc:
            self._reject('wheel_torque_feedforward', str(exc))
            return
        if self._checked_stamp('wheel_torque_feedforward', msg):
            self._ff = (self._now(), (arr['effort'], arr['position']))

    def _on_odom(self, msg: Odometry):
        speed = float(msg.twist.twist.linear.x)
        if not math.isfinite(speed):
            self.diag.reject('odom', 'non-finite twist')
            return
        self._odom = (self._now(), speed)

    def _fresh(self, entry, timeout):
        if entry is None or self._data_time is None:
            return None
        return entry[1] if self._data_time - entry[0] <= timeout else None

    # -- the tick -------------------------------------------------------------------------------
    def _on_joints(self, msg: JointState):
        """A joint_states tick, run once the imu sample of the same period has arrived.

        The plant publishes joint_states and imu for each period with the same stamp, but they
        may be delivered in either order; integrating the previous period's acceleration would
        put the velocity filter one period behind at every impact. So a joint_states waits
        (at most until the next joint_states, or IMU_WAIT_LIMIT as the watchdog sees it: within
        IMU_WAIT_LIMIT + WATCHDOG_PERIOD) for the imu stamped at its time when the latest imu
        is just behind it; otherwise it runs at once.
        """
        if self._pending is not None:
            self._flush_pending()
        t = stamp_seconds(msg.header.stamp)
        verdict, reason = self._timeline.check(t)
        if verdict == 'reject':
            self._reject('joint_states', reason)
            return
        if self._imu_stamp is not None and t - IMU_WAIT_WINDOW < self._imu_stamp < t - 1e-9:
            self._pending, self._pending_t = (msg, verdict, reason), t
            self._pending_wall = time.monotonic()
            return
        self._tick(msg, verdict, reason)

    def _flush_pending(self):
        pending, self._pending = self._pending, None
        self._tick(*pending)

    def _tick(self, msg: JointState, verdict: str = 'ok', restart: str = ''):
        """One control tick on a joint_states whose stamp continues the data time (``verdict``
        'ok') or starts a new one ('restart': a restarted simulation; ``restart`` says so)."""
        t0 = time.perf_counter()
        t = stamp_seconds(msg.header.stamp)
        if verdict == 'restart':
            self.get_logger().warning(f'{restart}: controller and inputs reset')
            self.ctl.reset()
            self._setpoints = self._imu = self._contact = self._ff = self._odom = None
            self._imu_stamp = None
            self._imu_check.reset()
            for order in self._orders.values():
                order.reset()
            self._rejected_at.clear()
        v = self.params.values
        if self.params.version != self._params_seen:
            self._params_seen = self.params.version
            self.ctl.configure(params_from(v))
        try:
            js = self._joint_values(msg)
        except WheelArrayError as exc:
            self._reject('joint_states', str(exc))
            # the brake answers the latest good state (this one's stamp may be garbage too)
            self._stop(msg.header.stamp if self._data_time is None
                       else _stamp_of(self._data_time), f'bad joint_states: {exc}',
                       restart=False)
            return
        self._timeline.commit(t)
        self._data_time = t
        self._js_wall = time.monotonic()
        setpoints = self._fresh(self._setpoints, v.input_timeout)
        imu = self._fresh(self._imu, v.input_timeout)
        stale = [name for name, value in (('wheel_setpoints', setpoints), ('imu', imu))
                 if value is None]
        if stale:
            self._stop(msg.header.stamp, 'stale or missing ' + ', '.join(stale))
            return
        contact = self._fresh(self._contact, v.input_timeout)
        ff = self._fresh(self._ff, v.input_timeout) if v.use_feedforward else None
        ff, normal = (None, None) if ff is None else ff
        hold = None
        for name in REQUIRED:
            at = self._rejected_at.get(name)
            if at is not None and t - at[0] <= v.rejection_hold:
                hold = f'{name} rejected ({at[1]})'
                break
        try:
            out = self.ctl.step(t, js['position'], js['velocity'], imu, setpoints,
                                feedforward=ff, contact_angles=contact, normal_forces=normal,
                                hold=hold)
        except TractionError as exc:
            self.diag.reject('tick', str(exc))
            self._stop(msg.header.stamp, f'no output: {exc}')
            return
        cmd = JointState()
        cmd.header.stamp = msg.header.stamp
        cmd.name = list(self._names)
        if out.brake:
            cmd.velocity = [0.0] * len(self._names)    # the brake request (wheel_msgs)
        else:
            cmd.effort = out.torque.tolist()
        self.pub_cmd.publish(cmd)
        slip = JointState()
        slip.header.stamp = msg.header.stamp
        slip.name = list(self._names)
        slip.position = out.slip.tolist()
        slip.velocity = out.ground_speed.tolist()
        slip.effort = out.rim_speed.tolist()
        self.pub_slip.publish(slip)
        if not out.settling:
            self.pub_velocity.publish(body_velocity_msg(
                msg.header.stamp, v.base_frame_id, out.body_velocity, out.velocity_covariance,
                imu.angular_velocity, self._gyro_cov))
        if out.brake in ('estimate', 'input') and out.brake != self._braking:
            self.get_logger().warning(f'braking at {t:.3f} s: {out.brake_reason}')
        self._braking = out.brake
        self._commanding = not out.brake
        self._stale_reason = ''
        self._ticks += 1
        status = self._status(v, out, ff)
        if status != self._last_status or self._ticks % DIAG_EVERY == 1:
            self._last_status = status
            self._report(v, out, contact, ff, time.perf_counter() - t0, *status)

    def _stop(self, stamp, reason: str, restart: bool = True):
        """Stop commanding: one brake request (the plant holds at once), then silence. The
        controller restarts from a clean state when the inputs return (``restart``), or, for a
        single rejected joint_states among good ones, only its wheel loop does: the velocity
        estimate just misses that sample."""
        if self._commanding:
            self.pub_cmd.publish(wheel_array(self.wheel_names, stamp,
                                             velocity=np.zeros(len(self.wheel_names))))
            self._commanding = False
        if not self._stale_reason:       # it was ticking until now
            if restart:
                self.ctl.reset()
            else:
                self.ctl.loop.reset()
        if reason != self._stale_reason:
            self.get_logger().warning(f'torque commands stopped: {reason}')
        self._stale_reason = reason
        self._last_status = None
        self.diag.update(ERROR, f'{reason}: torque commands stopped, brake requested',
                         commanding=False)

    def _watchdog(self):
        """joint_states silent for input_timeout (steady clock): stop commanding."""
        now = time.monotonic()
        if self._pending is not None and now - self._pending_wall > IMU_WAIT_LIMIT:
            self._flush_pending()       # its imu is not coming: run with the latest
        if self._js_wall is None:
            return
        age = now - self._js_wall
        if age > self.params.values.input_timeout and not self._stale_reason:
            self._stop(_stamp_of(self._data_time), f'no joint_states for {age:.2f} s')

    def _status(self, v, out, ff) -> tuple:
        """(level, message) of a tick: what the wheels do and why (the supervisor's brake:
        ERROR while the estimate settles after a reset, WARN while an input is not trusted,
        OK when idle); WARN for RESET_REPORT_TIME after an estimate reset."""
        ctl = self.ctl
        since = self._data_time - ctl.reset_time
        reset_note = (f'velocity estimate reset at {ctl.reset_time:.2f} s: {ctl.reset_reason}'
                      if since <= RESET_REPORT_TIME else '')
        if out.brake == 'estimate':
            # ERROR after a failed health check; start-up or a restart: nothing went wrong
            level, message = ERROR if reset_note else WARN, f'braking: {out.brake_reason}'
        elif out.brake == 'input':
            level, message = WARN, f'braking: {out.brake_reason}'
        elif out.brake == 'idle':
            level, message = OK, f'{out.brake_reason}: wheels braked'
        else:
            limited = [n for n, k in zip(self.wheel_names, out.limited) if k]
            saturated = [n for n, s in zip(self.wheel_names, out.saturated) if s]
            level = OK
            message = f'{v.mode}: ' + (f'slip-limited {", ".join(limited)}' if limited
                                       else 'tracking wheel speeds')
            if saturated:
                message += f'; torque saturated {", ".join(saturated)}'
        if v.use_feedforward and ff is None:
            level = max(level, WARN)
            message += '; use_feedforward but no fresh wheel_torque_feedforward'
        if reset_note and out.brake != 'estimate':
            level = max(level, WARN)
            message += '; ' + reset_note
        return level, message

    def _report(self, v, out, contact, ff, cycle_time, level, message):
        if contact is None:
            message += "; no contact_angles (tangents from the wheels' motion)"
        limited = [n for n, k in zip(self.wheel_names, out.limited) if k]
        saturated = [n for n, s in zip(self.wheel_names, out.saturated) if s]
        odom = self._fresh(self._odom, v.input_timeout)
        extra = {}
        if odom is not None:
            extra['odom_speed_minus_estimate'] = odom - float(out.body_velocity[0])
        ctl = self.ctl
        schedule = ctl.loop.schedule
        self.diag.update(level, message, commanding=not out.brake, mode=v.mode,
                         ground=v.ground, ground_law=schedule.law.name,
                         slip_setpoint=schedule.slip_setpoint,
                         braking=out.brake or 'no', estimate_settling=out.settling,
                         estimate_resets=ctl.resets,
                         last_estimate_reset=ctl.reset_reason or 'none',
                         imu_samples_gated=ctl.gated_samples,
                         feedforward=ff is not None, limited=','.join(limited) or 'none',
                         saturated=','.join(saturated) or 'none',
                         mean_abs_slip=float(np.mean(np.abs(out.slip))),
                         max_abs_slip=float(np.max(np.abs(out.slip))),
                         speed_estimate=float(out.body_velocity[0]),
                         speed_sigma=out.velocity_sigma,
                         trusted_wheels=int(np.sum(out.trusted)),
                         contact_angles='given' if contact is not None else 'from motion',
                         max_torque=float(np.max(np.abs(out.torque))),
                         ticks=self._ticks, cycle_time_ms=1e3 * cycle_time, **extra)


def _stamp_of(seconds: float) -> Time:
    """builtin_interfaces/Time of float seconds."""
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1000000000, nanosec=ns % 1000000000)


def main(args=None):
    return run(TractionNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
