"""Seed 001's steering law for a vehicle with a steered front axle: the steering angle along a
path from the path's curvature, integrated by 4th-order Runge-Kutta.

Planar kinematics of the articulated vehicle (seed 001, section 2.2): the front axle's midpoint
follows the path, whose tangent direction is phi = theta + alpha (theta the steering angle
between the platform's axis and the front axle's direction of travel, alpha the platform's
heading); the rear axle, at the axle distance l behind, rolls without slipping sideways, so the
heading turns at d(alpha)/ds = sin(theta) / l. With the path's curvature k(s) = d(phi)/ds:

    d(theta)/ds = k(s) - sin(theta) / l                                    (seed 001, 2.2)

s is the arc length of the front axle's path (m), k in 1/m, theta in rad (positive turning
left, REP 103), l in m. On a circle (constant k, |k l| < 1) theta tends to the stable fixed
point asin(k l); with |k l| >= 1 no steering angle holds the circle (the rear axle would have
to sit on the circle's centre or beyond).

Pure: numpy only (no rclpy).
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np


def steering_rate(theta: float, curvature: float, axle_distance: float) -> float:
    """d(theta)/ds = k - sin(theta) / l (rad/m) for steering angle ``theta`` (rad), path
    curvature ``curvature`` (1/m) and axle distance ``axle_distance`` (m, > 0)."""
    return curvature - math.sin(theta) / axle_distance


def integrate_steering(s: np.ndarray, curvature: Callable[[float], float], theta0: float,
                       axle_distance: float) -> np.ndarray:
    """The steering angle (rad) at each arc length of ``s`` (m, increasing, s[0] the start)
    along a path of curvature ``curvature(s)`` (1/m), from ``theta0`` (rad) at s[0]: classical
    RK4 over the steps of ``s``. Raises ValueError for a non-increasing ``s`` or l <= 0."""
    s = np.asarray(s, dtype=float)
    if s.ndim != 1 or s.size < 1 or not np.all(np.isfinite(s)):
        raise ValueError('s must be a 1-D array of finite arc lengths')
    if s.size > 1 and np.any(np.diff(s) <= 0):
        raise ValueError('s must increase')
    if not (math.isfinite(axle_distance) and axle_distance > 0):
        raise ValueError(f'axle_distance must be positive, got {axle_distance}')
    theta = np.empty_like(s)
    theta[0] = th = float(theta0)
    for i in range(1, s.size):
        a, h = s[i - 1], s[i] - s[i - 1]
        k1 = steering_rate(th, curvature(a), axle_distance)
        k2 = steering_rate(th + 0.5 * h * k1, curvature(a + 0.5 * h), axle_distance)
        k3 = steering_rate(th + 0.5 * h * k2, curvature(a + 0.5 * h), axle_distance)
        k4 = steering_rate(th + h * k3, curvature(a + h), axle_distance)
        th += h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        theta[i] = th
    return theta


def steady_steering(curvature: float, axle_distance: float) -> Optional[float]:
    """The steering angle (rad) that holds a circle of curvature ``curvature`` (1/m):
    asin(k l), the law's stable fixed point; None when |k l| >= 1 (no angle holds it)."""
    kl = curvature * axle_distance
    return math.asin(kl) if abs(kl) < 1.0 else None


def steering_on_circle(s, theta0: float, curvature: float, axle_distance: float) -> np.ndarray:
    """The law's exact solution on a circle (constant curvature k, |k l| < 1), the reference
    for ``integrate_steering``. With u = tan(theta / 2), d(theta) = 2 du / (1 + u^2) and
    sin(theta) = 2 u / (1 + u^2), the law becomes du/ds = (k / 2) (u - u+)(u - u-) with
    u+- = (1 +- sqrt(1 - k^2 l^2)) / (k l), so

        (u - u+) / (u - u-) = C exp(k (u+ - u-) s / 2),  C from u at s = 0;

    for k = 0, u = u0 exp(-s / l). Returns theta (rad) at each s (m, from 0)."""
    s = np.asarray(s, dtype=float)
    axle = float(axle_distance)
    u0 = math.tan(0.5 * theta0)
    if curvature == 0.0:
        return 2.0 * np.arctan(u0 * np.exp(-s / axle))
    kl = curvature * axle
    if abs(kl) >= 1.0:
        raise ValueError(f'|k l| = {abs(kl):g} >= 1: no circle of this curvature is held')
    root = math.sqrt(1.0 - kl * kl)
    up, um = (1.0 + root) / kl, (1.0 - root) / kl
    if u0 == um:                     # at the fixed point asin(k l): it stays there
        return np.full(s.shape, float(theta0))
    c = (u0 - up) / (u0 - um)
    e = c * np.exp(0.5 * curvature * (up - um) * s)
    return 2.0 * np.arctan((up - e * um) / (1.0 - e))
