"""The four-wheel vehicle with an articulated front axle of seed 001
(config/vehicles/articulated_4w.yaml): its layout, the inverse and forward kinematics of a
steering joint shared by two wheels, the steering law it implies, its stance in the plant
against the quasi-static model (every objective and seed 001's symmetry closure), the closure
itself, and the kinematics driving it in the plant."""

import math

import numpy as np
import pytest
from stack_runs import run_course
from test_torque_optimizer import check_loads_match, QUIET

from rover_control.control.kinematics import RoverKinematics
from rover_control.control.steering import steady_steering
from rover_control.model.description import load_rover
from rover_control.model.plausibility import GRAVITY
from rover_control.optimization.quasi_static import (load_per_unit_mass, QuasiStaticModel,
                                                     up_from_quaternion)
from rover_control.optimization.symmetry import (ClosureError, symmetry_closure,
                                                 with_rolling_resistance)
from rover_control.optimization.torque_optimizer import (OptimizerError, OptimizerSettings,
                                                         TorqueOptimizer)
from rover_control.vehicles import layout_of
from rover_sim.plant import PlantConfig, RoverPlant
from rover_sim.terrain import Terrain

VEHICLE = 'articulated_4w'


@pytest.fixture(scope='module')
def rover():
    return load_rover(VEHICLE)


@pytest.fixture(scope='module')
def axles(rover):
    return layout_of(rover).axles()


def test_its_layout_finds_the_two_axles(rover, axles):
    names = rover.wheel_names
    assert [names[k] for k in axles.front] == ['front_left', 'front_right']
    assert [names[k] for k in axles.rear] == ['rear_left', 'rear_right']
    assert (axles.steering, axles.roll) == ('front_steering_joint', 'front_roll_joint')
    assert axles.axle_distance == pytest.approx(0.50)
    assert axles.front_track == pytest.approx(0.44) and axles.rear_track == pytest.approx(0.44)
    # one steering joint, one entry on steering_cmd, named after the joint
    (channel,) = rover.steering_channels
    assert channel.name == channel.joint == 'front_steering_joint'
    assert channel.wheels == axles.front
    assert not layout_of(rover).skid_steered


@pytest.mark.parametrize('v, w', [(0.1, 0.1), (0.1, -0.05), (-0.08, 0.1), (0.2, 0.0)])
def test_the_axle_points_at_the_turning_centre_on_the_rear_axle_line(rover, axles, v, w):
    """Level ground: the turning centre is (0, R = v / w) on the rear axle's line; the front axle
    line passes through it, so tan theta = l / R, and every wheel rolls at w times its distance
    from it."""
    kin = RoverKinematics(rover)
    ik = kin.inverse(v, w)
    assert ik.steered_names == ('front_steering_joint',)
    length = axles.axle_distance
    theta = math.atan(length * w / v)
    assert ik.steering[0] == pytest.approx(theta, abs=1e-9)
    icr = np.array([0.0, v / w]) if w else None
    centres = rover.wheel_centres({axles.steering: theta})
    for k, rate in enumerate(ik.rolling_rate):
        expected = v if icr is None else math.copysign(
            w * np.linalg.norm(centres[k, :2] - icr), v)
        assert rate * rover.wheel_radius == pytest.approx(expected, abs=1e-9)
    # seed 001's steering law: the front point runs on a circle of curvature k = 1 / R_f, and
    # the angle the law holds there is asin(k l), the IK's angle
    if w:
        k = math.copysign(1.0 / math.hypot(v / w, length), w * v)
        assert steady_steering(k, length) == pytest.approx(theta, abs=1e-9)
    # and the forward kinematics return the command, with the front axle rolled too
    for roll in (0.0, 0.15):
        q = {axles.steering: float(ik.steering[0]), axles.roll: roll}
        ik2 = kin.inverse(v, w, q=q)
        fk = kin.forward(q, {wh.joint: r for wh, r in zip(rover.wheels, ik2.rolling_rate)})
        assert fk.twist == pytest.approx([v, 0.0, 0.0, 0.0, 0.0, w], abs=1e-6)


