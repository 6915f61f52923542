"""The path follower's law (rover_control.planning.follower): pure pursuit on a unicycle
(x' = v cos yaw, y' = v sin yaw, yaw' = w) integrated exactly over a fixed step, no plant, no
ROS: a straight line to arrival, a circle's cross-track error, in-place turns (and none for a
vehicle with a smallest turning radius), stale odometry, path replacement, curvature slow-down,
and the progress on a path that crosses itself."""

from dataclasses import replace
import math

import numpy as np
import pytest

from rover_control.model.settings import params_of
from rover_control.planning.follower import (articulated_min_radius, FollowerSettings,
                                             PathFollower, polyline_curvature, STATES)

DT = 0.05           # s, the control period
R_MIN = 0.5         # m, a vehicle that cannot turn in place


def line(x0, y0, x1, y1, ds=0.05):
    n = max(2, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / ds)) + 1)
    return np.linspace(x0, x1, n), np.linspace(y0, y1, n)


def advance(pose, v, w, dt=DT):
    """The unicycle's exact motion over dt at constant (v, w) (odom frame)."""
    x, y, yaw = pose
    if abs(w) < 1e-12:
        return x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw
    r = v / w
    yaw1 = yaw + w * dt
    return (x + r * (math.sin(yaw1) - math.sin(yaw)), y - r * (math.cos(yaw1) - math.cos(yaw)),
            yaw1)


def drive(follower, pose, steps, t0=0.0):
    """Run the loop with fresh odometry; stops after the first 'arrived'. Returns the
    commands and the poses (the pose each command was computed for)."""
    commands, poses = [], []
    for i in range(steps):
        t = t0 + i * DT
        cmd = follower.step(t, *pose, odom_stamp=t)
        commands.append(cmd)
        poses.append(pose)
        if cmd.state == 'arrived':
            break
        pose = advance(pose, cmd.v, cmd.w)
    return commands, poses


def test_settings_declared_with_units_and_ranges():
    params = {p.name: p for p in params_of(FollowerSettings)}
    assert params['speed'].default == 0.1 and params['goal_tolerance'].default == 0.1
    for p in params.values():
        assert p.unit and p.lo is not None and p.hi is not None and p.lo <= p.default <= p.hi
    with pytest.raises(ValueError):
        PathFollower(FollowerSettings(speed=-1.0))
    with pytest.raises(ValueError):
        PathFollower(FollowerSettings(heading_tolerance=1.0, turn_angle=0.5))
    with pytest.raises(ValueError):
        PathFollower(min_turn_radius=-0.1)


def test_idle_without_path_and_bad_paths():
    f = PathFollower()
    cmd = f.step(0.0, 0.0, 0.0, 0.0, odom_stamp=0.0)
    assert (cmd.v, cmd.w, cmd.state) == (0.0, 0.0, 'idle')
    for xs, ys in (([0.0], [0.0]), ([0.0, 1.0], [0.0]), ([0.0, math.nan], [0.0, 1.0]),
                   ([1.0, 1.0], [2.0, 2.0])):
        with pytest.raises(ValueError):
            f.set_path(xs, ys)


def test_straight_line_arrives_within_tolerance():
    f = PathFollower()
    f.set_path(*line(0.0, 0.0, 2.0, 0.0))
    commands, poses = drive(f, (0.0, 0.1, 0.05), 800)     # 0.1 m to the side, slightly askew
    assert commands[-1].state == 'arrived'
    assert all(c.state in STATES for c in commands)
    assert {c.state for c in commands[:-1]} == {'following'}
    x, y, _ = poses[-1]
    assert math.hypot(x - 2.0, y) <= f.settings.goal_tolerance
    assert abs(commands[-1].cross_track_error) < 0.02
    assert max(c.v for c in commands) <= f.settings.speed + 1e-12
    # ramped down near the goal, and stays arrived (v = w = 0) without a new path
    assert commands[-2].v < 0.5 * f.settings.speed
    again = f.step(100.0, *poses[-1], odom_stamp=100.0)
    assert (again.v, again.w, again.state) == (0.0, 0.0, 'arrived')


