"""Kinematics (seed 002 sections 4-5) against hand-computed closed forms, and odometry.

The closed forms use the rocker_bogie_6w.yaml numbers (checked first): corner wheels and steering
axes at x = +-0.26 m, middle wheels at x = 0, all at y = +-0.215 m, wheel radius 0.06 m, so the
turning-centre line is x_c = 0. For a left turn of radius R = v / w the seed 002 steering angle
of a corner wheel at (x, y) is atan(x / (R - y)) and its speed |w| * hypot(x, R - y).
"""

import math

import numpy as np
import pytest

from rover_control.control.kinematics import (CommandLimits, CommandShaper, FKNoise,
                                              KinematicsError, Odometry, rotation_from_attitude,
                                              RoverKinematics, steering_settled,
                                              wheel_ground_speeds)
from rover_control.estimation.body_velocity import BodyVelocity
from rover_control.model.spatial import yaw_of

X, Y, R_W = 0.26, 0.215, 0.06     # rocker_bogie_6w.yaml: corner x, half track, wheel radius
TOL = 1e-6
# steered-wheel order: front_left, rear_left, front_right, rear_right
# wheel order: front_left, middle_left, rear_left, front_right, middle_right, rear_right


@pytest.fixture(scope='module')
def kin(model):
    return RoverKinematics(model)


def rates_dict(model, ik):
    """Wheel-joint rate dict of an IK result."""
    return {w.joint: float(ik.rolling_rate[k]) for k, w in enumerate(model.wheels)}


def steering_dict(kin, ik):
    return dict(zip(kin.steering_joints, (float(a) for a in ik.steering)))


def test_the_closed_forms_use_the_config_geometry(model, kin):
    centres = model.wheel_centres()
    assert centres[:, 0] == pytest.approx([X, 0.0, -X, X, 0.0, -X])
    assert centres[:, 1] == pytest.approx([Y, Y, Y, -Y, -Y, -Y])
    assert model.wheel_radius == R_W
    frames = model.joint_frames()
    for w in model.steered_wheels:      # steering axes vertical, through the wheel centres
        origin, axis = frames[w.steering]
        assert axis == pytest.approx([0.0, 0.0, 1.0])
        assert origin[:2] == pytest.approx(centres[model.wheel_names.index(w.name)][:2])
    assert kin.turning_centre_x() == pytest.approx(0.0)
    assert kin.steered_names == ('front_left', 'rear_left', 'front_right', 'rear_right')


def _turn_case(v, w):
    """Expected (steering FL, RL, FR, RR; six rolling rates) for a turn with v != 0 (seed 002
    psi = atan((x_i - x_c) / (R -/+ l_i)), the forward-facing branch, speed along it)."""
    r = v / w
    psi = [math.atan(X / (r - Y)), math.atan(-X / (r - Y)),
           math.atan(X / (r + Y)), math.atan(-X / (r + Y))]

    # signed speed of each wheel along its (forward-facing) heading: the velocity (IK-1)
    # (v - w y, w x) dotted with (cos psi, sin psi)
    def along(x, y, p):
        return (v - w * y) * math.cos(p) + w * x * math.sin(p)
    speeds = [along(X, Y, psi[0]), v - w * Y, along(-X, Y, psi[1]),
              along(X, -Y, psi[2]), v + w * Y, along(-X, -Y, psi[3])]
    return psi, [s / R_W for s in speeds]


