"""Seed 001's 3D kinematic model of the articulated four-wheel vehicle (Ben Amar et al. 1993,
section 4 "3-D Kinematic Model", eqs. (6)-(8) as the paper's OCR numbers them).

What it computes. Given the platform's configuration on a smooth terrain and the two inputs
Y = (theta_dot, omega_1) -- the steering joint's rate and the first front wheel's spin -- the
rolling constraints of the four wheel-ground contacts give the platform twist (V, Omega) and
the other joint rates X = (V, Omega, gamma_dot, omega_2, omega_3, omega_4) (the direct model,
``Articulated3D.direct``). Integrated along a path (``follow_path``: a path of the front point
with seed 001's steering law giving theta(s), or ``integrate``: a time series of Y) it gives
roll, pitch, elevation, the roll joint gamma, the wheel angles and each wheel's contact point and
contact angle along the way, which the quasi-static analysis and the planner need.
``placement`` is the static pose on the terrain from (x, y, yaw, theta).

Frames (REP 103: x forward, y left, z up) and units (SI: m, s, rad; rates rad/s or, along a
path, rad/m).

* world: the terrain's frame, z up; the surface is z = h(x, y) (a ``Surface``).
* base_link: the platform, origin at the rear axle's midpoint at wheel-centre height (the
  vehicle file); its pose is (x, y, z, roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll)
  (URDF fixed-axis convention, ``rover_control.model.spatial``); "elevation" is its z.
* the twist (V, Omega): velocity of base_link's origin and angular velocity, both in base_link
  coordinates (the paper's "components in the platform reference frame").
* wheels in the vehicle file's order (seed 001's numbering: 1-2 front left/right, 3-4 rear);
  omega_i > 0 rolls wheel i forward.

Geometry: every length and axis comes from the ``RoverModel`` (the steering joint, the roll
joint below it, the wheel joints); nothing is hard-coded. The front wheel centres at (theta,
gamma) follow the chain steering -> roll -> axle as a product of exponentials of the joint axes
at zero angles (checked against ``RoverModel.wheel_centres`` in the tests).

Contact model (an assumption, and a departure from the paper). The plant's wheels collide as
spheres of the wheel radius r (``wheel.collision: sphere``), so a wheel touches the terrain at
the foot C_i of the perpendicular from its centre c_i, at distance r: c_i = C_i + r n_i, n_i the
upward unit normal at C_i. The paper's wheel is a disc, whose contact stays in the wheel's
plane; a sphere's contact leaves it by r sin(lateral tilt of the ground under the axle). The
model refuses a vehicle whose wheels are not spheres. C_i is found by Newton's method on the
foot-point condition (c - P(x, y)) . dP/dx = (c - P) . dP/dy = 0, P = (x, y, h(x, y)), with the
surface's exact second derivatives; a centre closer to the surface than its radius of
curvature allows (no single contact) is refused.

Contact frame R_i = (C_i, t_i, b_i, n_i) (seed 001 section 4): n_i the terrain normal at C_i;
b_i the wheel's axle a_i projected on the tangent plane and normalised (the paper's binormal);
t_i = b_i x n_i, the rolling direction (forward for a positive spin), so that (t_i, b_i, n_i) is
right-handed. (The paper names the frame (C_i, b_i, t_i, n_i) and does not fix t_i's sign.)

Rolling constraints (seed 001 eq. (6) and the three conditions after it). The velocity of the
wheel's material point at C_i, relative to the ground:

    v_Ci = V + Omega x C_i + theta_dot z_s x (C_i - S) + gamma_dot z_r x (C_i - G)
           + omega_i a_i x (C_i - c_i)                                               (6)

(base_link coordinates; S, z_s the steering joint's origin and axis, G, z_r the roll joint's;
the two joint terms only for the front wheels; C_i - c_i = -r n_i). Each contact gives
v_Ci . n_i = 0 (no penetration), v_Ci . t_i = 0 (no longitudinal slip) and v_Ci . b_i = 0 (no
lateral slip): 12 equations, linear in the 12 rates (V, Omega, theta_dot, gamma_dot,
omega_1..4): K q_dot = 0, ``constraint_matrix`` (the paper's stacked form with its
locomotion matrix L and Jacobian J, eq. (7)).

The OCR sets the number (7) beside A X = B Y; the text solves "Eq. 8" for the motion, so here
(7) is the stacked 12-equation form and (8) the direct model A X = B Y.

Relaxed constraints (the paper's argument, section 4). For plane motion the two lateral
constraints of an axle are the same equation (the two contacts are on one rigid body, C1C2 is
along b_1 = b_2); on curved ground, where b_1 != b_2, keeping both leaves 12 independent
equations in 12 rates and the vehicle no mobility at all (the paper's words). One lateral
equation per axle goes, leaving 10 equations for the 10 unknowns X (the paper's A is (10, 10)
and regular, B (10, 2)):

    A X = B Y,    X = (V, Omega, gamma_dot, omega_2, omega_3, omega_4),  Y = (theta_dot, omega_1)
                                                                                          (8)

``lateral`` says how: 'mean' (default) keeps, per axle, the mean of its two lateral equations:
the axle midpoint's lateral slip is zero and the two wheels may slip sideways by equal and
opposite amounts; it is the paper's removal made symmetric (on a plane all three choices are the
same equation). 'left' / 'right' keep only that wheel's lateral equation on each axle and drop
the other's, the paper's literal reading (which wheel it drops is not legible in the OCR). X is
solved by least squares (numpy's SVD solver: the rank, the condition number and the residual
|A X - B Y| are reported; a rank below 10 is a singular configuration) and the dropped
constraints' slip velocities are reported too.

Integration. The configuration (x, y, z, roll, pitch, yaw, theta, gamma, four wheel angles) is
integrated by classical 4th-order Runge-Kutta with dp/dt = R V and the roll-pitch-yaw rates of
Omega. Integrating velocities drifts off the surface (by the step's truncation error), so after
each RK4 step a projection puts the four wheels back in contact: with x, y, yaw, theta and the
wheel angles kept, Gauss-Newton on (z, roll, pitch, gamma) makes each sphere centre's distance
to the surface r (4 equations; the Jacobian n_i . dc_i/dq is exact for a distance; 0-2
iterations to PROJECTION_TOL = 1e-10 m, 0 for most steps of 1-2 cm). ``placement`` is the same
Gauss-Newton from the plane through the ground under the wheels. Where the surface has a kink
(a course's B-spline patch meets level ground with a small slope step) RK4 loses its order
locally: about 1e-5 rad of theta at 1 cm steps, decaying behind the kink.

Along a front-point path (``follow_path``) the independent variable is the arc length s of the
front point's horizontal path (the steering joint's origin projected vertically on the ground,
m), and omega_1 makes the front point move 1 m horizontally per metre of s. theta(s) is given,
or follows a steering law d(theta)/ds = k(s) - d(alpha)/ds (k the path's curvature, alpha the
heading): seed 001's planar law with d(alpha)/ds = sin(theta)/l (eq. (4),
``rover_control.control.steering``), the 3D model's own heading rate ('heading'), or that plus
a correction holding the front point on the path ('track'). In 3D the front point does not
travel along alpha + theta: the rolling front axle steps sideways by the roll joint's height
above the contacts times d(gamma) (0.14 m here) without slipping, so the planar law's theta
departs from what the vehicle needs by a few degrees on a twisted terrain (the tests print the
figures against the plant).

Errors: ``Articulated3DError`` (a ValueError) with the reason: a point off the terrain, a
configuration where a wheel cannot touch (the roll joint beyond its limits from the vehicle
file, the projection not converging), the steering angle beyond its limits, a singular direct
model, bad input shapes.

Pure: numpy and scipy only (no rclpy).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

from rover_control.model.bspline_terrain import BSplineTerrain
from rover_control.model.description import RoverModel
from rover_control.vehicles import layout_of

LATERAL = ('mean', 'left', 'right')
LAWS = ('planar', 'heading', 'track')
PROJECTION_TOL = 1e-10     # m, contact distance error the projection stops at
FOOT_LINEAR = 1e-6         # m, foot-point Newton step finished to first order
FOOT_MAX_STEP = 0.5         # foot-point Newton steps are at most this many wheel radii
_INF = math.inf


class Articulated3DError(ValueError):
    """The 3D model cannot be evaluated here: the message says why (off the terrain, a wheel
    that cannot touch, a joint beyond its limits, a singular direct model, bad input)."""


# --------------------------------------------------------------------------------------------
# Surfaces: z = h(x, y) in the world frame, with exact first and second derivatives
# --------------------------------------------------------------------------------------------

class Surface:
    """A terrain z = h(x, y) (world frame, m) over ``bounds`` = (x_min, x_max, y_min, y_max).

    ``derivatives(x, y)`` returns the (6, n) array (h, h_x, h_y, h_xx, h_xy, h_yy) (m, 1, 1,
    1/m, 1/m, 1/m) at n points and raises ``Articulated3DError`` for a point off the terrain.
    """

    bounds = (-_INF, _INF, -_INF, _INF)
    name = 'surface'

    def check(self, x: np.ndarray, y: np.ndarray):
        """Raise Articulated3DError if a point (x, y) (m) lies outside ``bounds``."""
        x0, x1, y0, y1 = self.bounds
        if x.min() >= x0 and x.max() <= x1 and y.min() >= y0 and y.max() <= y1:
            return
        bad = ~((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1))
        k = int(np.flatnonzero(bad)[0]) if np.any(bad) else 0
        raise Articulated3DError(
            f'point ({float(x[k]):.4g}, {float(y[k]):.4g}) m is off the terrain '
            f'{self.name!r}: x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}] m')

    def derivatives(self, x, y) -> np.ndarray:
        raise NotImplementedError

    def height(self, x, y):
        """h(x, y), m (arrays broadcast, float for scalars)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        z = self.derivatives(x.ravel(), y.ravel())[0].reshape(x.shape)
        return float(z) if z.ndim == 0 else z

    def normal(self, x, y) -> np.ndarray:
        """Unit upward normal (-h_x, -h_y, 1) / norm at (x, y); shape (..., 3)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        d = self.derivatives(x.ravel(), y.ravel())
        n = np.stack([-d[1], -d[2], np.ones_like(d[1])], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return n.reshape(x.shape + (3,))


class PlaneSurface(Surface):
    """The plane z = z0 + slope_x x + slope_y y (m; slopes dimensionless), optionally bounded.

    Example: ``PlaneSurface(slope_x=math.tan(0.1))`` rises 0.1 rad in +x."""

    def __init__(self, z0: float = 0.0, slope_x: float = 0.0, slope_y: float = 0.0,
                 bounds: Optional[Sequence[float]] = None, name: str = 'plane'):
        vals = (z0, slope_x, slope_y)
        if not all(math.isfinite(float(v)) for v in vals):
            raise Articulated3DError(f'plane coefficients must be finite, got {vals}')
        self.z0, self.slope_x, self.slope_y = (float(v) for v in vals)
        if bounds is not None:
            self.bounds = tuple(float(b) for b in bounds)
        self.name = name

    def derivatives(self, x, y) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        self.check(x, y)
        out = np.zeros((6,) + x.shape)
        out[0] = self.z0 + self.slope_x * x + self.slope_y * y
        out[1] = self.slope_x
        out[2] = self.slope_y
        return out


class SplineSurface(Surface):
    """A ``BSplineTerrain``, in its own frame or placed on a course as the plant places it.

    Args:
        terrain: the B-spline patch (``rover_control.model.bspline_terrain``).
        x_start: None: the world is the terrain's frame and the surface is the patch alone
            (bounds: the patch's). Else the world x (m) where the patch's x-start lies, as
            ``rover_sim.terrain`` lays out a course feature ``bspline:NAME`` (its
            ``Terrain.patches[k].x0``): the patch covers [x_start, x_start + its x-length],
            raised by ``level``; elsewhere the ground is level at ``level``; across the
            width, y beyond the patch's y-bounds takes the height at the nearest bound (y
            clamped, as the plant does, so the surface may kink there).
        level: m, the course's height at the patch (the ``z`` it is added to).
        extent: (x_min, x_max, y_min, y_max), m: the surface's bounds when placed (default:
            the patch's own x-range and y-range).
    The plant's heightfield is the spline sampled at its resolution and triangulated (about
    resolution^2 |curvature| / 8 away from it, under 0.1 mm at 0.01 m for the shipped
    patches); this surface is the spline itself.
    """

    _ORDERS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))

    def __init__(self, terrain: BSplineTerrain, x_start: Optional[float] = None,
                 level: float = 0.0, extent: Optional[Sequence[float]] = None):
        # the terrain's own spline, queried unchecked (BSplineTerrain's checked queries cost
        # ten times more; ``check`` bounds the points here)
        self._spline = terrain.spline
        self.name = terrain.name or 'bspline'
        sx0, sx1, sy0, sy1 = terrain.bounds
        self._sb = (sx0, sx1, sy0, sy1)
        self.placed = x_start is not None
        self.x_start = float(x_start) if self.placed else sx0
        self.level = float(level) if self.placed else 0.0
        self.x_end = self.x_start + (sx1 - sx0)
        if extent is None:
            self.bounds = (self.x_start, self.x_end, sy0, sy1)
        else:
            if not self.placed:
                raise Articulated3DError('extent needs x_start (a placed patch)')
            self.bounds = tuple(float(b) for b in extent)

    def derivatives(self, x, y) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        self.check(x, y)
        sx0, sx1, sy0, sy1 = self._sb
        u = np.clip(x - (self.x_start - sx0), sx0, sx1)
        v = np.clip(y, sy0, sy1)
        ev = self._spline.ev
        out = np.empty((6,) + u.shape)
        for row, (i, j) in enumerate(self._ORDERS):
            out[row] = ev(u, v, dx=i, dy=j)
        if self.placed:
            out[0] += self.level
            if x.min() < self.x_start or x.max() > self.x_end:
                off_x = (x < self.x_start) | (x > self.x_end)
                out[:, off_x] = 0.0
                out[0, off_x] = self.level
            if y.min() < sy0 or y.max() > sy1:
                off_y = (y < sy0) | (y > sy1)
                out[2, off_y] = out[4, off_y] = out[5, off_y] = 0.0
        return out


def as_surface(terrain) -> Surface:
    """A ``Surface`` from a Surface (returned as is) or a ``BSplineTerrain`` (its own frame)."""
    if isinstance(terrain, Surface):
        return terrain
    if isinstance(terrain, BSplineTerrain):
        return SplineSurface(terrain)
    raise Articulated3DError(f'terrain must be a Surface or a BSplineTerrain, got '
                             f'{type(terrain).__name__}')


# --------------------------------------------------------------------------------------------
# Small maths
# --------------------------------------------------------------------------------------------

def _axis_rotation(k: tuple, angle: float) -> np.ndarray:
    """Rotation by ``angle`` rad about the unit axis ``k`` (3 floats), Rodrigues' formula."""
    c, s = math.cos(angle), math.sin(angle)
    kx, ky, kz = k
    v = 1.0 - c
    return np.array([[c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s],
                     [ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s],
                     [kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v]])


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), body -> world."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _cross(a, b) -> np.ndarray:
    """a x b over the last axis of (..., 3) arrays (broadcast); numpy's cross costs 60 us."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def contact_angles(normals: np.ndarray, axles: np.ndarray) -> np.ndarray:
    """Per wheel the contact angle (rad) as the plant defines it: in the wheel's plane, the
    angle between the ground tangent at the contact and the horizontal, positive when the
    ground rises ahead: rho = atan2(-n . f, n . u) with f = a x z / |a x z| the wheel's
    horizontal heading and u = f x a (normals n and axles a: (k, 3), world)."""
    n = np.asarray(normals, dtype=float)
    a = np.asarray(axles, dtype=float)
    f = _unit_rows(np.stack([a[:, 1], -a[:, 0], np.zeros(len(a))], axis=1))
    u = _cross(f, a)
    return np.arctan2(-np.sum(n * f, axis=1), np.sum(n * u, axis=1))


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Pose:
    """The vehicle's configuration: base_link position x, y, z (m, world; z the elevation),
    roll, pitch, yaw (rad; R = Rz Ry Rx), steering angle theta and roll joint angle gamma (rad),
    and the four wheel spin angles (rad, wheel order)."""

    x: float
    y: float
    z: float
    roll: float
    pitch: float
    yaw: float
    theta: float
    gamma: float
    wheel_angles: tuple = (0.0, 0.0, 0.0, 0.0)

    def vector(self) -> np.ndarray:
        """(12,): x, y, z, roll, pitch, yaw, theta, gamma, wheel angles."""
        return np.array([self.x, self.y, self.z, self.roll, self.pitch, self.yaw, self.theta,
                         self.gamma, *self.wheel_angles], dtype=float)

    @classmethod
    def from_vector(cls, v) -> 'Pose':
        v = [float(x) for x in v]
        return cls(*v[:8], wheel_angles=tuple(v[8:12]))


@dataclass(frozen=True)
class Contacts:
    """The four contacts at a pose (world frame, wheel order): wheel centres (4, 3) m, contact
    points C_i (4, 3) m, frames t, b, n (each (4, 3), unit), axles (4, 3) and the centres'
    distance to the surface (4,) m (r when touching)."""

    centres: np.ndarray
    points: np.ndarray
    tangent: np.ndarray
    binormal: np.ndarray
    normal: np.ndarray
    axles: np.ndarray
    distance: np.ndarray

    @property
    def angles(self) -> np.ndarray:
        """(4,) rad, the contact angles (``contact_angles``)."""
        return contact_angles(self.normal, self.axles)


@dataclass(frozen=True)
class DirectSolution:
    """The direct kinematic model X = f(Y) at one pose (seed 001 eqs. (7)-(8)).

    V: (3,) m/s, velocity of base_link's origin; Omega: (3,) rad/s, angular velocity; both in
    base_link coordinates. gamma_rate: rad/s. wheel_rates: (4,) rad/s, every wheel (omega_1 the
    input). theta_rate: rad/s (the input). X: (10,) (V, Omega, gamma_dot, omega_2..4); A (10,
    10), B (10, 2). residual: |A X - B Y| (m/s); rank, condition: of A. slip: (4, 3) m/s, each
    contact's material-point velocity along (t, b, n): zero for every kept constraint, the
    relaxed lateral ones' slip otherwise."""

    V: np.ndarray
    Omega: np.ndarray
    gamma_rate: float
    wheel_rates: np.ndarray
    theta_rate: float
    X: np.ndarray
    A: np.ndarray
    B: np.ndarray
    residual: float
    rank: int
    condition: float
    slip: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A run of the model, one entry per step (the start included).

    s: m, the front point's horizontal arc length (``follow_path``; NaN for ``integrate``);
    t: s, time (``integrate``; s / speed along a path when a speed is given, else NaN).
    x, y, z (elevation), roll, pitch, yaw, theta, gamma: (N,) m and rad. wheel_angles: (N, 4)
    rad. front: (N, 2) m, the front point (the steering joint's origin, vertically projected).
    contact_points: (N, 4, 3) m (world). contact_angles: (N, 4) rad. lateral_slip: (N, 4),
    each contact's lateral slip per unit input (m/s, or m per metre of s along a path) from
    the relaxed constraints. residual: (N,) the direct model's |A X - B Y|; min_rank: the
    smallest rank of A met; projection_iterations: (N,) Gauss-Newton iterations per step.
    """

    s: np.ndarray
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    theta: np.ndarray
    gamma: np.ndarray
    wheel_angles: np.ndarray
    front: np.ndarray
    contact_points: np.ndarray
    contact_angles: np.ndarray
    lateral_slip: np.ndarray
    residual: np.ndarray
    min_rank: int
    projection_iterations: np.ndarray

    def pose(self, k: int) -> Pose:
        """The Pose of step k."""
        return Pose(float(self.x[k]), float(self.y[k]), float(self.z[k]), float(self.roll[k]),
                    float(self.pitch[k]), float(self.yaw[k]), float(self.theta[k]),
                    float(self.gamma[k]), tuple(float(a) for a in self.wheel_angles[k]))


class _Path:
    """A planar front-point path through sampled points (N, 2), m: an interpolating cubic
    spline of the points against their chord length (close to the arc length for points a
    few cm apart); tangent direction and curvature k (1/m, + turning left) at a parameter."""

    def __init__(self, points):
        p = np.asarray(points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.all(np.isfinite(p)):
            raise Articulated3DError('path must be (N >= 2, 2) finite points (m)')
        d = np.linalg.norm(np.diff(p, axis=0), axis=1)
        if np.any(d <= 0.0):
            raise Articulated3DError('path points must be distinct in succession')
        self.u = np.concatenate([[0.0], np.cumsum(d)])
        self.length = float(self.u[-1])
        self._xy = CubicSpline(self.u, p, axis=0) if len(p) > 2 else None
        self._p = p

    def point(self, u: float) -> np.ndarray:
        if self._xy is None:
            return self._p[0] + (self._p[1] - self._p[0]) * u / self.length
        return self._xy(u)

    def tangent_curvature(self, u: float) -> tuple:
        if self._xy is None:
            d = self._p[1] - self._p[0]
            return d / np.linalg.norm(d), 0.0
        d1 = self._xy(u, 1)
        d2 = self._xy(u, 2)
        speed = math.hypot(d1[0], d1[1])
        return d1 / speed, float((d1[0] * d2[1] - d1[1] * d2[0]) / speed ** 3)


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------

class Articulated3D:
    """Seed 001's 3D kinematic model of an articulated vehicle on a terrain.

    Args:
        model: the vehicle (``layout: articulated``): one steering joint shared by two front
            wheels, below it one passive roll joint, two rear wheels on the platform; wheels
            colliding as spheres.
        terrain: a ``Surface`` (``PlaneSurface``, ``SplineSurface``) or a ``BSplineTerrain``.
        lateral: 'mean', 'left' or 'right', the lateral constraint kept per axle (module
            docstring).

    The structure is read from the model as ``rover_control.vehicles.articulated`` reads it
    (that layer sits above this one, so it cannot be imported here; the tests check both
    agree). Example::

        >>> m = Articulated3D(load_rover('articulated_4w'), PlaneSurface())
        >>> p = m.placement(0.0, 0.0, 0.0, 0.2)
        >>> round(p.z, 6), round(p.roll, 6), round(p.gamma, 6)      # elevation r on flat
        (0.1, 0.0, 0.0)
        >>> sol = m.direct(p, 0.0, 1.0)       # theta fixed, front left wheel at 1 rad/s
        >>> round(float(sol.Omega[2]), 5)     # rad/s: v_F sin(theta) / l, v_F = 0.1088 m/s
        0.04354
    """

    def __init__(self, model: RoverModel, terrain, lateral: str = 'mean'):
        if lateral not in LATERAL:
            raise Articulated3DError(f'lateral must be one of {LATERAL}, got {lateral!r}')
        if model.wheel_collision != 'sphere':
            raise Articulated3DError(
                f'{model.name}: wheels collide as {model.wheel_collision!r}; this model '
                'assumes spheres of the wheel radius (wheel.collision: sphere)')
        self.model = model
        self.surface = as_surface(terrain)
        self.lateral = lateral
        self.radius = float(model.wheel_radius)
        self._feet_cache = (None, None)
        self._structure(model)

    # -- structure, from the vehicle file ----------------------------------------------------
    def _structure(self, m: RoverModel):
        """The axles from the vehicle's layout (``vehicles.articulated.Layout.axles``), plus
        what this model needs beyond them: each front wheel hangs from steering -> roll ->
        wheel joints, in that order."""
        layout = layout_of(m)
        if not hasattr(layout, 'axles'):
            steer = sorted({w.steering for w in m.wheels if w.steering})
            raise Articulated3DError(f'{m.name}: needs four wheels, two of them on one '
                                     f'steering joint (layout articulated); has '
                                     f'{len(m.wheels)} wheels, steering joints {steer}')
        axles = layout.axles()
        self.steering, self.roll_joint = axles.steering, axles.roll
        for k in axles.front:
            kinds = [j.kind for j in m.chain(m.wheels[k].link) if j.kind != 'fixed']
            if kinds != ['steering', 'passive', 'wheel']:
                raise Articulated3DError(f'{m.name}: a front wheel hangs from steering -> roll '
                                         f'(passive) -> wheel joints; its chain is {kinds}')
        self.front, self.rear = axles.front, axles.rear      # (left, right)
        centres = m.wheel_centres({})
        frames = m.joint_frames({})
        self._S, self._zs = (np.array(v, dtype=float) for v in frames[self.steering])
        self._G0, self._zr0 = (np.array(v, dtype=float) for v in frames[self.roll_joint])
        self._c0 = np.array(centres, dtype=float)
        self._a0 = np.array(m.wheel_axles({}), dtype=float)
        self._front_idx = np.array(self.front)
        self._zs_t = tuple(float(c) for c in self._zs)
        self._zr0_t = tuple(float(c) for c in self._zr0)
        self._G0_S = self._G0 - self._S
        self._cf0_G0 = self._c0[self._front_idx] - self._G0
        self._af0 = self._a0[self._front_idx]
        sj, rj = m.joints[self.steering], m.joints[self.roll_joint]
        self.theta_limits = (float(sj.lower), float(sj.upper))
        self.gamma_limits = (float(rj.lower), float(rj.upper))
        self.axle_distance = axles.axle_distance          # l, m
        if not self.axle_distance > 0.0:
            raise Articulated3DError(f'{m.name}: the steering joint must lie ahead of the rear '
                                     f'axle (l = {self.axle_distance:g} m)')
        self.input_wheel = self.front[0]          # omega_1: the front left wheel
        others = [k for k in range(4) if k != self.input_wheel]
        # columns of the full 12-rate vector (V, Omega, theta_dot, gamma_dot, omega_1..4)
        self._x_cols = [0, 1, 2, 3, 4, 5, 7] + [8 + k for k in others]
        self._y_cols = [6, 8 + self.input_wheel]
        rows = []
        for k in range(4):
            rows += [3 * k, 3 * k + 1]                       # n and t of every wheel
        self._nt_rows = rows
        self._four = np.arange(4)

    # -- geometry ----------------------------------------------------------------------------
    def body_geometry(self, theta: float, gamma: float) -> tuple:
        """(centres (4, 3), axles (4, 3), S, z_s, G, z_r) in base_link at joint angles theta,
        gamma (rad): wheel centres (m) and unit axles, the steering joint's origin (m) and
        axis, the roll joint's origin (m) and axis. Product of exponentials: a front wheel's
        point p0 (at zero angles) goes to S + R_s(theta) (G0 - S + R_r0(gamma) (p0 - G0)), R_r0
        about the roll axis at zero angles, R_s about the steering axis."""
        rs = _axis_rotation(self._zs_t, theta)
        rr = _axis_rotation(self._zr0_t, gamma)
        c = self._c0.copy()
        a = self._a0.copy()
        f = self._front_idx
        c[f] = self._S + (self._G0_S + self._cf0_G0 @ rr.T) @ rs.T
        a[f] = self._af0 @ (rs @ rr).T
        return c, a, self._S, self._zs, self._S + rs @ self._G0_S, rs @ self._zr0

    def _feet(self, cw: np.ndarray, warm: Optional[np.ndarray] = None) -> tuple:
        """Foot points of sphere centres cw (k, 3), world: (points (k, 3), normals (k, 3),
        signed distances (k,)) by Newton's method on the foot-point condition, from the
        centres' xy plus ``warm`` (k, 2), the foot-centre offsets of a nearby solution. A Newton
        step below FOOT_LINEAR m is taken and the surface values are moved with it to first
        order (their error is of the order of the step squared), saving one evaluation."""
        key = (id(self.surface), cw.tobytes())
        if self._feet_cache[0] == key:
            return self._feet_cache[1]
        cx, cy, cz = cw[:, 0], cw[:, 1], cw[:, 2]
        x = cx.copy()
        y = cy.copy()
        if warm is not None:
            x += warm[:, 0]
            y += warm[:, 1]
        surf = self.surface
        limit = FOOT_MAX_STEP * self.radius
        for _ in range(40):
            h, hx, hy, hxx, hxy, hyy = surf.derivatives(x, y)
            dz = cz - h
            g1 = cx - x + dz * hx
            g2 = cy - y + dz * hy
            j11 = -1.0 - hx * hx + dz * hxx
            j12 = -hx * hy + dz * hxy
            j22 = -1.0 - hy * hy + dz * hyy
            det = j11 * j22 - j12 * j12
            if det.min() <= 1e-9 or j11.max() >= 0.0:
                k = int(np.argmin(det))
                raise Articulated3DError(
                    f'wheel centre ({cx[k]:.4g}, {cy[k]:.4g}, {cz[k]:.4g}) m: the terrain curves '
                    'more tightly than the wheel radius there (no single contact point)')
            step_x = (j12 * g2 - j22 * g1) / det
            step_y = (j12 * g1 - j11 * g2) / det
            # damped on rough ground: a full step can jump to another slope and oscillate
            big = np.hypot(step_x, step_y)
            shrink = np.where(big > limit, limit / np.maximum(big, 1e-300), 1.0)
            step_x, step_y = step_x * shrink, step_y * shrink
            x += step_x
            y += step_y
            if max(abs(step_x).max(), abs(step_y).max()) < FOOT_LINEAR:
                h = h + hx * step_x + hy * step_y
                hx, hy = hx + hxx * step_x + hxy * step_y, hy + hxy * step_x + hyy * step_y
                break
        else:
            raise Articulated3DError('the contact-point search did not converge (a wheel far '
                                     'from the terrain?)')
        pts = np.stack([x, y, h], axis=1)
        n = _unit_rows(np.stack([-hx, -hy, np.ones_like(hx)], axis=1))
        out = (pts, n, np.sum(n * (cw - pts), axis=1))
        self._feet_cache = (key, out)
        return out

    def contacts(self, pose: Pose) -> Contacts:
        """The four contacts at ``pose`` (``Contacts``, world frame)."""
        v = pose.vector() if isinstance(pose, Pose) else np.asarray(pose, dtype=float)
        return self._contacts(v)[0]

    def _contacts(self, v: np.ndarray, warm=None) -> tuple:
        rot = _rpy(v[3], v[4], v[5])
        geo = self.body_geometry(v[6], v[7])
        cw = geo[0] @ rot.T + v[:3]
        pts, n, dist = self._feet(cw, warm)
        aw = geo[1] @ rot.T
        b = _unit_rows(aw - np.sum(aw * n, axis=1)[:, None] * n)
        t = _cross(b, n)
        c = Contacts(centres=cw, points=pts, tangent=t, binormal=b, normal=n, axles=aw,
                     distance=dist)
        return c, rot, geo

    # -- the rolling constraints -------------------------------------------------------------
    def constraint_matrix(self, pose, _cache: Optional[tuple] = None) -> np.ndarray:
        """K (12, 12): row 3 i + (0, 1, 2) is contact i's (n, t, b) constraint of eq. (6),
        columns the rates (V (3, m/s), Omega (3, rad/s), theta_dot, gamma_dot, omega_1..4),
        base_link coordinates: K q_dot = (v_Ci . n_i, v_Ci . t_i, v_Ci . b_i)_i."""
        if _cache is None:
            v = pose.vector() if isinstance(pose, Pose) else np.asarray(pose, dtype=float)
            contacts, rot, geo = self._contacts(v)
        else:
            contacts, rot, geo = _cache
        centres, axles, s, zs, g, zr = geo
        # the frames in base_link
        d = np.stack([contacts.normal, contacts.tangent, contacts.binormal], axis=1) @ rot
        n_b = d[:, 0]
        cp = centres - self.radius * n_b                         # C_i, base_link
        k = np.zeros((4, 3, 12))
        k[:, :, 0:3] = d
        k[:, :, 3:6] = _cross(cp[:, None, :], d)     # d . (Omega x C) = Omega . (C x d)
        f = self._front_idx
        levers = np.stack([_cross(zs, cp[f] - s), _cross(zr, cp[f] - g)], axis=2)
        k[f, :, 6:8] = d[f] @ levers                 # d . (z x (C - origin)), theta and gamma
        spin = _cross(axles, -self.radius * n_b)     # a_i x (C_i - c_i)
        k[self._four, :, self._four + 8] = np.einsum('kij,kj->ki', d, spin)
        return k.reshape(12, 12)

    def _reduce(self, k: np.ndarray) -> np.ndarray:
        """The 10 kept rows of K: every n and t row, one lateral row per axle."""
        rows = [k[self._nt_rows]]
        for axle in (self.front, self.rear):
            left, right = (k[3 * i + 2] for i in axle)
            if self.lateral == 'mean':
                rows.append((0.5 * (left + right))[None])
            else:
                rows.append((left if self.lateral == 'left' else right)[None])
        return np.concatenate(rows)

    def _solve(self, k: np.ndarray) -> tuple:
        """(M (10, 2) with X = M Y, A (10, 10), B (10, 2), rank and condition of A); raises
        Articulated3DError when A is singular."""
        kr = self._reduce(k)
        a = kr[:, self._x_cols]
        b = -kr[:, self._y_cols]
        m, _, rank, sv = np.linalg.lstsq(a, b, rcond=None)
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else _INF
        if rank < a.shape[1]:
            raise Articulated3DError(f'the direct model is singular here (rank {rank} of '
                                     f'{a.shape[1]}, condition {cond:.3g})')
        return m, a, b, int(rank), cond

    def _rates(self, m: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The full 12-rate vector from X = M Y."""
        x = m @ y
        q = np.empty(12)
        q[self._x_cols] = x
        q[self._y_cols] = y
        return q

    def direct(self, pose: Pose, theta_rate: float, omega1: float) -> DirectSolution:
        """The direct kinematic model (seed 001 eqs. (7)-(8)) at ``pose``: the twist and the
        other joint rates for the steering rate ``theta_rate`` (rad/s) and the front left
        wheel's spin ``omega1`` (rad/s); see ``DirectSolution``."""
        y = np.array([float(theta_rate), float(omega1)])
        if not np.all(np.isfinite(y)):
            raise Articulated3DError(f'inputs must be finite, got {y.tolist()}')
        v = pose.vector() if isinstance(pose, Pose) else np.asarray(pose, dtype=float)
        cache = self._contacts(v)
        k = self.constraint_matrix(None, _cache=cache)
        m, a, b, rank, cond = self._solve(k)
        x = m @ y
        q = self._rates(m, y)
        slip = (k @ q).reshape(4, 3)[:, [1, 2, 0]]               # (t, b, n)
        return DirectSolution(V=q[0:3], Omega=q[3:6], gamma_rate=float(q[7]),
                              wheel_rates=q[8:12], theta_rate=float(q[6]), X=x, A=a, B=b,
                              residual=float(np.linalg.norm(a @ x - b @ y)), rank=rank,
                              condition=cond, slip=slip)

    # -- configuration rates -----------------------------------------------------------------
    @staticmethod
    def _pose_rates(v: np.ndarray, rot: np.ndarray, q: np.ndarray) -> np.ndarray:
        """d(state)/dt from the 12 rates q at state v (rotation rot)."""
        roll, pitch = v[3], v[4]
        wx, wy, wz = q[3:6]
        sr, cr = math.sin(roll), math.cos(roll)
        cp = math.cos(pitch)
        e = wy * sr + wz * cr
        out = np.empty(12)
        out[0:3] = rot @ q[0:3]
        out[3] = wx + e * math.tan(pitch)
        out[4] = wy * cr - wz * sr
        out[5] = e / cp
        out[6] = q[6]
        out[7] = q[7]
        out[8:12] = q[8:12]
        return out

    def _front_point(self, v: np.ndarray, rot: Optional[np.ndarray] = None) -> np.ndarray:
        rot = _rpy(v[3], v[4], v[5]) if rot is None else rot
        return (v[:3] + rot @ self._S)[:2]

    # -- projection and placement ------------------------------------------------------------
    def _project(self, v: np.ndarray, warm=None, iterations: int = 8) -> tuple:
        """Put the four wheels in contact: Gauss-Newton on (z, roll, pitch, gamma), x, y, yaw,
        theta and the wheel angles kept. Returns (state, iterations used, warm feet)."""
        v = v.copy()
        r = self.radius
        f = list(self.front)
        for it in range(iterations + 1):
            rot = _rpy(v[3], v[4], v[5])
            geo = self.body_geometry(v[6], v[7])
            cb = geo[0]
            cw = cb @ rot.T + v[:3]
            pts, n, dist = self._feet(cw, warm)
            warm = pts[:, :2] - cw[:, :2]
            e = dist - r
            if np.max(np.abs(e)) < PROJECTION_TOL:
                break
            if it == iterations:
                raise Articulated3DError(
                    f'the wheels cannot all touch the terrain at x = {v[0]:.3f}, y = '
                    f'{v[1]:.3f} m, yaw = {v[5]:.3f} rad (contact error {np.max(np.abs(e)):.2e} '
                    'm after the projection)')
            cr, sr = math.cos(v[3]), math.sin(v[3])
            rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
            rzy = rot @ rx.T
            jac = np.zeros((4, 4))
            jac[:, 0] = n[:, 2]
            jac[:, 1] = np.sum(n * (_cross([1.0, 0.0, 0.0], cb) @ rot.T), axis=1)
            jac[:, 2] = np.sum(n * (_cross([0.0, 1.0, 0.0], cb @ rx.T) @ rzy.T), axis=1)
            dc = _cross(geo[5], cb[f] - geo[4]) @ rot.T
            jac[f, 3] = np.sum(n[f] * dc, axis=1)
            try:
                step = np.linalg.solve(jac, -e)
            except np.linalg.LinAlgError:
                raise Articulated3DError('the contact projection is singular here') from None
            v[2] += step[0]
            v[3] += step[1]
            v[4] += step[2]
            v[7] += step[3]
        lo, hi = self.gamma_limits
        if not lo <= v[7] <= hi:
            raise Articulated3DError(
                f'at x = {v[0]:.3f}, y = {v[1]:.3f} m, yaw = {v[5]:.3f} rad the roll joint '
                f'{self.roll_joint} would need gamma = {v[7]:.4f} rad, beyond its limits '
                f'[{lo:g}, {hi:g}] rad: a wheel cannot touch the ground')
        return v, it, warm

    def placement(self, x: float, y: float, yaw: float, theta: float,
                  wheel_angles: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> Pose:
        """The static pose on the terrain with base_link at (x, y) (m, world), heading ``yaw``
        and steering angle ``theta`` (rad): elevation, roll, pitch and gamma such that each
        wheel sphere touches (Gauss-Newton from the plane through the ground under the wheels).
        Raises Articulated3DError off the terrain, for theta beyond its limits or where a wheel
        cannot touch."""
        vals = [float(x), float(y), float(yaw), float(theta)]
        if not all(math.isfinite(a) for a in vals):
            raise Articulated3DError(f'x, y, yaw, theta must be finite, got {vals}')
        self._check_theta(vals[3], where=f'at ({vals[0]:.3f}, {vals[1]:.3f}) m')
        c, _, _, _, _, _ = self.body_geometry(vals[3], 0.0)
        rz = _rpy(0.0, 0.0, vals[2])
        pts = c @ rz.T + [vals[0], vals[1], 0.0]
        ground = self.surface.derivatives(pts[:, 0], pts[:, 1])[0]
        # least-squares plane through the ground under the wheels, in body axes
        coeffs = np.linalg.lstsq(np.c_[np.ones(4), c[:, :2]], ground, rcond=None)[0]
        pitch = -math.atan(coeffs[1])
        roll = math.atan(coeffs[2] * math.cos(pitch))
        z0 = float(np.mean(ground - (c @ _rpy(roll, pitch, vals[2]).T)[:, 2])) + self.radius
        v = np.array([vals[0], vals[1], z0, roll, pitch, vals[2], vals[3], 0.0,
                      *[float(a) for a in wheel_angles]])
        v, _, _ = self._project(v, iterations=30)
        return Pose.from_vector(v)

    def place_front_point(self, xy: Sequence[float], yaw: float, theta: float) -> Pose:
        """``placement`` with the front point (the steering joint's origin, vertically
        projected; m, world) at ``xy`` instead of base_link."""
        target = np.asarray(xy, dtype=float)
        rz = _rpy(0.0, 0.0, float(yaw))
        base = target - (rz @ self._S)[:2]
        for _ in range(6):
            pose = self.placement(base[0], base[1], yaw, theta)
            err = target - self._front_point(pose.vector())
            if np.max(np.abs(err)) < 1e-10:
                break
            base = base + err
        return pose

    def _check_theta(self, theta: float, where: str):
        lo, hi = self.theta_limits
        if not lo <= theta <= hi:
            raise Articulated3DError(f'{where}: steering angle {theta:.4f} rad beyond the '
                                     f'limits [{lo:g}, {hi:g}] rad of {self.steering}')

    # -- integration -------------------------------------------------------------------------
    _FIELDS = ('s', 't', 'x', 'y', 'z', 'roll', 'pitch', 'yaw', 'theta', 'gamma',
               'wheel_angles', 'front', 'contact_points', 'contact_angles', 'lateral_slip',
               'residual', 'projection_iterations')

    def _record(self, out: dict, v: np.ndarray, s: float, t: float, info: tuple, iters: int):
        k, q, c, rot = info
        for key, val in zip(self._FIELDS[:10], (s, t, *v[:8])):
            out[key].append(float(val))
        viol = k @ q
        out['wheel_angles'].append(v[8:12].copy())
        out['front'].append(self._front_point(v, rot))
        out['contact_points'].append(c.points)
        out['contact_angles'].append(c.angles)
        out['lateral_slip'].append(viol[2::3].copy())
        out['residual'].append(float(np.linalg.norm(self._reduce(k) @ q)))
        out['projection_iterations'].append(iters)

    @staticmethod
    def _rk4(deriv, u: float, h: float, v: np.ndarray, k1: np.ndarray, warm) -> np.ndarray:
        """One classical RK4 step from state v at u, k1 = deriv(u, v) already known."""
        k2 = deriv(u + 0.5 * h, v + 0.5 * h * k1, warm)[0]
        k3 = deriv(u + 0.5 * h, v + 0.5 * h * k2, warm)[0]
        k4 = deriv(u + h, v + h * k3, warm)[0]
        return v + h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0

    def _rates_at(self, v: np.ndarray, warm) -> tuple:
        """(M, K, rank, contacts, rot) at state v: X = M Y."""
        contacts, rot, geo = self._contacts(v, warm)
        k = self.constraint_matrix(None, _cache=(contacts, rot, geo))
        m, _, _, rank, _ = self._solve(k)
        return m, k, rank, contacts, rot

    def integrate(self, start: Pose, t, theta_rate, omega1) -> Trajectory:
        """Integrate from ``start`` over the times ``t`` (N,) s with the inputs Y(t): the
        steering rate ``theta_rate`` (N,) rad/s and the front left wheel's spin ``omega1``
        (N,) rad/s, linear between samples; one RK4 step and one projection per interval
        (``start`` is projected onto the terrain first). Raises Articulated3DError off the
        terrain, beyond a joint limit, or for bad input."""
        t = np.asarray(t, dtype=float).reshape(-1)
        try:
            th = np.broadcast_to(np.asarray(theta_rate, dtype=float), t.shape)
            om = np.broadcast_to(np.asarray(omega1, dtype=float), t.shape)
        except ValueError:
            raise Articulated3DError('theta_rate and omega1 need one value per time (or one '
                                     'value)') from None
        if t.size < 1 or not (np.all(np.isfinite(t)) and np.all(np.isfinite(th))
                              and np.all(np.isfinite(om))):
            raise Articulated3DError('t, theta_rate and omega1 must be finite')
        if np.any(np.diff(t) <= 0):
            raise Articulated3DError('t must increase')
        min_rank = [10]

        def deriv(u, v, warm):
            y = np.array([np.interp(u, t, th), np.interp(u, t, om)])
            m, k, rank, c, rot = self._rates_at(v, warm)
            min_rank[0] = min(min_rank[0], rank)
            q = self._rates(m, y)
            return self._pose_rates(v, rot, q), (k, q, c, rot)

        return self._run(start, t, deriv, min_rank, time_axis=True)

    def _run(self, start: Pose, grid: np.ndarray, deriv, min_rank: list, time_axis: bool,
             speed: Optional[float] = None, theta_of=None) -> Trajectory:
        v = start.vector() if isinstance(start, Pose) else np.asarray(start, dtype=float)
        if v.shape != (12,) or not np.all(np.isfinite(v)):
            raise Articulated3DError('start must be a Pose (12 finite values)')
        self._check_theta(v[6], where='at the start')
        v, iters, warm = self._project(v, iterations=30)
        out = {key: [] for key in self._FIELDS}
        name = 't' if time_axis else 's'

        def stamp(u):
            if time_axis:
                return math.nan, u
            return u, (u / speed if speed else math.nan)

        rates, info = deriv(grid[0], v, warm)
        self._record(out, v, *stamp(grid[0]), info, iters)
        for i in range(1, grid.size):
            v = self._rk4(deriv, grid[i - 1], grid[i] - grid[i - 1], v, rates, warm)
            if theta_of is not None:        # a prescribed theta is an input, not integrated
                v[6] = theta_of(grid[i])
            self._check_theta(v[6], where=f'at {name} = {grid[i]:.4g}')
            v, iters, warm = self._project(v, warm)
            rates, info = deriv(grid[i], v, warm)
            self._record(out, v, *stamp(grid[i]), info, iters)
        arr = {key: np.array(val) for key, val in out.items()}
        arr['projection_iterations'] = arr['projection_iterations'].astype(int)
        return Trajectory(min_rank=min_rank[0], **arr)

    def follow_path(self, path, start: Optional[Pose] = None, theta0: float = 0.0,
                    theta=None, law: str = 'planar', track_length: float = 0.1,
                    ds: float = 0.01, speed: Optional[float] = None) -> Trajectory:
        """Drive the front point along a planar path (seed 001 sections 3-4).

        Args:
            path: (N, 2) m, world xy of the front point (the steering joint's origin,
                vertically projected), points a few cm apart; interpolated by a cubic spline.
            start: the initial Pose; default ``place_front_point`` at the path's start, heading
                along its tangent minus ``theta0``.
            theta0: rad, the initial steering angle (when ``start`` is None).
            theta: None: theta(s) from a steering law (``law``), integrated with the
                configuration; else (s_samples, theta_samples) (m, rad): a prescribed steering
                angle against the front point's arc length (monotone cubic interpolation; its
                derivative gives theta_dot in the RK4 stages, and theta is set to it after
                each step, so that no quadrature error accumulates in theta).
            law: the steering law, d(theta)/ds = k(s) - d(alpha)/ds with k the path's
                curvature (1/m) and alpha the platform's heading (rad). 'planar': the planar
                heading rate d(alpha)/ds = sin(theta) / l (seed 001 eq. (4), as
                ``rover_control.control.steering``), the paper's open loop. 'heading': the 3D
                model's own yaw rate per metre of s, which holds the heading changes the
                terrain makes (a rolling axle steps sideways by r d(roll) without slipping).
                'track': 'heading' plus a correction that holds the model's front point on the
                path, -2 psi / L - e / L^2 (psi: rad, the front point's direction of travel
                minus the path's; e: m, its offset to the left of the path; L =
                ``track_length``): the steering angle the 3D vehicle needs to follow this path
                (in 3D the front point does not travel exactly along alpha + theta).
                On level ground the three agree (with the vehicle on the path).
            track_length: m, the distance over which 'track' closes its errors.
            ds: m, the RK4 step in arc length.
            speed: m/s, the front point's horizontal speed, for the time stamps (optional).
        omega_1 at each step makes the front point move 1 m horizontally per metre of s.
        Returns the Trajectory at s = 0, ds, 2 ds, ... up to the path's length (s is the model's
        own front-point arc length, the path's parameter: the model's front point drifts off
        the path where its heading departs from the law's, as seed 001's figure 4 shows).
        Raises Articulated3DError when the steering angle leaves its limits, a wheel cannot
        touch, or off the terrain.
        """
        p = _Path(path)
        if law not in LAWS:
            raise Articulated3DError(f'law must be one of {LAWS}, got {law!r}')
        if not (math.isfinite(track_length) and track_length > 0.0):
            raise Articulated3DError(f'track_length must be positive, got {track_length}')
        if not (math.isfinite(ds) and ds > 0.0):
            raise Articulated3DError(f'ds must be positive, got {ds}')
        if speed is not None and not (math.isfinite(speed) and speed > 0.0):
            raise Articulated3DError(f'speed must be positive, got {speed}')
        if theta is not None:
            s_th, th_v = (np.asarray(a, dtype=float).reshape(-1) for a in theta)
            if (s_th.shape != th_v.shape or s_th.size < 2 or np.any(np.diff(s_th) <= 0)
                    or not np.all(np.isfinite(th_v))):
                raise Articulated3DError('theta must be (s, theta) finite arrays of one '
                                         'length, s increasing')
            th_spline = PchipInterpolator(s_th, th_v, extrapolate=True)
            th_rate = th_spline.derivative()
        if start is None:
            tau, _ = p.tangent_curvature(0.0)
            th0 = float(th_spline(0.0)) if theta is not None else float(theta0)
            start = self.place_front_point(p.point(0.0), math.atan2(tau[1], tau[0]) - th0, th0)
        n = int(math.floor(p.length / ds + 1e-9))
        grid = np.arange(n + 1) * ds
        if grid[-1] < p.length - 1e-9:
            grid = np.append(grid, p.length)
        l_ax = self.axle_distance
        s_pt = self._S
        min_rank = [10]

        def deriv(u, v, warm):
            m, k, rank, c, rot = self._rates_at(v, warm)
            min_rank[0] = min(min_rank[0], rank)
            # per unit input (theta_dot, omega_1): the front point's horizontal velocity
            # (V + Omega x S in world) and the yaw rate
            fp = (rot @ (m[0:3] + _cross(m[3:6].T, s_pt).T))[:2]
            # theta' = a0 + b0 omega_1' (rad/m)
            if theta is not None:
                a0, b0 = float(th_rate(u)), 0.0
            else:
                uc = min(max(u, 0.0), p.length)
                tau, kappa = p.tangent_curvature(uc)
                if law == 'planar':
                    a0, b0 = kappa - math.sin(v[6]) / l_ax, 0.0      # seed 001 eq. (4)
                else:
                    if law == 'track':
                        err = self._front_point(v, rot) - p.point(uc)
                        e = tau[0] * err[1] - tau[1] * err[0]         # left of the path
                        d = fp[:, 1]                                  # rolling direction
                        psi = math.atan2(tau[0] * d[1] - tau[1] * d[0], tau @ d)
                        kappa = kappa - 2.0 * psi / track_length - e / track_length ** 2
                    sr, cr = math.sin(v[3]), math.cos(v[3])
                    g = (m[4] * sr + m[5] * cr) / math.cos(v[4])      # yaw rate per input
                    a0, b0 = kappa / (1.0 + g[0]), -g[1] / (1.0 + g[0])
            # |a0 fp0 + omega (b0 fp0 + fp1)| = 1, the forward root
            va = a0 * fp[:, 0]
            vb = b0 * fp[:, 0] + fp[:, 1]
            a2, b2, c2 = vb @ vb, va @ vb, va @ va - 1.0
            disc = b2 * b2 - a2 * c2
            if a2 <= 0.0 or disc < 0.0:
                raise Articulated3DError(f'at s = {u:.4g} m the front point cannot move at unit '
                                         'speed (degenerate direct model)')
            om = (-b2 + math.sqrt(disc)) / a2
            q = self._rates(m, np.array([a0 + b0 * om, om]))
            return self._pose_rates(v, rot, q), (k, q, c, rot)

        return self._run(start, grid, deriv, min_rank, time_axis=False, speed=speed,
                         theta_of=None if theta is None else (lambda u: float(th_spline(u))))
