"""Quasi-static model and torque optimiser, pure (no ROS): closed forms, HiGHS, the plant.

* the fast equilibrium equals the literal virtual-work derivation with point_jacobian;
* the differential is a loop constraint (equal rocker moments, not zero ones);
* on a uniform slope of angle b the least friction is tan(b) whatever the geometry, and equal
  torques need strictly more;
* step-climbing configurations: the OSQP path and an independent LP (scipy's HiGHS, built here
  from the equilibrium rows) give the same optimum within 1e-3;
* infeasible cases publish a finite best effort and say what broke;
* standing still on flat ground, a slope and straddling a step, the predicted normal forces match
  pybullet's contact forces within 10% of the weight.
"""

import copy
import math

import numpy as np
import pytest
from scipy.optimize import linprog
import yaml

from rover_control.contact import ground_law
from rover_control.contact.base import friction_gauge, inscribed_polygon
from rover_control.model.description import rover_from_dict
from rover_control.model.resources import vehicle_path
from rover_control.optimization.quasi_static import (load_per_unit_mass, QuasiStaticError,
                                                     QuasiStaticModel, up_from_quaternion)
from rover_control.optimization.torque_optimizer import (OBJECTIVES, OptimizerError,
                                                         OptimizerSettings, TorqueFeedforward,
                                                         TorqueOptimizer)
from rover_sim.plant import GRAVITY, PlantConfig, RoverPlant
from rover_sim.terrain import Terrain

QUIET = dict(gyro_noise=0.0, gyro_bias=0.0, accel_noise=0.0, accel_bias=0.0,
             orientation_noise=0.0, joint_position_noise=0.0, joint_velocity_noise=0.0)


# --------------------------------------------------------------------------------------------
# Rovers of several geometries, configurations
# --------------------------------------------------------------------------------------------

def _variant(scale_x: float, scale_z: float, body_mass: float, com_x: float):
    """The six-wheel rover with its suspension stretched and its body re-massed."""
    with open(vehicle_path('rocker_bogie_6w'), encoding='utf-8') as f:
        cfg = copy.deepcopy(yaml.safe_load(f))
    for link in cfg['links']:
        joint = link.get('joint')
        if joint and joint['kind'] in ('passive', 'steering', 'wheel'):
            x, y, z = joint['xyz']
            joint['xyz'] = [x * scale_x, y, z * scale_z]
        if link['name'] == 'base_link':
            link['mass'] = body_mass
            for shape in link['shapes']:
                box = shape['box']
                box['xyz'] = [box['xyz'][0] + com_x, box['xyz'][1], box['xyz'][2]]
    return rover_from_dict(cfg, source='variant')


@pytest.fixture(scope='module')
def geometries(model):
    return [QuasiStaticModel(model), QuasiStaticModel(_variant(1.3, 0.8, 10.0, 0.03)),
            QuasiStaticModel(_variant(0.8, 1.2, 5.0, -0.02))]


def suspension(rng, model, rocker=0.15, bogie=0.25):
    """Random passive angles respecting the differential (q_left_rocker = -q_right_rocker)."""
    r = rng.uniform(-rocker, rocker)
    return {'left_rocker_joint': r, 'right_rocker_joint': -r,
            'left_bogie_joint': rng.uniform(-bogie, bogie),
            'right_bogie_joint': rng.uniform(-bogie, bogie)}


def pitched_up(pitch: float, roll: float = 0.0) -> np.ndarray:
    """World up in the body frame for a body pitched nose-up by ``pitch`` then rolled
    left-side-up by ``roll`` (rad): R = Rx(roll) Ry(-pitch), up = R^T e_z."""
    cp, sp = math.cos(-pitch), math.sin(-pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return (ry @ rx).T @ np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------

def test_fast_equilibrium_equals_virtual_work_with_point_jacobian(qs, model):
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = suspension(rng, model)
        q.update({n: rng.uniform(-0.5, 0.5) for n in model.joints_of_kind('steering')})
        rho = rng.uniform(-0.6, 0.6, 6)
        up = pitched_up(rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2))
        load = -GRAVITY * up + rng.normal(0.0, 1.0, 3)
        fast = qs.equilibrium(q, rho, up, load)
        ref = qs.equilibrium_by_point_jacobian(q, rho, up, load)
        assert fast.rows == ref.rows
        assert np.allclose(fast.matrix, ref.matrix, atol=1e-12)
        assert np.allclose(fast.rhs, ref.rhs, atol=1e-10)
        assert np.all(fast.matrix[~fast.pattern] == 0.0)      # the fixed sparsity holds


