"""The contact_angle_estimator node over ROS, launch-free.

Hand-made inputs (joint_states and imu of an exact synthetic track, published from this
process, wall time) test the node alone: its output is the pure estimator's, message for
message; bad input gives reasons and defined output; parameters are ranged and live. With
the plant node (sim time) on a 20 degree slope it follows the ground truth.
"""

import bisect
import importlib
import math
from pathlib import Path
import sys

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header

from rover_control.estimation.contact_angles import ContactAngleEstimator, EstimatorConfig
from rover_control.model.description import load_rover
from rover_control.ros.wheel_msgs import wheel_array
from rover_sim.plant_node import sim_time_msg

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

# the exact synthetic tracks of the pure tests
sys.path.insert(0, str(Path(__file__).parent))
_tracks = importlib.import_module('test_contact_angles')
imu_of, SineProfile, Track = _tracks.imu_of, _tracks.SineProfile, _tracks.Track
track_samples = _tracks.track_samples

MODEL = load_rover('rocker_bogie_6w')
WHEELS = MODEL.wheel_names
JOINTS = list(MODEL.movable_joints)
NODE = 'contact_angle_estimator'


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def status(diag):
    for msg in reversed(diag.messages):
        for s in msg.status:
            if s.name == NODE:
                return s, {kv.key: kv.value for kv in s.values}
    return None, {}


def level(s) -> int:
    return s.level[0] if isinstance(s.level, bytes) else int(s.level)


def set_params(ros, **values):
    """ros2 param set, retried once: on a loaded machine the first reply of a fresh service
    can be lost while discovery completes (setting a parameter twice is harmless)."""
    try:
        return ros.set_parameters(NODE, timeout=10.0, **values)
    except TimeoutError:
        return ros.set_parameters(NODE, timeout=10.0, **values)


def start(processes, params_dir, **params):
    params.setdefault('use_sim_time', False)
    return processes.start_node(NODE, params_files=[params_dir / f'{NODE}.yaml'], params=params)


@pytest.fixture(scope='module')
def samples():
    """1 s of a rover rolling over a sinusoidal profile (exact kinematics), every 2.5 mm."""
    return track_samples(Track(SineProfile(0.02, 0.5)), np.arange(0.0, 0.2, 0.0025))


class Feeder:
    """Publishes imu then joint_states, both stamped with the sample's data time; with
    ``out`` (the contact_angles recorder) it waits for each answer before the next sample,
    so a slow (loaded) node never drops one."""

    def __init__(self, ros, out=None):
        self.ros = ros
        self.out = out
        self.js = ros.publisher('joint_states', JointState)
        self.imu = ros.publisher('imu', Imu)
        assert ros.wait_for(lambda: self.js.get_subscription_count() > 0
                            and self.imu.get_subscription_count() > 0, 10.0)
        ros.spin_for(0.5)    # discovery completes on both sides

    def send(self, t, names, position, velocity, quat, omega, imu=True):
        head = Header(stamp=sim_time_msg(t))
        if imu:
            msg = Imu(header=head)
            msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = quat
            msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = omega
            self.imu.publish(msg)
            self.ros.spin_for(0.003)
        n = len(self.out) if self.out is not None else 0
        self.js.publish(JointState(header=head, name=list(names), position=list(position),
                                   velocity=list(velocity), effort=[0.0] * len(names)))
        if self.out is not None:
            assert self.ros.wait_for(lambda: len(self.out) > n, 10.0), 'no answer'
        else:
            self.ros.spin_for(0.01)

    def prime(self, s):
        """Send the first sample until it is answered: a fresh subscription may miss the
        first messages while discovery completes on its side. Repeats of a stamp are
        rejected as already processed, so the estimator's state is as if it came once."""
        out, self.out = self.out, None
        try:
            for _ in range(30):
                n = len(out)
                t = self.sample(s)
                if self.ros.wait_for(lambda: len(out) > n, 1.0):
                    return t
            raise AssertionError('the node never answered')
        finally:
            self.out = out

    def sample(self, s, t_offset=0.0, **kw):
        t, q, rates, theta, theta_dot, _ = s
        quat, omega = imu_of(theta, theta_dot)
        self.send(t + t_offset, JOINTS, [q[n] for n in JOINTS], [rates[n] for n in JOINTS],
                  quat, omega, **kw)
        return t + t_offset


