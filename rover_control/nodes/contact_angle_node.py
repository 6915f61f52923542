"""The ``contact_angle_estimator`` node: wheel-ground contact angles from encoders and the IMU.

A thin wrapper of ``rover_control.estimation.contact_angles`` (seed 002 section 3: the closed form
per bogie and rear wheel, and the per-side extended Kalman filter; the derivation is in
docs/design.md). It never subscribes to ground truth.

Inputs:

* ``joint_states`` (sensor_msgs/JointState): every movable joint's angle (rad) and rate
  (rad/s): rocker, bogie and steering angles and rates, wheel rates. Each message is one
  estimation step, stamped with its stamp.
* ``imu`` (sensor_msgs/Imu): orientation (the in-plane body pitch) and angular velocity (the
  pitch rate). The plant publishes both for a period with the same stamp, in either order: a
  joint_states waits (until the next joint_states, or 30 ms) for the imu stamped at its time
  when the latest imu is just behind it (or none has come yet). An imu further than
  ``imu_timeout`` (data time) from the joint_states is stale: the output is held and flagged
  unobserved.

Outputs, one per joint_states:

* ``contact_angles`` (JointState, the rover config's wheel names in order, stamped with the
  joint_states stamp used): position = contact angle (rad, positive when the ground rises
  ahead of the wheel), velocity = 1.0 if the wheel's angle is observed now, else 0.0,
  effort = its 1-sigma (rad). Never NaN: on bad input the last estimate is repeated with
  velocity 0.0.
* ``diagnostics``: estimator, status, observed and slipping wheels, gate rejections and
  restarts, rejected input with the reason, cycle time.

Bad input (joint_states lacking joints, NaN, angles or rates beyond what the rover can do, a
repeated stamp, a stamp from the past or far ahead; an imu that ``plausibility.ImuCheck``
refuses: non-unit quaternion, rates or specific force beyond the rover's, an attitude jump, a
stamp out of order): a diagnostic with the reason and the defined output above (for a
joint_states stamp that does not continue the data time, stamped with the latest good one). A
restarted clock (a simulation restart: ``plausibility.Timeline``, a few messages in a row)
resets the estimator. Zero wheel speed is not an error: the angles are carried, flagged
unobserved, status 'stationary'.

Parameters: ``estimator`` (filter | closed_form) and every EstimatorConfig number, with ranges
(live: a change applies on the next sample, the state is kept), ``imu_timeout`` (live),
``vehicle`` (read-only).
"""

from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from rover_control.estimation.contact_angles import (ContactAngleError, ContactAngleEstimator,
                                                     EstimatorConfig)
from rover_control.model.description import DEFAULT_VEHICLE, load_rover
from rover_control.model.plausibility import ImuCheck, PhysicalBounds, Timeline
from rover_control.model.settings import from_values, params_of
from rover_control.ros.node_common import (Diagnostics, ERROR, imu_values, OK, Param, ParamSet,
                                           run, stamp_seconds, WARN)
from rover_control.ros.wheel_msgs import read_joint_state, wheel_array, WheelArrayError

IMU_WAIT_WINDOW = 0.1   # s: an imu this far behind a joint_states is waited for (same period)
IMU_WAIT_WALL = 0.03    # s (steady clock): longest wait for it
PARAMS = [
    Param('vehicle', DEFAULT_VEHICLE, 'vehicle description: a file name in config/vehicles/ '
          '(without .yaml) or a path to one', read_only=True),
    Param('imu_timeout', 0.2, 'an imu further than this from the joint_states stamp is stale',
          's', 0.001, 10.0),
] + params_of(EstimatorConfig)


def config_from(v) -> EstimatorConfig:
    """EstimatorConfig from a parameter snapshot."""
    return from_values(EstimatorConfig, v)


