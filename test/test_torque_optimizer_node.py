"""The torque_optimizer node over ROS, launch-free: topics, stamps, units, rate, parameters, bad
input, and its normal forces against the plant's ground truth.

Hand-made inputs (joint_states, imu, contact_angles published from this process, wall time)
test the node alone; the last test runs it next to the plant node (sim time).
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Header

from rover_control.model.description import load_rover
from rover_control.ros.wheel_msgs import wheel_array
from rover_sim.plant_node import sim_time_msg

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

MODEL = load_rover('rocker_bogie_6w')
WHEELS = MODEL.wheel_names
WEIGHT = MODEL.total_mass * 9.81


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def status(diag):
    for msg in reversed(diag.messages):
        for s in msg.status:
            if s.name == 'torque_optimizer':
                return s, {kv.key: kv.value for kv in s.values}
    return None, {}


def wait_status(ros, diag, predicate, timeout=10.0):
    """Wait until the node's latest diagnostics status satisfies ``predicate(values)``;
    diagnostics come at 1 Hz (or at once on a level change), so a check right after feeding
    may find none yet, or one from before the inputs. Returns (status, values)."""
    ros.wait_for(lambda: status(diag)[0] is not None and predicate(status(diag)[1]), timeout)
    return status(diag)


def cycled(values) -> bool:
    """The status reports at least one optimisation."""
    return int(values.get('cycles', 0)) >= 1


def level(s) -> int:
    """DiagnosticStatus.level as an int (rclpy gives a one-byte bytes)."""
    return s.level[0] if isinstance(s.level, bytes) else int(s.level)


def start(processes, params_dir, **params):
    params.setdefault('use_sim_time', False)
    return processes.start_node('torque_optimizer',
                                params_files=[params_dir / 'torque_optimizer.yaml'],
                                params=params)


class Feeder:
    """Publishes what the plant and the estimator would: joint_states, imu (a body pitched
    nose up by ``pitch`` at rest) and optionally contact_angles, all with data time t."""

    def __init__(self, ros, pitch):
        self.ros = ros
        self.pitch = pitch
        self.js = ros.publisher('joint_states', JointState)
        self.imu = ros.publisher('imu', Imu)
        self.ca = ros.publisher('contact_angles', JointState)
        self.t = 0.0

    def step(self, joints=None, contact_angles=None, observed=None, dt=0.01):
        self.t += dt
        head = Header(stamp=sim_time_msg(self.t))
        imu = Imu(header=head)
        imu.orientation.y, imu.orientation.w = math.sin(-self.pitch / 2), math.cos(self.pitch / 2)
        imu.linear_acceleration.x = 9.81 * math.sin(self.pitch)
        imu.linear_acceleration.z = 9.81 * math.cos(self.pitch)
        self.imu.publish(imu)
        if contact_angles is not None:
            seen = np.ones(6) if observed is None else observed
            self.ca.publish(wheel_array(WHEELS, head.stamp, position=contact_angles,
                                        velocity=seen, effort=[0.01] * 6))
        joints = joints or {}
        names = list(MODEL.movable_joints)
        self.js.publish(JointState(header=head, name=names,
                                   position=[float(joints.get(n, 0.0)) for n in names],
                                   velocity=[0.0] * len(names), effort=[0.0] * len(names)))
        self.ros.spin_for(0.01)

    def until(self, predicate, timeout=60.0, **step):
        """Feed (``step`` arguments) until ``predicate()`` holds: the node's subscriptions may
        match this process's publishers late on a loaded machine, and what went out before
        is lost. False after ``timeout`` s of wall time."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.step(**step)
        return True


def test_feedforward_on_a_slope(processes, ros, params_dir):
    """A body at rest pitched 20 degrees, no contact_angles: the ground is taken parallel to
    the body, the least friction is tan(20 deg), the loads follow the slope."""
    start(processes, params_dir)
    ff = ros.record('wheel_torque_feedforward', JointState)
    req = ros.record('required_friction', Float64)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for_node('torque_optimizer', 30.0), processes.logs()
    feed = Feeder(ros, math.radians(20.0))
    assert feed.until(lambda: len(ff) >= 20 and len(req) >= 20), processes.logs()
    msg = ff.last
    assert list(msg.name) == list(WHEELS)
    sent = {round(0.01 * k, 6) for k in range(1, round(feed.t / 0.01) + 1)}
    assert all(round(stamp(m), 6) in sent for m in ff.messages)       # joint_states stamps
    normal, used, torque = (np.array(msg.position), np.array(msg.velocity),
                            np.array(msg.effort))
    assert normal.sum() == pytest.approx(WEIGHT * math.cos(math.radians(20.0)), rel=1e-3)
    assert normal[2] > normal[1] > normal[0]             # the rear wheels carry the slope
    assert np.allclose(used, math.tan(math.radians(20.0)), atol=1e-3)
    # the tractions r T balance the weight along the slope
    assert torque.sum() / MODEL.wheel_radius == pytest.approx(
        WEIGHT * math.sin(math.radians(20.0)), rel=1e-3)
    assert req.last.data == pytest.approx(math.tan(math.radians(20.0)), abs=1e-3)
    s, values = wait_status(ros, diag, cycled)
    assert s is not None, processes.logs()
    assert level(s) == 0 and values['status'] == 'optimal'
    assert values['solver_status'] == 'solved' and int(values['osqp_iterations']) > 0
    assert float(values['osqp_solve_time_ms']) > 0
    assert 'parallel to the body' in values['contact_angles']


