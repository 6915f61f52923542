"""The whole stack in one process: the real node classes, wired topic to callback without DDS.

For batch work (bisections over friction, per-node cost) where starting five processes and
paying DDS for every message would dominate. Nothing here re-implements a node: each node is
constructed from its own class with its own parameters (the ``config/nodes/<node>.yaml`` files plus
overrides), its publishers are redirected into a FIFO queue, and every queued message is handed
to each subscription of that topic, in node order, until the queue is empty. The plant node
runs without its control loop; ``step()`` is one control period: the plant applies the
commands it received, steps, publishes its state, and the other nodes answer.

Differences from separate processes, on purpose: messages are passed by reference (no
serialisation), a node's answer to a state is always processed before the next period (a
perfect lock-step with no transport delay), and timers do not fire (diagnostics publish only
when their level changes). Per-callback CPU time is measured for every node.

    stack = InProcessStack(overrides={'plant': {'terrain': 'step'}})
    stack.subscribe('ground_truth/odom', on_odom)
    for _ in range(1000):
        stack.step()
    stack.close()
"""

from __future__ import annotations

from collections import defaultdict, deque
import importlib
import os
import tempfile
import time
from typing import Callable, Mapping, Optional

import yaml

from rover_control.model.resources import node_parameters

NODE_CLASSES = {
    'plant': ('rover_sim.plant_node', 'PlantNode'),
    'contact_angle_estimator': ('rover_control.nodes.contact_angle_node', 'ContactAngleNode'),
    'kinematics': ('rover_control.nodes.kinematics_node', 'KinematicsNode'),
    'torque_optimizer': ('rover_control.nodes.torque_optimizer_node', 'TorqueOptimizerNode'),
    'traction_controller': ('rover_control.nodes.traction_node', 'TractionNode'),
}


def _node_class(name: str):
    module, cls = NODE_CLASSES[name]
    return getattr(importlib.import_module(module), cls)


def _message_only(sub) -> Callable:
    """The subscription's callback as callback(msg); one that also takes rclpy's message info
    gets one saying the message was sent and received now (no transport here)."""
    from rover_control.ros.executor import takes_message_only
    if takes_message_only(sub):
        return sub.callback

    def with_info(msg, cb=sub.callback):
        now = time.time_ns()
        return cb(msg, {'source_timestamp': now, 'received_timestamp': now})
    return with_info


def _topic(name: str) -> str:
    return name if name.startswith('/') else '/' + name


