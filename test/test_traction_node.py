"""The traction_controller node over ROS, launch-free: topics, stamps, stale input, parameters,
bad input; and next to the plant node on a slope, lq against speed_pi.

Hand-made inputs (joint_states, imu, wheel_setpoints published from this process, wall time)
test the node alone; the slope test runs it with the plant node (sim time, lock-step).
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header

from rover_control.control.traction import quaternion_matrix, slip_ratio, WheelGeometry
from rover_control.model.description import load_rover
from rover_control.ros.wheel_msgs import wheel_array
from rover_sim.plant_node import sim_time_msg

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

MODEL = load_rover('rocker_bogie_6w')
WHEELS = MODEL.wheel_names
R = MODEL.wheel_radius
SPEED = 0.055


def is_brake_request(msg):
    """The plant's brake request: no effort, velocity 0 for every wheel."""
    return (list(msg.name) == list(WHEELS) and len(msg.effort) == 0
            and len(msg.velocity) == 6 and np.all(np.array(msg.velocity) == 0.0))


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def status(diag):
    for msg in reversed(diag.messages):
        for s in msg.status:
            if s.name == 'traction_controller':
                return s, {kv.key: kv.value for kv in s.values}
    return None, {}


def level(s) -> int:
    return s.level[0] if isinstance(s.level, bytes) else int(s.level)


def start(processes, params_dir, **params):
    params.setdefault('use_sim_time', False)
    return processes.start_node('traction_controller',
                                params_files=[params_dir / 'traction_controller.yaml'],
                                params=params)


class Feeder:
    """Publishes what the plant and the kinematics node would, for a rover on flat ground that
    starts from rest and follows its set-points up to ``SPEED`` in 1 s without slip:
    joint_states, imu, wheel_setpoints, all stamped with data time t."""

    def __init__(self, ros):
        self.ros = ros
        self.js = ros.publisher('joint_states', JointState)
        self.imu = ros.publisher('imu', Imu)
        self.sp = ros.publisher('wheel_setpoints', JointState)
        self.t = 0.0
        self.sent = []
        pubs = (self.js, self.imu, self.sp)
        assert ros.wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs), 10.0)

    def step(self, setpoints=True, setpoint_values=None, dt=0.01):
        self.t += dt
        speed = SPEED * min(self.t, 1.0)
        head = Header(stamp=sim_time_msg(self.t))
        imu = Imu(header=head)
        imu.orientation.w = 1.0
        imu.linear_acceleration.x = SPEED if self.t < 1.0 else 0.0
        imu.linear_acceleration.z = 9.81
        self.imu.publish(imu)
        if setpoints:
            # slightly above the wheels' speed, so a command carries a small torque
            values = [speed / R + 0.05] * 6 if setpoint_values is None else setpoint_values
            self.sp.publish(wheel_array(WHEELS, head.stamp, velocity=values))
        names = list(MODEL.movable_joints)
        wheel_joints = {w.joint for w in MODEL.wheels}
        rates = [speed / R if n in wheel_joints else 0.0 for n in names]
        self.js.publish(JointState(header=head, name=names, position=[0.0] * len(names),
                                   velocity=rates, effort=[0.0] * len(names)))
        self.sent.append(round(self.t, 6))
        self.ros.spin_for(0.01)


