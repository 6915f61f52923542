"""Faults, launch-free: the five nodes as processes in real time, then things go wrong.

* A controller node dies (SIGKILL) mid-run. Nodes whose output the wheels cannot do without
  (traction_controller, kinematics) leave the plant without fresh torque commands: it must brake
  the wheels within 0.3 s of the plant's own time (and of the wall clock, whenever the plant
  kept in step with it; a loaded machine can hold it back), and the rover resumes when the node
  is restarted. Nodes that only
  refine the control (contact_angle_estimator, torque_optimizer) leave it under control with
  their inputs marked stale: no runaway, and their output is used again after a restart. No
  other node crashes either way.
* Garbage on every input topic (cmd_vel flooded at 2 kHz, NaN and absurd values, wrong array
  lengths, unknown wheel names): every node stays up, publishes only finite values, and says in
  diagnostics what it rejected.
* A gain changed live through the parameter services (what `ros2 param set` does) changes the
  closed loop measurably; an out-of-range value is refused and the old value kept.
"""

import math
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState

from rover_control.model.description import load_rover
from rover_control.tools.ros_client import velocity_command
from rover_control.tools.scenario import NODES, start_stack

MODEL = load_rover()
WHEELS = MODEL.wheel_names
OUTPUTS = {'wheel_torque_cmd': JointState, 'wheel_setpoints': JointState,
           'steering_cmd': JointState, 'odom': Odometry, 'contact_angles': JointState,
           'slip': JointState, 'wheel_torque_feedforward': JointState,
           'body_velocity': TwistWithCovarianceStamped}

