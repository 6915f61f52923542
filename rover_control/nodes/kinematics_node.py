"""The ``kinematics`` node: cmd_vel -> wheel setpoints and steering; wheels -> odometry.

A thin wrapper of ``rover_control.control.kinematics`` (seed 002 sections 4-5). Event-driven: every
``joint_states`` message triggers one cycle, and every output of that cycle carries the
``joint_states`` stamp it was computed from (the pipeline's latency is measured by it):

1. the body-velocity command: the last ``cmd_vel``, limited (speed, acceleration), decelerated
   to zero once older than ``cmd_timeout``; NaN/inf or absurd commands (beyond
   ``reject_factor`` x a limit: a unit mistake more likely than intent) are refused with a
   diagnostic and the previous command stays;
2. inverse kinematics -> ``steering_cmd`` (JointState, position = angle, rad, one per steering
   joint: ``RoverModel.steering_channels``) and ``wheel_setpoints`` (JointState, velocity =
   rolling rate, rad/s, every wheel). While any steering joint is further than
   ``steering_settle_threshold`` from its target the drive is held (zero rates) and the
   command ramps up again from rest once it has settled;
3. forward kinematics (stacked wheel Jacobians, fused with the gyro, a spinning or sliding
   wheel down-weighted and named in the diagnostics) + 3D odometry with the IMU attitude ->
   ``odom`` (nav_msgs/Odometry, ``odom_frame_id`` -> ``base_frame_id``, twist in the
   base frame). Its linear velocity is the traction controller's ``body_velocity`` estimate
   when one is fresh (``velocity_source``, ``velocity_timeout``; the diagnostics' ``velocity``
   says which), else the FK's; covariances from the estimate's, or from the FK residual and
   the noise parameters.

Inputs: ``cmd_vel`` (geometry_msgs/TwistStamped, or Twist when the read-only
``use_stamped_cmd_vel`` is false; only linear.x and angular.z are used, other components are
counted in the diagnostics), ``joint_states``, ``imu`` (attitude and gyro; without it the
kinematics assume a level body and a diagnostic says so) and, optionally, ``contact_angles``
(position = angle, velocity = 1 when observed; unobserved wheels fall back to the ground
parallel to the body) and ``body_velocity`` (geometry_msgs/TwistWithCovarianceStamped in the
base frame, ``rover_control.ros.velocity_msgs``; checked: frame, finite, the rover's speed, a
valid covariance, stamps in order). ``imu`` and ``contact_angles`` older than
``input_timeout`` are not used. Ages are measured on the ``joint_states`` stamps (the time of
the data), so the node behaves the same with sim time, wall time, or unstamped inputs.

Bad ``joint_states`` (a missing joint, NaN, wrong lengths): the diagnostic names the joints,
the last good ``wheel_setpoints`` / ``steering_cmd`` are re-sent with the new stamp, and if that
lasts longer than ``cmd_timeout`` the wheel setpoints drop to zero (steering held). Nothing is
integrated into the odometry from a bad message. Joint angles and rates are checked against
what the rover can do, the imu as ``plausibility.ImuCheck`` does (a non-unit quaternion, a rate
or specific force beyond the rover's, an attitude jump, a stamp out of order: rejected; one
saying it has no orientation, REP 145, is used as a level body). ``joint_states`` stamps must
continue the data time (``plausibility.Timeline``): a stamp from the past or far ahead is
rejected and answered with nothing; a restarted clock (a restarted simulation) is accepted after
a few messages and resets the odometry and the command. A stamped ``cmd_vel`` older than the
previous stamped one is refused (a zero stamp counts as now).
"""

from __future__ import annotations

import math
import time

from geometry_msgs.msg import Twist, TwistStamped, TwistWithCovarianceStamped
from nav_msgs.msg import Odometry as OdometryMsg
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from rover_control.control.kinematics import (CommandLimits, CommandShaper, FKNoise,
                                              KinematicsError, Odometry, RoverKinematics,
                                              steering_settled)
