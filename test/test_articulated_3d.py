"""Seed 001's 3D kinematic model of the articulated vehicle (vehicles/articulated_3d.py): its
geometry against the vehicle file, closed forms on level and tilted ground, the rolling
constraints of the direct model (eqs. (6)-(8)), the projection back onto the terrain, the
errors it raises, and the model against the pybullet plant over the shipped B-spline
terrains."""

import dataclasses
import math
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
import yaml

from rover_control.control.kinematics import RoverKinematics
from rover_control.control.steering import steering_on_circle
from rover_control.model.description import load_rover, rover_from_dict
from rover_control.model.resources import vehicle_path
from rover_control.model.spatial import euler_from_quaternion
from rover_control.planning.course import course_surface
from rover_control.tools.bench.kinematics import front_path
from rover_control.vehicles import layout_of
from rover_control.vehicles.articulated_3d import (Articulated3D, Articulated3DError, LATERAL,
                                                   PlaneSurface, Pose, Surface)

VEHICLE = 'articulated_4w'
SADDLE_COURSE = 'flat:1,bspline:saddle,flat:3'


@pytest.fixture(scope='module')
def rover():
    return load_rover(VEHICLE)


@pytest.fixture(scope='module')
def flat(rover):
    return Articulated3D(rover, PlaneSurface())


@pytest.fixture(scope='module')
def saddle(rover):
    return Articulated3D(rover, course_surface(SADDLE_COURSE))


def circle(radius: float, arc: float, n: int = 200, start=(0.0, 0.0)) -> np.ndarray:
    """Points of a left-turning circle of ``radius`` m through ``start``, heading +x, over
    ``arc`` m."""
    a = np.linspace(0.0, arc / radius, n)
    return np.c_[start[0] + radius * np.sin(a), start[1] + radius * (1.0 - np.cos(a))]


# --------------------------------------------------------------------------------------------
# Geometry from the vehicle file
# --------------------------------------------------------------------------------------------

def test_its_structure_is_the_layouts(rover, flat):
    axles = layout_of(rover).axles()
    assert (flat.steering, flat.roll_joint) == (axles.steering, axles.roll)
    assert (flat.front, flat.rear) == (axles.front, axles.rear)
    assert flat.axle_distance == pytest.approx(axles.axle_distance, abs=1e-12)
    c = flat.body_geometry(0.0, 0.0)[0]
    assert np.linalg.norm(c[flat.front[0]] - c[flat.front[1]]) == pytest.approx(
        axles.front_track, abs=1e-12)
    assert np.linalg.norm(c[flat.rear[0]] - c[flat.rear[1]]) == pytest.approx(
        axles.rear_track, abs=1e-12)
    j = rover.joints
    assert flat.theta_limits == (j[axles.steering].lower, j[axles.steering].upper)
    assert flat.gamma_limits == (j[axles.roll].lower, j[axles.roll].upper)


@pytest.mark.parametrize('theta, gamma', [(0.0, 0.0), (0.4, -0.2), (-0.55, 0.3)])
def test_the_chain_is_the_descriptions(rover, flat, theta, gamma):
    q = {flat.steering: theta, flat.roll_joint: gamma}
    centres, axles, s, zs, g, zr = flat.body_geometry(theta, gamma)
    assert centres == pytest.approx(rover.wheel_centres(q), abs=1e-12)
    assert axles == pytest.approx(rover.wheel_axles(q), abs=1e-12)
    frames = rover.joint_frames(q)
    assert s == pytest.approx(frames[flat.steering][0], abs=1e-12)
    assert zs == pytest.approx(frames[flat.steering][1], abs=1e-12)
    assert g == pytest.approx(frames[flat.roll_joint][0], abs=1e-12)
    assert zr == pytest.approx(frames[flat.roll_joint][1], abs=1e-12)


# --------------------------------------------------------------------------------------------
# Level ground
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize('x, y, yaw, theta', [(0.0, 0.0, 0.0, 0.0), (1.3, -0.4, 2.0, 0.5),
                                              (-2.0, 1.0, -0.7, -0.3)])