pytestmark = [pytest.mark.slow, pytest.mark.realtime]   # one worker (pytest.ini)


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class Stack:
    """The five nodes in real time plus a driver publishing cmd_vel at 20 Hz."""

    def __init__(self, processes, ros, course='flat:30', speed=0.1, **plant):
        self.processes, self.ros, self.speed = processes, ros, speed
        self.diag = {}
        ros.node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diag, 100)
        self.truth = ros.record('ground_truth/odom', Odometry, keep=20000)
        self.cmd = ros.publisher('cmd_vel', TwistStamped)
        overrides = {'plant': {'terrain': 'course', 'terrain_course': course, **plant}}
        start_stack(processes, overrides)
        assert ros.wait_for(lambda: len(self.truth) > 0, 60.0), processes.logs()
        for node in NODES:
            assert ros.wait_for_node(node, 30.0), processes.logs()

    def _on_diag(self, msg):
        for s in msg.status:
            self.diag[s.name] = (s.level, s.message, {kv.key: kv.value for kv in s.values})

    def drive(self, seconds, speed=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.cmd.publish(velocity_command(self.speed if speed is None else speed))
            self.ros.spin_for(0.05)

    def speed_now(self):
        return self.truth.last.twist.twist.linear.x

    def alive(self):
        return [n for n in NODES if self.processes.procs[n].running]


@pytest.mark.parametrize('victim, output', [('traction_controller', 'wheel_torque_cmd'),
                                            ('kinematics', 'wheel_setpoints')])
def test_killing_a_node_the_wheels_need_brakes_them_within_0p3_s(processes, ros, victim, output):
    """In the plant's own time the hold comes at most 0.3 s after the dead node's last output
    (which it published before it died, stamped with the data time it answered: no later than
    the plant's time at the kill), so at most 0.3 s after the kill. On the wall clock too, when
    the plant kept in step with it from the kill to the hold."""
    stack = Stack(processes, ros)
    diag = ros.record('diagnostics', DiagnosticArray)
    last_output = ros.record(output, JointState, keep=10)
    stack.drive(4.0)
    assert stack.speed_now() > 0.05, processes.logs()
    n_truth = len(stack.truth)
    kill_wall = time.monotonic()
    kill_sys = time.time()
    os.kill(processes.procs[victim].pid, signal.SIGKILL)
    processes.procs[victim].proc.wait(5)
    # The plant says at once when it starts holding, and on the system clock when the hold
    # began (held_since_wall): the test's own clock at the kill is the reference. (The last
    # ground truth this process had received is not one: under load it lagged the plant by
    # 0.1-0.2 s.) Sim time cannot stand in for it either way: the plant never runs it ahead
    # of the wall clock (test_plant_node's stall test), so a late hold is late in both.
    held, seen = None, []    # seen: what the plant said after the kill, the evidence on failure
    deadline = time.monotonic() + 5.0
    while held is None and time.monotonic() < deadline:
        stack.drive(0.1)
        seen = _plant_statuses_since(diag, kill_wall, kill_sys)
        held = next(((since, sim) for _, sim, holding, since, _ in seen if holding == 'True'),
                    None)
    evidence = (f'plant statuses after the kill (wall s after the kill, sim s, holding, '
                f'hold began s after the kill, message): {seen}; '
                + _truth_flow(stack.truth, n_truth, kill_wall))
    assert held is not None, f'the plant never held after {victim} died; {evidence}'
    held_after, held_sim = held
    kept_pace = _kept_pace(stack.truth, n_truth)
    stack.drive(0.2)      # anything the victim sent before it died has arrived by now
    plant_time = held_sim - stamp(last_output.last)
    print(f'{victim} killed: the plant held {plant_time:.3f} s of its time after its last '
          f'{output}, {held_after:.3f} s of wall time after the kill (pace {kept_pace:.2f})')
    assert plant_time < 0.3, (f'held {plant_time:.2f} s of plant time after the last {output} '
                              f'of {victim}; {evidence}')
    if kept_pace >= 0.95:
        assert held_after < 0.3, f'held {held_after:.2f} s after {victim} died; {evidence}'
    # and the rover stands still: ground truth 0.2 s (plant time) into the hold
    deadline = time.monotonic() + 5.0
    while stamp(stack.truth.last) < held_sim + 0.2 and time.monotonic() < deadline:
        stack.drive(0.1)
    assert stamp(stack.truth.last) >= held_sim + 0.2, 'no ground truth after the hold'
    assert abs(stack.speed_now()) < 0.01, 'the rover still moves while held'
    assert sorted(stack.alive()) == sorted(n for n in NODES if n != victim)
    processes.start_node(victim, params_files=[_config(victim)])
    assert ros.wait_for_node(victim, 30.0)
    back = time.monotonic()     # DDS matching of a restarted node: 2-15 s here
    while stack.speed_now() <= 0.05 and time.monotonic() - back < 30.0:
        stack.drive(0.2)
    print(f'{victim} restarted: the rover moves again {time.monotonic() - back:.2f} s after '
          'the node appeared on the graph')
    assert stack.speed_now() > 0.05, 'the rover did not resume after the restart'
    assert sorted(stack.alive()) == sorted(NODES)


@pytest.mark.parametrize('victim, topic', [('contact_angle_estimator', 'contact_angles'),
                                           ('torque_optimizer', 'wheel_torque_feedforward')])
def test_killing_a_refining_node_degrades_without_runaway(processes, ros, victim, topic):
    stack = Stack(processes, ros)
    out = ros.record(topic, JointState)
    stack.drive(4.0)
    assert len(out) > 0
    os.kill(processes.procs[victim].pid, signal.SIGKILL)
    processes.procs[victim].proc.wait(5)
    stack.drive(0.3)    # take what was already on its way when the node died
    out.clear()
    speeds = []
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        stack.drive(0.2)
        speeds.append(stack.speed_now())
    assert len(out) == 0
    assert max(speeds) < 0.1 * 1.5 and np.mean(speeds[-5:]) > 0.05   # still driving, in control
    assert sorted(stack.alive()) == sorted(n for n in NODES if n != victim)
    processes.start_node(victim, params_files=[_config(victim)])
    assert ros.wait_for_node(victim, 30.0)
    back = time.monotonic()
    while len(out) <= 10 and time.monotonic() - back < 30.0:
        stack.drive(0.2)
    print(f'{topic}: {len(out)} messages {time.monotonic() - back:.2f} s after the restart')
    assert len(out) > 10, f'{topic} did not come back after the restart'


def _plant_statuses_since(diag, t0, t0_sys):
    """(s after ``t0`` it was received, sim_time s, holding, s after ``t0_sys`` the hold began
    or nan, message) of each plant status received since ``t0`` (time.monotonic; ``t0_sys``:
    the same instant on the system clock, time.time)."""
    out = []
    for t_wall, msg in zip(diag.times, diag.messages):
        for s in msg.status:
            if s.name == 'plant' and t_wall > t0:
                values = {kv.key: kv.value for kv in s.values}
                out.append((round(t_wall - t0, 3), float(values.get('sim_time', 'nan')),
                            values.get('holding'),
                            round(float(values.get('held_since_wall') or 'nan') - t0_sys, 3),
                            s.message))
    return out


def _kept_pace(truth, start) -> float:
    """Sim time the plant advanced per second of wall time over the ground truth received
    since record index ``start`` (1: in step with the wall clock)."""
    times, msgs = truth.times[start:], truth.messages[start:]
    if len(times) < 2 or times[-1] <= times[0]:
        return 0.0
    return (stamp(msgs[-1]) - stamp(msgs[0])) / (times[-1] - times[0])


def _truth_flow(truth, start, t0):
    """How the plant's ground truth flowed since record index ``start`` (wall time ``t0``):
    the longest gap between messages and the sim time advanced against the wall time."""
    times, msgs = truth.times[start:], truth.messages[start:]
    if len(times) < 2:
        return f'{len(times)} ground-truth messages since the kill'
    gaps = np.diff(times)
    i = int(np.argmax(gaps))
    return (f'ground truth: longest gap {gaps[i]:.3f} s (wall) at {times[i] - t0:.3f} s, '
            f'sim time advanced {stamp(msgs[-1]) - stamp(msgs[0]):.2f} s in '
            f'{times[-1] - times[0]:.2f} s of wall time')


def _config(node):
    from rover_control.model.resources import node_config
    return node_config(node)


def _garbage_joint_states(k):
    names = [j for j in MODEL.movable_joints]
    variants = [
        JointState(name=names, position=[math.nan] * len(names),
                   velocity=[0.0] * len(names), effort=[0.0] * len(names)),
        JointState(name=names[:5], position=[0.0] * 5, velocity=[0.0] * 5, effort=[0.0] * 5),
        JointState(name=names, position=[0.0] * 3, velocity=[0.0] * 3, effort=[0.0] * 3),
        JointState(name=names, position=[1e9] * len(names), velocity=[math.inf] * len(names),
                   effort=[0.0] * len(names)),
    ]
    return variants[k % len(variants)]


def _garbage_wheels(k, field):
    variants = [
        dict(name=list(WHEELS), values=[math.nan] * 6),
        dict(name=list(WHEELS[:4]), values=[0.1] * 4),
        dict(name=list(WHEELS[:5]) + ['spare'], values=[0.1] * 6),
        dict(name=list(WHEELS), values=[0.1] * 3),
        dict(name=list(WHEELS), values=[1e12] * 6),
    ]
    v = variants[k % len(variants)]
    msg = JointState(name=v['name'])
    for f in ('position', 'velocity', 'effort'):
        setattr(msg, f, v['values'] if f == field or field == 'all' else [0.0] * len(v['name']))
    return msg


def test_garbage_on_every_input_leaves_every_node_up_and_every_output_finite(processes, ros):
    stack = Stack(processes, ros)
    outs = {t: ros.record(t, m) for t, m in OUTPUTS.items()}
    stack.drive(3.0)
    pubs = {t: ros.publisher(t, m) for t, m in (
        ('joint_states', JointState), ('imu', Imu), ('contact_angles', JointState),
        ('wheel_setpoints', JointState), ('wheel_torque_feedforward', JointState),
        ('wheel_torque_cmd', JointState), ('steering_cmd', JointState))}
    cmd = ros.publisher('cmd_vel', TwistStamped)
    bad_cmds = [(math.nan, 0.0), (0.0, math.inf), (1e6, 0.0), (-1e6, 1e6), (0.1, math.nan)]
    end = time.monotonic() + 4.0
    k = 0
    while time.monotonic() < end:
        for _ in range(20):    # cmd_vel at ~2 kHz: 20 per 10 ms
            c = TwistStamped()
            v, w = bad_cmds[k % len(bad_cmds)] if k % 2 else (0.1, 0.0)
            c.twist.linear.x, c.twist.angular.z = v, w
            cmd.publish(c)
            k += 1
        if k % 40 == 0:
            pubs['joint_states'].publish(_garbage_joint_states(k // 40))
            imu = Imu()
            imu.orientation.w = math.nan
            imu.linear_acceleration.z = math.inf
            pubs['imu'].publish(imu)
            pubs['contact_angles'].publish(_garbage_wheels(k // 40, 'all'))
            pubs['wheel_setpoints'].publish(_garbage_wheels(k // 40, 'velocity'))
            pubs['wheel_torque_feedforward'].publish(_garbage_wheels(k // 40, 'effort'))
            pubs['wheel_torque_cmd'].publish(_garbage_wheels(k // 40, 'effort'))
            pubs['steering_cmd'].publish(_garbage_wheels(k // 40, 'position'))
        ros.spin_for(0.01)
    stack.drive(2.0)
    assert sorted(stack.alive()) == sorted(NODES), processes.logs()
    for topic, rec in outs.items():
        # The garbage above was published unstamped on some of these topics, and this process
        # hears its own publications: keep what the nodes published (stamped with data time).
        mine = [m for m in rec.messages if stamp(m) > 0.0]
        assert len(mine) > 0, f'no {topic} at all'
        for msg in mine:
            values = numbers(msg)
            assert np.all(np.isfinite(values)), f'non-finite value on {topic}'
    rejected = {name: {k: v for k, v in vals.items() if k.startswith('rejected.')}
                for name, (_, _, vals) in stack.diag.items()}
    assert rejected['plant'], 'plant did not report rejecting garbage commands'
    for node in ('kinematics', 'contact_angle_estimator', 'traction_controller',
                 'torque_optimizer'):
        assert rejected.get(node), f'{node} reported no rejected input: {stack.diag.get(node)}'


def numbers(msg) -> np.ndarray:
    """Every number a JointState, Odometry or TwistWithCovarianceStamped carries, flattened (the
    finiteness checks)."""
    if isinstance(msg, TwistWithCovarianceStamped):
        t = msg.twist.twist
        return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y,
                         t.angular.z, *msg.twist.covariance])
    if isinstance(msg, Odometry):
        p, o, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        return np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w, t.linear.x, t.linear.y,
                         t.linear.z, t.angular.x, t.angular.y, t.angular.z,
                         *msg.pose.covariance, *msg.twist.covariance])
    return np.concatenate([np.asarray(msg.position, float), np.asarray(msg.velocity, float),
                           np.asarray(msg.effort, float)])


def test_a_live_parameter_change_changes_the_loop_and_a_bad_one_is_refused(processes, ros):
    """speed_pi on a 15 degree slope: the climb needs about 0.32 N m per wheel (m g sin 15 deg
    r / 6). A torque limit of 0.15 N m set live (what ``ros2 param set`` does) takes effect at
    once: the rover can no longer hold the slope and rolls back down. Setting 3 N m back before
    it reaches the flat, it climbs at the commanded speed again. An out-of-range value is
    refused with the reason and the old value kept.

    (The limited window is the first second: left longer, the rover rolls back onto the flat,
    where 0.15 N m drives it at the commanded speed again. speed_ki is not used for this: the
    speed integral is kept in torque units, so setting the gain to 0 freezes the integral torque
    where it is, which is bumpless by design and holds the speed on a constant slope.)

    Every window is in the plant's time (its ground truth stamps), with generous wall deadlines:
    on a loaded machine the plant can fall behind the wall clock, and a window of wall time then
    holds less of the run than it says."""
    stack = Stack(processes, ros, course='flat:0.3,slope:15:6')
    assert ros.set_parameters('traction_controller', mode='speed_pi',
                              use_feedforward=False)['mode'].successful
    _drive_sim(stack, 8.0)
    before = _mean_speed(stack, 2.0)
    res = ros.set_parameters('traction_controller', speed_ki=-1.0)['speed_ki']
    assert not res.successful and res.reason
    assert ros.get_parameters('traction_controller', 'speed_ki')['speed_ki'] > 0
    z_high = stack.truth.last.pose.pose.position.z
    assert ros.set_parameters('traction_controller', torque_limit=0.15)['torque_limit'].successful
    limited = _mean_speed(stack, 1.0)
    z_low = stack.truth.last.pose.pose.position.z
    assert ros.set_parameters('traction_controller', torque_limit=3.0)['torque_limit'].successful
    _drive_sim(stack, 3.0)
    restored = _mean_speed(stack, 2.0)
    z_end = stack.truth.last.pose.pose.position.z
    assert before == pytest.approx(0.1, abs=0.015)
    assert limited < 0.0, (before, limited)               # rolls back down the slope
    assert z_low < z_high - 0.02, (z_high, z_low)
    assert restored == pytest.approx(0.1, abs=0.015), (before, limited, restored)
    assert z_end > z_low + 0.05, (z_low, z_end)            # and climbs again, on the slope


def _drive_sim(stack, seconds):
    """Drive until the plant's ground truth has advanced ``seconds`` of its time; returns the
    ground truth of that window (wall deadline: 10 times as long, at least 30 s)."""
    t0 = stamp(stack.truth.last)
    deadline = time.monotonic() + max(30.0, 10.0 * seconds)
    while stamp(stack.truth.last) < t0 + seconds - 1e-9:
        assert time.monotonic() < deadline, f'the plant did not run {seconds} s in time'
        stack.drive(0.05)
    return [m for m in stack.truth.messages if t0 < stamp(m) <= t0 + seconds + 1e-9]


def _mean_speed(stack, seconds):
    """Mean forward speed over the next ``seconds`` of the plant's time (every state)."""
    window = _drive_sim(stack, seconds)
    return float(np.mean([m.twist.twist.linear.x for m in window]))
