"""The rover body's velocity from the IMU and the wheels: one estimate for every consumer.

Pure module (numpy, no rclpy). ``BodyVelocityEstimator`` is the Kalman filter of the base_link
origin's world-frame velocity (3, m/s) and the accelerometer's body-frame bias (3, m/s^2):
``dv/dt = R (f - b) + g`` (IMU specific force f, attitude R body -> world), corrected by scalar
wheel rows ``h . v = y``. Which rows a wheel contributes (its rolling constraint, FK-1 of seed
002, unless it slips; no side slip; no penetration) is the traction controller's business
(``rover_control.control.traction.TractionController``, which knows the torque each wheel
transmits and so which way it can slip); it runs this filter every joint_states tick and
publishes the verified estimate on ``body_velocity``, and the kinematics node's odometry
integrates it (``rover_control.control.kinematics.Odometry``, ``velocity_source``). The
derivation is in docs/design.md, "Slip and traction control", item 1, and "Odometry from the
velocity filter".

``BodyVelocity`` is what a consumer gets: the velocity and its covariance in base_link, and the
stamp of the state it answers.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

GRAVITY = 9.81           # m/s^2
BIAS_LIMIT = 1.0         # m/s^2, largest plausible accelerometer bias estimate (docs/design.md)
_DIAG6 = np.arange(6)


class EstimationError(ValueError):
    """An estimator input of the wrong size or not finite."""


def finite_vector(name: str, values, n: int, error: type = EstimationError) -> np.ndarray:
    """``values`` as an (n,) float array; raises ``error`` (a ValueError type) naming ``name``
    when it has another size or a value that is not finite."""
    a = np.asarray(values, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise error(f'{name}: need {n} values, got {a.size}')
    # one reduction in the usual case; a non-finite sum may still be an overflow of finite values
    if not math.isfinite(a.sum()) and not np.isfinite(a).all():
        raise error(f'{name}: values must be finite, got {a}')
    return a


@dataclass(frozen=True)
class BodyVelocity:
    """A body-velocity estimate: ``linear`` (3,) m/s of the base_link origin in base_link,
    ``covariance`` (3, 3) m^2/s^2 in base_link, ``stamp`` s (the state it answers)."""

    stamp: float
    linear: np.ndarray
    covariance: np.ndarray

    @classmethod
    def from_world(cls, stamp: float, velocity_world, covariance_world,
                   rotation) -> 'BodyVelocity':
        """From a world-frame velocity and covariance and the attitude ``rotation`` (3x3,
        base_link -> world): ``v_b = R' v``, ``C_b = R' C R``."""
        R = np.asarray(rotation, dtype=float)
        v = R.T @ np.asarray(velocity_world, dtype=float)
        c = R.T @ np.asarray(covariance_world, dtype=float) @ R
        return cls(float(stamp), v, 0.5 * (c + c.T))

    @property
    def sigma(self) -> float:
        """1-sigma of the largest axis, m/s."""
        return math.sqrt(max(float(np.max(np.diag(self.covariance))), 0.0))


class BodyVelocityEstimator:
    """Kalman filter for the base_link origin's velocity (world frame) and the accelerometer
    bias (body frame). See docs/design.md, "Slip and traction control", item 1.

    Process: ``dv/dt = R (f - b) + g`` with ``f`` the IMU specific force (body), ``R`` the
    attitude (body -> world), ``g = (0, 0, -9.81)``; ``db/dt`` a random walk. Measurements: scalar
    rows ``h . v = y`` with variance ``var``, each gated (chi-square, 1 dof) against the prediction
    before it is used; rows are taken most-consistent first.

    Health (docs/design.md, "Estimator health"): ``predict`` does not integrate a sample whose
    acceleration exceeds its gate and adds the velocity change it claimed to the covariance
    instead; ``problem`` says why the state is implausible (not finite, faster than the rover
    can move, a bias no accelerometer has, a covariance not positive definite), or None.

    Args:
        accel_noise: m/s^2 per sample, 1 sigma (white noise of f, attitude error times g).
        bias_walk: m/s^2/sqrt(s). initial_speed_sigma: m/s (large: at start-up nothing says
            whether the rover moves, so the first wheel rows set the velocity).
            initial_bias_sigma: m/s^2.
    """

    def __init__(self, accel_noise: float = 0.05, bias_walk: float = 2e-4,
                 initial_speed_sigma: float = 0.5, initial_bias_sigma: float = 0.03):
        self.accel_noise = float(accel_noise)
        self.bias_walk = float(bias_walk)
        self.initial_speed_sigma = float(initial_speed_sigma)
        self.initial_bias_sigma = float(initial_bias_sigma)
        self.reset()

    def reset(self, velocity=None):
        """Start again at ``velocity`` (world, m/s; default at rest) with the initial
        uncertainties."""
        self.x = np.zeros(6)
        if velocity is not None:
            self.x[:3] = finite_vector('velocity', velocity, 3)
        self.P = np.diag([self.initial_speed_sigma ** 2] * 3 + [self.initial_bias_sigma ** 2] * 3)
        self._F = np.eye(6)

    @property
    def velocity(self) -> np.ndarray:
        """World-frame velocity of the base_link origin, m/s."""
        return self.x[:3].copy()

    @property
    def bias(self) -> np.ndarray:
        """Accelerometer bias estimate, body frame, m/s^2."""
        return self.x[3:].copy()

    @property
    def speed_sigma(self) -> float:
        """1-sigma of the velocity estimate (largest axis), m/s."""
        P = self.P
        return math.sqrt(max(P[0, 0], P[1, 1], P[2, 2], 0.0))

    def predict(self, dt: float, rotation: np.ndarray, specific_force,
                accel_gate: float = math.inf) -> bool:
        """Propagate by ``dt`` s with the IMU's specific force (body, m/s^2).

        ``P <- F P F' + Qd`` with ``F = [[I, -R dt], [0, I]]`` (velocity driven by the bias).
        Innovation gate: a sample whose acceleration ``|R (f - b) + g|`` exceeds ``accel_gate``
        (m/s^2; what the motors can do, ``PhysicalBounds.acceleration``) is an impact or a
        glitch, and either way what it says about the velocity is not to be trusted: it is not
        integrated, and the velocity change it claimed, ``(|a| dt)^2``, goes into each velocity
        variance instead, so the wheels decide. Returns whether the sample was gated.
        """
        if dt <= 0.0:
            return False
        f = finite_vector('specific_force', specific_force, 3)
        R = np.asarray(rotation, dtype=float)
        acc = R @ (f - self.x[3:])
        acc[2] -= GRAVITY
        a2 = float(acc @ acc)
        gated = not a2 <= accel_gate * accel_gate
        if not gated:
            self.x[:3] += acc * dt
        F = self._F
        F[:3, 3:] = R * -dt
        P = F @ self.P @ F.T
        q_v = (self.accel_noise * dt) ** 2 + (a2 * dt * dt if gated else 0.0)
        q_b = self.bias_walk ** 2 * dt
        P[_DIAG6, _DIAG6] += q_v, q_v, q_v, q_b, q_b, q_b
        self.P = P
        return gated

    def problem(self, speed_limit: float, bias_limit: float = BIAS_LIMIT) -> Optional[str]:
        """Why the state is implausible, or None: velocity and bias finite, speed at most
        ``speed_limit`` (m/s, ``PhysicalBounds.speed``), bias at most ``bias_limit`` (m/s^2),
        covariance finite, symmetric and positive definite."""
        x, P = self.x, self.P
        if not (math.isfinite(float(x.sum())) and math.isfinite(float(P.sum()))):
            return 'velocity estimate or its covariance not finite'
        speed = math.sqrt(float(x[:3] @ x[:3]))
        if speed > speed_limit:
            return (f'estimated speed {speed:.3g} m/s beyond the {speed_limit:.3g} m/s the rover '
                    'can move at')
        bias = math.sqrt(float(x[3:] @ x[3:]))
        if bias > bias_limit:
            return (f'estimated accelerometer bias {bias:.3g} m/s^2 beyond the plausible '
                    f'{bias_limit:g} m/s^2')
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            return 'velocity covariance not positive definite'
        return None

    def update(self, H, y, var, gate: float = 9.0, sides=None) -> np.ndarray:
        """Sequential gated scalar updates ``H[k] . v = y[k]`` (variance var[k], m^2/s^2).

        A row is refused when its innovation ``nu`` fails the chi-square ``gate``; with
        ``sides[k] = +1`` (or -1) only a positive (negative) outlier is refused and one of the
        other sign is always taken (a wheel can only slip the way its torque pushes it, so an
        innovation the other way says the estimate, not the wheel, is off). Rows are taken
        most-consistent first. Returns the (m,) mask of rows accepted.

        How it is computed. Every row observes the velocity only (``h = (h_v, 0)``), so after
        any number of scalar updates the covariance is ``P = P0 - C A C'`` with ``C = P0[:, :3]``
        (6x3, the prior's velocity columns) and ``A`` a symmetric 3x3; by induction, with
        ``b = P0_vv h_v``, ``u = h_v - A b``: ``P h' = C u``, ``s = h P h' + var = b . u + var``,
        ``x += C u nu / s`` and ``A += u u' / s``. So the sequential loop (gates included) runs
        in three dimensions on plain floats, and the 6x6 covariance is formed once: exactly the
        sequential Kalman update, without a 6x6 product per row.
        """
        H = np.atleast_2d(np.asarray(H, dtype=float))
        y = np.asarray(y, dtype=float).reshape(-1)
        var = np.asarray(var, dtype=float).reshape(-1)
        m = len(y)
        sides = np.zeros(m) if sides is None else np.asarray(sides, dtype=float).reshape(-1)
        accepted = np.zeros(m, dtype=bool)
        if m == 0:
            return accepted
        P = self.P
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = P[:3, :3].tolist()
        x0, x1, x2 = self.x[:3].tolist()
        order = np.argsort(np.abs(y - H @ self.x[:3])).tolist()
        rows, yl, varl, sidel = H.tolist(), y.tolist(), var.tolist(), sides.tolist()
        a00 = a01 = a02 = a11 = a12 = a22 = 0.0     # A
        w0 = w1 = w2 = 0.0                           # x - x0 = C w
        for k in order:
            h0, h1, h2 = rows[k]
            b0 = p00 * h0 + p01 * h1 + p02 * h2
            b1 = p01 * h0 + p11 * h1 + p12 * h2
            b2 = p02 * h0 + p12 * h1 + p22 * h2
            u0 = h0 - (a00 * b0 + a01 * b1 + a02 * b2)
            u1 = h1 - (a01 * b0 + a11 * b1 + a12 * b2)
            u2 = h2 - (a02 * b0 + a12 * b1 + a22 * b2)
            s = b0 * u0 + b1 * u1 + b2 * u2 + varl[k]
            nu = yl[k] - (h0 * x0 + h1 * x1 + h2 * x2)
            if not (s > 0 and math.isfinite(nu)):
                continue
            if nu * nu > gate * s and sidel[k] * nu >= 0.0:
                continue
            g = nu / s
            x0 += (p00 * u0 + p01 * u1 + p02 * u2) * g
            x1 += (p01 * u0 + p11 * u1 + p12 * u2) * g
            x2 += (p02 * u0 + p12 * u1 + p22 * u2) * g
            w0 += u0 * g
            w1 += u1 * g
            w2 += u2 * g
            a00 += u0 * u0 / s
            a01 += u0 * u1 / s
            a02 += u0 * u2 / s
            a11 += u1 * u1 / s
            a12 += u1 * u2 / s
            a22 += u2 * u2 / s
            accepted[k] = True
        if accepted.any():
            C = P[:, :3]
            A = np.array([[a00, a01, a02], [a01, a11, a12], [a02, a12, a22]])
            self.x += C @ np.array([w0, w1, w2])
            P = P - C @ A @ C.T
        self.P = 0.5 * (P + P.T)
        return accepted
