"""Seed 001's planner core (rover_control.planning.placement, rover_control.planning.planner):
the static placement against the articulated vehicle's own 3D model and closed forms, the
batched equilibrium rows, symmetry closure and least-tangential distribution against the
quasi-static model and the closure they batch, the six-wheel rover's steering against the
inverse kinematics, and the plans: the straight line on flat ground, a ridge that breaks the
friction limit head-on avoided by a side path, no plan when nothing is feasible, the least-risk
choice, for articulated_4w and rocker_bogie_6w. Pure (no plant, no rclpy)."""

import math

import numpy as np
import pytest

from rover_control.control.kinematics import RoverKinematics
from rover_control.model.bspline_terrain import load_terrain
from rover_control.model.description import load_rover
from rover_control.optimization.symmetry import symmetry_closure, symmetry_closure_batch
from rover_control.planning.paths import candidates
from rover_control.planning.placement import PlacementError, Placer
from rover_control.planning.planner import (least_tangential, Planner, PlannerError,
                                            PlannerSettings)
from rover_control.vehicles.articulated_3d import (Articulated3D, PlaneSurface, SplineSurface,
                                                   Surface)

VEHICLES = ('articulated_4w', 'rocker_bogie_6w')
START = (0.0, 0.0, 0.0)                          # m, m, rad: x, y, path heading
RIDGE_GOAL = (10.0, 0.0)
RIDGE_WAYPOINTS = [(2.5, 0.0), (7.5, 0.0)]
MU = 0.3                                         # friction of the ridge scenarios
FAST = dict(offset_count=5, eval_step=0.25)      # -40, -20, 0, 20, 40 deg: 25 candidates


