"""Rocker-bogie kinematics after seed 002 (Thianwiboon & Sangveraphunsiri 2005), sections 4-5.

Pure module (numpy only, no rclpy): ``rover_control.nodes.kinematics_node`` wraps it.

* Inverse kinematics (seed 002 section 5): a desired forward speed ``v`` and yaw rate ``w``
  become six wheel rolling rates and four corner steering angles (``RoverKinematics.inverse``).
* Forward kinematics (seed 002 section 4): wheel Jacobians along the chain body -> rocker ->
  bogie -> steering -> axle -> contact frame, stacked and solved by least squares for the body
  twist; the residual says how consistent the wheels are (``RoverKinematics.forward``).
* ``wheel_ground_speeds``: each wheel's travelling speed along the ground for a body twist (the
  ``v`` of the slip ratio, seed 002 section 6), for the traction controller.
* ``Odometry``: the FK body velocity integrated in 3D with the IMU attitude.
* ``CommandShaper``: speed / acceleration limits, command timeout and rejection of bad commands.

Frames and units. SI (m, s, rad). Every vector is in ``base_link`` (REP 103: x forward, y left,
z up; origin at the differential pivot) unless named otherwise; ``attitude`` is the rotation
base_link -> world (a 3x3 matrix or an (x, y, z, w) quaternion, as an IMU reports it). A positive
yaw rate ``w`` turns left (REP 103); a positive steering angle turns a wheel about +z of its
steering joint, i.e. points it left for this rover's +z steering axes (for another axis
direction the joint angle is computed about that joint's own axis, so the sign follows the
joint). A positive wheel rolling rate rolls the wheel forward (``RoverModel.wheel_axles``).

Everything about the rover comes from ``rover_control.model.description.RoverModel`` at the
current joint angles ``q`` (a dict joint name -> rad; missing joints count as 0), so the
suspension's motion over rough ground moves the wheels in both directions of the kinematics, and a
rover with another number of wheels works from its own config file.

The derivations (IK-1, IK-2, the steering limits, the contact-angle correction, FK-1 and its
robust weighted least squares) are in docs/design.md, "Kinematics". The turning-centre line
comes from the vehicle layout (``rover_control.vehicles``, ``turning_centre_x``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
import math
from typing import Mapping, Optional, Sequence

import numpy as np

from rover_control.estimation.body_velocity import BodyVelocity
from rover_control.model.description import RoverModel
from rover_control.model.settings import check, setting
from rover_control.model.spatial import (as_mat9, as_vec3, cross3, IDENTITY9, mat9_quaternion,
                                         matvec9, quaternion_mat9, SpatialError, turn3, unit3,
                                         wrap_angle)
from rover_control.model.tree import TreeWalk
from rover_control.vehicles import layout_of

EPS_SPEED = 1e-6      # m/s: |v| below this and |w| below EPS_RATE is a zero command
EPS_RATE = 1e-6       # rad/s
MAX_TILT = math.radians(75.0)   # IK: ground tangent at most this steep relative to the base
UNKNOWN_TILT = 0.3              # rad: roll / pitch 1-sigma when no attitude is available
HUBER_K = 3.0                   # FK: wheels beyond 3x the median disagreement are down-weighted
ROBUST_ITERATIONS = 12


class KinematicsError(ValueError):
    """A kinematics input is malformed (shape, NaN, unknown name); the message says which."""


# --------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------

def rotation_from_attitude(attitude) -> np.ndarray:
    """3x3 rotation base_link -> world from a 3x3 matrix or an (x, y, z, w) quaternion.

    None means level (identity). Raises KinematicsError for any other shape or non-finite input.
    """
    return np.array(_rotation9(attitude)).reshape(3, 3)


def _rotation9(attitude) -> tuple:
    """``rotation_from_attitude`` as a row-major 9-tuple (a quaternion in plain floats)."""
    if attitude is None:
        return IDENTITY9
    a = np.asarray(attitude, dtype=float)
    if a.shape == (4,):
        q = a.tolist()
        if not all(math.isfinite(v) for v in q):
            raise KinematicsError('attitude must be finite')
        try:
            return quaternion_mat9(q)
        except SpatialError:
            raise KinematicsError('attitude quaternion has zero norm') from None
    if a.shape != (3, 3):
        raise KinematicsError(
            f'attitude must be a 3x3 matrix or (x, y, z, w), got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise KinematicsError('attitude must be finite')
    return as_mat9(a)


def _finite(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise KinematicsError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(x):
        raise KinematicsError(f'{name} must be finite, got {x}')
    return x


def _per_wheel(name: str, values, n: int, allow_nan: bool = False) -> Optional[np.ndarray]:
    if values is None:
        return None
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise KinematicsError(f'{name} needs {n} values (one per wheel), got {arr.size}')
    values = arr.tolist()
    if allow_nan:
        bad = any(math.isinf(x) for x in values)
    else:
        bad = not all(math.isfinite(x) for x in values)
    if bad:
        raise KinematicsError(f'{name} must be finite, got {values}')
    return arr


# --------------------------------------------------------------------------------------------
# Contact frames in plain floats (the IK / FK hot path: ``rover_control.model.spatial``)
# --------------------------------------------------------------------------------------------

_COS_MAX_TILT2 = math.cos(MAX_TILT) ** 2


def _contact_frame(centre: tuple, axle: tuple, rho: float, z_world: tuple,
                   radius: float) -> tuple:
    """(contact point, unit normal, unit rolling tangent) of one wheel, base_link: the seed 002
    contact frame C_i (docs/design.md, "Forward kinematics"). ``rho`` NaN: ground parallel to
    the base x-y plane (normal = base z projected into the wheel plane)."""
    if math.isfinite(rho):
        f = unit3(cross3(axle, z_world))
        u = cross3(f, axle)
        sr, cr = math.sin(rho), math.cos(rho)
        nrm = (-sr * f[0] + cr * u[0], -sr * f[1] + cr * u[1], -sr * f[2] + cr * u[2])
    else:
        az = axle[2]
        nrm = unit3((-az * axle[0], -az * axle[1], 1.0 - az * axle[2]))
    t = unit3(cross3(axle, nrm))
    return ((centre[0] - radius * nrm[0], centre[1] - radius * nrm[1],
             centre[2] - radius * nrm[2]), nrm, t)


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------

@dataclass
class IKResult:
    """Inverse kinematics output.

    steering: (n_steered,) joint angle targets, rad, in ``steered_names`` order.
    rolling_rate: (n_wheels,) axle rates, rad/s, + rolls forward (wheel order).
    ground_speed: (n_wheels,) m/s, each wheel's signed speed along its ground tangent (``u_i``,
        contact angles included); rolling_rate = ground_speed / r.
    v, w: the forward speed (m/s) and yaw rate (rad/s) these outputs achieve after limits.
    x_c: turning-centre line, m (base x).  turning_radius: m (+ left, inf straight, 0 in place).
    flipped: (n_steered,) bool, wheel turned 180 degrees with its speed reversed.
    speed_scale: factor applied to v and w for the wheel speed limit (1 = none).
    yaw_scale: factor applied to w for the steering limits (1 = none).
    hold: True for a zero command: steering held, speeds zero.
    """

    steering: np.ndarray
    rolling_rate: np.ndarray
    ground_speed: np.ndarray
    v: float
    w: float
    x_c: float
    turning_radius: float
    flipped: np.ndarray
    speed_scale: float = 1.0
    yaw_scale: float = 1.0
    hold: bool = False
    steered_names: tuple = ()
    wheel_names: tuple = ()

    @property
    def limited(self) -> bool:
        """True when a speed or steering limit changed the command."""
        return self.speed_scale < 1.0 or self.yaw_scale < 1.0


@dataclass
class ContactGeometry:
    """Per-wheel contact frames (seed 002 contact frame C_i), base_link, wheel order.

    centre, axle, normal, point, tangent: (n, 3); normal from ground to wheel, tangent the
    rolling direction along the ground (+ forward).
    """

    centre: np.ndarray
    axle: np.ndarray
    normal: np.ndarray
    point: np.ndarray
    tangent: np.ndarray


@dataclass
class FKResult:
    """Forward kinematics output.

    twist: (6,) (v_x, v_y, v_z, w_x, w_y, w_z) of base_link in base_link, m/s and rad/s.
    covariance: (6, 6) of the twist, same order: ``noise_covariance`` inflated by chi2_dof when
        the wheels disagree beyond their noise.
    noise_covariance: (6, 6), the part the encoder / gyro noise alone explains (white).
    residual: (n, 3) FK-1 residual per wheel, m/s (velocity of the wheel's material point at the
        contact implied by the fitted twist: zero when every wheel rolls without slip).
    residual_norm: (n,) per-wheel norm, m/s.  residual_rms: m/s over all wheel rows.
    chi2_dof: weighted residual sum of squares per degree of freedom (about 1 when the wheels
        agree to within their noise, >> 1 when some slip).
    ground_speed: (n,) m/s, each wheel's travelling speed along its ground tangent implied by
        the fitted twist (see ``wheel_ground_speeds``).
    rolling_speed: (n,) r * omega_i, m/s (the wheel encoders' view).
    contacts: the ContactGeometry used.
    wheel_weights: (n,) robust weight of each wheel (1 = trusted fully; < 1 = an outlier, e.g.
        a wheel spinning or sliding).
    """

    twist: np.ndarray
    covariance: np.ndarray
    noise_covariance: np.ndarray
    residual: np.ndarray
    residual_norm: np.ndarray
    residual_rms: float
    chi2_dof: float
    ground_speed: np.ndarray
    rolling_speed: np.ndarray
    contacts: ContactGeometry
    wheel_weights: Optional[np.ndarray] = None

    @property
    def linear(self) -> np.ndarray:
        return self.twist[:3]

    @property
    def angular(self) -> np.ndarray:
        return self.twist[3:]


@dataclass(frozen=True)
class FKNoise:
    """1-sigma noise figures that weight the FK rows and floor the covariance (the kinematics
    node's parameters of the same names); the gyro rows are used only with a gyro reading."""

    wheel_rate_noise: float = setting(0.005, 'wheel encoder rate noise (1 sigma): FK weights '
                                      'and covariance', 'rad/s', 1e-6, 10.0)
    joint_rate_noise: float = setting(0.005, 'rocker / bogie / steering rate noise (1 sigma)',
                                      'rad/s', 1e-6, 10.0)
    gyro_noise: float = setting(0.002, 'gyro noise (1 sigma): weight of the gyro rows',
                                'rad/s', 1e-6, 1.0)

    def __post_init__(self):
        check(self, KinematicsError)

    def validated(self) -> 'FKNoise':
        """self: checked when it was made (frozen)."""
        return self


# --------------------------------------------------------------------------------------------
# The kinematics of one rover
# --------------------------------------------------------------------------------------------

class _Geometry:
    """What depends on the joint angles only, computed once per distinct set of angles (IK and
    FK of one control period share it). Plain floats, base_link.

    links: {link: (rotation 9-tuple, origin)}; frames: {joint: (origin, unit axis)} (as
    ``RoverModel.joint_frames``); centre, axle: per wheel; chains: per wheel, the
    (origin, axis) of the movable joints on its chain (FK-1; their names and which is the axle:
    ``RoverKinematics._chain_meta``); steer: per wheel
    None (unsteered) or (steering index, joint origin, joint axis, centre offset and axle at zero
    steering, ``_root_coefficients``); shared: {steering index: (the same tuple for the mean
    of the wheels one joint turns, their indices)} for joints that turn several wheels; x_c:
    the turning-centre line, m.
    """

    __slots__ = ('links', 'frames', 'centre', 'axle', 'chains', 'steer', 'shared', 'x_c')


class RoverKinematics:
    """Inverse and forward kinematics of one RoverModel (docs/design.md, "Kinematics").

    Args:
        model: the rover description.

    The joint-angle-dependent geometry (link poses, joint frames, zero-steer wheel offsets) is
    computed once per distinct set of rocker / bogie / steering angles and shared by every call
    with those angles (the wheels' own spin angles move nothing the kinematics use); the
    constant joint origins are converted once, here.

    Example::

        >>> kin = RoverKinematics(load_rover('rocker_bogie_6w'))
        >>> ik = kin.inverse(0.2, 0.0)              # 0.2 m/s straight ahead
        >>> ik.rolling_rate.round(3)                # 0.2 / 0.06 on every wheel
        array([3.333, 3.333, 3.333, 3.333, 3.333, 3.333])
    """

    def __init__(self, model: RoverModel):
        self.model = model
        self.wheel_names = model.wheel_names
        # one entry per steering joint (an articulated axle's joint turns two wheels)
        self.steered = model.steering_channels
        self.steered_names = tuple(c.name for c in self.steered)
        self.steering_joints = tuple(c.joint for c in self.steered)
        self.radius = float(model.wheel_radius)
        self.movable = model.movable_joints
        self._wheel_steer_index = {}
        for k, w in enumerate(model.wheels):
            if w.steering:
                self._wheel_steer_index[k] = self.steering_joints.index(w.steering)
        # Per wheel: the movable joints on its chain (seed 002: rocker, bogie, steering, axle).
        self._chains = [tuple(j.name for j in model.chain(w.link) if j.kind != 'fixed')
                        for w in model.wheels]
        self.lower = np.array([model.joints[j].lower for j in self.steering_joints], dtype=float)
        self.upper = np.array([model.joints[j].upper for j in self.steering_joints], dtype=float)
        self._layout = layout_of(model)
        self._skid = self._layout.skid_steered
        self._wheel_axes = [as_vec3(model.joints[w.joint].axis) for w in model.wheels]
        self._tree = TreeWalk(model)
        self._key_joints = self._tree.key_joints
        self._chain_meta = [[(name, name == w.joint) for name in chain]
                            for w, chain in zip(model.wheels, self._chains)]
        # the steered wheels' steering angle: its index in the geometry key
        self._steer_key = [self._key_joints.index(w.steering) if w.steering else None
                           for w in model.wheels]
        self._geo_cache = None

    # -- geometry at q --------------------------------------------------------------------------
    def _geometry(self, q: Optional[Mapping[str, float]]) -> _Geometry:
        """The _Geometry at joint angles q (cached for the last distinct angles).

        The links and joint frames are ``rover_control.model.tree.TreeWalk``'s. Raises
        KinematicsError for a non-finite angle.
        """
        key = self._tree.key(q)
        cache = self._geo_cache
        if cache is not None and cache[0] == key:
            return cache[1]
        try:
            poses = self._tree.at(key=key)
        except ValueError as exc:
            raise KinematicsError(str(exc)) from None
        links, frames = poses.links, poses.frames
        geo = _Geometry()
        geo.links, geo.frames = links, frames
        wheels = self.model.wheels
        geo.centre = [links[w.link][1] for w in wheels]
        geo.axle = [matvec9(links[w.link][0], a) for w, a in zip(wheels, self._wheel_axes)]
        geo.chains = [[frames[name] for name in chain] for chain in self._chains]
        steer = []
        for k, w in enumerate(wheels):
            if not w.steering:
                steer.append(None)
                continue
            origin, axis = frames[w.steering]
            # The poses hold the current steering angle; undo it to get the zero-steer pose.
            a = -key[self._steer_key[k]]
            c, s = math.cos(a), math.sin(a)
            centre = geo.centre[k]
            offset = (centre[0] - origin[0], centre[1] - origin[1], centre[2] - origin[2])
            axle0 = turn3(axis, c, s, geo.axle[k])
            steer.append((self._wheel_steer_index[k], origin, axis, turn3(axis, c, s, offset),
                          axle0, _root_coefficients(axis, axle0)))
        geo.steer = steer
        geo.shared = {}
        for s, channel in enumerate(self.steered):
            if len(channel.wheels) > 1:
                ks = channel.wheels
                e = [steer[k] for k in ks]
                offset = tuple(math.fsum(x[3][i] for x in e) / len(e) for i in range(3))
                axle0 = as_vec3(np.mean([x[4] for x in e], axis=0))
                axle0 = tuple(a / math.sqrt(sum(b * b for b in axle0)) for a in axle0)
                geo.shared[s] = ((s, e[0][1], e[0][2], offset, axle0,
                                  _root_coefficients(e[0][2], axle0)), ks)
        geo.x_c = self._layout.turning_centre_x(geo.centre)
        self._geo_cache = (key, geo)
        return geo

    def turning_centre_x(self, q: Optional[Mapping[str, float]] = None, poses=None) -> float:
        """x_c, m: the vehicle layout's turning-centre line (``VehicleLayout.turning_centre_x``;
        the mean x of the unsteered wheel centres).

        poses: optional {link: 4x4} (as ``RoverModel.link_poses``) instead of q."""
        if poses is None:
            return self._geometry(q).x_c
        return self._layout.turning_centre_x([poses[w.link][:3, 3] for w in self.model.wheels])

    def _contacts(self, centres, axles, rho, z_world) -> list:
        """[(point, normal, tangent)] per wheel (see ``_contact_frame``)."""
        r = self.radius
        if rho is None:
            nan = math.nan
            return [_contact_frame(c, a, nan, z_world, r) for c, a in zip(centres, axles)]
        return [_contact_frame(c, a, float(x), z_world, r)
                for c, a, x in zip(centres, axles, rho)]

    def contact_geometry(self, q: Optional[Mapping[str, float]] = None, attitude=None,
                         contact_angles=None, poses=None) -> ContactGeometry:
        """Seed 002 contact frames C_i at joint angles q (docs/design.md, "Forward kinematics").

        contact_angles: (n,) rad or None; a NaN entry means unknown for that wheel (ground
        taken parallel to the base x-y plane there). poses: optional {link: 4x4} in base_link
        (as ``RoverModel.link_poses``) used instead of q.
        """
        model = self.model
        n = len(model.wheels)
        rho = _per_wheel('contact_angles', contact_angles, n, allow_nan=True)
        if poses is None:
            geo = self._geometry(q)
            centres, axles = geo.centre, geo.axle
        else:
            centres = [as_vec3(poses[w.link][:3, 3]) for w in model.wheels]
            axles = [as_vec3(poses[w.link][:3, :3] @ model.joints[w.joint].axis)
                     for w in model.wheels]
        contacts = self._contacts(centres, axles, rho, _world_up(attitude))
        return _contact_arrays(centres, axles, contacts)

    # -- inverse kinematics (seed 002 section 5) -----------------------------------------------
    def inverse(self, v: float, w: float, q: Optional[Mapping[str, float]] = None,
                contact_angles=None, attitude=None, current_steering=None,
                steering_limits: Optional[tuple] = None) -> IKResult:
        """Wheel rolling rates and steering angles for forward speed v (m/s), yaw rate w (rad/s).

        Args:
            v: forward speed of base_link, m/s (+ forward). w: yaw rate, rad/s (+ left).
            q: current joint angles (rocker, bogie: they move the wheels; steering: the current
                angles, used only as the default for ``current_steering``).
            contact_angles: (n_wheels,) rad, NaN for unknown; None: ground parallel to the base.
            attitude: base_link -> world (for the contact frames); None: level.
            current_steering: (n_steered,) rad; picks the nearer of the two equivalent angles
                and is held for a zero command. Default: the steering angles in q, else zeros.
            steering_limits: (lower, upper) arrays overriding the joint limits, rad.
        Returns:
            IKResult. Raises KinematicsError for non-finite or malformed input.
        """
        v = _finite('v', v)
        w = _finite('w', w)
        model = self.model
        n, m = len(model.wheels), len(self.steered)
        lower, upper = self.lower, self.upper
        if steering_limits is not None:
            lower = np.broadcast_to(np.asarray(steering_limits[0], dtype=float), (m,))
            upper = np.broadcast_to(np.asarray(steering_limits[1], dtype=float), (m,))
            if not np.all(lower < upper):
                raise KinematicsError('steering_limits need lower < upper')
        q = q or {}
        if current_steering is None:
            current = np.array([float(q.get(j, 0.0)) for j in self.steering_joints])
        else:
            current = np.asarray(current_steering, dtype=float).reshape(-1)
            if current.shape != (m,) or not np.all(np.isfinite(current)):
                raise KinematicsError(f'current_steering needs {m} finite angles')
        rho = _per_wheel('contact_angles', contact_angles, n, allow_nan=True)
        ground = ([(False, 0.0, 1.0, math.nan)] * n if rho is None else
                  [(math.isfinite(x), math.sin(x), math.cos(x), x) if math.isfinite(x)
                   else (False, 0.0, 1.0, x) for x in rho.tolist()])
        z_world = _world_up(attitude)
        geo = self._geometry(q)
        x_c = geo.x_c
        ctx = (x_c, geo, current.tolist(), lower.tolist(), upper.tolist(), ground, z_world)

        if abs(v) < EPS_SPEED and abs(w) < EPS_RATE:
            return IKResult(steering=np.clip(current, lower, upper), rolling_rate=np.zeros(n),
                            ground_speed=np.zeros(n), v=0.0, w=0.0, x_c=x_c,
                            turning_radius=math.inf, flipped=np.zeros(m, dtype=bool),
                            hold=True, steered_names=self.steered_names,
                            wheel_names=self.wheel_names)

        yaw_scale = 1.0
        sol = self._solve(v, w, *ctx)
        if sol is None:
            # Widen the turn: largest fraction of w for which every steered wheel fits.
            lo_k, hi_k = 0.0, 1.0
            for _ in range(50):
                mid = 0.5 * (lo_k + hi_k)
                if self._solve(v, mid * w, *ctx) is None:
                    hi_k = mid
                else:
                    lo_k = mid
            yaw_scale = lo_k
            w = lo_k * w
            if abs(v) < EPS_SPEED and abs(w) < EPS_RATE:
                return IKResult(steering=np.clip(current, lower, upper),
                                rolling_rate=np.zeros(n), ground_speed=np.zeros(n), v=0.0,
                                w=0.0, x_c=x_c, turning_radius=math.inf,
                                flipped=np.zeros(m, dtype=bool), yaw_scale=0.0, hold=True,
                                steered_names=self.steered_names,
                                wheel_names=self.wheel_names)
            sol = self._solve(v, w, *ctx)
            if sol is None:  # 0 is always reachable when it is inside the limits
                raise KinematicsError('no steering solution inside the steering limits '
                                      f'[{lower.tolist()}, {upper.tolist()}]')
        steering, flipped, speed = sol
        rate = [u / self.radius for u in speed]

        speed_scale = 1.0
        peak = max(abs(x) for x in rate) if n else 0.0
        if peak > model.wheel_max_speed:
            speed_scale = model.wheel_max_speed / peak
            rate = [x * speed_scale for x in rate]
            speed = [u * speed_scale for u in speed]
            v, w = v * speed_scale, w * speed_scale
        radius = math.inf if abs(w) < EPS_RATE else v / w
        return IKResult(steering=np.array(steering), rolling_rate=np.array(rate),
                        ground_speed=np.array(speed), v=v, w=w, x_c=x_c, turning_radius=radius,
                        flipped=np.array(flipped, dtype=bool), speed_scale=speed_scale,
                        yaw_scale=yaw_scale, steered_names=self.steered_names,
                        wheel_names=self.wheel_names)

    def _wheel_at(self, g, psi, v, w, x_c, ground, z_world) -> tuple:
        """(planar contact velocity (vx, vy), tangent (tx, ty)) of steered wheel g at steering
        angle psi: IK-1 at its contact point, the contact frame of ``_contact_frame`` inlined
        (this is the innermost loop of the IK). g = (index, origin, axis, offset, axle0, root
        coefficients); ground = (contact angle known, sin rho, cos rho, rho)."""
        (ox, oy, _), (kx, ky, kz), (fx, fy, fz), (ax, ay, az) = g[1], g[2], g[3], g[4]
        c, s = math.cos(psi), math.sin(psi)
        c1 = 1.0 - c
        # axle a = Rot(k, psi) a0 and centre o + Rot(k, psi) offset: spatial.turn3 written out
        # (Rodrigues), keeping the IK's innermost loop free of calls
        d = (kx * ax + ky * ay + kz * az) * c1
        ax, ay, az = (ax * c + (ky * az - kz * ay) * s + kx * d,
                      ay * c + (kz * ax - kx * az) * s + ky * d,
                      az * c + (kx * ay - ky * ax) * s + kz * d)
        d = (kx * fx + ky * fy + kz * fz) * c1
        px = ox + fx * c + (ky * fz - kz * fy) * s + kx * d
        py = oy + fy * c + (kz * fx - kx * fz) * s + ky * d
        known, sr, cr, _ = ground
        if known:   # heading f = a x z_w / |.|, wheel-plane up u = f x a, n = -sin f + cos u
            zx, zy, zz = z_world
            hx, hy, hz = ay * zz - az * zy, az * zx - ax * zz, ax * zy - ay * zx
            h = max(math.sqrt(hx * hx + hy * hy + hz * hz), 1e-12)
            hx, hy, hz = hx / h, hy / h, hz / h
            nx = -sr * hx + cr * (hy * az - hz * ay)
            ny = -sr * hy + cr * (hz * ax - hx * az)
            nz = -sr * hz + cr * (hx * ay - hy * ax)
        else:       # base z projected into the wheel plane
            nx, ny, nz = -az * ax, -az * ay, 1.0 - az * az
            h = max(math.sqrt(nx * nx + ny * ny + nz * nz), 1e-12)
            nx, ny, nz = nx / h, ny / h, nz / h
        r = self.radius
        # t = a x n is a unit vector already (a and n are unit and perpendicular)
        return ((v - w * (py - r * ny), w * (px - r * nx - x_c)),
                (ay * nz - az * ny, az * nx - ax * nz))

    @staticmethod
    def _roots(coeffs, vel) -> Optional[tuple]:
        """The two steering angles psi (rad, about the steering axis k) at which the steered
        axle a(psi) = Rot(k, psi) a0 is perpendicular to the planar contact velocity
        vel = (vx, vy, 0) (no side slip).

        a(psi) . vel = A cos psi + B sin psi + C with A = (a0 - k (k.a0)) . vel,
        B = (k x a0) . vel, C = (k . a0)(k . vel) (Rodrigues); for a steering axis square to the
        axle (C = 0) the roots are phi +- pi/2, phi = atan2(B, A): IK-2 and its flip. None when
        the velocity vanishes (any angle will do). ``coeffs``: the x and y components of
        a0 - k (k.a0), k x a0 and (k.a0) k (``_root_coefficients``).
        """
        vx, vy = vel
        big_a = coeffs[0] * vx + coeffs[1] * vy
        big_b = coeffs[2] * vx + coeffs[3] * vy
        big_c = coeffs[4] * vx + coeffs[5] * vy
        amp = math.hypot(big_a, big_b)
        if amp < 1e-12:
            return None
        phi = math.atan2(big_b, big_a)
        d = math.acos(max(-1.0, min(1.0, -big_c / amp)))
        return phi + d, phi - d

    def _branch(self, g, psi, v, w, x_c, ground, z_world) -> tuple:
        """Refine one steering root by fixed-point iteration (the contact point moves with the
        angle when the wheel is offset from, or tilted against, its steering axis).

        Returns (psi, contact velocity, tangent), the last two evaluated at the previous
        iterate (within 1e-13 rad of psi on convergence)."""
        coeffs = g[5]
        for _ in range(12):
            vel, t = self._wheel_at(g, psi, v, w, x_c, ground, z_world)
            roots = self._roots(coeffs, vel)
            if roots is None:
                return psi, vel, t
            r0 = psi + wrap_angle(roots[0] - psi)
            r1 = psi + wrap_angle(roots[1] - psi)
            new = r0 if abs(r0 - psi) <= abs(r1 - psi) else r1
            if abs(new - psi) < 1e-13:
                return new, vel, t
            psi = new
        vel, t = self._wheel_at(g, psi, v, w, x_c, ground, z_world)
        return psi, vel, t

    @staticmethod
    def _along(vel, t) -> float:
        """Signed ground speed along tangent t whose base x-y projection matches the planar
        velocity vel: vel . t_h / |t_h|^2 (t_h the projection, |t_h| floored at
        cos(MAX_TILT))."""
        th2 = max(t[0] * t[0] + t[1] * t[1], _COS_MAX_TILT2)
        return (vel[0] * t[0] + vel[1] * t[1]) / th2

    def _solve(self, v, w, x_c, geo, current, lower, upper, ground, z_world):
        """IK for every wheel at (v, w), or None when a steered wheel cannot fit its limits.

        ground: per wheel (contact angle known, sin rho, cos rho, rho). Returns (steering [m],
        flipped [m], ground speed along each tangent [n], m/s) as lists.
        """
        m = len(self.steered)
        steering = [0.0] * m
        flipped = [False] * m
        speed = [0.0] * len(geo.steer)
        radius = self.radius
        along = self._along
        for k, g in enumerate(geo.steer):
            gk = ground[k]
            if g is None:   # unsteered
                p, _, t = _contact_frame(geo.centre[k], geo.axle[k], gk[3], z_world, radius)
                speed[k] = along((v - w * p[1], w * (p[0] - x_c)), t)
                continue
            s = g[0]
            if s in geo.shared:
                continue
            choice = self._steer_choice(g, v, w, x_c, gk, z_world, current[s], lower[s],
                                        upper[s])
            if choice is None:
                return None
            steering[s], flipped[s], speed[k] = choice
        for s, (g, ks) in geo.shared.items():
            # One joint turns several wheels (an articulated axle): the joint's angle is the
            # root of the wheels' mean (their midpoint on the axle, on its mean ground), the
            # angle that points the axle line at the turning centre; each wheel then rolls at
            # its own speed along its own heading at that angle.
            known = [ground[k] for k in ks if ground[k][0]]
            if known:
                rho = math.fsum(gk[3] for gk in known) / len(known)
                gm = (True, math.sin(rho), math.cos(rho), rho)
            else:
                gm = (False, 0.0, 1.0, math.nan)
            choice = self._steer_choice(g, v, w, x_c, gm, z_world, current[s], lower[s],
                                        upper[s])
            if choice is None:
                return None
            steering[s] = psi = choice[0]
            for k in ks:
                vel, t = self._wheel_at(geo.steer[k], psi, v, w, x_c, ground[k], z_world)
                speed[k] = along(vel, t)
            flipped[s] = choice[1]
        return steering, flipped, speed

    def _steer_choice(self, g, v, w, x_c, gk, z_world, current, lo, hi):
        """(angle, flipped, ground speed) of steered wheel g at (v, w) inside [lo, hi] (the
        root nearer ``current`` when both fit), or None when neither fits."""
        vel, _ = self._wheel_at(g, 0.0, v, w, x_c, gk, z_world)
        roots = self._roots(g[5], vel)
        if roots is None:       # the wheel's contact does not move: keep its angle
            return self._pick([(min(max(current, lo), hi), False, 0.0)], current, lo, hi)
        cands = []
        for r in roots:
            # a root well outside the limits is not refined (the usual flipped one)
            if not lo - 0.1 <= wrap_angle(r) <= hi + 0.1:
                continue
            psi, vel, t = self._branch(g, r, v, w, x_c, gk, z_world)
            u = self._along(vel, t)
            cands.append((wrap_angle(psi), u < 0.0, u))
        cands.sort(key=lambda c: c[1])     # the forward-rolling one first
        return self._pick(cands, current, lo, hi)

    @staticmethod
    def _pick(cands: list, current: float, lower: float, upper: float):
        """The (angle, flipped, speed) candidate inside [lower, upper]: the one nearer the
        current angle when both fit, else the only one; None when none does."""
        fits = [c for c in cands if lower <= c[0] <= upper]
        if not fits:
            return None
        if len(fits) == 1:
            return fits[0]
        if math.isfinite(current):
            return min(fits, key=lambda c: abs(c[0] - current))
        return min(fits, key=lambda c: abs(c[0]))

    # -- forward kinematics (seed 002 section 4) -----------------------------------------------
    @staticmethod
    def _carried(meta, chain, point, qdot) -> tuple:
        """The FK-1 columns at a contact point: (sum over the chain's joints of
        qdot_j k_j x (c - p_j) without the axle, the axle's column, and the sum of |column|^2
        over the non-axle joints). meta: [(joint, is_axle)], chain: [(origin, axis)]."""
        cx, cy, cz = point
        vx = vy = vz = 0.0
        lever2 = 0.0
        axle_col = (0.0, 0.0, 0.0)
        for (name, is_axle), (origin, axis) in zip(meta, chain):
            dx, dy, dz = cx - origin[0], cy - origin[1], cz - origin[2]
            kx, ky, kz = axis
            col = (ky * dz - kz * dy, kz * dx - kx * dz, kx * dy - ky * dx)
            if is_axle:
                axle_col = col
                continue
            rate = float(qdot.get(name, 0.0))
            vx += rate * col[0]
            vy += rate * col[1]
            vz += rate * col[2]
            lever2 += col[0] * col[0] + col[1] * col[1] + col[2] * col[2]
        return (vx, vy, vz), axle_col, lever2

    def forward(self, q: Mapping[str, float], qdot: Mapping[str, float], attitude=None,
                contact_angles=None, gyro=None, noise: FKNoise = FKNoise(),
                robust: bool = True) -> FKResult:
        """Body twist from joint angles and rates by stacked wheel Jacobians (FK-1).

        Args:
            q: joint angles, rad (all movable joints; missing = 0).
            qdot: joint rates, rad/s (wheel axles, steering, passive; missing = 0).
            attitude: base_link -> world (places the contact frames); None: level.
            contact_angles: (n,) rad, NaN for unknown; None: ground parallel to the base.
            gyro: (3,) body angular velocity, rad/s, fused with weight 1 / noise.gyro_noise;
                None: the twist comes from the wheels alone.
            noise: FKNoise.
            robust: re-weight (Huber, per wheel) so that one spinning or sliding wheel does not
                drag the twist: a wheel whose residual exceeds HUBER_K times the median wheel's
                (in units of its noise) gets weight HUBER_K * median / residual. False: plain
                least squares.
        Returns:
            FKResult (twist in base_link, covariance, residual, ground speeds).

        The weighted normal equations are accumulated per wheel in closed form: wheel k's rows
        are ``[I, -[c_k]x] (v_b, w_b) = b_k`` with one weight s_k for its three rows, so
        ``A^T W A = sum_k s_k [[I, -[c_k]x], [[c_k]x, |c_k|^2 I - c_k c_k^T]]`` (+ s_g I in the
        angular block for the gyro rows) and ``A^T W b = sum_k s_k (b_k, c_k x b_k)``
        (+ s_g (0, gyro)): the same least squares as stacking the 3n x 6 system.
        """
        model = self.model
        n = len(model.wheels)
        for name, value in qdot.items():
            if not math.isfinite(float(value)):
                raise KinematicsError(f'qdot[{name!r}] must be finite')
        g = None
        if gyro is not None:
            g = np.asarray(gyro, dtype=float).reshape(-1)
            if g.shape != (3,) or not np.all(np.isfinite(g)):
                raise KinematicsError(f'gyro needs 3 finite rates, got {gyro!r}')
            g = as_vec3(g)
        geo = self._geometry(q)
        rho = _per_wheel('contact_angles', contact_angles, n, allow_nan=True)
        contacts = self._contacts(geo.centre, geo.axle, rho, _world_up(attitude))
        wheel_var = noise.wheel_rate_noise ** 2
        joint_var = noise.joint_rate_noise ** 2
        points, rhs, carrier, rolling, base_w2 = [], [], [], [], []
        meta = self._chain_meta
        for k, wheel in enumerate(model.wheels):
            c = contacts[k][0]
            carried, axle_col, lever2 = self._carried(meta[k], geo.chains[k], c, qdot)
            omega = float(qdot.get(wheel.joint, 0.0))
            var = joint_var * lever2 + wheel_var * (axle_col[0] * axle_col[0]
                                                    + axle_col[1] * axle_col[1]
                                                    + axle_col[2] * axle_col[2])
            points.append(c)
            # FK-1: v_b + w_b x c = -(carried + omega * axle column)
            rhs.append((-(carried[0] + omega * axle_col[0]), -(carried[1] + omega * axle_col[1]),
                        -(carried[2] + omega * axle_col[2])))
            carrier.append(carried)
            rolling.append(self.radius * omega)
            base_w2.append(1.0 / var)
        gyro_w2 = 1.0 / noise.gyro_noise ** 2 if g is not None else 0.0
        if self._skid:
            blocks = _skid_rows(points, geo.axle, geo.x_c)
            solve = partial(_rows_solve, blocks)
            residuals = partial(_rows_residuals, blocks)
        else:
            solve = partial(_normal_solve, points)
            residuals = partial(_residuals, points=points)
        factor = [1.0] * n
        for _ in range(ROBUST_ITERATIONS if robust else 1):
            row_w2 = [b * f * f for b, f in zip(base_w2, factor)]
            twist, cov_unit = solve(rhs, row_w2, gyro_w2, g)
            if not robust:
                break
            # Huber weights per wheel on its residual in units of its noise, scaled by the
            # median wheel (so general disagreement over bumps down-weights no one)
            res = residuals(twist, rhs=rhs)
            err = [math.sqrt((r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) * b)
                   for r, b in zip(res, base_w2)]
            cut = HUBER_K * max(1.0, 1.4826 * _median(err))
            new = [min(1.0, cut / max(e, 1e-12)) for e in err]
            if all(abs(a - b) <= 1e-6 + 1e-3 * abs(b) for a, b in zip(new, factor)):
                break
            factor = new
        res = residuals(twist, rhs=rhs)
        sq = [r[0] * r[0] + r[1] * r[1] + r[2] * r[2] for r in res]
        chi2 = math.fsum(s * wgt for s, wgt in zip(sq, row_w2))
        rows = 3 * n
        if g is not None:
            dw = (twist[3] - g[0], twist[4] - g[1], twist[5] - g[2])
            chi2 += gyro_w2 * (dw[0] * dw[0] + dw[1] * dw[1] + dw[2] * dw[2])
            rows += 3
        dof = max(rows - 6, 1)
        scale2 = max(1.0, chi2 / dof)
        cov = scale2 * cov_unit
        vx, vy, vz, wx, wy, wz = twist
        ground = []
        for (c, _, t), car in zip(contacts, carrier):
            mx = vx + wy * c[2] - wz * c[1] + car[0]
            my = vy + wz * c[0] - wx * c[2] + car[1]
            mz = vz + wx * c[1] - wy * c[0] + car[2]
            ground.append(mx * t[0] + my * t[1] + mz * t[2])
        residual = np.array(res)
        return FKResult(twist=np.array(twist), covariance=0.5 * (cov + cov.T),
                        noise_covariance=0.5 * (cov_unit + cov_unit.T), residual=residual,
                        residual_norm=np.sqrt(np.array(sq)),
                        residual_rms=math.sqrt(math.fsum(sq) / (3 * n)),
                        chi2_dof=chi2 / dof, ground_speed=np.array(ground),
                        rolling_speed=np.array(rolling),
                        contacts=_contact_arrays(geo.centre, geo.axle, contacts),
                        wheel_weights=np.array(factor))

    def wheel_ground_speeds(self, q: Mapping[str, float], twist, contact_angles=None,
                            attitude=None, qdot: Optional[Mapping[str, float]] = None
                            ) -> np.ndarray:
        """Each wheel's travelling speed along its ground tangent for a body twist, m/s.

        The speed is that of the wheel's contact point carried by everything but the wheel's
        own spin (body twist, rocker, bogie and steering rates), along the contact tangent
        ``t_i``: ``(v_b + w_b x c_i + sum_{j != axle} qdot_j k_j x (c_i - p_j)) . t_i``. By FK-1 a
        wheel that rolls without slip has exactly ``r * omega_i`` here, so this is the ``v`` of
        seed 002's slip ratio S = (r omega - v) / (r omega).

        Args:
            q: joint angles, rad. twist: (6,) base_link twist in base_link (v_x, v_y, v_z, w_x,
                w_y, w_z), m/s and rad/s. contact_angles: (n,) rad or None (NaN = unknown).
            attitude: base_link -> world; None: level. qdot: passive / steering joint rates,
                rad/s (None: suspension still).
        Returns:
            (n_wheels,) m/s in wheel order, + forward.
        """
        tw = np.asarray(twist, dtype=float).reshape(-1)
        if tw.shape != (6,) or not np.all(np.isfinite(tw)):
            raise KinematicsError(f'twist needs 6 finite values, got {twist!r}')
        vx, vy, vz, wx, wy, wz = tw.tolist()
        geo = self._geometry(q)
        rho = _per_wheel('contact_angles', contact_angles, len(self.model.wheels),
                         allow_nan=True)
        contacts = self._contacts(geo.centre, geo.axle, rho, _world_up(attitude))
        qdot = qdot or {}
        out = []
        for (c, _, t), meta, chain in zip(contacts, self._chain_meta, geo.chains):
            car, _, _ = self._carried(meta, chain, c, qdot)
            mx = vx + wy * c[2] - wz * c[1] + car[0]
            my = vy + wz * c[0] - wx * c[2] + car[1]
            mz = vz + wx * c[1] - wy * c[0] + car[2]
            out.append(mx * t[0] + my * t[1] + mz * t[2])
        return np.array(out)


def _root_coefficients(k: tuple, a0: tuple) -> tuple:
    """x and y components of a0 - k (k.a0), k x a0 and (k.a0) k: the A, B, C of
    ``RoverKinematics._roots`` are their dot products with the planar contact velocity."""
    ka = k[0] * a0[0] + k[1] * a0[1] + k[2] * a0[2]
    kxa = cross3(k, a0)
    return (a0[0] - ka * k[0], a0[1] - ka * k[1], kxa[0], kxa[1], ka * k[0], ka * k[1])


def _world_up(attitude) -> tuple:
    """World up in base_link coordinates: the bottom row of the rotation base_link -> world."""
    if attitude is None:
        return (0.0, 0.0, 1.0)
    return _rotation9(attitude)[6:]


def _contact_arrays(centres, axles, contacts) -> ContactGeometry:
    return ContactGeometry(centre=np.array(centres), axle=np.array(axles),
                           normal=np.array([c[1] for c in contacts]),
                           point=np.array([c[0] for c in contacts]),
                           tangent=np.array([c[2] for c in contacts]))


def _residuals(twist, points, rhs) -> list:
    """FK-1 residual per wheel, v_b + w_b x c_k - b_k, m/s."""
    vx, vy, vz, wx, wy, wz = twist
    return [(vx + wy * c[2] - wz * c[1] - b[0], vy + wz * c[0] - wx * c[2] - b[1],
             vz + wx * c[1] - wy * c[0] - b[2]) for c, b in zip(points, rhs)]


def _skid_rows(points, axles, x_c: float) -> np.ndarray:
    """(n, 3, 6) FK-1 rows of skid-steered wheels: wheel k's rolling and no-penetration rows
    at its contact c_k, and its lateral row (along its axle a_k) at the point c~_k of the
    turning-centre line x = x_c beside it (c_k with x replaced by x_c):

        A_k = (I - a_k a_k^T) [I, -[c_k]x] + a_k a_k^T [I, -[c~_k]x],  A_k (v_b, w_b) = b_k.

    A skid-steered rover turns about that line (IK-1 puts the centre of rotation on it), so a
    wheel at x_k slides sideways at w_z (x_k - x_c): the contact's own lateral row would read
    that slide as a twist. The rolling rows are unchanged, so the yaw rate comes from the
    wheel speeds' difference side to side."""
    out = np.empty((len(points), 3, 6))
    for k, (c, a) in enumerate(zip(points, axles)):
        a = np.asarray(a, dtype=float)
        lateral = np.outer(a, a)
        at_c = np.hstack([np.eye(3), -_skew(c)])
        at_line = np.hstack([np.eye(3), -_skew((x_c, c[1], c[2]))])
        out[k] = (np.eye(3) - lateral) @ at_c + lateral @ at_line
    return out


def _skew(c) -> np.ndarray:
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def _rows_solve(blocks, rhs, w2, gyro_w2, gyro) -> tuple:
    """``_normal_solve`` for general per-wheel rows (``_skid_rows``): the same weighted least
    squares, sum_k s_k A_k^T A_k (+ the gyro rows), by numpy."""
    s = np.asarray(w2, dtype=float)
    b = np.asarray(rhs, dtype=float)
    normal = np.einsum('k,kri,krj->ij', s, blocks, blocks)
    vec = np.einsum('k,kri,kr->i', s, blocks, b)
    if gyro is not None:
        normal[3:, 3:] += gyro_w2 * np.eye(3)
        vec[3:] += gyro_w2 * np.asarray(gyro, dtype=float)
    try:
        cov_unit = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        cov_unit = np.linalg.pinv(normal)
    return (cov_unit @ vec).tolist(), cov_unit


def _rows_residuals(blocks, twist, rhs) -> list:
    """Per-wheel residual A_k x - b_k of ``_skid_rows``, m/s."""
    res = blocks @ np.asarray(twist, dtype=float) - np.asarray(rhs, dtype=float)
    return [tuple(r) for r in res.tolist()]


def _median(values: list) -> float:
    s = sorted(values)
    h = len(s) // 2
    return s[h] if len(s) % 2 else 0.5 * (s[h - 1] + s[h])


def _normal_solve(points, rhs, w2, gyro_w2, gyro) -> tuple:
    """(twist as 6 floats, (A^T W A)^-1) of the weighted FK-1 least squares, from the normal
    equations accumulated per wheel (``RoverKinematics.forward``). A singular system (every
    contact collinear) gets the minimum-norm solution by the pseudo-inverse."""
    s0 = s1x = s1y = s1z = 0.0
    sxx = sxy = sxz = syy = syz = szz = 0.0
    rv0 = rv1 = rv2 = rw0 = rw1 = rw2 = 0.0
    for (cx, cy, cz), (b0, b1, b2), s in zip(points, rhs, w2):
        s0 += s
        s1x += s * cx
        s1y += s * cy
        s1z += s * cz
        sxx += s * (cy * cy + cz * cz)
        syy += s * (cx * cx + cz * cz)
        szz += s * (cx * cx + cy * cy)
        sxy -= s * cx * cy
        sxz -= s * cx * cz
        syz -= s * cy * cz
        rv0 += s * b0
        rv1 += s * b1
        rv2 += s * b2
        rw0 += s * (cy * b2 - cz * b1)
        rw1 += s * (cz * b0 - cx * b2)
        rw2 += s * (cx * b1 - cy * b0)
    if gyro is not None:
        sxx += gyro_w2
        syy += gyro_w2
        szz += gyro_w2
        rw0 += gyro_w2 * gyro[0]
        rw1 += gyro_w2 * gyro[1]
        rw2 += gyro_w2 * gyro[2]
    normal = np.array([[s0, 0.0, 0.0, 0.0, s1z, -s1y],
                       [0.0, s0, 0.0, -s1z, 0.0, s1x],
                       [0.0, 0.0, s0, s1y, -s1x, 0.0],
                       [0.0, -s1z, s1y, sxx, sxy, sxz],
                       [s1z, 0.0, -s1x, sxy, syy, syz],
                       [-s1y, s1x, 0.0, sxz, syz, szz]])
    b = np.array([rv0, rv1, rv2, rw0, rw1, rw2])
    try:   # 6x6, positive definite unless every contact is collinear
        cov_unit = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        cov_unit = np.linalg.pinv(normal)
    return (cov_unit @ b).tolist(), cov_unit


def wheel_ground_speeds(model: RoverModel, q: Mapping[str, float], twist, contact_angles=None,
                        attitude=None, qdot: Optional[Mapping[str, float]] = None
                        ) -> np.ndarray:
    """Per-wheel ground speeds (m/s, wheel order) for a base_link twist: see
    ``RoverKinematics.wheel_ground_speeds``. For repeated calls keep a RoverKinematics."""
    return RoverKinematics(model).wheel_ground_speeds(q, twist, contact_angles=contact_angles,
                                                      attitude=attitude, qdot=qdot)


# --------------------------------------------------------------------------------------------
# Odometry
# --------------------------------------------------------------------------------------------

@dataclass
class OdomState:
    """Odometry at one instant: odom -> base_link.

    position: (3,) m, odom. orientation: (4,) quaternion (x, y, z, w). rotation: 3x3 base_link ->
    odom. twist: (6,) base_link twist in base_link. pose_covariance: (6, 6) over (x, y, z, roll,
    pitch, yaw) (nav_msgs/Odometry order). twist_covariance: (6, 6). distance: path length, m.
    """

    position: np.ndarray
    orientation: np.ndarray
    rotation: np.ndarray
    twist: np.ndarray
    pose_covariance: np.ndarray
    twist_covariance: np.ndarray
    distance: float = 0.0
    stamp: float = 0.0


@dataclass
class Odometry:
    """3D dead reckoning: the body velocity rotated into odom and integrated (trapezoid rule).

    The body's linear velocity (``velocity_source``): 'estimate', the traction controller's
    velocity filter (``rover_control.estimation.body_velocity``: the IMU integrated and corrected
    by the wheels that do not slip), when one answering a state at most ``velocity_timeout`` s
    before this one is given, else the FK's; 'wheels', the FK's always. The angular velocity is
    the FK's (gyro-fused) either way. With the estimate, the position covariance grows by its
    covariance, all of it taken as the persistent (correlated) part below: the filter's error
    changes slowly, and while no wheel corrects it (every wheel slipping: dead reckoning on the
    IMU alone) its covariance, and so the odometry's, grows with the IMU's noise and bias.

    odom starts at the first update: its origin at base_link's position then, its z up and its x
    the rover's heading then (REP 105). Orientation:
      heading_source 'imu': the IMU attitude, its yaw taken relative to the first reading (an
          AHRS-style IMU whose yaw does not drift; roll and pitch are gravity-referenced).
      heading_source 'fk': roll and pitch from the IMU, yaw integrated from the fused FK yaw
          rate (world z component of the body angular velocity).
    Covariance (first-order propagation): position grows by G Q G^T (G = dt [R 0; 0 z^T R],
    body twist to position and yaw steps) and by the yaw uncertainty times the lever of each
    step (e_z x dp); yaw either accumulates the FK yaw-rate variance ('fk') or is the IMU's
    orientation variance ('imu'); roll and pitch carry the IMU's. Q splits the FK covariance in
    two: the encoder / gyro noise, white from sample to sample, and the excess the residual shows
    (wheels disagreeing: slip, unknown contact angles over bumps), which persists while the rover
    crosses a bump. The excess is modelled as a first-order Markov velocity error of correlation
    time tau, whose integral grows like 2 sigma^2 tau T (not sigma^2 dt T), so it enters each
    step with weight (1 + 2 tau / dt). Never zero: the FK covariance is floored by the noise.
    Without an attitude (no IMU yet, or a dropout) the body is taken as level (roll / pitch
    1-sigma UNKNOWN_TILT) and the yaw is integrated from the FK, whatever heading_source says;
    the IMU's yaw is re-anchored to the odom yaw when it returns, so the pose never jumps.

    Args (the kinematics node's parameters of the same names, but max_gap):
        heading_source: 'imu' or 'fk'.
        orientation_noise: IMU attitude noise, rad (1-sigma per axis).
        max_gap: s; a longer time step is not integrated (data gap), only the time advances.
        residual_correlation_time: tau, s (0: treat the excess as white noise too).
    """

    heading_source: str = setting('imu', "odometry yaw: 'imu' (attitude, relative to the start) "
                                  "or 'fk' (integrated body yaw rate)", choices=('imu', 'fk'),
                                  read_only=True)
    orientation_noise: float = setting(0.002, 'IMU attitude noise (1 sigma): odometry '
                                       'orientation covariance', 'rad', 1e-6, 1.0)
    max_gap: float = 0.5
    residual_correlation_time: float = setting(1.0, 'how long a wheel disagreement (slip, '
                                               'bumps) persists: odometry covariance growth '
                                               'from the FK residual', 's', 0.0, 60.0)
    velocity_source: str = setting('estimate', "odometry's linear velocity: 'estimate' (the "
                                   "traction controller's body_velocity, slip-aware and "
                                   "IMU-fused; the wheels' FK while none is fresh) or 'wheels' "
                                   '(the FK always)', choices=('estimate', 'wheels'))
    velocity_timeout: float = setting(0.1, 'oldest body_velocity the odometry integrates (its '
                                      'stamp behind the state), older: the FK', 's', 0.005, 1.0)
    _state: Optional[OdomState] = field(default=None, repr=False)
    _yaw0: float = 0.0
    _yaw: float = 0.0
    _cov: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)), repr=False)
    _v_odom: tuple = field(default=(0.0, 0.0, 0.0), repr=False)
    _wz: float = 0.0
    _anchored: bool = False
    source: str = field(default='', repr=False)   # where the last update's velocity came from

    def __post_init__(self):
        check(self, KinematicsError)

    @property
    def state(self) -> Optional[OdomState]:
        return self._state

    def reset(self):
        """Forget everything: the next update starts a new odom frame."""
        self._state = None
        self._cov = np.zeros((4, 4))
        self._anchored = False

    def update(self, stamp: float, fk: FKResult, attitude=None,
               velocity: Optional[BodyVelocity] = None) -> OdomState:
        """Integrate to ``stamp`` (s) with the FK result, the attitude (base_link -> world) and
        the latest body-velocity estimate (or None); ``source`` then says which velocity was
        used, and why not the estimate.

        A stamp that does not advance, or a gap longer than ``max_gap``, integrates nothing.
        (Rotations and vectors in plain floats; the covariance products in numpy.)
        """
        stamp = _finite('stamp', stamp)
        twist, sig, noise_cov = fk.twist, fk.covariance, fk.noise_covariance
        if self.velocity_source == 'wheels':
            self.source = 'wheels (velocity_source)'
        elif velocity is None:
            self.source = 'wheels (no body_velocity yet)'
        elif not -1e-9 <= stamp - velocity.stamp <= self.velocity_timeout:
            self.source = (f'wheels (body_velocity {stamp - velocity.stamp:.3f} s behind, '
                           f'beyond {self.velocity_timeout:g} s)')
        else:
            self.source = 'estimate'
            twist = twist.copy()
            twist[:3] = velocity.linear
            sig, noise_cov = sig.copy(), noise_cov.copy()
            sig[:3, :] = sig[:, :3] = 0.0
            sig[:3, :3] = velocity.covariance
            noise_cov[:3, :] = noise_cov[:, :3] = 0.0
        have_attitude = attitude is not None
        r = _rotation9(attitude)
        yaw_imu = math.atan2(r[3], r[0])
        c, s = math.cos(yaw_imu), math.sin(yaw_imu)
        tilt = (c * r[0] + s * r[3], c * r[1] + s * r[4], c * r[2] + s * r[5],     # Rz(-yaw) R
                c * r[3] - s * r[0], c * r[4] - s * r[1], c * r[5] - s * r[2],
                r[6], r[7], r[8])
        sigma_o2 = self.orientation_noise ** 2 if have_attitude else UNKNOWN_TILT ** 2
        first = self._state is None
        if first:
            self._yaw = 0.0
        dt = 0.0 if first else stamp - self._state.stamp
        integrate = (not first) and 0.0 < dt <= self.max_gap
        if first:   # odom at the rover, facing its x
            position, distance = [0.0, 0.0, 0.0], 0.0
            cov = np.diag([0.0, 0.0, 0.0, self.orientation_noise ** 2])
        else:       # (time going backwards integrates nothing and keeps the pose)
            position = self._state.position.tolist()
            distance = self._state.distance
            cov = self._cov.copy()
        # The IMU's yaw is used relative to where it was when odometry first had it, so the
        # odom yaw stays continuous across a start without IMU or a dropout.
        vx, vy, vz, wx, wy, wz = twist.tolist()
        wz_world_new = tilt[6] * wx + tilt[7] * wy + tilt[8] * wz  # world z of the body rate
        yaw = self._yaw + (0.5 * (self._wz + wz_world_new) * dt if integrate else 0.0)
        imu_yaw = self.heading_source == 'imu' and have_attitude
        if imu_yaw:
            if not self._anchored:
                self._yaw0 = yaw_imu - yaw
            yaw = wrap_angle(yaw_imu - self._yaw0)
        self._anchored = imu_yaw
        c, s = math.cos(yaw), math.sin(yaw)
        rot_ob = (c * tilt[0] - s * tilt[3], c * tilt[1] - s * tilt[4], c * tilt[2] - s * tilt[5],
                  s * tilt[0] + c * tilt[3], s * tilt[1] + c * tilt[4], s * tilt[2] + c * tilt[5],
                  tilt[6], tilt[7], tilt[8])                                   # Rz(yaw) tilt
        v_odom = matvec9(rot_ob, (vx, vy, vz))
        rot_ob_m = np.array(rot_ob).reshape(3, 3)
        if integrate:
            v0 = self._v_odom
            dp = (0.5 * (v0[0] + v_odom[0]) * dt, 0.5 * (v0[1] + v_odom[1]) * dt,
                  0.5 * (v0[2] + v_odom[2]) * dt)
            position = [position[0] + dp[0], position[1] + dp[1], position[2] + dp[2]]
            distance += math.sqrt(dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2])
            # G maps the body twist to (dp, dyaw) over this step.
            g = np.zeros((4, 6))
            g[:3, :3] = rot_ob_m * dt
            g[3, 3:] = (tilt[6] * dt, tilt[7] * dt, tilt[8] * dt)
            f = np.eye(4)
            f[0, 3], f[1, 3] = -dp[1], dp[0]   # e_z x dp
            q = noise_cov + (sig - noise_cov) * (1.0 + 2.0 * self.residual_correlation_time / dt)
            cov = f @ cov @ f.T + g @ q @ g.T
        if imu_yaw:
            cov[3, :3] = 0.0
            cov[:3, 3] = 0.0
            cov[3, 3] = sigma_o2
        self._cov = cov = 0.5 * (cov + cov.T)
        self._yaw = yaw
        self._wz = wz_world_new
        self._v_odom = v_odom
        pose_cov = np.zeros((6, 6))
        pose_cov[:3, :3] = cov[:3, :3]
        pose_cov[:3, 5] = cov[:3, 3]
        pose_cov[5, :3] = cov[3, :3]
        pose_cov[3, 3] = pose_cov[4, 4] = sigma_o2
        pose_cov[5, 5] = cov[3, 3]
        # An unmoved rover still has a floor on its position variance (never zeros).
        floor = max(min(float(sig[0, 0]), float(sig[1, 1]), float(sig[2, 2])), 1e-12) * 1e-4
        for i in range(3):
            if pose_cov[i, i] < floor:
                pose_cov[i, i] = floor
        orientation = np.array(mat9_quaternion(rot_ob))
        self._state = OdomState(position=np.array(position), orientation=orientation,
                                rotation=rot_ob_m, twist=twist.copy(), pose_covariance=pose_cov,
                                twist_covariance=sig.copy(), distance=distance, stamp=stamp)
        return self._state


