"""rover_control.model.plausibility: the bounds derived from the vehicle file, the imu and stamp
checks (pure: no rclpy.init)."""

import math

import numpy as np
import pytest

from rover_control.model.plausibility import (ATTITUDE_NOISE, GRAVITY, ImuCheck, MARGIN,
                                              PhysicalBounds, quaternion_problem, RESTART_CONFIRM,
                                              STAMP_AHEAD, StampOrder, T_STOP, Timeline)

LEVEL = (0.0, 0.0, 0.0, 1.0)
REST = (0.0, 0.0, GRAVITY)


@pytest.fixture(scope='module')
def bounds(model):
    return PhysicalBounds.from_rover(model)


def test_bounds_follow_from_the_vehicle_file(model, bounds):
    """The closed forms of the module docstring, for the six-wheel rover: r 0.06 m, 15 rad/s,
    3 N m, base_link 0.20 m above the ground, the middle wheel 0.14 m from the rocker pivot,
    front and middle wheels 0.26 m apart."""
    assert bounds.fall_height == pytest.approx(0.20)
    assert bounds.lever == pytest.approx(0.14)
    assert bounds.wheel_distance == pytest.approx(0.26)
    speed = MARGIN * (0.06 * 15.0 + math.sqrt(2 * GRAVITY * 0.20))
    assert bounds.speed == pytest.approx(speed)
    assert bounds.wheel_rate == pytest.approx(MARGIN * 15.0)
    assert bounds.joint_rate == pytest.approx(speed / 0.14)
    assert bounds.angular_rate == pytest.approx(2 * speed / 0.26)
    assert bounds.specific_force == pytest.approx(GRAVITY + speed / T_STOP)
    assert bounds.acceleration == pytest.approx(6 * 3.0 / (model.total_mass * 0.06))
    assert bounds.torque == 3.0
    # every figure the docstring quotes
    assert (round(bounds.speed, 2), round(bounds.joint_rate, 1), round(bounds.angular_rate, 1),
            round(bounds.specific_force), round(bounds.acceleration, 1)) == (
        3.46, 24.7, 26.6, 356, 23.6)
    lo, hi, rate = bounds.joint_bounds(model)['left_bogie_joint']
    assert (lo, hi, rate) == pytest.approx((-1.0, 1.0, bounds.joint_rate))
    assert bounds.joint_bounds(model)['front_left_wheel_joint'] == (-math.inf, math.inf, 18.0)


def test_bounds_hold_what_the_plant_does(bounds):
    """Measured on the plant (in-process stack): driving the seed-002 course at 0.1 m/s the
    specific force reached 27.9 m/s^2, the gyro 0.69 rad/s, the passive joints 1.9 rad/s;
    at 0.5 m/s off a 0.2 m step 99 m/s^2, 4.8 rad/s; wheels at most 15.01 rad/s."""
    assert bounds.specific_force > 99.0 and bounds.angular_rate > 15.0
    assert bounds.wheel_rate > 15.01 and bounds.joint_rate > 15.01


@pytest.mark.parametrize('q, problem', [
    ((0.0, 0.0, 0.0, 1.0), None),
    ((0.0, 0.0, 0.7071068, 0.7071068), None),
    ((0.0, 0.0, 0.0, 1.005), None),
    ((0.0, 0.0, 0.0, 0.0), 'norm 0'),
    ((0.0, 0.0, 0.0, 0.9), 'norm 0.9'),
    ((0.0, 0.0, 0.0, math.nan), 'not finite'),
])
def test_a_quaternion_is_an_orientation_only_when_unit(q, problem):
    got = quaternion_problem(q)
    assert (got is None) if problem is None else (problem in got)


@pytest.mark.parametrize('change, reason', [
    (dict(gyro=(0.0, 0.0, math.inf)), 'not finite'),
    (dict(accel=(1e12, 0.0, 0.0)), 'linear acceleration'),
    (dict(gyro=(30.0, 0.0, 0.0)), 'angular velocity'),
    (dict(quat=(0.0, 0.0, 0.0, 0.0)), 'not a unit quaternion'),
    (dict(quat=(0.0, 0.0, 0.0, 0.9)), 'not a unit quaternion'),
    (dict(quat=(0.0, 0.0, math.sin(0.5), math.cos(0.5))), 'attitude turned'),
    (dict(stamp=0.5), 'from the past'),
    (dict(stamp=1.01 + STAMP_AHEAD + 0.05), 'from the future'),
])
def test_imu_check_refuses_what_the_rover_cannot_do(bounds, change, reason):
    check = ImuCheck(bounds)
    assert check.check(1.0, LEVEL, (0.0, 0.0, 0.0), REST, 1.0) is None
    sample = dict(stamp=1.01, quat=LEVEL, gyro=(0.0, 0.0, 0.1), accel=REST)
    sample.update(change)
    got = check.check(sample['stamp'], sample['quat'], sample['gyro'], sample['accel'], 1.01)
    assert got is not None and reason in got, got
    # nothing of it was remembered: the next good sample is taken
    assert check.check(1.02, LEVEL, (0.0, 0.0, 0.1), REST, 1.02) is None