class InProcessStack:
    """The plant and the controller nodes in this process (see the module docstring).

    Args:
        nodes: which nodes (the plant is always included), constructed in this order.
        overrides: {node name: {parameter: value}} on top of config/nodes/<node>.yaml.
        args: extra ``--ros-args`` arguments for every node.
    Raises:
        RuntimeError if rclpy is already initialised (one stack per process at a time).
    """

    def __init__(self, nodes=tuple(NODE_CLASSES), overrides: Optional[Mapping] = None,
                 args=()):
        import rclpy
        if rclpy.ok():
            raise RuntimeError('InProcessStack needs rclpy uninitialised (it owns the context)')
        overrides = overrides or {}
        merged = {}
        for name in NODE_CLASSES:
            if name != 'plant' and name not in nodes:
                continue
            section = node_parameters(name)
            section.update(overrides.get(name, {}))
            merged[name] = {'ros__parameters': section}
        fd, self._params_file = tempfile.mkstemp(prefix='rover_stack_', suffix='.yaml')
        with os.fdopen(fd, 'w') as f:
            yaml.safe_dump(merged, f)
        rclpy.init(args=['--ros-args', '--params-file', self._params_file, *args])
        self._rclpy = rclpy
        self.nodes = {}
        try:
            self.plant = _node_class('plant')()
            self.nodes['plant'] = self.plant
            for name in NODE_CLASSES:
                if name != 'plant' and name in nodes:
                    self.nodes[name] = _node_class(name)()
        except Exception:
            self.close()
            raise
        self._subs = defaultdict(list)
        for name, node in self.nodes.items():
            for sub in node.subscriptions:
                self._subs[sub.topic_name].append((name, _message_only(sub)))
            for pub in node.publishers:
                if pub.topic_name != '/parameter_events':
                    pub.publish = self._router(pub.topic_name)
        self.queue = deque()
        self.periods = 0                     # control periods stepped
        self.cpu = defaultdict(float)        # node -> CPU seconds in its callbacks (+ plant ticks)
        self.calls = defaultdict(int)
        self.worst = defaultdict(float)      # node -> longest single callback (s)
        self._pending_start = list(self.plant._last_msgs)
        for pub, msg in self._pending_start:   # the state the plant published on creation
            self.queue.append((pub.topic_name, msg))

    def _router(self, topic: str) -> Callable:
        def publish(msg):
            self.queue.append((topic, msg))
        return publish

    def subscribe(self, topic: str, callback: Callable):
        """Call ``callback(msg)`` for every message on ``topic`` (after the nodes)."""
        self._subs[_topic(topic)].append(('observer', callback))

    def publish(self, topic: str, msg):
        """Put an external message (e.g. cmd_vel) on ``topic``; delivered at the next drain."""
        self.queue.append((_topic(topic), msg))

    def drain(self):
        """Deliver queued messages (and what they cause) until nothing is left."""
        clock = time.thread_time
        while self.queue:
            topic, msg = self.queue.popleft()
            for name, cb in self._subs.get(topic, ()):
                if name == 'observer':
                    cb(msg)
                    continue
                t0 = clock()
                cb(msg)
                dt = clock() - t0
                self.cpu[name] += dt
                self.calls[name] += 1
                if dt > self.worst[name]:
                    self.worst[name] = dt

    def step(self):
        """One control period: the nodes answer the last state, then the plant steps."""
        self.drain()
        t0 = time.thread_time()
        self.plant.tick()
        self.cpu['plant'] += time.thread_time() - t0
        self.periods += 1
        self.drain()

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return self.plant.plant.time

    def close(self):
        for node in getattr(self, 'nodes', {}).values():
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        self._rclpy.try_shutdown()
        if os.path.exists(self._params_file):
            os.unlink(self._params_file)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def profile(course: str = 'flat:0.5,step:0.05,flat:0.5,rough:1.5:0.03:0.3:1',
            seconds: float = 15.0, speed: float = 0.1,
            overrides: Optional[Mapping] = None) -> dict:
    """Drive the in-process stack over ``course`` at ``speed`` m/s; per node: CPU ms per
    control period, callbacks per period, longest callback. The yardstick for node cost
    (``python -m rover_control.tools.inprocess``)."""
    from rover_control.tools.ros_client import velocity_command
    ov = {'plant': {'terrain': 'course', 'terrain_course': course}}
    for k, v in (overrides or {}).items():
        ov.setdefault(k, {}).update(v)
    stack = InProcessStack(overrides=ov)
    try:
        count = [0]

        def drive(msg):
            count[0] += 1
            if count[0] % 5 == 1:
                stack.publish('cmd_vel', velocity_command(speed, stamp=msg.header.stamp))
        stack.subscribe('joint_states', drive)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        while stack.time < seconds:
            stack.step()
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        periods = max(stack.periods, 1)
        return {
            'sim_s': round(stack.time, 2), 'wall_s': round(wall, 2),
            'real_time_factor': round(stack.time / wall, 2),
            'cpu_ms_per_period_total': round(1000 * cpu / periods, 3),
            'nodes': {n: {'cpu_ms_per_period': round(1000 * stack.cpu[n] / periods, 3),
                          'callbacks_per_period': round(stack.calls[n] / periods, 2),
                          'longest_callback_ms': round(1000 * stack.worst[n], 2)}
                      for n in stack.nodes},
        }
    finally:
        stack.close()


def main(argv=None) -> int:
    import json

    from rover_control.tools.launching import claim_ros_domain, ros_env
    claim = claim_ros_domain()   # the nodes create DDS participants: keep them private
    os.environ.update(ros_env(claim.domain_id))
    result = profile()
    print(f'{"node":<26}{"CPU ms/period":>14}{"callbacks":>11}{"longest ms":>12}')
    for name, r in result['nodes'].items():
        print(f'{name:<26}{r["cpu_ms_per_period"]:>14.3f}{r["callbacks_per_period"]:>11.2f}'
              f'{r["longest_callback_ms"]:>12.2f}')
    print(f'all (process CPU)         {result["cpu_ms_per_period_total"]:>14.3f}    '
          f'real-time factor {result["real_time_factor"]}')
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
