"""The rover description: loading, mirroring, kinematics, URDF."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from rover_control.model.description import load_rover, rover_from_dict, RoverConfigError
from rover_control.model.urdf import rover_urdf


def test_six_wheels_named_in_config_order(model):
    assert model.wheel_names == ('front_left', 'middle_left', 'rear_left',
                                 'front_right', 'middle_right', 'rear_right')
    assert [w.name for w in model.steered_wheels] == ['front_left', 'rear_left',
                                                      'front_right', 'rear_right']


def test_size_matches_seed_002(model):
    """About 0.48 x 0.64 x 0.48 m (width x length x height), level on flat ground."""
    c = model.wheel_centres()
    r, w = model.wheel_radius, model.wheel_width
    length = c[:, 0].max() - c[:, 0].min() + 2 * r
    width = c[:, 1].max() - c[:, 1].min() + w
    ground = c[:, 2].min() - r
    top = max(s.xyz[2] + s.size[2] / 2 for s in model.links['base_link'].shapes)
    assert length == pytest.approx(0.64, abs=0.01)
    assert width == pytest.approx(0.48, abs=0.01)
    assert top - ground == pytest.approx(0.48, abs=0.01)
    assert np.allclose(c[:, 2], c[0, 2])  # all six wheels on one plane when level


def test_mirror_is_symmetric(model):
    c = model.wheel_centres()
    left, right = c[:3], c[3:]
    assert np.allclose(left[:, [0, 2]], right[:, [0, 2]])
    assert np.allclose(left[:, 1], -right[:, 1])
    # axes kept: positive wheel spin rolls forward on both sides
    assert np.allclose(model.wheel_axles(), [[0, 1, 0]] * 6)


def test_bogie_rotation_moves_its_wheels_only(model):
    q = {'left_bogie_joint': 0.2}
    c0, c1 = model.wheel_centres(), model.wheel_centres(q)
    moved = np.linalg.norm(c1 - c0, axis=1) > 1e-9
    assert moved.tolist() == [True, True, False, False, False, False]
    # rigid bogie: the distance between its two wheel centres is unchanged
    assert np.linalg.norm(c1[0] - c1[1]) == pytest.approx(np.linalg.norm(c0[0] - c0[1]))


def test_point_jacobian_matches_finite_difference(model):
    q = {'left_rocker_joint': 0.1, 'left_bogie_joint': -0.3, 'front_left_steering_joint': 0.4}
    jac = model.point_jacobian('front_left_wheel', [0.0, 0.0, 0.0], q)
    eps = 1e-6
    for col, name in enumerate(model.movable_joints):
        qp = dict(q)
        qp[name] = qp.get(name, 0.0) + eps
        fd = (model.wheel_centres(qp)[0] - model.wheel_centres(q)[0]) / eps
        assert np.allclose(jac[:, col], fd, atol=1e-5), name


def test_mass_and_inertia_are_physical(model):
    assert model.total_mass == pytest.approx(12.7)
    for link in model.links.values():
        eig = np.linalg.eigvalsh(link.inertial.inertia)
        assert np.all(eig > 0), link.name
        # triangle inequality of principal moments
        assert eig[0] + eig[1] >= eig[2] - 1e-12, link.name


def test_urdf_has_every_link_and_joint(model):
    root = ET.fromstring(rover_urdf(model))
    assert {e.get('name') for e in root.findall('link')} == set(model.links)
    joints = {e.get('name'): e for e in root.findall('joint')}
    assert set(joints) == set(model.joints)
    assert joints['front_left_wheel_joint'].get('type') == 'continuous'
    limit = joints['left_bogie_joint'].find('limit')
    assert float(limit.get('lower')) == pytest.approx(-0.9)
    wheel = next(e for e in root.findall('link') if e.get('name') == 'front_left_wheel')
    assert wheel.find('collision/geometry/sphere') is not None   # the configured contact shape
    assert wheel.find('visual/geometry/cylinder') is not None


def _minimal():
    return {
        'name': 'mini', 'wheel': {'radius': 0.1, 'width': 0.05, 'mass': 1.0},
        'links': [
            {'name': 'base_link', 'mass': 5.0, 'shapes': [{'box': {'size': [0.4, 0.3, 0.1]}}]},
            {'name': 'w', 'parent': 'base_link', 'wheel': True,
             'joint': {'name': 'wj', 'kind': 'wheel', 'xyz': [0, 0.2, 0], 'axis': [0, 1, 0]}},
        ],
        'wheels': [{'name': 'w', 'link': 'w', 'joint': 'wj'}],
    }


def test_minimal_description_loads():
    m = rover_from_dict(_minimal(), 'mini')
    assert m.wheel_names == ('w',)
    assert m.total_mass == pytest.approx(6.0)


@pytest.mark.parametrize('mutate, message', [
    (lambda c: c['links'][1].update(parent='nowhere'), 'parent'),
    (lambda c: c['links'][1]['joint'].update(kind='magic'), 'kind'),
    (lambda c: c['wheels'].clear(), 'every wheel joint'),
    (lambda c: c['links'][0].update(mass=-1.0), 'mass'),
    (lambda c: c['links'][1]['joint'].update(axis=[0, 0, 0]), 'axis'),
    (lambda c: c.update(constraints=[{'name': 'g', 'kind': 'gear', 'joints': ['wj', 'x'],
                                      'ratio': -1}]), 'gear'),
])
def test_malformed_description_is_refused_with_a_reason(mutate, message):
    cfg = _minimal()
    mutate(cfg)
    with pytest.raises(RoverConfigError, match=message):
        rover_from_dict(cfg, 'mini')


def test_missing_config_file_names_the_places_searched():
    with pytest.raises(FileNotFoundError, match='looked in'):
        load_rover('no_such_rover.yaml')


def test_bar_shape_spans_its_end_points(model):
    # the rocker's rear arm runs from the pivot to the rear steering joint
    bar = model.links['left_rocker'].shapes[0]
    assert bar.size[0] == pytest.approx(math.hypot(0.26, 0.06))
    assert bar.xyz == pytest.approx((-0.13, 0.0, -0.03))
