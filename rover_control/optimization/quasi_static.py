"""Quasi-static contact-force model of a passive-suspension rover (seeds 000 and 001), in 3D.

No rclpy here: ``rover_control.optimization.torque_optimizer`` builds its programmes on this, and
``rover_control.nodes.torque_optimizer_node`` wraps both.

Frames and units: every vector is in ``base_link`` (REP 103: x forward, y left, z up), SI units
(m, N, N m, rad). The rover description (``rover_control.model.description.RoverModel``) supplies
every length, mass and joint axis: nothing about the rover is hard-coded here.

Contact model (seed 000 section 5, seed 001 section 5)
------------------------------------------------------
Each wheel ``i`` touches the ground at one point. Its contact frame is built from the wheel's
axle ``a_i`` and the "up" direction (the opposite of gravity, body frame, from the attitude):

    f_i = (a_i x up) / |a_i x up|      the wheel's horizontal heading (forward)
    u_i = f_i x a_i                    "up" within the wheel plane
    n_i = cos(rho_i) u_i - sin(rho_i) f_i     ground normal (ground -> wheel)
    t_i = a_i x n_i                    contact tangent in the wheel plane (+ forward)
    c_i = centre_i - r n_i             contact point

``rho_i`` is the contact angle: the angle of the ground tangent from the horizontal in the
wheel plane, positive when the ground rises ahead (the plant's convention). The contact force
is ``F_i = N_i n_i + T_i t_i + L_i a_i``: normal force N_i, traction T_i along the tangent in
the wheel plane (+ driving forward) and lateral force L_i along the axle. The motor torque that
holds the wheel in equilibrium is ``Gamma_i = r T_i`` (moment of F_i about the axle: the contact
lies r below the centre along -n_i and (-r n_i) x (T_i t_i) . a_i = -r T_i; the wheel's own
weight acts at its centre). This is seed 000 eq. (36)'s ``r |T_i|`` with a sign.

Equilibrium by virtual work
---------------------------
Generalised coordinates: the base pose (virtual translation dp and rotation dtheta, base frame)
and the movable joints q. With w the load per unit mass (gravity minus the measured
acceleration, ``w = g - a``, body frame; ``w = -specific force`` when the acceleration is used in
full) every link k carries m_k w at its centre of mass p_k. A virtual displacement moves a
point by ``dp + dtheta x p + J_p dq`` (``J_p`` from ``RoverModel.point_jacobian``) and the
virtual work of contact forces, loads and joint torques must vanish:

    sum_i F_i . dc_i + sum_k m_k w . dp_k + sum_j Gamma_j dq_j = 0.

* dp, dtheta arbitrary: the whole-rover wrench balance (seed 000 eq. (32), A C = D):
  ``sum_i F_i = -M w`` and ``sum_i c_i x F_i = -sum_k m_k p_k x w`` (moments about the
  base_link origin).
* dq over the passive joints, restricted to motions the loop constraints allow: the gear of the
  differential ``q_left_rocker = -q_right_rocker`` allows only ``dq_left = -dq_right``, so the
  two rockers give ONE equation, ``Q_left - Q_right = 0`` (the gear's reaction does no work on
  an allowed motion and drops out), and each bogie gives ``Q_bogie = 0``. In general the
  admissible passive motions are the null space of the constraint Jacobian ``C dq = 0``
  (gear rows ``dq_a - ratio dq_b``; point rows ``(J_a - J_b) dq``), spanned by one basis vector
  per independent passive joint (seed 001 eq. (10) ``J^T X_f = Gamma`` with Gamma = 0 at the
  passive joints). ``Q_j`` is the generalised force on joint j,
  ``Q_j = sum_i J_ci[:, j] . F_i + sum_k m_k J_pk[:, j] . w``.
* Steering joints are held by position servos (any torque) and wheel joints give
  ``Gamma_i = r T_i`` above: neither adds an equation. A sprung passive joint (a torsion
  spring, ``Joint.stiffness``; seed 000's back leg) is taken as held by its spring too: its
  torque is whatever the balance needs, its deflection small, so it adds no equation either
  (its measured angle still places the links).

For the six-wheel rocker-bogie this is 6 + 3 = 9 equations in 18 unknowns. Given the tractions
and lateral forces the normal forces follow (the suspension is statically determinate in N), so
the optimiser chooses T and L (seed 000 eq. (33)-(36)).

``equilibrium`` computes all this from one forward-kinematics pass (Jacobian columns
``axis_j x (p - o_j)``, generalised forces as moments about the joint axes);
``equilibrium_by_point_jacobian`` is the same derivation written literally with
``RoverModel.point_jacobian`` and is the reference the tests compare it with.

Not modelled: rotational inertia (angular acceleration of the body), rolling resistance,
steering-joint compliance, wheel angles (a wheel's rotation about its axle changes nothing
here). Wheel angles in ``q`` are ignored.

Example::

    >>> qs = QuasiStaticModel(load_rover('rocker_bogie_6w'))
    >>> eq = qs.equilibrium({}, np.zeros(6))          # level, flat ground, gravity only
    >>> eq.matrix.shape, eq.rows[-1]
    ((9, 18), 'right_bogie_joint')
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Mapping, Optional, Sequence

import numpy as np
from scipy.linalg import qr

from rover_control.model.description import RoverModel
from rover_control.model.spatial import cross, SpatialError, world_up_in_body
from rover_control.model.tree import TreeWalk

GRAVITY = 9.81  # m/s^2
WRENCH_ROWS = ('force_x', 'force_y', 'force_z', 'moment_x', 'moment_y', 'moment_z')


class QuasiStaticError(ValueError):
    """Input to the quasi-static model is malformed; the message says which and why."""


# --------------------------------------------------------------------------------------------
# Attitude helpers
# --------------------------------------------------------------------------------------------

def up_from_quaternion(quaternion: Sequence[float]) -> np.ndarray:
    """World "up" (+z) expressed in the body frame, from a body -> world quaternion (x, y, z, w).

    Raises QuasiStaticError for a non-finite or zero quaternion.
    """
    try:
        return world_up_in_body(quaternion)
    except SpatialError:
        raise QuasiStaticError(f'quaternion {quaternion!r} is not a finite non-zero rotation'
                               ) from None


def load_per_unit_mass(up: Sequence[float], specific_force: Optional[Sequence[float]] = None,
                       acceleration_weight: float = 1.0, gravity: float = GRAVITY) -> np.ndarray:
    """Load on every link per unit mass, body frame (m/s^2): ``w = g - k a``.

    ``g = -gravity * up``. The IMU's specific force is ``s = a - g``, so the body's acceleration is
    ``a = s + g``; ``acceleration_weight`` k in [0, 1] says how much of it the quasi-static model
    takes (k = 1 gives ``w = -s``, k = 0 pure gravity). Without ``specific_force``, pure gravity.
    """
    up = _unit(up, 'up')
    g = -float(gravity) * up
    if specific_force is None or acceleration_weight == 0.0:
        return g
    s = np.asarray(specific_force, dtype=float).reshape(3)
    if not np.all(np.isfinite(s)):
        raise QuasiStaticError(f'specific force {specific_force!r} is not finite')
    if not 0.0 <= acceleration_weight <= 1.0:
        raise QuasiStaticError(f'acceleration_weight {acceleration_weight} outside [0, 1]')
    return g - acceleration_weight * (s + g)


def _unit(v, name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.shape != (3,):
        raise QuasiStaticError(f'{name} must be 3 finite numbers, got {v!r}')
    x, y, z = arr.tolist()
    n = math.sqrt(x * x + y * y + z * z)
    if not math.isfinite(n):
        raise QuasiStaticError(f'{name} must be 3 finite numbers, got {v!r}')
    if n < 1e-9:
        raise QuasiStaticError(f'{name} must be non-zero')
    return np.array([x / n, y / n, z / n])


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ContactFrames:
    """Per-wheel contact geometry, body frame, wheel order; (n, 3) arrays.

    axle a, heading f (horizontal, forward), normal n (ground -> wheel), tangent t = a x n,
    centre (wheel centre, m), point (contact point = centre - r n, m); angle (n,) rad.
    """

    axle: np.ndarray
    heading: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray
    centre: np.ndarray
    point: np.ndarray
    angle: np.ndarray


@dataclass(frozen=True)
class Equilibrium:
    """Linear equilibrium ``matrix @ x = rhs`` of the rover's contact forces.

    x = [N_1..N_n, T_1..T_n, L_1..L_n] (N). Rows: the six wrench rows (force in N, moment
    about the base_link origin in N m, body axes) then one row per independent passive degree
    of freedom (N m, generalised force; named after the independent joint). ``pattern`` is
    the structural non-zero mask (which wheel can load which row), fixed for a rover.
    """

    matrix: np.ndarray
    rhs: np.ndarray
    rows: tuple
    pattern: np.ndarray
    frames: ContactFrames
    load: np.ndarray
    up: np.ndarray
    total_mass: float
    wheel_radius: float

    @property
    def n_wheels(self) -> int:
        return self.frames.axle.shape[0]

    @property
    def weight(self) -> float:
        """Magnitude of the total load M |w|, N (the scale of every force)."""
        return self.total_mass * float(np.linalg.norm(self.load))

    def residual(self, normal, traction, lateral) -> np.ndarray:
        """``matrix @ x - rhs`` for given per-wheel forces (N), in the rows' units."""
        x = np.concatenate([np.ravel(normal), np.ravel(traction), np.ravel(lateral)])
        return self.matrix @ x - self.rhs

    def wrench(self, normal, traction, lateral) -> np.ndarray:
        """Total contact wrench (force N, moment N m about base_link), body frame."""
        f = self.frames
        forces = (np.asarray(normal)[:, None] * f.normal + np.asarray(traction)[:, None]
                  * f.tangent + np.asarray(lateral)[:, None] * f.axle)
        return np.concatenate([forces.sum(axis=0), np.cross(f.point, forces).sum(axis=0)])


