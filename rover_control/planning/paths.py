"""The path geometry of seed 001's planner (Ben Amar et al. 1993, sections 3 and 6): a planar
C1 path through sub-goal points, its nominal headings, its deformations by heading offsets at
the sub-goals, and the steering check of each candidate.

Frame and units: the points P_0 (start) .. P_n (goal) are (x, y) in m in the world / odom
frame (REP 103: x east / forward, y left, z up; headings in rad from +x, counter-clockwise).
The path is the one the front axle's midpoint follows (the front point of the steering law,
``rover_control.control.steering``), projected on the horizontal plane (the seed projects on the
best-fit plane through the sub-goals; on the terrains here that plane is the horizontal one
within the terrain's slope).

Geometry (seed 001, section 3 "Path Representation" and section 6): between two consecutive
points a cubic polynomial curve (x(u), y(u)) whose end derivatives dP/du are set by the planner.
Here the curve is piecewise cubic Hermite (scipy ``CubicHermiteSpline``) over the chordal
parameter u (m): the knots are the cumulative chord lengths u_i = sum |P_j P_(j+1)|, and the
derivative at every point is the unit vector of the prescribed heading, dP/du(u_i) =
(cos psi_i, sin psi_i). Both neighbouring cubics take the same derivative at a shared point,
so the path is C1 with the prescribed heading at every point; the curvature may jump there
(the second derivative is not matched: the seed even allows a heading jump at a sub-goal, the
front axle turning freely while the vehicle is at rest; this path does not use that freedom).

Tangent magnitude: in each cubic's own parameter t = (u - u_i) / c_i in [0, 1] the end tangents
have the length c_i = |P_i P_(i+1)|, the chord. Why the chord: it is scale-free (the path of a
scaled set of points is the scaled path); with both headings along the chord it gives the
straight segment at unit speed (zero curvature, u = arc length); for a circular arc of angle
phi it is within phi^2 / 16 of the magnitude that best fits the circle (4 R tan(phi / 4)
against 2 R sin(phi / 2)), so a path whose headings are tangent to a circle stays close to it;
and |dP/du| = 1 at every point keeps u close to the arc length. A much longer tangent makes
loops, a much shorter one makes near-corners at the points (curvature peaks the steering law
cannot follow).

Nominal headings (seed 001, section 6, fig. 7): "Heading value at sub-goal point dP/du [is]
initially given parallel to (P(n-1)P(n+1)) line"; at the start the robot's current heading
(its path tangent) or, if unknown, along P_0P_1; at the goal along P_(n-1)P_n unless given.
"The deformation of this nominal path is obtained by varying heading values at sub-goal point":
``candidates`` adds a grid of offsets to the interior headings (optionally also the goal's).

Arc length: s(u) by 3-point Gauss-Legendre on sub-intervals of at most 0.05 m of u, inverted
by a cubic Hermite interpolation of u(s) through that table (with its exact derivative du/ds =
1 / |dP/du|) and one Newton step on s(u) (the arc length to a sample within 1e-11 m of scipy's
adaptive quad on the paths of the tests). Curvature in closed form from the cubic's derivatives,
k = (x' y'' - y' x'') / |r'|^3 (1/m, positive turning left).

Pure: numpy and scipy (no rclpy).
"""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import math
from typing import Optional, Sequence

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from rover_control.control.steering import integrate_steering, steady_steering
from rover_control.vehicles import layout_of, VehicleError

# m: consecutive points closer than this are coincident (no heading joins them)
MIN_CHORD = 1e-6
# rad: the heading offsets of ``candidates``, -40 .. 40 degrees in 8 degree steps (0 included,
# so the nominal path is one of the candidates)
DEFAULT_OFFSETS = tuple(float(v) for v in np.radians(np.linspace(-40.0, 40.0, 11)))

_TABLE_STEP = 0.05                       # m of u per Gauss-Legendre sub-interval, at most
_GL_X, _GL_W = np.polynomial.legendre.leggauss(3)
_TINY_SPEED = 1e-12                      # |dP/du| floor at a cusp (u(s) stays finite)