# (name, v, w, steering FL RL FR RR, six rolling rates, flipped FL RL FR RR)
IK_TABLE = [
    ('straight', 0.3, 0.0, [0.0] * 4, [0.3 / R_W] * 6, [False] * 4),
    ('reverse', -0.3, 0.0, [0.0] * 4, [-0.3 / R_W] * 6, [True] * 4),
    ('left R=1', 0.5, 0.5,
     [math.atan(X / (1 - Y)), -math.atan(X / (1 - Y)), math.atan(X / (1 + Y)),
      -math.atan(X / (1 + Y))],
     [0.5 * math.hypot(X, 1 - Y) / R_W, 0.5 * (1 - Y) / R_W, 0.5 * math.hypot(X, 1 - Y) / R_W,
      0.5 * math.hypot(X, 1 + Y) / R_W, 0.5 * (1 + Y) / R_W, 0.5 * math.hypot(X, 1 + Y) / R_W],
     [False] * 4),
    ('left R=0.5', 0.25, 0.5, *_turn_case(0.25, 0.5), [False] * 4),
    ('left R=3', 0.3, 0.1, *_turn_case(0.3, 0.1), [False] * 4),
    ('right R=1', 0.5, -0.5,
     [-math.atan(X / (1 + Y)), math.atan(X / (1 + Y)), -math.atan(X / (1 - Y)),
      math.atan(X / (1 - Y))],
     [0.5 * math.hypot(X, 1 + Y) / R_W, 0.5 * (1 + Y) / R_W, 0.5 * math.hypot(X, 1 + Y) / R_W,
      0.5 * math.hypot(X, 1 - Y) / R_W, 0.5 * (1 - Y) / R_W, 0.5 * math.hypot(X, 1 - Y) / R_W],
     [False] * 4),
    ('right R=0.4', 0.2, -0.5, *_turn_case(0.2, -0.5), [False] * 4),
    # R = 0.2 m is inside the track (R < l): the inner wheels' points move backward, the
    # corner wheels flip (their forward-facing angle would be beyond the 1.6 rad limit)
    ('left R=0.2 inside the track', 0.1, 0.5, *_turn_case(0.1, 0.5), [True, True, False, False]),
    # reversing along a left-yawing arc: R = -1, the centre on the right
    ('reverse R=-1', -0.5, 0.5, *_turn_case(-0.5, 0.5), [True] * 4),
    # in place: the corner wheels tangent to the circle about the centre, the middle wheels
    # counter-rotating; the left ones roll backward (flipped), the right ones forward
    ('in place left', 0.0, 1.0,
     [-math.atan(X / Y), math.atan(X / Y), math.atan(X / Y), -math.atan(X / Y)],
     [-math.hypot(X, Y) / R_W, -Y / R_W, -math.hypot(X, Y) / R_W,
      math.hypot(X, Y) / R_W, Y / R_W, math.hypot(X, Y) / R_W],
     [True, True, False, False]),
    ('in place right', 0.0, -1.0,
     [-math.atan(X / Y), math.atan(X / Y), math.atan(X / Y), -math.atan(X / Y)],
     [math.hypot(X, Y) / R_W, Y / R_W, math.hypot(X, Y) / R_W,
      -math.hypot(X, Y) / R_W, -Y / R_W, -math.hypot(X, Y) / R_W],
     [False, False, True, True]),
]


@pytest.mark.parametrize('name, v, w, steering, rates, flipped', IK_TABLE,
                         ids=[c[0] for c in IK_TABLE])
def test_ik_matches_the_closed_form(kin, name, v, w, steering, rates, flipped):
    ik = kin.inverse(v, w)
    assert ik.steering == pytest.approx(steering, abs=TOL)
    assert ik.rolling_rate == pytest.approx(rates, abs=TOL)
    assert ik.flipped.tolist() == flipped
    assert (ik.v, ik.w) == pytest.approx((v, w), abs=TOL)
    assert not ik.limited and not ik.hold


def test_inside_the_track_turn_is_the_seed_002_atan_branch(kin):
    # seed 002's psi = atan((x - x_c) / (R - l)) lands directly on the flipped angle
    ik = kin.inverse(0.1, 0.5)
    assert ik.steering[0] == pytest.approx(math.atan(X / (0.2 - Y)), abs=TOL)
    assert ik.steering[0] < 0.0                  # points right, rolling backward
    assert ik.rolling_rate[0] < 0.0 and ik.rolling_rate[1] < 0.0   # inner middle wheel backs


@pytest.mark.parametrize('v, w', [(0.3, 0.0), (0.5, 0.5), (0.25, 0.5), (0.2, -0.5), (0.1, 0.5),
                                  (-0.5, 0.5), (0.0, 1.0), (0.0, -0.7), (-0.2, -0.3)])
def test_fk_of_ik_returns_the_command(kin, model, v, w):
    ik = kin.inverse(v, w)
    fk = kin.forward(steering_dict(kin, ik), rates_dict(model, ik))
    # base_link origin velocity: (v, -w x_c, 0) with x_c = 0; angular (0, 0, w)
    assert fk.twist == pytest.approx([v, 0.0, 0.0, 0.0, 0.0, w], abs=TOL)
    assert fk.residual_rms < TOL
    assert fk.ground_speed == pytest.approx(fk.rolling_speed, abs=TOL)
    assert np.all(np.linalg.eigvalsh(fk.covariance) > 0.0)     # never zero, positive definite


def test_fk_of_ik_with_the_suspension_articulated(kin, model):
    # Both bogies pitched alike, rockers level: the middle wheels stay on one axle line, moved
    # back, so x_c != 0 and the base_link origin slides sideways at -w x_c (IK-1 at p = 0).
    # The steering axes on the bogies are tilted: the IK roots handle it exactly.
    q = {'left_bogie_joint': 0.3, 'right_bogie_joint': 0.3}
    v, w = 0.3, 0.6
    ik = kin.inverse(v, w, q=q)
    x_c = ik.x_c
    assert x_c < -0.005                          # the middle wheels moved back
    fk = kin.forward({**q, **steering_dict(kin, ik)}, rates_dict(model, ik))
    assert fk.twist == pytest.approx([v, -w * x_c, 0.0, 0.0, 0.0, w], abs=TOL)
    assert fk.residual_rms < TOL