def test_fast_equilibrium_with_rotated_joint_frames_and_the_pose_cache(model):
    """Joint origins with non-zero rpy (a tilted bogie pivot, a canted steering fork, a
    cambered middle wheel) exercise every rotation of the forward-kinematics walk and of the
    batched leaf joints; the one-entry pose cache must never serve stale angles."""
    with open(vehicle_path('rocker_bogie_6w'), encoding='utf-8') as f:
        cfg = copy.deepcopy(yaml.safe_load(f))
    tilt = {'left_bogie_joint': [0.05, -0.1, 0.08], 'front_left_steering_joint': [0.0, 0.12, 0.0],
            'middle_left_wheel_joint': [0.07, 0.0, 0.0]}
    for link in cfg['links']:
        joint = link.get('joint', {})
        if joint.get('name') in tilt:
            joint['rpy'] = tilt[joint['name']]
    tilted = QuasiStaticModel(rover_from_dict(cfg, source='tilted'))
    rng = np.random.default_rng(4)
    for _ in range(4):
        q = suspension(rng, model)
        q.update({n: rng.uniform(-0.5, 0.5) for n in model.joints_of_kind('steering')})
        rho = rng.uniform(-0.5, 0.5, 6)
        up = pitched_up(rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2))
        plane = tilted.body_plane_contact_angles(q, up)         # fills the pose cache with q
        fast = tilted.equilibrium(q, rho, up)
        ref = tilted.equilibrium_by_point_jacobian(q, rho, up)
        assert np.allclose(fast.matrix, ref.matrix, atol=1e-12)
        assert np.allclose(fast.rhs, ref.rhs, atol=1e-10)
        # the fallback angles are those of the body plane in each wheel plane (closed form)
        f = ref.frames
        inplane_up = np.cross(f.heading, f.axle)
        assert np.allclose(plane, np.arctan2(-f.heading[:, 2], inplane_up[:, 2]))
        # same angles again: the same rows; other angles: other rows (no stale cache)
        assert np.array_equal(tilted.equilibrium(dict(q), rho, up).matrix, fast.matrix)
        moved = dict(q, left_bogie_joint=q['left_bogie_joint'] + 0.1)
        assert np.allclose(tilted.equilibrium(moved, rho, up).matrix,
                           tilted.equilibrium_by_point_jacobian(moved, rho, up).matrix,
                           atol=1e-12)


def test_rows_are_the_wrench_and_one_per_passive_freedom(qs):
    # 6 wrench rows + 3 passive freedoms: the two rockers are ONE freedom (the differential)
    assert qs.rows == ('force_x', 'force_y', 'force_z', 'moment_x', 'moment_y', 'moment_z',
                       'right_rocker_joint (gear)', 'left_bogie_joint', 'right_bogie_joint')


def test_contact_frame_follows_the_plant_convention(qs):
    # 20 degrees of ground rising ahead, body level: normal tilted back, tangent up the slope
    b = math.radians(20.0)
    f = qs.contact_frames({}, np.full(6, b), (0.0, 0.0, 1.0))
    assert np.allclose(f.normal, [-math.sin(b), 0.0, math.cos(b)])
    assert np.allclose(f.tangent, [math.cos(b), 0.0, math.sin(b)])
    assert np.allclose(f.point, f.centre - 0.06 * f.normal)