def _points(points) -> np.ndarray:
    """``points`` as an (N, 2) float array (m), N >= 2, finite, no coincident neighbours."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f'points must be a sequence of (x, y) pairs, got shape {pts.shape}')
    if pts.shape[0] < 2:
        raise ValueError(f'a path needs at least 2 points (start and goal), got {pts.shape[0]}')
    if not np.all(np.isfinite(pts)):
        raise ValueError('points must be finite')
    chords = np.hypot(*np.diff(pts, axis=0).T)
    bad = np.flatnonzero(chords < MIN_CHORD)
    if bad.size:
        raise ValueError(f'points {bad[0]} and {bad[0] + 1} coincide (closer than '
                         f'{MIN_CHORD:g} m): no heading joins them')
    return pts


def _angle(value, what: str) -> Optional[float]:
    if value is None:
        return None
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{what} must be finite, got {value}')
    return value


def nominal_headings(points, start_heading: Optional[float] = None,
                     goal_heading: Optional[float] = None) -> np.ndarray:
    """The nominal heading (rad, world frame, from +x counter-clockwise) at every point
    (seed 001, section 6, fig. 7).

    Interior sub-goal P_i: parallel to P_(i-1)P_(i+1). Start: ``start_heading`` (the robot's
    current path tangent: its yaw plus its steering angle, the yaw when the steering is
    centred) or, if None, along P_0P_1. Goal: ``goal_heading`` or, if None, along
    P_(n-1)P_n. The sequence is unwrapped (neighbours differ by less than pi).

    Raises ValueError for fewer than 2 points, coincident neighbours, non-finite input, or
    an interior point whose neighbours coincide (the path turns back: P_(i-1)P_(i+1) has no
    direction).

    >>> np.degrees(nominal_headings([(0, 0), (1, 1), (2, 0)])).round(6).tolist()
    [45.0, 0.0, -45.0]
    """
    pts = _points(points)
    start_heading = _angle(start_heading, 'start_heading')
    goal_heading = _angle(goal_heading, 'goal_heading')
    n = pts.shape[0] - 1
    out = np.empty(n + 1)
    across = pts[2:] - pts[:-2]
    gone = np.flatnonzero(np.hypot(*across.T) < MIN_CHORD)
    if gone.size:
        raise ValueError(f'the neighbours of sub-goal {gone[0] + 1} coincide: the path turns '
                         f'back there and P(i-1)P(i+1) gives no heading; add a point')
    out[1:n] = np.arctan2(across[:, 1], across[:, 0])
    first, last = pts[1] - pts[0], pts[n] - pts[n - 1]
    out[0] = math.atan2(first[1], first[0]) if start_heading is None else start_heading
    out[n] = math.atan2(last[1], last[0]) if goal_heading is None else goal_heading
    keep = out[0]
    out = np.unwrap(out)
    return out + (keep - out[0])     # unwrap keeps out[0]; this keeps the given start exactly


@dataclass(frozen=True)
class PathSamples:
    """A path sampled at equal arc-length steps.

    s: arc length from the start (m), s[0] = 0, s[-1] = the path's length. u: the chordal
    parameter there (m). x, y: position (m, world frame). heading: the path tangent's direction
    (rad, unwrapped, heading[0] equal to the start heading). curvature: k = d(heading)/ds (1/m,
    positive turning left). All 1-D of one length.
    """

    s: np.ndarray
    u: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray

    @property
    def length(self) -> float:
        """The path's length (m)."""
        return float(self.s[-1])

    def every(self, step: int) -> 'PathSamples':
        """Every ``step``-th sample (the last one included when the count allows it)."""
        arrays = (self.s, self.u, self.x, self.y, self.heading, self.curvature)
        return PathSamples(*(a[::step] for a in arrays))


