"""Wheel-ground contact angles from wheel encoders, suspension encoders and the IMU.

Seed 002 section 3 (Thianwiboon & Sangveraphunsiri, after Iagnemma & Dubowsky): a closed form per
bogie (eqs. (1)-(4)) and for the rear wheel through the rocker (eq. (5)), plus (beyond the
paper) an extended Kalman filter per side that carries the angles through unobservable
stretches. Pure module: no rclpy. The derivations, the observability argument and the reasons
for the filter's design are in docs/design.md, "Contact angles".

Frames and units (SI: m, s, rad). Everything happens in the rover's pitch plane, perpendicular
to the body y axis y_b: its horizontal is h = (y_b x z_world) / |y_b x z_world|, its up
u = h x y_b, and an in-plane angle is measured from h, positive towards u. The body's in-plane
pitch theta is nose-up positive (minus REP 103 pitch without roll); a contact angle rho_i is the
ground tangent's angle from h in the wheel plane, positive when the ground rises ahead (the
plant's truth convention). Lengths and joint axes come from the RoverModel tree at the measured
joint angles; which wheels form a side comes from the vehicle layout (``rover_control.vehicles``).

* ``closed_form_side``: eqs. (1)-(5) for one rocker-bogie side, solved as a triangle of
  wheel-centre velocities; ``paper_bogie_angles`` is eqs. (3)-(4) literally.
* ``closed_form_sensitivity``: the first-order noise propagation that decides observability.
* ``PlanarKinematics``: joint angles, rates and the gyro as per-side planar wheel-centre
  velocities (V_i = V_0 + W_i, body x-z).
* ``ContactAngleEstimator``: closed form, filter and output fusion per sample; each wheel's
  angle (rad), 1-sigma, observed and slip flags (``Estimate``).

Assumptions: one contact point per wheel in the pitch plane; straight driving in the planar
model (a turning corner wheel's lateral motion shows as a kinematic residual).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Optional, Sequence

import numpy as np
from scipy.stats import chi2

from rover_control.model.description import RoverModel
from rover_control.model.settings import check, setting
from rover_control.model.spatial import quaternion_mat9
from rover_control.model.tree import TreeWalk
from rover_control.vehicles import layout_of, Side, VehicleError

ESTIMATORS = ('filter', 'closed_form')
_DIAG3 = (np.arange(3), np.arange(3))


class ContactAngleError(ValueError):
    """The rover has no layout the requested estimator supports, or a setting is invalid."""


# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class EstimatorConfig:
    """Noise figures and tuning, SI units: each field is the contact_angle_estimator node's
    parameter of that name, declared once here (``rover_control.model.settings``: default,
    unit, range, description). ``terrain_slope_sigma`` and ``terrain_slope_rate`` are the
    filter's terrain prior; a restart iterates at least 3 times whatever ``iterations`` says;
    the ``shape_*`` settings are those of the output's quadratic-ground relations
    (``_shape_fusion``).
    """

    estimator: str = setting('filter', 'what contact_angles carries: filter (EKF) or closed_form '
                             '(seed 002 eqs. 1-5 per sample)', choices=ESTIMATORS)
    gyro_noise: float = setting(0.002, 'gyro white noise (1 sigma)', 'rad/s', 0.0, 1.0)
    joint_velocity_noise: float = setting(0.005, 'encoder rate noise of every joint (1 sigma)',
                                          'rad/s', 0.0, 10.0)
    attitude_noise: float = setting(0.002, 'IMU attitude noise (1 sigma)', 'rad', 0.0, 1.0)
    speed_noise_fraction: float = setting(0.02, 'unmodelled rolling-speed error (slip, rolling '
                                          'radius) as a fraction of the speed', '', 0.0, 1.0)
    terrain_slope_sigma: float = setting(0.1, 'spread of the contact angle about the chord: '
                                         'start-up, restarts and the closed-form fallback sigma',
                                         'rad', 0.005, 1.5)
    terrain_slope_rate: float = setting(0.4, 'filter: random-walk intensity of a contact angle '
                                        'per distance rolled', 'rad/sqrt(m)', 0.0001, 100.0)
    chord_sigma: float = setting(0.05, 'filter: chord-measurement error of a two-wheel side',
                                 'rad', 0.001, 1.5)
    chord_sigma_min: float = setting(0.01, 'filter: floor of the estimated chord-measurement '
                                     'error', 'rad', 0.0001, 1.5)
    chord_length: float = setting(0.03, 'filter: distance over which chord errors are correlated',
                                  'm', 0.001, 100.0)
    gate_probability: float = setting(0.999, 'chi-square probability of the innovation gate', '',
                                      0.5, 0.999999999)
    reset_after: int = setting(10, 'filter: rejected updates in a row before a side restarts', '',
                               1, 100000)
    iterations: int = setting(1, 'filter: Gauss-Newton iterations per update', '', 1, 50)
    speed_process_noise: float = setting(0.05, 'filter: random-walk intensity of the '
                                         'rolling-speed states', 'm/s^1.5', 1e-06, 100.0)
    observed_sigma: float = setting(math.radians(3.0), 'largest 1-sigma still flagged observed',
                                    'rad', 0.0001, 1.5)
    min_speed: float = setting(0.01, 'below this rolling speed a wheel is not observed', 'm/s',
                               1e-06, 10.0)
    stall_angle_rate: float = setting(0.3, 'filter: angle random walk per second while a wheel '
                                      'stalls', 'rad/sqrt(s)', 0.0, 100.0)
    stall_speed_fraction: float = setting(0.5, 'a wheel slower than this fraction of its recent '
                                          'mean speed is stalling', '', 0.0, 1.0)
    speed_average_time: float = setting(0.2, 'time constant of that recent mean speed', 's', 0.001,
                                        100.0)
    angle_limit: float = setting(math.pi / 2.0, 'physical bound of every estimate, +-', 'rad',
                                 0.1, math.pi / 2.0)
    fallback_hold_distance: float = setting(0.0, 'closed form: distance over which the last '
                                            'observed value is held before falling back to the '
                                            'chord', 'm', 0.0, 100.0)
    shape_sigma_min: float = setting(0.002, 'filter output: floor of the estimated error of the '
                                     'quadratic-ground relations (tilt, curvature)', 'rad', 0.0001,
                                     1.5)
    shape_window: float = setting(0.03, 'filter output: distance over which that error is '
                                  "estimated from the relations' innovations", 'm', 0.001, 100.0)
    shape_prior_distance: float = setting(0.01, 'filter output: rolling the start-up guess of '
                                          'that error (chord_sigma) is worth', 'm', 1e-06, 100.0)
    shape_raise_probability: float = setting(0.99, 'filter output: chi-square probability beyond '
                                             'which an innovation raises that error at once', '',
                                             0.5, 0.999999999)

    def validated(self) -> 'EstimatorConfig':
        """Return self, or raise ContactAngleError naming the first bad field."""
        return check(self, ContactAngleError)


# --------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------

def pitch_plane_pitch(orientation) -> float:
    """In-plane body pitch theta (rad, nose UP positive) from a quaternion (x, y, z, w).

    theta = atan2(x_b . u, x_b . h) with h = y_b x z / |y_b x z|, u = h x y_b (see module
    docstring). Equals minus the REP 103 pitch without roll. Raises ValueError when the
    body's y axis is vertical (rolled 90 deg: no pitch plane).
    """
    # plain floats: the columns x_b, y_b of R, and the two cross products by hand
    m = quaternion_mat9(orientation)
    xb0, xb1, xb2 = m[0], m[3], m[6]
    yb0, yb1, yb2 = m[1], m[4], m[7]
    norm = math.sqrt(yb1 * yb1 + yb0 * yb0)        # h = y_b x z = (yb1, -yb0, 0)
    if norm < 1e-6:
        raise ValueError('body y axis is vertical: no pitch plane')
    h0, h1 = yb1 / norm, -yb0 / norm
    u0, u1, u2 = h1 * yb2, -h0 * yb2, h0 * yb1 - h1 * yb0      # u = h x y_b
    return math.atan2(xb0 * u0 + xb1 * u1 + xb2 * u2, xb0 * h0 + xb1 * h1)


def paper_bogie_angles(a: float, b: float, mu_b: float) -> tuple:
    """Seed 002 eqs. (3)-(4) literally: (rho1, rho2), rad, for a = L_b mudot_b / v1, b = v2/v1
    and bogie pitch mu_b. Raises ValueError when a = 0 (singular) or the asin argument leaves
    [-1, 1] (inconsistent speeds). For tests and reference; the estimator uses the
    equivalent circle-intersection form."""
    if a == 0.0 or b == 0.0:
        raise ValueError('singular: a = 0 or b = 0')
    s1 = (1.0 + a * a - b * b) / (2.0 * a)
    s2 = (1.0 - a * a - b * b) / (2.0 * a * b)
    if abs(s1) > 1.0 or abs(s2) > 1.0:
        raise ValueError('inconsistent: |asin argument| > 1')
    return mu_b + math.asin(s1), mu_b + math.asin(s2)


# --------------------------------------------------------------------------------------------
# Kinematics of one sample
# --------------------------------------------------------------------------------------------

@dataclass
class PlanarSide:
    """One side at one instant, body (x, z) coordinates, SI units.

    pos (n, 2): wheel centres. w (n, 2): W_i, the centres' velocity relative to the base_link
    origin's (V_i = V_0 + W_i). v (n,): signed in-plane rolling speeds r w_i (a_i . y_b).
    gw (n, 2, m), gv (n, m): d w / d eps and d v / d eps for the raw noise sources
    eps = (omega_x, omega_y, omega_z, joint rates in model.movable_joints order).
    pivot_pos, pivot_w (2,), g_pivot (2, m): the bogie pivot, for the closed form.
    chord (n floats): body angle of each wheel's chord (line through its neighbours' centres).
    speed (n floats): |v|. centres (n [x, z] lists): pos. (Plain lists: the per-wheel
    bookkeeping is cheaper in floats.)
    """

    pos: np.ndarray
    w: np.ndarray
    v: np.ndarray
    gw: np.ndarray
    gv: np.ndarray
    chord: list
    speed: list = field(default_factory=list)
    centres: list = field(default_factory=list)
    pivot_pos: Optional[np.ndarray] = None
    pivot_w: Optional[np.ndarray] = None
    g_pivot: Optional[np.ndarray] = None


class PlanarKinematics:
    """Turns joint angles/rates and the gyro into per-side planar quantities (PlanarSide).

    Everything comes from the RoverModel tree (``rover_control.model.tree.TreeWalk``). What
    depends only on the geometry is derived once here: which wheels' axles are their joint
    frames' axes, and per tracked point (every wheel centre and every bogie pivot) the 0/1 mask
    of the movable joints carrying it. Each call walks the tree once and evaluates the points'
    Jacobians for all wheels at once (the same result as ``RoverModel.point_jacobian``, which
    the tests check). Works for any rover whose sides move in the body x-z plane.
    """

    def __init__(self, model: RoverModel, sides: Sequence[Side]):
        self.model = model
        self.sides = tuple(sides)
        self.joints = model.movable_joints
        self._col = {name: i for i, name in enumerate(self.joints)}
        self.m = 3 + len(self.joints)
        # A wheel link that is the child of its own axle joint and carries nothing needs no
        # orientation: R(a, q) a = a, so its axle is the joint frame's axis.
        parents = {j.parent for j in model.joints.values()}
        self._axle_from_frame = [model.joints[w.joint].child == w.link and w.link not in parents
                                 for w in model.wheels]
        self._walk = TreeWalk(model)
        self._key_cols = [self._col[name] for name in self._walk.key_joints]
        self._wheel_col = np.array([self._col[w.joint] for w in model.wheels], dtype=int)
        self._wheel_joint_axis = [model.joints[w.joint].axis for w in model.wheels]
        n_j = len(self.joints)

        def chain_mask(link):
            mask = np.zeros(n_j)
            for j in model.chain(link):
                if j.kind != 'fixed':
                    mask[self._col[j.name]] = 1.0
            return mask

        self._pivot_sides = [i for i, s in enumerate(self.sides) if s.pivot_link]
        self._point_links = ([w.link for w in model.wheels]
                             + [self.sides[i].pivot_link for i in self._pivot_sides])
        self._mask = np.array([chain_mask(link) for link in self._point_links])
        self._n_wheels = len(model.wheels)
        # each side's rows of the all-wheel arrays: a slice (a view) when contiguous
        self._side_rows = [slice(s.wheels[0], s.wheels[-1] + 1)
                           if list(s.wheels) == list(range(s.wheels[0], s.wheels[-1] + 1))
                           else np.array(s.wheels, dtype=int) for s in self.sides]
        self._all_axles_from_frames = all(self._axle_from_frame)

    def _frames(self, q: Sequence[float]) -> tuple:
        """Forward kinematics for joint angles ``q`` (rad, movable_joints order), base_link:
        ({link: (rotation 9-tuple, origin)} of ``TreeWalk``, the tracked points (k, 3), joint
        origins (n_movable, 3), joint axes (n_movable, 3))."""
        tree = self._walk.at(key=tuple([q[c] for c in self._key_cols]))
        links, frames = tree.links, tree.frames
        points = np.array([links[link][1] for link in self._point_links])
        both = np.array([frames[name] for name in self.joints])      # (n_movable, 2, 3)
        return links, points, both[:, 0], both[:, 1]

    def evaluate(self, q, qdot: np.ndarray, omega: np.ndarray) -> list:
        """PlanarSide per side for joint angles ``q`` (name -> rad, or an array in
        movable_joints order), rates ``qdot`` (rad/s, movable_joints order) and body angular
        velocity ``omega`` (rad/s, body frame)."""
        if isinstance(q, dict):
            q = [float(q.get(name, 0.0)) for name in self.joints]
        else:
            q = np.asarray(q, dtype=float).tolist()
        qdot = np.asarray(qdot, dtype=float)
        omega = np.asarray(omega, dtype=float)
        links, p, origins, axes = self._frames(q)
        omega_y = float(omega[1])
        # every tracked point at once: P (k, 3), Jacobian columns a_j x (p - o_j), x and z
        d = p[:, None, :] - origins[None, :, :]
        jx = (axes[:, 1] * d[:, :, 2] - axes[:, 2] * d[:, :, 1]) * self._mask
        jz = (axes[:, 0] * d[:, :, 1] - axes[:, 1] * d[:, :, 0]) * self._mask
        w_all = np.empty((len(p), 2))
        w_all[:, 0] = omega_y * p[:, 2] + jx @ qdot
        w_all[:, 1] = -omega_y * p[:, 0] + jz @ qdot
        g_all = np.zeros((len(p), 2, self.m))
        g_all[:, 0, 1] = p[:, 2]
        g_all[:, 1, 1] = -p[:, 0]
        g_all[:, 0, 3:] = jx
        g_all[:, 1, 3:] = jz
        # rolling speeds r w (a . y_b), w the axle's absolute spin (docs/design.md)
        nw = self._n_wheels
        axle = axes[self._wheel_col]
        if not self._all_axles_from_frames:
            for k, link in enumerate(self._point_links[:nw]):
                if not self._axle_from_frame[k]:
                    axle[k] = np.array(links[link][0]).reshape(3, 3) @ self._wheel_joint_axis[k]
        scale = self.model.wheel_radius * axle[:, 1]
        coeff = (axle @ axes.T) * self._mask[:nw]     # spin of the chain's joints about a
        v_all = scale * (axle @ omega + coeff @ qdot)
        gv_all = np.empty((nw, self.m))
        gv_all[:, :3] = scale[:, None] * axle
        gv_all[:, 3:] = scale[:, None] * coeff
        xz = p[:, [0, 2]]
        xz_list = xz.tolist()
        speed_list = np.abs(v_all).tolist()
        out = []
        for side, rows in zip(self.sides, self._side_rows):
            n = len(side.wheels)
            pos_s = [xz_list[k] for k in side.wheels]
            chord = []
            for i in range(n):
                (ax, az), (bx, bz) = pos_s[max(i - 1, 0)], pos_s[min(i + 1, n - 1)]
                chord.append(math.atan2(az - bz, ax - bx))
            out.append(PlanarSide(pos=xz[rows], w=w_all[rows], v=v_all[rows], gw=g_all[rows],
                                  gv=gv_all[rows], chord=chord,
                                  speed=[speed_list[k] for k in side.wheels], centres=pos_s))
        for k, s in enumerate(self._pivot_sides):
            i = nw + k
            out[s].pivot_pos, out[s].pivot_w, out[s].g_pivot = xz[i], w_all[i], g_all[i]
        return out


# --------------------------------------------------------------------------------------------
# Closed form
# --------------------------------------------------------------------------------------------

@dataclass
class ClosedFormSide:
    """Closed-form result for one rocker-bogie side (front, middle, rear order).

    beta (3,): body-frame contact angles (rad; add theta for the contact angle), defined
    (finite) even when singular. triangle_gap (m/s): how far the bogie speeds violate the
    triangle inequality | |v1| - |v2| | <= |D| <= |v1| + |v2| (0 when they satisfy it; with
    D ~ 0 this is the wheel-speed disagreement). rear_residual (m/s): |V3| - |v3|.
    singular: the bogie equations carry no direction information (D or a speed ~ 0).
    """

    beta: np.ndarray
    triangle_gap: float
    rear_residual: float
    singular: bool
    velocity: Optional[np.ndarray] = None    # (3, 2) V1, V2, V3, body x-z, m/s


def _signed_angle(vx: float, vz: float, speed: float) -> float:
    """Body angle of the rolling direction of a centre moving with velocity (vx, vz) at signed
    speed ``speed`` (reversing flips the direction by pi)."""
    b = math.atan2(vz, vx)
    return (b + math.pi + math.pi) % (2.0 * math.pi) - math.pi if speed < 0 else b


def closed_form_side(v: np.ndarray, w: np.ndarray, pivot_w: np.ndarray, chord_b: float,
                     min_speed: float = 1e-6) -> ClosedFormSide:
    """Seed 002 eqs. (1)-(5) for one side (docs/design.md, "Closed form for a bogie").

    Args:
        v: (3,) signed in-plane speeds of the front, middle, rear wheel (m/s).
        w: (3, 2) their W_i (m/s, body x-z); pivot_w: (2,) W_B of the bogie pivot.
        chord_b: body angle of the bogie chord (middle -> front centre), rad: picks the root.
        min_speed: speeds below this make the side singular (m/s).
    """
    # plain floats throughout: three wheels, numpy's per-call cost would dominate
    v1, v2, v3 = (float(x) for x in v)
    (w1x, w1z), (w2x, w2z), (w3x, w3z) = np.asarray(w, dtype=float).tolist()
    pbx, pbz = (float(x) for x in pivot_w)
    dx, dz = w1x - w2x, w1z - w2z             # D = V1 - V2, measured
    dn = math.hypot(dx, dz)
    gap = max(abs(abs(v1) - abs(v2)) - dn, dn - abs(v1) - abs(v2), 0.0)
    if min(abs(v1), abs(v2)) < min_speed or dn < 1e-12:
        beta = np.full(3, chord_b)
        return ClosedFormSide(beta=beta, triangle_gap=gap, rear_residual=0.0, singular=True)
    ex, ez = math.cos(chord_b), math.sin(chord_b)
    dhx, dhz = dx / dn, dz / dn
    p = (v1 * v1 - v2 * v2 + dn * dn) / (2.0 * dn)   # component of V1 along D
    h = math.sqrt(max(v1 * v1 - p * p, 0.0))   # 0 when the triangle does not close
    # the two intersections p dh +- h n, n = dh rotated +90 deg
    ax, az = p * dhx - h * dhz, p * dhz + h * dhx
    bx, bz = p * dhx + h * dhz, p * dhz - h * dhx
    # Principal branch of eq. (3): both velocities along the chord in the rolling direction.
    s1, s2 = math.copysign(1.0, v1), math.copysign(1.0, v2)
    score_a = s1 * (ax * ex + az * ez) + s2 * ((ax - dx) * ex + (az - dz) * ez)
    score_b = s1 * (bx * ex + bz * ez) + s2 * ((bx - dx) * ex + (bz - dz) * ez)
    v1x, v1z = (ax, az) if score_a >= score_b else (bx, bz)
    v2x, v2z = v1x - dx, v1z - dz
    vbx, vbz = v1x + (pbx - w1x), v1z + (pbz - w1z)   # bogie pivot (rigid-body transfer)
    v3x, v3z = vbx + (w3x - pbx), vbz + (w3z - pbz)   # through the rocker
    beta = np.array([_signed_angle(v1x, v1z, v1), _signed_angle(v2x, v2z, v2),
                     _signed_angle(v3x, v3z, v3)])
    residual = math.hypot(v3x, v3z) - abs(v3)
    return ClosedFormSide(beta=beta, triangle_gap=gap, rear_residual=residual, singular=False,
                          velocity=np.array([[v1x, v1z], [v2x, v2z], [v3x, v3z]]))


def closed_form_sensitivity(res: ClosedFormSide, v: np.ndarray) -> Optional[np.ndarray]:
    """(4, 9) first-order sensitivity of (beta1, beta2, beta3, r3) to x = (v (3), w (3, 2)
    flattened), or None where the closed form is singular.

    Linearising |V1| = |v1| and |V1 - D| = |v2| about the solution gives
    A dV1 = (s1 dv1, s2 dv2 + u2 . dD) with A = [u1; u2] (unit velocity directions,
    s_i = sign v_i), det A = sin(beta2 - beta1): the conditioning of the bogie triangle, zero
    on flat ground, on a constant slope and wherever the speeds cannot close the triangle.
    Then dV2 = dV1 - dD, dV3 = dV1 + dw3 - dw1 (the pivot cancels), d beta_i = n_i . dV_i /
    |V_i| and d r3 = u3 . dV3 - s3 dv3.
    """
    if res.singular or res.velocity is None:
        return None
    (a1, b1), (a2, b2), (a3, b3) = res.velocity.tolist()
    sp1, sp2, sp3 = math.hypot(a1, b1), math.hypot(a2, b2), math.hypot(a3, b3)
    if min(sp1, sp2, sp3) < 1e-12:
        return None
    u1x, u1z, u2x, u2z, u3x, u3z = a1 / sp1, b1 / sp1, a2 / sp2, b2 / sp2, a3 / sp3, b3 / sp3
    det = u1x * u2z - u1z * u2x
    if abs(det) < 1e-9:
        return None
    sgn = [(x > 0.0) - (x < 0.0) for x in (float(x) for x in v)]
    # dV1 = A^-1 rhs, rhs = (s1 dv1, s2 dv2 + u2 . dD): A^-1 = adj(A) / det; per column of x
    rhs1 = (0.0, sgn[1], 0.0, u2x, u2z, -u2x, -u2z, 0.0, 0.0)
    d_v1x = [(u2z * sgn[0]) / det] + [(-u1z * c) / det for c in rhs1[1:]]
    d_v1z = [(-u2x * sgn[0]) / det] + [(u1x * c) / det for c in rhs1[1:]]
    # dV2 = dV1 - dD, dV3 = dV1 + dw3 - dw1 (the pivot cancels); floats: a 4 x 9 result
    d_v2x, d_v2z = list(d_v1x), list(d_v1z)
    d_v2x[3] -= 1.0
    d_v2z[4] -= 1.0
    d_v2x[5] += 1.0
    d_v2z[6] += 1.0
    d_v3x, d_v3z = list(d_v1x), list(d_v1z)
    d_v3x[7] += 1.0
    d_v3z[8] += 1.0
    d_v3x[3] -= 1.0
    d_v3z[4] -= 1.0
    rear = [u3x * a + u3z * b for a, b in zip(d_v3x, d_v3z)]
    rear[2] -= sgn[2]
    return np.array([[(u1x * b - u1z * a) / sp1 for a, b in zip(d_v1x, d_v1z)],
                     [(u2x * b - u2z * a) / sp2 for a, b in zip(d_v2x, d_v2z)],
                     [(u3x * b - u3z * a) / sp3 for a, b in zip(d_v3x, d_v3z)],
                     rear])


# --------------------------------------------------------------------------------------------
# Noise
# --------------------------------------------------------------------------------------------

def source_covariance(cfg: EstimatorConfig, n_joints: int) -> np.ndarray:
    """Diagonal covariance of eps = (omega (3), joint rates (n_joints))."""
    return np.diag(np.r_[np.full(3, cfg.gyro_noise ** 2),
                         np.full(n_joints, cfg.joint_velocity_noise ** 2)])


def _inverse(a: np.ndarray) -> np.ndarray:
    """Inverse of a square matrix; the 1x1 and 2x2 cases (the chord updates) in closed form.
    Raises numpy.linalg.LinAlgError when singular."""
    if len(a) == 2:
        (p, q), (r, s) = a.tolist()
        det = p * s - q * r
        if det == 0.0:
            raise np.linalg.LinAlgError('singular 2x2 matrix')
        return np.array([[s / det, -q / det], [-r / det, p / det]])
    if len(a) == 1:
        if a[0, 0] == 0.0:
            raise np.linalg.LinAlgError('singular 1x1 matrix')
        return 1.0 / a
    return np.linalg.inv(a)


def propagate(g: np.ndarray, eps_var: np.ndarray) -> np.ndarray:
    """g diag(eps_var) g^T: the covariance of g eps for independent sources eps."""
    return (g * eps_var) @ g.T


def speed_model_variance(cfg: EstimatorConfig, v: np.ndarray) -> np.ndarray:
    """Variance of the unmodelled rolling-speed error of each wheel, (m/s)^2."""
    return (cfg.speed_noise_fraction * np.abs(v)) ** 2


# --------------------------------------------------------------------------------------------
# The estimator
# --------------------------------------------------------------------------------------------

@dataclass
class Estimate:
    """What the estimator says after one sample (arrays in model.wheels order).

    angle (rad, contact angle, plant convention), observed (bool), sigma (rad, 1-sigma),
    slip (bool: this wheel's side failed a kinematic consistency check of either estimator;
    ``closed_form_slip``: the bogie triangle or the rear residual, ``filter_slip``: the
    innovation gate), and the same for both estimators (``closed_form_angle`` etc.: always
    computed, for comparison).
    status: 'ok' | 'stationary' | 'bad_input' | 'not_ready'; message: why.
    """

    angle: np.ndarray
    observed: np.ndarray
    sigma: np.ndarray
    slip: np.ndarray
    closed_form_angle: np.ndarray
    closed_form_observed: np.ndarray
    closed_form_sigma: np.ndarray
    filter_angle: np.ndarray
    filter_observed: np.ndarray
    filter_sigma: np.ndarray
    closed_form_slip: Optional[np.ndarray] = None
    filter_slip: Optional[np.ndarray] = None
    body_pitch: float = 0.0
    status: str = 'ok'
    message: str = ''
    stats: dict = field(default_factory=dict)


class _SideFilter:
    """EKF state of one side: x = (rho (n,) world contact angles, rad; s (n,) signed in-plane
    rolling speeds, m/s), covariance (2n, 2n)."""

    def __init__(self, n: int):
        self.n = n
        self.x = np.zeros(2 * n)
        self.cov = np.eye(2 * n)
        self.initialised = False
        self.rejections = 0
        self.mean_speed = [0.0] * n      # recent mean |v| of each wheel, m/s
        self.chord_misfit = None          # running mean square chord inconsistency, rad^2
        # quadratic-ground output fusion (_shape_fusion), per relation: the weighted sum of
        # its innovations' d^2 - H P H^T (rad^2 m) and the sum of the weights (m): their
        # ratio is the estimated error variance of the relation
        self.shape_sum = None
        self.shape_weight = None
        self.shape_held = None            # (rho, variance, filter variance) of the last
        #                                   output while moving (rad, rad^2, rad^2)
        # constant index sets and matrices of the updates (they depend only on n)
        self.eye = np.eye(2 * n)
        self.diag = (np.arange(2 * n), np.arange(2 * n))
        m_w = 2 * (n - 1)                 # rows of the W equations: (wheel k >= 1, x | z)
        self.v_diag = (m_w + np.arange(n), m_w + np.arange(n))    # the speed readings
        self.eps_i = np.eye(m_w + n) * 1e-14   # regularisation of R
        self.chord_jac = np.zeros((max(n - 1, 0), 2 * n))
        for k in range(n - 1):
            self.chord_jac[k, k] = self.chord_jac[k, k + 1] = 0.5
        self.chord_jac_t = self.chord_jac.T.copy()
        self.chord_diag = (np.arange(n - 1), np.arange(n - 1))

    @property
    def rho(self) -> np.ndarray:
        return self.x[:self.n]


class ContactAngleEstimator:
    """Closed form and EKF contact angles for every wheel of ``model``.

    ``update(t, names, position, velocity, orientation, angular_velocity)`` takes one
    joint_states sample (any joint order, may hold extra joints) and one IMU sample and
    returns an Estimate. Bad input never raises: it returns the last estimate with
    observed = False and status 'bad_input' and a message.
    """

    def __init__(self, model: RoverModel, config: EstimatorConfig = EstimatorConfig()):
        self.model = model
        try:
            self.sides = layout_of(model).sides()
        except VehicleError as exc:
            raise ContactAngleError(str(exc)) from None
        self.kin = PlanarKinematics(model, self.sides)
        # per rocker-bogie side: positions in the side of (front, middle, rear), those wheels,
        # and the permutation back to the side's order
        self._cf_layout = {}
        for s in self.sides:
            if s.rocker_bogie:
                wheels = (*s.bogie_wheels, s.rear)
                order = [s.wheels.index(k) for k in wheels]
                self._cf_layout[s.name] = (order, wheels,
                                           [order.index(s.wheels.index(k)) for k in s.wheels])
        self.n = len(model.wheels)
        self.config = config.validated()
        self._eps_var = source_covariance(self.config, len(self.kin.joints)).diagonal().copy()
        self.check_estimator(self.config)
        self.reset()

    # -- settings -----------------------------------------------------------------------------
    def check_estimator(self, cfg: EstimatorConfig):
        if cfg.estimator == 'closed_form' and not all(s.rocker_bogie for s in self.sides):
            raise ContactAngleError('closed_form needs a rocker-bogie (rocker, two-wheel '
                                    'bogie and rear wheel) on every side; use filter')

    def configure(self, config: EstimatorConfig):
        """Apply new settings now (state kept); raises ContactAngleError if invalid."""
        cfg = config.validated()
        self.check_estimator(cfg)
        self.config = cfg
        self._eps_var = source_covariance(cfg, len(self.kin.joints)).diagonal().copy()
        self._gate = {}

    def reset(self):
        """Forget all state (as at start-up)."""
        n = self.n
        self.t = None
        self._filters = [_SideFilter(len(s.wheels)) for s in self.sides]
        # closed-form state per wheel (plain lists: read and written one wheel at a time)
        self._cf_last = [0.0] * n
        self._cf_last_valid = [False] * n
        self._cf_since = [math.inf] * n      # m rolled since the last observed value
        self._cf_candidate = [math.nan] * n  # last well-conditioned consistent solution
        self._cf_candidate_sigma = [0.0] * n
        self._cf_prev_speed = [0.0] * n
        self._gate = {}
        self.counters = {'samples': 0, 'bad_input': 0, 'rejected_updates': 0, 'resets': 0}
        self._last = None

    def _gate_threshold(self, dof: int) -> float:
        return self._chi2_quantile(self.config.gate_probability, dof)

    def _chi2_quantile(self, probability: float, dof: int) -> float:
        """Chi-square quantile, cached (the cache is cleared when the settings change)."""
        key = (probability, dof)
        if key not in self._gate:
            self._gate[key] = float(chi2.ppf(probability, dof))
        return self._gate[key]

    # -- input --------------------------------------------------------------------------------
    def held(self, status: str, message: str) -> Estimate:
        """The last estimate, nothing observed (defined output for bad input)."""
        n = self.n
        if self._last is None:
            zero = np.zeros(n)
            sig = np.full(n, self.config.terrain_slope_sigma)
            no = np.zeros(n, dtype=bool)
            return Estimate(angle=zero, observed=no, sigma=sig, slip=no.copy(),
                            closed_form_angle=zero.copy(), closed_form_observed=no.copy(),
                            closed_form_sigma=sig.copy(), filter_angle=zero.copy(),
                            filter_observed=no.copy(), filter_sigma=sig.copy(),
                            status=status, message=message, stats=dict(self.counters))
        last = self._last
        no = np.zeros(n, dtype=bool)
        return replace(last, observed=no, closed_form_observed=no.copy(),
                       filter_observed=no.copy(), status=status, message=message,
                       stats=dict(self.counters))

    def _bad(self, message: str) -> Estimate:
        self.counters['bad_input'] += 1
        return self.held('bad_input', message)

    def update(self, t: float, names: Sequence[str], position: Sequence[float],
               velocity: Sequence[float], orientation: Sequence[float],
               angular_velocity: Sequence[float]) -> Estimate:
        """One sample: joint_states (names, rad, rad/s) and IMU (quaternion x, y, z, w, world;
        angular velocity rad/s, body) at time ``t`` (s). See the class docstring."""
        try:
            t = float(t)
            index = {str(nm): i for i, nm in enumerate(names)}
            position = np.asarray(position, dtype=float).reshape(-1)
            velocity = np.asarray(velocity, dtype=float).reshape(-1)
            quat = np.asarray(orientation, dtype=float).reshape(-1)
            omega = np.asarray(angular_velocity, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            return self._bad(f'malformed input: {exc}')
        joints = self.kin.joints
        missing = [j for j in joints if j not in index]
        if missing:
            return self._bad(f'joint_states lacks joints {missing}')
        if len(position) != len(names) or len(velocity) != len(names):
            return self._bad(f'joint_states has {len(names)} names, {len(position)} positions '
                             f'and {len(velocity)} velocities')
        sel = [index[j] for j in joints]
        q_arr, qdot = position[sel], velocity[sel]
        if not (np.isfinite(q_arr).all() and np.isfinite(qdot).all()):
            bad = [j for j, a, b in zip(joints, q_arr, qdot)
                   if not (math.isfinite(a) and math.isfinite(b))]
            return self._bad(f'joint_states not finite for {bad}')
        if quat.shape != (4,) or omega.shape != (3,) or not (np.isfinite(quat).all()
                                                             and np.isfinite(omega).all()):
            return self._bad('imu orientation/angular_velocity missing or not finite')
        qn = math.sqrt(float(quat @ quat))
        if not 0.5 < qn < 1.5:
            return self._bad(f'imu orientation is not a unit quaternion (norm {qn:.3g})')
        if not math.isfinite(t):
            return self._bad('time stamp not finite')
        if self.t is not None and t <= self.t:
            if t < self.t:
                # Time went backwards (a simulation restart, a replayed bag): start again.
                old = self.t
                self.reset()
                self.t = t
                self.counters['bad_input'] += 1
                return self.held('bad_input', f'time went backwards ({t:.6f} s after '
                                 f'{old:.6f} s): estimator reset')
            return self._bad(f'zero dt: sample at {t:.6f} s already processed')
        try:
            theta = pitch_plane_pitch(quat)
        except ValueError as exc:
            return self._bad(str(exc))
        dt = 0.0 if self.t is None else t - self.t
        self.t = t
        planar = self.kin.evaluate(q_arr, qdot, omega)
        est = self._estimate(planar, theta, dt)
        self.counters['samples'] += 1
        self._last = est
        return est

    # -- estimation ---------------------------------------------------------------------------
    def _estimate(self, planar: list, theta: float, dt: float) -> Estimate:
        cfg = self.config
        n = self.n
        # per-wheel bookkeeping in plain lists, arrays only for the result
        cf, cf_obs, cf_sig = [0.0] * n, [False] * n, [cfg.terrain_slope_sigma] * n
        fa, fo, fs = [0.0] * n, [False] * n, [0.0] * n
        cf_slip_all, f_slip_all = [False] * n, [False] * n
        moving = False
        for side, ps, filt in zip(self.sides, planar, self._filters):
            idx = side.wheels
            moving = moving or max(ps.speed) >= cfg.min_speed
            # closed form
            cf_slip = False
            if side.rocker_bogie:
                a, s, sl, cf_slip = self._closed_form(side, ps, theta, self._eps_var, dt)
                for i, k in enumerate(idx):
                    cf[k], cf_obs[k], cf_sig[k] = a[i], s[i], sl[i]
            else:
                for i, k in enumerate(idx):
                    cf[k] = theta + ps.chord[i]
            # filter
            rho, obs, sig, f_slip = self._filter_step(side, ps, filt, theta, dt,
                                                      [cf[k] for k in idx],
                                                      [cf_obs[k] for k in idx])
            for i, k in enumerate(idx):
                fa[k], fo[k], fs[k] = rho[i], obs[i], sig[i]
                cf_slip_all[k], f_slip_all[k] = cf_slip, f_slip
        if not all(map(math.isfinite, cf + cf_sig + fa + fs)):
            return self._bad('internal: non-finite estimate, sample dropped')  # never a NaN
        cf, cf_obs, cf_sig = np.array(cf), np.array(cf_obs), np.array(cf_sig)
        fa, fo, fs = np.array(fa), np.array(fo), np.array(fs)
        cf_slip_all, f_slip_all = np.array(cf_slip_all), np.array(f_slip_all)
        if cfg.estimator == 'filter':
            angle, observed, sigma = fa, fo, fs
        else:
            angle, observed, sigma = cf, cf_obs, cf_sig
        status = 'ok' if moving else 'stationary'
        message = '' if moving else f'all wheel speeds below min_speed {cfg.min_speed:g} m/s'
        return Estimate(angle=angle, observed=observed, sigma=sigma,
                        slip=cf_slip_all | f_slip_all,
                        closed_form_angle=cf, closed_form_observed=cf_obs,
                        closed_form_sigma=cf_sig, filter_angle=fa, filter_observed=fo,
                        filter_sigma=fs, closed_form_slip=cf_slip_all, filter_slip=f_slip_all,
                        body_pitch=theta, status=status, message=message,
                        stats=dict(self.counters))

    def _closed_form(self, side: Side, ps: PlanarSide, theta: float, eps_var: np.ndarray,
                     dt: float) -> tuple:
        """Closed-form angles, observed flags, sigmas and slip flag for one side."""
        cfg = self.config
        order, wheels, back = self._cf_layout[side.name]
        v = ps.v[order]
        w = ps.w[order]
        (f_x, f_z), (m_x, m_z) = ps.centres[order[0]], ps.centres[order[1]]
        chord_b = math.atan2(f_z - m_z, f_x - m_x)
        res = closed_form_side(v, w, ps.pivot_w, chord_b, cfg.min_speed)
        # Noise of x = (v, w) from the raw sources, then first order through the closed form.
        g = np.concatenate((ps.gv[order], ps.gw[order].reshape(-1, ps.gw.shape[-1])))
        cov_x = propagate(g, eps_var)
        speeds = [ps.speed[i] for i in order]
        cov_x[_DIAG3] += [(cfg.speed_noise_fraction * s) ** 2 for s in speeds]
        sens = closed_form_sensitivity(res, v)
        singular = sens is None
        att2 = cfg.attitude_noise ** 2
        if singular:
            var = [math.inf] * 3
            rear_var = 0.0
        else:
            # only the diagonal of sens cov_x sens^T is used
            var = ((sens @ cov_x) * sens).sum(axis=1).tolist()
            rear_var = var[3]
        sigma = [math.sqrt(max(x + att2, 0.0)) for x in var[:3]]
        # Consistency: the bogie triangle and the rear residual against their noise.
        gate = self._gate_threshold(1)
        (w1x, w1z), (w2x, w2z) = w[:2].tolist()
        dx, dz = w1x - w2x, w1z - w2z
        dn = max(math.hypot(dx, dz), 1e-12)
        dx, dz = dx / dn, dz / dn
        c = cov_x[:7, :7].tolist()
        cov_d = [[c[3 + a][3 + b] + c[5 + a][5 + b] - c[3 + a][5 + b] - c[5 + a][3 + b]
                  for b in range(2)] for a in range(2)]
        gap_var = (c[0][0] + c[1][1] + dx * (cov_d[0][0] * dx + cov_d[0][1] * dz)
                   + dz * (cov_d[1][0] * dx + cov_d[1][1] * dz)) + 1e-12
        tri_ok = res.triangle_gap ** 2 <= gate * gap_var
        rear_ok = singular or res.rear_residual ** 2 <= gate * (rear_var + 1e-12)
        consistent = tri_ok and rear_ok
        fast = [s >= cfg.min_speed for s in speeds]
        two_pi = 2.0 * math.pi
        angle = [(theta + b + math.pi) % two_pi - math.pi for b in res.beta.tolist()]
        # Confirmation: one sample's kinematics cannot tell an impact (a wheel hitting a facet
        # edge, a bounce) from a terrain feature; two consecutive candidates that agree can.
        # They agree within the gate plus the fastest physical change over the distance
        # rolled: ds / r, a wheel pivoting about a sharp edge. So a wheel is observed when
        # this and the previous sample agree.
        observed = [False] * 3
        cand, cand_sig, prev_speed = self._cf_candidate, self._cf_candidate_sigma, \
            self._cf_prev_speed
        for i, k in enumerate(wheels):
            prev, prev_sig = cand[k], cand_sig[k]
            speed = max(speeds[i], prev_speed[k])
            prev_speed[k] = speeds[i]
            if (not singular and fast[i] and sigma[i] <= cfg.observed_sigma and consistent):
                change = speed * dt / self.model.wheel_radius
                observed[i] = (math.isfinite(prev) and abs(angle[i] - prev)
                               <= math.sqrt(gate * (sigma[i] ** 2 + prev_sig ** 2)) + change)
                cand[k], cand_sig[k] = angle[i], sigma[i]
            else:
                cand[k] = math.nan
        # Fallback: the last observed value within fallback_hold_distance, else the chord.
        out_angle = [0.0] * 3
        out_sigma = [0.0] * 3
        chord = [ps.chord[i] for i in order]
        lim = cfg.angle_limit
        for i, k in enumerate(wheels):
            if observed[i]:
                self._cf_last[k], self._cf_last_valid[k], self._cf_since[k] = angle[i], True, 0.0
                out_angle[i], out_sigma[i] = angle[i], sigma[i]
            else:
                self._cf_since[k] += speeds[i] * dt
                if self._cf_last_valid[k] and self._cf_since[k] <= cfg.fallback_hold_distance:
                    out_angle[i] = self._cf_last[k]
                else:
                    out_angle[i] = theta + chord[i]
                out_sigma[i] = cfg.terrain_slope_sigma
            out_angle[i] = min(max(out_angle[i], -lim), lim)
        slip = not consistent and fast[0] and fast[1]
        return ([out_angle[i] for i in back], [observed[i] for i in back],
                [out_sigma[i] for i in back], slip)

    def _filter_init(self, filt: _SideFilter, ps: PlanarSide, rho: np.ndarray):
        """(Re)start a side: angles ``rho`` with the prior spread, speeds as measured."""
        cfg = self.config
        n = filt.n
        filt.x = np.concatenate((rho, ps.v))
        var_v = propagate(ps.gv, self._eps_var).diagonal()
        filt.cov = np.diag(np.concatenate((np.full(n, cfg.terrain_slope_sigma ** 2),
                                           var_v + speed_model_variance(cfg, ps.v) + 1e-12)))
        filt.initialised = True
        filt.rejections = 0

    def _filter_step(self, side: Side, ps: PlanarSide, filt: _SideFilter, theta: float,
                     dt: float, cf_angle: list, cf_observed: list) -> tuple:
        """Predict and update one side's EKF; returns (rho, observed, sigma, slip), lists."""
        cfg = self.config
        n = filt.n
        # A wheel is rolling when it is faster than min_speed and has not lost more than
        # (1 - stall_speed_fraction) of its recent mean speed: a sudden drop means it ran into
        # something (a concave corner, an edge) and its contact changed without rolling.
        speed = ps.speed
        fast = [s >= cfg.min_speed for s in speed]
        rolling = [f and s >= cfg.stall_speed_fraction * m
                   for f, s, m in zip(fast, speed, filt.mean_speed)]
        alpha = min(dt / cfg.speed_average_time, 1.0) if filt.initialised else 1.0
        filt.mean_speed = [m + alpha * (s - m) for m, s in zip(filt.mean_speed, speed)]
        restart = [a if o else theta + c for a, o, c in zip(cf_angle, cf_observed, ps.chord)]
        if not filt.initialised:
            self._filter_init(filt, ps, restart)
        else:
            # angles: random walk in the distance rolled, plus, for a wheel standing still, in
            # time (a driven wheel that stops is pressed into something: its contact can move
            # without rolling); speeds: random walk in time
            # (the stall growth stops at +-angle_limit: knowing nothing, not infinitely less)
            rate2, stall = cfg.terrain_slope_rate ** 2, cfg.stall_angle_rate ** 2 * dt
            lim2 = cfg.angle_limit ** 2
            var = filt.cov.diagonal().tolist()
            q = [rate2 * (s * dt) + (stall if (not r and d < lim2) else 0.0)
                 for s, r, d in zip(speed, rolling, var)]
            filt.cov[filt.diag] += q + [cfg.speed_process_noise ** 2 * dt] * n
        accepted, slip = False, False
        if any(fast):
            self._chord_update(ps, filt, theta, dt)
            accepted, slip = self._filter_update(ps, filt, theta, cfg.iterations)
            if slip:
                filt.rejections += 1
                self.counters['rejected_updates'] += 1
                if filt.rejections >= cfg.reset_after:
                    # Rejected again and again: the terrain jumped (an edge) or the state is
                    # lost. Restart from the closed form where it is observed (else the chord)
                    # with the prior spread, and try once more, still gated: persistent slip
                    # keeps being rejected instead of being forced in.
                    self._filter_init(filt, ps, restart)
                    self.counters['resets'] += 1
                    accepted, slip = self._filter_update(ps, filt, theta,
                                                         max(cfg.iterations, 3))
            else:
                filt.rejections = 0
        else:
            self._speed_update(ps, filt)
        lim = cfg.angle_limit
        rho = [min(max(r, -lim), lim) for r in filt.x[:n].tolist()]
        filt.x[:n] = rho
        filt.cov = 0.5 * (filt.cov + filt.cov.T)
        sigma = [math.sqrt(max(d, 0.0)) for d in filt.cov.diagonal()[:n].tolist()]
        if n >= 3:
            rho, sigma = self._shape_fusion(ps, filt, dt, any(fast), rolling)
        observed = [r and s <= cfg.observed_sigma and accepted for r, s in zip(rolling, sigma)]
        return rho, observed, sigma, slip

    def _shape_fusion(self, ps: PlanarSide, filt: _SideFilter, dt: float,
                      moving: bool, rolling: Sequence[bool]) -> tuple:
        """Output-only update of the side's angles with the quadratic-ground relations, their
        error variance estimated from their own innovations (covariance matching). Returns
        (rho, sigma), lists, rad; the filter state is not changed.

        On locally quadratic ground the contact angle is linear in the distance along the
        ground, which, with the chord relation of ``_chord_update``, gives for each three
        consecutive wheels j, j+1, j+2 (t_k their centres' positions along the line from
        centre j to centre j+2, f = (t_j+1 - t_j) / (t_j+2 - t_j)):

            tilt:       c_j - c_j+1 = (rho_j - rho_j+2) / 2        (adjacent chord angles c)
            curvature:  rho_j+1 = (1 - f) rho_j + f rho_j+2

        These are exactly the relative angles (the side's tilt and zig-zag modes) that the
        velocity equations measure noisily (about 1 deg per sample at 0.05 m/s) and the
        random-walk terrain model lets wander. On a plane both are exact up to the
        joint-angle noise; over a step, a ditch or rough ground they are wrong by
        degrees. So their error variance is not a constant but estimated: with d_i the
        innovation of row i against the filter (d = z - H x) and H P H^T its predicted
        variance, E[d_i^2] = (H P H^T)_ii + R_ii, and

            R_ii = max(mean(d_i^2 - (H P H^T)_ii), 0) + shape_sigma_min^2

        (innovation-based adaptive estimation, Mehra 1970; Mohamed & Schwarz 1999). The mean
        is an exponentially weighted one over about ``shape_window`` of weighted rolling:
        a sample that rolled ds weighs w = ds sqrt(R / (H P H^T + R)) (the share of the
        innovation's 1-sigma that R accounts for, R the current estimate), so while the
        filter is still uncertain (start-up, restarts: H P H^T >> R) its samples, which
        cannot tell R from zero, count little. The mean starts from ``chord_sigma``^2 worth
        ``shape_prior_distance`` of rolling: not trusted before the ground has shown it is
        locally quadratic. A row whose normalised innovation squared exceeds the chi-square
        quantile g (1 dof) of ``shape_raise_probability`` raises the mean at once to the
        least value at which it would not, d_i^2 / g - (H P H^T)_ii - shape_sigma_min^2
        (a single 2.6-sigma excursion of the filter's own error on a plane raises it a
        little, an edge under the wheelbase a lot), and beyond the quantile of
        ``gate_probability`` the row is not used: where the relations stop holding (a
        wheel reaches an edge) they fall back to the filter within a sample or two, and
        come back as the mean decays once they hold again.

        A row involving a wheel that is not rolling (``rolling``: the filter's stall test, a
        wheel that ran into an edge or a wall) is not used while it stalls (the wall or edge
        it met may be where the ground stops being locally quadratic), but its error
        estimate goes on learning from the innovations, so it has risen if the ground did
        change by the time the wheel rolls again. (Restarting it from the prior instead cost
        the 20 deg slope its 1 deg bound: brief stalls while the speed loop engages left the
        output to the filter, 0.89-1.35 deg worst over four seeds, against 0.20-0.55 deg.)
        At a standstill the last output is held (as the filter holds its angles).

        The update is applied to the output only, never fed back into the filter (which
        keeps its own, weakly weighted chord measurement): the innovations d stay
        independent of the relations' own past weight, so the consistency check cannot
        lock in on its own output, and where the relations are wrong the estimate is the
        filter's. Sequential scalar updates (R diagonal).
        """
        cfg = self.config
        n = filt.n
        var_f = filt.cov.diagonal()[:n].tolist()
        if not moving and filt.shape_held is not None:
            # a stop carries no information about the ground: hold the output; its
            # variance grows as the filter's does (the stall random walk)
            rho, var, var0 = filt.shape_held
            return rho, [math.sqrt(max(v + f - f0, 0.0)) for v, f, f0 in zip(var, var_f, var0)]
        x = filt.x[:n].copy()
        cov = filt.cov[:n, :n].copy()
        pos = ps.centres
        chord = [math.atan2(pos[k][1] - pos[k + 1][1], pos[k][0] - pos[k + 1][0])
                 for k in range(n - 1)]
        rows = []
        for j in range(n - 2):
            h = np.zeros(n)
            h[j], h[j + 2] = 0.5, -0.5
            rows.append((h, chord[j] - chord[j + 1]))
            (ax, az), (bx, bz), (cx, cz) = pos[j], pos[j + 1], pos[j + 2]
            ux, uz = cx - ax, cz - az
            f = ((bx - ax) * ux + (bz - az) * uz) / (ux * ux + uz * uz)
            h = np.zeros(n)
            h[j], h[j + 1], h[j + 2] = -(1.0 - f), 1.0, -f
            rows.append((h, 0.0))
        ds = sum(ps.speed) / n * dt if moving else 0.0
        floor = cfg.shape_sigma_min ** 2
        gate = self._gate_threshold(1)
        raise_at = self._chi2_quantile(cfg.shape_raise_probability, 1)
        if filt.shape_sum is None:
            w0 = cfg.shape_prior_distance
            filt.shape_weight = [w0] * len(rows)
            filt.shape_sum = [w0 * cfg.chord_sigma ** 2] * len(rows)
        x0, cov0 = filt.x[:n], filt.cov[:n, :n]
        for i, (h, z) in enumerate(rows):
            # a stalled wheel (it ran into something: an edge, a wall) may be where the ground
            # stops being locally quadratic: its rows are not used while it stalls, but their
            # error estimate goes on learning (and rising) from their innovations
            stalled = moving and not all(rolling[k] for k in np.flatnonzero(h))
            # covariance matching against the filter (not the partly fused output)
            d = z - float(h @ x0)
            hph = float(h @ cov0 @ h)
            mean = filt.shape_sum[i] / filt.shape_weight[i]
            r_var = max(mean, 0.0) + floor
            use = d * d <= gate * (hph + r_var)
            sample = d * d - hph
            if d * d > raise_at * (hph + r_var):
                # an outlier at shape_raise_probability: R rises at once, to the least
                # value at which this innovation is no longer one
                filt.shape_sum[i] = (d * d / raise_at - hph - floor) * filt.shape_weight[i]
            w = ds * math.sqrt(r_var / (hph + r_var))
            keep = math.exp(-w / cfg.shape_window)
            filt.shape_sum[i] = keep * filt.shape_sum[i] + w * sample
            filt.shape_weight[i] = keep * filt.shape_weight[i] + w
            if not use or stalled:
                continue
            r_var = max(filt.shape_sum[i] / filt.shape_weight[i], 0.0) + floor
            ph = cov @ h
            s_var = float(h @ ph) + r_var
            gain = ph / s_var
            x = x + gain * (z - float(h @ x))
            cov = cov - np.outer(gain, ph)
        lim = cfg.angle_limit
        rho = [min(max(r, -lim), lim) for r in x.tolist()]
        var = [max(v, 0.0) for v in cov.diagonal().tolist()]
        if moving:
            filt.shape_held = (rho, var, var_f)
        return rho, [math.sqrt(v) for v in var]

    def _speed_update(self, ps: PlanarSide, filt: _SideFilter):
        """At standstill: only the speed states see their measurement. The angles are held
        exactly (a Schmidt update: their gain rows are zero, the Joseph form keeps the
        covariance consistent), since a stop carries no information about the ground."""
        n = filt.n
        jac = np.zeros((n, 2 * n))
        jac[:, n:] = np.eye(n)
        r_cov = propagate(ps.gv, self._eps_var) \
            + np.diag(speed_model_variance(self.config, ps.v))
        s_cov = jac @ filt.cov @ jac.T + r_cov + np.eye(n) * 1e-14
        gain = filt.cov @ jac.T @ np.linalg.inv(s_cov)
        gain[:n] = 0.0
        filt.x = filt.x + gain @ (ps.v - filt.x[n:])
        ikh = np.eye(2 * n) - gain @ jac
        filt.cov = ikh @ filt.cov @ ikh.T + gain @ r_cov @ gain.T

    def _chord_update(self, ps: PlanarSide, filt: _SideFilter, theta: float, dt: float):
        """Pseudo-measurement: the chord between adjacent wheel centres has the mean slope of
        their contact angles, (rho_k + rho_k+1) / 2 = theta + chord angle c_k.

        Exact for any locally quadratic ground (a parabola's chord slope is the mean of its end
        slopes; the wheel centres ride on the ground's offset curve, whose slopes are the
        contact angles). It anchors the common mode that the velocity equations cannot see on
        gently varying ground. Its error (the ground's higher-order shape) is correlated along
        the path: one independent error of ``chord_sigma`` per ``chord_length`` rolled, so a
        sample that rolled ds carries variance sigma_c^2 chord_length / ds.

        Estimated noise: on quadratic ground adjacent chords also satisfy
        c_k - c_k+1 = (rho_k - rho_k+2) / 2, with the relative angles well known from the
        velocity equations. Half the mean square of that consistency residual, averaged over
        ``chord_length`` rolled, estimates the chord's error variance; ``chord_sigma_min`` is
        its floor. So the chord pins the angles on a plane (where it is exact), is a weak
        anchor on rough ground, and hardly counts where a step or ditch under the wheelbase
        makes the chords disagree although the wheels stand on equally inclined ground.
        A two-wheel side has no such check and uses ``chord_sigma``.
        """
        cfg = self.config
        n = filt.n
        ds = sum(ps.speed) / n * dt
        if n < 2 or ds <= 0.0:
            return
        jac, jac_t = filt.chord_jac, filt.chord_jac_t      # (rho_k + rho_k+1) / 2, constant
        pos = ps.centres
        y = [theta + math.atan2(pos[k][1] - pos[k + 1][1], pos[k][0] - pos[k + 1][0])
             for k in range(n - 1)]
        xs = filt.x.tolist()
        if n >= 3:
            rho = xs[:n]
            misfit = 0.5 * (sum(((y[k] - y[k + 1]) - (rho[k] - rho[k + 2]) / 2.0) ** 2
                                for k in range(n - 2)) / (n - 2))
            if filt.chord_misfit is None:
                filt.chord_misfit = max(misfit, cfg.chord_sigma ** 2)
            else:
                alpha = min(ds / cfg.chord_length, 1.0)
                filt.chord_misfit += alpha * (misfit - filt.chord_misfit)
            sigma2 = cfg.chord_sigma_min ** 2 + filt.chord_misfit
        else:
            sigma2 = cfg.chord_sigma ** 2
        r_var = sigma2 * max(cfg.chord_length / ds, 1.0) + cfg.attitude_noise ** 2
        pht = filt.cov @ jac_t
        s_cov = jac @ pht
        s_cov[filt.chord_diag] += r_var
        e = np.array([y[k] - (0.5 * xs[k] + 0.5 * xs[k + 1]) for k in range(n - 1)])
        gain = pht @ _inverse(s_cov)
        filt.x = filt.x + gain @ e
        ikh = filt.eye - gain @ jac
        filt.cov = ikh @ filt.cov @ ikh.T + r_var * gain @ gain.T

    def _filter_update(self, ps: PlanarSide, filt: _SideFilter, theta: float,
                       iterations: int, gate: bool = True) -> tuple:
        """(Iterated) EKF update with the rigid-body velocity equations of all the side's
        wheels and their measured speeds. Returns (accepted, rejected_by_gate).

        A wheel standing still still constrains the others (its row says V_ref = W_ref - W_k),
        it just carries no information about its own angle (its column is proportional to its
        speed). One inverse of the innovation covariance S serves the gate, the state update
        and the gain."""
        n = filt.n
        m_w = 2 * (n - 1)
        y = np.concatenate(((ps.w[1:] - ps.w[0]).ravel(), ps.v))
        # the part of R driven by the gyro and encoder-rate noise does not depend on x
        g = np.concatenate(((ps.gw[1:] - ps.gw[0]).reshape(m_w, -1), ps.gv))
        r_eps = propagate(g, self._eps_var)
        x0, cov0 = filt.x, filt.cov
        x = x0
        for it in range(iterations):
            hx, jac, r_cov = self._measurement(ps, filt, x, theta, r_eps)
            pht = cov0 @ jac.T
            s_cov = jac @ pht + r_cov
            try:
                s_inv = _inverse(s_cov)
            except np.linalg.LinAlgError:
                return False, False
            innov = y - hx
            if it == 0 and gate:
                nis = float(innov @ s_inv @ innov)
                if not nis <= self._gate_threshold(len(y)):
                    return False, not math.isnan(nis)
            if it > 0:
                innov = innov - jac @ (x0 - x)
            x = x0 + pht @ (s_inv @ innov)
        gain = pht @ s_inv
        ikh = filt.eye - gain @ jac
        filt.cov = ikh @ cov0 @ ikh.T + gain @ r_cov @ gain.T     # Joseph form
        filt.x = x
        return True, False

    def _shrunk_speeds(self, spd: Sequence[float]) -> list:
        """Speeds for the angle columns of the Jacobian: differences between the wheels'
        speeds that are at the level of the speed noise are shrunk to the side's mean.

        With all angles equal the common mode of the angles is unobservable; the exact
        Jacobian's common-mode column is (s_k - s_ref) perp(beta), so noise in the predicted
        speeds would report information that is not there and the EKF drifts (6 deg on flat
        ground before this was added). Genuine differences (a wheel standing still, the
        rigid-body speed differences on curved ground) are much larger than the noise and are
        kept: the weight is d^2 / (d^2 + sigma^2) for a difference d, sigma the speed noise.
        """
        mean = sum(spd) / len(spd)
        sigma2 = (self.config.joint_velocity_noise * self.model.wheel_radius) ** 2 + \
            (self.config.speed_noise_fraction * mean) ** 2 + 1e-18
        return [mean + d * d * d / (d * d + sigma2) for d in (s - mean for s in spd)]

    def _measurement(self, ps: PlanarSide, filt: _SideFilter, x: np.ndarray, theta: float,
                     r_eps: np.ndarray) -> tuple:
        """h(x), dh/dx and the noise covariance R of y = (W_k - W_0 (k = 1..n-1), v), for the
        state x of ``filt``'s side (wheel 0, the front one, is the reference).

        h = (s_k u(beta_k) - s_0 u(beta_0), s) with beta = rho - theta, u(b) = (cos b, sin b).
        The noise of y is driven by the gyro and encoder-rate noise through the Jacobians gw,
        gv (shared sources correlate the W's and the speeds): ``r_eps``, computed once per
        sample by the caller; plus the unmodelled speed error on v and the attitude noise
        through dh/dtheta. Built row by row in floats (a few dozen entries).
        """
        cfg = self.config
        n = filt.n
        xs = x.tolist()
        spd = xs[n:]
        cb = [math.cos(r - theta) for r in xs[:n]]
        sb = [math.sin(r - theta) for r in xs[:n]]
        # Observability-constrained Jacobian: see _shrunk_speeds.
        s_hat = self._shrunk_speeds(spd)
        u_0, du_0 = (cb[0], sb[0]), (-sb[0], cb[0])
        hx, jac, c_th = [], [], []
        for k in range(1, n):
            u_k, du_k = (cb[k], sb[k]), (-sb[k], cb[k])
            for c in (0, 1):              # the x and z components of W_k - W_0
                row = [0.0] * (2 * n)
                row[k] = s_hat[k] * du_k[c]
                row[0] = -s_hat[0] * du_0[c]
                row[n + k] = u_k[c]
                row[n] = -u_0[c]
                hx.append(spd[k] * u_k[c] - spd[0] * u_0[c])
                jac.append(row)
                c_th.append(row[k] + row[0])          # d h / d theta
        for i in range(n):                # the speed readings
            row = [0.0] * (2 * n)
            row[n + i] = 1.0
            hx.append(spd[i])
            jac.append(row)
        c_th.extend([0.0] * n)
        extra = np.outer(c_th, c_th)
        extra *= cfg.attitude_noise ** 2
        extra[filt.v_diag] = [(cfg.speed_noise_fraction * s) ** 2 for s in ps.speed]
        r_cov = r_eps + extra
        r_cov += filt.eps_i
        return np.array(hx), np.array(jac), r_cov