def test_torques_stamps_stale_inputs_and_parameters(processes, ros, params_dir):
    start(processes, params_dir)
    cmd = ros.record('wheel_torque_cmd', JointState)
    slip = ros.record('slip', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for_node('traction_controller', 30.0), processes.logs()
    # it subscribes to what it uses and nothing else (each subscription costs CPU per message):
    # no odom (compare_odom is off by default), no /clock (use_sim_time false in its config)
    inputs = {'/joint_states', '/wheel_setpoints', '/imu', '/contact_angles',
              '/wheel_torque_feedforward'}

    def subscribed():
        return {t for t, _ in ros.node.get_subscriber_names_and_types_by_node(
            'traction_controller', '/')}
    assert ros.wait_for(lambda: inputs <= subscribed(), 10.0), subscribed()
    assert subscribed() == inputs
    feed = Feeder(ros)
    for _ in range(150):
        feed.step()
    assert ros.wait_for(lambda: len(cmd) >= 100 and len(slip) >= 100, 10.0), processes.logs()
    msg = cmd.last
    assert list(msg.name) == list(WHEELS) and len(msg.effort) == 6
    assert all(round(stamp(m), 6) in feed.sent for m in cmd.messages)   # joint_states stamps
    assert all(np.all(np.isfinite(m.effort)) for m in cmd.messages)
    assert 0.0 < np.min(msg.effort) and np.max(msg.effort) < 0.2   # a little torque
    s = slip.last
    assert np.allclose(s.position, 0.0, atol=0.05)                 # slip ratio
    assert np.allclose(s.velocity, SPEED, atol=0.005)              # ground speed, m/s
    assert np.allclose(s.effort, SPEED, atol=1e-9)                 # r omega, m/s
    st, values = status(diag)
    assert values.get('commanding') == 'True' and values['mode'] == 'lq'
    assert (values['ground'], values['ground_law']) == ('rigid', 'coulomb')
    assert float(values['slip_setpoint']) == pytest.approx(0.2)        # rigid ground's S*

    # set-points go stale: one brake request, then silence; diagnostics say why
    for _ in range(20):                       # commanding again after the pause above
        feed.step()
    t_stale = feed.t                          # data time of the last set-point
    for _ in range(60):                       # 0.6 s of data time without wheel_setpoints
        feed.step(setpoints=False)
    ros.spin_for(0.3)
    timeout = 0.2                             # input_timeout in the config
    late = [m for m in cmd.messages if stamp(m) > t_stale + 0.05]
    brakes = [m for m in late if is_brake_request(m)]
    assert len(brakes) == 1 and late[-1] is brakes[0], [(stamp(m), m.effort) for m in late]
    assert stamp(brakes[0]) == pytest.approx(t_stale + timeout, abs=0.015)
    assert ros.wait_for(lambda: 'wheel_setpoints' in (status(diag)[0].message
                                                      if status(diag)[0] else ''), 5.0)
    st, values = status(diag)
    assert level(st) == 2 and 'stopped' in st.message and values['commanding'] == 'False'

    # back again: commands resume
    n_before = len(cmd)
    for _ in range(20):
        feed.step()
    assert ros.wait_for(lambda: len(cmd) - n_before >= 10, 5.0)

    # a NaN set-point is refused with a reason; nothing non-finite is ever sent
    for _ in range(30):
        feed.step(setpoint_values=[math.nan] * 6)
    ros.spin_for(1.2)
    assert int(status(diag)[1].get('rejected.wheel_setpoints', 0)) >= 10
    assert all(np.all(np.isfinite(m.effort)) for m in cmd.messages)

    # parameters: out of range (the range of torque_limit is the motor limit) refused with the
    # reason, old kept
    res = ros.set_parameters('traction_controller', torque_limit=5.0)['torque_limit']
    assert not res.successful and 'out of range' in res.reason and 'Max: 3.0' in res.reason
    res = ros.set_parameters('traction_controller', mode='fuzzy')['mode']
    assert not res.successful and 'not one of' in res.reason
    res = ros.set_parameters('traction_controller', slip_setpoint=0.95)['slip_setpoint']
    assert not res.successful
    assert ros.get_parameters('traction_controller', 'torque_limit', 'mode',
                              'slip_setpoint') == {'torque_limit': 3.0, 'mode': 'lq',
                                                   'slip_setpoint': 0.0}
    # live: a tighter torque limit is obeyed on the next ticks
    assert ros.set_parameters('traction_controller', torque_limit=0.01,
                              mode='speed_pi')['torque_limit'].successful
    n_before = len(cmd)
    for _ in range(30):
        feed.step(setpoint_values=[2.0 * SPEED / R] * 6)   # demands far more torque
    assert ros.wait_for(lambda: len(cmd) - n_before >= 20, 5.0)
    assert np.allclose(cmd.last.effort, 0.01)
    assert ros.wait_for(lambda: status(diag)[1].get('mode') == 'speed_pi', 5.0)


def _slope_run(processes, ros, params_dir, mode, until=10.0, window=(7.5, 10.0)):
    """A 45 degree slope 0.35 m ahead, friction 0.4, set-points 0.055 m/s: the front wheels
    climb onto it, and once the middle wheels reach its foot (about 7 s) the rover is stuck.
    Returns, over ``window`` (sim s): the true slip of the wheels in contact, computed from the
    plant's ground truth (base twist, contact angles) and joint_states; the node's slip
    estimates; the mean rim speed over the ground (|r omega - v|, m/s); the x progress (m)."""
    plant = processes.start_node('plant', name=f'plant_{mode}',
                                 params_files=[params_dir / 'plant.yaml'],
                                 params={'terrain': 'slope', 'terrain_feature_x': 0.35,
                                         'terrain_slope_deg': 45.0, 'friction': 0.4,
                                         'lockstep': True, 'real_time_factor': 0.0,
                                         'seed': 3})
    node = processes.start_node('traction_controller', name=f'traction_{mode}',
                                params_files=[params_dir / 'traction_controller.yaml'],
                                params={'use_sim_time': True, 'mode': mode,
                                        'input_timeout': 5.0})
    js = ros.record('joint_states', JointState)
    odom = ros.record('ground_truth/odom', Odometry)
    contacts = ros.record('ground_truth/contacts', JointState)
    slip = ros.record('slip', JointState)
    velocity = ros.record('body_velocity', TwistWithCovarianceStamped)
    sp = ros.publisher('wheel_setpoints', JointState)
    try:
        assert ros.wait_for_node('traction_controller', 30.0), processes.logs()
        assert ros.wait_for_node('plant', 30.0), processes.logs()

        def done():
            # constant set-points; input_timeout 5 s keeps them fresh at any sim speed
            sp.publish(wheel_array(WHEELS, sim_time_msg(0.0), velocity=[SPEED / R] * 6))
            return len(odom) > 0 and stamp(odom.last) >= until

        assert ros.wait_for(done, 180.0), processes.logs()
    finally:
        node.stop()
        plant.stop()
    geo = WheelGeometry(MODEL)
    joints = {round(stamp(m), 4): m for m in js.messages}
    touch = {round(stamp(m), 4): m for m in contacts.messages}
    s_true, excess = [], []
    for m in odom.messages:
        t = round(stamp(m), 4)
        if not window[0] <= t <= window[1] or t not in joints or t not in touch:
            continue
        j, c = joints[t], touch[t]
        q = dict(zip(j.name, j.position))
        qdot = dict(zip(j.name, j.velocity))
        o = m.pose.pose.orientation
        rot = quaternion_matrix([o.x, o.y, o.z, o.w])
        tw = m.twist.twist
        rows = geo.rows(q, qdot, rot, np.array(c.position))
        ground = rows.ground_speeds([tw.linear.x, tw.linear.y, tw.linear.z],
                                    [tw.angular.x, tw.angular.y, tw.angular.z])
        omega = np.array([qdot[w.joint] for w in MODEL.wheels])
        s = slip_ratio(R * omega, ground, 0.02)
        touching = np.array(c.velocity) > 0.5
        s_true.extend(s[touching].tolist())
        excess.extend(np.abs(R * omega - ground)[touching].tolist())
    est = [np.array(m.position) for m in slip.messages if window[0] <= stamp(m) <= window[1]]
    x = [m.pose.pose.position.x for m in odom.messages if window[0] <= stamp(m) <= window[1]]
    _check_body_velocity(velocity, odom, joints, window)
    return np.array(s_true), np.array(est), float(np.mean(excess)), float(x[-1] - x[0])


def _check_body_velocity(velocity, truth, joint_stamps, window):
    """body_velocity: base_link, stamped with states, and honest against the truth while the
    wheels roll on the flat (0.5-2.5 s) and while every wheel spins at the slope's foot
    (``window``: the filter rides the IMU alone, so its covariance grows)."""
    assert len(velocity) > 200
    assert {m.header.frame_id for m in velocity.messages} == {'base_link'}
    assert {round(stamp(m), 4) for m in velocity.messages} <= set(joint_stamps)
    true = {round(stamp(m), 4): m.twist.twist.linear for m in truth.messages}
    stats = {}
    for name, (a, b) in (('rolling', (0.5, 2.5)), ('spinning', window)):
        err, sigma = [], []
        for m in velocity.messages:
            t = round(stamp(m), 4)
            if a <= t <= b and t in true:
                lin, ref = m.twist.twist.linear, true[t]
                err.append(math.hypot(lin.x - ref.x, lin.y - ref.y))
                sigma.append(math.sqrt(max(m.twist.covariance[0], m.twist.covariance[7])))
        assert len(err) > 100, name
        stats[name] = (float(np.sqrt(np.mean(np.square(err)))), float(np.median(sigma)))
    print(f'body_velocity: rms error / median sigma (m/s): {stats}')
    for rms, sigma in stats.values():
        assert rms < 0.01                       # m/s
        assert rms < 3.0 * sigma * math.sqrt(2.0)   # x and y: the covariance is honest
    assert stats['spinning'][1] > 2.0 * stats['rolling'][1]


def test_on_a_slope_lq_holds_slip_where_speed_pi_spins(processes, ros, params_dir):
    """Same slope, friction, noise seed and set-points; the rover gets stuck at the foot of a 45
    degree slope with its middle wheels against it (no controller climbs it at mu 0.4). The
    speed PI spins the wheels up to the set-point (true slip 1, rim speed 0.055 m/s over the
    ground); lq holds its measured slip at S* = 0.2. At standstill the velocity filter rides
    the IMU alone (every wheel slips), so its estimate is good to a few mm/s and the true
    slip of the held wheels, guarded by the 0.02 m/s floor, is about twice S*; the wheels
    turn a sixth as fast over the ground as the baseline's."""
    s_pi, _, rim_pi, moved_pi = _slope_run(processes, ros, params_dir, 'speed_pi')
    s_lq, est_lq, rim_lq, moved_lq = _slope_run(processes, ros, params_dir, 'lq')
    assert len(s_pi) > 600 and len(s_lq) > 600
    mean_pi, mean_lq = np.mean(np.abs(s_pi)), np.mean(np.abs(s_lq))
    print(f'at the foot of the slope: true mean |slip| speed_pi {mean_pi:.3f}, lq {mean_lq:.3f}'
          f'; rim speed over ground {rim_pi:.4f}, {rim_lq:.4f} m/s; lq measured |slip| '
          f'{np.mean(np.abs(est_lq)):.3f}; progress {moved_pi:.4f}, {moved_lq:.4f} m')
    assert abs(moved_pi) < 0.01 and abs(moved_lq) < 0.01     # both stuck
    assert mean_pi > 0.9                                      # the baseline spins its wheels
    assert mean_lq < 0.6 * mean_pi, (mean_lq, mean_pi)
    assert rim_lq < 0.3 * rim_pi, (rim_lq, rim_pi)
    # what it measures it holds at S*
    assert np.all(np.isfinite(est_lq))
    assert np.mean(np.abs(est_lq)) == pytest.approx(0.2, abs=0.05)


@pytest.mark.parametrize('bad', ['names', 'nan'])
def test_bad_joint_states_stop_the_torques(processes, ros, params_dir, bad):
    start(processes, params_dir)
    cmd = ros.record('wheel_torque_cmd', JointState)
    diag = ros.record('diagnostics', DiagnosticArray)
    assert ros.wait_for_node('traction_controller', 30.0), processes.logs()
    feed = Feeder(ros)
    for _ in range(30):
        feed.step()
    assert ros.wait_for(lambda: len(cmd) >= 10, 10.0), processes.logs()
    names = list(MODEL.movable_joints)
    for _ in range(30):
        feed.t += 0.01
        head = Header(stamp=sim_time_msg(feed.t))
        if bad == 'names':
            msg = JointState(header=head, name=names[:-1], position=[0.0] * (len(names) - 1),
                             velocity=[0.0] * (len(names) - 1))
        else:
            msg = JointState(header=head, name=names, position=[0.0] * len(names),
                             velocity=[math.nan] * len(names))
        feed.js.publish(msg)
        feed.sp.publish(wheel_array(WHEELS, head.stamp, velocity=[SPEED / R] * 6))
        ros.spin_for(0.01)
    ros.spin_for(1.2)
    st, values = status(diag)
    assert level(st) == 2 and int(values.get('rejected.joint_states', 0)) >= 10
    assert 'stopped' in st.message
    assert all(np.all(np.isfinite(m.effort)) for m in cmd.messages)
    assert is_brake_request(cmd.last)