class HermitePath:
    """A planar C1 path of cubic Hermite pieces through ``points`` with the heading
    ``headings[i]`` (rad) at ``points[i]`` (m, world frame): see the module docstring for the
    parameter (chordal, u in m) and the tangent magnitude (the chord).

    Raises ValueError for fewer than 2 points, coincident neighbours, non-finite input or a
    heading count that differs from the point count.

    >>> p = HermitePath([(0, 0), (3, 4)], [math.atan2(4, 3)] * 2)
    >>> round(p.length, 12)
    5.0
    """

    def __init__(self, points, headings):
        pts = _points(points)
        psi = np.asarray(headings, dtype=float)
        if psi.shape != (pts.shape[0],):
            raise ValueError(f'one heading per point: {pts.shape[0]} points, headings of '
                             f'shape {psi.shape}')
        if not np.all(np.isfinite(psi)):
            raise ValueError('headings must be finite')
        self.points = pts
        self.headings = psi
        chords = np.hypot(*np.diff(pts, axis=0).T)
        self.knots = np.concatenate(([0.0], np.cumsum(chords)))
        tangents = np.column_stack((np.cos(psi), np.sin(psi)))
        self._r = CubicHermiteSpline(self.knots, pts, tangents, axis=0)
        self._arc_table(chords)

    def _arc_table(self, chords: np.ndarray) -> None:
        """s at the ends of sub-intervals of u (Gauss-Legendre), and a first inverse u(s): a
        Hermite cubic through them with the exact du/ds = 1 / |dP/du|."""
        counts = np.maximum(1, np.ceil(chords / _TABLE_STEP)).astype(int)
        starts = np.repeat(self.knots[:-1], counts)
        steps = np.repeat(chords / counts, counts)
        local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        ub = np.append(starts + local * steps, self.knots[-1])
        sb, speed = self._arc_from(ub[:-1], ub[1:], extra=ub)
        self._ub, self._sb = ub, np.concatenate(([0.0], np.cumsum(sb)))
        self._length = float(self._sb[-1])
        self._u_of_s = CubicHermiteSpline(self._sb, ub, 1.0 / np.maximum(speed, _TINY_SPEED))

    def _arc_from(self, a: np.ndarray, b: np.ndarray, extra: np.ndarray) -> tuple:
        """The arc lengths (m) from u = a to u = b (arrays, 3-point Gauss-Legendre), and
        |dP/du| at ``extra`` (one evaluation of the derivative for both)."""
        half = 0.5 * (b - a)
        nodes = (a + half)[:, None] + half[:, None] * _GL_X
        d = self._r(np.concatenate((nodes.ravel(), extra)), 1)
        speed = np.hypot(d[:, 0], d[:, 1])
        m = nodes.size
        return half * (speed[:m].reshape(nodes.shape) @ _GL_W), speed[m:]

    def u_at(self, s) -> np.ndarray:
        """The chordal parameter u (m) at arc length(s) ``s`` (m, clipped to [0, length]): the
        Hermite inverse, then one Newton step on s(u) (error below 1e-9 m)."""
        s = np.clip(np.asarray(s, dtype=float).ravel(), 0.0, self._length)
        u = np.clip(self._u_of_s(s), 0.0, self.knots[-1])
        j = np.clip(np.searchsorted(self._ub, u, side='right') - 1, 0, self._ub.size - 2)
        part, speed = self._arc_from(self._ub[j], u, extra=u)
        u = u - (self._sb[j] + part - s) / np.maximum(speed, _TINY_SPEED)
        return np.clip(u, 0.0, self.knots[-1])

    @classmethod
    def nominal(cls, points, start_heading: Optional[float] = None,
                goal_heading: Optional[float] = None) -> 'HermitePath':
        """The nominal path of seed 001: headings from ``nominal_headings``."""
        return cls(points, nominal_headings(points, start_heading, goal_heading))

    @property
    def length(self) -> float:
        """The path's arc length (m)."""
        return self._length

    def position(self, u) -> np.ndarray:
        """(x, y) (m) at chordal parameter(s) ``u`` (m, in [0, knots[-1]]): shape (..., 2)."""
        return self._r(u)

    def derivative(self, u, order: int = 1) -> np.ndarray:
        """d^order P / du^order at ``u`` (m^(1 - order)), order 1 or 2: shape (..., 2). At a
        knot the second derivative is the following cubic's (it may jump there)."""
        if order in (1, 2):
            return self._r(u, order)
        raise ValueError(f'order must be 1 or 2, got {order}')

    def sample(self, ds: float) -> PathSamples:
        """Samples at equal arc-length steps of at most ``ds`` (m, > 0): ceil(L / ds) steps of
        L / ceil(L / ds), both ends included."""
        ds = float(ds)
        if not (math.isfinite(ds) and ds > 0):
            raise ValueError(f'ds must be a positive length (m), got {ds}')
        return self.sample_steps(max(1, math.ceil(self._length / ds - 1e-9)))

    def sample_steps(self, steps: int) -> PathSamples:
        """Samples at ``steps`` (>= 1) equal arc-length steps, both ends included."""
        steps = int(steps)
        if steps < 1:
            raise ValueError(f'steps must be >= 1, got {steps}')
        s = np.linspace(0.0, self._length, steps + 1)
        u = self.u_at(s)
        u[0], u[-1] = 0.0, self.knots[-1]
        p, d, dd = self._r(u), self._r(u, 1), self._r(u, 2)
        speed = np.maximum(np.hypot(d[:, 0], d[:, 1]), _TINY_SPEED)
        k = (d[:, 0] * dd[:, 1] - d[:, 1] * dd[:, 0]) / speed ** 3
        heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        heading += 2.0 * math.pi * round((self.headings[0] - heading[0]) / (2.0 * math.pi))
        return PathSamples(s=s, u=u, x=p[:, 0], y=p[:, 1], heading=heading, curvature=k)


