"""What ``ros2 topic`` and ``ros2 param`` do, from Python: record topics, set, get and describe
parameters.

For tests, benchmarks and users' launch-free scripts. A ``RosClient`` owns one node and a
single-threaded executor (``rover_control.ros.executor.LeanExecutor``, as the nodes use: a recorder
on the stock executor costs about 2.5 times as much CPU per message and falls behind a
real-time stack at high rates); nothing spins in the background, so every wait is explicit::

    client = RosClient()                         # rclpy.init() must have been called
    odom = client.record('odom', Odometry)
    client.wait_for(lambda: len(odom) >= 10, timeout=5.0)
    result = client.set_parameters('traction_controller', slip_setpoint=0.15)
    assert result['slip_setpoint'].successful
"""

from __future__ import annotations

import time
from typing import Callable

from geometry_msgs.msg import TwistStamped
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
import rclpy
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile

from rover_control.ros.executor import LeanExecutor


def velocity_command(speed: float, yaw_rate: float = 0.0, stamp=None,
                     frame_id: str = 'base_link') -> TwistStamped:
    """A ``cmd_vel`` message: forward speed (m/s) and yaw rate (rad/s, + left) in base_link,
    stamped with ``stamp`` (a builtin_interfaces Time, e.g. the state it follows) or zero."""
    cmd = TwistStamped()
    if stamp is not None:
        cmd.header.stamp = stamp
    cmd.header.frame_id = frame_id
    cmd.twist.linear.x = float(speed)
    cmd.twist.angular.z = float(yaw_rate)
    return cmd


class Recorder:
    """Messages received on one topic: ``messages`` with their wall receipt times."""

    def __init__(self, keep: int):
        self.keep = keep
        self.messages: list = []
        self.times: list = []

    def _cb(self, msg):
        self.messages.append(msg)
        self.times.append(time.monotonic())
        if len(self.messages) > self.keep:
            del self.messages[0], self.times[0]

    def __len__(self):
        return len(self.messages)

    @property
    def last(self):
        return self.messages[-1] if self.messages else None

    def clear(self):
        self.messages.clear()
        self.times.clear()


class RosClient:
    """A helper node: record topics, publish, call parameter services, wait."""

    def __init__(self, name: str = 'rover_client', use_sim_time: bool = False):
        self.node = rclpy.create_node(
            name, parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        self.executor = LeanExecutor()
        self.executor.add_node(self.node)

    def record(self, topic: str, msg_type, keep: int = 100000, depth: int = 100) -> Recorder:
        """Start recording ``topic``."""
        rec = Recorder(keep)
        self.node.create_subscription(msg_type, topic, rec._cb, QoSProfile(depth=depth))
        return rec

    def publisher(self, topic: str, msg_type, depth: int = 10):
        return self.node.create_publisher(msg_type, topic, depth)

    def spin_for(self, seconds: float):
        """Process callbacks for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(deadline - time.monotonic(), 0)))

    def wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``predicate()`` holds or ``timeout`` s (wall) pass; returns whether it
        held."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def node_names(self) -> list:
        """Fully qualified names of the nodes on the graph."""
        return [ns.rstrip('/') + '/' + n if ns != '/' else '/' + n
                for n, ns in self.node.get_node_names_and_namespaces()]

    def wait_for_node(self, name: str, timeout: float = 10.0) -> bool:
        """Wait until node ``name`` (e.g. 'plant' or '/rover1/plant') is on the graph."""
        full = name if name.startswith('/') else '/' + name
        return self.wait_for(lambda: full in self.node_names(), timeout)

    def _call(self, client, request, timeout: float):
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {client.srv_name} not available')
        future = client.call_async(request)
        if not self.wait_for(future.done, timeout):
            raise TimeoutError(f'service {client.srv_name} did not answer')
        return future.result()

    def set_parameters(self, node_name: str, timeout: float = 5.0, **values) -> dict:
        """``ros2 param set``: returns {name: SetParametersResult(successful, reason)}."""
        client = self.node.create_client(SetParameters, f'{node_name}/set_parameters')
        try:
            req = SetParameters.Request()
            req.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in values.items()]
            res = self._call(client, req, timeout)
            return dict(zip(values, res.results))
        finally:
            self.node.destroy_client(client)

    def get_parameters(self, node_name: str, *names: str, timeout: float = 5.0) -> dict:
        """``ros2 param get``: returns {name: python value (None if not set)}."""
        client = self.node.create_client(GetParameters, f'{node_name}/get_parameters')
        try:
            req = GetParameters.Request()
            req.names = list(names)
            res = self._call(client, req, timeout)
            return {n: parameter_value_to_python(v) if v.type else None
                    for n, v in zip(names, res.values)}
        finally:
            self.node.destroy_client(client)

    def describe_parameters(self, node_name: str, *names: str, timeout: float = 5.0) -> dict:
        """``ros2 param describe``: returns {name: rcl_interfaces/ParameterDescriptor}."""
        client = self.node.create_client(DescribeParameters, f'{node_name}/describe_parameters')
        try:
            req = DescribeParameters.Request()
            req.names = list(names)
            res = self._call(client, req, timeout)
            return dict(zip(names, res.descriptors))
        finally:
            self.node.destroy_client(client)

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