def test_fk_of_ik_with_misaligned_middle_wheels_shows_their_scrub(kin, model):
    # The differential tilts the rockers oppositely: the middle wheels are no longer on one
    # axle line, so no turning centre suits both (seed 002 takes the mean of their x). They
    # scrub sideways; FK's residual says so, on them, laterally.
    q = {'left_rocker_joint': 0.12, 'right_rocker_joint': -0.12, 'left_bogie_joint': 0.3,
         'right_bogie_joint': 0.25}
    ik = kin.inverse(0.3, 0.6, q=q)
    fk = kin.forward({**q, **steering_dict(kin, ik)}, rates_dict(model, ik))
    middle = [model.wheel_names.index('middle_left'), model.wheel_names.index('middle_right')]
    assert set(np.argsort(fk.residual_norm)[-2:]) == set(middle)
    lateral = np.abs(fk.residual[middle, 1])
    assert np.all(lateral > 0.5 * fk.residual_norm[middle])
    assert fk.twist[0] == pytest.approx(0.3, abs=1e-3)
    assert fk.twist[5] == pytest.approx(0.6, abs=1e-2)


def test_rep103_signs(kin, model):
    ik = kin.inverse(0.3, 0.5)                   # positive angular.z: a left turn
    fl, rl, fr, rr = ik.steering
    assert fl > 0.0 and fr > 0.0                 # front wheels point left (rotate about +z)
    assert rl < 0.0 and rr < 0.0                 # rear wheels steer the other way
    left = ik.rolling_rate[:3]
    right = ik.rolling_rate[3:]
    assert np.all(left < right)                  # the outside (right) wheels run faster
    # FK: right wheels faster than the left, corners steered as above -> positive yaw rate
    fk = kin.forward(steering_dict(kin, ik), rates_dict(model, ik))
    assert fk.twist[5] > 0.0


def test_zero_command_holds_the_steering(kin):
    current = np.array([0.3, -0.2, 0.1, 0.0])
    for v, w in ((0.0, 0.0), (1e-9, 0.0), (0.0, -1e-9)):
        ik = kin.inverse(v, w, current_steering=current)
        assert ik.hold
        assert ik.steering == pytest.approx(current)
        assert ik.rolling_rate == pytest.approx([0.0] * 6)
    # without a current angle: the steering joints' angles in q
    q = {'front_left_steering_joint': 0.4}
    assert kin.inverse(0.0, 0.0, q=q).steering == pytest.approx([0.4, 0.0, 0.0, 0.0])


def test_tiny_commands_never_divide_by_zero(kin):
    for v, w in ((1e-5, 0.0), (0.0, 1e-5), (1e-5, 1e-5), (-1e-5, 1e-5), (1e-300, 1e-300)):
        ik = kin.inverse(v, w)
        assert np.all(np.isfinite(ik.steering)) and np.all(np.isfinite(ik.rolling_rate))


def test_flip_prefers_the_angle_nearer_the_current_steering(kin):
    # R chosen so that the front-left wheel wants psi = 1.55 rad: both 1.55 and 1.55 - pi
    # (-1.59) are inside the +-1.6 rad limits
    w = 1.0
    v = Y + X / math.tan(1.55)
    near_plus = kin.inverse(v, w, current_steering=[1.5, -1.5, 0.0, 0.0])
    assert near_plus.steering[0] == pytest.approx(1.55, abs=TOL)
    assert near_plus.steering[1] == pytest.approx(-1.55, abs=TOL)
    assert not near_plus.flipped[0]
    near_minus = kin.inverse(v, w, current_steering=[-1.5, 1.5, 0.0, 0.0])
    assert near_minus.steering[0] == pytest.approx(1.55 - math.pi, abs=TOL)
    assert near_minus.steering[1] == pytest.approx(math.pi - 1.55, abs=TOL)
    assert near_minus.flipped[0] and near_minus.flipped[1]
    # the same wheel motion: speed reversed with the heading
    assert near_minus.rolling_rate[0] == pytest.approx(-near_plus.rolling_rate[0], abs=TOL)
    assert near_minus.rolling_rate[3:] == pytest.approx(near_plus.rolling_rate[3:], abs=TOL)