def test_on_level_ground_it_stands_level_at_the_wheel_radius(rover, flat, x, y, yaw, theta):
    p = flat.placement(x, y, yaw, theta)
    assert (p.x, p.y, p.yaw, p.theta) == (x, y, yaw, theta)
    assert abs(p.roll) < 1e-12 and abs(p.pitch) < 1e-12 and abs(p.gamma) < 1e-12
    assert p.z == pytest.approx(rover.wheel_radius, abs=1e-12)
    c = flat.contacts(p)
    assert c.points[:, 2] == pytest.approx(np.zeros(4), abs=1e-12)
    assert c.points[:, :2] == pytest.approx(c.centres[:, :2], abs=1e-12)
    assert c.angles == pytest.approx(np.zeros(4), abs=1e-12)


@pytest.mark.parametrize('theta', [0.25, -0.5])
def test_a_constant_steering_angle_turns_on_the_steering_laws_circle(rover, flat, theta):
    """theta fixed, the front left wheel at 2 rad/s: the heading turns at v_F sin(theta) / l
    (v_F the front point's speed), base_link (the rear axle's midpoint) runs on the circle of
    radius l / tan(theta), the front point on l / sin(theta), and every wheel rolls at its
    contact's distance from the centre times the yaw rate."""
    l_ax = flat.axle_distance
    start = flat.placement(0.0, 0.0, 0.3, theta)
    sol = flat.direct(start, 0.0, 2.0)
    front_v = sol.V + np.cross(sol.Omega, flat.body_geometry(theta, 0.0)[2])
    assert sol.V[1:] == pytest.approx([0.0, 0.0], abs=1e-12)          # no side slip at rear
    assert sol.Omega[2] == pytest.approx(np.linalg.norm(front_v) * math.sin(theta) / l_ax,
                                         rel=1e-12)
    t = np.linspace(0.0, 20.0, 401)
    tr = flat.integrate(start, t, 0.0, 2.0)
    radius = l_ax / math.tan(theta)
    centre = np.array([-radius * math.sin(0.3), radius * math.cos(0.3)])
    dist = np.hypot(tr.x - centre[0], tr.y - centre[1])
    assert dist == pytest.approx(np.full(t.size, abs(radius)), abs=1e-9)
    dist_f = np.hypot(tr.front[:, 0] - centre[0], tr.front[:, 1] - centre[1])
    assert dist_f == pytest.approx(np.full(t.size, l_ax / abs(math.sin(theta))), abs=1e-9)
    assert tr.yaw - 0.3 == pytest.approx(sol.Omega[2] * t, abs=1e-9)
    assert np.max(np.abs(tr.z - rover.wheel_radius)) < 1e-12
    assert np.max(np.abs(np.r_[tr.roll, tr.pitch, tr.gamma])) < 1e-12
    c = flat.contacts(start)
    ground = np.hypot(c.points[:, 0] - centre[0], c.points[:, 1] - centre[1]) * abs(
        sol.Omega[2])
    assert sol.wheel_rates * rover.wheel_radius == pytest.approx(ground, rel=1e-12)
    assert tr.wheel_angles[-1] == pytest.approx(sol.wheel_rates * t[-1], rel=1e-9)


def test_the_planar_steering_law_on_level_ground_is_the_steering_modules(flat):
    """Along a circle from theta = 0 the law's theta(s) is control.steering's exact solution,
    the front point stays on the path, and the three laws agree."""
    radius = 1.5
    path = circle(radius, 3.0, n=400)
    runs = {law: flat.follow_path(path, theta0=0.0, law=law, ds=0.01)
            for law in ('planar', 'heading', 'track')}
    tr = runs['planar']
    exact = steering_on_circle(tr.s, 0.0, 1.0 / radius, flat.axle_distance)
    assert np.max(np.abs(tr.theta - exact)) < 1e-6
    off = np.abs(np.hypot(tr.front[:, 0], tr.front[:, 1] - radius) - radius)
    assert np.max(off) < 1e-6
    for law in ('heading', 'track'):
        assert np.max(np.abs(runs[law].theta - tr.theta)) < 1e-6, law
        assert np.max(np.abs(runs[law].yaw - tr.yaw)) < 1e-6, law
    timed = flat.follow_path(path[:50], theta0=0.0, ds=0.05, speed=0.1)
    assert timed.t == pytest.approx(timed.s / 0.1, abs=1e-12)
    assert np.all(np.isnan(tr.t)) and np.all(np.isnan(flat.integrate(
        flat.placement(0.0, 0.0, 0.0, 0.0), [0.0, 1.0], 0.0, 1.0).s))


