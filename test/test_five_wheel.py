"""The five-wheel four-bar-fork rover of seed 000 (config/vehicles/four_bar_fork_5w.yaml): its
file against the fork design, its turning line, its stance in the plant against the
quasi-static model, skid steering, odometry on a square and the full stack over obstacles."""

import numpy as np
import pytest
from stack_runs import run_course
from test_torque_optimizer import check_loads_match, stand   # shared with the 6-wheel

from rover_control.control.kinematics import RoverKinematics
from rover_control.model.description import load_rover
from rover_control.optimization.quasi_static import QuasiStaticModel
from rover_control.optimization.torque_optimizer import TorqueOptimizer
from rover_control.vehicles import four_bar as fb
from rover_control.vehicles import layout_of

pytestmark = pytest.mark.slow

VEHICLE = 'four_bar_fork_5w'


@pytest.fixture(scope='module')
def rover():
    return load_rover(VEHICLE)


def xz(v):
    return np.array([v[0], v[2]])


def loop_gap(rover, q: dict, side: str) -> float:
    """m between C on the coupler and C on the rocker of a side's fork at joint angles q."""
    loop = next(c for c in rover.constraints if c.name == f'{side}_fork_loop')
    poses = rover.link_poses(q)
    ca = poses[f'{side}_coupler'] @ np.append(loop.point_a, 1.0)
    cb = poses[f'{side}_rocker'] @ np.append(loop.point_b, 1.0)
    return float(np.linalg.norm(ca - cb))


def test_the_file_builds_the_chosen_fork_at_its_standing_pose(rover):
    pose = fb.fork_pose(fb.nominal_input())
    pts = pose.points
    j = rover.joints
    a, d = xz(j['left_crank_joint'].xyz), xz(j['left_rocker_joint'].xyz)
    assert d - a == pytest.approx(pts['D'] - pts['A'], abs=1e-4)
    assert xz(j['left_coupler_joint'].xyz) == pytest.approx(pts['B'] - pts['A'], abs=1e-4)
    assert xz(j['front_left_wheel_joint'].xyz) == pytest.approx(pts['X'] - pts['B'], abs=1e-4)
    loop = next(c for c in rover.constraints if c.name == 'left_fork_loop')
    assert xz(loop.point_a) == pytest.approx(pts['C'] - pts['B'], abs=1e-4)
    assert xz(loop.point_b) == pytest.approx(pts['C'] - pts['D'], abs=1e-4)
    # the crank's limits are the design's mechanical stop, measured from the standing pose
    lo, hi = fb.stops()['from_p0']['A']
    assert (j['left_crank_joint'].lower, j['left_crank_joint'].upper) == pytest.approx(
        (lo, hi), abs=1e-4)
    # and the loops close at C at zero joint angles (the pose the plant spawns in)
    assert loop_gap(rover, {}, 'left') < 1e-4 and loop_gap(rover, {}, 'right') < 1e-4


def test_it_skid_turns_about_its_middle_wheels_the_load_weighted_median(rover):
    """four_bar_fork.py: the lateral friction forces of a turn in place balance on the line
    where the level-ground loads ahead and behind are equal."""
    qs = QuasiStaticModel(rover)
    sol = TorqueOptimizer(qs).solve(qs.equilibrium({}, np.zeros(5)))
    x = rover.wheel_centres()[:, 0]
    order = np.argsort(x)
    cumulative = np.cumsum(sol.normal[order]) / sol.normal.sum()
    median_x = x[order][np.searchsorted(cumulative, 0.5)]
    layout = layout_of(rover)
    assert layout.skid_steered and not layout_of(load_rover('rocker_bogie_6w')).skid_steered
    assert median_x == pytest.approx(layout.turning_centre_x(rover.wheel_centres()), abs=1e-9)
    assert median_x == pytest.approx(0.0, abs=1e-9)           # base_link is on that line