class ContactAngleNode(Node):
    """Thin ROS wrapper of ContactAngleEstimator (module docstring)."""

    def __init__(self):
        super().__init__('contact_angle_estimator')
        self._est = None
        self.params = ParamSet(self, PARAMS, validate=self._validate)
        v = self.params.values
        self.model = load_rover(v.vehicle)
        try:
            self._est = ContactAngleEstimator(self.model, config_from(v))
        except ContactAngleError as exc:
            raise ValueError(f'contact_angle_estimator: {exc}') from None
        self._params_seen = self.params.version
        self.wheel_names = self.model.wheel_names
        bounds = PhysicalBounds.from_rover(self.model)
        self._joint_limits = bounds.joint_bounds(self.model)
        self._joints = tuple(self._est.kin.joints)
        self._timeline = Timeline('joint_states')
        self._imu_check = ImuCheck(bounds)
        self.pub = self.create_publisher(JointState, 'contact_angles', 10)
        self.diag = Diagnostics(self)
        self.create_subscription(JointState, 'joint_states', self._on_joints, 10)
        self.create_subscription(Imu, 'imu', self._on_imu, 10)
        # One-shot (steady clock): armed while a joint_states waits for its imu, so nothing
        # runs in the common case where the imu comes within the period.
        self._wait_timer = self.create_timer(IMU_WAIT_WALL, self._imu_wait_over,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._wait_timer.cancel()
        self._imu = None            # (stamp s, quaternion (4,), angular velocity (3,))
        self._pending = None        # a joint_states waiting for the imu of its period
        self._pending_t = 0.0
        self._samples = 0
        self.get_logger().info(f'contact_angle_estimator: {self.model.name}, estimator '
                               f'{v.estimator}, wheels {", ".join(self.wheel_names)}')

    def _validate(self, v):
        try:
            cfg = config_from(v).validated()
            if self._est is not None and cfg.estimator != self._est.config.estimator:
                self._est.check_estimator(cfg)
        except ContactAngleError as exc:
            return str(exc)
        return None

    # -- inputs ---------------------------------------------------------------------------------
    def _on_imu(self, msg: Imu):
        stamp, quat, gyro, accel = imu_values(msg)
        if quat is None:
            self.diag.reject('imu', 'no orientation estimate (REP 145)')
            return
        reason = self._imu_check.check(stamp, quat, gyro, accel, self._timeline.latest)
        if reason:
            self.diag.reject('imu', reason)
            return
        self._imu = (stamp, quat, gyro)
        if self._pending is not None and self._imu[0] >= self._pending_t - 1e-9:
            self._flush_pending()

    def _on_joints(self, msg: JointState):
        if self._pending is not None:
            self._flush_pending()
        t = stamp_seconds(msg.header.stamp)
        verdict, why = self._timeline.check(t)
        if verdict == 'reject':
            # not a state of this rover's clock: answered with the held estimate, stamped with
            # the latest good data time (a repeat downstream, never a stamp out of order)
            self._answer(_stamp_msg(self._timeline.latest), self._est.held('bad_input', why),
                         self.params.values, time.perf_counter())
            return
        if verdict == 'restart':
            self.get_logger().warning(f'{why}: estimator reset')
            self._est.reset()
            self._imu = None
            self._imu_check.reset()
        if self._imu is None or t - IMU_WAIT_WINDOW < self._imu[0] < t - 1e-9:
            self._pending, self._pending_t = msg, t
            self._wait_timer.reset()
            return
        self._step(msg)

    def _flush_pending(self):
        self._wait_timer.cancel()
        msg, self._pending = self._pending, None
        self._step(msg)

    def _imu_wait_over(self):
        self._wait_timer.cancel()
        if self._pending is not None:
            self._flush_pending()      # its imu is not coming: run with the latest

    # -- one sample -----------------------------------------------------------------------------
    def _step(self, msg: JointState):
        t0 = time.perf_counter()
        v = self.params.values
        if self.params.version != self._params_seen:
            self._params_seen = self.params.version
            self._est.configure(config_from(v))
        t = stamp_seconds(msg.header.stamp)
        try:
            read_joint_state(msg, self._joints, ('position', 'velocity'), self._joint_limits)
        except WheelArrayError as exc:
            est = self._est.held('bad_input', str(exc))
        else:
            self._timeline.commit(t)
            if self._imu is None:
                est = self._est.held('bad_input', 'no imu yet')
            elif abs(t - self._imu[0]) > v.imu_timeout:
                est = self._est.held('bad_input', f'imu stale: {t - self._imu[0]:.3f} s from '
                                     'joint_states')
            else:
                est = self._est.update(t, list(msg.name), msg.position, msg.velocity,
                                       self._imu[1], self._imu[2])
        self._answer(msg.header.stamp, est, v, t0)

    def _answer(self, stamp, est, v, t0: float):
        self.pub.publish(wheel_array(self.wheel_names, stamp, position=est.angle,
                                     velocity=est.observed.astype(float), effort=est.sigma))
        self._samples += 1
        self._report(v, est, time.perf_counter() - t0)

    def _report(self, v, est, cycle_time: float):
        observed = [n for n, o in zip(self.wheel_names, est.observed) if o]
        slipping = [n for n, s in zip(self.wheel_names, est.slip) if s]
        if est.status == 'bad_input':
            self.diag.reject('input', est.message)
            level = ERROR if 'imu' in est.message else WARN
            message = f'{est.message}: last estimate held, nothing observed'
        elif est.status == 'stationary':
            level, message = OK, f'{v.estimator}: stationary, angles carried, unobserved'
        else:
            level = WARN if slipping else OK
            message = (f'{v.estimator}: {len(observed)}/{len(self.wheel_names)} observed'
                       + (f'; kinematic residual (slip?) on {", ".join(slipping)}'
                          if slipping else ''))
        stats = self._est.counters
        self.diag.update(level, message, estimator=v.estimator, status=est.status,
                         observed=','.join(observed) or 'none',
                         slipping=','.join(slipping) or 'none',
                         body_pitch_deg=math.degrees(est.body_pitch),
                         max_sigma_deg=math.degrees(max(est.sigma)),
                         rejected_updates=stats['rejected_updates'], restarts=stats['resets'],
                         samples=self._samples, cycle_time_ms=1e3 * cycle_time)


def _stamp_msg(seconds):
    """builtin_interfaces/Time of float seconds (0 for None)."""
    ns = 0 if seconds is None else int(round(seconds * 1e9))
    return Time(sec=ns // 1000000000, nanosec=ns % 1000000000)


def main(args=None):
    return run(ContactAngleNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