# --------------------------------------------------------------------------------------------
# A tilted plane
# --------------------------------------------------------------------------------------------

def plane_pose(slope_x: float, slope_y: float, x: float, y: float, yaw: float, r: float):
    """(roll, pitch, elevation) of base_link on z = slope_x x + slope_y y, closed form: every
    wheel centre lies in base_link's xy-plane, r from the plane, so base_link's z axis is the
    plane's normal n, and its origin is r above the plane along n. With m = Rz(-yaw) n =
    (cos(roll) sin(pitch), -sin(roll), cos(roll) cos(pitch)) (R = Rz Ry Rx)."""
    n = np.array([-slope_x, -slope_y, 1.0]) / math.sqrt(1.0 + slope_x ** 2 + slope_y ** 2)
    c, s = math.cos(yaw), math.sin(yaw)
    m = np.array([c * n[0] + s * n[1], -s * n[0] + c * n[1], n[2]])
    roll = math.atan2(-m[1], math.hypot(m[0], m[2]))
    pitch = math.atan2(m[0], m[2])
    return roll, pitch, slope_x * x + slope_y * y + r / n[2]


@pytest.mark.parametrize('slope_x, slope_y', [(math.tan(0.15), 0.0), (0.0, math.tan(-0.2)),
                                              (math.tan(0.12), math.tan(-0.09))])
def test_on_a_tilted_plane_roll_pitch_and_elevation_are_the_closed_form(rover, slope_x,
                                                                        slope_y):
    model = Articulated3D(rover, PlaneSurface(0.0, slope_x, slope_y))
    r = rover.wheel_radius
    for x, y, yaw, theta in ((0.0, 0.0, 0.0, 0.0), (0.7, -0.3, 0.8, 0.4),
                             (-1.0, 0.5, 2.6, -0.3), (0.2, 0.9, -1.9, 0.1)):
        p = model.placement(x, y, yaw, theta)
        assert (p.roll, p.pitch, p.z) == pytest.approx(plane_pose(slope_x, slope_y, x, y,
                                                                  yaw, r), abs=1e-11)
        assert abs(p.gamma) < 1e-11
    # and while driving: the closed form at every step, for the model's own x, y and yaw
    tr = model.follow_path(circle(1.2, 2.0, start=(0.5, 0.0)), theta0=0.2, ds=0.02)
    want = np.array([plane_pose(slope_x, slope_y, x, y, yaw, r)
                     for x, y, yaw in zip(tr.x, tr.y, tr.yaw)])
    assert np.c_[tr.roll, tr.pitch, tr.z] == pytest.approx(want, abs=1e-9)   # projection tol
    assert np.max(np.abs(tr.gamma)) < 1e-9
    assert np.ptp(tr.yaw) > 1.0            # it turned


# --------------------------------------------------------------------------------------------
# The direct model (seed 001 eqs. (6)-(8))
# --------------------------------------------------------------------------------------------

def kept(model: Articulated3D, slip: np.ndarray) -> np.ndarray:
    """The constraints the model keeps, from a (4, 3) slip array (t, b, n per wheel)."""
    out = list(slip[:, 0]) + list(slip[:, 2])         # longitudinal and normal, every wheel
    for axle in (model.front, model.rear):
        lat = slip[list(axle), 1]
        out.append({'mean': lat.mean(), 'left': lat[0], 'right': lat[1]}[model.lateral])
    return np.array(out)