# --------------------------------------------------------------------------------------------
# Command shaping
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CommandLimits:
    """Limits on the commanded body velocity (the kinematics node's parameters of the same
    names). A command beyond ``reject_factor`` times a limit is refused as absurd (a unit
    mistake, mm/s or deg/s, more likely than intent); within it, commands are clipped to the
    limits. ``max_linear_speed``'s upper bound here is for the default vehicle; the node sets
    its own vehicle's top speed (wheel speed limit x radius)."""

    max_linear_speed: float = setting(0.5, 'forward speed limit (commands beyond are clipped), '
                                      "at most the rover's top speed (wheel speed limit x "
                                      'radius)', 'm/s', 0.01, 1000.0)
    max_angular_speed: float = setting(1.5, 'yaw rate limit (commands beyond are clipped)',
                                       'rad/s', 0.01, 10.0)
    max_linear_accel: float = setting(1.0, 'forward acceleration / deceleration limit',
                                      'm/s^2', 0.01, 20.0)
    max_angular_accel: float = setting(3.0, 'yaw acceleration / deceleration limit',
                                       'rad/s^2', 0.01, 50.0)
    cmd_timeout: float = setting(0.5, 'decelerate to zero when cmd_vel is older than this', 's',
                                 0.01, 10.0)
    reject_factor: float = setting(10.0, 'refuse commands beyond this multiple of a speed '
                                   'limit', '', 1.0, 1000.0)

    def validated(self) -> 'CommandLimits':
        return check(self, KinematicsError)