def test_imu_check_takes_an_impact_and_a_fast_but_possible_turn(bounds):
    check = ImuCheck(bounds)
    assert check.check(1.0, LEVEL, (0.0, 0.0, 0.0), REST, 1.0) is None
    assert check.check(1.01, LEVEL, (0.0, 0.0, 0.0), (50.0, 0.0, 9.81), 1.01) is None
    turned = 0.9 * (bounds.angular_rate * 0.01 + ATTITUDE_NOISE)
    q = (0.0, math.sin(turned / 2), 0.0, math.cos(turned / 2))
    assert check.check(1.02, q, (0.0, 20.0, 0.0), REST, 1.02) is None
    assert check.check(1.02, q, (0.0, 0.0, 0.0), REST, 1.02) is None     # a repeat
    assert check.check(1.03, None, (0.0, 0.0, 0.0), REST, 1.03) is None  # no orientation


def test_stamp_order():
    order = StampOrder('wheel_setpoints')
    assert order.check(1.0, None) is None
    assert order.check(1.0, 1.0) is None                      # a repeat
    assert 'from the past' in order.check(0.99, 1.0)
    assert 'from the future' in order.check(1.0 + STAMP_AHEAD + 0.01, 1.0)
    assert order.check(1.05, 1.0) is None
    order.reset()
    assert order.check(0.0, 1.0) is None


def test_a_node_behind_by_its_input_timeout_takes_its_inputs():
    """A descheduled node's data time (its latest joint_states) lags the inputs computed from
    newer states: up to the 0.2 s input timeout that is load, not a forged stamp."""
    order = StampOrder('wheel_setpoints')
    assert order.check(298.67, 298.51) is None          # seen in a loaded run: 0.16 s behind
    assert order.check(298.90, 298.51) is None          # 0.39 s
    assert STAMP_AHEAD > 0.2
    assert 'from the future' in order.check(299.2, 298.51)


def test_timeline_rejects_the_past_and_jumps_and_confirms_a_restart():
    line = Timeline()
    for t in (5.0, 5.01):
        assert line.check(t) == ('ok', '')
        line.commit(t)
    assert line.check(5.01)[0] == 'ok'                     # a repeat
    verdict, why = line.check(4.0)
    assert verdict == 'reject' and 'backwards' in why
    verdict, why = line.check(100.0)
    assert verdict == 'reject' and 'ahead' in why
    # a burst of zero stamps amid the real stream never becomes a clock
    for k in range(50):
        assert line.check(0.0)[0] == 'reject'
        if k % 10 == 0:
            t = 5.02 + 0.001 * k
            assert line.check(t)[0] == 'ok'
            line.commit(t)
    assert line.check(5.1)[0] == 'ok'
    line.commit(5.1)
    # a restarted simulation: RESTART_CONFIRM increasing stamps in a row from 0
    verdicts = [line.check(0.01 * (k + 1))[0] for k in range(RESTART_CONFIRM)]
    assert verdicts == ['reject'] * (RESTART_CONFIRM - 1) + ['restart']
    line.commit(0.01 * RESTART_CONFIRM)
    assert line.check(0.01 * (RESTART_CONFIRM + 1)) == ('ok', '')
    assert line.check(math.nan)[0] == 'reject'


def test_joint_bounds_reach_the_joint_state_reader(model, bounds):
    from sensor_msgs.msg import JointState

    from rover_control.ros.wheel_msgs import read_joint_state, WheelArrayError
    names = list(model.movable_joints)
    limits = bounds.joint_bounds(model)
    good = JointState(name=names, position=[0.0] * len(names), velocity=[1.0] * len(names))
    assert read_joint_state(good, names, limits=limits)['velocity'][names[0]] == 1.0
    fast = JointState(name=names, position=[0.0] * len(names),
                      velocity=[100.0 if 'wheel' in n else 0.0 for n in names])
    with pytest.raises(WheelArrayError, match='rad/s'):
        read_joint_state(fast, names, limits=limits)
    bent = JointState(name=names, position=[1e9 if 'bogie' in n else 0.0 for n in names],
                      velocity=[0.0] * len(names))
    with pytest.raises(WheelArrayError, match='range'):
        read_joint_state(bent, names, limits=limits)
    twice = JointState(name=names[:-1] + names[:1], position=[0.0] * len(names),
                       velocity=[0.0] * len(names))
    with pytest.raises(WheelArrayError, match='duplicate'):
        read_joint_state(twice, names)
    assert np.isfinite(list(read_joint_state(bent, names)['position'].values())).all()