@pytest.mark.parametrize('radius', [1.0, 2.0])
def test_circle_cross_track_error_small(radius):
    a = np.linspace(0.0, 1.5 * math.pi, int(1.5 * math.pi * radius / 0.05) + 1)
    f = PathFollower()
    f.set_path(radius * np.cos(a), radius * np.sin(a))
    commands, poses = drive(f, (radius, 0.0, math.pi / 2), 3000)
    assert commands[-1].state == 'arrived'
    errors = [abs(c.cross_track_error) for c in commands]
    assert max(errors) < 0.03
    radii = [math.hypot(x, y) for x, y, _ in poses]
    assert max(abs(r - radius) for r in radii) < 0.03
    assert all(c.w > 0 for c in commands[:-1])          # turning left all the way


def behind_path():
    """A path from the vehicle's position going the other way (the vehicle faces +x)."""
    return line(0.0, 0.0, -3.0, 0.0)


def test_turns_in_place_when_path_starts_behind():
    f = PathFollower()
    f.set_path(*behind_path())
    commands, poses = drive(f, (0.0, 0.0, 0.0), 1500)
    assert commands[0].state == 'turning'
    turning = [c for c in commands if c.state == 'turning']
    assert all(c.v == 0.0 and abs(c.w) <= f.settings.max_yaw_rate + 1e-12 for c in turning)
    first_follow = next(i for i, c in enumerate(commands) if c.state == 'following')
    assert all(c.state == 'turning' for c in commands[:first_follow])
    _, _, yaw = poses[first_follow]
    assert abs(abs(_wrap(yaw)) - math.pi) < 0.6       # now roughly facing the path
    assert commands[-1].state == 'arrived'
    x, y, _ = poses[-1]
    assert math.hypot(x + 3.0, y) <= f.settings.goal_tolerance


def test_no_rotation_in_place_with_min_turn_radius():
    f = PathFollower(min_turn_radius=R_MIN)
    f.set_path(*behind_path())
    commands, poses = drive(f, (0.0, 0.0, 0.0), 2500)
    moving = commands[:-1]
    assert all(c.state == 'following' for c in moving)
    assert all(c.v > 0 for c in moving)
    assert all(abs(c.w) <= abs(c.v) / R_MIN + 1e-12 for c in moving)
    assert abs(moving[0].w - moving[0].v / R_MIN) < 1e-12     # the tightest turn, to the left
    assert commands[-1].state == 'arrived'
    x, y, _ = poses[-1]
    assert math.hypot(x + 3.0, y) <= f.settings.goal_tolerance


def test_articulated_min_radius():
    assert articulated_min_radius(0.5, 0.6) == pytest.approx(0.5 / math.tan(0.6), abs=1e-12)
    with pytest.raises(ValueError):
        articulated_min_radius(0.5, math.pi / 2)


def test_stale_odometry_stops():
    f = PathFollower()
    f.set_path(*line(0.0, 0.0, 2.0, 0.0))
    fresh = f.step(10.0, 0.0, 0.0, 0.0, odom_stamp=9.9)
    assert fresh.state == 'following' and fresh.v > 0
    for stamp in (9.0, None):
        cmd = f.step(10.0, 0.0, 0.0, 0.0, odom_stamp=stamp)
        assert (cmd.v, cmd.w, cmd.state) == (0.0, 0.0, 'stale')
    cmd = f.step(10.0, math.nan, 0.0, 0.0, odom_stamp=10.0)
    assert (cmd.v, cmd.w, cmd.state) == (0.0, 0.0, 'stale')
    assert f.step(10.2, 0.0, 0.0, 0.0, odom_stamp=10.1).state == 'following'


