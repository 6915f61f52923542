"""``body_velocity``: the traction controller's body-velocity estimate as a ROS message.

geometry_msgs/TwistWithCovarianceStamped, header stamp = the joint_states state it answers,
frame_id = the base frame (base_link): ``twist.linear`` the base_link origin's velocity in
base_link (m/s), ``twist.angular`` the IMU's angular velocity that tick (rad/s), covariance
row-major over (vx, vy, vz, wx, wy, wz): the filter's velocity covariance and the IMU's
angular-velocity covariance, zero between them. Published only while the estimate is verified
(not while it settles after a start or a reset, when it says nothing yet).
"""

from __future__ import annotations

import math
from typing import Optional

from geometry_msgs.msg import TwistWithCovarianceStamped
import numpy as np


class VelocityMsgError(ValueError):
    """A body_velocity message that cannot be used (why in the text)."""


def body_velocity_msg(stamp, frame_id: str, linear, covariance, angular=(0.0, 0.0, 0.0),
                      angular_covariance=None) -> TwistWithCovarianceStamped:
    """The message (module docstring) from ``linear`` (3,) m/s, ``covariance`` (3, 3) m^2/s^2,
    ``angular`` (3,) rad/s and its covariance (3, 3) rad^2/s^2 (zeros if None)."""
    msg = TwistWithCovarianceStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = (float(v) for v in linear)
    ang.x, ang.y, ang.z = (float(w) for w in angular)
    cov = np.zeros((6, 6))
    cov[:3, :3] = covariance
    if angular_covariance is not None:
        cov[3:, 3:] = angular_covariance
    msg.twist.covariance = cov.reshape(36)
    return msg


def read_body_velocity(msg: TwistWithCovarianceStamped, frame_id: str,
                       speed_limit: float = math.inf) -> tuple:
    """(linear (3,) m/s, covariance (3, 3) m^2/s^2) of a body_velocity message, checked: its
    frame is ``frame_id``, the values are finite, the speed is at most ``speed_limit`` (m/s,
    what the rover can move at) and the covariance is symmetric with a non-negative diagonal.
    Raises VelocityMsgError saying why not."""
    if msg.header.frame_id != frame_id:
        raise VelocityMsgError(f"frame '{msg.header.frame_id}', expected '{frame_id}'")
    lin = msg.twist.twist.linear
    v = np.array([lin.x, lin.y, lin.z], dtype=float)
    cov = np.asarray(msg.twist.covariance, dtype=float).reshape(6, 6)[:3, :3]
    if not (np.isfinite(v).all() and np.isfinite(cov).all()):
        raise VelocityMsgError('velocity or covariance not finite')
    speed = float(np.linalg.norm(v))
    if speed > speed_limit:
        raise VelocityMsgError(f'speed {speed:.3g} m/s beyond the {speed_limit:.3g} m/s the '
                               'rover can move at')
    if (np.diag(cov) < 0.0).any() or not np.allclose(cov, cov.T, rtol=1e-6, atol=1e-12):
        raise VelocityMsgError('velocity covariance not symmetric with a non-negative diagonal')
    return v, cov


def imu_angular_covariance(msg) -> Optional[np.ndarray]:
    """(3, 3) of a sensor_msgs/Imu's angular_velocity_covariance, or None when it says it has
    none (REP 145: element 0 is -1) or it is not finite."""
    cov = np.asarray(msg.angular_velocity_covariance, dtype=float).reshape(3, 3)
    if cov[0, 0] == -1.0 or not np.isfinite(cov).all():
        return None
    return cov
