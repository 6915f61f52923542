"""Messaging-only stand-ins of the four controller nodes: the baseline of ``rover_bench pipeline``.

``python -m rover_control.tools.bench.relay <role>``, role one of contact_angle_estimator,
kinematics, torque_optimizer, traction_controller. Each role is a node with the real node's
name, subscriptions and publications (same topics, message types, QoS depths, the same
``diagnostics`` status at 1 Hz) spun by the same executor (``node_common.run``), and the same
output rates: one output per ``joint_states`` (the optimiser at most 50 Hz of data time, as
its ``rate`` default). It computes nothing: every output is a fixed, valid message that only
takes the incoming ``joint_states`` stamp. The traction relay commands a constant 0.05 N m per
wheel, so the plant rolls the rover slowly forward and measures its loop on it as usual.

So the plant + four relays cost exactly what rclpy / DDS messaging costs in this pipeline; the
real stack's CPU and latency over this baseline is our own computation (and waiting, e.g. the
estimator's and traction's wait for the imu of a period). The one parameter declared is the
real node's ``realtime_priority`` where it has one (the traction controller), so the relay is
scheduled as the node it stands in for.
"""

from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rover_control.model.description import load_rover
from rover_control.ros.node_common import descriptor, REALTIME_PRIORITY, run, stamp_seconds
from rover_control.ros.wheel_msgs import wheel_array

ROLES = ('contact_angle_estimator', 'kinematics', 'torque_optimizer', 'traction_controller')
TORQUE = 0.05          # N m per wheel, the traction relay's constant command
OPTIMISER_RATE = 50.0  # Hz of data time, the torque_optimizer's default ``rate``


class Relay(Node):
    """One controller's messaging without its computation (module docstring)."""

    def __init__(self, role: str):
        if role not in ROLES:
            raise ValueError(f'unknown role {role!r}; one of {", ".join(ROLES)}')
        super().__init__(role)
        model = load_rover('rocker_bogie_6w')
        wheels, n = model.wheel_names, len(model.wheel_names)
        stamp = self.get_clock().now().to_msg()
        self.received = 0
        self.published = 0
        self._last = None            # data time of the optimiser relay's last output, s
        self._outs = []              # (publisher, message, stamped) sent per joint_states
        if role == 'contact_angle_estimator':
            self._out('contact_angles', wheel_array(wheels, stamp, position=[0.0] * n,
                                                    velocity=[1.0] * n, effort=[0.05] * n))
            self._listen(('joint_states', JointState), ('imu', Imu))
        elif role == 'kinematics':
            steered = [ch.name for ch in model.steering_channels]
            odom = Odometry()
            odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
            odom.pose.pose.orientation.w = 1.0
            self._out('wheel_setpoints', wheel_array(wheels, stamp, velocity=[1.0] * n))
            self._out('steering_cmd', wheel_array(steered, stamp, position=[0.0] * len(steered)))
            self._out('odom', odom)
            self._listen(('cmd_vel', TwistStamped), ('joint_states', JointState, 1),
                         ('imu', Imu, 1), ('contact_angles', JointState, 1))
        elif role == 'torque_optimizer':
            load = model.total_mass * 9.81 / n
            self._out('wheel_torque_feedforward', wheel_array(
                wheels, stamp, position=[load] * n, velocity=[TORQUE / load] * n,
                effort=[TORQUE] * n))
            self._out('required_friction', Float64(data=0.1))
            self._listen(('joint_states', JointState), ('imu', Imu),
                         ('contact_angles', JointState))
        else:
            self._out('wheel_torque_cmd', wheel_array(wheels, stamp, effort=[TORQUE] * n))
            self._out('slip', wheel_array(wheels, stamp, position=[0.0] * n,
                                          velocity=[0.1] * n, effort=[0.1] * n))
            self._listen(('joint_states', JointState), ('wheel_setpoints', JointState, 1),
                         ('imu', Imu), ('contact_angles', JointState, 1),
                         ('wheel_torque_feedforward', JointState, 1))
        self._period = 1.0 / OPTIMISER_RATE if role == 'torque_optimizer' else 0.0
        if role == 'traction_controller':
            self.declare_parameter(REALTIME_PRIORITY.name, REALTIME_PRIORITY.default,
                                   descriptor(REALTIME_PRIORITY))
        self._diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_timer(1.0, self._report)
        self.get_logger().info(f'relay {role}: messaging only, no computation')

    def _out(self, topic: str, msg):
        self._outs.append((self.create_publisher(type(msg), topic, 10), msg,
                           hasattr(msg, 'header')))

    def _listen(self, *topics):
        """(topic, type[, depth]) each; depth as the real node's subscription (default 10)."""
        for topic, msg_type, *depth in topics:
            cb = self._on_joints if topic == 'joint_states' else self._on_other
            self.create_subscription(msg_type, topic, cb, depth[0] if depth else 10)

    def _on_other(self, msg):
        self.received += 1

    def _on_joints(self, msg: JointState):
        self.received += 1
        if self._period:
            t = stamp_seconds(msg.header.stamp)
            if self._last is not None and 0.0 <= t - self._last < self._period - 1e-9:
                return
            self._last = t
        for pub, out, stamped in self._outs:
            if stamped:
                out.header.stamp = msg.header.stamp
            pub.publish(out)
        self.published += 1

    def _report(self):
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=self.get_name(),
                                  message='relay: messaging only', hardware_id='rover')
        status.values = [KeyValue(key='received', value=str(self.received)),
                         KeyValue(key='published', value=str(self.published))]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in ROLES:
        print(f'usage: python -m rover_control.tools.bench.relay {{{",".join(ROLES)}}}',
              file=sys.stderr)
        return 2
    role = argv[0]
    return run(lambda: Relay(role))


if __name__ == '__main__':
    raise SystemExit(main())