def test_skid_steering_inverse_and_forward_kinematics(rover):
    kin = RoverKinematics(rover)
    y = rover.wheel_centres()[:, 1]
    for v, w in ((0.0, 0.5), (0.1, -0.3), (0.05, 0.0)):
        ik = kin.inverse(v, w)
        assert ik.steering.size == 0
        # every wheel runs at the forward speed of its contact about the turning line
        assert ik.rolling_rate == pytest.approx((v - w * y) / rover.wheel_radius, abs=1e-9)
        fk = kin.forward({}, {wh.joint: r for wh, r in zip(rover.wheels, ik.rolling_rate)})
        assert fk.twist == pytest.approx([v, 0.0, 0.0, 0.0, 0.0, w], abs=1e-6)
        # the wheels off the line slide sideways by design: no residual counts it as slip
        assert np.max(fk.residual_norm) < 1e-6


@pytest.mark.parametrize('course,start_x', [
    ('flat:30', 0.0),
    ('slope:20:6', 3.0),
    ('flat:0.3,step:0.08,flat:3', 0.0),       # front wheels up on an 8 cm step
])
def test_standing_the_quasi_static_loads_match_the_plant(rover, course, start_x):
    truth, imu, q = stand(rover, course, start_x, 1.5)
    if 'step' in course:      # really straddling: the forks' cranks have turned the wheels up
        assert q['left_crank_joint'] < -0.1 and q['right_crank_joint'] < -0.1
    else:                     # the back leg's spring holds it near its standing angle
        assert abs(q['back_leg_joint']) < 0.03
    check_loads_match(rover, QuasiStaticModel(rover), truth, imu, q)
    # the loops stay closed: C on the coupler and on the rocker within 1 mm
    assert loop_gap(rover, q, 'left') < 1e-3 and loop_gap(rover, q, 'right') < 1e-3


def test_odometry_on_a_2m_square(rover):
    """IK + a wheel speed loop + FK odometry (IMU heading) in the plant, in-place turns by skid
    steering: at most 5% of the distance at the end (the issue's figure for skid steering);
    the heading drift per metre and the largest error on the way are reported."""
    from rover_control.tools.bench.kinematics import _plant, drive, square
    with _plant(rover, 'flat:30', seed=1, start_y=-1.0) as plant:
        r = drive(plant, RoverKinematics(rover), square(2.0, v=0.3))
    print(f'2 m square: {r.distance:.2f} m, final error {r.error_pct:.2f}%, largest on the way '
          f'{r.max_error:.3f} m, heading drift {r.heading_drift_deg_per_m:.3f} deg/m (IMU), '
          f'{r.alt_heading_drift_deg_per_m:.3f} deg/m (wheels alone)')
    assert r.distance > 7.5
    assert r.error_pct < 5.0
    assert r.max_error < 0.05 * r.distance
    assert r.heading_drift_deg_per_m < 0.1


def test_the_full_stack_drives_it_over_a_step_a_ditch_and_a_slope(tmp_path):
    """The five nodes with ``vehicle`` set to it, unchanged (``stack_runs.run_course``)."""
    course = 'flat:0.4,step:0.05,flat:0.6,ditch:0.03:0.07,flat:0.6,slope:15:0.8,flat:0.3'
    summary = run_course(VEHICLE, course, 0.08, tmp_path, 'five_wheel')
    assert summary['outcome'] == 'crossed', summary
    assert 0.0 < summary['peak_torque_Nm'] <= load_rover(VEHICLE).wheel_torque_limit
    assert summary['distance_m'] == pytest.approx(summary['finish_x_m'], abs=0.15)


def test_a_spring_only_on_a_passive_joint_and_never_negative():
    import copy

    import yaml

    from rover_control.model.description import RoverConfigError, rover_from_dict
    from rover_control.model.resources import vehicle_path
    with open(vehicle_path(VEHICLE), encoding='utf-8') as f:
        cfg = yaml.safe_load(f)
    leg = next(e for e in cfg['links'] if e['name'] == 'back_leg')
    assert rover_from_dict(cfg).joints['back_leg_joint'].sprung
    bad = copy.deepcopy(cfg)
    next(e for e in bad['links'] if e['name'] == 'back_leg')['joint']['stiffness'] = -1.0
    with pytest.raises(RoverConfigError, match='stiffness'):
        rover_from_dict(bad)
    bad = copy.deepcopy(cfg)
    wheel = next(e for e in bad['links'] if e['name'] == 'back_wheel')
    wheel['joint']['stiffness'] = leg['joint']['stiffness']
    with pytest.raises(RoverConfigError, match='only a passive joint'):
        rover_from_dict(bad)