def test_steering_limit_widens_the_turn(kin, model):
    limits = ([-0.5] * 4, [0.5] * 4)
    v, w = 0.5, 1.0                              # R = 0.5: front-left wants 42 degrees
    ik = kin.inverse(v, w, steering_limits=limits)
    # the largest yaw rate for which the front-left wheel fits: tan(0.5) = 0.26 kw / (v - 0.215
    # kw)  ->  k = 0.5 tan(0.5) / (0.26 + 0.215 tan(0.5))
    k = 0.5 * math.tan(0.5) / (X + Y * math.tan(0.5))
    assert ik.yaw_scale == pytest.approx(k, abs=TOL)
    assert ik.w == pytest.approx(k * w, abs=TOL)
    assert ik.v == pytest.approx(v)
    assert ik.steering[0] == pytest.approx(0.5, abs=TOL)
    assert np.all(ik.steering <= 0.5) and np.all(ik.steering >= -0.5)
    assert ik.limited
    # every wheel still shares the one turning centre: FK recovers the widened command
    fk = kin.forward(steering_dict(kin, ik), rates_dict(model, ik))
    assert fk.twist == pytest.approx([v, 0.0, 0.0, 0.0, 0.0, k * w], abs=TOL)
    assert fk.residual_rms < TOL


def test_in_place_turn_beyond_the_steering_limits_stops(kin):
    ik = kin.inverse(0.0, 1.0, steering_limits=([-0.5] * 4, [0.5] * 4),
                     current_steering=[0.1, 0.0, 0.0, 0.0])
    assert ik.hold and ik.yaw_scale == 0.0
    assert ik.rolling_rate == pytest.approx([0.0] * 6)
    assert ik.steering == pytest.approx([0.1, 0.0, 0.0, 0.0])


def test_wheel_speed_limit_scales_the_whole_command(kin, model):
    ik = kin.inverse(2.0, 0.0)
    assert ik.speed_scale == pytest.approx(model.wheel_max_speed * R_W / 2.0)
    assert ik.rolling_rate == pytest.approx([model.wheel_max_speed] * 6)
    turn = kin.inverse(1.0, 1.0)                 # R = 1: outer corners are the fastest
    free = kin.inverse(0.1, 0.1)
    assert np.max(np.abs(turn.rolling_rate)) == pytest.approx(model.wheel_max_speed)
    assert turn.steering == pytest.approx(free.steering, abs=TOL)      # same geometry
    assert turn.w / turn.v == pytest.approx(1.0)
    assert turn.rolling_rate / turn.rolling_rate[3] == pytest.approx(
        free.rolling_rate / free.rolling_rate[3])


def test_contact_angles_command_the_ground_speed(kin):
    rho = math.radians(20.0)
    level = kin.inverse(0.3, 0.0, contact_angles=[rho] * 6)
    # body level, ground rising 20 degrees under every wheel: roll 1/cos faster along it
    assert level.rolling_rate == pytest.approx([0.3 / (R_W * math.cos(rho))] * 6, abs=TOL)
    # on a uniform 20 degree slope the body pitches nose up (REP 103 pitch -20 degrees): the
    # ground is parallel to base_link, so no correction
    pitched = rotation_from_attitude(_rot_y(-rho))
    slope = kin.inverse(0.3, 0.0, contact_angles=[rho] * 6, attitude=pitched)
    assert slope.rolling_rate == pytest.approx([0.3 / R_W] * 6, abs=TOL)
    # unknown (NaN) for one wheel: that wheel uncorrected
    mixed = kin.inverse(0.3, 0.0, contact_angles=[rho, np.nan, rho, rho, rho, rho])
    assert mixed.rolling_rate[1] == pytest.approx(0.3 / R_W, abs=TOL)


def _rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@pytest.mark.parametrize('bad', [dict(v=math.nan, w=0.0), dict(v=0.1, w=math.inf),
                                 dict(v='fast', w=0.0)])
def test_ik_rejects_non_finite_commands(kin, bad):
    with pytest.raises(KinematicsError):
        kin.inverse(bad['v'], bad['w'])


def test_ik_rejects_malformed_arrays(kin):
    with pytest.raises(KinematicsError, match='6 values'):
        kin.inverse(0.1, 0.0, contact_angles=[0.0] * 5)
    with pytest.raises(KinematicsError, match='4 finite'):
        kin.inverse(0.1, 0.0, current_steering=[0.0, math.nan, 0.0, 0.0])


# --------------------------------------------------------------------------------------------
# Forward kinematics
# --------------------------------------------------------------------------------------------

def test_fk_straight_closed_form(kin, model):
    omega = 4.0
    fk = kin.forward({}, {w.joint: omega for w in model.wheels})
    assert fk.twist == pytest.approx([omega * R_W, 0, 0, 0, 0, 0], abs=TOL)