def test_up_and_load_from_the_imu():
    # a body pitched nose up by 0.3 rad (REP 103 pitch -0.3): quaternion about y by -0.3
    q = [0.0, math.sin(-0.15), 0.0, math.cos(-0.15)]
    up = up_from_quaternion(q)
    assert np.allclose(up, [math.sin(0.3), 0.0, math.cos(0.3)])
    at_rest = GRAVITY * up                    # the specific force of a rover at rest
    assert np.allclose(load_per_unit_mass(up, at_rest), -GRAVITY * up)
    accelerating = at_rest + np.array([2.0, 0.0, 0.0])
    assert np.allclose(load_per_unit_mass(up, accelerating), -GRAVITY * up - [2.0, 0.0, 0.0])
    assert np.allclose(load_per_unit_mass(up, accelerating, 0.0), -GRAVITY * up)


def test_differential_carries_equal_rocker_moments(qs, model):
    """Braking hard pitches the body forward: with the gear the two rocker joints each carry
    half of that moment (Q_left = Q_right != 0); two free rockers would need both zero."""
    up = np.array([0.0, 0.0, 1.0])
    load = -GRAVITY * up - np.array([-3.0, 0.0, 0.0])            # a = -3 m/s^2 along x
    eq = qs.equilibrium({}, np.zeros(6), up, load)
    opt = TorqueOptimizer(qs, OptimizerSettings(objective='min_power'))
    sol = opt.solve(eq)
    assert sol.status == 'optimal'
    # generalised forces on each rocker joint, written out with point_jacobian
    movable = list(model.movable_joints)
    poses = model.link_poses({})
    q_gen = np.zeros(len(movable))
    f = eq.frames
    for i, wheel in enumerate(model.wheels):
        force = sol.normal[i] * f.normal[i] + sol.traction[i] * f.tangent[i] \
            + sol.lateral[i] * f.axle[i]
        local = (np.linalg.inv(poses[wheel.link]) @ np.append(f.point[i], 1.0))[:3]
        q_gen += model.point_jacobian(wheel.link, local, {}).T @ force
    for name, link in model.links.items():
        q_gen += link.inertial.mass * model.point_jacobian(name, link.inertial.com, {}).T @ load
    left, right = (q_gen[movable.index(n)] for n in ('left_rocker_joint', 'right_rocker_joint'))
    assert left == pytest.approx(right, abs=1e-6)
    assert abs(left) > 0.5                                      # N m: really loaded
    for bogie in ('left_bogie_joint', 'right_bogie_joint'):
        assert q_gen[movable.index(bogie)] == pytest.approx(0.0, abs=1e-6)


