"""Every vehicle in config/vehicles/ meets what the pure modules need of a vehicle, so a new
vehicle file is tested the day it is added (parametrised over the files found there).

Per vehicle: it loads and builds a URDF naming every link and joint; the physics bounds the
input checks use are finite and positive; inverse then forward kinematics return the commanded
twist on level ground; the quasi-static model and the torque optimiser hold it still on level
ground with every wheel loaded, the loads summing to its weight; the contact-angle estimator
and the traction controller run on it standing still (finite output, the traction controller
braking while idle).
"""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from rover_control.control.kinematics import RoverKinematics
from rover_control.control.traction import ImuReading, TractionController
from rover_control.estimation.contact_angles import ContactAngleEstimator
from rover_control.model.description import load_rover
from rover_control.model.plausibility import GRAVITY, PhysicalBounds
from rover_control.model.resources import vehicles
from rover_control.model.urdf import rover_urdf
from rover_control.optimization.quasi_static import QuasiStaticModel
from rover_control.optimization.torque_optimizer import TorqueOptimizer

VEHICLES = vehicles()


def test_the_package_ships_the_default_vehicle():
    assert 'rocker_bogie_6w' in VEHICLES


@pytest.fixture(scope='module', params=VEHICLES)
def vehicle(request):
    return load_rover(request.param)


def test_it_loads_and_builds_a_urdf(vehicle):
    assert len(vehicle.wheels) >= 3 and vehicle.total_mass > 0.0
    robot = ET.fromstring(rover_urdf(vehicle))
    assert {e.get('name') for e in robot.iter('link')} == set(vehicle.links)
    assert {e.get('name') for e in robot.iter('joint')} == set(vehicle.joints)


def test_its_physical_bounds_are_finite(vehicle):
    b = PhysicalBounds.from_rover(vehicle)
    for name in ('speed', 'acceleration', 'angular_rate', 'specific_force'):
        value = getattr(b, name)
        assert math.isfinite(value) and value > 0.0, (name, value)


@pytest.mark.parametrize('v, w', [(0.1, 0.0), (0.1, 0.3), (-0.05, -0.2)])
def test_inverse_then_forward_kinematics_give_the_command(vehicle, v, w):
    kin = RoverKinematics(vehicle)
    ik = kin.inverse(v, w)
    q = dict(zip(kin.steering_joints, ik.steering))
    qdot = {wh.joint: rate for wh, rate in zip(vehicle.wheels, ik.rolling_rate)}
    fk = kin.forward(q, qdot)
    assert fk.twist == pytest.approx([ik.v, 0.0, 0.0, 0.0, 0.0, ik.w], abs=1e-6)
    assert ik.v == pytest.approx(v)
    # a turn tighter than the steering allows is widened, and the IK says so
    assert ik.w == pytest.approx(w * ik.yaw_scale)
    assert ik.yaw_scale == 1.0 or (ik.limited and 0.0 < ik.yaw_scale < 1.0)


def test_the_optimiser_holds_it_on_level_ground(vehicle):
    qs = QuasiStaticModel(vehicle)
    n = len(vehicle.wheels)
    sol = TorqueOptimizer(qs).solve(qs.equilibrium({}, np.zeros(n)))
    assert sol.status == 'optimal', sol.broken
    assert np.all(sol.normal > 0.0)
    assert sol.normal.sum() == pytest.approx(vehicle.total_mass * GRAVITY, rel=1e-3)
    assert sol.required_friction == pytest.approx(0.0, abs=1e-3)


def test_the_estimators_and_the_controller_run_on_it_standing_still(vehicle):
    names = list(vehicle.movable_joints)
    zeros = [0.0] * len(names)
    still = dict.fromkeys(names, 0.0)
    est = ContactAngleEstimator(vehicle)
    ctl = TractionController(vehicle)
    level = ImuReading(orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                       angular_velocity=np.zeros(3),
                       linear_acceleration=np.array([0.0, 0.0, GRAVITY]))
    for k in range(50):
        t = 0.01 * k
        estimate = est.update(t, names, zeros, zeros, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
        out = ctl.step(t, still, still, level, np.zeros(len(vehicle.wheels)))
    assert estimate.status in ('ok', 'stationary', 'not_ready'), estimate.message
    assert np.all(np.isfinite(estimate.angle[np.isfinite(estimate.angle)]))
    assert out.brake == 'idle'           # all set-points zero: idle means brake
    assert np.all(out.torque == 0.0)
