"""Two rovers on one ROS domain, each stack under its own namespace (``-r __ns:=/rover1``): a
params file keyed ``/**`` applies there, every topic and service moves with the namespace, and
driving one rover moves it alone.

Each plant is a clock, and ``/clock`` is the one absolute name: the second stack takes its clock
from ``/rover2/clock`` (``-r /clock:=/rover2/clock`` on each of its nodes), so neither rover's
nodes hear the other's sim time (README, "Namespaces"). Both plants run lock-stepped at half
real time, so ten processes share the two cores without missing answers.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rosgraph_msgs.msg import Clock

from rover_control.tools.ros_client import velocity_command
from rover_control.tools.scenario import NODES, start_stack

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

PLANT = {'real_time_factor': 0.5, 'lockstep': True}
ROOT_TOPICS = {'/clock', '/parameter_events', '/rosout'}


def _xy(msg) -> tuple:
    p = msg.pose.pose.position
    return p.x, p.y


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_two_namespaced_rovers_on_one_domain(processes, ros, tmp_path):
    params = tmp_path / 'rover1_plant.yaml'
    params.write_text('/**:\n  ros__parameters:\n    friction: 0.6\n')   # default 0.8
    start_stack(processes, {'plant': PLANT}, namespace='/rover1',
                params_files={'plant': [params]})
    start_stack(processes, {'plant': PLANT}, namespace='/rover2',
                ros_args=['-r', '/clock:=/rover2/clock'])
    truth = {ns: ros.record(f'/{ns}/ground_truth/odom', Odometry) for ns in ('rover1', 'rover2')}
    clocks = {ns: ros.record(topic, Clock) for ns, topic in (('rover1', '/clock'),
                                                             ('rover2', '/rover2/clock'))}
    diag = {ns: ros.record(f'/{ns}/diagnostics', DiagnosticArray) for ns in truth}
    for ns in truth:
        for node in NODES:
            assert ros.wait_for_node(f'/{ns}/{node}', 90.0), processes.logs()
    assert ros.wait_for(lambda: all(len(r) for r in truth.values()), 60.0), processes.logs()

    # the params file keyed /** applied under the namespace; the other rover kept the default
    assert ros.get_parameters('/rover1/plant', 'friction', timeout=20.0) == {'friction': 0.6}
    assert ros.get_parameters('/rover2/plant', 'friction', timeout=20.0) == {'friction': 0.8}
    # nothing of either stack at the root but the absolute names
    names = ros.node_names()
    assert not any(f'/{node}' in names for node in NODES), names
    topics = {name for name, _ in ros.node.get_topic_names_and_types()}
    stray = {t for t in topics if not t.startswith(('/rover1/', '/rover2/'))} - ROOT_TOPICS
    assert not stray, stray

    start = {ns: _xy(r.last) for ns, r in truth.items()}
    t0 = _stamp(truth['rover1'].last)
    cmd_vel = ros.publisher('/rover1/cmd_vel', TwistStamped)

    def driven_for(seconds):
        cmd_vel.publish(velocity_command(0.1))
        ros.spin_for(0.05)                  # cmd_vel at about 20 Hz of wall time
        return _stamp(truth['rover1'].last) - t0 >= seconds
    assert ros.wait_for(lambda: driven_for(3.0), 60.0), processes.logs()
    assert not processes.dead(), processes.logs()
    ros.spin_for(0.5)

    moved = {ns: math.dist(start[ns], _xy(r.last)) for ns, r in truth.items()}
    assert moved['rover1'] > 0.15, moved            # about 0.1 m/s for 3 s of sim time
    assert moved['rover2'] < 0.01, moved            # never commanded
    # rover2's kinematics never heard a command (every status after its first cycle, before
    # which it says 'starting'), and each rover's clock ran on its own topic
    kin2 = [s for m in diag['rover2'].messages for s in m.status
            if s.name == 'kinematics' and s.message != 'starting']
    assert kin2 and all(s.message.startswith('idle: no cmd_vel') for s in kin2), kin2[-1:]
    for ns, rec in clocks.items():
        assert len(rec) > 50, (ns, len(rec))