def test_fk_body_pitching_on_still_wheels(kin):
    # wheels still, both rocker joints turning at -p relative to the body: the body pitches at
    # +p about its y axis (the passive-joint columns of the wheel Jacobians)
    p = 0.2
    fk = kin.forward({}, {'left_rocker_joint': -p, 'right_rocker_joint': -p})
    assert fk.twist == pytest.approx([0, 0, 0, 0, p, 0], abs=TOL)
    assert fk.residual_rms < TOL


def test_fk_residual_flags_the_slipping_wheel(kin, model):
    ik = kin.inverse(0.3, 0.0)
    rates = rates_dict(model, ik)
    rates['middle_right_wheel_joint'] += 2.0     # spinning: 0.12 m/s too fast
    fk = kin.forward({}, rates)
    assert int(np.argmax(fk.residual_norm)) == model.wheel_names.index('middle_right')
    assert fk.residual_rms > 0.01
    assert fk.chi2_dof > 100.0
    clean = kin.forward({}, rates_dict(model, ik))
    # disagreeing wheels inflate the covariance
    assert np.trace(fk.covariance) > 100.0 * np.trace(clean.covariance)


def test_robust_fk_ignores_one_spinning_wheel(kin, model):
    ik = kin.inverse(0.3, 0.2)
    rates = rates_dict(model, ik)
    q = steering_dict(kin, ik)
    rates['front_left_wheel_joint'] += 5.0       # spinning on a loose patch: +0.3 m/s
    robust = kin.forward(q, rates)
    plain = kin.forward(q, rates, robust=False)
    truth = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.2])
    assert np.abs(robust.twist - truth).max() < 1e-3
    assert np.abs(plain.twist - truth).max() > 0.02            # least squares is dragged
    assert robust.wheel_weights[0] < 0.05 and np.all(robust.wheel_weights[1:] == 1.0)
    assert int(np.argmax(robust.residual_norm)) == 0           # and the residual names it
    assert robust.residual_norm[0] == pytest.approx(5.0 * R_W, rel=0.01)


def test_fk_fuses_the_gyro(kin, model):
    ik = kin.inverse(0.3, 0.4)
    rates = rates_dict(model, ik)
    q = steering_dict(kin, ik)
    noise = FKNoise(wheel_rate_noise=0.005, gyro_noise=0.002)
    fused = kin.forward(q, rates, gyro=[0.0, 0.0, 0.4], noise=noise)
    assert fused.twist == pytest.approx([0.3, 0, 0, 0, 0, 0.4], abs=TOL)
    wheels_only = kin.forward(q, rates, noise=noise)
    assert fused.covariance[5, 5] < wheels_only.covariance[5, 5]
    with pytest.raises(KinematicsError):
        kin.forward(q, rates, gyro=[0.0, math.nan, 0.0])


def test_fk_columns_agree_with_the_geometry_point_jacobian(kin, model):
    # wheel_ground_speeds vs an independent evaluation with RoverModel.point_jacobian
    rng = np.random.default_rng(3)
    q = {n: float(rng.uniform(-0.3, 0.3)) for n in model.movable_joints}
    qdot = {n: float(rng.uniform(-0.5, 0.5)) for n in model.joints_of_kind('passive')
            + model.joints_of_kind('steering')}
    twist = rng.uniform(-0.5, 0.5, 6)
    attitude = rotation_from_attitude([0.05, -0.1, 0.3, 0.95])
    rho = rng.uniform(-0.3, 0.3, 6)
    speeds = wheel_ground_speeds(model, q, twist, contact_angles=rho, attitude=attitude,
                                 qdot=qdot)
    geo = kin.contact_geometry(q, attitude=attitude, contact_angles=rho)
    poses = model.link_poses(q)
    names = model.movable_joints
    rates = np.array([qdot.get(n, 0.0) for n in names])
    for k, wheel in enumerate(model.wheels):
        point = geo.point[k]
        local = np.linalg.inv(poses[wheel.link]) @ np.append(point, 1.0)
        jac = model.point_jacobian(wheel.link, local[:3], q)
        vel = twist[:3] + np.cross(twist[3:], point) + jac @ rates
        assert speeds[k] == pytest.approx(vel @ geo.tangent[k], abs=1e-12)
        # the contact frame: normal and tangent unit, both perpendicular to the axle
        assert np.linalg.norm(geo.normal[k]) == pytest.approx(1.0)
        assert geo.tangent[k] @ geo.axle[k] == pytest.approx(0.0, abs=1e-12)
        assert geo.normal[k] @ geo.axle[k] == pytest.approx(0.0, abs=1e-12)


def test_contact_angle_sign_matches_the_plant_convention(kin):
    # ground rising ahead (+rho): the contact point moves ahead of the bottom of the wheel and
    # the rolling tangent points up the slope
    rho = math.radians(15.0)
    geo = kin.contact_geometry({}, contact_angles=[rho] * 6)
    assert geo.point[0, 0] - geo.centre[0, 0] == pytest.approx(R_W * math.sin(rho))
    assert geo.tangent[0] == pytest.approx([math.cos(rho), 0.0, math.sin(rho)])


