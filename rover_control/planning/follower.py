"""The path follower's law (issue 20, node ``path_follower``): pure pursuit of a planned path,
slowed for curvature and near the goal, with in-place turns where the vehicle can make them.

Frames and units: the path points and the vehicle pose (x, y in m, yaw in rad) are in the odom
frame (REP 103: x forward / east, y left, z up; yaw from +x, counter-clockwise); the pose is the
one odometry gives for base_link. The output is a body twist (v in m/s along base_link's x, w in
rad/s about its z, positive turning left), what the kinematics node takes on ``cmd_vel``; that
node still applies its own ``CommandLimits`` (clipping, acceleration ramps, command timeout:
``rover_control.control.kinematics.CommandShaper``). Times (t, odometry stamps) in s.

Why pure pursuit (Coulter 1992, "Implementation of the Pure Pursuit Path Tracking Algorithm",
CMU-RI-TR-92-01): it needs only the path's points (no path derivatives, so a polyline from a
``nav_msgs/Path`` is enough), its single gain is a length with a plain meaning (the lookahead
L_d: longer is smoother and cuts corners more, shorter tracks tighter and oscillates sooner),
it tracks a circular arc with no steady-state error, and its output is a curvature, which is
what both vehicle families limit (the articulated vehicle's steering bound is a curvature bound;
the six-wheel rover has none). A curvature-feedback law (Samson's) would need the path's
curvature and its derivative, noisy on a sampled plan.

The law, every step:

1. Progress. The nearest point of the path to the vehicle is sought only from the current
   progress s_p forward, within ``search_window`` (m) of arc length: s_n = argmin |P(s) - p| over
   s in [s_p, s_p + window], and s_p <- s_n. Progress never goes backwards and cannot jump to
   another branch of a path that crosses itself (a figure eight) or comes back near its start.
   The signed distance to that point is the cross-track error (m, positive: vehicle left of the
   path).
2. Lookahead point. G = P(min(s_n + L_d, L)), L the path's length (the goal once s_n + L_d >= L).
3. Curvature (Coulter, section 2): with G in the body frame (x_b forward, y_b left),
   d = |G - p|, alpha = atan2(y_b, x_b) its bearing,
       k = 2 sin(alpha) / d = 2 y_b / d^2    (1/m, the arc through the vehicle, tangent to its
                                                heading, that reaches G)
   clipped to |k| <= 1 / R_min for a vehicle whose smallest turning radius is R_min > 0.
4. G behind the vehicle (|alpha| > ``turn_angle``): sin(alpha) -> 0 there, and pure pursuit would
   drive away from it. A vehicle that turns in place (R_min = 0) turns in place, v = 0,
   w = sign(alpha) min(w_max, k_turn |alpha|), until |alpha| <= ``heading_tolerance`` (state
   'turning'); one that cannot gets the tightest allowed curvature, k = sign(alpha) / R_min, and
   never a pure rotation.
5. Speed:
       v = max(v_min, min(v_set, sqrt(a_lat / kappa), v_set D / D_slow)),   then
       v <- min(v, w_max / |k|)   (the yaw rate cap; it keeps the curvature),   w = v k,
   kappa = max(|k|, the path's largest |curvature| between s_n and the lookahead point), a_lat
   the lateral acceleration allowed (v^2 kappa <= a_lat), D = max(L - s_n, |goal - p|) the
   distance left, D_slow the ramp-down distance; v_min keeps the vehicle moving until it
   arrives. With R_min > 0, |w| = v |k| <= v / R_min always.
6. Arrival: |goal - p| <= ``goal_tolerance`` with at most L_d + goal_tolerance of the path left
   (a path ending where it started does not arrive at once): v = w = 0, state 'arrived', kept
   until a new path.
7. Stale odometry (t - stamp > ``odom_timeout``, or a non-finite pose): v = w = 0, state 'stale',
   progress kept.

For the articulated vehicle the smallest turning radius of its rear axle's midpoint is
R_min = l / tan(theta_max) (``articulated_min_radius``; l and theta_max from
``rover_control.planning.paths.steering_limits``, theta_max = 0.6 rad for articulated_4w).

Pure: numpy only (no rclpy).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from rover_control.model.settings import check, setting
from rover_control.planning.paths import reference_offset, steering_limits
from rover_control.vehicles import layout_of

STATES = ('idle', 'following', 'turning', 'arrived', 'stale')
_MIN_STEP = 1e-9                        # m: consecutive path points closer than this are merged


@dataclass(frozen=True)
class FollowerSettings:
    """The follower's tunables (the ``path_follower`` node's live parameters)."""

    speed: float = setting(0.1, 'set forward speed on a straight path', 'm/s', 0.01, 5.0)
    lookahead: float = setting(0.3, 'pure pursuit lookahead distance L_d along the path', 'm',
                               0.05, 10.0)
    max_lateral_accel: float = setting(0.01, 'lateral acceleration allowed, v^2 |k| (slows for '
                                       'curvature: at 0.1 m/s below a 1 m radius)', 'm/s^2',
                                       0.0001, 10.0)
    min_speed: float = setting(0.02, 'forward speed floor until arrival (the curvature and goal '
                               'slow-downs stop here; the yaw rate cap does not)', 'm/s', 0.0,
                               1.0)
    slowdown_distance: float = setting(0.3, 'distance to the goal over which the speed ramps '
                                       'down', 'm', 0.01, 10.0)
    goal_tolerance: float = setting(0.1, 'arrived within this distance of the goal', 'm',
                                    0.005, 5.0)
    turn_angle: float = setting(math.pi / 2, 'turn in place (vehicles that can) when the '
                                'lookahead point lies beyond this bearing', 'rad', 0.1, math.pi)
    heading_tolerance: float = setting(0.15, 'an in-place turn ends when the lookahead point '
                                       'lies within this bearing', 'rad', 0.01, 1.5)
    turn_gain: float = setting(1.0, 'in-place turn: yaw rate per rad of bearing', '1/s', 0.1,
                               20.0)
    max_yaw_rate: float = setting(0.5, 'largest commanded yaw rate', 'rad/s', 0.01, 10.0)
    odom_timeout: float = setting(0.5, 'stop when odometry is older than this', 's', 0.01, 10.0)
    search_window: float = setting(1.0, 'arc length ahead of the progress searched for the '
                                   'nearest path point', 'm', 0.05, 100.0)

    def validated(self) -> 'FollowerSettings':
        """``self`` after the range checks and heading_tolerance < turn_angle (ValueError)."""
        check(self)
        if not self.heading_tolerance < self.turn_angle:
            raise ValueError(f'heading_tolerance ({self.heading_tolerance:g} rad) must be below '
                             f'turn_angle ({self.turn_angle:g} rad)')
        return self


@dataclass(frozen=True)
class FollowerCommand:
    """One step's output. v (m/s), w (rad/s): the body twist for ``cmd_vel``. state: one of
    ``STATES``; reason: why, in words. cross_track_error: signed distance (m) from the path's
    nearest point, positive when the vehicle is left of the path. distance_to_goal: straight
    distance (m) to the path's last point. progress: arc length (m) of the nearest point;
    path_length (m). curvature: the commanded k (1/m). lookahead_point: G (x, y) in m, odom
    frame. NaN where there is no path or no fresh pose."""

    v: float
    w: float
    state: str
    reason: str
    cross_track_error: float = math.nan
    distance_to_goal: float = math.nan
    progress: float = math.nan
    path_length: float = math.nan
    curvature: float = math.nan
    lookahead_point: tuple = (math.nan, math.nan)


def follow_geometry(model) -> tuple:
    """(followed point (x, y) in base_link in m, smallest turning radius in m) of a vehicle:
    its ``paths.reference_offset`` and ``articulated_min_radius`` for an articulated vehicle,
    base_link's origin and 0 (it turns in place) for every other."""
    offset = reference_offset(model)
    if not hasattr(layout_of(model), 'axles'):
        return (0.0, 0.0), 0.0
    return (float(offset[0]), float(offset[1])), articulated_min_radius(*steering_limits(model))