@dataclass(frozen=True)
class Candidate:
    """One deformation of the nominal path: ``offsets`` (rad) added to the nominal headings of
    the varied points (the sub-goals P_1 .. P_(n-1) in order, then the goal if it varies),
    and the resulting ``path``."""

    offsets: tuple
    path: HermitePath


def candidate_count(n_points: int, n_offsets: int, vary_goal: bool = False) -> int:
    """How many paths ``candidates`` makes: n_offsets ** (sub-goals + goal if it varies)."""
    return int(n_offsets) ** (max(0, int(n_points) - 2) + bool(vary_goal))


def candidates(points, offsets: Sequence[float] = DEFAULT_OFFSETS,
               start_heading: Optional[float] = None, goal_heading: Optional[float] = None,
               vary_goal: bool = False) -> list:
    """The candidate paths of seed 001's planner (section 6): the nominal path (headings
    from ``nominal_headings``) deformed by heading offsets (rad) at the sub-goals, every
    combination of ``offsets`` over the interior points (and over the goal when
    ``vary_goal``); the start heading is the robot's and never varies.

    A full grid, because it is deterministic (the same points give the same candidates, in
    the same order), it is the seed's "set of paths, which keep close the nominal one",
    scanned, its size is known beforehand (``candidate_count``: 11 offsets and 2 sub-goals
    give 121 paths, 3 sub-goals 1331) and its members are independent (easy to split across
    workers). Its size grows as len(offsets) ** sub-goals: thin the offsets for many
    sub-goals. With 0 among the offsets (the default, -40 .. 40 degrees in 8 degree steps)
    the all-zero candidate is the nominal path.

    Returns a list of ``Candidate`` in ``itertools.product`` order (the last varied point's
    offset changes fastest).
    """
    base = nominal_headings(points, start_heading, goal_heading)
    offs = np.asarray(offsets, dtype=float)
    if offs.ndim != 1 or offs.size == 0 or not np.all(np.isfinite(offs)):
        raise ValueError('offsets must be a non-empty 1-D sequence of finite angles (rad)')
    n = base.size - 1
    varied = list(range(1, n)) + ([n] if vary_goal else [])
    out = []
    for combo in itertools.product(offs.tolist(), repeat=len(varied)):
        psi = base.copy()
        psi[varied] += combo
        out.append(Candidate(offsets=tuple(combo), path=HermitePath(points, psi)))
    return out


@dataclass(frozen=True)
class SteeringCheck:
    """Seed 001's steering condition along one path, for a steered front axle.

    samples: the path at the integration grid (step at most ds). theta: the steering angle
    (rad) there, from the law d(theta)/ds = k(s) - sin(theta)/l (seed 001, eq. (4), RK4).
    peak, peak_s: max |theta| (rad) and where (m). max_kl: max |k l| over the path (sampled
    at half steps). bound, margin: the steering limit and the margin kept from it (rad).
    within_bound: peak <= bound - margin. holdable: |k l| < 1 everywhere (where |k l| >= 1
    no steering angle holds the curvature: the rear axle would sit at or beyond the turning
    centre). feasible: both.
    """

    samples: PathSamples
    theta: np.ndarray
    peak: float
    peak_s: float
    max_kl: float
    bound: float
    margin: float
    within_bound: bool
    holdable: bool

    @property
    def feasible(self) -> bool:
        return self.within_bound and self.holdable