def test_a_turn_tighter_than_the_steering_bound_is_widened_and_in_place_is_held(rover):
    kin = RoverKinematics(rover)
    ik = kin.inverse(0.1, 0.5)               # R = 0.2 m: needs 68 deg, the bound is 0.60 rad
    assert ik.steering[0] == pytest.approx(0.60, abs=1e-6)
    assert ik.yaw_scale < 1.0 and ik.limited
    assert ik.w == pytest.approx(0.1 * math.tan(0.60) / 0.50, rel=1e-6)
    ik = kin.inverse(0.0, 0.3)               # it cannot turn in place: no motion, steering kept
    assert ik.hold or ik.yaw_scale == 0.0
    assert np.all(ik.rolling_rate == 0.0)


def stand(rover, course, **cfg):
    with RoverPlant(rover, Terrain(course), PlantConfig(**QUIET, **cfg)) as plant:
        plant.hold()
        plant.advance(1.5)
        truth, imu, q = plant.contacts(), plant.imu(noisy=False), plant.joint_positions()
    assert truth.in_contact.all() and truth.body_contacts == 0
    return truth, imu, q


STANCES = [
    ('flat:30', dict()),
    ('slope:20:6', dict(start_x=3.0)),
    ('slope:20:6', dict(start_x=3.0, start_yaw=1.2)),           # across the slope
    ('flat:1,bspline:saddle,flat:2', dict(start_x=2.3, start_y=0.3, start_yaw=0.785)),
    ('flat:1,bspline:saddle,flat:2', dict(start_x=2.0, start_y=-0.5, start_yaw=-0.6)),
]


@pytest.mark.slow
@pytest.mark.parametrize('course, cfg', STANCES)
def test_standing_the_quasi_static_loads_match_the_plant(rover, axles, course, cfg):
    """Every objective and the symmetry closure: normal forces within 10% of the weight of the
    plant's (seed 001's test of its static model), on slopes and twisted on a saddle (the roll
    joint turned); the closure against the optimisation closure reported."""
    truth, imu, q = stand(rover, course, **cfg)
    qs = QuasiStaticModel(rover)
    check_loads_match(rover, qs, truth, imu, q)
    up = up_from_quaternion(imu.orientation)
    eq = qs.equilibrium(q, truth.angle, up, load_per_unit_mass(up, imu.linear_acceleration))
    weight = rover.total_mass * GRAVITY
    closed = symmetry_closure(eq, axles.front, axles.rear)
    sol = TorqueOptimizer(qs, OptimizerSettings(objective='symmetry')).solve(eq)
    assert sol.status == 'optimal' and sol.broken == ''
    assert sol.normal == pytest.approx(closed.normal, abs=1e-6 * weight)
    assert np.max(np.abs(closed.normal - truth.normal_force)) < 0.1 * weight
    ratio = TorqueOptimizer(qs, OptimizerSettings(objective='min_friction_ratio')).solve(eq)
    vs_plant = np.max(np.abs(closed.normal - truth.normal_force)) / weight
    vs_ratio = np.max(np.abs(closed.normal - ratio.normal)) / weight
    print(f'{course} {cfg}: roll joint {math.degrees(q[axles.roll]):.1f} deg; symmetry vs '
          f'plant {100 * vs_plant:.1f}% of W, vs min_friction_ratio {100 * vs_ratio:.1f}% of '
          f'W; friction used {sol.friction_of_solution:.3f} (least possible '
          f'{ratio.required_friction:.3f})')
    # the closure can only need as much friction as the least-friction distribution, or more
    assert sol.friction_of_solution >= ratio.required_friction - 1e-4


def level_equilibrium(rover, pitch=0.0, roll=0.0):
    qs = QuasiStaticModel(rover)
    up = np.array([-math.sin(pitch), math.sin(roll) * math.cos(pitch),
                   math.cos(roll) * math.cos(pitch)])
    rho = qs.body_plane_contact_angles({}, up)        # the ground is the body's x-y plane
    return qs, qs.equilibrium({}, rho, up, load_per_unit_mass(up))