def test_new_path_replaces_old_and_resets_arrival():
    f = PathFollower()
    f.set_path(*line(0.0, 0.0, 1.0, 0.0))
    commands, poses = drive(f, (0.0, 0.0, 0.0), 800)
    assert commands[-1].state == 'arrived'
    x, y, yaw = poses[-1]
    f.set_path(*line(x, y, x, y + 1.0))       # a new plan from here, to the left
    assert f.progress == 0.0
    cmd = f.step(100.0, x, y, yaw, odom_stamp=100.0)
    assert cmd.state == 'following' and cmd.w > 0
    assert cmd.path_length == pytest.approx(1.0)
    commands, poses = drive(f, (x, y, yaw), 800, t0=100.0)
    assert commands[-1].state == 'arrived'
    assert math.hypot(poses[-1][0] - x, poses[-1][1] - (y + 1.0)) <= f.settings.goal_tolerance


def test_slower_on_tight_curve_than_on_straight():
    f = PathFollower()
    straight_x, straight_y = line(0.0, 0.0, 2.0, 0.0)
    a = np.linspace(-math.pi / 2, math.pi, 120)[1:]
    radius = 0.5
    xs = np.concatenate((straight_x, 2.0 + radius * np.cos(a)))
    ys = np.concatenate((straight_y, radius + radius * np.sin(a)))
    f.set_path(xs, ys)
    commands, poses = drive(f, (0.0, 0.0, 0.0), 3000)
    assert commands[-1].state == 'arrived'
    on_straight = [c.v for c, p in zip(commands, poses) if 0.3 < p[0] < 1.2]
    on_curve = [c.v for c, p in zip(commands, poses) if p[0] > 2.2 and p[1] > 0.3]
    assert min(on_straight) == pytest.approx(f.settings.speed)
    expected = math.sqrt(f.settings.max_lateral_accel * radius)     # v = sqrt(a_lat R)
    assert max(on_curve) < 0.8 * f.settings.speed
    assert np.median(on_curve) == pytest.approx(expected, rel=0.15)
    # a lower lateral acceleration limit slows more
    f.set_settings(replace(f.settings, max_lateral_accel=0.002))
    f.set_path(xs, ys)
    slow, slow_poses = drive(f, (0.0, 0.0, 0.0), 3000)
    slow_curve = [c.v for c, p in zip(slow, slow_poses) if p[0] > 2.2 and p[1] > 0.3]
    assert np.median(slow_curve) < np.median(on_curve)


def test_progress_monotone_on_figure_eight():
    a = 1.5                                    # m, the lemniscate of Gerono's half width
    u = np.linspace(0.0, 2.0 * math.pi, 400)
    xs, ys = a * np.sin(u), a * np.sin(u) * np.cos(u)     # crosses itself at the origin
    f = PathFollower()
    f.set_path(xs, ys)
    start_yaw = math.atan2(a * 1.0, a * 1.0)               # the tangent at u = 0
    commands, poses = drive(f, (0.0, 0.0, start_yaw), 4000)
    progress = np.array([c.progress for c in commands])
    steps = np.diff(progress)
    assert np.all(steps >= 0.0)
    assert np.max(steps) < 2.0 * f.settings.speed * DT + 0.01     # no jump to another branch
    assert commands[0].state == 'following'                      # start = end: no early arrival
    assert commands[-1].state == 'arrived'
    assert progress[-1] > commands[-1].path_length - 2 * f.settings.lookahead
    assert max(abs(c.cross_track_error) for c in commands) < 0.05


def test_polyline_curvature_on_circle():
    a = np.linspace(0.0, math.pi, 50)
    k = polyline_curvature(2.0 * np.cos(a), 2.0 * np.sin(a))
    assert np.allclose(k, 0.5, atol=1e-3)
    assert np.allclose(polyline_curvature(*line(0.0, 0.0, 1.0, 1.0)), 0.0)


def _wrap(angle):
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