def test_output_is_the_pure_estimators_message_for_message(processes, ros, params_dir,
                                                           samples):
    start(processes, params_dir)
    out = ros.record('contact_angles', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for_node(NODE, 30.0), processes.logs()
    feed = Feeder(ros, out)
    sent = [feed.prime(samples[0])] + [feed.sample(s) for s in samples[1:]]
    assert ros.wait_for(lambda: len(out) >= len(samples), 10.0), processes.logs()
    # the same inputs through the pure estimator in this process
    ref = ContactAngleEstimator(MODEL, EstimatorConfig())
    expected = {}
    for t, q, rates, theta, theta_dot, _ in samples:
        quat, omega = imu_of(theta, theta_dot)
        expected[round(t, 6)] = ref.update(t, JOINTS, [q[n] for n in JOINTS],
                                           [rates[n] for n in JOINTS], quat, omega)
    first = {}                 # the first answer per stamp (priming may repeat sample 0)
    for m in out.messages:
        first.setdefault(round(stamp(m), 6), m)
    assert list(first) == [round(t, 6) for t in sent]
    for key, m in first.items():
        e = expected[key]
        assert list(m.name) == list(WHEELS)
        assert np.allclose(m.position, e.filter_angle, atol=1e-12)
        assert np.allclose(m.velocity, e.filter_observed.astype(float))
        assert np.allclose(m.effort, e.filter_sigma, atol=1e-12)
    assert np.mean([np.mean(m.velocity) for m in out.messages[-20:]]) >= 0.8  # observed
    truth = samples[-1][-1]
    assert np.degrees(np.max(np.abs(np.array(out.last.position) - truth))) < 2.0
    # a status published after the samples were processed (the node's first one, at start-up,
    # carries no values yet; the status goes out at 1 Hz)
    assert ros.wait_for(lambda: 'estimator' in status(diag)[1], 3.0)
    st, values = status(diag)
    assert level(st) == 0 and values['estimator'] == 'filter' and values['status'] == 'ok'


def test_bad_input_is_reported_and_the_output_stays_defined(processes, ros, params_dir,
                                                            samples):
    start(processes, params_dir)
    out = ros.record('contact_angles', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for_node(NODE, 30.0), processes.logs()
    feed = Feeder(ros, out)
    t = feed.prime(samples[0])
    for s in samples[1:30]:
        t = feed.sample(s)
    assert ros.wait_for(lambda: len(out) >= 30, 10.0), processes.logs()
    good = np.array(out.last.position)
    _, q, rates, theta, theta_dot, _ = samples[30]
    quat, omega = imu_of(theta, theta_dot)
    pos, vel = [q[n] for n in JOINTS], [rates[n] for n in JOINTS]
    nan_vel = list(vel)
    nan_vel[0] = math.nan
    cases = [
        ('lacks joints', dict(names=JOINTS[2:], position=pos[2:], velocity=vel[2:])),
        ('not finite', dict(velocity=nan_vel)),
        ('already processed', dict(t=t)),                 # the same stamp again
    ]
    for i, (reason, change) in enumerate(cases):
        n = len(out)
        args = dict(t=t + 0.05 * (i + 1), names=JOINTS, position=pos, velocity=vel,
                    quat=quat, omega=omega)
        args.update(change)
        feed.send(**args)
        assert ros.wait_for(lambda: len(out) > n, 5.0), reason
        m = out.last
        assert list(m.name) == list(WHEELS) and np.all(np.isfinite(m.position))
        assert np.allclose(m.position, good) and not any(m.velocity), reason
        assert ros.wait_for(lambda: reason in (status(diag)[1].get('last_rejection', '')),
                            3.0), (reason, status(diag))
    # an imu with NaN is refused (kept out), the next joint_states uses the last good one
    feed.send(t + 0.3, JOINTS, pos, vel, [math.nan, 0, 0, 1], omega)
    assert ros.wait_for(lambda: 'imu' in status(diag)[1].get('last_rejection', ''), 3.0)
    # wheels standing still: carried, unobserved, 'stationary' (not an error)
    n = len(out)
    feed.send(t + 0.35, JOINTS, pos, [0.0] * len(JOINTS), quat, [0.0, 0.0, 0.0])
    assert ros.wait_for(lambda: len(out) > n, 5.0)
    assert not any(out.last.velocity) and np.all(np.isfinite(out.last.position))
    assert ros.wait_for(lambda: status(diag)[1].get('status') == 'stationary', 3.0)
    # time going backwards: reported, the estimator restarts; then it works again
    n = len(out)
    feed.send(t - 1.0, JOINTS, pos, vel, quat, omega)
    assert ros.wait_for(lambda: 'backwards' in status(diag)[1].get('last_rejection', ''), 3.0)
    for s in samples[:20]:
        feed.sample(s, t_offset=10.0)
    assert ros.wait_for(lambda: len(out) >= n + 21, 5.0)
    assert status(diag)[1]['status'] == 'ok'
    assert all(np.all(np.isfinite(m.position)) and np.all(np.isfinite(m.effort))
               for m in out.messages)


def test_parameters_are_ranged_and_live(processes, ros, params_dir, samples):
    start(processes, params_dir)
    out = ros.record('contact_angles', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for_node(NODE, 30.0), processes.logs()
    ros.spin_for(1.0)    # let the parameter services' discovery settle
    res = set_params(ros, estimator='kalman')['estimator']
    assert not res.successful and 'not one of' in res.reason
    res = set_params(ros, gate_probability=1.5)['gate_probability']
    assert not res.successful
    res = set_params(ros, observed_sigma=-1.0)['observed_sigma']
    assert not res.successful
    assert ros.get_parameters(NODE, 'estimator', 'gate_probability', 'observed_sigma',
                              timeout=10.0) == {
        'estimator': 'filter', 'gate_probability': 0.999,
        'observed_sigma': pytest.approx(math.radians(3.0), abs=1e-4)}
    # live: switch to the closed form; the published values are then the closed form's
    assert set_params(ros, estimator='closed_form')['estimator'].successful
    feed = Feeder(ros, out)
    feed.prime(samples[0])
    for s in samples[1:40]:
        feed.sample(s)
    assert ros.wait_for(lambda: len(out) >= 40, 10.0), processes.logs()
    ref = ContactAngleEstimator(MODEL, EstimatorConfig())
    for t, q, rates, theta, theta_dot, _ in samples[:40]:
        quat, omega = imu_of(theta, theta_dot)
        e = ref.update(t, JOINTS, [q[n] for n in JOINTS], [rates[n] for n in JOINTS], quat,
                       omega)
    assert np.allclose(out.last.position, e.closed_form_angle, atol=1e-12)
    assert np.allclose(out.last.velocity, e.closed_form_observed.astype(float))
    assert ros.wait_for(lambda: status(diag)[1].get('estimator') == 'closed_form', 3.0)


def test_with_the_plant_on_a_20_degree_slope(processes, ros, params_dir):
    """Plant node (sim time, real-time pacing) on a 20 deg slope, driven up at about
    0.05 m/s by a speed loop in this test; the estimator sees only joint_states and imu."""
    processes.start_node('plant', params_files=[params_dir / 'plant.yaml'],
                         params={'terrain': 'slope', 'terrain_feature_x': 0.0,
                                 'terrain_slope_deg': 20.0, 'start_x': 1.5})
    start(processes, params_dir, use_sim_time=True)
    # deep queues: this client must not drop a joint_states the stamp check below needs (the
    # plant runs SCHED_FIFO and this process may be the last to get a core)
    out = ros.record('contact_angles', JointState, depth=2000)
    js = ros.record('joint_states', JointState, depth=2000)
    truth = ros.record('ground_truth/contacts', JointState, depth=2000)
    cmd = ros.publisher('wheel_torque_cmd', JointState)
    assert ros.wait_for_node(NODE, 30.0) and ros.wait_for_node('plant', 30.0), processes.logs()
    wheel_idx = None
    integral = np.zeros(6)
    seen = 0
    first = []              # stamp of the first output with an estimate
    driven_from = None      # stamp of the first joint_states this speed loop answered

    def drive():
        nonlocal wheel_idx, integral, seen, driven_from
        if len(js) > seen:
            seen = len(js)
            m = js.last
            if wheel_idx is None:
                wheel_idx = [list(m.name).index(w.joint) for w in MODEL.wheels]
                driven_from = stamp(m)
            err = 0.05 / MODEL.wheel_radius - np.array(m.velocity)[wheel_idx]
            integral = np.clip(integral + 0.5 * err * 0.01, -3.0, 3.0)
            cmd.publish(wheel_array(WHEELS, m.header.stamp,
                                    effort=np.clip(0.1 * err + integral, -3.0, 3.0)))
        if not first:
            first.extend(stamp(m) for m in out.messages if any(m.position))
        return (bool(first) and driven_from is not None
                and stamp(out.last) > max(first[0], driven_from) + 5.0)

    assert ros.wait_for(drive, 60.0), processes.logs()
    # every output carries a joint_states stamp (from when this test's recorder was matched:
    # the estimator may discover the plant first). Under load this process can also miss a
    # state the estimator got (one CI run: over UDP a lost datagram is repaired only while
    # the plant's 10-deep history still holds it; a 0.4 s stall of this process's thread
    # alone loses nothing, tried): an output stamp this recorder lacks must then lie inside a
    # gap of its recording, on the plant's period grid.
    stamps = {round(stamp(m), 6) for m in js.messages}
    ordered = sorted(stamps)
    period = float(np.median(np.diff(ordered)))
    recorded = [m for m in out.messages if stamp(m) >= ordered[0] - 1e-9]
    assert len(recorded) > 300
    unmatched = [round(stamp(m), 6) for m in recorded if round(stamp(m), 6) not in stamps]
    for t in unmatched:
        k = bisect.bisect(ordered, t)
        assert 0 < k < len(ordered), f'output stamp {t} outside the recording'
        before, after = ordered[k - 1], ordered[k]
        assert after - before > 1.5 * period, (f'output stamp {t} is no joint_states stamp '
                                               f'(recorded {before} and {after})')
        steps = (t - before) / period
        assert abs(steps - round(steps)) < 1e-3, f'output stamp {t} is off the period grid'
    assert len(unmatched) <= 0.02 * len(recorded), f'{len(unmatched)} outputs unmatched'
    assert all(np.all(np.isfinite(m.position)) for m in out.messages)
    # the speed loop has engaged: 2 s after both the first estimate and the first torque
    # command (the estimator may discover the plant before this test does: until then the
    # rover rolls down the slope unbraked, and the speed loop's catch is a transient)
    t0 = max(min(stamp(m) for m in out.messages if any(m.position)), driven_from)
    late = [m for m in out.messages if stamp(m) > t0 + 2.0]
    angles = np.array([m.position for m in late])
    observed = np.array([m.velocity for m in late])
    err = np.degrees(np.abs(angles - math.radians(20.0)))
    assert np.sqrt(np.mean(err ** 2)) < 0.5 and err.max() < 1.0     # the issue: within 1 deg
    assert observed.mean() > 0.5
    gt = np.array([m.position for m in truth.messages if stamp(m) > t0 + 2.0])
    assert np.degrees(np.abs(gt - math.radians(20.0))).max() < 0.5   # the truth agrees
