"""The static pose of a vehicle on a terrain surface, for many poses at once: the planner's
3D kinematic model of a pose on a candidate path (seed 001, Ben Amar et al. 1993, section 4;
the seed integrates the rolling constraints along the path, the planner needs the pose at
samples of many paths, and a static placement gives it directly).

What it solves. Given, per pose, the horizontal position (x, y) of a reference point fixed in
base_link, the platform yaw and the steering angles, find the elevation, roll, pitch and the
passive joint angles such that every wheel touches the ground. Each wheel is a sphere of the
wheel radius r (the plant's wheels collide as spheres, ``wheel.collision: sphere``; the
description's cylinders are refused): it touches when its centre c_i lies at the distance r
from the surface along the surface normal at the foot point C_i, c_i = C_i + r n_i.

Frames and units. World: the terrain's frame (REP 103, z up), the surface z = h(x, y) a
``rover_control.vehicles.articulated_3d.Surface``. base_link: the vehicle file's; its pose is
(x, y, z, roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll) (URDF fixed axes). m, rad.

Unknowns u = (z_ref, roll, pitch, q_free): the reference point's world height, the attitude,
and one coordinate per independent passive freedom. Gear constraints (``kind: gear``,
q_a = ratio q_b: the six-wheel rover's rocker differential) make q_a follow q_b, so the two
rockers are one unknown; every other passive joint is its own. Equations: per wheel
e_i = n_i . (c_i - C_i) - r = 0 (the signed distance of the centre to the surface, minus r).
The six-wheel rover has 6 equations for 6 unknowns (z, roll, pitch, the differential, two
bogies), the articulated vehicle 4 for 4 (z, roll, pitch, the roll joint gamma): square
systems. A vehicle with more wheels than freedoms (a rigid four-wheeler) has a least-squares
answer, and is reported as 'no_contact' where a wheel cannot touch.

Gauss-Newton with the exact Jacobian of a distance: d e_i / d u = n_i . d c_i / d u (the
derivative of the distance to a smooth surface with respect to the point is the unit normal at
its foot), with
    c_i = [x_ref, y_ref, z_ref] + R (c_i^b(q) - ref),
    dc/dz = e_z,  dc/droll = R (e_x x v),  dc/dpitch = Rz Ry (e_y x Rx v),  v = c^b - ref,
    dc/dq_f = R sum_j B_jf a_j x (c^b - o_j)
(the product-of-exponentials columns of ``RoverModel.point_jacobian``: a_j, o_j the joint's
axis and origin in base_link at the current angles, for joints on the wheel's chain; B the
gear map from free coordinates to passive joints). The start: roll, pitch and height of the
least-squares plane through the ground under the wheels at zero suspension angles (as
``Articulated3D.placement``). Every pose of the batch is one small system; all are stepped
together in numpy (the forward kinematics of the tree as arrays over the poses), and each
stops when its largest contact error is below ``tolerance``. Foot points: Newton's method on
the foot-point condition (c - P) . dP/dx = (c - P) . dP/dy = 0, P = (x, y, h(x, y)), with the
surface's exact second derivatives, warm-started from the previous iteration's offsets
(``Articulated3D._feet``'s method, over all wheels of all poses at once).

The articulated vehicle's reference is its front point (the steering joint's origin, fixed on
the platform: the point whose path the steering law steers, ``planning.paths``); any other
vehicle's is base_link's origin. The result agrees with ``Articulated3D.placement`` (tested to
1e-8 m and rad), which this generalises to any tree with gear constraints.

Refused with ``PlacementError``: closed loops (``kind: point`` constraints, the five-wheel
rover's four-bar forks: their passive angles follow from loop closure at every pose, a
Newton solve per pose inside this one, not done here), sprung passive joints (the five-wheel
rover's back leg: its deflection needs the contact forces, a statics problem inside the
kinematic one), wheels that are not spheres. Per pose, without raising (``Placements.reason``):
'off_terrain' (a wheel or its foot point outside the surface's bounds), 'curvature' (the
terrain curves more tightly than the wheel there: no single contact point), 'no_contact' (the
iteration did not bring every wheel to the ground: a wheel hangs, or the attitude would pass
60 degrees), 'joint_limit' (a passive joint beyond its limits: the suspension cannot reach).

Pure: numpy (no rclpy).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

from rover_control.model.description import RoverModel
from rover_control.model.spatial import rpy_matrix
from rover_control.vehicles.articulated_3d import as_surface

REASONS = ('off_terrain', 'curvature', 'no_contact', 'joint_limit')
TOLERANCE = 1e-9          # m, largest contact error a converged pose keeps
MAX_TILT = math.radians(60.0)   # rad, roll or pitch beyond this is no placement
_FOOT_LINEAR = 1e-6       # m, a foot-point Newton step this small finishes to first order
_FOOT_ITERATIONS = 30
_STEP_ANGLE = 0.3         # rad, largest Gauss-Newton step of an angle
_STEP_Z = 0.2             # m, largest Gauss-Newton step of the height


class PlacementError(ValueError):
    """The vehicle cannot be placed by this model (closed loops, springs, non-sphere wheels)
    or the input is malformed; the message says which and why."""


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (broadcast), without numpy.cross's overhead."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rpy_batch(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(P, 3, 3) R = Rz(yaw) Ry(pitch) Rx(roll), base_link -> world, for arrays of angles."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    out = np.empty(np.shape(roll) + (3, 3))
    out[..., 0, 0] = cy * cp
    out[..., 0, 1] = cy * sp * sr - sy * cr
    out[..., 0, 2] = cy * sp * cr + sy * sr
    out[..., 1, 0] = sy * cp
    out[..., 1, 1] = sy * sp * sr + cy * cr
    out[..., 1, 2] = sy * sp * cr - cy * sr
    out[..., 2, 0] = -sp
    out[..., 2, 1] = cp * sr
    out[..., 2, 2] = cp * cr
    return out


@dataclass(frozen=True)
class Placements:
    """A batch of P placed poses (world frame unless named; n wheels in the vehicle's order).

    ok: (P,) bool. reason: per pose '' or one of ``REASONS``; detail: words for it.
    position: (P, 3) m, base_link's origin. rpy: (P, 3) rad, roll, pitch, yaw.
    joints: {joint name: (P,) rad} for the steering and passive joints (the angles of the
    pose; gear-coupled joints included). centres, points, normals, axles: (P, n, 3) the wheel
    centres (m), contact points C_i (m), upward unit surface normals and unit wheel axles.
    error: (P,) m, the largest |distance - r| left. iterations: (P,) Gauss-Newton steps taken.
    Values of a pose that is not ok are those of the last iterate (not meaningful).
    """

    ok: np.ndarray
    reason: tuple
    detail: tuple
    position: np.ndarray
    rpy: np.ndarray
    joints: dict
    centres: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    axles: np.ndarray
    error: np.ndarray
    iterations: np.ndarray

    def __len__(self) -> int:
        return int(self.ok.size)

    def rotation(self, k: int) -> np.ndarray:
        """(3, 3) base_link -> world rotation of pose k."""
        return rpy_matrix(self.rpy[k])

    def q(self, k: int) -> dict:
        """{joint name: rad} of pose k (steering and passive joints)."""
        return {name: float(v[k]) for name, v in self.joints.items()}


class _Batch:
    """Working arrays of the poses still iterating."""

    def __init__(self, **kw):
        self.__dict__.update(kw)


class Placer:
    """Static placement of ``model`` on ``terrain`` (module docstring).

    Args:
        model: the vehicle (``RoverModel``), wheels colliding as spheres.
        terrain: a ``Surface`` (``PlaneSurface``, ``SplineSurface``) or a ``BSplineTerrain``.
        reference: 'auto' (the articulated vehicle's front point, the steering joint's origin,
            when the vehicle has one steering joint on base_link shared by several wheels;
            else base_link's origin), 'base' (base_link's origin), or a point (3,) fixed in
            base_link (m).
        tolerance: m, the contact error a pose must reach.
        max_iterations: Gauss-Newton steps per pose at most.

    ``steering_joints``: the order of the steering angles ``place`` takes (the vehicle's
    steering channels, ``RoverModel.steering_channels``). Raises PlacementError for a vehicle
    it cannot place (closed loops, springs, non-sphere wheels).

    Example::

        >>> placer = Placer(load_rover('rocker_bogie_6w'), PlaneSurface())
        >>> p = placer.place([0.0], [0.0], [0.0], np.zeros((1, 4)))
        >>> bool(p.ok[0]), round(float(p.position[0, 2]), 6)     # base 0.20 m above flat ground
        (True, 0.2)
    """

    def __init__(self, model: RoverModel, terrain, reference='auto',
                 tolerance: float = TOLERANCE, max_iterations: int = 30):
        self.model = model
        self.surface = as_surface(terrain)
        self.radius = float(model.wheel_radius)
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        if not (self.tolerance > 0.0 and self.max_iterations >= 1):
            raise PlacementError('tolerance must be > 0 m and max_iterations >= 1')
        if model.wheel_collision != 'sphere':
            raise PlacementError(f'{model.name}: wheels collide as {model.wheel_collision!r}; '
                                 'the placement assumes spheres of the wheel radius')
        loops = [c.name for c in model.constraints if c.kind == 'point']
        if loops:
            raise PlacementError(
                f'{model.name}: closed loops ({", ".join(loops)}: point constraints, e.g. '
                'four-bar forks) are not supported by this placement: their passive angles '
                'follow from loop closure at every pose (not implemented)')
        sprung = [n for n, j in model.joints.items() if j.kind == 'passive' and j.sprung]
        if sprung:
            raise PlacementError(f'{model.name}: sprung passive joints {sprung} deflect with '
                                 'the contact forces; the static placement does not model them')
        self._structure(model)
        self.reference = self._reference(reference)

    # -- structure ---------------------------------------------------------------------------
    def _structure(self, m: RoverModel):
        self.steering_joints = tuple(c.joint for c in m.steering_channels)
        self.passive_joints = tuple(n for n, j in m.joints.items() if j.kind == 'passive')
        passive = {n: k for k, n in enumerate(self.passive_joints)}
        # gear map: q_passive = B q_free, each gear q_a = ratio q_b makes a follow b
        follows = {}
        for con in m.constraints:
            a, b = con.joints
            if a not in passive or b not in passive:
                raise PlacementError(f'{m.name}: gear {con.name} must join two passive joints, '
                                     f'joins {con.joints}')
            if a in follows or b in follows:
                raise PlacementError(f'{m.name}: joint {a if a in follows else b} is in two '
                                     'gears (chains of gears are not supported)')
            follows[a] = (b, con.ratio)
        self.free_joints = tuple(n for n in self.passive_joints if n not in follows)
        free = {n: k for k, n in enumerate(self.free_joints)}
        b_map = np.zeros((len(self.passive_joints), len(self.free_joints)))
        for name, k in passive.items():
            if name in follows:
                lead, ratio = follows[name]
                if lead in follows:
                    raise PlacementError(f'{m.name}: gear chain at {name} is not supported')
                b_map[k, free[lead]] = ratio
            else:
                b_map[k, free[name]] = 1.0
        self._b_map = b_map
        self.gear_map = b_map          # q_passive = gear_map @ q_free
        self._lower = np.array([m.joints[n].lower for n in self.passive_joints], dtype=float)
        self._upper = np.array([m.joints[n].upper for n in self.passive_joints], dtype=float)
        links = [m.root] + [j.child for j in m.joints.values()]
        index = {name: k for k, name in enumerate(links)}
        self._n_links = len(links)
        steer = {n: k for k, n in enumerate(self.steering_joints)}
        steps = []
        for j in m.joints.values():
            origin = j.origin()
            if j.kind == 'steering':
                src = ('s', steer[j.name])
            elif j.kind == 'passive':
                src = ('p', passive[j.name])
            else:
                src = None          # fixed, or a wheel's spin (moves nothing the model uses)
            k = _skew(np.asarray(j.axis, dtype=float))
            steps.append((index[j.parent], index[j.child], origin[:3, :3].copy(),
                          origin[:3, 3].copy(), np.asarray(j.axis, dtype=float), k, k @ k,
                          src, j.parent == m.root))
        self._steps = steps
        self._wheel_link = [index[w.link] for w in m.wheels]
        self._wheel_axis = np.array([m.joints[w.joint].axis for w in m.wheels], dtype=float)
        # passive joint k moves wheel i: on its chain
        self._moves = np.zeros((len(self.passive_joints), len(m.wheels)), dtype=bool)
        for i, w in enumerate(m.wheels):
            for j in m.chain(w.link):
                if j.name in passive:
                    self._moves[passive[j.name], i] = True
        self._passive_child = [index[m.joints[n].child] for n in self.passive_joints]
        self.n_wheels = len(m.wheels)
        self.n_unknowns = 3 + len(self.free_joints)

    def _reference(self, reference) -> np.ndarray:
        m = self.model
        if isinstance(reference, str):
            if reference == 'base':
                return np.zeros(3)
            if reference != 'auto':
                raise PlacementError(f"reference must be 'auto', 'base' or a point, got "
                                     f'{reference!r}')
            channels = m.steering_channels
            if len(channels) == 1 and len(channels[0].wheels) > 1:
                joint = m.joints[channels[0].joint]
                if joint.parent == m.root:
                    return np.asarray(joint.xyz, dtype=float).copy()
            return np.zeros(3)
        ref = np.asarray(reference, dtype=float).reshape(-1)
        if ref.shape != (3,) or not np.all(np.isfinite(ref)):
            raise PlacementError(f'reference point must be 3 finite numbers, got {reference!r}')
        return ref

    # -- forward kinematics over the batch ---------------------------------------------------
    def tree(self, steering: np.ndarray, passive: np.ndarray) -> tuple:
        """Every link's rotation (L, P, 3, 3) and origin (L, P, 3) in base_link, links in
        ``link_names`` order, at steering angles (P, n_steering) and passive angles
        (P, n_passive) rad (``passive_joints`` order); wheel spin at zero."""
        rot, pos = self._walk(np.asarray(steering, dtype=float),
                              np.asarray(passive, dtype=float))
        return np.stack([np.broadcast_to(r, rot[-1].shape) for r in rot]), np.stack(pos)

    @property
    def link_names(self) -> tuple:
        """The links in the order of ``tree``: the root, then each joint's child."""
        return (self.model.root,) + tuple(j.child for j in self.model.joints.values())

    def _walk(self, steer: np.ndarray, qp: np.ndarray) -> tuple:
        p_count = steer.shape[0]
        rot = [None] * self._n_links
        pos = [None] * self._n_links
        rot[0] = np.broadcast_to(np.eye(3), (p_count, 3, 3))
        pos[0] = np.zeros((p_count, 3))
        eye = np.eye(3)
        for parent, child, r0, p0, axis, k, k2, src, on_root in self._steps:
            if on_root:
                rf = np.broadcast_to(r0, (p_count, 3, 3))
                pf = np.broadcast_to(p0, (p_count, 3))
            else:
                rp = rot[parent]
                rf = rp @ r0
                pf = pos[parent] + rp @ p0
            if src is not None:
                q = steer[:, src[1]] if src[0] == 's' else qp[:, src[1]]
                rq = eye + np.sin(q)[:, None, None] * k + (1.0 - np.cos(q))[:, None, None] * k2
                rot[child] = rf @ rq
            else:
                rot[child] = rf
            pos[child] = pf
        return rot, pos

    def _fk(self, steer: np.ndarray, qp: np.ndarray, need_jacobian: bool = True) -> tuple:
        """Wheel centres c^b (P, n, 3) and axles (P, n, 3) in base_link, and dc^b/dq_free
        (P, n, 3, nf), at steering angles (P, ns) and passive angles (P, np)."""
        rot, pos = self._walk(steer, qp)
        centres = np.stack([pos[k] for k in self._wheel_link], axis=1)
        axles = np.stack([rot[k] @ a for k, a in zip(self._wheel_link, self._wheel_axis)],
                         axis=1)
        if not need_jacobian or not self.free_joints:
            return centres, axles, np.zeros(centres.shape + (len(self.free_joints),))
        dc = np.zeros(centres.shape + (len(self.free_joints),))
        for jp, child in enumerate(self._passive_child):
            col = self._b_map[jp]
            if not col.any():
                continue
            axis = rot[child] @ self._passive_axis(jp)
            origin = pos[child]
            wheels = np.flatnonzero(self._moves[jp])
            lever = _cross(axis[:, None, :], centres[:, wheels] - origin[:, None, :])
            for f in np.flatnonzero(col):
                view = dc[..., int(f)]          # basic indexing: a view into dc
                view[:, wheels] += col[f] * lever
        return centres, axles, dc

    def _passive_axis(self, jp: int) -> np.ndarray:
        return np.asarray(self.model.joints[self.passive_joints[jp]].axis, dtype=float)

    # -- foot points over the batch ----------------------------------------------------------
    def _clip(self, x: np.ndarray, y: np.ndarray) -> tuple:
        x0, x1, y0, y1 = self.surface.bounds
        xc, yc = np.clip(x, x0, x1), np.clip(y, y0, y1)
        outside = (np.abs(xc - x) > 1e-9) | (np.abs(yc - y) > 1e-9)
        return xc, yc, outside

    def _feet(self, cw: np.ndarray, warm: np.ndarray) -> tuple:
        """Foot points of centres cw (k, 3): (points (k, 3), normals (k, 3), signed distances
        (k,), offsets (k, 2) for the next warm start, outside (k,), too curved (k,)).

        Newton on the points still moving only. A step below _FOOT_LINEAR is taken and the
        height and slopes moved with it to first order (their error is of the order of the
        step squared, 1e-12 m), saving the evaluation after it (``Articulated3D._feet``)."""
        cx, cy, cz = cw[:, 0], cw[:, 1], cw[:, 2]
        x = cx + warm[:, 0]
        y = cy + warm[:, 1]
        h, hx, hy = np.empty_like(cx), np.empty_like(cx), np.empty_like(cx)
        limit = 0.5 * self.radius
        bad = np.zeros(cx.shape, dtype=bool)
        idx = np.arange(cx.size)
        for _ in range(_FOOT_ITERATIONS):
            xa, ya, _ = self._clip(x[idx], y[idx])
            d = self.surface.derivatives(xa, ya)
            dz = cz[idx] - d[0]
            g1 = cx[idx] - xa + dz * d[1]
            g2 = cy[idx] - ya + dz * d[2]
            j11 = -1.0 - d[1] * d[1] + dz * d[3]
            j12 = -d[1] * d[2] + dz * d[4]
            j22 = -1.0 - d[2] * d[2] + dz * d[5]
            det = j11 * j22 - j12 * j12
            curved = (det <= 1e-9) | (j11 >= 0.0)
            det = np.where(curved, 1.0, det)
            sx = np.where(curved, 0.0, (j12 * g2 - j22 * g1) / det)
            sy = np.where(curved, 0.0, (j12 * g1 - j11 * g2) / det)
            big = np.hypot(sx, sy)
            shrink = np.where(big > limit, limit / np.maximum(big, 1e-300), 1.0)
            sx, sy = sx * shrink, sy * shrink
            x[idx] = xa + sx
            y[idx] = ya + sy
            h[idx] = d[0] + d[1] * sx + d[2] * sy
            hx[idx] = d[1] + d[3] * sx + d[4] * sy
            hy[idx] = d[2] + d[4] * sx + d[5] * sy
            bad[idx[curved]] = True
            moving = ~curved & (np.maximum(np.abs(sx), np.abs(sy)) >= _FOOT_LINEAR)
            idx = idx[moving]
            if idx.size == 0:
                break
        else:
            bad[idx] = True
        xc, yc, outside = self._clip(x, y)
        pts = np.stack([xc, yc, h], axis=1)
        n = np.stack([-hx, -hy, np.ones_like(hx)], axis=1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        dist = np.sum(n * (cw - pts), axis=1)
        return pts, n, dist, pts[:, :2] - cw[:, :2], outside, bad

    # -- the placement -----------------------------------------------------------------------
    def _steering_array(self, steering, p_count: int) -> np.ndarray:
        ns = len(self.steering_joints)
        if steering is None:
            return np.zeros((p_count, ns))
        if isinstance(steering, dict):
            unknown = sorted(set(steering) - set(self.steering_joints))
            if unknown:
                raise PlacementError(f'unknown steering joints {unknown}; the vehicle has '
                                     f'{list(self.steering_joints)}')
            out = np.zeros((p_count, ns))
            for k, name in enumerate(self.steering_joints):
                if name in steering:
                    out[:, k] = np.broadcast_to(np.asarray(steering[name], dtype=float),
                                                (p_count,))
            return out
        arr = np.asarray(steering, dtype=float)
        if arr.ndim == 1 and ns == 1 and arr.shape[0] == p_count:
            arr = arr[:, None]
        try:
            arr = np.broadcast_to(arr, (p_count, ns)).copy()
        except ValueError:
            raise PlacementError(f'steering must be ({p_count}, {ns}) angles (rad) in the '
                                 f'order {list(self.steering_joints)}, got shape '
                                 f'{np.shape(steering)}') from None
        return arr

    def place(self, x, y, yaw, steering=None) -> Placements:
        """Place P poses: the reference point at (x[k], y[k]) (m, world), platform yaw[k]
        (rad), steering angles ``steering`` ((P, n_steering) rad in ``steering_joints``
        order, or {joint: (P,) or scalar}; default 0). Returns ``Placements`` (never raises
        for a pose that cannot be placed: its ``reason`` says why). Raises PlacementError for
        malformed or non-finite input, or steering beyond its joint limits."""
        x, y, yaw = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float))
                                          for v in (x, y, yaw)))
        x, y, yaw = (np.ascontiguousarray(v).ravel() for v in (x, y, yaw))
        p_count = x.size
        steer = self._steering_array(steering, p_count)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(yaw))
                and np.all(np.isfinite(steer))):
            raise PlacementError('x, y, yaw and steering must be finite')
        for k, name in enumerate(self.steering_joints):
            j = self.model.joints[name]
            if steer.size and (steer[:, k].min() < j.lower - 1e-12
                               or steer[:, k].max() > j.upper + 1e-12):
                raise PlacementError(f'steering {name} beyond its limits [{j.lower:g}, '
                                     f'{j.upper:g}] rad')
        n, nf = self.n_wheels, len(self.free_joints)
        reason = np.full(p_count, '', dtype=object)
        detail = np.full(p_count, '', dtype=object)
        # start: zero suspension, the least-squares plane through the ground under the wheels
        c0, _, _ = self._fk(steer, np.zeros((p_count, len(self.passive_joints))), False)
        v0 = c0 - self.reference
        cyaw, syaw = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        wx = x[:, None] + cyaw * v0[..., 0] - syaw * v0[..., 1]
        wy = y[:, None] + syaw * v0[..., 0] + cyaw * v0[..., 1]
        wxc, wyc, out0 = self._clip(wx.ravel(), wy.ravel())
        ground = self.surface.derivatives(wxc, wyc)[0].reshape(p_count, n)
        off = out0.reshape(p_count, n).any(axis=1)
        reason[off] = 'off_terrain'
        detail[off] = 'a wheel lies outside the terrain'
        a = np.concatenate([np.ones((p_count, n, 1)), v0[..., :2]], axis=2)
        ata = np.einsum('pni,pnj->pij', a, a) + 1e-12 * np.eye(3)
        coef = np.linalg.solve(ata, np.einsum('pni,pn->pi', a, ground)[..., None])[..., 0]
        pitch = -np.arctan(coef[:, 1])
        roll = np.arctan(coef[:, 2] * np.cos(pitch))
        rot = rpy_batch(roll, pitch, yaw)
        z = np.mean(ground - np.einsum('pij,pnj->pni', rot, v0)[..., 2], axis=1) + self.radius
        u = np.zeros((p_count, self.n_unknowns))
        u[:, 0], u[:, 1], u[:, 2] = z, roll, pitch
        warm = np.zeros((p_count, n, 2))
        iters = np.zeros(p_count, dtype=int)
        err = np.full(p_count, np.inf)
        result = dict(centres=np.zeros((p_count, n, 3)), points=np.zeros((p_count, n, 3)),
                      normals=np.zeros((p_count, n, 3)), axles=np.zeros((p_count, n, 3)))
        active = np.flatnonzero(reason == '')
        ex = np.array([1.0, 0.0, 0.0])
        ey = np.array([0.0, 1.0, 0.0])
        for it in range(self.max_iterations + 1):
            if active.size == 0:
                break
            ua = u[active]
            qp = ua[:, 3:] @ self._b_map.T
            cb, ab, dcb = self._fk(steer[active], qp)
            rot = rpy_batch(ua[:, 1], ua[:, 2], yaw[active])
            v = cb - self.reference
            cw = np.einsum('pij,pnj->pni', rot, v)
            cw[..., 0] += x[active, None]
            cw[..., 1] += y[active, None]
            cw[..., 2] += ua[:, 0, None]
            pts, nrm, dist, offs, outside, curved = self._feet(cw.reshape(-1, 3),
                                                               warm[active].reshape(-1, 2))
            warm[active] = offs.reshape(-1, n, 2)
            e = dist.reshape(-1, n) - self.radius
            emax = np.max(np.abs(e), axis=1)
            nrm = nrm.reshape(-1, n, 3)
            result['centres'][active] = cw
            result['points'][active] = pts.reshape(-1, n, 3)
            result['normals'][active] = nrm
            result['axles'][active] = np.einsum('pij,pnj->pni', rot, ab)
            err[active] = emax
            out_a = outside.reshape(-1, n).any(axis=1)
            curved_a = curved.reshape(-1, n).any(axis=1)
            tilted = (np.abs(ua[:, 1]) > MAX_TILT) | (np.abs(ua[:, 2]) > MAX_TILT)
            stop = np.zeros(active.size, dtype=bool)
            for mask, why, words in (
                    (out_a, 'off_terrain', 'a foot point lies outside the terrain'),
                    (curved_a & ~out_a, 'curvature', 'the terrain curves more tightly than '
                     'the wheel there (no single contact point)'),
                    (tilted & ~out_a & ~curved_a, 'no_contact', 'the attitude would pass '
                     f'{math.degrees(MAX_TILT):.0f} deg: the wheels cannot all touch')):
                reason[active[mask]] = why
                detail[active[mask]] = words
                stop |= mask
            done = (emax < self.tolerance) & ~stop
            if it == self.max_iterations:
                hang = ~done & ~stop
                reason[active[hang]] = 'no_contact'
                for k in active[hang]:
                    detail[k] = (f'a wheel cannot touch: contact error {err[k]:.2e} m after '
                                 f'{self.max_iterations} steps')
                iters[active] = it
                break
            iters[active[done | stop]] = it
            keep = ~(done | stop)
            if not keep.any():
                break
            # the Jacobian n_i . dc_i/du of the poses still moving
            idx = np.flatnonzero(keep)
            rk, vk, nk = rot[idx], v[idx], nrm[idx]
            jac = np.empty((idx.size, n, self.n_unknowns))
            jac[..., 0] = nk[..., 2]
            jac[..., 1] = np.einsum('pni,pni->pn', nk,
                                    np.einsum('pij,pnj->pni', rk, _cross(ex, vk)))
            cr, sr = np.cos(ua[idx, 1]), np.sin(ua[idx, 1])
            rx = np.zeros((idx.size, 3, 3))
            rx[:, 0, 0] = 1.0
            rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = cr, -sr, sr, cr
            rzy = rk @ np.transpose(rx, (0, 2, 1))
            rxv = np.einsum('pij,pnj->pni', rx, vk)
            jac[..., 2] = np.einsum('pni,pni->pn', nk,
                                    np.einsum('pij,pnj->pni', rzy, _cross(ey, rxv)))
            if nf:
                dcw = np.einsum('pij,pnjf->pnif', rk, dcb[idx])
                jac[..., 3:] = np.einsum('pni,pnif->pnf', nk, dcw)
            ek = e[idx]
            jtj = np.einsum('pnk,pnl->pkl', jac, jac) + 1e-14 * np.eye(self.n_unknowns)
            step = -np.linalg.solve(jtj, np.einsum('pnk,pn->pk', jac, ek)[..., None])[..., 0]
            scale = np.minimum(1.0, np.minimum(_STEP_Z / np.maximum(np.abs(step[:, 0]), 1e-300),
                                               _STEP_ANGLE / np.maximum(
                                                   np.abs(step[:, 1:]).max(axis=1,
                                                                           initial=0.0),
                                                   1e-300)))
            u[active[idx]] = ua[idx] + scale[:, None] * step
            if n > self.n_unknowns:
                # least squares: converged when the step vanishes (a wheel may hang)
                still = np.abs(step).max(axis=1) > 1e-12
                settled = active[idx[~still]]
                for k in settled:
                    if err[k] >= self.tolerance:
                        reason[k] = 'no_contact'
                        detail[k] = (f'a wheel cannot touch: {n} wheels, {self.n_unknowns} '
                                     f'freedoms, contact error {err[k]:.2e} m')
                    iters[k] = it + 1
                idx = idx[still]
            active = active[idx]
        qp_all = u[:, 3:] @ self._b_map.T
        ok = reason == ''
        for jp, name in enumerate(self.passive_joints):
            lo, hi = self._lower[jp], self._upper[jp]
            beyond = ok & ((qp_all[:, jp] < lo) | (qp_all[:, jp] > hi))
            for k in np.flatnonzero(beyond):
                reason[k] = 'joint_limit'
                detail[k] = (f'{name} would need {qp_all[k, jp]:.4f} rad, beyond its limits '
                             f'[{lo:g}, {hi:g}] rad')
            ok &= ~beyond
        rot = rpy_batch(u[:, 1], u[:, 2], yaw)
        position = np.column_stack([x, y, u[:, 0]]) - rot @ self.reference
        joints = {name: steer[:, k].copy() for k, name in enumerate(self.steering_joints)}
        joints.update({name: qp_all[:, k].copy() for k, name in enumerate(self.passive_joints)})
        return Placements(ok=ok, reason=tuple(reason.tolist()), detail=tuple(detail.tolist()),
                          position=position, rpy=np.column_stack([u[:, 1], u[:, 2], yaw]),
                          joints=joints, error=err, iterations=iters, **result)

    def place_one(self, x: float, y: float, yaw: float,
                  steering: Optional[Sequence[float]] = None) -> Placements:
        """One pose (``place`` with P = 1); raises PlacementError with the reason when it
        cannot be placed."""
        p = self.place([x], [y], [yaw], None if steering is None else
                       np.atleast_2d(np.asarray(steering, dtype=float)))
        if not p.ok[0]:
            raise PlacementError(f'at ({x:.3f}, {y:.3f}) m, yaw {yaw:.3f} rad: {p.reason[0]}: '
                                 f'{p.detail[0]}')
        return p
