"""body_velocity messages (rover_control.ros.velocity_msgs): the round trip and what is refused."""

import math

from builtin_interfaces.msg import Time
import numpy as np
import pytest
from sensor_msgs.msg import Imu

from rover_control.ros.velocity_msgs import (body_velocity_msg, imu_angular_covariance,
                                             read_body_velocity, VelocityMsgError)

COV = np.array([[4e-6, 1e-7, 0.0], [1e-7, 1e-6, 0.0], [0.0, 0.0, 2e-6]])


def test_round_trip_keeps_the_velocity_the_covariance_and_the_stamp():
    msg = body_velocity_msg(Time(sec=3, nanosec=500), 'base_link', (0.1, -0.02, 0.003), COV,
                            (0.0, 0.0, 0.2), np.eye(3) * 1e-4)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 500)
    v, cov = read_body_velocity(msg, 'base_link', speed_limit=1.0)
    assert v == pytest.approx([0.1, -0.02, 0.003])
    assert cov == pytest.approx(COV)
    full = np.array(msg.twist.covariance).reshape(6, 6)
    assert full[3:, 3:] == pytest.approx(np.eye(3) * 1e-4)
    assert not full[:3, 3:].any() and not full[3:, :3].any()
    assert msg.twist.twist.angular.z == 0.2


@pytest.mark.parametrize('change, why', [
    (lambda m: setattr(m.header, 'frame_id', 'odom'), "frame 'odom'"),
    (lambda m: setattr(m.twist.twist.linear, 'x', math.nan), 'not finite'),
    (lambda m: setattr(m.twist.twist.linear, 'x', 5.0), 'beyond'),
    (lambda m: m.twist.covariance.__setitem__(0, -1e-6), 'covariance'),
    (lambda m: m.twist.covariance.__setitem__(1, 1e-3), 'covariance'),
])
def test_a_bad_message_is_refused_with_why(change, why):
    msg = body_velocity_msg(Time(), 'base_link', (0.1, 0.0, 0.0), COV)
    change(msg)
    with pytest.raises(VelocityMsgError, match=why):
        read_body_velocity(msg, 'base_link', speed_limit=1.0)


def test_imu_angular_covariance_none_when_the_imu_has_none():
    imu = Imu()
    imu.angular_velocity_covariance[0] = -1.0
    assert imu_angular_covariance(imu) is None
    imu.angular_velocity_covariance = [1e-6, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 1e-6]
    assert imu_angular_covariance(imu) == pytest.approx(np.eye(3) * 1e-6)
