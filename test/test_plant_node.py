"""The plant node over ROS: rates, names, units, stale-command hold, rejection, parameters."""

import math
import os
import signal
import time
from xml.etree import ElementTree

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from rover_control.model.description import load_rover
from rover_control.model.urdf import rover_urdf
from rover_control.ros.wheel_msgs import wheel_array
from rover_sim.plant_node import fitting_time_step

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

MODEL = load_rover('rocker_bogie_6w')
WHEELS = MODEL.wheel_names


def start_plant(processes, params_dir, **params):
    return processes.start_node('plant', params_files=[params_dir / 'plant.yaml'],
                                params=params)


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def plant_status(diag):
    for msg in reversed(diag.messages):
        for s in msg.status:
            if s.name == 'plant':
                return s, {kv.key: kv.value for kv in s.values}
    return None, {}


def wheel_rates(js_msg):
    return np.array([js_msg.velocity[js_msg.name.index(w.joint)] for w in MODEL.wheels])


def test_publishes_documented_topics_at_the_control_rate(processes, ros, params_dir):
    start_plant(processes, params_dir)
    topics = {'joint_states': JointState, 'imu': Imu, 'ground_truth/odom': Odometry,
              'ground_truth/contacts': JointState, '/clock': Clock}
    rec = {t: ros.record(t, m) for t, m in topics.items()}
    assert ros.wait_for(lambda: all(len(r) for r in rec.values()), 30.0), processes.logs()
    for r in rec.values():
        r.clear()
    t0 = time.monotonic()
    js = rec['joint_states']
    assert ros.wait_for(lambda: len(js) >= 200, 60.0), processes.logs()
    wall = time.monotonic() - t0
    # exactly 10 ms apart in sim time (none lost), and real-time pacing: never ahead of the
    # wall clock (a loaded machine may hold it back, so the lower bound is loose)
    sim = np.array([stamp(m) for m in js.messages])
    assert np.allclose(np.diff(sim), 0.01, atol=1e-6)
    assert 0.5 <= (sim[-1] - sim[0]) / wall <= 1.1
    assert list(js.last.name) == list(MODEL.movable_joints)
    assert len(js.last.position) == len(js.last.velocity) == len(js.last.effort) == 14
    imu = rec['imu'].last
    assert imu.header.frame_id == 'base_link'
    assert imu.linear_acceleration.z == pytest.approx(9.81, abs=0.2)   # m/s^2, at rest
    assert imu.orientation.w == pytest.approx(1.0, abs=1e-3)
    assert imu.angular_velocity_covariance[0] > 0
    odom = rec['ground_truth/odom'].last
    # REP 105: the truth in map, the body in base_link
    assert (odom.header.frame_id, odom.child_frame_id) == ('map', 'base_link')
    assert odom.pose.pose.position.z == pytest.approx(0.20, abs=0.005)   # m above flat ground
    contacts = rec['ground_truth/contacts'].last
    assert contacts.header.frame_id == 'map'
    assert list(contacts.name) == list(WHEELS)
    assert list(contacts.velocity) == [1.0] * 6                   # all in contact
    assert sum(contacts.effort) == pytest.approx(MODEL.total_mass * 9.81, rel=0.03)   # N
    clock = [c.clock.sec + c.clock.nanosec * 1e-9 for c in rec['/clock'].messages]
    assert np.all(np.diff(clock) > 0)


def test_robot_description_is_the_urdf_latched_for_late_joiners(processes, ros, params_dir):
    """robot_description (std_msgs/String, reliable, transient local: what robot_state_publisher
    and RViz expect) carries the URDF the plant loaded, to a subscriber that joins after it was
    published; its joints are the names joint_states carries."""
    start_plant(processes, params_dir)
    js = ros.record('joint_states', JointState)
    assert ros.wait_for(lambda: len(js) > 5, 30.0), processes.logs()   # published long ago
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    got = []
    ros.node.create_subscription(String, 'robot_description', got.append, latched)
    assert ros.wait_for(lambda: got, 10.0)
    assert got[0].data == rover_urdf(MODEL)
    robot = ElementTree.fromstring(got[0].data)
    assert robot.get('name') == MODEL.name
    joints = {j.get('name'): j.get('type') for j in robot.iter('joint')}
    assert set(js.last.name) <= set(joints)
    assert all(joints[n] != 'fixed' for n in js.last.name)
    assert {link.get('name') for link in robot.iter('link')} >= {'base_link', MODEL.root}