def test_the_closure_holds_its_five_equations_and_the_equilibrium(rover, axles):
    qs, eq = level_equilibrium(rover, pitch=math.radians(12), roll=math.radians(7))
    c = symmetry_closure(eq, axles.front, axles.rear)
    (f1, f2), (r1, r2) = axles.front, axles.rear
    assert np.max(np.abs(eq.residual(c.normal, c.traction, c.lateral))) < 1e-8
    assert c.traction[f1] == pytest.approx(c.traction[f2], abs=1e-9)
    assert c.traction[r1] == pytest.approx(c.traction[r2], abs=1e-9)
    assert c.lateral[f1] == pytest.approx(c.lateral[f2], abs=1e-9)
    assert c.lateral[r1] == pytest.approx(c.lateral[r2], abs=1e-9)
    front = (c.traction[f1] + c.traction[f2]) / (c.normal[f1] + c.normal[f2])
    rear = (c.traction[r1] + c.traction[r2]) / (c.normal[r1] + c.normal[r2])
    assert front == pytest.approx(rear, abs=1e-9) and front == pytest.approx(
        c.traction_coefficient, abs=1e-12)
    # on a tilted plane (contacts in the body's x-y plane) the common coefficient is the
    # weight along x over the weight along z: tan(pitch) / cos(roll)
    assert abs(c.traction_coefficient) == pytest.approx(
        math.tan(math.radians(12)) / math.cos(math.radians(7)), rel=1e-6)


def test_rolling_resistance_is_paid_by_the_wheel_torques(rover, axles):
    """c N_i against the travel on level ground: the wheels must push sum T = c W."""
    qs, eq = level_equilibrium(rover)
    weight = rover.total_mass * GRAVITY
    assert symmetry_closure(eq, axles.front, axles.rear).traction.sum() == pytest.approx(
        0.0, abs=1e-9)
    for c, direction in ((0.08, 1.0), (0.08, -1.0)):
        closed = symmetry_closure(with_rolling_resistance(eq, c, direction), axles.front,
                                  axles.rear)
        assert closed.traction.sum() == pytest.approx(direction * c * weight, rel=1e-6)
        assert closed.normal.sum() == pytest.approx(weight, rel=1e-6)
    with pytest.raises(ClosureError, match='>= 0'):
        with_rolling_resistance(eq, -0.1)


def test_the_closure_is_refused_where_it_does_not_apply(rover):
    six = load_rover('rocker_bogie_6w')
    with pytest.raises(OptimizerError, match='two-axle'):
        TorqueOptimizer(QuasiStaticModel(six), OptimizerSettings(objective='symmetry'))
    qs6 = QuasiStaticModel(six)
    with pytest.raises(ClosureError, match='four wheels'):
        symmetry_closure(qs6.equilibrium({}, np.zeros(6)), (0, 3), (2, 5))
    # on three wheels the roll joint cannot be held at all: no distribution, none published
    # as optimal
    qs, eq = level_equilibrium(rover)
    sol = TorqueOptimizer(qs, OptimizerSettings(objective='symmetry')).solve(
        eq, in_contact=[True, True, True, False])
    assert sol.status == 'relaxed' and sol.broken == 'equilibrium'


@pytest.mark.slow
def test_it_drives_an_s_curve_with_odometry_on_the_ground_truth(rover):
    """IK (the shared steering joint) + the wheel speed loop + FK odometry in the plant over
    the saddle (level ground and the other terrains: ``rover_bench kinematics --vehicle
    articulated_4w``): within 2% of the distance at the end."""
    from rover_control.tools.bench.kinematics import _plant, drive, Segment
    segments = [Segment('line', 0.5, v=0.1), Segment('arc', 1.2, v=0.1, w=0.1),
                Segment('line', 0.4, v=0.1), Segment('arc', 1.2, v=0.1, w=-0.1),
                Segment('line', 0.5, v=0.1)]
    for course, y in (('flat:1,bspline:saddle,flat:3', -0.3),):
        with _plant(rover, course, seed=1, start_y=y) as plant:
            r = drive(plant, RoverKinematics(rover), segments, max_time=200.0)
            heading = math.degrees(r.heading_error)
        print(f'{course}: {r.distance:.2f} m, final error {r.error_pct:.2f}%, largest '
              f'{r.max_error:.3f} m, z {r.z_error:.3f} m, heading {heading:.2f} deg')
        assert r.distance > 3.5
        assert r.error_pct < 2.0


@pytest.mark.slow
def test_the_full_stack_drives_it_over_a_step_a_ditch_and_a_slope(tmp_path):
    """The five nodes with ``vehicle`` set to it, unchanged (``stack_runs.run_course``)."""
    course = 'flat:0.4,step:0.06,flat:0.6,ditch:0.04:0.10,flat:0.6,slope:15:0.8,flat:0.3'
    summary = run_course(VEHICLE, course, 0.15, tmp_path, 'articulated')
    assert summary['outcome'] == 'crossed', summary
    assert 0.0 < summary['peak_torque_Nm'] <= load_rover(VEHICLE).wheel_torque_limit
    assert summary['odometry_error_pct'] < 2.0