def check_articulated(path: HermitePath, axle_distance: float, steering_bound: float,
                      margin: float = 0.05, ds: float = 0.05,
                      theta0: Optional[float] = None) -> SteeringCheck:
    """Integrate seed 001's steering law along ``path`` for a vehicle with a steered front
    axle (``rover_control.control.steering.integrate_steering``, RK4) and compare the
    steering angle with its bound.

    axle_distance: l (m, > 0), ``layout_of(model).axles().axle_distance``. steering_bound:
    the steering joint's limit |theta| <= bound (rad, > 0; 0.60 for articulated_4w, see
    ``steering_limits``). margin: kept from the bound (rad, >= 0, < bound). ds: the RK4 step
    (m, at most; equal steps); the curvature is evaluated exactly at the steps' ends and
    midpoints (the path is sampled at ds / 2). theta0: the steering angle at the start (rad);
    None: the steady angle asin(k(0) l) of the start curvature (no transient; the seed notes
    the front axle turns freely at rest), or 0 when |k(0) l| >= 1.

    Discrete check: a curvature peak narrower than ds / 2 between samples can be missed.
    """
    l, bound, margin = float(axle_distance), float(steering_bound), float(margin)
    if not (math.isfinite(l) and l > 0):
        raise ValueError(f'axle_distance must be a positive length (m), got {axle_distance}')
    if not (math.isfinite(bound) and bound > 0):
        raise ValueError(f'steering_bound must be a positive angle (rad), got {steering_bound}')
    if not (math.isfinite(margin) and 0 <= margin < bound):
        raise ValueError(f'margin must be in [0, steering_bound), got {margin}')
    ds = float(ds)
    if not (math.isfinite(ds) and ds > 0):
        raise ValueError(f'ds must be a positive length (m), got {ds}')
    steps = max(1, math.ceil(path.length / ds - 1e-9))
    fine = path.sample_steps(2 * steps)
    coarse = fine.every(2)
    k = fine.curvature.tolist()
    last = len(k) - 1
    inv_half = 2.0 * steps / fine.length

    def curvature(s: float) -> float:
        # RK4 asks only at the grid and its midpoints: the samples of ``fine``
        i = int(s * inv_half + 0.5)
        return k[i if i < last else last]

    if theta0 is None:
        theta0 = steady_steering(k[0], l) or 0.0
    theta0 = _angle(theta0, 'theta0')
    theta = integrate_steering(coarse.s, curvature, theta0, l)
    i = int(np.argmax(np.abs(theta)))
    peak = float(abs(theta[i]))
    max_kl = float(np.max(np.abs(fine.curvature))) * l
    return SteeringCheck(samples=coarse, theta=theta, peak=peak, peak_s=float(coarse.s[i]),
                         max_kl=max_kl, bound=bound, margin=margin,
                         within_bound=peak <= bound - margin, holdable=max_kl < 1.0)


@dataclass(frozen=True)
class TurningCheck:
    """The turning condition of a vehicle that can turn in place (the six-wheel rover):
    ``radius`` the path's smallest radius of curvature (m, inf for a straight path),
    ``min_radius`` the vehicle's (m), ``feasible`` radius >= min_radius."""

    radius: float
    min_radius: float
    feasible: bool


def check_turning_radius(path: HermitePath, min_radius: float = 0.0,
                         ds: float = 0.05) -> TurningCheck:
    """The path's smallest radius of curvature (sampled every ds m) against ``min_radius``
    (m, >= 0; 0: any path, the rover turns in place)."""
    r = float(min_radius)
    if not (math.isfinite(r) and r >= 0):
        raise ValueError(f'min_radius must be a non-negative length (m), got {min_radius}')
    kmax = float(np.max(np.abs(path.sample(ds).curvature)))
    radius = 1.0 / kmax if kmax > 0 else math.inf
    return TurningCheck(radius=radius, min_radius=r, feasible=kmax * r <= 1.0)


def steering_limits(model) -> tuple:
    """(axle_distance l in m, steering bound in rad) of an articulated vehicle (a
    ``RoverModel`` of layout ``articulated``): l from its axles, the bound the smaller
    magnitude of its steering joint's lower and upper limits. Raises VehicleError otherwise."""
    layout = layout_of(model)
    if not hasattr(layout, 'axles'):
        raise VehicleError(f'{model.name}: layout {layout.name} has no steered axle (seed '
                           f'001: the steering law needs the articulated layout)')
    axles = layout.axles()
    joint = model.joints[axles.steering]
    if joint.lower is None or joint.upper is None or not joint.lower < 0 < joint.upper:
        raise VehicleError(f'{model.name}: steering joint {joint.name} needs limits '
                           f'lower < 0 < upper, has {joint.lower}, {joint.upper}')
    return axles.axle_distance, float(min(-joint.lower, joint.upper))


def reference_offset(model) -> np.ndarray:
    """(x, y) in base_link (m) of the vehicle's reference point, the point its path is planned
    for and followed by: the steering joint's origin at zero joint angles for an articulated
    vehicle (the front point of seed 001's steering law), else base_link's origin (0, 0)."""
    layout = layout_of(model)
    if not hasattr(layout, 'axles'):
        return np.zeros(2)
    origin, _ = model.joint_frames({})[layout.axles().steering]
    return np.array(origin[:2], dtype=float)


def reference_point(x: float, y: float, yaw: float, offset) -> tuple:
    """The reference point (x, y) in odom (m) of base_link at (x, y, yaw) (m, rad), ``offset``
    its ``reference_offset``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return x + c * offset[0] - s * offset[1], y + s * offset[0] + c * offset[1]