def test_model_rejects_bad_input(qs):
    with pytest.raises(QuasiStaticError, match='6 finite contact angles'):
        qs.equilibrium({}, np.zeros(5))
    with pytest.raises(QuasiStaticError, match='finite'):
        qs.equilibrium({}, [0.0, 0.0, math.nan, 0.0, 0.0, 0.0])
    with pytest.raises(QuasiStaticError, match='up'):
        qs.equilibrium({}, np.zeros(6), up=(0.0, 0.0, 0.0))
    with pytest.raises(QuasiStaticError, match='quaternion'):
        up_from_quaternion([0.0, 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------------------------

def test_friction_polygon_is_exact_on_the_axes_and_inscribed():
    for k in (4, 8, 16):
        poly = inscribed_polygon(k, 1.0)
        assert friction_gauge(poly, [1.0], [0.3], [0.0])[0] == pytest.approx(0.3)
        assert friction_gauge(poly, [1.0], [0.0], [-0.3])[0] == pytest.approx(0.3)
        diag = friction_gauge(poly, [1.0], [0.3 * math.cos(0.4)], [0.3 * math.sin(0.4)])[0]
        assert 0.3 - 1e-12 <= diag <= 0.3 / math.cos(math.pi / k) + 1e-12
    ellipse = inscribed_polygon(8, 0.5)       # lateral friction half the longitudinal
    assert friction_gauge(ellipse, [1.0], [0.0], [0.2])[0] == pytest.approx(0.4)


def vertical_forces(eq):
    """Contact forces all vertical (along up), solved from the equilibrium: 6 unknown
    magnitudes v for the 6 non-trivial rows (Fz, Mx, My and the passive rows). Returns
    (v, residual); v >= 0 with no residual means a distribution using exactly tan(b) exists."""
    f = eq.frames
    cols = np.vstack([f.normal @ eq.up, f.tangent @ eq.up, f.axle @ eq.up])   # (3, n)
    a = np.hstack([eq.matrix[:, k * 6:(k + 1) * 6] * cols[k] for k in range(3)])
    a = a.reshape(eq.matrix.shape[0], 3, 6).sum(axis=1)
    v = np.linalg.lstsq(a, eq.rhs, rcond=None)[0]
    return v, float(np.max(np.abs(a @ v - eq.rhs)))


@pytest.mark.parametrize('slope_deg', [5.0, 17.0, 30.0])
def test_uniform_slope_needs_tan_b_whatever_the_geometry(geometries, slope_deg):
    """All normals parallel: sum |tangential| >= W sin b and sum N = W cos b, so no
    distribution uses less than tan(b); vertical contact forces use exactly tan(b) on every
    wheel, so s* = tan(b) whenever that vertical distribution has N >= 0 (else the rover is
    near tipping and needs more)."""
    b = math.radians(slope_deg)
    rng = np.random.default_rng(int(slope_deg))
    standing = 0
    for qs in geometries:
        opt = TorqueOptimizer(qs, OptimizerSettings(objective='min_friction_ratio'))
        for _ in range(3):
            q = suspension(rng, qs.model)
            pitch = b + rng.uniform(-0.1, 0.1)     # the body need not lie along the slope
            eq = qs.equilibrium(q, np.full(6, b), pitched_up(pitch))
            sol = opt.solve(eq)
            assert sol.status == 'optimal'
            assert sol.residual < 1e-3 * eq.weight
            v, residual = vertical_forces(eq)
            assert residual < 1e-9 * eq.weight
            if np.all(v > 0.0):
                standing += 1
                assert sol.required_friction == pytest.approx(math.tan(b), abs=1e-3)
                assert sol.friction_of_solution == pytest.approx(math.tan(b), abs=1e-3)
            else:
                assert sol.required_friction > math.tan(b) - 1e-3
            equal = opt.evaluate(eq, pattern=np.ones(6))
            if equal.status == 'optimal':
                # equal to the solver's accuracy: eps_abs on forces / W, times r W for torques
                solver_torque = OptimizerSettings().eps_abs * eq.weight * qs.radius
                assert np.allclose(equal.torques, equal.torques[0], atol=solver_torque)
            assert equal.required_friction > sol.required_friction + 1e-3
    assert standing >= 6          # most sampled geometries really test the closed form


def test_cross_slope_needs_tan_b_from_lateral_forces(geometries):
    b = math.radians(15.0)
    rng = np.random.default_rng(7)
    for qs in geometries:
        opt = TorqueOptimizer(qs, OptimizerSettings(objective='min_friction_ratio'))
        eq = qs.equilibrium(suspension(rng, qs.model), np.zeros(6), pitched_up(0.0, b))
        sol = opt.solve(eq)
        assert sol.required_friction == pytest.approx(math.tan(b), abs=1e-3)
        assert np.all(np.abs(sol.torques) < 1e-3)          # nothing to climb


def test_diagonal_slope_is_bounded_by_the_polygon(qs):
    # ground = the body's own plane, tilted 0.25 rad in pitch and 0.2 in roll: the inscribed
    # octagon needs between tan(beta) and tan(beta) / cos(pi / 8)
    up = pitched_up(0.25, 0.2)
    beta = math.acos(up[2])
    rho = qs.body_plane_contact_angles({}, up)
    eq = qs.equilibrium({}, rho, up)
    sol = TorqueOptimizer(qs).solve(eq)
    assert math.tan(beta) - 1e-3 <= sol.required_friction
    assert sol.required_friction <= math.tan(beta) / math.cos(math.pi / 8) + 1e-3


def test_min_power_equals_the_least_squares_closed_form(qs):
    """With no inequality active, min sum T^2 + sum L^2 subject to the equilibrium is an
    equality-constrained least-squares problem: solve its KKT system directly."""
    up = pitched_up(math.radians(12.0))
    eq = qs.equilibrium({}, np.full(6, math.radians(12.0)), up)
    sol = TorqueOptimizer(qs, OptimizerSettings(objective='min_power')).solve(eq)
    a, b = eq.matrix, eq.rhs
    h = np.diag(np.concatenate([np.zeros(6), np.ones(12)]))
    kkt = np.block([[h, a.T], [a, np.zeros((9, 9))]])
    x = np.linalg.lstsq(kkt, np.concatenate([np.zeros(18), b]), rcond=None)[0][:18]
    assert np.all(x[:6] > 0.0)                                  # no inequality active
    assert np.allclose(sol.traction, x[6:12], atol=1e-3 * eq.weight)
    assert np.allclose(sol.normal, x[:6], atol=1e-3 * eq.weight)
    assert np.allclose(sol.torques, 0.06 * x[6:12], atol=1e-3)


# --------------------------------------------------------------------------------------------
# Against an independent LP: scipy's HiGHS
# --------------------------------------------------------------------------------------------

def highs_programme(eq, mu, facets=8, lateral=1.0, torque=3.0):
    """min sum|T| + lateral sum|L| s.t. equilibrium, N >= 0, polygon friction at mu, torque
    limits; variables [N, T, L, u >= |T|, v >= |L|] in N. Returns linprog's arguments."""
    n = eq.n_wheels
    poly = inscribed_polygon(facets, 1.0)
    a_eq = np.hstack([eq.matrix, np.zeros((eq.matrix.shape[0], 2 * n))])
    rows = []
    for i in range(n):
        for e in poly:
            r = np.zeros(5 * n)
            r[[i, n + i, 2 * n + i]] = (-mu, e[0], e[1])
            rows.append(r)
    for i in range(n):
        for var, aux in ((n + i, 3 * n + i), (2 * n + i, 4 * n + i)):
            for sign in (1.0, -1.0):
                r = np.zeros(5 * n)
                r[var], r[aux] = sign, -1.0
                rows.append(r)
    t_max = torque / eq.wheel_radius
    bounds = ([(0, None)] * n + [(-t_max, t_max)] * n + [(None, None)] * n
              + [(0, None)] * (2 * n))
    c = np.concatenate([np.zeros(3 * n), np.ones(n), lateral * np.ones(n)])
    return dict(c=c, A_ub=np.array(rows), b_ub=np.zeros(len(rows)), A_eq=a_eq, b_eq=eq.rhs,
                bounds=bounds, method='highs')


def highs_required_friction(eq, hi=3.0, tol=1e-6):
    """Least friction by bisection on HiGHS feasibility (an algorithm unlike Dinkelbach)."""
    lo = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        prog = highs_programme(eq, mid)
        prog['c'] = np.zeros_like(prog['c'])
        if linprog(**prog).status == 0:
            hi = mid
        else:
            lo = mid
    return hi


# (front, middle, rear) contact angles (deg) left and right, bogie angles (rad), rocker (rad),
# body pitch (rad, nose up): the rover meeting a step with each pair of wheels in turn.
STEP_CASES = [
    ((45, 0, 0), (45, 0, 0), (-0.10, -0.10), 0.00, 0.03),
    ((70, 0, 0), (70, 0, 0), (-0.20, -0.20), 0.02, 0.06),
    ((80, 0, 0), (0, 0, 0), (-0.25, 0.00), 0.05, 0.04),
    ((0, 0, 0), (0, 0, 0), (-0.30, -0.30), 0.00, 0.10),
    ((0, 60, 0), (0, 60, 0), (0.15, 0.15), -0.05, 0.12),
    ((0, 75, 0), (0, 30, 0), (0.25, 0.10), -0.08, 0.10),
    ((0, 0, 65), (0, 0, 65), (0.00, 0.00), 0.12, 0.08),
    ((10, 5, 50), (0, 0, 0), (0.05, -0.02), 0.10, 0.05),
]


@pytest.mark.parametrize('case', STEP_CASES)
def test_step_configurations_match_highs(qs, case):
    left, right, (bogie_l, bogie_r), rocker, pitch = case
    q = {'left_rocker_joint': rocker, 'right_rocker_joint': -rocker,
         'left_bogie_joint': bogie_l, 'right_bogie_joint': bogie_r}
    rho = np.radians(list(left) + list(right))
    eq = qs.equilibrium(q, rho, pitched_up(pitch))
    w = eq.weight
    opt = TorqueOptimizer(qs, OptimizerSettings(objective='min_friction_ratio', friction=2.0))
    ratio = opt.solve(eq)
    reference = highs_required_friction(eq)
    assert ratio.status == 'optimal'
    assert ratio.required_friction == pytest.approx(reference, abs=1e-3)
    mu = max(1.2 * reference, 0.3)
    lp = opt.solve(eq, settings=OptimizerSettings(objective='min_traction_sum', friction=mu))
    ref = linprog(**highs_programme(eq, mu))
    assert ref.status == 0 and lp.status == 'optimal'
    value = np.abs(lp.traction).sum() + np.abs(lp.lateral).sum()
    assert value / w == pytest.approx(ref.fun / w, abs=1e-3)
    assert lp.friction_of_solution <= mu + 1e-3
    assert lp.residual < 1e-3 * w


def test_a_jump_between_configurations_does_not_derail_the_warm_start(qs):
    """Warm-started from a level configuration, a steep, rolled one (s* ~ 0.58) used to make
    the first Dinkelbach LP pile force on a barely loaded wheel: the next s was ~84, P(84)
    stalled ADMM, and s* = 84 was published (and poisoned the following cycles). Now every
    s* of a jumping sequence agrees with HiGHS and with a fresh optimiser."""
    def config(rocker, bogie_l, bogie_r, rho_deg, up):
        q = {'left_rocker_joint': rocker, 'right_rocker_joint': -rocker,
             'left_bogie_joint': bogie_l, 'right_bogie_joint': bogie_r}
        return qs.equilibrium(q, np.radians(rho_deg), up)
    level = config(0.1157, -0.0121, -0.2251, [-14.6, -5.4, 8.0, 23.7, 17.2, -19.5],
                   [-0.0013, -0.0113, 0.9999])
    steep = config(0.0369, -0.2414, 0.1016, [51.4, 46.1, 41.4, 5.4, 50.8, 6.8],
                   [0.4041, 0.1678, 0.8992])
    reference = {id(level): highs_required_friction(level),
                 id(steep): highs_required_friction(steep)}
    assert reference[id(steep)] == pytest.approx(0.5813, abs=1e-3)
    opt = TorqueOptimizer(qs, OptimizerSettings(friction=2.0))
    for eq in (level, steep, level, steep, steep):
        sol = opt.solve(eq)
        fresh = TorqueOptimizer(qs, OptimizerSettings(friction=2.0)).solve(eq)
        assert sol.status == 'optimal' and 'maximum' not in sol.solver_status
        assert sol.required_friction == pytest.approx(reference[id(eq)], abs=1e-3)
        assert sol.required_friction == pytest.approx(fresh.required_friction, abs=1e-3)


# --------------------------------------------------------------------------------------------
# Infeasible problems, settings, solver use
# --------------------------------------------------------------------------------------------

def test_too_little_friction_gives_the_least_slipping_best_effort(qs):
    b = math.radians(20.0)
    eq = qs.equilibrium({}, np.full(6, b), pitched_up(b))
    for objective in OBJECTIVES:
        sol = TorqueOptimizer(qs, OptimizerSettings(objective=objective, friction=0.2)).solve(eq)
        assert sol.status == 'friction_limited' and sol.broken == 'friction'
        assert sol.required_friction == pytest.approx(math.tan(b), abs=1e-3)
        assert np.all(np.isfinite(sol.torques)) and sol.residual < 1e-3 * eq.weight
        assert 'friction:' in sol.active


def test_motor_limits_too_low_give_a_relaxed_best_effort(qs):
    b = math.radians(20.0)
    eq = qs.equilibrium({}, np.full(6, b), pitched_up(b))
    opt = TorqueOptimizer(qs, OptimizerSettings(torque_min=-0.2, torque_max=0.2))
    sol = opt.solve(eq)
    assert sol.status == 'relaxed'
    assert 'torque_limit:' in sol.broken
    assert np.all(np.abs(sol.torques) <= 0.2 + 1e-9)
    assert np.all(np.isfinite([sol.required_friction, *sol.normal, *sol.traction]))
    # the same optimiser recovers at once when the limits are back
    sol = opt.solve(eq, settings=OptimizerSettings())
    assert sol.status == 'optimal'
    assert sol.required_friction == pytest.approx(math.tan(b), abs=1e-3)


def test_a_rover_past_tipping_is_reported_not_nan(qs):
    b = math.radians(65.0)
    eq = qs.equilibrium({}, np.full(6, b), pitched_up(b))
    sol = TorqueOptimizer(qs).solve(eq)
    assert sol.status in ('relaxed', 'friction_limited')
    assert sol.broken
    for v in (sol.torques, sol.normal, sol.traction, sol.lateral, sol.friction_used):
        assert np.all(np.isfinite(v))


def test_a_wheel_off_the_ground_carries_nothing(qs):
    b = math.radians(10.0)
    eq = qs.equilibrium({'left_bogie_joint': -0.2}, np.full(6, b), pitched_up(b))
    contact = [False, True, True, True, True, True]
    for objective in OBJECTIVES:
        opt = TorqueOptimizer(qs, OptimizerSettings(objective=objective, friction=2.0))
        sol = opt.solve(eq, in_contact=contact)
        assert sol.normal[0] == 0.0
        assert abs(sol.traction[0]) < 1e-9 and abs(sol.lateral[0]) < 1e-9
        assert sol.torques[0] == pytest.approx(0.0, abs=1e-9)
        if sol.status != 'relaxed':
            assert sol.residual < 1e-3 * eq.weight
            assert sol.normal[1:].sum() > 0.9 * eq.weight * math.cos(b)


def test_feedforward_facade_from_sensor_inputs(model):
    ff = TorqueFeedforward(model)
    pitch = math.radians(12.0)
    quat = [0.0, math.sin(-pitch / 2), 0.0, math.cos(pitch / 2)]
    at_rest = [GRAVITY * math.sin(pitch), 0.0, GRAVITY * math.cos(pitch)]
    sol = ff({}, None, quat, at_rest)
    assert sol.required_friction == pytest.approx(math.tan(pitch), abs=1e-3)
    assert sol.torques.sum() / model.wheel_radius == pytest.approx(
        model.total_mass * GRAVITY * math.sin(pitch), rel=1e-3)


def test_settings_are_validated(qs):
    for bad in (dict(objective='fastest'), dict(friction_facets=6), dict(friction=-1.0),
                dict(torque_min=1.0, torque_max=0.5), dict(torque_max=5.0),
                dict(eps_abs=0.5)):
        with pytest.raises(OptimizerError):
            TorqueOptimizer(qs, OptimizerSettings(**bad))
    opt = TorqueOptimizer(qs)
    with pytest.raises(OptimizerError, match='in_contact'):
        opt.solve(qs.equilibrium({}, np.zeros(6)), in_contact=[True] * 5)
    with pytest.raises(OptimizerError, match='exactly one'):
        opt.evaluate(qs.equilibrium({}, np.zeros(6)))


def test_solvers_are_set_up_once_and_keep_their_sparsity(qs, model):
    opt = TorqueOptimizer(qs)
    solvers = [opt._ratio.solver, opt._qp.solver, opt._lp.solver]
    nnz = [opt._ratio.data.size, opt._qp.data.size, opt._lp.data.size]
    rng = np.random.default_rng(3)
    for objective in OBJECTIVES:
        for _ in range(3):
            eq = qs.equilibrium(suspension(rng, model), rng.uniform(-0.3, 0.3, 6),
                                pitched_up(rng.uniform(-0.2, 0.2)))
            sol = opt.solve(eq, settings=OptimizerSettings(objective=objective))
            assert sol.status == 'optimal' and sol.solves >= 1
    assert [opt._ratio.solver, opt._qp.solver, opt._lp.solver] == solvers
    assert [opt._ratio.data.size, opt._qp.data.size, opt._lp.data.size] == nnz


# --------------------------------------------------------------------------------------------
# Against the plant
# --------------------------------------------------------------------------------------------

def stand(model, course: str, start_x: float, seconds: float) -> tuple:
    """(contacts, noise-free IMU, joint angles) of ``model`` braked on ``course`` at
    ``start_x`` after ``seconds`` in the plant; every wheel must be on the ground."""
    with RoverPlant(model, Terrain(course), PlantConfig(**QUIET, start_x=start_x)) as plant:
        plant.hold()
        plant.advance(seconds)
        truth = plant.contacts()
        imu = plant.imu(noisy=False)
        q = plant.joint_positions()
    assert truth.in_contact.all()
    return truth, imu, q


def check_loads_match(model, qs, truth, imu, q):
    """Every objective's normal forces at the plant's state within 10% of the weight of the
    plant's, and their sum within 2%."""
    up = up_from_quaternion(imu.orientation)
    eq = qs.equilibrium(q, truth.angle, up, load_per_unit_mass(up, imu.linear_acceleration))
    weight = model.total_mass * GRAVITY
    opt = TorqueOptimizer(qs)
    for objective in OBJECTIVES:
        sol = opt.solve(eq, settings=OptimizerSettings(objective=objective))
        assert sol.status == 'optimal'
        assert np.max(np.abs(sol.normal - truth.normal_force)) < 0.1 * weight, objective
        assert sol.normal.sum() == pytest.approx(truth.normal_force.sum(), rel=0.02)


@pytest.mark.parametrize('course,start_x', [
    ('flat:30', 0.0),
    ('slope:20:6', 3.0),
    ('flat:0.2,step:0.06,flat:3', 0.05),        # front wheels up on the step
])
def test_predicted_normal_forces_match_pybullet(model, qs, course, start_x):
    truth, imu, q = stand(model, course, start_x, 1.0)
    if 'step' in course:      # really straddling: the front bogie ends are up
        assert q['left_bogie_joint'] < -0.1 and q['right_bogie_joint'] < -0.1
    check_loads_match(model, qs, truth, imu, q)


def test_on_soil_the_laws_friction_limit_replaces_the_estimate(qs, model):
    """ground = a soil preset: mu and lambda of the friction ellipse are the law's (its peak
    traction ratio and lateral ratio), whatever the friction parameter says; a slope steeper
    than the soil's peak traction is then friction-limited."""
    law = ground_law('lete_sand', model.wheel_radius, model.wheel_width,
                     model.total_mass * GRAVITY / 6)
    mu, ratio = law.friction_limit()
    opt = TorqueOptimizer(qs, OptimizerSettings(friction=0.8), law)
    assert (opt.settings.friction, opt.settings.lateral_friction_ratio) == (
        pytest.approx(mu), pytest.approx(ratio))
    opt.update_settings(OptimizerSettings(friction=2.0))
    assert opt.settings.friction == pytest.approx(mu)
    gentle, steep = math.atan(0.5 * mu), math.atan(2.0 * mu)
    assert opt.solve(qs.equilibrium({}, np.full(6, gentle), pitched_up(gentle))).status == \
        'optimal'
    sol = opt.solve(qs.equilibrium({}, np.full(6, steep), pitched_up(steep)))
    assert sol.status == 'friction_limited'
    assert sol.required_friction == pytest.approx(2.0 * mu, rel=1e-2)