def test_contact_angles_rate_and_live_parameters(processes, ros, params_dir):
    start(processes, params_dir, rate=20.0)
    ff = ros.record('wheel_torque_feedforward', JointState)
    req = ros.record('required_friction', Float64)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for_node('torque_optimizer', 30.0), processes.logs()
    feed = Feeder(ros, 0.0)
    # level body, but every wheel's contact observed on a 15 degree incline
    angles = [math.radians(15.0)] * 6
    for _ in range(100):                         # 1 s of data at 100 Hz
        feed.step(contact_angles=angles)
    assert feed.until(lambda: len(ff) >= 15, contact_angles=angles), processes.logs()
    times = [stamp(m) for m in ff.messages]
    assert np.min(np.diff(times)) >= 0.05 - 1e-6              # at most 20 Hz of data time
    assert len(ff) <= feed.t / 0.05 + 1          # of the data fed; the first may be lost
    assert req.last.data == pytest.approx(math.tan(math.radians(15.0)), abs=1e-3)
    _, values = wait_status(ros, diag, cycled)
    assert '6/6 observed' in values.get('contact_angles', ''), processes.logs()

    # too little friction: a warning, the least-slipping distribution, still finite
    assert ros.set_parameters('torque_optimizer', friction=0.2)['friction'].successful
    assert feed.until(lambda: status(diag)[1].get('status') == 'friction_limited',
                      contact_angles=angles)
    s, values = status(diag)
    assert level(s) == 1 and values['broken'] == 'friction'
    assert np.all(np.isfinite(ff.last.effort))

    # refused with a reason, old value kept
    res = ros.set_parameters('torque_optimizer', objective='fastest')['objective']
    assert not res.successful and 'not one of' in res.reason
    res = ros.set_parameters('torque_optimizer', torque_max=5.0)['torque_max']   # motor: 3
    assert not res.successful and 'out of range' in res.reason and 'Max: 3.0' in res.reason
    res = ros.set_parameters('torque_optimizer', friction_facets=6)['friction_facets']
    assert not res.successful and 'multiple of 4' in res.reason
    res = ros.set_parameters('torque_optimizer', rate=0.0)['rate']
    assert not res.successful
    got = ros.get_parameters('torque_optimizer', 'objective', 'torque_max', 'friction_facets')
    assert got == {'objective': 'min_friction_ratio', 'torque_max': 3.0, 'friction_facets': 8}

    # objective and polygon live
    assert all(r.successful for r in ros.set_parameters(
        'torque_optimizer', objective='min_power', friction=0.8, friction_facets=16).values())
    assert feed.until(lambda: status(diag)[1].get('objective') == 'min_power',
                      contact_angles=angles)
    assert status(diag)[1]['status'] == 'optimal'


def test_bad_input_is_rejected_and_nothing_wrong_is_published(processes, ros, params_dir):
    start(processes, params_dir)
    ff = ros.record('wheel_torque_feedforward', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for_node('torque_optimizer', 30.0), processes.logs()
    feed = Feeder(ros, 0.0)
    bad_ca = JointState(name=list(WHEELS[:5]), position=[0.0] * 5, velocity=[1.0] * 5)

    def rejected():
        values = status(diag)[1]
        return (int(values.get('rejected.joint_states', 0)) >= 5
                and int(values.get('rejected.contact_angles', 0)) >= 5)

    for _ in range(300):                      # until a periodic diagnostics shows them all
        feed.step(joints={'left_bogie_joint': math.nan})
        feed.ca.publish(bad_ca)
        if rejected():
            break
    assert rejected(), processes.logs()
    assert len(ff) == 0
    s, values = status(diag)
    assert level(s) == 2 and 'not finite' in s.message
    for _ in range(10):                       # good input again: output resumes
        feed.step()
    assert ros.wait_for(lambda: len(ff) >= 3, 5.0)
    assert all(np.all(np.isfinite(m.effort + m.position + m.velocity)) for m in ff.messages)


def test_normal_forces_match_the_plant_on_a_slope(processes, ros, params_dir):
    """Next to the plant (sim time, sensor noise on): the rover braked on a 20 degree slope.
    No contact-angle estimator runs, so the node assumes the ground parallel to the body,
    which on a uniform slope is right."""
    processes.start_node('plant', params_files=[params_dir / 'plant.yaml'],
                         params={'terrain': 'slope', 'terrain_feature_x': 0.0,
                                 'terrain_slope_deg': 20.0, 'start_x': 1.0})
    start(processes, params_dir, use_sim_time=True)
    ff = ros.record('wheel_torque_feedforward', JointState)
    truth = ros.record('ground_truth/contacts', JointState)
    req = ros.record('required_friction', Float64)

    def pairs():
        # feedforward with the truth of the same stamp (the truth recorder may be matched
        # later than the feedforward one: wait until it has caught up)
        by_stamp = {stamp(m): np.array(m.effort) for m in truth.messages}
        return [(np.array(m.position), by_stamp[stamp(m)]) for m in ff.messages[-20:]
                if stamp(m) in by_stamp]
    assert ros.wait_for(lambda: len(ff) >= 40 and len(pairs()) >= 10, 60.0), \
        processes.logs()
    for predicted, actual in pairs():
        assert np.max(np.abs(predicted - actual)) < 0.1 * WEIGHT
    assert np.median([m.data for m in req.messages[-20:]]) == pytest.approx(
        math.tan(math.radians(20.0)), abs=0.02)