# --------------------------------------------------------------------------------------------
# Model
# --------------------------------------------------------------------------------------------

class QuasiStaticModel:
    """Builds the equilibrium of a rover description for joint angles, contact angles, attitude.

    Args:
        model: the rover description.
    Raises:
        QuasiStaticError if a loop constraint involves a joint that is not passive (its
        reaction would not drop out of the passive equations) or leaves no passive freedom.
    """

    def __init__(self, model: RoverModel):
        self.model = model
        self.wheel_names = model.wheel_names
        self.n_wheels = len(model.wheels)
        self.radius = float(model.wheel_radius)
        self.total_mass = float(model.total_mass)
        self._build_tree()
        self._build_passive_basis()
        self._pattern = self._structural_pattern()

    # -- set-up -------------------------------------------------------------------------------
    def _build_tree(self):
        m = self.model
        self._links = [m.root] + [j.child for j in m.joints.values()]
        index = {name: k for k, name in enumerate(self._links)}
        self._link_index = index
        self._joint_names = list(m.joints)
        self._joint_parent = np.array([index[j.parent] for j in m.joints.values()])
        self._joint_child = np.array([index[j.child] for j in m.joints.values()])
        self._tree = TreeWalk(m)        # the poses (``_poses``)
        self._pose_key = None          # one-entry cache of _poses (same q: same poses)
        self._pose_value = None
        self._geometry_key = None      # one-entry cache of _q_geometry
        self._geometry_value = None
        n_links, n_joints = len(self._links), len(self._joint_names)
        # below[j, l]: link l lies in the subtree moved by joint j.
        below = np.zeros((n_joints, n_links), dtype=bool)
        for link in self._links[1:]:
            for joint in m.chain(link):
                below[self._joint_names.index(joint.name), index[link]] = True
        self._below = below
        self._mass = np.array([m.links[name].inertial.mass for name in self._links])
        self._com_local = np.array([m.links[name].inertial.com for name in self._links])
        self._wheel_link = np.array([index[w.link] for w in m.wheels])
        self._wheel_axis = np.array([m.joints[w.joint].axis for w in m.wheels], dtype=float)

    def _build_passive_basis(self):
        """Choose independent passive coordinates once (pivoted QR of the constraint Jacobian
        at q = 0); ``_passive_basis(frames)`` then gives the admissible-motion basis V."""
        m = self.model
        self._passive = [n for n in self._joint_names
                         if m.joints[n].kind == 'passive' and not m.joints[n].sprung]
        col = {name: k for k, name in enumerate(self._passive)}
        self._gear_rows = []
        self._point_constraints = []
        for con in m.constraints:
            if con.kind == 'gear':
                a, b = con.joints
                if a not in col or b not in col:
                    raise QuasiStaticError(f'constraint {con.name!r}: gear joints {con.joints} '
                                           'must both be passive')
                row = np.zeros(len(self._passive))
                row[col[a]] += 1.0
                row[col[b]] -= con.ratio
                self._gear_rows.append(row)
            else:
                self._point_constraints.append(con)
        c0 = self._constraint_jacobian(self._poses({}))
        n_p = len(self._passive)
        if c0.shape[0]:
            _, r_fac, perm = qr(c0, pivoting=True, mode='economic')
            diag = np.abs(np.diag(r_fac)) if r_fac.size else np.zeros(0)
            rank = int(np.sum(diag > 1e-9 * max(diag.max(initial=0.0), 1.0)))
        else:
            perm, rank = np.arange(n_p), 0
        self._dependent = np.sort(perm[:rank])
        self._independent = np.array([k for k in range(n_p) if k not in set(self._dependent)],
                                     dtype=int)
        if self._independent.size == 0 and n_p:
            raise QuasiStaticError('loop constraints leave the passive joints no freedom')
        rows = []
        gear_joints = {j for con in m.constraints if con.kind == 'gear' for j in con.joints}
        for k in self._independent:
            name = self._passive[k]
            rows.append(f'{name} (gear)' if name in gear_joints else name)
        self._passive_rows = tuple(rows)
        self._passive_idx = [self._joint_names.index(p) for p in self._passive]
        below = self._below[self._passive_idx]
        self._passive_moves = below[:, np.tile(self._wheel_link, 3)].astype(float)
        self._passive_mass = below.astype(float) @ self._mass
        self._below_passive = below.astype(float)
        # Gear constraints are linear in q: their basis never changes. Point constraints
        # (closed four-bar loops) depend on the configuration: recomputed per call.
        self._basis = None if self._point_constraints else self._passive_basis(None)

    def _constraint_jacobian(self, poses) -> np.ndarray:
        """Rows C with C dq_passive = 0 for every motion the loop constraints allow."""
        rows = list(self._gear_rows)
        for con in self._point_constraints:
            pa = self._world_point(poses, con.links[0], con.point_a)
            pb = self._world_point(poses, con.links[1], con.point_b)
            ja = self._jacobian(poses, con.links[0], pa)
            jb = self._jacobian(poses, con.links[1], pb)
            rows.extend(list(ja - jb))
        if not rows:
            return np.zeros((0, len(self._passive)))
        return np.array(rows)

    def _passive_basis(self, poses) -> np.ndarray:
        """(n_passive, n_free) basis of admissible passive motions: one column per independent
        joint k with dq_k = 1, dependent joints following from C dq = 0."""
        n_p = len(self._passive)
        basis = np.zeros((n_p, self._independent.size))
        basis[self._independent, np.arange(self._independent.size)] = 1.0
        if self._dependent.size:
            c = self._constraint_jacobian(poses) if poses is not None else np.array(
                self._gear_rows)
            sol, *_ = np.linalg.lstsq(c[:, self._dependent], -c[:, self._independent],
                                      rcond=None)
            basis[self._dependent, :] = sol
        return basis

    def _structural_pattern(self) -> np.ndarray:
        """(rows, 3n) mask: which wheel's forces can appear in which equilibrium row."""
        n = self.n_wheels
        poses = self._poses({})
        basis = self._passive_basis(poses)
        passive_idx = [self._joint_names.index(p) for p in self._passive]
        moves = self._below[passive_idx][:, self._wheel_link]           # (n_passive, n)
        wheel_rows = (np.abs(basis.T) > 0) @ moves.astype(int) > 0       # (n_free, n)
        if self._point_constraints:   # a closed loop's basis varies with q: keep rows dense
            wheel_rows[:] = True
        pattern = np.vstack([np.ones((6, n), dtype=bool), wheel_rows])
        return np.tile(pattern, (1, 3))

    # -- kinematics ---------------------------------------------------------------------------
    def _poses(self, q: Mapping[str, float]):
        """Link rotations R (n_links, 3, 3), positions p (n_links, 3), joint origins and axes
        (n_joints, 3), all in base_link, for joint angles ``q`` (rad; missing = 0; wheel spin
        ignored): ``rover_control.model.tree.TreeWalk`` as arrays. The last result is kept:
        the same angles give the same (read-only) arrays, so the fallback contact angles and
        the equilibrium of one cycle share one pass."""
        key = self._tree.key(q)
        if key == self._pose_key:
            return self._pose_value
        try:
            tree = self._tree.at(key=key)
        except ValueError as exc:
            raise QuasiStaticError(str(exc)) from None
        links = [tree.links[name] for name in self._links]
        rot = np.array([r for r, _ in links]).reshape(-1, 3, 3)
        pos = np.array([p for _, p in links])
        origins = pos[self._joint_child]
        axes = np.array([tree.frames[name][1] for name in self._joint_names])
        for arr in (rot, pos, origins, axes):
            arr.flags.writeable = False
        self._pose_key, self._pose_value = key, (rot, pos, origins, axes)
        return self._pose_value

    def _q_geometry(self, poses):
        """What the equilibrium needs from the joint angles alone (kept for the last poses):
        wheel axles and centres (n, 3); the total first mass moment sum m_k p_k (3,);
        per passive joint its axis a_j and a_j x o_j (origin o_j), and a_j x arm_j with
        ``arm_j = sum_{k below j} m_k (p_k - o_j)`` (the load's generalised force is
        ``Q_j = a_j . (arm_j x w) = (a_j x arm_j) . w``); the admissible-motion basis."""
        if poses is self._geometry_key:
            return self._geometry_value
        rot, pos, origins, axes = poses
        wl = self._wheel_link
        axle = np.matmul(rot[wl], self._wheel_axis[:, :, None])[:, :, 0]
        centre = pos[wl]
        m_com = self._mass[:, None] * (pos + np.matmul(rot, self._com_local[:, :, None])[:, :, 0])
        pj = self._passive_idx
        o_p, a_p = origins[pj], axes[pj]
        arm = self._below_passive @ m_com - self._passive_mass[:, None] * o_p
        basis = self._basis if self._basis is not None else self._passive_basis(poses)
        geo = dict(axle=axle, centre=centre, m_com_sum=m_com.sum(axis=0), axes=a_p,
                   axis_x_origin=cross(a_p, o_p), axis_x_arm=cross(a_p, arm),
                   basis_t=np.ascontiguousarray(basis.T))
        self._geometry_key, self._geometry_value = poses, geo
        return geo

    def _world_point(self, poses, link: str, point) -> np.ndarray:
        rot, pos, _, _ = poses
        k = self._link_index[link]
        return pos[k] + rot[k] @ np.asarray(point, dtype=float)

    def _jacobian(self, poses, link: str, point_base) -> np.ndarray:
        """(3, n_passive) d(point)/d(q_passive) for a point fixed in ``link`` (base coords)."""
        _, _, origins, axes = poses
        k = self._link_index[link]
        cols = []
        for name in self._passive:
            j = self._joint_names.index(name)
            if self._below[j, k]:
                cols.append(np.cross(axes[j], point_base - origins[j]))
            else:
                cols.append(np.zeros(3))
        return np.array(cols).T

    def contact_frames(self, q: Mapping[str, float], contact_angles: Sequence[float],
                       up: Sequence[float] = (0.0, 0.0, 1.0), poses=None) -> ContactFrames:
        """Contact frames of every wheel (see the module docstring), body frame.

        Args:
            q: joint angles by name, rad (missing = 0).
            contact_angles: (n,) rad, wheel order.
            up: world up in the body frame (``up_from_quaternion``).
        """
        rho = self._angles(contact_angles)
        up = _unit(up, 'up')
        geo = self._q_geometry(poses if poses is not None else self._poses(q))
        return self._frames(geo['axle'], geo['centre'], rho, up)

    def _angles(self, contact_angles) -> np.ndarray:
        rho = np.asarray(contact_angles, dtype=float).reshape(-1)
        if rho.shape != (self.n_wheels,) or not np.isfinite(rho).all():
            raise QuasiStaticError(f'need {self.n_wheels} finite contact angles, got '
                                   f'{contact_angles!r}')
        if (np.abs(rho) > 0.5 * math.pi + 1e-9).any():
            raise QuasiStaticError(f'contact angles {rho} outside [-pi/2, pi/2]')
        # A wheel against a vertical wall is at exactly +-pi/2; its angle computed from
        # contact geometry may land an ulp outside.
        rho = np.clip(rho, -0.5 * math.pi, 0.5 * math.pi)
        return rho

    def _frames(self, axle, centre, rho, up) -> ContactFrames:
        heading = cross(axle, up)
        norm = np.sqrt((heading * heading).sum(axis=1))
        if (norm < 1e-6).any():
            bad = [self.wheel_names[k] for k in np.flatnonzero(norm < 1e-6)]
            raise QuasiStaticError(f'axle of {bad} is vertical: no wheel plane heading')
        heading = heading / norm[:, None]
        inplane_up = cross(heading, axle)
        normal = np.cos(rho)[:, None] * inplane_up - np.sin(rho)[:, None] * heading
        tangent = cross(axle, normal)
        point = centre - self.radius * normal
        return ContactFrames(axle=axle, heading=heading, normal=normal, tangent=tangent,
                             centre=centre, point=point, angle=rho)

    def body_plane_contact_angles(self, q: Mapping[str, float],
                                  up: Sequence[float]) -> np.ndarray:
        """Contact angles (rad) if the ground were the body's own x-y plane (normal = body z):
        the fallback when no contact-angle estimate is available. A wheel's angle is the
        incline of the body plane in that wheel's plane, rho = atan2(-z.f, z.u)."""
        up = _unit(up, 'up')
        axle = self._q_geometry(self._poses(q))['axle']
        heading = cross(axle, up)
        heading /= np.maximum(np.sqrt((heading * heading).sum(axis=1)), 1e-12)[:, None]
        inplane_up = cross(heading, axle)
        return np.arctan2(-heading[:, 2], inplane_up[:, 2])

    # -- equilibrium --------------------------------------------------------------------------
    @property
    def rows(self) -> tuple:
        """Names of the equilibrium rows: the six wrench rows, then the passive freedoms."""
        return WRENCH_ROWS + self._passive_rows

    def equilibrium(self, q: Mapping[str, float], contact_angles: Sequence[float],
                    up: Sequence[float] = (0.0, 0.0, 1.0),
                    load: Optional[Sequence[float]] = None) -> Equilibrium:
        """The equilibrium rows for joint angles ``q`` (rad), contact angles (rad), world up in
        the body frame and the load per unit mass (m/s^2, body; default gravity along -up).

        Generalised force of a unit contact-force column d at contact c on passive joint j
        (axis a_j through o_j), for contacts below j: ``Q_j = a_j . ((c - o_j) x d)
        = a_j . (c x d) - (a_j x o_j) . d`` (scalar triple product), i.e. the joint axis
        against the column's moment about base_link minus a per-joint row against its
        direction: two small matrix products. What depends on q alone is computed once per
        joint configuration (``_q_geometry``).
        """
        up = _unit(up, 'up')
        if load is None:
            load = -GRAVITY * up
        else:
            load = np.asarray(load, dtype=float).reshape(3)
            if not np.isfinite(load).all():
                raise QuasiStaticError(f'load {load!r} is not finite')
        rho = self._angles(contact_angles)
        geo = self._q_geometry(self._poses(q))
        frames = self._frames(geo['axle'], geo['centre'], rho, up)
        n = self.n_wheels
        dirs = np.concatenate([frames.normal, frames.tangent, frames.axle])   # (3n, 3)
        moments = cross(np.concatenate([frames.point] * 3), dirs)           # (3n, 3)
        g_cols = (geo['axes'] @ moments.T - geo['axis_x_origin'] @ dirs.T) * self._passive_moves
        basis_t = geo['basis_t']
        matrix = np.empty((6 + basis_t.shape[0], 3 * n))
        matrix[:3] = dirs.T
        matrix[3:6] = moments.T
        matrix[6:] = basis_t @ g_cols
        return Equilibrium(matrix=matrix, rhs=self._load_rhs(geo, load), rows=self.rows,
                           pattern=self._pattern, frames=frames, load=load, up=up,
                           total_mass=self.total_mass, wheel_radius=self.radius)

    def _load_rhs(self, geo, load: np.ndarray) -> np.ndarray:
        """The equilibrium's right-hand side: minus the load's wrench (about base_link) and
        minus its generalised forces on the independent passive freedoms."""
        basis_t = geo['basis_t']
        rhs = np.empty(6 + basis_t.shape[0])
        rhs[:3] = -self.total_mass * load
        rhs[3:6] = -cross(geo['m_com_sum'], load)
        rhs[6:] = -(basis_t @ (geo['axis_x_arm'] @ load))
        return rhs

    def point_equilibrium(self, q: Mapping[str, float], links: Sequence[str], points,
                          directions, up: Sequence[float] = (0.0, 0.0, 1.0),
                          load: Optional[Sequence[float]] = None) -> tuple:
        """The same equilibrium rows for unit forces anywhere on the rover: column k is a unit
        force along ``directions[k]`` applied at ``points[k]`` (base_link, m) on link
        ``links[k]``, any link (a wheel touching at two places, a bogie resting on a step
        edge). Its passive rows are ``a_j . ((c - o_j) x d)`` for each passive joint j above
        the link, as in ``equilibrium``, whose matrix this gives for the wheels' own contact
        points and frames (tested).

        Returns (matrix (6 + passive freedoms, k), rhs): ``matrix @ f = rhs`` for the force
        magnitudes f (N) along the columns, with the load (default gravity along -up) on the
        right.
        """
        up = _unit(up, 'up')
        load = -GRAVITY * up if load is None else np.asarray(load, dtype=float).reshape(3)
        if not np.isfinite(load).all():
            raise QuasiStaticError(f'load {load!r} is not finite')
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        dirs = np.asarray(directions, dtype=float).reshape(-1, 3)
        if not (len(links) == len(points) == len(dirs)):
            raise QuasiStaticError(f'{len(links)} links, {len(points)} points and '
                                   f'{len(dirs)} directions: need one of each per column')
        if not (np.isfinite(points).all() and np.isfinite(dirs).all()):
            raise QuasiStaticError('points and directions must be finite')
        unknown = sorted({name for name in links if name not in self._link_index})
        if unknown:
            raise QuasiStaticError(f'unknown links {unknown}')
        geo = self._q_geometry(self._poses(q))
        cols = np.array([self._link_index[name] for name in links], dtype=int)
        moments = cross(points, dirs)
        moves = self._below_passive[:, cols]
        g_cols = (geo['axes'] @ moments.T - geo['axis_x_origin'] @ dirs.T) * moves
        matrix = np.vstack([dirs.T, moments.T, geo['basis_t'] @ g_cols])
        return matrix, self._load_rhs(geo, load)

    def wheel_axles_and_centres(self, q: Mapping[str, float]) -> tuple:
        """Wheel axles (unit) and centres (m), (n, 3) each, base_link, at joint angles q."""
        geo = self._q_geometry(self._poses(q))
        return geo['axle'], geo['centre']

    def equilibrium_by_point_jacobian(self, q: Mapping[str, float],
                                      contact_angles: Sequence[float],
                                      up: Sequence[float] = (0.0, 0.0, 1.0),
                                      load: Optional[Sequence[float]] = None) -> Equilibrium:
        """The same equilibrium written literally from virtual work with
        ``RoverModel.point_jacobian`` (slow; the reference for ``equilibrium``).

        Contact points and link centres of mass become points fixed in their links; the
        generalised forces on all movable joints are ``J^T F`` summed; the passive rows are
        their projection on the admissible passive motions.
        """
        m = self.model
        up = _unit(up, 'up')
        load = -GRAVITY * up if load is None else np.asarray(load, dtype=float).reshape(3)
        qq = {n: v for n, v in q.items() if m.joints[n].kind != 'wheel'}
        rho = np.asarray(contact_angles, dtype=float).reshape(-1)
        frames = self._frames(m.wheel_axles(qq), m.wheel_centres(qq), rho, up)
        poses = m.link_poses(qq)
        movable = list(m.movable_joints)
        passive_cols = [movable.index(p) for p in self._passive]
        cols = []
        for kind in ('normal', 'tangent', 'axle'):
            dirs = getattr(frames, kind)
            for i, wheel in enumerate(m.wheels):
                inv = np.linalg.inv(poses[wheel.link])
                local = (inv @ np.append(frames.point[i], 1.0))[:3]
                jac = m.point_jacobian(wheel.link, local, qq)                  # (3, n_movable)
                force_col = dirs[i]
                cols.append(np.concatenate([force_col, np.cross(frames.point[i], force_col),
                                            jac.T @ force_col]))
        cols = np.array(cols).T                                               # (6 + n_mov, 3n)
        gen_load = np.zeros(6 + len(movable))
        for name, link in m.links.items():
            mass = link.inertial.mass
            p = (poses[name] @ np.append(link.inertial.com, 1.0))[:3]
            jac = m.point_jacobian(name, link.inertial.com, qq)
            gen_load += mass * np.concatenate([load, np.cross(p, load), jac.T @ load])
        basis = self._passive_basis(self._poses(qq))
        matrix = np.vstack([cols[:6], basis.T @ cols[6:][passive_cols]])
        rhs = -np.concatenate([gen_load[:6], basis.T @ gen_load[6:][passive_cols]])
        return Equilibrium(matrix=matrix, rhs=rhs, rows=self.rows,
                           pattern=self._pattern, frames=frames, load=load, up=up,
                           total_mass=self.total_mass, wheel_radius=self.radius)