class Ridge(Surface):
    """z = h exp(-((x - xc) / wx)^2) s(y), a Gaussian ridge across the x axis (m), of finite
    length s(y) = exp(-(y / wy)^4) (its crest level within |y| < 0.2 m, gone beyond 0.6 m)
    or, ``full``, s = 1 (across the whole width). Exact derivatives."""

    def __init__(self, h=0.3, xc=5.0, wx=0.5, wy=0.35, full=False):
        self.h, self.xc, self.wx, self.wy, self.full = h, xc, wx, wy, full
        self.name = 'ridge'

    def derivatives(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        u = (x - self.xc) / self.wx
        f = np.exp(-u * u)
        fx = -2.0 * u / self.wx * f
        fxx = (4.0 * u * u - 2.0) / self.wx ** 2 * f
        if self.full:
            g, gy, gyy = np.ones_like(y), np.zeros_like(y), np.zeros_like(y)
        else:
            v = y / self.wy
            g = np.exp(-v ** 4)
            gy = -4.0 * v ** 3 / self.wy * g
            gyy = (16.0 * v ** 6 - 12.0 * v ** 2) / self.wy ** 2 * g
        h = self.h
        return np.array([h * f * g, h * fx * g, h * f * gy, h * fxx * g, h * fx * gy,
                         h * f * gyy])


class Twist(Surface):
    """z = k x y: a twisted ground (the slope across changes along x)."""

    def __init__(self, k):
        self.k = k
        self.name = 'twist'

    def derivatives(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        z = np.zeros_like(x)
        return np.array([self.k * x * y, self.k * y, self.k * x, z, z + self.k, z])


def saddle_surface():
    return SplineSurface(load_terrain('saddle'), x_start=1.0, level=0.0,
                         extent=(-3.0, 8.0, -1.5, 1.5))


@pytest.fixture(scope='module')
def models():
    return {name: load_rover(name) for name in VEHICLES}


def ridge_plan(model, surface=None, **settings):
    settings = {**FAST, 'friction': MU, **settings}
    planner = Planner(model, surface or Ridge(), PlannerSettings(**settings))
    return planner.plan(START, RIDGE_GOAL, RIDGE_WAYPOINTS)


# -- placement ----------------------------------------------------------------------------------

def test_placement_matches_the_articulated_vehicles_3d_model(models):
    model = models['articulated_4w']
    surface = saddle_surface()
    m3 = Articulated3D(model, surface)
    rng = np.random.default_rng(5)
    n = 12
    x, y = rng.uniform(1.3, 3.7, n), rng.uniform(-0.8, 0.8, n)
    yaw, theta = rng.uniform(-1.0, 1.0, n), rng.uniform(-0.5, 0.5, n)
    base = Placer(model, surface, reference='base').place(x, y, yaw, theta[:, None])
    front = Placer(model, surface).place(x, y, yaw, theta[:, None])      # the front point
    assert base.ok.all() and front.ok.all()
    for k in range(n):
        p = m3.placement(x[k], y[k], yaw[k], theta[k])
        got = (base.position[k, 2], base.rpy[k, 0], base.rpy[k, 1],
               base.joints['front_roll_joint'][k])
        assert got == pytest.approx((p.z, p.roll, p.pitch, p.gamma), abs=1e-8)
        q = m3.place_front_point((x[k], y[k]), yaw[k], theta[k])
        assert front.position[k] == pytest.approx((q.x, q.y, q.z), abs=1e-8)
        assert front.rpy[k, :2] == pytest.approx((q.roll, q.pitch), abs=1e-8)
    assert base.iterations.max() <= 6          # Newton with the exact Jacobian


def test_placement_of_the_six_wheel_rover_keeps_the_differential_and_every_wheel_down(models):
    model = models['rocker_bogie_6w']
    flat = Placer(model, PlaneSurface()).place([0.0], [0.0], [0.3], np.zeros((1, 4)))
    assert flat.ok[0] and flat.position[0] == pytest.approx((0.0, 0.0, 0.20), abs=1e-9)
    assert all(abs(v[0]) < 1e-9 for v in flat.joints.values())
    slope = PlaneSurface(slope_x=math.tan(0.2))
    p = Placer(model, slope).place([1.0], [0.0], [0.0], np.zeros((1, 4)))
    assert p.rpy[0, :2] == pytest.approx((0.0, -0.2), abs=1e-9)    # nose up: pitch < 0
    assert abs(p.joints['left_rocker_joint'][0]) < 1e-9
    rng = np.random.default_rng(2)
    n = 30
    p = Placer(model, saddle_surface()).place(rng.uniform(1.3, 3.7, n),
                                              rng.uniform(-0.8, 0.8, n),
                                              rng.uniform(-1.0, 1.0, n),
                                              rng.uniform(-0.3, 0.3, (n, 4)))
    assert p.ok.all() and p.iterations.max() <= 6
    assert p.joints['left_rocker_joint'] == pytest.approx(-p.joints['right_rocker_joint'],
                                                          abs=1e-12)
    assert np.ptp(p.joints['left_bogie_joint']) > 0.02       # the suspension does move
    # every centre at r from its contact point, along the surface normal there
    r = model.wheel_radius
    gap = p.centres - p.points
    assert np.linalg.norm(gap, axis=2) == pytest.approx(np.full((n, 6), r), abs=1e-8)
    assert np.abs(np.cross(gap, p.normals)).max() < 1e-8


def test_placement_says_why_a_pose_cannot_be_placed(models):
    art = models['articulated_4w']
    bounded = PlaneSurface(bounds=(-1.0, 1.0, -1.0, 1.0))
    p = Placer(art, bounded).place([0.0, 1.2], [0.0, 0.0], [0.0, 0.0])
    assert p.ok.tolist() == [True, False] and p.reason[1] == 'off_terrain'
    # a twist of 1.2 / m rolls the front axle 0.54 rad against the rear: beyond +-0.35 rad
    p = Placer(art, Twist(1.2), reference='base').place([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert not p.ok.any() and set(p.reason) == {'joint_limit'}
    assert 'front_roll_joint' in p.detail[0]
    with pytest.raises(PlacementError, match='closed loops'):
        Placer(load_rover('four_bar_fork_5w'), PlaneSurface())
    with pytest.raises(PlacementError, match='beyond its limits'):
        Placer(art, PlaneSurface()).place([0.0], [0.0], [0.0], [[0.9]])


# -- the batched statics ------------------------------------------------------------------------

@pytest.mark.parametrize('name', VEHICLES)
def test_batched_rows_closure_and_bound_match_the_quasi_static_model(models, name):
    model = models[name]
    planner = Planner(model, saddle_surface())
    rng = np.random.default_rng(7)
    n_pose, n = 16, len(model.wheels)
    p = planner.placer.place(rng.uniform(1.3, 3.7, n_pose), rng.uniform(-0.8, 0.8, n_pose),
                             rng.uniform(-1.0, 1.0, n_pose),
                             rng.uniform(-0.4, 0.4, (n_pose, len(planner.steering_joints))))
    idx = np.flatnonzero(p.ok)
    assert idx.size == n_pose
    rows = planner.equilibrium_rows(p, idx)
    links = [w.link for w in model.wheels] * 3
    for j, k in enumerate(idx):
        dirs = np.concatenate([rows['normal'][j], rows['tangent'][j], rows['binormal'][j]])
        mat, rhs = planner.qs.point_equilibrium(p.q(k), links, np.tile(rows['point'][j], (3, 1)),
                                                dirs, up=rows['up'][j])
        ref = np.column_stack([mat, rhs])
        got = np.column_stack([rows['matrix'][j], rows['rhs'][j]])
        sign = np.sign(np.sum(ref * got, axis=1))       # a gear's row: either joint leads
        assert got * sign[:, None] == pytest.approx(ref, abs=1e-9 * np.abs(ref).max())
    x, residual = least_tangential(rows['matrix'], rows['rhs'], n)
    assert residual.max() < 1e-9 * rows['weight'].max()
    for j in range(idx.size):        # least norm: no tangential motion keeps the rows and
        a = rows['matrix'][j]        # shortens it (x_TL orthogonal to that null space)
        proj = np.eye(a.shape[0]) - a[:, :n] @ np.linalg.pinv(a[:, :n])
        _, sv, vt = np.linalg.svd(proj @ a[:, n:])
        null = vt[int(np.sum(sv > 1e-9 * sv[0])):]
        assert np.abs(null @ x[j, n:]).max() < 1e-9 * np.abs(x[j, n:]).max()
    if name == 'articulated_4w':
        front, rear = planner._axles.front, planner._axles.rear
        xs, ok, *_ = symmetry_closure_batch(rows['matrix'], rows['rhs'], rows['weight'], front,
                                            rear)
        assert ok.all()
        for j in range(idx.size):
            eq = planner._equilibrium((rows['matrix'][j], rows['rhs'][j], rows['normal'][j],
                                       rows['tangent'][j], rows['axle'][j], rows['centre'][j],
                                       rows['point'][j], rows['up'][j], np.zeros(n)))
            c = symmetry_closure(eq, front, rear)
            assert xs[j] == pytest.approx(np.concatenate([c.normal, c.traction, c.lateral]),
                                          abs=1e-9)


def test_six_wheel_steering_is_the_inverse_kinematics(models):
    model = models['rocker_bogie_6w']
    planner = Planner(model, PlaneSurface())
    kin = RoverKinematics(model)
    assert kin.steering_joints == planner.steering_joints
    for k in np.linspace(-2.5, 2.5, 21):       # 1/m, down to a 0.4 m radius
        assert planner.wheel_steering(k)[0] == pytest.approx(kin.inverse(0.1, 0.1 * k).steering,
                                                             abs=1e-12)


# -- plans --------------------------------------------------------------------------------------

def test_the_candidates_are_the_paths_candidates(models):
    points = [START[:2], (1.7, 0.6), (3.3, -0.4), (5.0, 0.0)]
    res = Planner(models['rocker_bogie_6w'], PlaneSurface(),
                  PlannerSettings(offset_count=5)).plan(START, points[-1], points[1:-1])
    ref = candidates(points, PlannerSettings(offset_count=5).offsets, start_heading=START[2])
    assert res.tried == len(ref) == 25
    for c, r in zip(res.candidates, ref):
        assert c.offsets == pytest.approx(r.offsets, abs=1e-15)
        assert c.length == pytest.approx(r.path.length, abs=1e-9)
    chosen = ref[res.plan.index]
    assert res.plan.path.headings == pytest.approx(chosen.path.headings, abs=1e-15)


@pytest.mark.parametrize('name', VEHICLES)
@pytest.mark.parametrize('objective', ['risk', 'distance', 'energy'])
def test_a_flat_ground_plan_is_the_straight_line(models, name, objective):
    planner = Planner(models[name], PlaneSurface(),
                      PlannerSettings(objective=objective, **FAST))
    res = planner.plan(START, (5.0, 0.0), [(1.7, 0.0), (3.3, 0.0)])
    assert res.ok, res.message
    plan = res.plan
    assert plan.offsets == (0.0, 0.0)
    assert plan.length == pytest.approx(5.0, abs=1e-9)
    assert plan.peak_friction_use < 1e-3                   # level: gravity needs no traction
    assert np.abs(plan.samples.y).max() < 1e-9
    assert np.abs(plan.samples.heading).max() < 1e-9
    assert plan.samples.s[-1] == pytest.approx(5.0) and np.all(np.diff(plan.samples.s) > 0)
    assert np.diff(plan.samples.s).max() <= FAST['eval_step'] + 1e-12
    assert plan.energy < 0.05           # J: no traction, no rolling resistance
    assert np.abs(plan.samples.steering).max() < 1e-9


@pytest.mark.parametrize('name', VEHICLES)
def test_a_ridge_that_breaks_the_friction_limit_head_on_is_avoided(models, name):
    res = ridge_plan(models[name], exhaustive=True)      # every survivor refined: the
    assert res.ok, res.message                            # nominal path's own verdict
    nominal = next(c for c in res.candidates if c.offsets == (0.0, 0.0))
    assert nominal.status == 'rejected' and nominal.reason == 'friction'
    assert nominal.peak_friction_use > res.limit
    plan = res.plan
    assert np.abs(plan.samples.y).max() > 0.6              # m: round the ridge's end
    assert plan.peak_friction_use < res.limit
    assert plan.samples.friction_use.max() == pytest.approx(plan.peak_friction_use, abs=1e-9)
    assert np.all(plan.samples.wheel_friction_use <= res.limit)
    assert plan.samples.energy[-1] == pytest.approx(plan.energy, rel=1e-9, abs=1e-9)
    assert res.rejected.get('friction', 0) > 0
    assert sum(res.rejected.values()) == res.count('rejected')
    assert res.count('rejected') + res.count('feasible') + res.count('unrefined') == res.tried


@pytest.mark.parametrize('name', VEHICLES)
def test_no_feasible_path_gives_no_plan_and_the_reasons(models, name):
    res = ridge_plan(models[name], Ridge(full=True), friction=0.2)
    assert res.plan is None and not res.ok
    assert res.count('rejected') == res.tried == 25
    assert 'friction' in res.rejected
    assert 'no feasible path' in res.message and 'friction' in res.message
    assert all(c.reason for c in res.candidates)


@pytest.mark.parametrize('name', VEHICLES)
def test_the_risk_objective_picks_the_least_peak_friction_use(models, name):
    full = ridge_plan(models[name], exhaustive=True)
    feasible = [c for c in full.candidates if c.status == 'feasible']
    assert len(feasible) >= 2 and full.count('unrefined') == 0
    least = min(c.peak_friction_use for c in feasible)
    assert full.plan.peak_friction_use <= least + 1e-3     # ties: 1e-4 per m of length
    bounded = ridge_plan(models[name])                     # branch and bound: the same pick
    assert bounded.plan.index == full.plan.index
    assert bounded.plan.peak_friction_use == pytest.approx(full.plan.peak_friction_use,
                                                           abs=1e-9)
    for c in bounded.candidates:       # not refined: its coarse (lower) bound could not win
        if c.status == 'unrefined':
            assert c.peak_friction_use >= bounded.plan.peak_friction_use - 1e-3


@pytest.mark.parametrize('name', VEHICLES)
def test_the_distance_and_energy_objectives(models, name):
    short = ridge_plan(models[name], objective='distance')
    energy = ridge_plan(models[name], objective='energy')
    full = ridge_plan(models[name], exhaustive=True)
    feasible = [c for c in full.candidates if c.status == 'feasible']
    assert short.plan.length == pytest.approx(min(c.length for c in feasible), abs=1e-9)
    assert energy.plan.energy == pytest.approx(min(c.energy for c in feasible), rel=1e-6)
    assert energy.plan.energy > 0.0


def test_bad_input_is_refused(models):
    six = models['rocker_bogie_6w']
    with pytest.raises(PlannerError, match='objective'):
        Planner(six, PlaneSurface(), PlannerSettings(objective='fastest'))
    with pytest.raises(PlannerError, match='symmetry'):
        Planner(six, PlaneSurface(), PlannerSettings(closure='symmetry'))
    planner = Planner(six, PlaneSurface(), PlannerSettings(offset_count=3))
    with pytest.raises(PlannerError, match='start'):
        planner.plan((0.0, 0.0), (5.0, 0.0))
    with pytest.raises(PlannerError, match='coincide'):
        planner.plan(START, (5.0, 0.0), [(5.0, 0.0)])
