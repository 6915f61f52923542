"""The contact-point quasi-static bound (rover_control.optimization.contact_bound) and what feeds
it: the equilibrium of forces anywhere on the rover (QuasiStaticModel.point_equilibrium) and the
plant's contact points (RoverPlant.contact_points)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from rover_control.optimization.contact_bound import ContactProgram, least_wheel_friction
from rover_control.optimization.quasi_static import QuasiStaticError, up_from_quaternion
from rover_control.optimization.torque_optimizer import OptimizerSettings, TorqueFeedforward
from rover_sim.plant import PlantConfig, RoverPlant
from rover_sim.terrain import Terrain


def _pitched_up(pitch: float) -> np.ndarray:
    """World up in the body frame of a body pitched nose-up by ``pitch`` rad."""
    return np.array([math.sin(pitch), 0.0, math.cos(pitch)])


def _wheel_contacts(qs, model, q, angles, up):
    """One contact per wheel where the one-contact model puts it."""
    fr = qs.contact_frames(q, angles, up)
    return [SimpleNamespace(link=w.link, wheel=i, point=fr.point[i], normal=fr.normal[i])
            for i, w in enumerate(model.wheels)]


def test_point_equilibrium_is_the_wheel_equilibrium_at_the_wheels_contacts(qs, model):
    rng = np.random.default_rng(3)
    for _ in range(4):
        q = {'left_rocker_joint': 0.1, 'right_rocker_joint': -0.1,
             'left_bogie_joint': rng.uniform(-0.3, 0.3),
             'right_bogie_joint': rng.uniform(-0.3, 0.3),
             'front_left_steering_joint': rng.uniform(-0.4, 0.4)}
        rho = rng.uniform(-0.8, 0.8, 6)
        up = _pitched_up(rng.uniform(-0.3, 0.3))
        eq = qs.equilibrium(q, rho, up)
        f = eq.frames
        matrix, rhs = qs.point_equilibrium(q, [w.link for w in model.wheels] * 3,
                                           np.concatenate([f.point] * 3),
                                           np.concatenate([f.normal, f.tangent, f.axle]), up)
        assert np.allclose(matrix, eq.matrix, atol=1e-12)
        assert np.allclose(rhs, eq.rhs, atol=1e-12)


def test_point_equilibrium_rejects_bad_input(qs):
    with pytest.raises(QuasiStaticError, match='unknown links'):
        qs.point_equilibrium({}, ['no_such_link'], [[0, 0, 0]], [[0, 0, 1]])
    with pytest.raises(QuasiStaticError, match='one of each'):
        qs.point_equilibrium({}, ['base_link'], [[0, 0, 0], [0, 0, 0]], [[0, 0, 1]])
    with pytest.raises(QuasiStaticError, match='finite'):
        qs.point_equilibrium({}, ['base_link'], [[0, 0, math.nan]], [[0, 0, 1]])


@pytest.mark.parametrize('slope_deg', [0.0, 12.0, 25.0])
def test_one_contact_per_wheel_gives_the_optimisers_min_friction_ratio(qs, model, slope_deg):
    slope = math.radians(slope_deg)
    q = {}
    up = _pitched_up(slope)
    contacts = _wheel_contacts(qs, model, q, [slope] * 6, up)
    mu = least_wheel_friction(qs, q, contacts, up, model.wheel_torque_limit, 0.3)
    # a uniform slope needs tan(slope) whatever the torque distribution
    assert mu == pytest.approx(math.tan(slope), abs=2e-3)
    ff = TorqueFeedforward(model, OptimizerSettings(objective='min_friction_ratio',
                                                    friction=5.0), acceleration_weight=0.0)
    quat = [0.0, -math.sin(slope / 2), 0.0, math.cos(slope / 2)]
    assert np.allclose(up_from_quaternion(quat), up)
    sol = ff(q, [slope] * 6, quat, None)
    assert mu == pytest.approx(sol.required_friction, abs=2e-3)


def test_a_second_contact_on_a_wall_lowers_what_a_climbing_wheel_needs(qs, model):
    """Front wheels against a vertical wall (contact angle 90 deg) while the rest stand on the
    floor: the floor under the front wheels as well can only help."""
    q, up = {}, np.array([0.0, 0.0, 1.0])
    angles = [math.pi / 2, 0.0, 0.0, math.pi / 2, 0.0, 0.0]
    wall = _wheel_contacts(qs, model, q, angles, up)
    mu_wall = least_wheel_friction(qs, q, wall, up, model.wheel_torque_limit, 0.3)
    floor = _wheel_contacts(qs, model, q, [0.0] * 6, up)
    both = wall + [floor[0], floor[3]]
    mu_both = least_wheel_friction(qs, q, both, up, model.wheel_torque_limit, 0.3)
    assert mu_wall > 0.3                 # lifting the front wheels up the wall takes friction
    assert mu_both < 0.01                # the floor carries them: standing needs none
    assert mu_both <= mu_wall


def test_body_contacts_use_the_body_friction_not_the_wheels(qs, model):
    """The rover on a 20 deg slope on its six wheels and, besides, its body resting on the
    slope. The slope's tangential load over its normal load is tan(20 deg) = 0.364, shared
    between the wheels (friction mu) and the body (its own friction): a body friction below
    that cannot lower what the wheels need, one above it holds the rover alone."""
    slope = math.radians(20.0)
    q, up = {}, _pitched_up(slope)
    wheels = _wheel_contacts(qs, model, q, [slope] * 6, up)
    normal = np.array([0.0, 0.0, 1.0])          # the slope's normal in the body frame
    lowest = min(c.point[2] for c in wheels)
    body = [SimpleNamespace(link='base_link', wheel=-1, point=np.array([x, y, lowest]),
                            normal=normal) for x in (-0.1, 0.1) for y in (-0.1, 0.1)]
    limit = model.wheel_torque_limit
    mu_wheels = least_wheel_friction(qs, q, wheels, up, limit, 0.3)
    assert mu_wheels == pytest.approx(math.tan(slope), abs=2e-3)
    for body_friction in (0.0, 0.3):
        assert least_wheel_friction(qs, q, wheels + body, up, limit,
                                    body_friction) == pytest.approx(mu_wheels, abs=2e-3)
    assert least_wheel_friction(qs, q, wheels + body, up, limit, 0.5) == 0.0
    # the body alone, wheels in the air: the wrench could balance, but the bogies and rockers
    # hang free about their pivots, so no friction holds it (the passive-joint rows)
    assert least_wheel_friction(qs, q, body, up, limit, 5.0) == math.inf


def test_a_sliding_link_resists_its_slide_with_its_full_friction(qs, model):
    """On a 20 deg slope with the middle wheels' loads carried by the bogies themselves (as
    when a bogie rests on a step's edge with its middle wheel in the air): the bogie points
    must carry load, and their friction (0.3, below tan 20 deg) shares the downhill pull.
    Standing still or sliding downhill, their friction helps as much as it can (at 0.3 the
    four wheels must still make up the rest: more than tan 20 deg; at 0.5, less); dragged
    uphill it pulls the other way and the four wheels need much more."""
    slope = math.radians(20.0)
    q, up = {}, _pitched_up(slope)
    wheels = _wheel_contacts(qs, model, q, [slope] * 6, up)
    middle = [k for k, w in enumerate(model.wheels) if w.link.startswith('middle')]
    limit = model.wheel_torque_limit

    def bogies(vx):
        return [SimpleNamespace(link=model.joints[model.wheels[k].joint].parent, wheel=-1,
                                point=wheels[k].point, normal=wheels[k].normal,
                                velocity=np.array([vx, 0.0, 0.0])) for k in middle]
    others = [c for k, c in enumerate(wheels) if k not in middle]
    still = least_wheel_friction(qs, q, others + bogies(0.0), up, limit, 0.3)
    creeping = least_wheel_friction(qs, q, others + bogies(1e-3), up, limit, 0.3)
    uphill = ContactProgram(qs, q, others + bogies(0.05), up, limit, 0.3)
    downhill = least_wheel_friction(qs, q, others + bogies(-0.05), up, limit, 0.3)
    tan = math.tan(slope)
    assert uphill.sliding == (4, 5)
    assert creeping == still
    assert tan + 0.01 < still < tan + 0.1
    assert least_wheel_friction(qs, q, others + bogies(0.0), up, limit, 0.5) < tan - 0.01
    assert downhill == pytest.approx(still, abs=2e-3)
    assert uphill.least_friction() > still + 0.1
    # sliding wheels are not constrained: a wheel may slip whichever way its torque chooses
    spinning = [SimpleNamespace(**vars(c), velocity=np.array([0.05, 0.0, 0.0]))
                for c in wheels]
    assert ContactProgram(qs, q, spinning, up, limit, 0.3).sliding == ()


def test_motor_limits_and_an_unholdable_stance(qs, model):
    slope = math.radians(25.0)
    q, up = {}, _pitched_up(slope)
    contacts = _wheel_contacts(qs, model, q, [slope] * 6, up)
    weak = ContactProgram(qs, q, contacts, up, torque_limit=0.05, body_friction=0.3)
    assert weak.least_friction() == math.inf          # motors too weak at any friction
    # two wheels only, far apart fore and aft on one side: it tips over, nothing holds it
    assert least_wheel_friction(qs, q, [contacts[0], contacts[2]], up,
                                model.wheel_torque_limit, 0.3) == math.inf
    with pytest.raises(QuasiStaticError, match='no contacts'):
        ContactProgram(qs, q, [], up, 3.0, 0.3)


def test_plant_contact_points_are_in_base_link_on_each_wheel(model, qs):
    with RoverPlant(model, Terrain('flat:30'), PlantConfig()) as plant:
        plant.hold()
        plant.advance(1.0)
        points = [c for c in plant.contact_points() if c.distance <= 1e-3]
        q = plant.joint_positions()
        up = up_from_quaternion(plant.imu(noisy=False).orientation)
    assert sorted({c.wheel for c in points}) == list(range(6))
    assert all(c.link == model.wheels[c.wheel].link for c in points)
    assert all(np.linalg.norm(c.velocity) < 0.01 for c in points)     # held: at rest
    _, centre = qs.wheel_axles_and_centres(q)
    for c in points:
        assert np.allclose(c.normal, up, atol=0.02)          # flat ground: normal = world up
        # on the wheel's rim, below its centre (the contact is across the wheel's width)
        offset = centre[c.wheel] - c.point
        assert offset @ up == pytest.approx(model.wheel_radius, abs=3e-3)
    # standing on flat ground needs no friction
    assert least_wheel_friction(qs, q, points, up, model.wheel_torque_limit, 0.3) < 0.01