@pytest.mark.parametrize('lateral', LATERAL)
def test_the_direct_models_twist_satisfies_every_kept_constraint(rover, lateral):
    model = Articulated3D(rover, course_surface(SADDLE_COURSE), lateral=lateral)
    rng = np.random.default_rng(7)
    relaxed = 0.0
    for x, y, yaw, theta in ((2.0, 0.5, 0.3, 0.2), (1.2, -0.6, -0.4, -0.45),
                             (2.6, 0.9, 1.6, 0.5), (0.8, 0.0, 0.0, 0.0)):
        pose = model.placement(x, y, yaw, theta)
        for theta_rate, omega1 in rng.uniform(-2.0, 2.0, (3, 2)):
            sol = model.direct(pose, theta_rate, omega1)
            assert sol.rank == 10 and sol.A.shape == (10, 10) and sol.B.shape == (10, 2)
            assert sol.residual < 1e-9
            assert np.max(np.abs(kept(model, sol.slip))) < 1e-9
            assert (sol.theta_rate, sol.wheel_rates[model.input_wheel]) == (theta_rate, omega1)
            relaxed = max(relaxed, np.max(np.abs(sol.slip[:, 1])))
    assert relaxed > 1e-4       # on the saddle the two lateral equations of an axle differ


def test_on_a_plane_the_relaxed_lateral_constraints_hold_too(rover):
    """Seed 001: for plane motion the two lateral equations of an axle are one."""
    model = Articulated3D(rover, PlaneSurface(0.0, math.tan(0.2), math.tan(-0.1)))
    for lateral in LATERAL:
        model.lateral = lateral
        sol = model.direct(model.placement(0.3, 0.2, 0.7, 0.35), 0.6, 1.5)
        assert np.max(np.abs(sol.slip)) < 1e-12, lateral


def test_the_rolling_constraints_are_the_material_points_velocity(rover, saddle):
    """Each row of the constraint matrix (eq. (6) projected on n, t, b) against the velocity
    of the wheel's material point at its contact, by central differences of the description's
    own link poses (wheel spin included), for arbitrary rates."""
    pose = saddle.placement(2.2, 0.6, 0.4, 0.3)
    pose = dataclasses.replace(pose, wheel_angles=(0.3, -1.0, 2.0, 0.5))
    c = saddle.contacts(pose)
    k = saddle.constraint_matrix(pose)
    rates = np.random.default_rng(3).uniform(-1.0, 1.0, 12)   # V, Omega, theta', gamma', omega
    rot0 = Rotation.from_euler('xyz', [pose.roll, pose.pitch, pose.yaw]).as_matrix()
    p0 = np.array([pose.x, pose.y, pose.z])
    wheel_joints = [w.joint for w in rover.wheels]

    def link_world(eps):
        rot = rot0 @ Rotation.from_rotvec(eps * rates[3:6]).as_matrix()
        q = {saddle.steering: pose.theta + eps * rates[6],
             saddle.roll_joint: pose.gamma + eps * rates[7]}
        spins = zip(wheel_joints, pose.wheel_angles, rates[8:12])
        q.update({j: a + eps * w for j, a, w in spins})
        poses = rover.link_poses(q)
        base = np.eye(4)
        base[:3, :3] = rot
        base[:3, 3] = p0 + eps * rot0 @ rates[0:3]
        return [base @ poses[w.link] for w in rover.wheels]

    eps = 1e-6
    now, ahead, behind = link_world(0.0), link_world(eps), link_world(-eps)
    for i in range(4):
        local = np.linalg.solve(now[i], np.append(c.points[i], 1.0))
        v = (ahead[i] @ local - behind[i] @ local)[:3] / (2.0 * eps)
        want = [v @ c.normal[i], v @ c.tangent[i], v @ c.binormal[i]]
        assert k[3 * i:3 * i + 3] @ rates == pytest.approx(want, abs=1e-8)


# --------------------------------------------------------------------------------------------
# Integration, projection, placement
# --------------------------------------------------------------------------------------------

