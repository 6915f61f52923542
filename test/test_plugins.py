"""The plug-in points: vehicle layouts (rover_control.vehicles) and contact laws
(rover_control.contact) are found by name, refuse what they cannot serve with a clear error, and
the Coulomb law's friction polygons are what the optimiser and the climbing bound need."""

import math

import numpy as np
import pytest
import yaml

from rover_control.contact import contact_law, ContactError, friction_gauge
from rover_control.model.description import load_rover, rover_from_dict
from rover_control.model.resources import vehicle_path, vehicles
from rover_control.vehicles import layout_of, VehicleError


def _cfg(name='rocker_bogie_6w'):
    with open(vehicle_path(name), encoding='utf-8') as f:
        return yaml.safe_load(f)


@pytest.mark.parametrize('name', vehicles())
def test_every_vehicle_names_a_layout_that_exists(name):
    model = load_rover(name)
    layout = layout_of(model)
    assert layout.name == model.layout
    sides = layout.sides()
    assert [s.name for s in sides] == ['left', 'right']
    assert sorted(k for s in sides for k in s.wheels) == list(range(len(model.wheels)))


def test_the_rocker_bogie_sides():
    model = load_rover('rocker_bogie_6w')
    names = model.wheel_names
    for side in layout_of(model).sides():
        assert [names[k] for k in side.wheels] == [f'{p}_{side.name}'
                                                   for p in ('front', 'middle', 'rear')]
        assert side.rocker == f'{side.name}_rocker_joint'
        assert side.bogie == f'{side.name}_bogie_joint'
        assert side.bogie_wheels == side.wheels[:2] and side.rear == side.wheels[2]


def test_the_turning_centre_is_on_the_unsteered_wheels_line():
    model = load_rover('rocker_bogie_6w')
    centres = model.wheel_centres()
    middle = [k for k, w in enumerate(model.wheels) if not w.steering]
    assert layout_of(model).turning_centre_x(centres) == pytest.approx(
        centres[middle, 0].mean())


def four_wheel_config() -> dict:
    """The rocker-bogie file without bogies: each rocker carries a front and a rear wheel
    directly (four wheels, still ``layout: rocker_bogie``)."""
    cfg = _cfg()
    cfg['links'] = [e for e in cfg['links'] if 'bogie' not in e['name']
                    and e['name'] not in ('front_left_fork', 'middle_left_wheel')]
    for e in cfg['links']:
        if e['name'] == 'front_left_wheel':
            e.update(parent='left_rocker', joint={**e['joint'], 'xyz': [0.2, 0.0, -0.14]})
    cfg['wheels'] = [{'name': w['name'], 'link': w['link'], 'joint': w['joint']}
                     for w in cfg['wheels'] if 'middle' not in w['name']]
    return cfg


def test_a_layout_that_does_not_fit_the_tree_says_why():
    cfg = four_wheel_config()
    model = rover_from_dict(cfg, source='four wheels')
    with pytest.raises(VehicleError, match='bogies'):
        layout_of(model).sides()
    cfg['layout'] = 'generic'
    sides = layout_of(rover_from_dict(cfg, source='four wheels')).sides()
    assert [len(s.wheels) for s in sides] == [2, 2] and not any(s.rocker_bogie for s in sides)


@pytest.mark.parametrize('name', ['no_such_layout', 'base', '../x'])
def test_an_unknown_layout_is_refused(name):
    cfg = _cfg()
    cfg['layout'] = name
    with pytest.raises(VehicleError, match='layout'):
        layout_of(rover_from_dict(cfg, source='test'))


@pytest.mark.parametrize('name', ['no_such_law', 'base'])
def test_an_unknown_contact_law_is_refused(name):
    with pytest.raises(ContactError):
        contact_law(name)


def test_coulomb_slope_is_what_it_is_given():
    assert contact_law('coulomb').slope(0.2, 10.0) == 0.0
    assert contact_law('coulomb', slope=1.5).slope(-0.1, 3.0) == 1.5
    with pytest.raises(ContactError):
        contact_law('coulomb', slope=math.nan)


@pytest.mark.parametrize('facets', [4, 8, 16])
def test_the_inscribed_polygon_touches_the_ellipse_at_its_vertices(facets):
    law = contact_law('coulomb')
    for ratio in (1.0, 0.5):
        rows = law.friction_rows(facets, ratio)
        a = 2.0 * math.pi * np.arange(facets) / facets
        verts = np.column_stack([np.cos(a), ratio * np.sin(a)])
        # every vertex is on the boundary (gauge 1) and inside every facet
        gauge = friction_gauge(rows, np.ones(facets), verts[:, 0], verts[:, 1])
        assert gauge == pytest.approx(np.ones(facets))
        # a point on the ellipse between vertices lies outside the polygon: inscribed
        mid = a + math.pi / facets
        out = friction_gauge(rows, np.ones(facets), np.cos(mid), ratio * np.sin(mid))
        assert np.all(out > 1.0)


def test_the_bounding_polygon_contains_the_cone():
    rows = contact_law('coulomb').bounding_rows(16)
    phi = np.linspace(0.0, 2.0 * math.pi, 16 * 40 + 1)      # the facet midpoints included
    support = (rows @ np.vstack([np.cos(phi), np.sin(phi)])).max(axis=0)
    assert np.all(support <= 1.0 + 1e-12)              # the unit circle is inside
    # its vertices lie 1 / cos(pi / 16) out: at most 2% beyond the cone
    assert support.min() == pytest.approx(math.cos(math.pi / 16))