def test_fk_up_a_bump_with_contact_angles(kin, model):
    # Level body, every wheel on ground rising at rho and rolling at omega: the rover climbs
    # along the tangent, (r omega cos rho, 0, r omega sin rho)
    rho, omega = math.radians(10.0), 5.0
    fk = kin.forward({}, {w.joint: omega for w in model.wheels}, contact_angles=[rho] * 6)
    assert fk.twist == pytest.approx([R_W * omega * math.cos(rho), 0.0,
                                      R_W * omega * math.sin(rho), 0.0, 0.0, 0.0], abs=TOL)


# --------------------------------------------------------------------------------------------
# Odometry
# --------------------------------------------------------------------------------------------

def _yaw_quat(yaw):
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


@pytest.mark.parametrize('heading', ['imu', 'fk'])
def test_odometry_integrates_a_circle(kin, model, heading):
    v, w, dt, duration = 0.3, 0.5, 0.002, 3.0
    ik = kin.inverse(v, w)
    q, rates = steering_dict(kin, ik), rates_dict(model, ik)
    odom = Odometry(heading_source=heading)
    yaw0 = 0.7                                   # the IMU's yaw at the start is arbitrary
    state = None
    for i in range(int(round(duration / dt)) + 1):
        t = i * dt
        fk = kin.forward(q, rates, gyro=[0.0, 0.0, w])
        state = odom.update(t, fk, attitude=_yaw_quat(yaw0 + w * t))
    radius = v / w
    expected = [radius * math.sin(w * duration), radius * (1.0 - math.cos(w * duration)), 0.0]
    assert state.position == pytest.approx(expected, abs=1e-5)
    assert yaw_of(state.rotation) == pytest.approx(w * duration, abs=1e-9)
    assert state.distance == pytest.approx(v * duration, rel=1e-6)
    cov = state.pose_covariance
    assert np.all(np.linalg.eigvalsh(cov) > 0.0)
    assert cov[0, 0] > 0.0 and cov[5, 5] > 0.0


def test_odometry_yaw_is_continuous_when_the_imu_arrives_late(kin, model):
    w, dt = 0.5, 0.01
    ik = kin.inverse(0.0, w)
    q, rates = steering_dict(kin, ik), rates_dict(model, ik)
    fk = kin.forward(q, rates)
    odom = Odometry(heading_source='imu')
    for i in range(50):                  # no IMU yet: yaw from the FK, tilt unknown
        state = odom.update(i * dt, fk)
    assert yaw_of(state.rotation) == pytest.approx(w * 49 * dt, abs=1e-9)
    assert state.pose_covariance[3, 3] > 0.01
    yaw_before = yaw_of(state.rotation)
    for i in range(50, 60):              # the IMU reports an unrelated absolute yaw
        state = odom.update(i * dt, fk, attitude=_yaw_quat(2.0 + w * (i - 50) * dt))
        if i == 50:   # continues from the FK-integrated yaw
            assert yaw_of(state.rotation) == pytest.approx(yaw_before + w * dt, abs=1e-9)
    assert yaw_of(state.rotation) == pytest.approx(yaw_before + w * 10 * dt, abs=1e-9)
    assert state.pose_covariance[3, 3] == pytest.approx(0.002 ** 2)


def test_odometry_climbs_in_3d(kin, model):
    # nose up 10 degrees (REP 103 pitch -10 degrees), driving straight along the body x
    pitch = math.radians(-10.0)
    att = rotation_from_attitude(_rot_y(pitch))
    omega = 5.0
    odom = Odometry()
    state = None
    for i in range(101):
        fk = kin.forward({}, {w.joint: omega for w in model.wheels}, attitude=att)
        state = odom.update(i * 0.01, fk, attitude=att)
    d = R_W * omega * 1.0
    assert state.position == pytest.approx([d * math.cos(pitch), 0.0, -d * math.sin(pitch)],
                                           abs=1e-9)


def test_odometry_covariance_grows_with_distance_and_gaps_are_not_integrated(kin, model):
    ik = kin.inverse(0.3, 0.0)
    rates = rates_dict(model, ik)
    odom = Odometry(heading_source='fk', max_gap=0.5)
    variances = []
    for i in range(50):
        fk = kin.forward({}, rates)
        variances.append(odom.update(i * 0.01, fk).pose_covariance[1, 1])
    assert all(b > a for a, b in zip(variances[5:], variances[6:]))   # heading error grows
    x_before = odom.state.position[0]
    odom.update(0.49 + 2.0, kin.forward({}, rates))                   # a 2 s gap
    assert odom.state.position[0] == pytest.approx(x_before)
    odom.update(0.49 + 2.01, kin.forward({}, rates))
    assert odom.state.position[0] == pytest.approx(x_before + 0.003, abs=1e-9)