def test_pybullet_start_up_output_is_kept_off_the_console(processes, ros, params_dir):
    """pybullet prints its build time and 'argv[0]=' from C at every start: none of it reaches
    the plant's stdout or stderr; it is in the log at debug level."""
    proc = start_plant(processes, params_dir)
    assert ros.wait_for_node('plant', 30.0), processes.logs()
    js = ros.record('joint_states', JointState)
    assert ros.wait_for(lambda: len(js) > 0, 30.0), processes.logs()
    text = proc.log_text()          # the process's stdout and stderr
    assert 'argv[0]' not in text and 'build time' not in text, text
    assert 'plant: rocker_bogie_6w' in text     # the start-up log line (INFO) is there
    processes.stop('plant')
    proc = processes.start_node('plant', name='plant_debug',
                                params_files=[params_dir / 'plant.yaml'],
                                extra_ros_args=['--log-level', 'plant:=debug'])
    assert ros.wait_for(lambda: 'pybullet start-up output' in proc.log_text(), 30.0), \
        proc.log_text()
    line = next(ln for ln in proc.log_text().splitlines() if 'pybullet start-up output' in ln)
    assert '[DEBUG]' in line and 'build time' in line
    assert 'argv[0]=' in proc.log_text().split('pybullet start-up output', 1)[1]