def test_every_step_ends_with_the_four_wheels_on_the_saddle(rover, saddle):
    u = np.linspace(0.0, 1.0, 60)
    path = np.c_[0.8 + 2.8 * u, 0.4 + 0.3 * np.sin(math.pi * u)]
    tr = saddle.follow_path(path, theta0=0.0, ds=0.02)
    assert tr.s[-1] == pytest.approx(np.sum(np.hypot(*np.diff(path, axis=0).T)), rel=1e-12)
    for k in range(0, tr.s.size, 5):
        dist = saddle.contacts(tr.pose(k)).distance
        assert dist == pytest.approx(np.full(4, rover.wheel_radius), abs=1e-9)
    assert tr.min_rank == 10 and np.max(tr.residual) < 1e-9
    assert np.ptp(tr.roll) > math.radians(3.0) and np.ptp(tr.gamma) > math.radians(3.0)
    # a placement is the integration's pose for the same x, y, yaw and theta
    k = tr.s.size // 2
    p = saddle.placement(tr.x[k], tr.y[k], tr.yaw[k], tr.theta[k])
    assert (p.z, p.roll, p.pitch, p.gamma) == pytest.approx(
        (tr.z[k], tr.roll[k], tr.pitch[k], tr.gamma[k]), abs=1e-9)


def test_place_front_point_puts_the_steering_joint_over_the_point(saddle):
    p = saddle.place_front_point((2.5, 0.4), 0.5, -0.2)
    rot = Rotation.from_euler('xyz', [p.roll, p.pitch, p.yaw]).as_matrix()
    s = saddle.body_geometry(p.theta, p.gamma)[2]
    assert (np.array([p.x, p.y, p.z]) + rot @ s)[:2] == pytest.approx([2.5, 0.4], abs=1e-9)