def test_odometry_integrates_a_fresh_body_velocity_estimate_else_the_fk(kin, model):
    # the wheels say 0.3 m/s; the estimate (the traction controller's filter) says 0.2 m/s and
    # a little sideways: the odometry integrates the estimate while it is fresh, with its
    # covariance, and the FK once it is older than velocity_timeout
    pitch = math.radians(-10.0)
    att = rotation_from_attitude(_rot_y(pitch))
    fk = kin.forward({}, rates_dict(model, kin.inverse(0.3, 0.0)), attitude=att)
    cov = np.diag([4e-6, 1e-6, 1e-6])
    odom = Odometry(velocity_timeout=0.1)
    for i in range(101):
        t = i * 0.01
        est = BodyVelocity(t - 0.01, np.array([0.2, 0.01, 0.0]), cov)   # one period behind
        state = odom.update(t, fk, attitude=att, velocity=est)
    assert odom.source == 'estimate'
    # one second at the estimate's velocity, rotated by the attitude
    assert state.position == pytest.approx(
        [0.2 * math.cos(pitch), 0.01, -0.2 * math.sin(pitch)], abs=1e-9)
    assert state.twist[:3] == pytest.approx([0.2, 0.01, 0.0])
    assert state.twist[3:] == pytest.approx(fk.twist[3:])
    assert state.twist_covariance[:3, :3] == pytest.approx(cov)
    assert state.twist_covariance[3:, 3:] == pytest.approx(fk.covariance[3:, 3:])
    # the position variance grows with the estimate's covariance (correlated, 1 + 2 tau / dt)
    var_small = state.pose_covariance[0, 0]
    big = Odometry(velocity_timeout=0.1)
    for i in range(101):
        t = i * 0.01
        big.update(t, fk, attitude=att, velocity=BodyVelocity(t, np.array([0.2, 0.0, 0.0]),
                                                              100.0 * cov))
    assert big.state.pose_covariance[0, 0] == pytest.approx(100.0 * var_small, rel=0.05)
    # stale: the FK's 0.3 m/s from then on, and the odometry says why
    for i in range(101, 121):       # the last estimate (0.99 s) turns stale after 1.09 s
        state = odom.update(i * 0.01, fk, attitude=att, velocity=est)
    assert odom.source.startswith('wheels (body_velocity') and 'beyond 0.1 s' in odom.source
    assert state.twist[:3] == pytest.approx(fk.twist[:3])
    x0 = state.position[0]
    for i in range(121, 141):
        state = odom.update(i * 0.01, fk, attitude=att, velocity=est)
    assert state.position[0] - x0 == pytest.approx(0.3 * math.cos(pitch) * 0.2, abs=1e-9)
    # velocity_source 'wheels': the FK even with a fresh estimate
    wheels = Odometry(velocity_source='wheels')
    wheels.update(0.0, fk, attitude=att, velocity=BodyVelocity(0.0, np.zeros(3), cov))
    state = wheels.update(0.01, fk, attitude=att, velocity=BodyVelocity(0.01, np.zeros(3), cov))
    assert wheels.source == 'wheels (velocity_source)'
    assert state.twist[:3] == pytest.approx(fk.twist[:3])
    with pytest.raises(KinematicsError):
        Odometry(velocity_source='gps')


def test_odometry_rejects_bad_settings():
    with pytest.raises(KinematicsError):
        Odometry(heading_source='compass')
    with pytest.raises(KinematicsError):
        Odometry(orientation_noise=0.0)
    with pytest.raises(KinematicsError):
        Odometry(residual_correlation_time=-1.0)


def test_odometry_covariance_treats_wheel_disagreement_as_persistent(kin, model):
    # the same disagreeing wheels: with a correlation time the position variance grows as
    # (1 + 2 tau / dt) times the white-noise model's share from the excess
    ik = kin.inverse(0.3, 0.0)
    rates = rates_dict(model, ik)
    rates['middle_right_wheel_joint'] += 1.0
    fk = kin.forward({}, rates)
    dt, steps = 0.01, 100
    grown = {}
    for tau in (0.0, 1.0):
        odom = Odometry(heading_source='imu', residual_correlation_time=tau)
        for i in range(steps + 1):
            state = odom.update(i * dt, fk)
        grown[tau] = state.pose_covariance[0, 0]
    excess = fk.covariance[0, 0] - fk.noise_covariance[0, 0]
    assert excess > 0.0
    white = steps * dt ** 2 * fk.noise_covariance[0, 0]
    assert grown[0.0] == pytest.approx(white + steps * dt ** 2 * excess, rel=1e-3)
    assert grown[1.0] == pytest.approx(white + steps * dt ** 2 * excess * (1 + 2 * 1.0 / dt),
                                       rel=1e-3)


