"""The ``path_follower`` node: follows ``plan`` with ``odom`` and publishes ``cmd_vel``.

A thin wrapper of ``rover_control.planning.follower.PathFollower`` (pure pursuit, slowed for
curvature and near the goal, in-place turns where the vehicle can make them, arrival within
``goal_tolerance``; its module docstring gives the law and the meaning of each gain).

Inputs:

* ``plan`` (nav_msgs/Path, the planner's; subscribed transient local, so a plan published
  before this node started is still received): its poses' positions are the path (headings
  ignored). A new plan replaces the old one (progress and arrival reset); an empty Path
  clears it (the node stops publishing). A path of fewer than 2 distinct points is refused.
* ``odom`` (nav_msgs/Odometry, odom -> base_link). Its age is measured from its arrival on
  the steady clock: odometry that has not arrived for ``odom_timeout`` s is stale and the
  follower commands a zero twist (state 'stale') until it comes back.

The articulated vehicle (layout ``articulated``): the planner's path is its front point's
(the steering joint's origin, the point seed 001's steering law steers) while odometry is
base_link's, so the follower follows the front point: the odometry pose moved by the steering
joint's offset from base_link (``RoverModel.joint_frames({})``, at zero joint angles), with
base_link's yaw (this node does not read the steering angle). Its smallest turning radius is
``articulated_min_radius(l, theta_max)``; every other vehicle turns in place (radius 0).

Output, every 1 / ``rate`` s of the steady clock while a path is held (idle: nothing, so a
user's own cmd_vel is not overridden): ``cmd_vel``, geometry_msgs/TwistStamped (stamped with
the node's clock, base_link frame) or plain Twist with ``use_stamped_cmd_vel`` false, as the
kinematics node takes it; linear.x = v (m/s), angular.z = w (rad/s); zero once arrived or
stale. ``diagnostics``: the state (idle / following / turning / arrived / stale) and why, the
distance to the goal, the cross-track error, the progress along the path, the command.

Parameters: the follower's settings (``FollowerSettings``) and ``rate`` are live (taken at
the next tick); ``vehicle`` and ``use_stamped_cmd_vel`` are read-only.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from rover_control.model.description import DEFAULT_VEHICLE, load_rover
from rover_control.model.settings import from_values, params_of
from rover_control.model.spatial import euler_from_quaternion
from rover_control.planning.follower import follow_geometry, FollowerSettings, PathFollower
from rover_control.ros.node_common import Diagnostics, OK, Param, ParamSet, run, WARN

PARAMS = [
    Param('vehicle', DEFAULT_VEHICLE, 'vehicle description: a file name in config/vehicles/ '
          '(without .yaml) or a path to one', read_only=True),
    Param('use_stamped_cmd_vel', True, 'cmd_vel is geometry_msgs/TwistStamped (false: Twist)',
          read_only=True),
    Param('rate', 20.0, 'cmd_vel publishing rate (steady clock)', 'Hz', 1.0, 200.0),
] + params_of(FollowerSettings)
_LEVEL = {'idle': OK, 'following': OK, 'turning': OK, 'arrived': OK, 'stale': WARN}


def settings_from(v) -> FollowerSettings:
    """FollowerSettings from a parameter snapshot."""
    return from_values(FollowerSettings, v)


class PathFollowerNode(Node):
    """Thin ROS wrapper of ``PathFollower`` (module docstring)."""

    def __init__(self):
        super().__init__('path_follower')
        self.params = ParamSet(self, PARAMS, validate=self._validate)
        v = self.params.values
        self.model = load_rover(v.vehicle)
        self.offset, radius = follow_geometry(self.model)
        self.follower = PathFollower(settings_from(v), radius)
        self._params_seen = self.params.version
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._stamped = v.use_stamped_cmd_vel

        self.pub_cmd = self.create_publisher(TwistStamped if self._stamped else Twist,
                                             'cmd_vel', 10)
        self.diag = Diagnostics(self)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(Path, 'plan', self._on_plan, latched)
        self.create_subscription(Odometry, 'odom', self._on_odom, 10)

        self._odom = None             # (steady arrival s, x, y, yaw) of the followed point
        self._plans = 0
        self._rate = v.rate
        self._timer = self.create_timer(1.0 / v.rate, self._tick, clock=self._steady)
        self.diag.update(OK, 'idle: no path', state='idle', vehicle=self.model.name,
                         min_turn_radius_m=radius, plans=0)
        self.get_logger().info(
            f'path_follower: {self.model.name}, following '
            f'{"the front point" if radius > 0 else "base_link"} (min turn radius '
            f'{radius:.3f} m), cmd_vel as {"TwistStamped" if self._stamped else "Twist"} at '
            f'{v.rate:g} Hz')

    @staticmethod
    def _validate(v):
        try:
            settings_from(v).validated()
        except ValueError as exc:
            return str(exc)
        return None

    def _now(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    # -- inputs ---------------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = float(euler_from_quaternion((q.x, q.y, q.z, q.w))[2])
        if not all(math.isfinite(c) for c in (p.x, p.y, yaw)):
            self.diag.reject('odom', 'non-finite pose')
            return
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = self.offset
        self._odom = (self._now(), p.x + c * ox - s * oy, p.y + s * ox + c * oy, yaw)

    def _on_plan(self, msg: Path):
        if not msg.poses:
            self.follower.clear()
            self.get_logger().info('empty plan: path cleared')
            return
        xs = [p.pose.position.x for p in msg.poses]
        ys = [p.pose.position.y for p in msg.poses]
        try:
            self.follower.set_path(xs, ys)
        except ValueError as exc:
            self.diag.reject('plan', str(exc))
            return
        self._plans += 1
        self.get_logger().info(f'new plan: {len(xs)} poses to ({xs[-1]:.2f}, {ys[-1]:.2f})')

    # -- the tick -------------------------------------------------------------------------------
    def _tick(self):
        v = self.params.values
        if self.params.version != self._params_seen:
            self._params_seen = self.params.version
            self.follower.set_settings(settings_from(v))
            if v.rate != self._rate:
                self._rate = v.rate
                self._timer.cancel()
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(1.0 / v.rate, self._tick, clock=self._steady)
        if self._odom is None:
            cmd = self.follower.step(self._now(), math.nan, math.nan, math.nan, None)
        else:
            arrived, x, y, yaw = self._odom
            cmd = self.follower.step(self._now(), x, y, yaw, arrived)
        if self.follower.has_path:
            self._publish(cmd.v, cmd.w)
        self.diag.update(_LEVEL.get(cmd.state, WARN), f'{cmd.state}: {cmd.reason}',
                         state=cmd.state, distance_to_goal_m=cmd.distance_to_goal,
                         cross_track_error_m=cmd.cross_track_error, progress_m=cmd.progress,
                         path_length_m=cmd.path_length, linear_x=cmd.v, angular_z=cmd.w,
                         plans=self._plans)

    def _publish(self, v: float, w: float):
        if self._stamped:
            msg = TwistStamped()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = 'base_link'
            twist = msg.twist
        else:
            msg = twist = Twist()
        twist.linear.x, twist.angular.z = float(v), float(w)
        self.pub_cmd.publish(msg)


def main(args=None):
    return run(PathFollowerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