from rover_control.estimation.body_velocity import BodyVelocity
from rover_control.model.description import DEFAULT_VEHICLE, load_rover
from rover_control.model.plausibility import ImuCheck, PhysicalBounds, StampOrder, Timeline
from rover_control.model.settings import from_values, params_of
from rover_control.ros.node_common import (accepted_contact_angles, Diagnostics, ERROR,
                                           imu_values, OK, Param, ParamSet, run, stamp_seconds,
                                           WARN)
from rover_control.ros.velocity_msgs import read_body_velocity, VelocityMsgError
from rover_control.ros.wheel_msgs import read_joint_state, wheel_array, WheelArrayError


def top_speed(model) -> float:
    """m/s: the rover's forward speed on level ground with its wheels at their speed limit."""
    return round(model.wheel_max_speed * model.wheel_radius, 9)


PARAMS = [
    Param('vehicle', DEFAULT_VEHICLE, 'vehicle description: a file name in config/vehicles/ '
          '(without .yaml) or a path to one', read_only=True),
    Param('use_stamped_cmd_vel', True, 'cmd_vel is geometry_msgs/TwistStamped (false: Twist)',
          read_only=True),
    # max_linear_speed up to the top speed of the vehicle (the default vehicle's here, for the
    # docs; the node's own vehicle's when it declares it)
    *params_of(CommandLimits, ranges={'max_linear_speed': (0.01, top_speed(load_rover()))}),
    Param('steering_settle_threshold', 0.15, 'hold the drive until every corner wheel is '
          'within this of its steering target', 'rad', 0.001, 3.2),
    Param('use_gyro', True, 'fuse the IMU gyro into the forward kinematics'),
    Param('use_contact_angles', True, 'use contact_angles (when fresh) in IK and FK'),
    *params_of(Odometry),
    *params_of(FKNoise),
    Param('input_timeout', 0.5, 'imu / contact_angles older than this are not used', 's',
          0.01, 10.0),
    Param('odom_frame_id', 'odom', 'frame of the odometry pose', read_only=True),
    Param('base_frame_id', 'base_link', 'frame of the rover body (odometry child frame)',
          read_only=True),
]

_LIMIT_PARAMS = tuple(p.name for p in params_of(CommandLimits))


def limits_from(v) -> CommandLimits:
    """CommandLimits from a parameter snapshot."""
    return from_values(CommandLimits, v)


def odometry_msg(state, stamp, frame_id: str, child_frame_id: str) -> OdometryMsg:
    """nav_msgs/Odometry from an OdomState (pose in odom, twist in the base frame)."""
    msg = OdometryMsg()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    p, q = state.position, state.orientation
    pose = msg.pose.pose
    pose.position.x, pose.position.y, pose.position.z = (float(p[0]), float(p[1]), float(p[2]))
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
        float(q[0]), float(q[1]), float(q[2]), float(q[3]))
    msg.pose.covariance = state.pose_covariance.reshape(36)   # float64 ndarray: no copy
    tw = state.twist
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = float(tw[0]), float(tw[1]), float(tw[2])
    ang.x, ang.y, ang.z = float(tw[3]), float(tw[4]), float(tw[5])
    msg.twist.covariance = state.twist_covariance.reshape(36)
    return msg