# --------------------------------------------------------------------------------------------
# Command shaping
# --------------------------------------------------------------------------------------------

def test_shaper_ramps_clips_and_times_out():
    lim = CommandLimits(max_linear_speed=0.5, max_angular_speed=1.0, max_linear_accel=1.0,
                        max_angular_accel=2.0, cmd_timeout=0.5)
    sh = CommandShaper(lim)
    assert sh.set_command(0.8, 0.0, 0.0) is None          # within 10x: clipped
    sh.step(0.0)
    assert sh.step(0.1) == pytest.approx((0.1, 0.0))       # 1 m/s^2 * 0.1 s
    for i in range(2, 10):
        sh.set_command(0.8, 0.0, 0.1 * i)
        sh.step(0.1 * i)
    assert sh.output[0] == pytest.approx(0.5)              # clipped to the limit
    assert not sh.timed_out
    # no new command: after the timeout it decelerates to zero at the limit
    assert sh.step(1.35)[0] == pytest.approx(0.5)          # 0.45 s old: still going
    assert sh.step(1.45)[0] == pytest.approx(0.4)          # 0.55 s old: slowing at 1 m/s^2
    assert sh.timed_out
    for i in range(20):
        sh.step(1.0 + 0.05 * i)
    assert sh.output == (0.0, 0.0)


def test_shaper_keeps_the_turning_radius_while_ramping():
    sh = CommandShaper(CommandLimits(max_linear_speed=0.5, max_angular_speed=1.5,
                                     max_linear_accel=1.0, max_angular_accel=3.0))
    sh.set_command(0.3, 0.25, 0.0)
    sh.step(0.0)
    for i in range(1, 30):
        v, w = sh.step(0.01 * i)
        assert v / w == pytest.approx(0.3 / 0.25)


def test_shaper_rejects_non_finite_and_absurd_commands():
    sh = CommandShaper(CommandLimits(max_linear_speed=0.5, max_angular_speed=1.5,
                                     reject_factor=10.0))
    sh.set_command(0.2, 0.0, 0.0)
    assert 'non-finite' in sh.set_command(math.nan, 0.0, 0.1)
    assert 'non-finite' in sh.set_command(0.0, -math.inf, 0.1)
    assert 'absurd linear' in sh.set_command(300.0, 0.0, 0.1)     # mm/s sent as m/s
    assert 'absurd yaw' in sh.set_command(0.0, 90.0, 0.1)         # degrees sent as rad
    assert sh.target == (0.2, 0.0)                                # the last good one kept


def test_steering_settled():
    assert steering_settled([0.1, 0.2], [0.05, 0.25], 0.06) == (True, pytest.approx(0.05))
    assert steering_settled([0.1, 0.2], [0.0, 0.2], 0.06)[0] is False
    with pytest.raises(KinematicsError):
        steering_settled([0.1], [0.1, 0.2], 0.1)


# --------------------------------------------------------------------------------------------
# In the plant (no ROS): IK + a PI wheel loop + FK / odometry against the truth
# --------------------------------------------------------------------------------------------

def test_odometry_in_the_plant_flat_drive_and_turn(model, kin):
    from rover_control.tools.bench.kinematics import _plant, drive, Segment
    segments = [Segment('line', 0.8, v=0.3), Segment('turn', math.pi / 2.0, w=0.8),
                Segment('arc', 0.5, v=0.3, w=0.4)]
    with _plant(model, 'flat:30', seed=2) as plant:
        result = drive(plant, kin, segments)
    assert result.distance > 1.2
    assert result.error_pct < 2.0                           # the goal on flat ground
    assert math.degrees(result.heading_error) < 1.0
    assert result.residual_rms < 0.005                      # wheels consistent: no slip
    assert result.final_error < 3.0 * result.sigma_xy       # the covariance is honest


def test_odometry_in_the_plant_rough(model, kin):
    from rover_control.tools.bench.kinematics import _plant, drive, ROUGH_COURSE, Segment
    with _plant(model, ROUGH_COURSE, seed=2, start_x=0.8) as plant:
        result = drive(plant, kin, [Segment('line', 1.2, v=0.3)])
    assert result.distance > 1.1
    assert result.error_pct < 5.0                           # the goal on rough ground
    assert result.z_error < 0.02
    # honest covariance: the wheels' disagreement over the bumps widens it, not past 10x
    assert result.sigma_xy / 10.0 < result.final_error < 3.0 * result.sigma_xy
