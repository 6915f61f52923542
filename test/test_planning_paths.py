"""The path geometry of seed 001's planner (rover_control.planning.paths): the C1 Hermite path
through the sub-goals with the prescribed headings, its nominal headings (parallel to
P(i-1)P(i+1)), arc length and curvature against closed forms and scipy's quad, the candidate
grid, and the steering check against the steering law's exact solution on a circle. Pure
numpy/scipy, no plant."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from rover_control.control.steering import steering_on_circle
from rover_control.model.description import load_rover
from rover_control.planning.paths import (candidate_count, candidates, check_articulated,
                                          check_turning_radius, DEFAULT_OFFSETS, HermitePath,
                                          nominal_headings, steering_limits)
from rover_control.vehicles import VehicleError

POINTS = [(0.0, 0.0), (1.7, 0.6), (3.3, -0.4), (5.0, 0.0)]     # m, odom frame
L = 0.5         # m, articulated_4w's axle distance
BOUND = 0.60    # rad, its steering limit


def circle_path(radius, a0, a1, n):
    """n points on a circle of ``radius`` (m) centred on the origin, from angle a0 to a1
    (rad, counter-clockwise), with the headings tangent to it."""
    a = np.linspace(a0, a1, n)
    return HermitePath(np.column_stack((radius * np.cos(a), radius * np.sin(a))),
                       a + 0.5 * math.pi)


def wrapped(angle):
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@pytest.mark.parametrize('offsets', [(0.0, 0.0, 0.0), (0.5, -0.7, 0.3), (-0.69, 0.69, -1.0)])
def test_the_cubics_pass_through_the_points_with_the_prescribed_headings(offsets):
    headings = nominal_headings(POINTS, start_heading=0.2) + np.array((0.0,) + offsets)
    path = HermitePath(POINTS, headings)
    assert np.max(np.abs(path.position(path.knots) - np.array(POINTS))) < 1e-12
    for i, (u, psi) in enumerate(zip(path.knots, headings)):
        # both cubics that meet at a point: the one ending there and the one starting there
        sides = [u] + ([np.nextafter(u, -np.inf)] if i > 0 else [])
        for side in sides:
            d = path.derivative(side)
            assert abs(wrapped(math.atan2(d[1], d[0]) - psi)) < 1e-9
            assert math.hypot(*d) == pytest.approx(1.0, abs=1e-9)   # unit tangent in u
    smp = path.sample(0.05)
    assert smp.heading[0] == pytest.approx(headings[0], abs=1e-12)   # unwrapped from the start
    assert abs(wrapped(smp.heading[-1] - headings[-1])) < 1e-9
    assert (smp.x[0], smp.y[0], smp.x[-1], smp.y[-1]) == pytest.approx((0.0, 0.0, 5.0, 0.0),
                                                                       abs=1e-12)


def test_nominal_interior_headings_are_parallel_to_the_neighbours_chord():
    pts = np.array([(0.0, 0.0), (1.0, 2.0), (3.0, 2.5), (2.0, 5.0), (-1.0, 6.0)])
    psi = nominal_headings(pts)
    for i in range(1, len(pts) - 1):
        chord = pts[i + 1] - pts[i - 1]
        unit = np.array((math.cos(psi[i]), math.sin(psi[i])))
        assert abs(unit[0] * chord[1] - unit[1] * chord[0]) < 1e-12      # parallel
        assert unit @ chord > 0                                          # same sense
    first, last = pts[1] - pts[0], pts[-1] - pts[-2]
    assert psi[0] == pytest.approx(math.atan2(first[1], first[0]))
    assert wrapped(psi[-1] - math.atan2(last[1], last[0])) == pytest.approx(0.0, abs=1e-12)
    given = nominal_headings(pts, start_heading=-0.3, goal_heading=2.0)
    assert given[0] == -0.3 and wrapped(given[-1] - 2.0) == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.abs(np.diff(psi)) < math.pi)                        # unwrapped


def test_collinear_points_give_a_straight_line():
    pts = [(1.0, 1.0), (1.6, 1.8), (4.0, 5.0), (4.3, 5.4)]      # along (3, 4), uneven steps
    path = HermitePath.nominal(pts)
    assert path.length == pytest.approx(5.5, abs=1e-12)         # |(3.3, 4.4)|
    smp = path.sample(0.01)
    assert np.max(np.abs(smp.curvature)) < 1e-9
    assert np.max(np.abs(4.0 * (smp.x - 1.0) - 3.0 * (smp.y - 1.0))) < 1e-12   # on the line
    assert np.max(np.abs(smp.heading - math.atan2(4.0, 3.0))) < 1e-12
    # arc length = distance from the start, at every sample
    assert np.max(np.abs(np.hypot(smp.x - 1.0, smp.y - 1.0) - smp.s)) < 1e-12
    assert smp.s[-1] == path.length and np.allclose(np.diff(smp.s), path.length / 550)


@pytest.mark.parametrize('n,tol', [(9, 0.05), (13, 0.02), (25, 0.005)])
def test_points_on_a_circle_with_tangent_headings_give_its_curvature(n, tol):
    """Hermite cubics are not circles: with the chord as tangent magnitude the curvature stays
    within about phi^2 / 4 of 1 / R for arcs of phi rad between points (measured: 3.8 % for
    22.5 degree arcs, 1.7 % for 15, 0.43 % for 7.5), the radius within 2e-4 R, the length
    within 1e-4 of pi R."""
    radius = 2.0
    path = circle_path(radius, 0.0, math.pi, n)
    smp = path.sample(0.01)
    assert np.max(np.abs(smp.curvature * radius - 1.0)) < tol
    assert np.max(np.abs(np.hypot(smp.x, smp.y) - radius)) < 2e-4 * radius
    assert path.length == pytest.approx(math.pi * radius, rel=1e-4)
    # the unwrapped heading turns by pi, as the circle's tangent
    assert smp.heading[-1] - smp.heading[0] == pytest.approx(math.pi, abs=1e-9)


def test_arc_length_matches_scipy_quad():
    headings = nominal_headings(POINTS, start_heading=0.6)
    headings[1:] += 0.7                                      # a strongly bent candidate
    path = HermitePath(POINTS, headings)

    def speed(u):
        return math.hypot(*path.derivative(u))

    def arc(u):
        return sum(quad(speed, a, min(b, u), epsabs=1e-13, epsrel=1e-13, limit=200)[0]
                   for a, b in zip(path.knots[:-1], path.knots[1:]) if a < u)

    smp = path.sample(0.05)
    assert path.length == pytest.approx(arc(path.knots[-1]), abs=1e-9)
    assert max(abs(arc(u) - s) for u, s in zip(smp.u[::5], smp.s[::5])) < 1e-9
    # curvature: closed form against d(heading)/ds of the samples (central differences)
    fine = path.sample(0.001)
    rate = np.gradient(fine.heading, fine.s)
    inner = np.all(np.abs(fine.u[:, None] - path.knots[None, :]) > 0.01, axis=1)  # k jumps there
    assert np.max(np.abs(rate - fine.curvature)[inner]) < 1e-3


def test_the_steering_law_along_a_circle_path_matches_its_closed_form():
    """13 points on a half circle of R = 2 m (15 degree arcs, curvature within 1.7 % of 1/R):
    the integrated steering angle within 1e-3 rad of steering_on_circle (measured 4.4e-4)."""
    radius = 2.0
    path = circle_path(radius, 0.0, math.pi, 13)
    for theta0 in (0.0, -0.3, None):
        chk = check_articulated(path, L, BOUND, ds=0.02, theta0=theta0)
        want = steering_on_circle(chk.samples.s, chk.theta[0], 1.0 / radius, L)
        assert np.max(np.abs(chk.theta - want)) < 1e-3
        assert chk.feasible and chk.holdable and chk.within_bound
    # the default start is the steady angle asin(k(0) l) of the start curvature
    chk = check_articulated(path, L, BOUND)
    assert chk.theta[0] == pytest.approx(math.asin(path.sample(0.05).curvature[0] * L))
    assert chk.peak == pytest.approx(math.asin(L / radius), abs=0.02)
    assert chk.max_kl == pytest.approx(L / radius, rel=0.02)


def test_candidates_are_the_grid_over_the_sub_goals_and_include_the_nominal_path():
    assert len(DEFAULT_OFFSETS) == 11 and 0.0 in DEFAULT_OFFSETS
    assert math.degrees(DEFAULT_OFFSETS[0]) == pytest.approx(-40.0)
    cands = candidates(POINTS, start_heading=0.1)
    assert len(cands) == candidate_count(len(POINTS), 11) == 121
    assert len({c.offsets for c in cands}) == 121 and all(len(c.offsets) == 2 for c in cands)
    zero = [c for c in cands if c.offsets == (0.0, 0.0)]
    assert len(zero) == 1
    nominal = HermitePath.nominal(POINTS, start_heading=0.1)
    np.testing.assert_array_equal(zero[0].path.headings, nominal.headings)
    a, b = zero[0].path.sample(0.05), nominal.sample(0.05)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.curvature, b.curvature)
    # an offset lands on its own sub-goal only; the start never varies
    one = next(c for c in cands if c.offsets == (DEFAULT_OFFSETS[0], 0.0))
    np.testing.assert_allclose(one.path.headings - nominal.headings,
                               [0.0, DEFAULT_OFFSETS[0], 0.0, 0.0], atol=1e-15)
    # the goal may vary too; two points and a fixed goal: the one nominal path
    assert len(candidates(POINTS, offsets=[-0.2, 0.0, 0.2], vary_goal=True)) == 27
    assert candidate_count(4, 3, vary_goal=True) == 27
    only = candidates(POINTS[:2])
    assert len(only) == 1 and only[0].offsets == ()


def test_steering_beyond_the_bound_or_no_holdable_angle_is_infeasible():
    # a quarter turn of R = 0.4 m for l = 0.5 m: |k l| = 1.25 (> 1: no angle holds it)
    tight = check_articulated(circle_path(0.4, 0.0, 0.5 * math.pi, 3), L, BOUND)
    assert not tight.holdable and not tight.within_bound and not tight.feasible
    assert tight.max_kl > 1.0 and tight.peak > BOUND
    # R = 0.8 m: holdable (asin(0.625) = 0.68 rad) but beyond the 0.6 rad bound
    wide = check_articulated(circle_path(0.8, 0.0, 0.5 * math.pi, 3), L, BOUND, theta0=0.0)
    assert wide.holdable and not wide.within_bound and not wide.feasible
    # R = 2 m: asin(0.25) = 0.25 rad, inside the bound minus the 0.05 rad margin
    easy = check_articulated(circle_path(2.0, 0.0, 0.5 * math.pi, 5), L, BOUND)
    assert easy.feasible and easy.peak < BOUND - 0.05
    # a margin that the peak crosses makes it infeasible
    assert not check_articulated(circle_path(2.0, 0.0, 0.5 * math.pi, 5), L, BOUND,
                                 margin=BOUND - 0.2).feasible


def test_a_vehicle_that_turns_in_place_checks_only_a_turning_radius():
    path = circle_path(0.8, 0.0, 0.5 * math.pi, 3)
    radius = 1.0 / np.max(np.abs(path.sample(0.05).curvature))
    assert check_turning_radius(path).feasible                       # min radius 0: any path
    assert check_turning_radius(path, 0.5).feasible
    got = check_turning_radius(path, 1.0)
    assert not got.feasible and got.radius == pytest.approx(radius)
    assert check_turning_radius(HermitePath.nominal([(0, 0), (1, 0)]), 5.0).radius == math.inf


def test_the_articulated_vehicle_file_gives_l_and_the_bound():
    assert steering_limits(load_rover('articulated_4w')) == pytest.approx((L, BOUND))
    with pytest.raises(VehicleError, match='steered axle'):
        steering_limits(load_rover('rocker_bogie_6w'))


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match='at least 2'):
        HermitePath.nominal([(0.0, 0.0)])
    with pytest.raises(ValueError, match='coincide'):
        HermitePath.nominal([(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (2.0, 0.0)])
    with pytest.raises(ValueError, match='finite'):
        HermitePath.nominal([(0.0, 0.0), (math.nan, 1.0)])
    with pytest.raises(ValueError, match='finite'):
        HermitePath([(0.0, 0.0), (1.0, 1.0)], [0.0, math.inf])
    with pytest.raises(ValueError, match='finite'):
        nominal_headings(POINTS, start_heading=math.nan)
    with pytest.raises(ValueError, match='one heading per point'):
        HermitePath(POINTS, [0.0, 0.0])
    with pytest.raises(ValueError, match='pairs'):
        HermitePath.nominal([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match='turns back'):
        nominal_headings([(0.0, 0.0), (1.0, 0.0), (0.0, 0.0)])
    path = HermitePath.nominal(POINTS)
    with pytest.raises(ValueError, match='ds'):
        path.sample(0.0)
    with pytest.raises(ValueError, match='offsets'):
        candidates(POINTS, offsets=[])
    with pytest.raises(ValueError, match='offsets'):
        candidates(POINTS, offsets=[0.0, math.nan])
    with pytest.raises(ValueError, match='margin'):
        check_articulated(path, L, BOUND, margin=BOUND)
    with pytest.raises(ValueError, match='axle_distance'):
        check_articulated(path, 0.0, BOUND)
    with pytest.raises(ValueError, match='steering_bound'):
        check_articulated(path, L, -0.1)
    with pytest.raises(ValueError, match='min_radius'):
        check_turning_radius(path, -1.0)