class KinematicsNode(Node):
    """Thin ROS wrapper of RoverKinematics, CommandShaper and Odometry (module docstring)."""

    def __init__(self):
        super().__init__('kinematics')

        def vehicle_ranges(read_only):
            self.model = load_rover(read_only['vehicle'])
            return {'max_linear_speed': (0.01, top_speed(self.model))}
        self.params = ParamSet(self, PARAMS, validate=self._validate, ranges=vehicle_ranges)
        v = self.params.values
        self.kin = RoverKinematics(self.model)
        self.wheel_names = self.model.wheel_names
        self.steer_names = self.kin.steered_names
        self.steer_joints = self.kin.steering_joints
        self.wheel_joints = tuple(w.joint for w in self.model.wheels)
        self.needed = self.model.movable_joints
        bounds = PhysicalBounds.from_rover(self.model)
        self._joint_limits = bounds.joint_bounds(self.model)
        self._timeline = Timeline('joint_states')
        self._imu_check = ImuCheck(bounds)
        self._contact_order = StampOrder('contact_angles')
        self._velocity_order = StampOrder('body_velocity')
        self._speed_limit = bounds.speed
        self._cmd_order = StampOrder('cmd_vel', ahead=math.inf)   # users' clocks may differ
        self.shaper = CommandShaper(limits_from(v))
        self._params_seen = self.params.version
        self.odom = from_values(Odometry, v)
        self._noise = from_values(FKNoise, v)

        self.pub_setpoints = self.create_publisher(JointState, 'wheel_setpoints', 10)
        self.pub_steering = self.create_publisher(JointState, 'steering_cmd', 10)
        self.pub_odom = self.create_publisher(OdometryMsg, 'odom', 10)
        self.diag = Diagnostics(self)
        cmd_type = TwistStamped if v.use_stamped_cmd_vel else Twist
        self.create_subscription(cmd_type, 'cmd_vel', self._on_cmd, 10)
        # Depth 1: a state that waited behind a newer one is of no use to a controller, and a
        # queue of them is a lag (10 deep: 0.1 s at 100 Hz) that the traction controller would
        # see as stale set-points and brake on.
        self.create_subscription(JointState, 'joint_states', self._on_joints, 1)
        self.create_subscription(Imu, 'imu', self._on_imu, 1)
        self.create_subscription(JointState, 'contact_angles', self._on_contact_angles, 1)
        self.create_subscription(TwistWithCovarianceStamped, 'body_velocity',
                                 self._on_body_velocity, 1)

        self._data_time = None        # latest joint_states stamp seen (s): the node's "now"
        self._imu = None              # (arrival data time, rotation quaternion or None, gyro)
        self._contact = None          # (arrival data time, angles with NaN where unobserved)
        self._velocity = None         # the latest accepted body_velocity (BodyVelocity)
        self._last_good = None        # (rates, steering) of the last good cycle
        self._last_good_time = None
        self._extra_components = 0
        self._cycles = 0
        self._cycle_ms = 0.0
        self.get_logger().info(
            f'kinematics: {self.model.name}, {len(self.wheel_names)} wheels '
            f'({len(self.steer_names)} steered), cmd_vel as '
            f'{"TwistStamped" if v.use_stamped_cmd_vel else "Twist"}, odometry '
            f'{v.odom_frame_id} -> {v.base_frame_id}, heading from {v.heading_source}')

    @staticmethod
    def _validate(v):
        try:
            limits_from(v).validated()
        except KinematicsError as exc:
            return str(exc)
        return None

    # -- inputs (store only) ------------------------------------------------------------------
    def _now(self) -> float:
        return self._data_time if self._data_time is not None else 0.0

    def _on_cmd(self, msg):
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        v, w = twist.linear.x, twist.angular.z
        others = (twist.linear.y, twist.linear.z, twist.angular.x, twist.angular.y)
        if any(o != 0.0 for o in others if math.isfinite(o)):
            self._extra_components += 1   # a rocker-bogie cannot strafe, roll or pitch at will
        if isinstance(msg, TwistStamped) and (msg.header.stamp.sec or msg.header.stamp.nanosec):
            # a stamped command must not be older than the previous stamped one (an unstamped
            # one counts as now); how old it is counts from its arrival (cmd_timeout), as a
            # slow commander's latest command is still its command
            reason = self._cmd_order.check(stamp_seconds(msg.header.stamp), None)
            if reason:
                self.diag.reject('cmd_vel', reason)
                return
        reason = self.shaper.set_command(v, w, self._now())
        if reason:
            self.diag.reject('cmd_vel', reason)

    def _on_imu(self, msg: Imu):
        stamp, quat, gyro, accel = imu_values(msg)
        reason = self._imu_check.check(stamp, quat, gyro, accel, self._data_time)
        if reason:
            self.diag.reject('imu', reason)
            return
        self._imu = (self._now(), quat, gyro)

    def _on_contact_angles(self, msg: JointState):
        angles = accepted_contact_angles(msg, self.wheel_names, self._contact_order,
                                         self._data_time, self.diag)
        if angles is None:
            return
        self._contact = (self._now(), angles, int(np.isfinite(angles).sum()))

    def _on_body_velocity(self, msg: TwistWithCovarianceStamped):
        try:
            linear, cov = read_body_velocity(msg, self.params.values.base_frame_id,
                                             self._speed_limit)
        except VelocityMsgError as exc:
            self.diag.reject('body_velocity', str(exc))
            return
        stamp = stamp_seconds(msg.header.stamp)
        reason = self._velocity_order.check(stamp, self._data_time)
        if reason:
            self.diag.reject('body_velocity', reason)
            return
        self._velocity = BodyVelocity(stamp, linear, cov)

    # -- the cycle ----------------------------------------------------------------------------
    def _on_joints(self, msg: JointState):
        wall0 = time.perf_counter()
        t = stamp_seconds(msg.header.stamp)
        verdict, why = self._timeline.check(t)
        if verdict == 'reject':       # not a state of this rover's clock: nothing to answer
            self.diag.reject('joint_states', why)
            return
        if verdict == 'restart':
            self.get_logger().warning(f'{why}: odometry and command reset')
            self.odom.reset()
            self.shaper = CommandShaper(limits_from(self.params.values))
            self._imu = self._contact = self._velocity = None
            self._imu_check.reset()
            self._contact_order.reset()
            self._velocity_order.reset()
            self._cmd_order.reset()
        self._data_time = t
        v = self.params.values
        if self.params.version != self._params_seen:
            self._params_seen = self.params.version
            self.shaper.set_limits(limits_from(v))
            self.odom.orientation_noise = v.orientation_noise
            self.odom.residual_correlation_time = v.residual_correlation_time
            self.odom.velocity_source = v.velocity_source
            self.odom.velocity_timeout = v.velocity_timeout
            self._noise = from_values(FKNoise, v)
        try:
            data = read_joint_state(msg, self.needed, ('position', 'velocity'),
                                    self._joint_limits)
        except WheelArrayError as exc:
            self._hold_last_good(msg.header.stamp, t, v, str(exc))
            return
        self._timeline.commit(t)
        q, qdot = data['position'], data['velocity']
        attitude, gyro, imu_state = self._fresh_imu(t, v)
        rho, ca_state = self._fresh_contact_angles(t, v)

        v_cmd, w_cmd = self.shaper.step(t)
        current = [q[j] for j in self.steer_joints]
        try:
            ik = self.kin.inverse(v_cmd, w_cmd, q=q, contact_angles=rho, attitude=attitude,
                                  current_steering=current)
            fk = self.kin.forward(q, qdot, attitude=attitude, contact_angles=rho,
                                  gyro=gyro if v.use_gyro else None,
                                  noise=self._noise)
        except KinematicsError as exc:
            self._hold_last_good(msg.header.stamp, t, v, f'kinematics: {exc}')
            return
        settled, worst = steering_settled(ik.steering, current, v.steering_settle_threshold)
        rates = ik.rolling_rate
        if not settled:
            self.shaper.hold()
            rates = np.zeros_like(rates)
        self._publish(msg.header.stamp, rates, ik.steering)
        self._last_good = (rates.copy(), ik.steering.copy())
        self._last_good_time = t

        state = self.odom.update(t, fk, attitude=attitude, velocity=self._velocity)
        self.pub_odom.publish(odometry_msg(state, msg.header.stamp, v.odom_frame_id,
                                           v.base_frame_id))
        self._cycles += 1
        # time from the joint_states callback to the last output: the node's own latency
        self._cycle_ms = 0.95 * self._cycle_ms + 0.05 * 1e3 * (time.perf_counter() - wall0)
        self._report(v, t, ik, fk, state, settled, worst, v_cmd, w_cmd, imu_state, ca_state)

    def _fresh_imu(self, t, v):
        if self._imu is None:
            return None, None, 'none yet (level body assumed)'
        arrived, quat, gyro = self._imu
        if t - arrived > v.input_timeout:
            return None, None, f'stale ({t - arrived:.2f} s; level body assumed)'
        if quat is None:
            return None, gyro, 'no orientation (level body assumed)'
        return quat, gyro, 'ok'

    def _fresh_contact_angles(self, t, v):
        if not v.use_contact_angles:
            return None, 'disabled'
        if self._contact is None:
            return None, 'none (ground parallel to the body)'
        arrived, angles, observed = self._contact
        if t - arrived > v.input_timeout:
            return None, f'stale ({t - arrived:.2f} s)'
        return angles, f'{observed}/{len(angles)} observed'

    def _publish(self, stamp, rates, steering):
        self.pub_setpoints.publish(wheel_array(self.wheel_names, stamp, velocity=rates))
        self.pub_steering.publish(wheel_array(self.steer_names, stamp, position=steering))

    def _hold_last_good(self, stamp, t, v, reason: str):
        """Bad input this cycle: say why, re-send the last good output (zero drive once that
        is older than cmd_timeout), integrate nothing."""
        self.diag.reject('joint_states' if reason.startswith('joint_states') else 'cycle',
                         reason)
        if self._last_good is None:
            self.diag.update(ERROR, f'no output yet: {reason}')
            return
        rates, steering = self._last_good
        age = t - self._last_good_time
        if age > v.cmd_timeout:
            rates = np.zeros_like(rates)
        self._publish(stamp, rates, steering)
        self.diag.update(ERROR, f'holding the last good output ({age:.2f} s old'
                         f'{", drive zeroed" if age > v.cmd_timeout else ""}): {reason}')

    def _report(self, v, t, ik, fk, state, settled, worst, v_cmd, w_cmd, imu_state, ca_state):
        notes = []
        level = OK
        if imu_state != 'ok':
            level, notes = WARN, notes + [f'imu {imu_state}']
        if ik.yaw_scale < 1.0:
            level, notes = WARN, notes + [f'steering limits: turn widened (yaw x'
                                          f'{ik.yaw_scale:.2f})']
        if ik.speed_scale < 1.0:
            level, notes = WARN, notes + [f'wheel speed limit: command x{ik.speed_scale:.2f}']
        if self.shaper.timed_out:
            message = 'idle: no cmd_vel' if self.shaper.command_time is None else (
                'cmd_vel timed out: stopping')
        elif not settled:
            message = f'steering settling ({worst:.2f} rad): drive held'
        else:
            message = 'driving'
        if notes:
            message += '; ' + '; '.join(notes)
        cmd_age = (t - self.shaper.command_time if self.shaper.command_time is not None
                   else math.inf)
        outliers = [n for n, wgt in zip(self.wheel_names, fk.wheel_weights) if wgt < 0.5]
        self.diag.update(level, message, cycles=self._cycles, v_cmd=v_cmd, w_cmd=w_cmd,
                         cmd_age=cmd_age, cmd_timed_out=self.shaper.timed_out,
                         steering_settled=settled, steering_error=worst,
                         turning_radius=ik.turning_radius, yaw_scale=ik.yaw_scale,
                         speed_scale=ik.speed_scale, fk_residual_rms=fk.residual_rms,
                         fk_chi2_dof=fk.chi2_dof,
                         fk_outlier_wheels=','.join(outliers) or 'none',
                         odom_distance=state.distance, velocity=self.odom.source,
                         imu=imu_state, contact_angles=ca_state,
                         cmd_vel_ignored_components=self._extra_components,
                         cycle_ms=self._cycle_ms)


def main(args=None):
    return run(KinematicsNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
