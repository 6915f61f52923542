"""Volleys of bad messages on every input topic, and what the rover does afterwards.

The five nodes run as processes in real time on a long flat course; this process drives them at
0.08 m/s with ``cmd_vel``. Per input topic (the controllers' ``imu``, ``joint_states``,
``wheel_setpoints``, ``contact_angles``, ``wheel_torque_feedforward``, ``cmd_vel``,
``body_velocity``, and the plant's ``wheel_torque_cmd`` and ``steering_cmd``), three times:
while driving, a volley of 400 bad messages in 0.2 s (2 kHz): impossible values (NaN, inf, zero
quaternions, 1e12, wrong lengths, unknown or duplicate names, zero stamps) mixed with
plausible-looking wrong ones (a non-unit quaternion, 50 m/s^2 of acceleration, a joint rate of
100 rad/s, a torque just beyond the motor limit, a stamp from the past or from the future);
then 3 s of the good command. Then a last volley and 10 s with no command. Asserted on the
rover's ground truth (``ground_truth/odom``, sim time), event-driven with generous deadlines:

* after each volley the rover is back to tracking (its speed, over every 0.25 s, within 20 %
  of the command) within 2 s of the volley's end, and in the 3 s it drives at most 20 % more
  than the 0.24 m commanded (no runaway) and at least what tracking from the 2 s bound on
  gives (0.8 x 0.08 m/s x 1 s); the window is the 2 s recovery bound and 1 s of tracking
  after it (issue 22's trial used 5 s);
* idle, it moves at most 2.5 mm in 10 s (counted from 1 s after the last command: the
  kinematics keeps a command for its cmd_timeout, 0.5 s, then ramps it down);
* no torque above the motor limit, commanded (``wheel_torque_cmd`` from the controller) or
  applied (the wheel efforts in ``joint_states``);
* every node that subscribes to the topic says in its diagnostics that it rejected messages of
  it, and why; every node stays up; everything they publish is finite.

Three volleys per topic because the outcome of one differed between runs before the inputs
were validated (issue 22). One stack serves every topic (its start-up costs 10-20 s): each
test first drives until the rover tracks the command (at least 1.5 s, at most 20 s: a fresh
stack settles its estimate braked first), so a test that left the stack broken fails its
successor's check by name rather than silently.

Not part of the volleys: a well-formed, in-range message stamped like the real one (a torque
command stamped with the current state, a plausible set-point): that is a second publisher,
indistinguishable by its content from the real one.
"""

import copy
import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState
from test_faults import numbers    # the finiteness checks' flattening, shared

from rover_control.model.description import load_rover
from rover_control.tools.ros_client import velocity_command
from rover_control.tools.scenario import NODES, start_stack

pytestmark = [pytest.mark.slow, pytest.mark.exclusive]   # run alone (pytest.ini)

MODEL = load_rover()
WHEELS = list(MODEL.wheel_names)
STEERED = [w.name for w in MODEL.steered_wheels]
JOINTS = list(MODEL.movable_joints)
WHEEL_JOINTS = [w.joint for w in MODEL.wheels]
LIMIT = MODEL.wheel_torque_limit          # N m
SPEED = 0.08                              # m/s, the good command
WINDOW = 3.0                              # s of the good command after each volley
RECOVERY = 2.0                            # s
IDLE = 10.0                               # s without a command
IDLE_TRAVEL = 0.0025                      # m
VOLLEY = 400                              # messages, at 2 kHz
MARK = 'fault_volley'                     # frame_id of this test's own messages
# body_velocity is checked for its frame: this test's own carry this instead, as the variance of
# the angular z rate (a part of the message the kinematics node does not read)
VELOCITY_MARK = -7.0
# which nodes subscribe to each topic, and the diagnostics key their rejections count under
SUBSCRIBERS = {
    'imu': {'traction_controller': 'imu', 'kinematics': 'imu',
            'contact_angle_estimator': 'imu', 'torque_optimizer': 'imu'},
    'joint_states': {'traction_controller': 'joint_states', 'kinematics': 'joint_states',
                     'contact_angle_estimator': 'input', 'torque_optimizer': 'joint_states'},
    'wheel_setpoints': {'traction_controller': 'wheel_setpoints'},
    'contact_angles': {'traction_controller': 'contact_angles',
                       'kinematics': 'contact_angles', 'torque_optimizer': 'contact_angles'},
    'wheel_torque_feedforward': {'traction_controller': 'wheel_torque_feedforward'},
    'cmd_vel': {'kinematics': 'cmd_vel'},
    'body_velocity': {'kinematics': 'body_velocity'},
    'wheel_torque_cmd': {'plant': 'wheel_torque_cmd'},
    'steering_cmd': {'plant': 'steering_cmd'},
}
OUTPUTS = {'wheel_torque_cmd': JointState, 'wheel_setpoints': JointState,
           'steering_cmd': JointState, 'odom': Odometry, 'contact_angles': JointState,
           'slip': JointState, 'wheel_torque_feedforward': JointState,
           'body_velocity': TwistWithCovarianceStamped}


def stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def stamp_msg(seconds: float):
    from builtin_interfaces.msg import Time
    ns = max(int(round(seconds * 1e9)), 0)
    return Time(sec=ns // 1000000000, nanosec=ns % 1000000000)


class Rover:
    """The five nodes in real time, recorders, and the driver (module docstring)."""

    def __init__(self, processes, ros):
        self.processes, self.ros = processes, ros
        self.truth = []           # (sim s, x, y, forward speed)
        self.latest = None        # sim s of the latest ground truth
        self.torques = []         # max |effort| of each wheel_torque_cmd from the controller
        self.applied = []         # max |wheel effort| of each joint_states from the plant
        self.last_js = None       # the plant's latest joint_states
        self.nonfinite = []       # (topic, stamp) of any non-finite output
        self.outputs = {t: 0 for t in OUTPUTS}
        self.statuses = {}        # node -> [(level, message, values)] since clear()
        self.sent = []            # sim s (as last heard) of each good cmd_vel this test sent
        node = ros.node
        node.create_subscription(Odometry, 'ground_truth/odom', self._on_truth, 200)
        node.create_subscription(JointState, 'joint_states', self._on_js, 200)
        node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diag, 200)
        for topic, kind in OUTPUTS.items():
            node.create_subscription(kind, topic, lambda m, t=topic: self._on_output(t, m),
                                     200)
        self.cmd = ros.publisher('cmd_vel', TwistStamped)
        self.pubs = {'imu': ros.publisher('imu', Imu, 100)}
        self.pubs['body_velocity'] = ros.publisher('body_velocity', TwistWithCovarianceStamped,
                                                   100)
        for topic in SUBSCRIBERS:
            if topic not in ('imu', 'cmd_vel', 'body_velocity'):
                self.pubs[topic] = ros.publisher(topic, JointState, 100)
        self.pubs['cmd_vel'] = self.cmd
        start_stack(processes, {'plant': {'terrain': 'course', 'terrain_course': 'flat:40'}})
        assert ros.wait_for(lambda: len(self.truth) > 0 and self.last_js is not None, 60.0), \
            processes.logs()
        for name in NODES:
            assert ros.wait_for_node(name, 30.0), processes.logs()
        self._last_cmd = 0.0

    # -- recorders ----------------------------------------------------------------------------
    def _on_truth(self, msg):
        p = msg.pose.pose.position
        self.latest = stamp(msg)
        self.truth.append((self.latest, p.x, p.y, msg.twist.twist.linear.x))

    def _on_js(self, msg):
        if msg.header.frame_id == MARK:
            return
        self.last_js = msg
        idx = [msg.name.index(j) for j in WHEEL_JOINTS if j in msg.name]
        if len(msg.effort) == len(msg.name) and idx:
            self.applied.append(max(abs(msg.effort[i]) for i in idx))

    def _on_output(self, topic, msg):
        if msg.header.frame_id == MARK or (topic == 'body_velocity'
                                           and msg.twist.covariance[35] == VELOCITY_MARK):
            return
        self.outputs[topic] += 1
        if not np.all(np.isfinite(numbers(msg))):
            self.nonfinite.append((topic, stamp(msg)))
        if topic == 'wheel_torque_cmd' and len(msg.effort):
            self.torques.append(max(abs(e) for e in msg.effort))

    def _on_diag(self, msg):
        for s in msg.status:
            self.statuses.setdefault(s.name, []).append(
                (s.level, s.message, {kv.key: kv.value for kv in s.values}))

    def clear(self):
        self.truth.clear()
        self.torques.clear()
        self.applied.clear()
        self.nonfinite.clear()
        self.statuses.clear()
        self.sent.clear()
        self.outputs = {t: 0 for t in OUTPUTS}

    # -- driving ------------------------------------------------------------------------------
    def now(self) -> float:
        """The plant's time as last heard (sim s)."""
        return self.latest

    def command(self, speed=SPEED):
        """One cmd_vel, at most every 50 ms (20 Hz), stamped with the latest state heard (as
        rover_scenario's driver does)."""
        if time.monotonic() - self._last_cmd >= 0.05:
            self.cmd.publish(velocity_command(speed, stamp=stamp_msg(self.latest)))
            self._last_cmd = time.monotonic()
            self.sent.append(self.latest)

    def drive_until(self, sim_time: float, deadline: float = 60.0):
        """Drive at SPEED until the plant's time reaches ``sim_time``."""
        end = time.monotonic() + deadline
        while self.now() < sim_time:
            assert time.monotonic() < end, f'the plant did not reach {sim_time:.2f} s'
            self.command()
            self.ros.spin_for(0.01)

    def wait_until(self, sim_time: float, deadline: float = 60.0):
        """No command until the plant's time reaches ``sim_time``."""
        end = time.monotonic() + deadline
        while self.now() < sim_time:
            assert time.monotonic() < end, f'the plant did not reach {sim_time:.2f} s'
            self.ros.spin_for(0.02)

    def volley(self, topic: str, driving: bool = True):
        """VOLLEY bad messages on ``topic`` at 2 kHz (20 every 10 ms)."""
        pub = self.pubs[topic]
        k = 0
        while k < VOLLEY:
            now = self.now()
            for _ in range(20):
                pub.publish(bad_message(topic, k, now, self.last_js))
                k += 1
            if driving:
                self.command()
            self.ros.spin_for(0.01)

    def command_gap(self, t0: float, t1: float) -> float:
        """Longest sim-time gap (s) between this test's good commands in [t0, t1]: beyond the
        kinematics' cmd_timeout (0.5 s) the driver, not the rover, stopped the rover."""
        sent = [t for t in self.sent if t0 <= t <= t1]
        return float(np.max(np.diff([t0, *sent, t1])))

    def speeds(self, t0: float, t1: float, step: float = 0.25) -> list:
        """(window start, mean forward speed) over consecutive windows in [t0, t1]."""
        t = np.array([r[0] for r in self.truth])
        v = np.array([r[3] for r in self.truth])
        out = []
        for a in np.arange(t0, t1 - step + 1e-9, step):
            sel = (t >= a) & (t < a + step)
            if sel.any():
                out.append((float(a), float(v[sel].mean())))
        return out

    def position(self, t: float) -> np.ndarray:
        """Truth (x, y) at the first sample at or after ``t``."""
        for r in self.truth:
            if r[0] >= t - 1e-9:
                return np.array(r[1:3])
        raise AssertionError(f'no ground truth at {t:.2f} s')

    def excursion(self, t0: float, t1: float) -> float:
        """Largest distance (m) from where the rover was at ``t0``, until ``t1``."""
        p0 = self.position(t0)
        pts = np.array([r[1:3] for r in self.truth if t0 <= r[0] <= t1])
        return float(np.max(np.hypot(*(pts - p0).T)))

    def rejections(self, node: str, key: str) -> tuple:
        """(largest rejected.<key> count, the last_rejection texts about it) seen since
        clear()."""
        count, reasons = 0, []
        for _, _, values in self.statuses.get(node, []):
            count = max(count, int(values.get(f'rejected.{key}', 0)))
            text = values.get('last_rejection', '')
            if text.startswith(f'{key}:'):
                reasons.append(text)
        return count, reasons


