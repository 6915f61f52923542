"""Seed 001's terrain-aware path planner, its evaluation and ranking core (Ben Amar et al. 1993,
section 6; the node of issue 20 wraps it).

The method (seed 001, section 6). A nominal path joins the start, the sub-goals and the goal
(``planning.paths``: C1 cubic Hermite pieces, headings at the sub-goals parallel to
P(i-1)P(i+1)); its deformations by heading offsets at the sub-goals (a full grid, 11 offsets
per sub-goal by default: 121 candidates for two sub-goals) are each simulated with the
vehicle's 3D kinematic and quasi-static models; a candidate that breaks the steering condition
(eq. (5)) or the friction limit (eq. (16)) at any wheel anywhere is rejected; the rest are
ranked by covered distance, energy consumption or risk, "the minimal risk path [being] the one
who keeps the farthest from friction limit".

Frames and units. World / odom frame (REP 103: x forward/east, y left, z up), m, rad, N, N m,
J. Headings from +x counter-clockwise. The planned path is the path of the vehicle's
reference point projected on the horizontal plane: the articulated vehicle's front point (the
steering joint's origin, the point seed 001's steering law steers), base_link's origin for
every other vehicle.

Steering (seed 001 eq. (4)-(5)). Articulated vehicle: the steering angle along the path from
the law d(theta)/ds = k(s) - sin(theta)/l by RK4 (``paths.check_articulated``, chained over the
path's pieces with theta carried across), rejected when |theta| > bound - steering_margin
('steering_bound') or |k l| >= 1 somewhere ('steering_unholdable'); the platform's yaw is the
path's heading minus theta. Other vehicles: the path's smallest radius against
``min_turning_radius`` (``paths.check_turning_radius``; 0 for the six-wheel rover, which turns
in place: 'turning_radius'), the yaw is the path's heading, and each steered wheel's angle
points it square to the radius from the turning centre on the unsteered wheels' line (seed 002
item 3: psi_i = atan2(k (x_i - x_c), 1 - k y_i), (x_i, y_i) its steering axis in base_link,
k the path's curvature; the kinematics node's IK gives the same for wheels under their
steering axes, tested), rejected when beyond the steering joint's limits ('steering_bound').

Poses (seed 001 section 4, statically): every ``eval_step`` m (at most) along the path the
vehicle is placed on the terrain with its reference point on the path, its yaw and steering
as above (``planning.placement.Placer``: elevation, roll, pitch and passive joints such that
every wheel sphere touches; 'off_terrain', 'curvature', 'no_contact', 'joint_limit' when it
cannot be placed).

Contact forces (seed 001 section 5, quasi-static: at the seed's 0.1 m/s inertia is
negligible, gravity is the only load). The equilibrium rows (``QuasiStaticModel``: the whole
vehicle's wrench, and zero moment at each independent passive freedom, gears honoured) are
built with the exact contact frames of the placed pose (``point_equilibrium``): per wheel the
surface normal n_i at the contact point C_i, b_i the axle projected on the tangent plane
(seed 001's binormal) and t_i = b_i x n_i the rolling direction; unknowns N_i (along n_i),
T_i (along t_i), L_i (along b_i). The wheel-plane contact frame of ``QuasiStaticModel.
equilibrium`` would drop the component of the normal along the axle (a wheel on ground
tilted sideways under its axle), which the sphere contact has. The static indeterminacy is
closed by ``closure``:

* 'symmetry' (the articulated vehicle's default, seed 001's own closure,
  ``optimization.symmetry``): equal longitudinal and equal lateral forces on each axle, equal
  traction coefficients front and rear. The forces are determined by the pose alone (no
  solver state, no tolerance), which is what seed 001 plans with, and they are the forces of a
  vehicle that drives its wheels alike, with no torque allocation. A negative normal force
  ('lift_off': the closure's assumptions fail, a wheel would lift) rejects the pose. Friction
  use of wheel i: the friction ellipse eq. (16) as a coefficient,
  u_i = sqrt(T_i^2 + (L_i / lambda)^2) / N_i, lambda = mu_lat / mu_long (u_i <= mu_long is
  eq. (16); for isotropic friction u_i = |F_tangential| / N, the plant's measure).
* 'min_friction_ratio' (the default of every other vehicle: the six-wheel rover has 9 rows
  for 18 forces and no symmetry closure): ``TorqueOptimizer``'s min-max programme, the least
  friction any distribution within the motor limits needs (its ``required_friction``), the
  forces a torque controller that allocates for traction achieves. The programme bounds
  each wheel by the polygon of ``friction_facets`` facets inscribed in the ellipse (its
  required friction s* is conservative by at most 1 - cos(pi / K), 7.6 % at the default 8);
  the friction use reported is the ellipse's u_i above for the forces of that solution: the
  friction that distribution needs on the true ellipse, between the ellipse's own min-max
  and s*. 'tip_over' when no distribution holds the vehicle (equilibrium broken),
  'torque_limit' when the motors cannot.
  An OSQP solve costs about 1 ms (3-4 LPs), so not every pose gets one. The least-squares
  distribution of the tangential forces (min sum T_i^2 + L_i^2 subject to the equilibrium
  rows, N free: x_TL = (P A_TL)^+ P b, P the projector off the range of the N columns, N
  from the rest; batched over all poses) is a feasible distribution wherever its normal
  forces are positive and its torques within the motor limits, so its largest polygon gauge
  is an upper bound of the pose's s*, hence of its friction use (infinite where it is not
  feasible; about 12 % above s* in the median on the saddle). A candidate's peak is then
  found exactly with few solves: its poses in decreasing bound, solving each until the next
  bound is below the largest friction use found (no pose left can exceed it). That
  distribution is also the one the energy is computed from (it is the optimiser's min_power
  distribution whenever no limit is active; the exact min-max distribution where it is not
  feasible): the torques a power-minimising allocation commands.

A pose is rejected ('friction') when a wheel's use exceeds mu_long (1 - margin). Torques:
Gamma_i = r T_i, against the motor limit ('torque_limit').

Scores of a feasible candidate: distance = its length (m, the reference point's horizontal
path); energy = the work of the wheel torques, sum over consecutive samples of
sum_i (|T_i,k| + |T_i,k+1|) / 2 * |c_i,k+1 - c_i,k| (J; c_i the wheel centre, world: each
wheel's own travel; |T| because a motor holding back on a descent spends energy too, nothing is
recovered; ``rolling_resistance`` c adds c N_i to the traction against the travel,
``symmetry.with_rolling_resistance``, default 0: the plant's contact is Coulomb, no rolling
resistance); risk = the peak friction use along the path (max over samples and wheels). The
objective ranks by one score; ties go to the next (risk ties by 1e-4 of friction use per m
of length, then the nominal path first).

Evaluation order and what is cached (the speed). The pieces of a candidate between two points
are shared: the piece from the start to the first sub-goal depends only on the first offset,
the piece into the goal only on the last one (the goal's heading is fixed), so 11 + 121 + 11
distinct pieces make the 121 candidates of two sub-goals; each piece is sampled on its own grid
(an even number of steps of at most eval_step), so the poses of a shared piece are the same
poses and are placed and solved once (for the articulated vehicle a piece's poses also depend
on the steering angle it starts with, part of the key: only the first piece is shared exactly).
The candidates are ``paths.candidates``' (the same headings, in the same order), built piece
by piece; the whole HermitePath is built for the chosen one. All poses of a stage are placed
in one batch (``Placer.place``), and their equilibrium rows, the symmetry closure and the
bounds above are computed in one batch too (numpy over the poses; the rows are
``QuasiStaticModel.point_equilibrium``'s, and the closure ``symmetry_closure``'s, tested).
Then:

1. steering check of every candidate (cheap);
2. every candidate that passes is evaluated at the coarse step (every other sample, at most
   2 eval_step apart): a failing sample rejects it (a real violation);
3. survivors are refined at the full step: all their poses are placed and their rows and
   bounds built (one batch); the verdicts (and the optimiser's exact solves they need) for all
   of them with ``exhaustive``, else only for those that can still win, exactly: 'distance' in
   order of length, 'risk' in order of the coarse peak (a lower bound of the fine peak: the
   coarse samples are among the fine ones), each stopping when no remaining candidate's bound
   can beat the best refined score; 'energy' has no such bound and refines all. A candidate
   not refined is reported as 'unrefined' with its coarse scores (evaluated, and unable to
   win).

Where a candidate fails: at its first pose (path order) that cannot be placed; else at the
pose whose forces break a limit, found in decreasing friction bound (not necessarily the
first along the path).

Nothing is dropped: every candidate is evaluated or rejected with a reason (``PlanResult``).

Errors: ``PlannerError`` (a ValueError) for bad settings or input; a vehicle the placement
cannot handle raises ``planning.placement.PlacementError``.

Pure: numpy, scipy, osqp (no rclpy).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import itertools
import math
import time
from typing import Optional, Sequence

import numpy as np

from rover_control.contact import contact_law, friction_gauge
from rover_control.model.description import RoverModel
from rover_control.model.settings import check, setting
from rover_control.optimization.quasi_static import (ContactFrames, Equilibrium, GRAVITY,
                                                     QuasiStaticModel)
from rover_control.optimization.symmetry import (ClosureError, symmetry_closure,
                                                 symmetry_closure_batch)
from rover_control.optimization.torque_optimizer import OptimizerSettings, TorqueOptimizer
from rover_control.planning.paths import (check_articulated, check_turning_radius,
                                          HermitePath, nominal_headings, PathSamples,
                                          steering_limits)
from rover_control.planning.placement import Placer, rpy_batch
from rover_control.vehicles import layout_of
from rover_control.vehicles.articulated_3d import as_surface, contact_angles

OBJECTIVES = ('distance', 'energy', 'risk')
CLOSURES = ('auto', 'symmetry', 'min_friction_ratio')
STEERING_REASONS = ('steering_bound', 'steering_unholdable', 'turning_radius')
STATIC_REASONS = ('friction', 'lift_off', 'tip_over', 'torque_limit', 'solver')
RISK_PER_METRE = 1e-4      # friction use per m of length: breaks ties of the risk objective
_N_FLOOR = 1e-6            # N: a normal force below this carries nothing
_STEERING_SUBSTEPS = 4     # RK4 steps of the steering law per evaluation step


class PlannerError(ValueError):
    """Bad planner settings or input; the message says which and why."""


@dataclass(frozen=True)
class PlannerSettings:
    """The planner's settings (each a parameter of the planner node of the same name;
    ``rover_control.model.settings``). friction is mu_long, lateral_friction mu_lat (0: equal
    to friction; seed 001's friction ellipse eq. (16) has these semi-axes); a wheel may use
    mu (1 - margin). Heading offsets: offset_count values evenly over [-max_offset,
    max_offset] at each sub-goal (an odd count includes 0, the nominal path)."""

    objective: str = setting('risk', 'what ranks the feasible paths: distance (length), energy '
                             '(wheel-torque work) or risk (peak friction use)',
                             choices=OBJECTIVES)
    friction: float = setting(0.6, 'longitudinal friction coefficient mu_long', '', 0.001, 5.0)
    lateral_friction: float = setting(0.0, 'lateral friction coefficient mu_lat (0: equal to '
                                      'friction)', '', 0.0, 5.0)
    margin: float = setting(0.1, 'share of the friction kept in reserve: a wheel may use mu '
                            '(1 - margin)', '', 0.0, 0.9)
    steering_margin: float = setting(0.05, 'kept from the steering bound (articulated '
                                     'vehicle)', 'rad', 0.0, 0.5)
    min_turning_radius: float = setting(0.0, 'smallest radius of curvature of the path (other '
                                        'vehicles; 0: turns in place)', 'm', 0.0, 100.0)
    eval_step: float = setting(0.2, 'arc length between evaluated poses, at most', 'm', 0.01,
                               2.0)
    max_offset: float = setting(math.radians(40.0), 'largest heading offset at a sub-goal',
                                'rad', 0.0, 1.5)
    offset_count: int = setting(11, 'heading offsets per sub-goal (odd: the nominal path is '
                                'one)', '', 1, 41)
    vary_goal: bool = setting(False, 'vary the heading at the goal too')
    closure: str = setting('auto', 'how the contact forces are closed: symmetry (seed 001, '
                           'two-axle vehicles), min_friction_ratio (the optimiser), auto '
                           '(symmetry for the articulated vehicle)', choices=CLOSURES)
    friction_facets: int = setting(8, 'facets of the friction polygon of the optimiser (a '
                                   'multiple of 4)', '', 4, 64)
    rolling_resistance: float = setting(0.0, 'rolling resistance coefficient R / N', '', 0.0,
                                        0.5)
    exhaustive: bool = setting(False, 'refine every candidate that passes the coarse step '
                               '(else only those that can still win)')

    def validated(self) -> 'PlannerSettings':
        """Return self or raise PlannerError naming the first bad field."""
        check(self, PlannerError)
        if self.friction_facets % 4:
            raise PlannerError(f'friction_facets = {self.friction_facets} must be a multiple '
                               'of 4')
        return self

    @property
    def lateral(self) -> float:
        """mu_lat (friction when lateral_friction is 0)."""
        return self.lateral_friction or self.friction

    @property
    def limit(self) -> float:
        """The friction use a wheel may reach: mu_long (1 - margin)."""
        return self.friction * (1.0 - self.margin)

    @property
    def offsets(self) -> tuple:
        """The heading offsets (rad) at each varied point."""
        if self.offset_count == 1:
            return (0.0,)
        return tuple(float(v) for v in np.linspace(-self.max_offset, self.max_offset,
                                                   self.offset_count))


@dataclass(frozen=True)
class PlanSamples:
    """The chosen path at its S evaluated poses (fine step), path order.

    s: (S,) m from the start (reference point, horizontal). x, y: m, world. heading: rad, the
    path's tangent. yaw: rad, the platform's. steering: (S, n_steering) rad, in the order of
    ``Planner.steering_joints``. friction_use: (S,) the largest wheel's friction use;
    wheel_friction_use, normal, traction (N), torque (N m, r T): (S, n_wheels). energy: (S,)
    J, the torque work from the start (the trapezoid sum of the module docstring)."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    yaw: np.ndarray
    steering: np.ndarray
    friction_use: np.ndarray
    wheel_friction_use: np.ndarray
    normal: np.ndarray
    traction: np.ndarray
    torque: np.ndarray
    energy: np.ndarray


@dataclass(frozen=True)
class CandidateResult:
    """One candidate's verdict. status: 'feasible' (refined, within every limit), 'rejected'
    (``reason`` from STEERING_REASONS, placement.REASONS or STATIC_REASONS, at ``where`` m
    along it, with ``detail``), 'unrefined' (within every limit at the coarse step, not refined
    because it could not win). level: 'steering', 'coarse' or 'fine', the resolution of the
    verdict. peak_friction_use, energy (J): at that level (NaN when rejected before)."""

    index: int
    offsets: tuple
    length: float
    status: str
    level: str
    reason: str = ''
    where: float = math.nan
    detail: str = ''
    peak_friction_use: float = math.nan
    energy: float = math.nan


@dataclass(frozen=True)
class Plan:
    """The chosen path: ``path`` (the HermitePath of the reference point, world frame; sample
    it as finely as a follower needs), its heading ``offsets`` (rad), ``length`` (m),
    ``energy`` (J), ``peak_friction_use`` and its evaluated ``samples``; ``index`` in the
    candidate list."""

    index: int
    offsets: tuple
    path: HermitePath
    length: float
    energy: float
    peak_friction_use: float
    samples: PlanSamples


@dataclass(frozen=True)
class PlanResult:
    """A planning answer. plan: the chosen Plan, or None when no candidate is feasible (then
    ``message`` says why, never a plan that breaks a limit). candidates: a CandidateResult per
    candidate. rejected: {reason: count}. times: s per stage ('candidates', 'steering',
    'placement', 'quasi_static', 'other', 'total'). poses: {'placed': poses placed (once each),
    'exact': poses whose friction use was solved exactly (every placed pose for the symmetry
    closure; the optimiser's solves otherwise), 'requested': pose evaluations asked for by the
    candidates (with repeats)}. objective, limit (the friction use allowed), closure: what
    was used."""

    plan: Optional[Plan]
    candidates: tuple
    rejected: dict
    times: dict
    poses: dict
    objective: str
    limit: float
    closure: str
    message: str = ''

    @property
    def ok(self) -> bool:
        return self.plan is not None

    @property
    def tried(self) -> int:
        return len(self.candidates)

    def count(self, status: str) -> int:
        """How many candidates have ``status`` ('feasible', 'rejected', 'unrefined')."""
        return sum(c.status == status for c in self.candidates)


@dataclass
class _Unit:
    """One piece of the path (between two consecutive points) with its starting steering
    angle: the samples (fine step, both ends), the platform yaw and the steering there, and
    its steering verdict."""

    samples: PathSamples
    yaw: np.ndarray
    steering: np.ndarray
    reason: str = ''
    where: float = math.nan
    detail: str = ''
    theta_end: Optional[float] = None


@dataclass
class _Exact:
    """A pose's forces where its friction use is known exactly (N, wheel order)."""

    peak: float
    use: np.ndarray
    normal: np.ndarray
    traction: np.ndarray
    reason: str = ''
    detail: str = ''


@dataclass
class _Pose:
    """One evaluated pose: placed or not (reason), the upper bound of its friction use
    (exact for the symmetry closure), the traction the energy uses, the wheel centres (world),
    the exact forces once known, and its equilibrium rows for a later exact solve."""

    placed: bool
    reason: str = ''
    detail: str = ''
    bound: float = math.inf
    work: Optional[np.ndarray] = None
    centres: Optional[np.ndarray] = None
    exact: Optional[_Exact] = None
    rows: Optional[tuple] = None


@dataclass
class _Clock:
    times: dict = field(default_factory=lambda: dict(candidates=0.0, steering=0.0,
                                                     placement=0.0, quasi_static=0.0))

    def add(self, key: str, t0: float):
        self.times[key] += time.perf_counter() - t0


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def least_tangential(matrix: np.ndarray, rhs: np.ndarray, n: int) -> tuple:
    """The distribution of least tangential force, min sum T_i^2 + L_i^2 subject to
    ``matrix @ [N, T, L] = rhs`` (N free), for P equilibria at once: x_TL = (P A_TL)^+ P b
    with P = I - A_N A_N^+ (the rows' part the normal forces cannot balance), then
    N = A_N^+ (b - A_TL x_TL). Returns (x (P, 3n), residual (P,) of the rows)."""
    a_n, a_t = matrix[:, :, :n], matrix[:, :, n:]
    # P A_TL has rank (rows - rank A_N) only: a relative cut-off well above rounding keeps
    # its round-off singular values out of the pseudo-inverse
    pinv_n = np.linalg.pinv(a_n, rcond=1e-10)
    proj = np.eye(matrix.shape[1]) - a_n @ pinv_n
    b_free = np.einsum('pij,pj->pi', proj, rhs)
    x_t = np.einsum('pij,pj->pi', np.linalg.pinv(proj @ a_t, rcond=1e-10), b_free)
    x_n = np.einsum('pij,pj->pi', pinv_n, rhs - np.einsum('pij,pj->pi', a_t, x_t))
    x = np.concatenate([x_n, x_t], axis=1)
    residual = np.abs(np.einsum('pij,pj->pi', matrix, x) - rhs).max(axis=1)
    return x, residual


class Planner:
    """Seed 001's planner for ``model`` on ``terrain`` (module docstring).

    Args:
        model: the vehicle (``RoverModel``): articulated_4w, rocker_bogie_6w (any vehicle
            ``planning.placement.Placer`` can place; the five-wheel rover's four-bar loops are
            refused there with a PlacementError).
        terrain: a ``Surface`` (world frame) or a ``BSplineTerrain``.
        settings: ``PlannerSettings``.

    Example::

        >>> planner = Planner(load_rover('rocker_bogie_6w'), PlaneSurface())
        >>> res = planner.plan((0.0, 0.0, 0.0), (5.0, 0.0), [(1.7, 0.0), (3.3, 0.0)])
        >>> res.plan.offsets, round(res.plan.length, 6)       # flat: the straight line
        ((0.0, 0.0), 5.0)
    """

    def __init__(self, model: RoverModel, terrain, settings: PlannerSettings = PlannerSettings()):
        self.model = model
        self.surface = as_surface(terrain)
        self.settings = settings.validated()
        self.placer = Placer(model, self.surface)
        self.steering_joints = self.placer.steering_joints
        self.layout = layout_of(model)
        self.articulated = hasattr(self.layout, 'axles')
        if self.articulated:
            self.axle_distance, self.steering_bound = steering_limits(model)
            if not self.settings.steering_margin < self.steering_bound:
                raise PlannerError(f'steering_margin {self.settings.steering_margin} rad must '
                                   f'be below the steering bound {self.steering_bound} rad')
            self._axles = self.layout.axles()
        closure = self.settings.closure
        if closure == 'auto':
            closure = 'symmetry' if self.articulated else 'min_friction_ratio'
        if closure == 'symmetry' and not self.articulated:
            raise PlannerError(f'closure symmetry needs a two-axle vehicle (layout '
                               f'articulated); {model.name} is {model.layout}')
        self.closure = closure
        self.qs = QuasiStaticModel(model)
        self.radius = float(model.wheel_radius)
        self.torque_limit = float(model.wheel_torque_limit)
        self.n_wheels = len(model.wheels)
        s = self.settings
        self._lambda = s.lateral / s.friction
        self._polygon = contact_law('coulomb').friction_rows(s.friction_facets, self._lambda)
        self._optimizer = None
        if closure == 'min_friction_ratio':
            self._optimizer = TorqueOptimizer(self.qs, OptimizerSettings(
                objective='min_friction_ratio', friction=s.limit,
                lateral_friction_ratio=min(max(self._lambda, 0.001), 10.0),
                friction_facets=s.friction_facets, torque_min=-self.torque_limit,
                torque_max=self.torque_limit))
        self._statics_structure()
        self._steer_geometry()

    # -- the batched equilibrium rows ---------------------------------------------------------
    def _statics_structure(self):
        m, placer = self.model, self.placer
        links = placer.link_names
        self._mass = np.array([m.links[name].inertial.mass for name in links])
        self._com = np.array([m.links[name].inertial.com for name in links], dtype=float)
        passive = placer.passive_joints
        self._p_child = [links.index(m.joints[j].child) for j in passive]
        self._p_axis = np.array([m.joints[j].axis for j in passive], dtype=float).reshape(-1, 3)
        below = np.zeros((len(passive), len(links)), dtype=bool)
        moves = np.zeros((len(passive), self.n_wheels), dtype=bool)
        for li, name in enumerate(links):
            chain = {j.name for j in m.chain(name)}
            for jp, joint in enumerate(passive):
                below[jp, li] = joint in chain
        wheel_links = [links.index(w.link) for w in m.wheels]
        moves[:] = below[:, wheel_links]
        self._below = below.astype(float)
        self._moves3 = np.tile(moves, (1, 3)).astype(float)         # (np, 3n)
        self._basis_t = placer.gear_map.T                            # (nf, np)
        self.rows_count = 6 + self._basis_t.shape[0]
        if self.rows_count != len(self.qs.rows):
            raise PlannerError(f'{m.name}: {self.rows_count} equilibrium rows here, '
                               f'{len(self.qs.rows)} in the quasi-static model')
        self._links3 = [w.link for w in m.wheels] * 3
        # the rows' structural pattern (which wheel's force enters which row), as the
        # optimiser's fixed sparsity needs it
        rng = np.random.default_rng(0)
        mat, _ = self.qs.point_equilibrium({}, self._links3,
                                           np.tile(m.wheel_centres(), (3, 1)),
                                           rng.normal(size=(3 * self.n_wheels, 3)))
        self._pattern = np.abs(mat) > 0.0

    def equilibrium_rows(self, pl, idx: np.ndarray) -> dict:
        """The equilibrium rows of placed poses ``idx`` of ``pl`` (``Placements``) with their
        exact contact frames, all in base_link (module docstring): matrix (P, m, 3n) and rhs
        (P, m) (the rows of ``QuasiStaticModel.point_equilibrium`` for unit forces along
        n_i, t_i, b_i at the contact points C_i, gravity along -up), the frames (normal,
        tangent, binormal, axle, centre, point: (P, n, 3)), up (P, 3), weight (P,) N."""
        n = self.n_wheels
        rot = rpy_batch(pl.rpy[idx, 0], pl.rpy[idx, 1], pl.rpy[idx, 2])
        base = pl.position[idx]
        rt = np.transpose(rot, (0, 2, 1))
        n_b = np.einsum('pij,pnj->pni', rt, pl.normals[idx])
        a_b = np.einsum('pij,pnj->pni', rt, pl.axles[idx])
        c_b = np.einsum('pij,pnj->pni', rt, pl.points[idx] - base[:, None, :])
        centre_b = np.einsum('pij,pnj->pni', rt, pl.centres[idx] - base[:, None, :])
        b = a_b - np.sum(a_b * n_b, axis=2, keepdims=True) * n_b
        b /= np.linalg.norm(b, axis=2, keepdims=True)
        t = _cross(b, n_b)
        dirs = np.concatenate([n_b, t, b], axis=1)                  # (P, 3n, 3)
        pts = np.concatenate([c_b, c_b, c_b], axis=1)
        moments = _cross(pts, dirs)
        p_count = idx.size
        matrix = np.empty((p_count, self.rows_count, 3 * n))
        matrix[:, :3] = np.transpose(dirs, (0, 2, 1))
        matrix[:, 3:6] = np.transpose(moments, (0, 2, 1))
        up = rot[:, 2, :].copy()                                     # R^T e_z
        load = -GRAVITY * up
        steer = np.column_stack([pl.joints[j][idx] for j in self.steering_joints]) if \
            self.steering_joints else np.zeros((p_count, 0))
        passive = np.column_stack([pl.joints[j][idx] for j in self.placer.passive_joints]) \
            if self.placer.passive_joints else np.zeros((p_count, 0))
        lrot, lpos = self.placer.tree(steer, passive)                # (L, P, 3, 3), (L, P, 3)
        m_com = self._mass[:, None, None] * (lpos + np.einsum('lpij,lj->lpi', lrot, self._com))
        rhs = np.empty((p_count, self.rows_count))
        rhs[:, :3] = -self.qs.total_mass * load
        rhs[:, 3:6] = -_cross(m_com.sum(axis=0), load)
        if self._basis_t.shape[0]:
            origin = lpos[self._p_child]                             # (np, P, 3)
            axis = np.einsum('jpik,jk->jpi', lrot[self._p_child], self._p_axis)
            g = (np.einsum('jpk,pck->jpc', axis, moments)
                 - np.einsum('jpk,pck->jpc', _cross(axis, origin), dirs))
            g *= self._moves3[:, None, :]
            matrix[:, 6:] = np.einsum('fj,jpc->pfc', self._basis_t, g)
            arm = (np.einsum('jl,lpi->jpi', self._below, m_com)
                   - (self._below @ self._mass)[:, None, None] * origin)
            gen = np.einsum('jpi,pi->jp', _cross(axis, arm), load)
            rhs[:, 6:] = -(self._basis_t @ gen).T
        c = self.settings.rolling_resistance
        if c > 0.0:      # seed 001: rolling resistance c N_i against the travel (forward)
            matrix[:, :, :n] -= c * matrix[:, :, n:2 * n]
        return dict(matrix=matrix, rhs=rhs, normal=n_b, tangent=t, binormal=b, axle=a_b,
                    centre=centre_b, point=c_b, up=up,
                    weight=np.full(p_count, self.qs.total_mass * GRAVITY))

    def _equilibrium(self, rows: tuple) -> Equilibrium:
        """The ``Equilibrium`` of one pose from its stored rows and frames (base_link)."""
        matrix, rhs, normal, tangent, axle, centre, point, up, angles = rows
        frames = ContactFrames(axle=axle, heading=tangent, normal=normal, tangent=tangent,
                               centre=centre, point=point, angle=angles)
        return Equilibrium(matrix=matrix, rhs=rhs, rows=self.qs.rows, pattern=self._pattern,
                           frames=frames, load=-GRAVITY * up, up=up,
                           total_mass=self.qs.total_mass, wheel_radius=self.radius)

    # -- steering of the vehicles that are not articulated ------------------------------------
    def _steer_geometry(self):
        """Per steering channel of a non-articulated vehicle: (x_i, y_i, sign, lower, upper)
        of its steering axis in base_link at zero angles (seed 002 item 3), and x_c."""
        m = self.model
        self._closed_form = None
        if self.articulated or not self.steering_joints:
            return
        frames = m.joint_frames({})
        centres = m.wheel_centres({})
        rows = []
        for ch in m.steering_channels:
            origin, axis = frames[ch.joint]
            if len(ch.wheels) != 1 or abs(abs(axis[2]) - 1.0) > 1e-9:
                raise PlannerError(f'{m.name}: steering {ch.joint} turns {len(ch.wheels)} '
                                   'wheels or is not vertical; the planner steers single '
                                   'wheels about vertical axes (seed 002 item 3)')
            c = centres[ch.wheels[0]]
            if math.hypot(c[0] - origin[0], c[1] - origin[1]) > 1e-3:
                raise PlannerError(f'{m.name}: wheel {m.wheels[ch.wheels[0]].name} is not '
                                   f'under its steering axis {ch.joint}')
            j = m.joints[ch.joint]
            rows.append((origin[0], origin[1], math.copysign(1.0, axis[2]), j.lower, j.upper))
        self._closed_form = np.array(rows)
        self._x_c = float(self.layout.turning_centre_x(centres))

    def wheel_steering(self, curvature) -> np.ndarray:
        """(N, n_steering) rad: each steered wheel of a non-articulated vehicle square to the
        radius from the turning centre, for path curvatures (N,) 1/m (base_link on the path
        with the path's heading): psi_i = sign_i atan2(k (x_i - x_c), 1 - k y_i)."""
        k = np.atleast_1d(np.asarray(curvature, dtype=float))
        if self._closed_form is None:
            return np.zeros((k.size, len(self.steering_joints)))
        x, y, sign = (self._closed_form[:, i] for i in range(3))
        return sign * np.arctan2(k[:, None] * (x - self._x_c), 1.0 - k[:, None] * y)

    # -- the pieces of the candidates --------------------------------------------------------
    def _unit(self, path: HermitePath, theta0: Optional[float]) -> _Unit:
        s = self.settings
        steps = 2 * max(1, math.ceil(path.length / (2.0 * s.eval_step) - 1e-9))
        sub = _STEERING_SUBSTEPS
        if self.articulated:
            chk = check_articulated(path, self.axle_distance, self.steering_bound,
                                    s.steering_margin, ds=path.length / (steps * sub),
                                    theta0=theta0)
            samples = chk.samples.every(sub)
            theta = chk.theta[::sub]
            if samples.s.size != steps + 1:
                raise AssertionError('steering grid and evaluation grid disagree')
            unit = _Unit(samples=samples, yaw=samples.heading - theta, steering=theta[:, None],
                         theta_end=float(chk.theta[-1]))
            if not chk.holdable:
                unit.reason, unit.where = 'steering_unholdable', float(
                    chk.samples.s[int(np.argmax(np.abs(chk.samples.curvature)))])
                unit.detail = (f'|k l| reaches {chk.max_kl:.3f} >= 1: no steering angle holds '
                               'the curvature')
            elif not chk.within_bound:
                unit.reason, unit.where = 'steering_bound', chk.peak_s
                unit.detail = (f'|theta| reaches {chk.peak:.3f} rad > bound {chk.bound:g} - '
                               f'margin {chk.margin:g} rad')
            return unit
        samples = path.sample_steps(steps)
        unit = _Unit(samples=samples, yaw=samples.heading,
                     steering=self.wheel_steering(samples.curvature))
        if s.min_turning_radius > 0.0:
            turn = check_turning_radius(path, s.min_turning_radius,
                                        ds=path.length / (steps * sub))
            if not turn.feasible:
                fine = path.sample_steps(steps * sub)
                unit.reason = 'turning_radius'
                unit.where = float(fine.s[int(np.argmax(np.abs(fine.curvature)))])
                unit.detail = (f'radius {turn.radius:.3f} m below the minimum '
                               f'{turn.min_radius:g} m')
                return unit
        if self._closed_form is not None:
            lo, hi = self._closed_form[:, 3], self._closed_form[:, 4]
            beyond = (unit.steering < lo) | (unit.steering > hi)
            if beyond.any():
                i, ch = np.argwhere(beyond)[0]
                unit.reason, unit.where = 'steering_bound', float(samples.s[i])
                unit.detail = (f'{self.steering_joints[ch]} would need '
                               f'{unit.steering[i, ch]:.3f} rad, beyond [{lo[ch]:g}, '
                               f'{hi[ch]:g}] rad')
        return unit

    # -- statics ------------------------------------------------------------------------------
    def _limits(self, use: np.ndarray, traction: np.ndarray) -> tuple:
        """(reason, detail) for a pose's friction use and tractions (N), '' when within."""
        s = self.settings
        peak = float(use.max())
        if peak > s.limit:
            i = int(np.argmax(use))
            return 'friction', (f'{self.model.wheels[i].name} needs friction {peak:.3f} > mu '
                                f'(1 - margin) = {s.limit:.3f}')
        torque = self.radius * traction
        if np.abs(torque).max() > self.torque_limit * (1.0 + 1e-9):
            i = int(np.argmax(np.abs(torque)))
            return 'torque_limit', (f'{self.model.wheels[i].name} needs {torque[i]:.2f} N m, '
                                    f'beyond the motor limit {self.torque_limit:g} N m')
        return '', ''

    def _solve_batch(self, pl, idx: np.ndarray, keys: list, cache: dict):
        """Equilibrium rows of the placed poses ``idx`` (keys ``keys``), then the symmetry
        closure or the bounds, into ``cache``."""
        n = self.n_wheels
        eq = self.equilibrium_rows(pl, idx)
        matrix, rhs = eq['matrix'], eq['rhs']
        angles = contact_angles(pl.normals[idx].reshape(-1, 3),
                                pl.axles[idx].reshape(-1, 3)).reshape(idx.size, n)
        if self.closure == 'symmetry':
            x, ok, *_ = symmetry_closure_batch(matrix, rhs, eq['weight'], self._axles.front,
                                               self._axles.rear)
        else:
            x, residual = least_tangential(matrix, rhs, n)
            feasible = ((residual <= 1e-8 * eq['weight']) & (x[:, :n].min(axis=1) > _N_FLOOR)
                        & (np.abs(self.radius * x[:, n:2 * n]).max(axis=1)
                           <= self.torque_limit))
            bound = friction_gauge(self._polygon, x[:, :n].ravel(), x[:, n:2 * n].ravel(),
                                   x[:, 2 * n:].ravel(), _N_FLOOR).reshape(idx.size, n)
            bound = np.where(feasible, bound.max(axis=1), math.inf)
        for j, (k, key) in enumerate(zip(idx, keys)):
            rows = (matrix[j], rhs[j], eq['normal'][j], eq['tangent'][j], eq['axle'][j],
                    eq['centre'][j], eq['point'][j], eq['up'][j], angles[j])
            pose = _Pose(True, centres=pl.centres[k], rows=rows)
            if self.closure == 'symmetry':
                pose.exact = self._closed(x[j, :n], x[j, n:2 * n], x[j, 2 * n:], ok[j], rows)
                pose.bound = pose.exact.peak
                pose.work = x[j, n:2 * n]
            elif math.isfinite(bound[j]):
                pose.bound = float(bound[j])
                pose.work = x[j, n:2 * n]
            cache[key] = pose

    def _closed(self, normal, traction, lateral, ok: bool, rows: tuple) -> _Exact:
        """The symmetry closure's verdict at one pose (N), friction use by the ellipse."""
        n = self.n_wheels
        if not ok:
            try:
                symmetry_closure(self._equilibrium(rows), self._axles.front, self._axles.rear)
                words = 'the batched Newton iteration did not converge'
            except ClosureError as exc:
                words = str(exc)
            return _Exact(math.inf, np.full(n, math.inf), normal, traction, 'solver',
                          f'symmetry closure: {words}')
        if normal.min() <= _N_FLOOR:
            i = int(np.argmin(normal))
            return _Exact(math.inf, np.full(n, math.inf), normal, traction, 'lift_off',
                          f'{self.model.wheels[i].name} would carry {normal[i]:.2f} N: the '
                          'closure puts a wheel off the ground')
        use = np.hypot(traction, lateral / self._lambda) / normal
        return _Exact(float(use.max()), use, normal, traction, *self._limits(use, traction))

    def _exact(self, pose: _Pose, counts: dict) -> _Exact:
        """The pose's exact friction use (the optimiser's required friction), solved once."""
        if pose.exact is not None:
            return pose.exact
        sol = self._optimizer.solve(self._equilibrium(pose.rows))
        counts['exact'] += 1
        n = self.n_wheels
        if sol.status in ('relaxed', 'failed'):
            broken = sol.broken or sol.status
            if 'torque_limit' in broken:
                why = ('torque_limit', f'the motors cannot hold the vehicle ({broken})')
            elif 'equilibrium' in broken:
                why = ('tip_over', 'no distribution of contact forces holds the vehicle (it '
                       'would tip, or a wheel would have to pull)')
            else:
                why = ('solver', f'optimiser {sol.status}: {broken}')
            pose.exact = _Exact(math.inf, np.full(n, math.inf), sol.normal, sol.traction, *why)
        else:
            # the ellipse (eq. (16)) for the forces of the polygon's min-max solution
            normal = np.asarray(sol.normal, dtype=float)
            tangential = np.hypot(sol.traction, np.asarray(sol.lateral) / self._lambda)
            use = np.where(tangential > _N_FLOOR, tangential / np.maximum(normal, _N_FLOOR),
                           0.0)
            use = np.minimum(use, 1e6)
            pose.exact = _Exact(float(use.max()), use, normal, sol.traction,
                                *self._limits(use, sol.traction))
        if pose.work is None:
            pose.work = pose.exact.traction
        return pose.exact

    # -- the plan ----------------------------------------------------------------------------
    def _headings(self, points: np.ndarray, start_heading: float,
                  goal_heading: Optional[float]) -> list:
        """[(offsets, headings)] of ``paths.candidates``, in its order (without its paths)."""
        s = self.settings
        base = nominal_headings(points, start_heading, goal_heading)
        n = base.size - 1
        varied = list(range(1, n)) + ([n] if s.vary_goal else [])
        out = []
        for combo in itertools.product(s.offsets, repeat=len(varied)):
            psi = base.copy()
            psi[varied] += combo
            out.append((tuple(combo), psi))
        return out

    def plan(self, start: Sequence[float], goal: Sequence[float],
             waypoints: Sequence[Sequence[float]] = (), goal_heading: Optional[float] = None,
             start_steering: Optional[float] = None) -> PlanResult:
        """Plan from ``start`` = (x, y, heading) through ``waypoints`` [(x, y), ...] (the
        sub-goals, headings ignored) to ``goal`` = (x, y) or (x, y, heading) (m, rad, world
        frame).

        The start's heading is the path's tangent there: the platform yaw for a vehicle
        without a steered axle, yaw plus steering angle for the articulated vehicle (its front
        axle's direction). (x, y) is the reference point's (module docstring).
        goal_heading: rad (the goal's third value, or this), or None (along the last chord;
        the goal heading is varied only with ``vary_goal``). start_steering: the articulated
        vehicle's steering angle at the start (rad); None: the steady angle of the start
        curvature (the front axle turns freely at rest; ``paths.check_articulated``).

        Returns a ``PlanResult`` (its ``plan`` None when no candidate is feasible). Raises
        PlannerError for malformed input."""
        t_start = time.perf_counter()
        clock = _Clock()
        s = self.settings
        start = np.asarray(start, dtype=float).reshape(-1)
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise PlannerError(f'start must be (x, y, heading), finite, got {start.tolist()}')
        if goal.shape not in ((2,), (3,)) or not np.all(np.isfinite(goal)):
            raise PlannerError(f'goal must be (x, y) or (x, y, heading), finite, got '
                               f'{goal.tolist()}')
        if goal.shape == (3,):
            if goal_heading is not None:
                raise PlannerError('goal has a heading and goal_heading is given: give one')
            goal_heading = float(goal[2])
        way = (np.asarray(waypoints, dtype=float).reshape(-1, 2) if len(waypoints)
               else np.zeros((0, 2)))
        points = np.vstack([start[:2], way, goal[:2]])
        if start_steering is not None and not math.isfinite(float(start_steering)):
            raise PlannerError(f'start_steering must be finite, got {start_steering}')
        t0 = time.perf_counter()
        try:
            heads = self._headings(points, float(start[2]), goal_heading)
            pieces = {}
            for _, psi in heads:
                for i in range(len(points) - 1):
                    pkey = (i, float(psi[i]), float(psi[i + 1]))
                    if pkey not in pieces:
                        pieces[pkey] = HermitePath(points[i:i + 2], psi[i:i + 2])
        except ValueError as exc:
            raise PlannerError(f'no path through the points: {exc}') from None
        clock.add('candidates', t0)
        t0 = time.perf_counter()
        chains, units = [], {}
        for _, psi in heads:
            keys = []
            theta = start_steering
            for i in range(len(points) - 1):
                pkey = (i, float(psi[i]), float(psi[i + 1]))
                ukey = (pkey, theta if self.articulated else None)
                if ukey not in units:
                    units[ukey] = self._unit(pieces[pkey], theta)
                keys.append(ukey)
                theta = units[ukey].theta_end
            chains.append(keys)
        clock.add('steering', t0)
        lengths = [float(sum(pieces[k[0]].length for k in keys)) for keys in chains]
        offsets = [h[0] for h in heads]
        results = [None] * len(heads)
        cache = {}
        counts = dict(placed=0, exact=0, requested=0)

        for ci, keys in enumerate(chains):
            where = 0.0
            for ukey in keys:
                u = units[ukey]
                if u.reason:
                    results[ci] = CandidateResult(
                        index=ci, offsets=offsets[ci], length=lengths[ci], status='rejected',
                        level='steering', reason=u.reason, where=where + u.where,
                        detail=u.detail)
                    break
                where += u.samples.length

        def samples_of(ci: int, fine: bool) -> list:
            """[(pose key, arc length s along the candidate)], path order."""
            out = []
            where = 0.0
            keys = chains[ci]
            for j, ukey in enumerate(keys):
                u = units[ukey]
                n = u.samples.s.size - 1
                last = j == len(keys) - 1
                for i in range(0, n + 1 if last else n, 1 if fine else 2):
                    out.append(((ukey, i), where + float(u.samples.s[i])))
                where += u.samples.length
            return out

        def evaluate(want: list):
            counts['requested'] += len(want)
            missing = list(dict.fromkeys(key for key, _ in want if key not in cache))
            if not missing:
                return
            x = np.array([units[uk].samples.x[i] for uk, i in missing])
            y = np.array([units[uk].samples.y[i] for uk, i in missing])
            yaw = np.array([units[uk].yaw[i] for uk, i in missing])
            steer = np.array([units[uk].steering[i] for uk, i in missing]).reshape(
                len(missing), len(self.steering_joints))
            t1 = time.perf_counter()
            pl = self.placer.place(x, y, yaw, steer)
            clock.add('placement', t1)
            counts['placed'] += len(missing)
            t1 = time.perf_counter()
            for k in np.flatnonzero(~pl.ok):
                cache[missing[k]] = _Pose(False, pl.reason[k], pl.detail[k])
            good = np.flatnonzero(pl.ok)
            if good.size:
                self._solve_batch(pl, good, [missing[k] for k in good], cache)
                if self.closure == 'symmetry':
                    counts['exact'] += int(good.size)
            clock.add('quasi_static', t1)

        def verdict(ci: int, fine: bool) -> CandidateResult:
            want = samples_of(ci, fine)
            level = 'fine' if fine else 'coarse'

            def rejected(reason, where, detail, peak=math.nan):
                return CandidateResult(index=ci, offsets=offsets[ci], length=lengths[ci],
                                       status='rejected', level=level, reason=reason,
                                       where=where, detail=detail, peak_friction_use=peak)

            for key, where in want:
                pose = cache[key]
                if not pose.placed:
                    return rejected(pose.reason, where, pose.detail)
            # the exact peak with few exact solves: in decreasing bound, until none is left
            # that can exceed what was found
            t1 = time.perf_counter()
            at = dict((key, where) for key, where in want)
            peak = -math.inf
            try:
                for key in sorted(at, key=lambda kk: -cache[kk].bound):
                    pose = cache[key]
                    if pose.bound <= peak:
                        break
                    ex = self._exact(pose, counts)
                    if ex.reason:
                        return rejected(ex.reason, at[key], ex.detail,
                                        ex.peak if ex.reason == 'friction' else math.nan)
                    peak = max(peak, ex.peak)
            finally:
                clock.add('quasi_static', t1)
            energy = 0.0
            prev = None
            for key, _ in want:
                pose = cache[key]
                if prev is not None:
                    travel = np.linalg.norm(pose.centres - prev.centres, axis=1)
                    energy += float(np.sum(0.5 * (np.abs(pose.work) + np.abs(prev.work))
                                           * travel))
                prev = pose
            return CandidateResult(index=ci, offsets=offsets[ci], length=lengths[ci],
                                   status='feasible' if fine else 'unrefined', level=level,
                                   peak_friction_use=peak, energy=energy)

        # coarse step: every candidate that passed the steering check
        alive = [ci for ci in range(len(heads)) if results[ci] is None]
        evaluate([w for ci in alive for w in samples_of(ci, False)])
        coarse = {}
        for ci in alive:
            results[ci] = coarse[ci] = verdict(ci, False)
        survivors = [ci for ci in alive if coarse[ci].status == 'unrefined']

        def score(r: CandidateResult) -> tuple:
            tie = (float(np.sum(np.abs(r.offsets))), r.index)      # the nominal path first
            if s.objective == 'distance':
                return (r.length, r.peak_friction_use) + tie
            if s.objective == 'energy':
                return (r.energy, r.length) + tie
            return (r.peak_friction_use + RISK_PER_METRE * r.length,) + tie

        # fine step: every survivor's poses placed and their rows built in one batch (cheap);
        # the exact solves (the optimiser's) only for the candidates that can still win
        evaluate([w for ci in survivors for w in samples_of(ci, True)])
        prune = not s.exhaustive and s.objective != 'energy'
        best = None
        for ci in sorted(survivors, key=lambda c: score(coarse[c])) if prune else survivors:
            if prune and best is not None and score(coarse[ci]) >= score(best):
                break         # sorted: no candidate left can beat the best (exact bounds)
            r = results[ci] = verdict(ci, True)
            if r.status == 'feasible' and (best is None or score(r) < score(best)):
                best = r
        rejected = {}
        for r in results:
            if r.status == 'rejected':
                rejected[r.reason] = rejected.get(r.reason, 0) + 1
        plan = None
        message = ''
        if best is None:
            ranked = sorted(rejected.items(), key=lambda kv: -kv[1])
            why = ', '.join(f'{k} {v}' for k, v in ranked)
            message = (f'no feasible path: all {len(heads)} candidates rejected ({why}); '
                       f'friction use allowed {s.limit:.3f}')
        else:
            t1 = time.perf_counter()
            plan = self._plan_of(best, points, heads[best.index][1],
                                 samples_of(best.index, True), units, cache, counts)
            clock.add('quasi_static', t1)
        times = dict(clock.times)
        times['total'] = time.perf_counter() - t_start
        times['other'] = times['total'] - sum(clock.times.values())
        return PlanResult(plan=plan, candidates=tuple(results), rejected=rejected, times=times,
                          poses=counts, objective=s.objective, limit=s.limit,
                          closure=self.closure, message=message)

    def _plan_of(self, r: CandidateResult, points, headings, want: list, units: dict,
                 cache: dict, counts: dict) -> Plan:
        """The Plan of the chosen candidate: every pose's exact forces (a few more solves for
        the optimiser closure), the energy from the start."""
        rows = []
        for (uk, i), where in want:
            u = units[uk]
            pose = cache[(uk, i)]
            rows.append((where, u.samples.x[i], u.samples.y[i], u.samples.heading[i], u.yaw[i],
                         u.steering[i], pose, self._exact(pose, counts)))
        poses = [row[6] for row in rows]
        energy = np.zeros(len(rows))
        for k in range(1, len(rows)):
            travel = np.linalg.norm(poses[k].centres - poses[k - 1].centres, axis=1)
            energy[k] = energy[k - 1] + float(np.sum(
                0.5 * (np.abs(poses[k].work) + np.abs(poses[k - 1].work)) * travel))

        def col(j):
            return np.array([row[j] for row in rows], dtype=float)

        exact = [row[7] for row in rows]
        traction = np.array([e.traction for e in exact])
        samples = PlanSamples(
            s=col(0), x=col(1), y=col(2), heading=col(3), yaw=col(4),
            steering=np.array([row[5] for row in rows]).reshape(len(rows), -1),
            friction_use=np.array([e.peak for e in exact]),
            wheel_friction_use=np.array([e.use for e in exact]),
            normal=np.array([e.normal for e in exact]), traction=traction,
            torque=self.radius * traction, energy=energy)
        return Plan(index=r.index, offsets=r.offsets, path=HermitePath(points, headings),
                    length=r.length, energy=r.energy, peak_friction_use=r.peak_friction_use,
                    samples=samples)


def plan(model: RoverModel, terrain, start: Sequence[float], goal: Sequence[float],
         waypoints: Sequence[Sequence[float]] = (), settings: Optional[PlannerSettings] = None,
         **overrides) -> PlanResult:
    """One plan (``Planner(model, terrain, settings).plan(start, goal, waypoints)``);
    ``overrides`` replace fields of ``settings`` (default ``PlannerSettings()``), e.g.
    ``objective='distance', friction=0.5``."""
    settings = replace(settings or PlannerSettings(), **overrides)
    return Planner(model, terrain, settings).plan(start, goal, waypoints)
