"""The kinematics node over ROS, launch-free: topics, stamps, odometry against the plant's ground
truth, timeout, bad input, parameters.

Plant-driven tests run the plant in lock-step as fast as the CPU allows; the wheel torque loop
is a small PI bridge in this test process (wheel_setpoints + joint_states -> wheel_torque_cmd,
stamped with the state it answers, which is what the lock-step waits for). The lock-step's
critical path is plant -> kinematics -> bridge -> plant every period, so this process keeps its
own per-period work small: the driver records the odometry it reads anyway, sends cmd_vel at
20 Hz (as a teleop script would), and the ground truth is kept serialized until the end. The
other tests feed the node hand-made joint_states.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped, TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from rover_control.control.kinematics import rotation_from_attitude
from rover_control.model.description import load_rover
from rover_control.model.spatial import yaw_of
from rover_control.ros.node_common import ERROR
from rover_control.ros.velocity_msgs import body_velocity_msg
from rover_control.ros.wheel_msgs import wheel_array
from rover_control.tools.bench.kinematics import WheelSpeedLoop
from rover_sim.plant_node import sim_time_msg

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

MODEL = load_rover('rocker_bogie_6w')
WHEELS = MODEL.wheel_names
STEERED = tuple(w.name for w in MODEL.steered_wheels)
WHEEL_JOINTS = [w.joint for w in MODEL.wheels]


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def status(diag):
    for msg in reversed(diag.messages):
        for s in msg.status:
            if s.name == 'kinematics':
                return s, {kv.key: kv.value for kv in s.values}
    return None, {}


def start_kinematics(processes, params_dir, **params):
    return processes.start_node('kinematics', params_files=[params_dir / 'kinematics.yaml'],
                                params=params)


def cmd(v, w, stamped=True):
    msg = TwistStamped() if stamped else Twist()
    twist = msg.twist if stamped else msg
    twist.linear.x, twist.angular.z = float(v), float(w)
    return msg


def fake_joint_states(t, omit=(), rates=None, angles=None):
    """A joint_states message at sim time t (s): joints at ``angles`` (default 0), wheels
    turning at ``rates`` (default 0)."""
    names = [n for n in MODEL.movable_joints if n not in omit]
    rates = rates or {}
    angles = angles or {}
    return JointState(header=Header(stamp=sim_time_msg(t)), name=names,
                      position=[float(angles.get(n, 0.0)) for n in names],
                      velocity=[float(rates.get(n, 0.0)) for n in names],
                      effort=[0.0] * len(names))


class Bridge:
    """PI wheel loop in the test process: answers every wheel_setpoints with wheel_torque_cmd
    stamped like it, from the joint_states of that stamp (a setpoint that overtakes its
    joint_states here is answered when they arrive, so the lock-step never waits for it)."""

    def __init__(self, ros):
        self.loop = WheelSpeedLoop(len(WHEELS), limit=MODEL.wheel_torque_limit)
        self.rates = {}
        self.pending = {}
        self.pub = ros.publisher('wheel_torque_cmd', JointState)
        ros.node.create_subscription(JointState, 'joint_states', self._on_js, 100)
        ros.node.create_subscription(JointState, 'wheel_setpoints', self._on_sp, 100)

    def _on_js(self, msg):
        t = stamp(msg)
        self.rates[t] = np.array([msg.velocity[msg.name.index(j)] for j in WHEEL_JOINTS])
        if len(self.rates) > 50:
            del self.rates[min(self.rates)]
        if t in self.pending:
            self._answer(self.pending.pop(t), self.rates[t])

    def _on_sp(self, msg):
        rates = self.rates.get(stamp(msg))
        if rates is None:
            self.pending[stamp(msg)] = msg
            if len(self.pending) > 50:
                del self.pending[min(self.pending)]
            return
        self._answer(msg, rates)

    def _answer(self, msg, rates):
        ref = np.array([msg.velocity[msg.name.index(w)] for w in WHEELS])
        tau = self.loop.torques(ref, rates, 0.01)
        self.pub.publish(wheel_array(WHEELS, msg.header.stamp, effort=tau))


class RawRecorder:
    """A topic kept as serialized messages, deserialized only when read (``messages``): nothing
    per message on the lock-step's critical path but the executor's own cost."""

    def __init__(self, ros, topic, msg_type):
        self.msg_type = msg_type
        self.data = []
        ros.node.create_subscription(msg_type, topic, self.data.append, QoSProfile(depth=100),
                                     raw=True)

    @property
    def messages(self):
        return [deserialize_message(d, self.msg_type) for d in self.data]


class Driver:
    """The user's script: segments ended on the node's own odometry (which it records in
    ``messages``), cmd_vel on every ``every``-th odom and at once when a segment ends.

    Each segment ramps down over its last part: v = min(v, max(v_min, v_gain * remaining)) and
    likewise for turns, so it ends close to its length without crawling up to it.
    """

    def __init__(self, ros, segments, every=5, v_gain=1.5, v_min=0.05, w_gain=2.0, w_min=0.15):
        self.segments = list(segments)
        self.pub = ros.publisher('cmd_vel', TwistStamped)
        self.start = None
        self.done = False
        self.messages = []
        self.every = every
        self.gains = (v_gain, v_min, w_gain, w_min)
        self._count = 0
        ros.node.create_subscription(Odometry, 'odom', self._on_odom, 100)

    def _on_odom(self, msg):
        self.messages.append(msg)
        if self.done:
            return
        p = msg.pose.pose.position
        o = msg.pose.pose.orientation
        yaw = yaw_of(rotation_from_attitude([o.x, o.y, o.z, o.w]))
        if self.start is None:
            self.start = (np.array([p.x, p.y]), yaw, 0.0)
        kind, amount, v, w = self.segments[0]
        moved = np.linalg.norm(np.array([p.x, p.y]) - self.start[0])
        turned = abs(math.atan2(math.sin(yaw - self.start[1]), math.cos(yaw - self.start[1])))
        if (kind == 'line' and moved >= amount) or (kind == 'turn' and turned >= amount):
            self.segments.pop(0)
            self.start = None
            self._count = 0
            if not self.segments:
                self.done = True
                self.pub.publish(cmd(0.0, 0.0))
            return
        self._count += 1
        if self._count % self.every != 1 and self.every > 1:
            return
        v_gain, v_min, w_gain, w_min = self.gains
        remaining = amount - (moved if kind == 'line' else turned)
        if kind == 'line':
            v = math.copysign(min(abs(v), max(v_min, v_gain * remaining)), v)
        else:
            w = math.copysign(min(abs(w), max(w_min, w_gain * remaining)), w)
        self.pub.publish(cmd(v, w))


def start_plant_lockstep(processes, params_dir, **params):
    return processes.start_node('plant', params_files=[params_dir / 'plant.yaml'],
                                params={'real_time_factor': 0.0, 'lockstep': True,
                                        'lockstep_timeout': 5.0, **params})


def truth_error(odom_rec, truth_rec):
    """(xy error at the last common stamp, m; truth path length, m; heading error, rad)."""
    truth = {stamp(m): m for m in truth_rec.messages}
    odoms = [m for m in odom_rec.messages if stamp(m) in truth]
    first, last = odoms[0], odoms[-1]

    def pose(m):
        p, o = m.pose.pose.position, m.pose.pose.orientation
        return np.array([p.x, p.y, p.z]), rotation_from_attitude([o.x, o.y, o.z, o.w])

    p0, r0 = pose(truth[stamp(first)])
    yaw0 = yaw_of(r0)
    rz = np.array([[math.cos(yaw0), math.sin(yaw0), 0.0], [-math.sin(yaw0), math.cos(yaw0), 0.0],
                   [0.0, 0.0, 1.0]])
    pts = [pose(truth[stamp(m)])[0] for m in odoms]
    path = float(sum(np.linalg.norm(b[:2] - a[:2]) for a, b in zip(pts, pts[1:])))
    p1, r1 = pose(truth[stamp(last)])
    truth_in_odom = rz @ (p1 - p0)
    po, ro = pose(last)
    err = float(np.linalg.norm(po[:2] - truth_in_odom[:2]))
    dyaw = yaw_of(ro) - (yaw_of(r1) - yaw0)
    return err, path, abs(math.atan2(math.sin(dyaw), math.cos(dyaw)))


def drive_and_compare(processes, ros, params_dir, segments, timeout, kin_params=None,
                      driver_params=None, **plant_params):
    start_kinematics(processes, params_dir, **(kin_params or {}))
    truth = RawRecorder(ros, 'ground_truth/odom', Odometry)
    Bridge(ros)
    driver = Driver(ros, segments, **(driver_params or {}))
    start_plant_lockstep(processes, params_dir, **plant_params)
    assert ros.wait_for(lambda: driver.done, timeout), (driver.segments, processes.logs())
    ros.spin_for(0.3)
    return truth_error(driver, truth)


# --------------------------------------------------------------------------------------------
# Against the plant
# --------------------------------------------------------------------------------------------

@pytest.mark.slow   # about 22 s of simulated driving through three processes in lock-step
def test_drives_a_2m_square_on_flat_ground_within_2_percent(processes, ros, params_dir):
    # briskly, so the square is about 22 s of simulated time: 0.8 m/s of the wheels' 0.9,
    # in-place turns at 2 rad/s (corner wheels at 11 of their 15 rad/s), 2 m/s^2 at the
    # corner wheels either way, and each segment ramped down over its last 0.27 m / 0.5 rad
    side = [('line', 2.0, 0.8, 0.0), ('turn', math.pi / 2.0, 0.0, 2.0)]
    err, path, dyaw = drive_and_compare(processes, ros, params_dir, side * 4, 150.0,
                                        kin_params={'max_linear_speed': 0.8,
                                                    'max_linear_accel': 2.0,
                                                    'max_angular_speed': 2.0,
                                                    'max_angular_accel': 6.0},
                                        driver_params={'v_gain': 3.0, 'v_min': 0.1,
                                                       'w_gain': 4.0, 'w_min': 0.3},
                                        start_y=-1.0)
    assert path > 7.5
    assert 100.0 * err / path < 2.0, (err, path)
    assert math.degrees(dyaw) < 2.0


def test_drives_over_rough_ground_within_5_percent(processes, ros, params_dir):
    err, path, dyaw = drive_and_compare(processes, ros, params_dir, [('line', 1.5, 0.4, 0.0)],
                                        90.0, terrain='rough', terrain_feature_x=0.3)
    assert path > 1.4
    assert 100.0 * err / path < 5.0, (err, path)


def test_outputs_carry_the_joint_states_stamp_and_names(processes, ros, params_dir):
    start_kinematics(processes, params_dir)
    sp = ros.record('wheel_setpoints', JointState)
    st = ros.record('steering_cmd', JointState)
    od = ros.record('odom', Odometry)
    js = ros.record('joint_states', JointState)
    pub = ros.publisher('cmd_vel', TwistStamped)
    processes.start_node('plant', params_files=[params_dir / 'plant.yaml'])
    # (discovery of the plant by this process may lag the node's: wait for both)
    assert ros.wait_for(lambda: len(od) > 20 and len(js) > 20, 60.0), processes.logs()
    # closed form at R = 0.6 m for the front-left wheel, once the command has ramped up and the
    # steering settled (in sim time, which a loaded machine runs slower than the wall clock)
    expected = 0.5 * math.hypot(0.26, 0.6 - 0.215) / 0.06
    sent = [0.0]

    def ramped():
        if time.monotonic() - sent[0] >= 0.02:
            pub.publish(cmd(0.3, 0.5))
            sent[0] = time.monotonic()
        return len(sp) > 20 and abs(sp.last.velocity[0] - expected) <= 1e-3 * expected
    reached = ros.wait_for(ramped, 60.0)
    js_stamps = {stamp(m) for m in js.messages}
    # this recorder may have missed the plant's first messages, and may not yet have taken
    # the last state whose answer it already holds: compare within the states it recorded
    first, last = min(js_stamps), max(js_stamps)
    assert {stamp(m) for m in sp.messages if first <= stamp(m) <= last} <= js_stamps
    assert {stamp(m) for m in st.messages if first <= stamp(m) <= last} <= js_stamps
    assert len(sp) > 20
    assert list(sp.last.name) == list(WHEELS) and list(st.last.name) == list(STEERED)
    assert (od.last.header.frame_id, od.last.child_frame_id) == ('odom', 'base_link')
    # a left turn, REP 103: front wheels point left, the outer (right) wheels run faster
    fl, rl, fr, rr = st.last.position
    assert fl > 0.0 and fr > 0.0 and rl < 0.0 and rr < 0.0
    rates = np.array(sp.last.velocity)
    assert np.all(rates[3:] > rates[:3])
    # the IK uses the measured (noisy, 5e-4 rad) suspension angles
    assert reached, (expected, sp.last.velocity)
    assert rates[0] == pytest.approx(expected, rel=1e-3)
    cov = np.array(od.last.pose.covariance).reshape(6, 6)
    assert np.all(np.diag(cov) > 0.0)


# --------------------------------------------------------------------------------------------
# Hand-made inputs
# --------------------------------------------------------------------------------------------

class Feed:
    """Publishes joint_states at 100 Hz of sim time on demand, and records the outputs.

    The steering joints report the last steering_cmd (a perfect steering servo) unless
    ``servo`` is false (they stay at 0)."""

    def __init__(self, ros, stamped=True, servo=True):
        self.ros = ros
        self.servo = servo
        self.t = 1.0
        self.js = ros.publisher('joint_states', JointState)
        self.cmd = ros.publisher('cmd_vel', TwistStamped if stamped else Twist)
        self.sp = ros.record('wheel_setpoints', JointState)
        self.st = ros.record('steering_cmd', JointState)
        self.diag = ros.record('diagnostics', DiagnosticArray)

    def wait_ready(self, processes):
        def ready():
            self.step()
            return len(self.sp) > 0
        assert self.ros.wait_for(ready, 30.0), processes.logs()

    def step(self, n=1, command=None, stamped=True, **kw):
        for _ in range(n):
            if command is not None:
                self.cmd.publish(cmd(*command, stamped=stamped))
                self.ros.spin_for(0.005)
            self.t += 0.01
            angles = {}
            if self.servo and self.st.last is not None:
                angles = {w.steering: a for w, a in zip(MODEL.steered_wheels,
                                                        self.st.last.position)}
            self.js.publish(fake_joint_states(self.t, angles=angles, **kw))
            self.ros.spin_for(0.01)
        self.ros.spin_for(0.05)


def test_odometry_integrates_the_body_velocity_while_it_is_fresh(processes, ros, params_dir):
    """The wheels stand still; body_velocity (the traction controller's estimate) says
    0.1 m/s: odom moves at it, with its covariance, and says so in the diagnostics; a message
    in the wrong frame is refused with why; once none is fresh, odom is the wheels' again."""
    start_kinematics(processes, params_dir)
    feed = Feed(ros)
    od = ros.record('odom', Odometry)
    pub = ros.publisher('body_velocity', TwistWithCovarianceStamped)
    cov = np.diag([4e-6, 1e-6, 1e-6])
    feed.wait_ready(processes)

    def step(frame='base_link'):   # the estimate answering the latest state, then the next
        pub.publish(body_velocity_msg(sim_time_msg(feed.t), frame, (0.1, 0.0, 0.0), cov))
        feed.step()
        return od.last is not None and od.last.twist.twist.linear.x == pytest.approx(0.1)
    assert ros.wait_for(step, 30.0), processes.logs()
    t0, x0 = stamp(od.last), od.last.pose.pose.position.x
    for _ in range(50):
        step()
    assert stamp(od.last) - t0 == pytest.approx(0.5, abs=1e-6)
    assert od.last.pose.pose.position.x - x0 == pytest.approx(0.05, rel=1e-3)
    assert np.array(od.last.twist.covariance).reshape(6, 6)[:3, :3] == pytest.approx(cov)
    assert ros.wait_for(lambda: status(feed.diag)[1].get('velocity') == 'estimate', 5.0)
    # the wrong frame: refused, and after velocity_timeout (0.1 s) the wheels' 0 m/s again
    for _ in range(20):
        step(frame='odom')
    assert od.last.twist.twist.linear.x == 0.0
    assert ros.wait_for(lambda: int(status(feed.diag)[1].get('rejected.body_velocity', 0))
                        >= 20, 5.0)
    values = status(feed.diag)[1]
    assert "frame 'odom'" in values['last_rejection']
    assert values['velocity'].startswith('wheels (body_velocity'), values['velocity']


@pytest.mark.parametrize('use_sim_time', [False, True])
def test_command_timeout_decelerates_to_zero(processes, ros, params_dir, use_sim_time):
    # every age is measured on the joint_states stamps: with use_sim_time and no /clock at all
    # (the node's clock stands still) the node behaves exactly the same
    start_kinematics(processes, params_dir, use_sim_time=use_sim_time)
    feed = Feed(ros)
    feed.wait_ready(processes)
    feed.step(80, command=(0.3, 0.0))
    assert np.array(feed.sp.last.velocity) == pytest.approx([0.3 / 0.06] * 6, rel=1e-6)
    feed.step(45)                      # commands stop: 0.45 s of data time, still driving
    assert np.array(feed.sp.last.velocity) == pytest.approx([0.3 / 0.06] * 6, rel=1e-6)
    feed.step(10)                      # past 0.5 s: decelerating at 1 m/s^2
    v = feed.sp.last.velocity[0] * 0.06
    assert 0.15 < v < 0.3
    feed.step(40)
    assert feed.sp.last.velocity == pytest.approx([0.0] * 6, abs=1e-9)


def test_bad_commands_are_rejected_with_a_diagnostic(processes, ros, params_dir):
    start_kinematics(processes, params_dir)
    feed = Feed(ros)
    feed.wait_ready(processes)
    feed.step(60, command=(0.2, 0.0))
    rejected = 0
    for bad, reason in (((math.nan, 0.0), 'non-finite'), ((0.0, math.inf), 'non-finite'),
                        ((30.0, 0.0), 'absurd linear'),     # mm/s sent as m/s
                        ((0.0, 90.0), 'absurd yaw')):       # degrees sent as rad/s
        feed.step(10, command=(0.2, 0.0))
        feed.step(10, command=bad)
        rates = np.array(feed.sp.last.velocity)
        assert rates == pytest.approx([0.2 / 0.06] * 6, rel=1e-6)      # the good one kept
        rejected += 10
        assert ros.wait_for(lambda: int(status(feed.diag)[1].get('rejected.cmd_vel', 0))
                            >= rejected, 3.0)
        assert reason in status(feed.diag)[1]['last_rejection']
    # a refused command is no command: a stream of garbage times out and stops the rover
    feed.step(120, command=(math.nan, 0.0))
    assert feed.sp.last.velocity == pytest.approx([0.0] * 6, abs=1e-9)


def test_missing_joint_is_named_and_the_last_output_held(processes, ros, params_dir):
    start_kinematics(processes, params_dir)
    feed = Feed(ros)
    feed.wait_ready(processes)
    feed.step(60, command=(0.2, 0.4))
    good_rates = list(feed.sp.last.velocity)
    good_steer = list(feed.st.last.position)
    n_before = len(feed.sp)
    feed.step(10, command=(0.2, 0.4), omit=('rear_left_steering_joint',))
    assert len(feed.sp) > n_before                                  # still publishing
    assert list(feed.sp.last.velocity) == pytest.approx(good_rates)
    assert list(feed.st.last.position) == pytest.approx(good_steer)
    assert stamp(feed.sp.last) == pytest.approx(feed.t)            # the new stamp
    s, values = status(feed.diag)
    assert 'rear_left_steering_joint' in values.get('last_rejection', '')
    assert s.level == ERROR and 'holding' in s.message
    feed.step(60, omit=('rear_left_steering_joint',))              # longer than cmd_timeout
    assert feed.sp.last.velocity == pytest.approx([0.0] * 6)
    feed.step(5, command=(0.2, 0.4))                                # recovers
    s, _ = status(feed.diag)
    assert s.level != ERROR


def test_plain_twist_when_selected(processes, ros, params_dir):
    start_kinematics(processes, params_dir, use_stamped_cmd_vel=False)
    feed = Feed(ros, stamped=False)
    feed.wait_ready(processes)
    feed.step(60, command=(0.0, 1.0), stamped=False)               # in place, left
    rates = np.array(feed.sp.last.velocity)
    assert rates[1] == pytest.approx(-0.215 / 0.06, rel=1e-6)      # middle wheels counter-
    assert rates[4] == pytest.approx(0.215 / 0.06, rel=1e-6)       # rotate
    assert feed.st.last.position == pytest.approx(
        [-math.atan(0.26 / 0.215), math.atan(0.26 / 0.215), math.atan(0.26 / 0.215),
         -math.atan(0.26 / 0.215)], abs=1e-6)


def test_steering_settle_holds_the_drive(processes, ros, params_dir):
    start_kinematics(processes, params_dir)
    feed = Feed(ros, servo=False)
    feed.wait_ready(processes)
    # the steering angles stay at 0: an in-place turn never settles
    feed.step(30, command=(0.0, 1.0))
    assert feed.sp.last.velocity == pytest.approx([0.0] * 6)
    assert abs(feed.st.last.position[0]) > 0.5
    assert ros.wait_for(lambda: 'settling' in (status(feed.diag)[0].message
                                               if status(feed.diag)[0] else ''), 3.0)


def test_parameters_are_checked_and_live(processes, ros, params_dir):
    start_kinematics(processes, params_dir)
    feed = Feed(ros)
    feed.wait_ready(processes)
    res = ros.set_parameters('kinematics', max_linear_speed=50.0)['max_linear_speed']
    assert not res.successful
    res = ros.set_parameters('kinematics', use_stamped_cmd_vel=False)['use_stamped_cmd_vel']
    assert not res.successful and 'read-only' in res.reason
    assert ros.set_parameters('kinematics', max_linear_speed=0.1)['max_linear_speed'].successful
    feed.step(80, command=(0.3, 0.0))
    assert np.array(feed.sp.last.velocity) == pytest.approx([0.1 / 0.06] * 6, rel=1e-6)