def bad_message(topic: str, k: int, now: float, js: JointState):
    """The k-th message of a volley on ``topic``, ``now`` the plant's time (s) as last heard,
    ``js`` its latest joint_states. Cycles through impossible values and plausible-looking
    wrong ones (module docstring)."""
    past, soon, later = stamp_msg(now - 1.0), stamp_msg(now + 0.02), stamp_msg(now + 0.5)
    v = k % 8
    if topic == 'imu':
        m = Imu()
        m.header.frame_id = MARK
        m.header.stamp = soon
        m.orientation.w = 1.0
        m.linear_acceleration.z = 9.81
        if v == 0:
            m.orientation.w = 0.0                               # zero quaternion
        elif v == 1:
            m.orientation.w = math.nan
        elif v == 2:
            m.orientation.w = 0.9                               # not a unit quaternion
        elif v == 3:
            m.angular_velocity.z = math.inf
        elif v == 4:
            m.linear_acceleration.x = 1e12
        elif v == 5:
            m.linear_acceleration.x = 50.0                      # an impact's worth, forever
        elif v == 6:
            m.header.stamp = past                               # from the past
            m.linear_acceleration.x = -5.0
        else:
            m.header.stamp = stamp_msg(0.0)                     # unstamped
            m.angular_velocity.y = 30.0                         # beyond the rover's rate
        return m
    if topic == 'joint_states':
        n = len(JOINTS)
        m = copy.deepcopy(js)
        m.header.frame_id = MARK
        m.header.stamp = soon
        if v == 0:
            m.position = [math.nan] * len(m.name)
        elif v == 1:
            m.velocity = [math.inf] * len(m.name)
        elif v == 2:
            m = JointState(name=JOINTS[:5], position=[0.0] * 5, velocity=[0.0] * 5)
        elif v == 3:
            m.name = list(m.name[:-1]) + ['spare_joint']
        elif v == 4:
            m.name = list(m.name[:-1]) + [m.name[0]]            # duplicate
        elif v == 5:
            m.velocity = [100.0 if nm in WHEEL_JOINTS else q
                          for nm, q in zip(m.name, m.velocity)]  # 100 rad/s wheels
        elif v == 6:
            m.header.stamp = past                               # a real state, a second old
        else:
            m = JointState(name=JOINTS, position=[1e9] * n, velocity=[0.0] * n)   # unstamped
        m.header.frame_id = MARK
        return m
    if topic == 'body_velocity':
        # in the base frame (a wrong frame is one case): every check has its own case
        m = TwistWithCovarianceStamped()
        m.header.frame_id = 'base_link'
        m.header.stamp = soon
        m.twist.twist.linear.x = 0.3
        cov = [0.0] * 36
        cov[0] = cov[7] = cov[14] = 1e-6
        if v == 0:
            m.twist.twist.linear.x = math.nan
        elif v == 1:
            cov[7] = math.inf
        elif v == 2:
            m.twist.twist.linear.x = 1e12
        elif v == 3:
            cov[0] = -1e-4                                      # a negative variance
        elif v == 4:
            m.header.frame_id = 'odom'
        elif v == 5:
            cov[1] = 1e-3                                       # not symmetric
        elif v == 6:
            m.header.stamp = past                               # plausible, a second old
        else:
            m.header.stamp = stamp_msg(now + 5.0)               # from the future
        cov[35] = VELOCITY_MARK
        m.twist.covariance = cov
        return m
    if topic == 'cmd_vel':
        m = TwistStamped()
        m.header.frame_id = MARK
        values = [(math.nan, 0.0), (0.0, math.inf), (1e9, 0.0), (-1e6, 1e6), (SPEED, math.nan),
                  (0.3, 0.0), (math.inf, 0.0), (0.0, -1e9)]
        m.twist.linear.x, m.twist.angular.z = values[v]
        if v == 5:
            m.header.stamp = stamp_msg(max(now - 2.0, 1e-3))    # a plausible command, old
        return m
    names, field, good = {
        'wheel_setpoints': (WHEELS, 'velocity', SPEED / MODEL.wheel_radius),
        'contact_angles': (WHEELS, 'position', 0.3),
        'wheel_torque_feedforward': (WHEELS, 'effort', 0.5),
        'wheel_torque_cmd': (WHEELS, 'effort', 2.5),
        'steering_cmd': (STEERED, 'position', 0.5),
    }[topic]
    huge = {'wheel_setpoints': 100.0, 'contact_angles': 3.0,
            'wheel_torque_feedforward': LIMIT * 1.05,
            'wheel_torque_cmd': LIMIT * 1.05, 'steering_cmd': 2.0}[topic]
    n = len(names)
    values, msg_names, st = [good] * n, list(names), soon
    if v == 0:
        values = [math.nan] * n
    elif v == 1:
        values = [1e12] * n
    elif v == 2:
        values = [huge] * n                                     # just beyond what it can be
    elif v == 3:
        msg_names, values = list(names[:-1]), [good] * (n - 1)
    elif v == 4:
        msg_names = list(names[:-1]) + ['spare']
    elif v == 5:
        values = [good] * (n - 1)                               # lengths differ
    elif v == 6:
        st = past
    else:
        st = stamp_msg(0.0) if topic != 'wheel_torque_cmd' else later
    m = JointState(name=msg_names)
    m.header.frame_id = MARK
    m.header.stamp = st
    setattr(m, field, values)
    other = {'contact_angles': 'velocity', 'wheel_torque_feedforward': 'position'}.get(topic)
    if other:                            # observed flags / normal forces, well-formed
        setattr(m, other, [1.0 if topic == 'contact_angles' else 20.0] * len(msg_names))
    return m