def test_cost_per_integration_step(saddle):
    """Prints the model's cost per RK4 step (four direct-model evaluations, the projection and
    the record), measured with time.perf_counter; no timing assertion."""
    u = np.linspace(0.0, 1.0, 40)
    path = np.c_[0.8 + 2.5 * u, 0.4 + 0.2 * np.sin(math.pi * u)]
    saddle.follow_path(path[:5], ds=0.02)                        # warm up
    t0 = time.perf_counter()
    tr = saddle.follow_path(path, ds=0.01, law='track')
    elapsed = time.perf_counter() - t0
    steps = tr.s.size - 1
    pose = tr.pose(steps // 2)
    n = 200
    t1 = time.perf_counter()
    for _ in range(n):
        saddle.direct(pose, 0.1, 1.0)
    direct = time.perf_counter() - t1
    print(f'\narticulated_3d: {1e6 * elapsed / steps:.0f} us per RK4 step ({steps} steps), '
          f'{1e6 * direct / n:.0f} us per direct-model solve')


# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------

class Twisted(Surface):
    """z = c x y: the ground under the front axle tilts sideways by atan(c x) (m, 1/m)."""

    name = 'twisted'

    def __init__(self, c: float):
        self.c = c

    def derivatives(self, x, y):
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        zero = np.zeros_like(x)
        return np.array([self.c * x * y, self.c * y, self.c * x, zero, zero + self.c, zero])


def test_it_says_why_it_cannot_place_or_drive(rover, saddle, flat):
    assert issubclass(Articulated3DError, ValueError)
    with pytest.raises(Articulated3DError, match='off the terrain'):
        saddle.placement(10.2, 0.0, 0.0, 0.0)          # the course ends at x = 10 m
    with pytest.raises(ValueError, match='off the terrain'):
        saddle.follow_path(np.c_[np.linspace(8.0, 11.0, 30), np.zeros(30)], ds=0.05)
    with pytest.raises(ValueError, match='off the terrain'):
        saddle.placement(2.0, 1.9, 0.0, 0.0)           # a wheel beyond y = 2 m
    with pytest.raises(ValueError, match='steering angle .* beyond the limits'):
        flat.placement(0.0, 0.0, 0.0, 0.7)
    with pytest.raises(ValueError, match='steering angle .* beyond the limits'):
        flat.follow_path(circle(0.4, 1.0), theta0=0.0, ds=0.02)    # |k l| > 1: no angle holds
    # the front axle on ground tilted 0.46 rad against the rear axle's: gamma beyond 0.35
    gentle = Articulated3D(rover, Twisted(0.5)).placement(0.0, 0.0, 0.0, 0.0)
    assert gentle.gamma == pytest.approx(math.atan(0.25), abs=0.02)
    with pytest.raises(ValueError, match='roll joint .* beyond its limits'):
        Articulated3D(rover, Twisted(1.0)).placement(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='lateral'):
        Articulated3D(rover, PlaneSurface(), lateral='both')
    with pytest.raises(ValueError, match='law'):
        flat.follow_path(circle(1.0, 1.0), law='pure_pursuit')
    with pytest.raises(ValueError, match='path'):
        flat.follow_path(np.zeros((5, 3)))
    with pytest.raises(ValueError, match='t must increase'):
        flat.integrate(flat.placement(0, 0, 0, 0), [0.0, 1.0, 0.5], 0.0, 1.0)
    with open(vehicle_path(VEHICLE)) as f:
        cfg = yaml.safe_load(f)
    cfg['wheel']['collision'] = 'cylinder'
    with pytest.raises(ValueError, match='spheres'):
        Articulated3D(rover_from_dict(cfg), PlaneSurface())
    with pytest.raises(ValueError, match='four wheels'):
        Articulated3D(load_rover('rocker_bogie_6w'), PlaneSurface())


# --------------------------------------------------------------------------------------------
# Against the plant
# --------------------------------------------------------------------------------------------

QUIET = dict(gyro_noise=0.0, gyro_bias=0.0, accel_noise=0.0, accel_bias=0.0,
             orientation_noise=0.0, joint_position_noise=0.0, joint_velocity_noise=0.0)
SPEED = 0.10            # m/s
DISTANCE = 3.3          # m driven by base_link
W_MAX = 0.05            # rad/s, the S-bend's peak yaw-rate command (theta up to 0.25 rad)
GOALS = {'roll': 1.0, 'pitch': 1.0, 'z': 10.0, 'theta': 1.5, 'gamma': 1.5}   # deg, mm
RUNS = {'saddle': 0.4, 'valley_ridge': 0.3}            # terrain -> start y, m (off the centre)


def yaw_rate_command(d: float) -> float:
    """rad/s after d m: straight for 0.5 m, then an S-bend (left, then right)."""
    return 0.0 if d < 0.5 else W_MAX * math.sin(math.pi * (d - 0.5) / 1.4)


def drive_plant(model, course: str, start_y: float) -> np.ndarray:
    """Drive ``model`` in the plant along the S-bend at SPEED with IK and a wheel-speed PI
    loop, until base_link has covered DISTANCE m; per control period (0.01 s) the truth: time,
    base_link x, y, z, roll, pitch, yaw, theta, gamma, and the front point's x, y."""
    from rover_control.tools.bench.kinematics import joint_dicts, WheelSpeedLoop
    from rover_sim.plant import PlantConfig, RoverPlant
    from rover_sim.terrain import Terrain
    kin = RoverKinematics(model)
    (steering,) = kin.steering_joints
    roll_joint = layout_of(model).axles().roll
    s0 = model.joint_frames({})[steering][0]
    wheel_joints = [w.joint for w in model.wheels]
    loop = WheelSpeedLoop(len(wheel_joints), limit=model.wheel_torque_limit)
    period = 0.01
    rows = []
    with RoverPlant(model, Terrain(course), PlantConfig(start_x=0.3, start_y=start_y,
                                                        **QUIET)) as plant:
        distance, t = 0.0, 0.0
        prev = plant.base_state().position[:2].copy()
        while True:
            base = plant.base_state()
            q = plant.joint_positions()
            front = base.position + base.rotation @ s0
            rows.append((t, *base.position, *euler_from_quaternion(base.orientation),
                         q[steering], q[roll_joint], front[0], front[1]))
            distance += float(np.linalg.norm(base.position[:2] - prev))
            prev = base.position[:2].copy()
            if distance >= DISTANCE:
                break
            assert t < 3.0 * DISTANCE / SPEED, f'the rover covered only {distance:.2f} m'
            qj, qd = joint_dicts(plant.joint_state(noisy=False))
            ik = kin.inverse(SPEED, yaw_rate_command(distance), q=qj,
                             attitude=base.orientation)
            plant.command_steering(ik.steering)
            plant.command_torques(loop.torques(ik.rolling_rate, [qd[j] for j in wheel_joints],
                                               period))
            plant.advance(period)
            t += period
    return np.array(rows)


@pytest.fixture(scope='module', params=sorted(RUNS))
def plant_run(request, rover):
    name = request.param
    course = f'flat:1,bspline:{name},flat:3'
    return name, course, drive_plant(rover, course, RUNS[name])


def errors(tr, truth: np.ndarray, rows: np.ndarray, s_path: np.ndarray) -> dict:
    """Per quantity (max, rms) of model - plant over the path, deg (mm for z), the plant's
    values interpolated at the model's arc lengths."""
    out = {}
    for name, col, scale in (('roll', 4, 180 / math.pi), ('pitch', 5, 180 / math.pi),
                             ('z', 3, 1000.0), ('theta', 7, 180 / math.pi),
                             ('gamma', 8, 180 / math.pi), ('yaw', 6, 180 / math.pi)):
        e = (getattr(tr, name) - np.interp(tr.s, s_path, truth[rows, col])) * scale
        out[name] = (float(np.max(np.abs(e))), float(np.sqrt(np.mean(e ** 2))))
    return out


@pytest.mark.slow
def test_the_model_follows_the_plant_over_a_bspline_terrain(rover, plant_run):
    """The plant drives an S-bend over the patch, off its centre line; the model is fed the
    plant's front-point path (every 2 cm) from the plant's start pose and run three ways:
    'track' (the steering angle the 3D model needs to follow that path: the prediction the
    goals are for), 'prescribed' (the plant's measured theta(s): the 3D model alone), and,
    printed only, seed 001's open-loop laws 'planar' (eq. (4)) and 'heading' (eq. (4) with
    the 3D heading rate). Those two miss the steering goal (2.1-2.7 deg against 1.5) although
    roll, pitch and elevation stay within theirs: in 3D the front point does not travel
    along heading + theta (the rolling front axle steps sideways, 0.14 m x d(gamma), without
    slipping), which an open-loop law integrates into its theta; on level ground the planar
    law is the plant's to 0.12 deg."""
    name, course, truth = plant_run
    model = Articulated3D(rover, course_surface(course))
    rows, path, s_path = front_path(truth)
    start = Pose(*truth[rows[0], 1:9])
    runs = {'track': dict(law='track'), 'prescribed': dict(theta=(s_path, truth[rows, 7])),
            'planar': dict(law='planar'), 'heading': dict(law='heading')}
    figures = {}
    for label, kw in runs.items():
        tr = model.follow_path(path, start=start, ds=0.02, **kw)
        figures[label] = errors(tr, truth, rows, s_path)
        assert tr.s[-1] > 3.0
    ranges = {k: np.ptp(truth[rows, c]) * 180 / math.pi for k, c in
              (('roll', 4), ('pitch', 5), ('theta', 7), ('gamma', 8))}
    print(f'\n{name} ({course}, start y {RUNS[name]} m): plant ranges ' + ', '.join(
        f'{k} {v:.1f} deg' for k, v in ranges.items())
          + f', z {1000 * np.ptp(truth[rows, 3]):.0f} mm')
    for label, fig in figures.items():
        missed = [k for k, goal in GOALS.items() if fig[k][0] >= goal]
        print(f'  {label:10s} ' + '  '.join(
            f'{k} {mx:.3f}/{rms:.3f}' for k, (mx, rms) in fig.items())
              + '   (max/rms; deg, z mm); goals ' + (
                  f'NOT met: {", ".join(missed)}' if missed else 'met'))
    # the run exercised what the model is for: roll, pitch, the roll joint and the steering
    assert ranges['roll'] > 5.0 and ranges['pitch'] > 5.0 and ranges['gamma'] > 5.0
    assert ranges['theta'] > 20.0
    for label in ('track', 'prescribed'):
        for key, goal in GOALS.items():
            assert figures[label][key][0] < goal, (label, key, figures[label][key])
