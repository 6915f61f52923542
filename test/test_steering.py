"""Seed 001's steering law d(theta)/ds = k(s) - sin(theta) / l (rover_control.control.steering):
RK4 against the law's exact solution on circles and against scipy's adaptive integrator on a
path of varying curvature; the steady angle on a circle."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rover_control.control.steering import (integrate_steering, steady_steering,
                                            steering_on_circle, steering_rate)

L = 0.6     # m, axle distance


@pytest.mark.parametrize('k', [0.0, 0.5, -0.8, 1.5])
@pytest.mark.parametrize('theta0', [0.0, 0.3, -0.6])
def test_rk4_matches_the_exact_solution_on_a_circle(k, theta0):
    s = np.linspace(0.0, 3.0, 301)              # 1 cm steps
    got = integrate_steering(s, lambda _: k, theta0, L)
    want = steering_on_circle(s, theta0, k, L)
    assert np.max(np.abs(got - want)) < 1e-9
    # the exact solution does solve the law (finite differences of it)
    mid = 0.5 * (want[1:] + want[:-1])
    rate = np.diff(want) / np.diff(s)
    assert np.max(np.abs(rate - (k - np.sin(mid) / L))) < 1e-4


def test_on_a_circle_the_angle_settles_at_asin_k_l():
    k = 1.2
    s = np.linspace(0.0, 20.0, 2001)
    theta = integrate_steering(s, lambda _: k, -0.4, L)
    assert theta[-1] == pytest.approx(steady_steering(k, L), abs=1e-9)
    assert steady_steering(k, L) == pytest.approx(math.asin(k * L))
    assert steering_rate(steady_steering(k, L), k, L) == pytest.approx(0.0, abs=1e-15)
    # a tighter circle than 1 / l: no steering angle holds it
    assert steady_steering(1.0 / L, L) is None and steady_steering(-2.0 / L, L) is None
    with pytest.raises(ValueError):
        steering_on_circle(s, 0.0, 2.0 / L, L)


def test_rk4_matches_an_adaptive_integrator_on_a_varying_curvature():
    def k(s):
        return 0.8 * math.sin(1.3 * s) + 0.2

    s = np.linspace(0.0, 5.0, 501)
    got = integrate_steering(s, k, 0.1, L)
    ref = solve_ivp(lambda t, y: [steering_rate(y[0], k(t), L)], (0.0, 5.0), [0.1],
                    t_eval=s, rtol=1e-11, atol=1e-12, method='DOP853')
    assert np.max(np.abs(got - ref.y[0])) < 1e-8


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match='increase'):
        integrate_steering([0.0, 1.0, 1.0], lambda _: 0.0, 0.0, L)
    with pytest.raises(ValueError, match='axle_distance'):
        integrate_steering([0.0, 1.0], lambda _: 0.0, 0.0, 0.0)
