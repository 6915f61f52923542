"""One clock: every stamp the five nodes write, diagnostics and parameter events included, is on
the sim time the plant publishes on ``/clock``.

The reference for a message is the ``/clock`` value the plant had published when the message
was published: the last ``/clock`` whose publication (the DDS source timestamp, the system
clock of this machine) came before the message's own. That does not depend on the order in
which this recorder happens to receive topics. Every stamp must lie within one control period
of it: a data-stamped output (a node's answer carries the stamp of the ``joint_states`` it
answers) goes out between the state's ``/clock`` and the next one, a stamp on a node's own
clock (diagnostics, parameter events) is the last ``/clock`` that node took. A wall-clock stamp
would be off by decades, one from a node's own start by seconds.

The plant runs lock-stepped at a tenth of real time: 100 ms of wall time per 10 ms period, so
the nodes outside the lock-step handshake (estimator, optimiser) answer within their period
even on a loaded machine, and the messages are judged from 0.6 s of sim time on (once every
node is past its first cycles, which can take longer). That is generous on wall time; the
stamp relation stays exact. (The traction controller's ``input_timeout``, which it also applies
to a gap in ``joint_states`` on the steady clock, is raised to 1 s for a plant this slow.)
"""

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.msg import ParameterEvent
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from rover_control.tools.scenario import NODES, start_stack

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

PERIOD = 0.01       # s, the plant's control period (control_rate 100 Hz: config/nodes/plant.yaml)
WARM_UP = 0.6       # s of sim time before the messages are judged
STAMPED = {
    'joint_states': JointState, 'imu': Imu, 'ground_truth/odom': Odometry,
    'ground_truth/contacts': JointState, 'contact_angles': JointState,
    'wheel_setpoints': JointState, 'steering_cmd': JointState, 'odom': Odometry,
    'wheel_torque_feedforward': JointState, 'wheel_torque_cmd': JointState, 'slip': JointState,
    'diagnostics': DiagnosticArray, '/parameter_events': ParameterEvent,
}
LIVE = {'plant': 'friction', 'contact_angle_estimator': 'imu_timeout',
        'kinematics': 'cmd_timeout', 'torque_optimizer': 'friction',
        'traction_controller': 'slip_setpoint'}    # a live parameter of each, set to itself


def _seconds(t) -> float:
    return t.sec + t.nanosec * 1e-9


def _who(topic: str, msg) -> str:
    if topic == 'diagnostics':
        return msg.status[0].name if msg.status else '?'
    if topic == '/parameter_events':
        return msg.node.lstrip('/')
    return topic


def test_every_stamp_is_on_the_plants_clock(processes, ros):
    clock = []                          # (source timestamp ns, sim s), in arrival order
    got = {topic: [] for topic in STAMPED}   # (source timestamp ns, stamp s, who)
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    def on_clock(msg, info):
        clock.append((info['source_timestamp'], _seconds(msg.clock)))

    def recorder(topic):
        def on_msg(msg, info):
            stamp = msg.stamp if topic == '/parameter_events' else msg.header.stamp
            got[topic].append((info['source_timestamp'], _seconds(stamp), _who(topic, msg)))
        return on_msg
    ros.node.create_subscription(Clock, '/clock', on_clock, reliable)
    for topic, msg_type in STAMPED.items():
        ros.node.create_subscription(msg_type, topic, recorder(topic), reliable)

    start_stack(processes, {'plant': {'real_time_factor': 0.1, 'lockstep': True},
                            'traction_controller': {'input_timeout': 1.0}})
    everything = [t for t in STAMPED if t != '/parameter_events']
    assert ros.wait_for(lambda: all(got[t] for t in everything)
                        and {w for _, _, w in got['diagnostics']} >= set(NODES)
                        and clock and clock[-1][1] >= WARM_UP, 90.0), (
        {t: len(v) for t, v in got.items()}, clock[-1:], processes.logs())
    for values in got.values():             # from here on, with every node running
        values.clear()
    for node, name in LIVE.items():         # a parameter event from each node
        value = ros.get_parameters(node, name, timeout=20.0)[name]
        assert ros.set_parameters(node, timeout=20.0, **{name: value})[name].successful

    def enough():
        diag = [w for _, _, w in got['diagnostics']]
        events = {w for _, _, w in got['/parameter_events']}
        return (all(len(got[t]) >= 20 for t in everything if t != 'diagnostics')
                and all(diag.count(n) >= 2 for n in NODES) and events >= set(NODES))
    assert ros.wait_for(enough, 60.0), ({t: len(v) for t, v in got.items()}, processes.logs())
    assert not processes.dead(), processes.logs()

    clock.sort()
    sources = [s for s, _ in clock]
    off, checked = [], 0
    for topic, values in got.items():
        for source, stamp, who in values:
            if topic == '/parameter_events' and who not in NODES:
                continue                    # this test's own client (wall clock)
            k = next((i for i in range(len(sources) - 1, -1, -1) if sources[i] <= source),
                     None)
            assert k is not None, f'{topic} from {who} published before any /clock'
            checked += 1
            if abs(stamp - clock[k][1]) > PERIOD + 1e-6:
                off.append((topic, who, stamp, clock[k][1]))
    assert checked > 300
    assert not off, f'{len(off)} of {checked} stamps off the /clock they were published at ' \
                    f'(topic, node, stamp, /clock): {off[:10]}'