def test_stale_commands_hold_the_wheels_and_fresh_ones_release_them(
        processes, ros, params_dir):
    start_plant(processes, params_dir)
    js = ros.record('joint_states', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    pub = ros.publisher('wheel_torque_cmd', JointState)
    assert ros.wait_for(lambda: len(js) > 0, 30.0), processes.logs()

    def drive(seconds, torque=0.4):
        t_end = ros.node.get_clock().now().nanoseconds * 1e-9 + seconds
        while ros.node.get_clock().now().nanoseconds * 1e-9 < t_end:
            pub.publish(wheel_array(WHEELS, js.last.header.stamp, effort=[torque] * 6))
            ros.spin_for(0.01)

    drive(1.0)
    assert np.all(wheel_rates(js.last) > 0.5), 'torque commands were not applied'
    ros.spin_for(1.0)                      # commands stop: stale after 0.2 s -> brake
    assert np.all(np.abs(wheel_rates(js.last)) < 0.05)
    status, values = plant_status(diag)
    assert values.get('holding') == 'True' and 'stale' in status.message
    drive(0.5)                             # fresh commands release the brake
    assert np.all(wheel_rates(js.last) > 0.2)


@pytest.mark.parametrize('names, effort, reason', [
    (WHEELS, [0.5, 0.5, math.nan, 0.5, 0.5, 0.5], 'not finite'),
    (WHEELS[:5], [0.5] * 5, 'missing'),
    (WHEELS, [0.5] * 4, 'values for'),
    (WHEELS[:5] + ('spare_wheel',), [0.5] * 6, 'unknown'),
])
def test_bad_commands_are_rejected_and_never_applied(processes, ros, params_dir, names, effort,
                                                     reason):
    start_plant(processes, params_dir)
    js = ros.record('joint_states', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    pub = ros.publisher('wheel_torque_cmd', JointState)
    assert ros.wait_for(lambda: len(js) > 0, 30.0), processes.logs()
    bad = JointState(name=list(names), effort=list(effort))
    for _ in range(50):
        pub.publish(bad)
        ros.spin_for(0.01)
    ros.spin_for(1.2)  # let a periodic diagnostics message go out
    assert np.all(np.abs(wheel_rates(js.last)) < 0.05)
    status, values = plant_status(diag)
    assert int(values.get('rejected.wheel_torque_cmd', 0)) >= 40
    assert reason in values['last_rejection']


def test_parameters_are_checked_and_live(processes, ros, params_dir):
    start_plant(processes, params_dir)
    assert ros.wait_for_node('plant', 30.0), processes.logs()
    res = ros.set_parameters('plant', friction=7.0)['friction']
    assert not res.successful and 'range' in res.reason
    assert ros.get_parameters('plant', 'friction')['friction'] == pytest.approx(0.8)
    res = ros.set_parameters('plant', terrain='ditch')['terrain']
    assert not res.successful and 'read-only' in res.reason
    assert ros.set_parameters('plant', friction=0.3)['friction'].successful
    assert ros.get_parameters('plant', 'friction')['friction'] == pytest.approx(0.3)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for(lambda: plant_status(diag)[1].get('friction') == '0.3', 5.0)


def test_bad_start_up_parameters_exit_with_a_reason(processes, ros, params_dir):
    proc = start_plant(processes, params_dir, terrain='course', terrain_course='wobble:1')
    proc.proc.wait(30)
    assert proc.returncode == 2
    assert 'unknown feature' in proc.log_text()


def test_fitting_time_step_is_the_largest_that_divides_the_period():
    assert fitting_time_step(100.0, 0.0025) == pytest.approx(0.0025)
    assert fitting_time_step(250.0, 0.0025) == pytest.approx(0.002)
    assert fitting_time_step(150.0, 0.0025) == pytest.approx(1.0 / 450.0)
    assert fitting_time_step(400.0, 0.01) == pytest.approx(0.0025)   # never above the period


def test_a_control_period_of_uneven_steps_is_refused(processes, ros, params_dir):
    """250 Hz with 2.5 ms steps would publish every 2.5 or 5 ms: refused, with the fix."""
    proc = start_plant(processes, params_dir, control_rate=250.0, time_step=0.0025)
    proc.proc.wait(30)
    assert proc.returncode == 2
    assert 'not a whole number' in proc.log_text() and 'use time_step 0.002 s' in proc.log_text()


@pytest.mark.parametrize('timing', ['arrival', 'period'])
def test_a_late_answer_acts_when_the_command_timing_says(processes, ros, params_dir, timing):
    """A controller that answers each state 30 ms late, at 5 Hz (200 ms periods of eighty
    2.5 ms steps: the answer has 170 ms to spare, for a loaded machine). 'arrival': the plant
    applies each answer from the first physics step after it arrives, so the actuation delay it
    reports is the 30 ms plus transport, rounded up to a step. 'period': the answer waits for
    the next period's start and acts over the whole period, with no delay in sim time. Either
    way the answer beat the next period: no missed cycles (a few allowed for a loaded
    machine)."""
    start_plant(processes, params_dir, control_rate=5.0, time_step=0.0025,
                command_timing=timing)
    pub = ros.publisher('wheel_torque_cmd', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    pending = []

    def on_state(msg):
        pending.append((time.monotonic() + 0.030, msg.header.stamp))
    ros.node.create_subscription(JointState, 'joint_states', on_state, 10)
    assert ros.wait_for(lambda: len(pending) > 0, 30.0), processes.logs()
    end = time.monotonic() + 8.0
    while time.monotonic() < end:
        # sleep until the next answer is due or a state comes (a 1 ms polling loop costs this
        # process enough CPU that a loaded machine's scheduler holds it back, and the answers
        # then come late: p99 75-155 ms instead of 30 ms beside two CPU-bound processes, and
        # up to 7 of 42 missed the next period at 10 Hz)
        due = pending[0][0] if pending else end
        ros.executor.spin_once(timeout_sec=max(min(due, end) - time.monotonic(), 0.0))
        while pending and pending[0][0] <= time.monotonic():
            pub.publish(wheel_array(WHEELS, pending.pop(0)[1], effort=[0.2] * 6))
    diag.clear()
    assert ros.wait_for(lambda: 'actuation_delay_p50_ms' in plant_status(diag)[1], 3.0)
    values = plant_status(diag)[1]
    delay = float(values['actuation_delay_p50_ms'])     # ms of sim time
    if timing == 'arrival':
        assert 30.0 <= delay <= 60.0
        assert delay / 2.5 == pytest.approx(round(delay / 2.5), abs=1e-3)   # on the step grid
    else:
        assert delay == 0.0
    cycles, missed = int(values['cycles']), int(values['missed_cycles'])
    assert cycles >= 30 and missed <= 0.1 * cycles


@pytest.mark.parametrize('timing', ['arrival', 'period'])
def test_a_stalled_plant_resumes_in_real_time_without_replaying_what_it_lost(
        processes, ros, params_dir, timing):
    """The plant's process stopped for 0.3 s (SIGSTOP, then SIGCONT), as a starved or
    preempted process is: the 0.3 s are lost, not replayed. Sim time resumes at the real-time
    rate: between any two /clock messages received after the stall it advanced at most as
    much as the wall clock between their receipts (a replay would advance it 0.3 s in a
    burst; 0.1 s allowed for this process's own receipt jitter), across the stall by the wall
    time less the stall, and the plant reports the overrun and the sim time it lost."""
    proc = start_plant(processes, params_dir, command_timing=timing)
    clock = ros.record('/clock', Clock)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for(lambda: len(clock) > 0, 30.0), processes.logs()
    ros.spin_for(1.0)

    def sim(msg):
        return msg.clock.sec + msg.clock.nanosec * 1e-9
    wall0, sim0 = clock.times[-1], sim(clock.last)
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        time.sleep(0.3)
    finally:
        os.kill(proc.pid, signal.SIGCONT)
    resumed = time.monotonic()
    ros.spin_for(3.0)
    after = [(r, sim(m)) for r, m in zip(clock.times, clock.messages) if r > resumed]
    assert len(after) > 50, f'{len(after)} /clock messages in the 3 s after the stall'
    ahead = np.array([s - r for r, s in after])   # sim time less receipt time, s
    gain = float(np.max(ahead - np.minimum.accumulate(ahead)))
    assert gain <= 0.1, f'sim time ran {gain:.3f} s ahead of the wall clock after the stall'
    wall1, sim1 = after[-1]
    assert sim1 - sim0 <= (wall1 - wall0) - 0.2, (sim1 - sim0, wall1 - wall0)
    assert sim1 - sim0 >= 0.5 * (wall1 - wall0 - 0.3), 'sim time did not resume'

    def lost():
        return float(plant_status(diag)[1].get('overrun_time_s', 0.0))
    assert ros.wait_for(lambda: lost() >= 0.25, 10.0), plant_status(diag)
    assert int(plant_status(diag)[1]['overruns']) >= 1


def test_lockstep_runs_are_reproducible(processes, ros, params_dir):
    """Same seed, same command policy -> the same trajectory, at any speed."""
    pub = ros.publisher('wheel_torque_cmd', JointState)
    js = ros.record('joint_states', JointState)

    def answer(msg):   # a fixed policy of the state, stamped with that state
        tau = 0.3 + 0.1 * np.tanh(wheel_rates(msg))
        pub.publish(wheel_array(WHEELS, msg.header.stamp, effort=tau))
    ros.node.create_subscription(JointState, 'joint_states', answer, 100)

    def run(name):
        js.clear()
        # a long lock-step timeout: a loaded machine must not make the plant step unanswered
        start_plant(processes, params_dir, real_time_factor=0.0, lockstep=True,
                    lockstep_timeout=10.0, terrain='rough', terrain_feature_x=0.3)
        assert ros.wait_for(lambda: len(js) >= 150, 60.0), processes.logs()
        processes.stop('plant')
        return {stamp(m): list(m.position) for m in js.messages}

    a = run('a')
    b = run('b')
    common = sorted(set(a) & set(b))[:150]
    assert len(common) >= 100
    assert all(a[t] == b[t] for t in common)
    assert a[common[-1]] != a[common[0]]   # it moved


def test_a_brake_request_holds_at_once_and_torque_releases(processes, ros, params_dir):
    start_plant(processes, params_dir)
    js = ros.record('joint_states', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    pub = ros.publisher('wheel_torque_cmd', JointState)
    assert ros.wait_for(lambda: len(js) > 0, 30.0), processes.logs()

    def send(**arrays):
        pub.publish(wheel_array(WHEELS, js.last.header.stamp, **arrays))

    for _ in range(100):
        send(effort=[0.15] * 6)
        ros.spin_for(0.01)
    assert np.all(wheel_rates(js.last) > 0.5)
    diag.clear()
    t_brake = time.monotonic()
    send(velocity=[0.0] * 6)        # the brake, now: no waiting for the command timeout

    def braked():
        status = plant_status(diag)[0]
        return status is not None and 'brake requested' in status.message
    assert ros.wait_for(braked, 3.0)
    # the plant announces a change of level at once: it held well inside the 0.2 s timeout
    assert diag.times[-1] - t_brake < 0.1
    ros.spin_for(0.2)
    assert np.all(np.abs(wheel_rates(js.last)) < 0.05)
    send(velocity=[1.0] * 6)        # a velocity command that is not a brake: refused
    ros.spin_for(1.2)
    assert 'velocity commands other than 0' in plant_status(diag)[1]['last_rejection']
    for _ in range(50):
        send(effort=[0.4] * 6)
        ros.spin_for(0.01)
    assert np.all(wheel_rates(js.last) > 0.2)


def test_normal_scheduling_by_default(processes, ros, params_dir):
    """Real-time priority is opt-in: config/nodes/plant.yaml leaves it at 0, and every thread of a
    real-time plant runs under the normal scheduler; diagnostics and /proc say so."""
    proc = start_plant(processes, params_dir)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for(lambda: 'scheduling' in plant_status(diag)[1], 30.0), processes.logs()
    assert plant_status(diag)[1]['scheduling'] == 'normal (realtime_priority 0)'
    policies = {os.sched_getscheduler(int(t)) for t in os.listdir(f'/proc/{proc.pid}/task')}
    assert policies == {os.SCHED_OTHER}


@pytest.mark.parametrize('real_time_factor', [1.0, 0.0])
def test_realtime_priority_only_when_pacing_in_real_time(processes, ros, params_dir,
                                                         real_time_factor):
    """Opted in (realtime_priority 50): SCHED_FIFO applied (when the machine grants it) to
    every thread of a real-time plant, waived in a batch run; diagnostics and /proc say
    which."""
    proc = start_plant(processes, params_dir, real_time_factor=real_time_factor,
                       realtime_priority=50)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for(lambda: 'scheduling' in plant_status(diag)[1], 30.0), processes.logs()
    scheduling = plant_status(diag)[1]['scheduling']
    policies = {int(t): os.sched_getscheduler(int(t))
                for t in os.listdir(f'/proc/{proc.pid}/task')}
    if real_time_factor == 0.0:
        assert scheduling.startswith('normal (batch run')
        assert set(policies.values()) == {os.SCHED_OTHER}
    elif scheduling == 'SCHED_FIFO 50':
        assert set(policies.values()) == {os.SCHED_FIFO}
        assert {os.sched_getparam(t).sched_priority for t in policies} == {50}
    else:                                   # a machine that refuses it: said, and normal
        assert 'SCHED_FIFO 50 refused' in scheduling
        assert set(policies.values()) == {os.SCHED_OTHER}
        assert os.geteuid() != 0