@pytest.fixture(scope='module')
def rover(rclpy_session, tmp_path_factory):
    from rover_control.tools.launching import ProcessGroup
    from rover_control.tools.ros_client import RosClient
    group = ProcessGroup(tmp_path_factory.mktemp('volleys') / 'logs', os.environ)
    client = RosClient(f'volley_client_{os.getpid()}')
    try:
        yield Rover(group, client)
    finally:
        group.stop_all()
        print(group.logs())
        client.close()


@pytest.mark.parametrize('topic', list(SUBSCRIBERS))
def test_a_volley_leaves_the_rover_tracking_and_idle_braked(rover, topic):
    import gc
    gc.collect()        # the full collection conftest holds back, before measuring anything
    rover.clear()
    # drive until it tracks (a fresh stack first settles its estimate and steering, braked)
    t_start = rover.now()
    while True:
        rover.drive_until(rover.now() + 0.25)
        tracking = [s for _, s in rover.speeds(rover.now() - 0.5, rover.now())]
        if rover.now() - t_start >= 1.5 and tracking and all(
                abs(s - SPEED) < 0.2 * SPEED for s in tracking):
            break
        assert rover.now() - t_start < 20.0, (
            f'the rover does not track {SPEED} m/s in 20 s of driving before the volleys on '
            f'{topic} (a previous test left the stack broken?): {tracking}')
    report = []
    for rep in range(3):
        rover.drive_until(rover.now() + 0.5)
        rover.volley(topic)
        t0 = rover.now()
        rover.drive_until(t0 + WINDOW)
        distance = float(np.hypot(*(rover.position(t0 + WINDOW) - rover.position(t0))))
        windows = rover.speeds(t0, t0 + WINDOW)
        off = [a for a, s in windows if abs(s - SPEED) >= 0.2 * SPEED]
        recovery = (off[-1] + 0.25 - t0) if off else 0.0
        report.append(f'volley {rep + 1}: {distance:.3f} m in {WINDOW:g} s, back to tracking '
                      f'{recovery:.2f} s after it (longest gap between commands '
                      f'{rover.command_gap(t0, t0 + WINDOW):.2f} s)')
        assert 0.8 * SPEED * (WINDOW - RECOVERY) <= distance <= 1.2 * SPEED * WINDOW, (
            topic, report, windows)
        assert recovery <= RECOVERY, (topic, report, windows)
    # idle: a last volley as the command stops, then nothing
    t_stop = rover.now()
    rover.volley(topic, driving=False)
    rover.wait_until(t_stop + 1.0 + IDLE)
    idle = rover.excursion(t_stop + 1.0, t_stop + 1.0 + IDLE)
    report.append(f'idle: {1000 * idle:.1f} mm in {IDLE:g} s')
    peak_cmd = max(rover.torques, default=0.0)
    peak_applied = max(rover.applied, default=0.0)
    report.append(f'peak torque commanded {peak_cmd:.3f} N m, applied {peak_applied:.3f} N m')
    print(f'{topic}: ' + '; '.join(report))
    assert idle <= IDLE_TRAVEL, (topic, report)
    assert peak_cmd <= LIMIT + 1e-9 and peak_applied <= LIMIT + 1e-6, (topic, report)
    # diagnostics name what was rejected (the idle period saw a periodic status from each)
    for node, key in SUBSCRIBERS[topic].items():
        count, reasons = rover.rejections(node, key)
        assert count > 0 and reasons, (
            f'{node} reported no rejected {key}: {rover.statuses.get(node, [])[-1:]}')
    # the existing fault tests' assertions: every node up, every output finite
    assert sorted(n for n in NODES if rover.processes.procs[n].running) == sorted(NODES), \
        rover.processes.logs()
    assert not rover.nonfinite, rover.nonfinite[:5]
    assert all(rover.outputs[t] > 0 for t in OUTPUTS), rover.outputs
