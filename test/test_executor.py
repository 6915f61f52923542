"""LeanExecutor runs what rclpy's SingleThreadedExecutor runs: subscriptions (both callback
signatures), timers, parameter services, entities created while spinning; it refuses an async
callback that suspends, and stops on shutdown."""

import time

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.executors import ShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from std_msgs.msg import Float64

from rover_control.ros.executor import LeanExecutor


@pytest.fixture
def lean(rclpy_session):
    node = Node('lean_executor_test')
    executor = LeanExecutor()
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()


def spin_both(executor, ros, predicate, timeout=5.0) -> bool:
    """Alternate the node's LeanExecutor and the client's executor until ``predicate()``."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.005)
        ros.executor.spin_once(timeout_sec=0.005)
    return True


def test_subscriptions_timers_and_late_entities(lean, ros):
    node, executor = lean
    got, with_info, ticks = [], [], []
    node.create_subscription(Float64, 'lean_a', lambda m: got.append(m.data), 10)
    node.create_timer(0.05, lambda: ticks.append(time.monotonic()))
    pub = ros.publisher('lean_a', Float64)
    assert spin_both(executor, ros, lambda: pub.get_subscription_count() > 0)
    for k in range(5):
        pub.publish(Float64(data=float(k)))
    assert spin_both(executor, ros, lambda: len(got) == 5)
    assert got == [0.0, 1.0, 2.0, 3.0, 4.0]
    # a subscription created after spinning started, with the (msg, info) signature
    node.create_subscription(Float64, 'lean_b', lambda m, info: with_info.append((m, info)), 10)
    pub_b = ros.publisher('lean_b', Float64)
    assert spin_both(executor, ros, lambda: pub_b.get_subscription_count() > 0)
    pub_b.publish(Float64(data=7.0))
    assert spin_both(executor, ros, lambda: len(with_info) == 1)
    msg, info = with_info[0]
    assert msg.data == 7.0 and info['source_timestamp'] > 0
    n0 = len(ticks)
    assert spin_both(executor, ros, lambda: len(ticks) >= n0 + 3)
    gaps = [b - a for a, b in zip(ticks[n0:], ticks[n0 + 1:])]
    assert all(0.02 < g < 0.2 for g in gaps), gaps


def test_parameter_services_answer(lean, ros):
    """``ros2 param set`` against a node spun by the LeanExecutor."""
    node, executor = lean
    node.declare_parameter('gain', 1.5)
    client = ros.node.create_client(SetParameters, 'lean_executor_test/set_parameters')
    assert spin_both(executor, ros, client.service_is_ready)
    req = SetParameters.Request(parameters=[Parameter('gain', value=2.5).to_parameter_msg()])
    future = client.call_async(req)
    assert spin_both(executor, ros, future.done)
    assert future.result().results[0].successful
    assert node.get_parameter('gain').value == 2.5


def test_async_callbacks(lean, ros):
    node, executor = lean
    done = []

    async def quick(msg):
        done.append(msg.data)

    never = Future()

    async def suspends(msg):
        await never

    node.create_subscription(Float64, 'lean_async', quick, 10)
    pub = ros.publisher('lean_async', Float64)
    assert spin_both(executor, ros, lambda: pub.get_subscription_count() > 0)
    pub.publish(Float64(data=3.0))
    assert spin_both(executor, ros, lambda: done == [3.0])
    node.create_subscription(Float64, 'lean_suspend', suspends, 10)
    pub2 = ros.publisher('lean_suspend', Float64)
    assert spin_both(executor, ros, lambda: pub2.get_subscription_count() > 0)
    pub2.publish(Float64(data=1.0))
    with pytest.raises(RuntimeError, match='async callback that suspends'):
        spin_both(executor, ros, lambda: False, timeout=2.0)


def test_shutdown_stops_spinning(lean):
    node, executor = lean
    executor.shutdown()
    with pytest.raises(ShutdownException):
        executor.spin_once(timeout_sec=0.01)