class CommandShaper:
    """Turns raw (v, w) commands into a limited, rate-limited, timed-out command.

    ``set_command(v, w, t)`` validates and stores a command received at time t (s);
    ``step(t)`` moves the output toward the stored command (or toward zero once it is older than
    ``timeout``) at the acceleration limits and returns (v, w); v and w move by one common
    fraction of their distance to the target, so the turning radius stays that of the target
    while ramping from rest (the steering is not made to chase a sweeping radius). ``hold()``
    sets the output to zero (the drive waits for the steering; it then ramps up from rest).
    """

    def __init__(self, limits: CommandLimits = CommandLimits()):
        self.limits = limits.validated()
        self.target = (0.0, 0.0)
        self.output = (0.0, 0.0)
        self.command_time: Optional[float] = None
        self._last_step: Optional[float] = None
        self.timed_out = True

    def set_limits(self, limits: CommandLimits):
        self.limits = limits.validated()

    def check(self, v, w) -> Optional[str]:
        """Why the command (v, w) is refused, or None if it is acceptable."""
        lim = self.limits
        try:
            v, w = float(v), float(w)
        except (TypeError, ValueError):
            return 'not a number'
        if not (math.isfinite(v) and math.isfinite(w)):
            return f'non-finite command v={v}, w={w}'
        if abs(v) > lim.reject_factor * lim.max_linear_speed:
            return (f'absurd linear speed {v:g} m/s (limit {lim.max_linear_speed:g}, refused '
                    f'beyond {lim.reject_factor:g}x)')
        if abs(w) > lim.reject_factor * lim.max_angular_speed:
            return (f'absurd yaw rate {w:g} rad/s (limit {lim.max_angular_speed:g}, refused '
                    f'beyond {lim.reject_factor:g}x)')
        return None

    def set_command(self, v, w, t: float) -> Optional[str]:
        """Store a command received at t (s); returns the refusal reason, or None."""
        reason = self.check(v, w)
        if reason:
            return reason
        lim = self.limits
        self.target = (_clip(float(v), lim.max_linear_speed),
                       _clip(float(w), lim.max_angular_speed))
        self.command_time = float(t)
        return None

    def hold(self):
        """Zero the output now (drive held, e.g. while the steering settles)."""
        self.output = (0.0, 0.0)

    def step(self, t: float) -> tuple:
        """The shaped (v, w) at time t (s)."""
        lim = self.limits
        t = float(t)
        dt = 0.0 if self._last_step is None else t - self._last_step
        if dt < 0.0:    # time went backwards (simulation reset): start from rest
            self.output = (0.0, 0.0)
            self.command_time = None
            dt = 0.0
        dt = min(dt, 1.0)
        self._last_step = t
        self.timed_out = self.command_time is None or t - self.command_time > lim.cmd_timeout
        target = (0.0, 0.0) if self.timed_out else self.target
        v, w = _slew(self.output, target, (lim.max_linear_accel * dt,
                                           lim.max_angular_accel * dt))
        # Clip again: limits may have been lowered live.
        self.output = (_clip(v, lim.max_linear_speed), _clip(w, lim.max_angular_speed))
        return self.output


