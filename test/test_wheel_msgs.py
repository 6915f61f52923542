"""Per-wheel message helpers: the fast path and the checked path read the same thing."""

import math

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from rover_control.ros.wheel_msgs import observed_contact_angles, WheelArrayError

NAMES = ['a', 'b', 'c']


def test_observed_contact_angles_in_order_and_reordered():
    usual = JointState(name=NAMES, position=[0.1, 0.2, 0.3], velocity=[1.0, 0.0, 1.0])
    got = observed_contact_angles(usual, NAMES)
    assert got[0] == 0.1 and math.isnan(got[1]) and got[2] == 0.3
    shuffled = JointState(name=['c', 'a', 'b'], position=[0.3, 0.1, 0.2],
                          velocity=[1.0, 1.0, 0.0])
    again = observed_contact_angles(shuffled, NAMES)
    assert np.array_equal(np.isnan(got), np.isnan(again))
    assert np.allclose(got[~np.isnan(got)], again[~np.isnan(again)])


@pytest.mark.parametrize('msg', [
    JointState(name=NAMES, position=[0.1, math.nan, 0.3], velocity=[1.0, 1.0, 1.0]),
    JointState(name=NAMES[:2], position=[0.1, 0.2], velocity=[1.0, 1.0]),
    JointState(name=['a', 'b', 'x'], position=[0.1, 0.2, 0.3], velocity=[1.0, 1.0, 1.0]),
    JointState(name=NAMES, position=[0.1, 0.2], velocity=[1.0, 1.0, 1.0]),
])
def test_observed_contact_angles_refuses_bad_messages(msg):
    with pytest.raises(WheelArrayError):
        observed_contact_angles(msg, NAMES)