def articulated_min_radius(axle_distance: float, steering_bound: float) -> float:
    """Smallest turning radius (m) of the rear axle's midpoint of an articulated vehicle:
    l / tan(theta_max), l the axle distance (m, > 0), theta_max the steering bound (rad, in
    (0, pi/2)).

    >>> round(articulated_min_radius(0.5, 0.6), 4)
    0.7308
    """
    l, bound = float(axle_distance), float(steering_bound)
    if not (math.isfinite(l) and l > 0):
        raise ValueError(f'axle_distance must be a positive length (m), got {axle_distance}')
    if not (math.isfinite(bound) and 0 < bound < math.pi / 2):
        raise ValueError(f'steering_bound must be in (0, pi/2) rad, got {steering_bound}')
    return l / math.tan(bound)


def polyline_curvature(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Curvature (1/m, positive turning left) at each vertex of a polyline: the circle through
    the vertex and its two neighbours (Menger curvature, 2 sin(turn) / |P(i-1)P(i+1)|); the end
    vertices take their neighbour's value; 0 for a two-point path."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    k = np.zeros(x.size)
    if x.size < 3:
        return k
    ax, ay = x[1:-1] - x[:-2], y[1:-1] - y[:-2]
    bx, by = x[2:] - x[1:-1], y[2:] - y[1:-1]
    cross = ax * by - ay * bx
    denom = np.hypot(ax, ay) * np.hypot(bx, by) * np.hypot(x[2:] - x[:-2], y[2:] - y[:-2])
    k[1:-1] = np.where(denom > 0, 2.0 * cross / np.maximum(denom, 1e-300), 0.0)
    k[0], k[-1] = k[1], k[-2]
    return k


class PathFollower:
    """Pure pursuit of one path at a time (see the module docstring for the law).

    min_turn_radius: the vehicle's smallest turning radius (m, >= 0); 0 for a vehicle that
    turns in place (the six-wheel rover), ``articulated_min_radius`` for the articulated one.

    >>> f = PathFollower()
    >>> f.set_path([0.0, 2.0], [0.0, 0.0])
    >>> c = f.step(0.0, 0.0, 0.0, 0.0, odom_stamp=0.0)
    >>> c.state, round(c.v, 3), round(c.w, 3)
    ('following', 0.1, 0.0)
    """

    def __init__(self, settings: FollowerSettings = FollowerSettings(),
                 min_turn_radius: float = 0.0):
        r = float(min_turn_radius)
        if not (math.isfinite(r) and r >= 0):
            raise ValueError(f'min_turn_radius must be a non-negative length (m), got '
                             f'{min_turn_radius}')
        self.min_turn_radius = r
        self.settings = settings.validated()
        self.clear()

    def set_settings(self, settings: FollowerSettings) -> None:
        """New tunables (a live parameter change); the path and progress are kept."""
        self.settings = settings.validated()

    def clear(self) -> None:
        """Forget the path (state 'idle')."""
        self._x = self._y = self._s = self._k = None
        self._progress = 0.0
        self._arrived = False
        self._turning = False

    @property
    def has_path(self) -> bool:
        return self._x is not None

    @property
    def progress(self) -> float:
        """Arc length (m) of the nearest path point found so far (0 without a path)."""
        return self._progress

    def set_path(self, xs, ys, curvature=None) -> None:
        """Follow the polyline (xs[i], ys[i]) (m, odom frame) from its first point; replaces any
        earlier path, resets the progress and the arrival. curvature: optional per-point path
        curvature (1/m; the planner's exact one), else from the points
        (``polyline_curvature``). Consecutive points closer than 1e-9 m are merged. Raises
        ValueError for mismatched, non-finite or fewer than 2 distinct points."""
        x = np.asarray(xs, dtype=float).ravel()
        y = np.asarray(ys, dtype=float).ravel()
        if x.shape != y.shape:
            raise ValueError(f'xs and ys differ in length: {x.size} and {y.size}')
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ValueError('path points must be finite')
        k = None
        if curvature is not None:
            k = np.asarray(curvature, dtype=float).ravel()
            if k.shape != x.shape or not np.all(np.isfinite(k)):
                raise ValueError('curvature needs one finite value per path point')
        if x.size:
            keep = np.concatenate(([True], np.hypot(np.diff(x), np.diff(y)) > _MIN_STEP))
            x, y = x[keep], y[keep]
            k = None if k is None else k[keep]
        if x.size < 2:
            raise ValueError(f'a path needs at least 2 distinct points, got {x.size}')
        self.clear()
        self._x, self._y = x, y
        self._s = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))))
        self._k = polyline_curvature(x, y) if k is None else k

    def _point_at(self, s: float) -> tuple:
        """(x, y) at arc length s (m, clipped to the path)."""
        s = min(max(s, 0.0), float(self._s[-1]))
        return float(np.interp(s, self._s, self._x)), float(np.interp(s, self._s, self._y))

    def _nearest(self, px: float, py: float) -> tuple:
        """(s, signed cross-track error) of the nearest point in [progress, progress + window]."""
        s, x, y = self._s, self._x, self._y
        lo, hi = self._progress, self._progress + self.settings.search_window
        i0 = max(0, int(np.searchsorted(s, lo, side='right')) - 1)
        i1 = min(s.size - 1, int(np.searchsorted(s, hi, side='right')))
        i1 = max(i1, i0 + 1)
        ax, ay = x[i0:i1], y[i0:i1]
        dx, dy = x[i0 + 1:i1 + 1] - ax, y[i0 + 1:i1 + 1] - ay
        seg = s[i0 + 1:i1 + 1] - s[i0:i1]
        t = np.clip(((px - ax) * dx + (py - ay) * dy) / (seg * seg), 0.0, 1.0)
        along = np.clip(s[i0:i1] + t * seg, lo, min(hi, float(s[-1])))
        t = (along - s[i0:i1]) / seg            # the window's ends cut the first / last segment
        qx, qy = ax + t * dx, ay + t * dy
        j = int(np.argmin(np.hypot(px - qx, py - qy)))
        cross = (dx[j] * (py - qy[j]) - dy[j] * (px - qx[j])) / seg[j]
        return float(along[j]), float(cross)

    def step(self, t: float, x: float, y: float, yaw: float,
             odom_stamp: Optional[float]) -> FollowerCommand:
        """The command at time t (s) for the pose (x, y in m, yaw in rad; odom frame) stamped
        ``odom_stamp`` (s, the odometry message's time; None: no odometry yet)."""
        st = self.settings
        if not self.has_path:
            return FollowerCommand(0.0, 0.0, 'idle', 'no path')
        length = float(self._s[-1])
        gx, gy = float(self._x[-1]), float(self._y[-1])
        if self._arrived:
            d = math.hypot(gx - x, gy - y) if math.isfinite(x) and math.isfinite(y) else math.nan
            return FollowerCommand(0.0, 0.0, 'arrived', 'goal reached; waiting for a new path',
                                   distance_to_goal=d, progress=self._progress,
                                   path_length=length)
        if odom_stamp is None:
            return FollowerCommand(0.0, 0.0, 'stale', 'no odometry yet', path_length=length)
        age = float(t) - float(odom_stamp)
        if not all(math.isfinite(v) for v in (age, x, y, yaw)):
            return FollowerCommand(0.0, 0.0, 'stale', 'non-finite odometry or time',
                                   progress=self._progress, path_length=length)
        if age > st.odom_timeout:
            return FollowerCommand(0.0, 0.0, 'stale', f'odometry {age:.2f} s old (timeout '
                                   f'{st.odom_timeout:g} s)', progress=self._progress,
                                   path_length=length)

        s_n, cte = self._nearest(x, y)
        self._progress = s_n
        d_goal = math.hypot(gx - x, gy - y)
        info = dict(cross_track_error=cte, distance_to_goal=d_goal, progress=s_n,
                    path_length=length)
        if d_goal <= st.goal_tolerance and length - s_n <= st.lookahead + st.goal_tolerance:
            self._arrived = True
            self._turning = False
            return FollowerCommand(0.0, 0.0, 'arrived', f'{d_goal:.3f} m from the goal '
                                   f'(tolerance {st.goal_tolerance:g} m)', **info)

        s_la = min(s_n + st.lookahead, length)
        lx, ly = self._point_at(s_la)
        dx, dy = lx - x, ly - y
        c, s = math.cos(yaw), math.sin(yaw)
        xb, yb = c * dx + s * dy, -s * dx + c * dy
        dist = math.hypot(xb, yb)
        alpha = math.atan2(yb, xb) if dist > 0 else 0.0
        side = 1.0 if alpha >= 0 else -1.0
        k_max = 1.0 / self.min_turn_radius if self.min_turn_radius > 0 else math.inf
        info['lookahead_point'] = (lx, ly)

        can_turn = self.min_turn_radius == 0.0
        if can_turn and ((self._turning and abs(alpha) > st.heading_tolerance)
                         or abs(alpha) > st.turn_angle):
            self._turning = True
            w = side * min(st.max_yaw_rate, st.turn_gain * abs(alpha))
            return FollowerCommand(0.0, w, 'turning', f'lookahead point at bearing '
                                   f'{math.degrees(alpha):.0f} deg: turning in place',
                                   curvature=math.inf * side, **info)
        self._turning = False
        if abs(alpha) > st.turn_angle:
            k = side * k_max
            reason = (f'lookahead point at bearing {math.degrees(alpha):.0f} deg: tightest '
                      f'turn (radius {self.min_turn_radius:g} m)')
        else:
            k = 2.0 * yb / (dist * dist) if dist > 0 else 0.0
            k = min(max(k, -k_max), k_max)
            reason = 'pure pursuit'

        i0 = int(np.searchsorted(self._s, s_n, side='left'))
        i1 = int(np.searchsorted(self._s, s_la, side='right'))
        kappa = abs(k)
        if i1 > i0:
            kappa = max(kappa, float(np.max(np.abs(self._k[i0:i1]))))
        v = st.speed
        if kappa > 0:
            v = min(v, math.sqrt(st.max_lateral_accel / kappa))
        v = min(v, st.speed * max(length - s_n, d_goal) / st.slowdown_distance)
        v = max(v, min(st.min_speed, st.speed))
        if k != 0:
            v = min(v, st.max_yaw_rate / abs(k))
        return FollowerCommand(v, v * k, 'following', reason, curvature=k, **info)