def _clip(x: float, limit: float) -> float:
    """x clipped to [-limit, limit]."""
    return -limit if x < -limit else (limit if x > limit else float(x))


def _slew(current: tuple, target: tuple, max_step: tuple) -> tuple:
    """Move ``current`` toward ``target`` along the straight line between them, as far as the
    per-axis ``max_step`` allows. Both axes share one fraction, so a ramp from rest keeps the
    target's turning radius v / w all the way (per-axis slewing would sweep the radius and make
    the steering chase it)."""
    frac = 1.0
    for c, t, m in zip(current, target, max_step):
        d = abs(t - c)
        if d > 0.0:
            frac = min(frac, m / d)
    return tuple(c + frac * (t - c) for c, t in zip(current, target))


def steering_settled(targets: Sequence[float], measured: Sequence[float],
                     threshold: float) -> tuple:
    """(settled, worst error rad): every steered wheel within ``threshold`` rad of its target."""
    t = np.asarray(targets, dtype=float).reshape(-1).tolist()
    m = np.asarray(measured, dtype=float).reshape(-1).tolist()
    if len(t) != len(m):
        raise KinematicsError(f'{len(t)} steering targets for {len(m)} measured angles')
    if not t:
        return True, 0.0
    errors = [abs(a - b) for a, b in zip(t, m)]
    worst = math.nan if any(e != e for e in errors) else max(errors)   # NaN: never settled
    return worst <= threshold, worst
