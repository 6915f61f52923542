"""Terrain courses: parsing, the height model, and agreement with pybullet's collision surface."""

import math

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient
import pytest

from rover_sim.terrain import named_course, parse_course, Terrain, TerrainError

COURSE = ('flat:1,ditch:0.032:0.073,flat:0.5,step:0.1,flat:0.5,slope:30:1,'
          'rough:2:0.04:0.3:3,hills:2:0.1:1.0:2:8')


def test_course_heights_follow_the_features():
    t = Terrain('flat:1,step:0.1,flat:1,slope:20:1,flat:1')
    assert t.height(0.5) == pytest.approx(0.0)
    assert t.height(1.5) == pytest.approx(0.1)
    assert t.height(2.5) == pytest.approx(0.1 + 0.5 * math.tan(math.radians(20)))
    assert t.profile_angle(2.5) == pytest.approx(math.radians(20))
    assert t.height(-2.0) == pytest.approx(0.0)  # the run-up behind the start


def test_ditch_has_its_depth_and_width():
    t = Terrain('flat:1,ditch:0.032:0.073,flat:1')
    assert t.height(1.0365) == pytest.approx(-0.032)
    assert t.height(0.99) == pytest.approx(0.0)
    assert t.height(1.08) == pytest.approx(0.0)


def test_level_pieces_are_one_box():
    assert len(Terrain('flat:1,flat:2').segments) == 1


@pytest.mark.parametrize('bad', ['', 'wobble:1', 'flat:-1', 'slope:88:1', 'ditch:0:1',
                                 'step', 'flat:x', 'rough:1:0.1:0', 'flat:nan'])
def test_bad_course_is_refused(bad):
    with pytest.raises(TerrainError):
        parse_course(bad)


def test_named_courses_parse():
    for kind in ('flat', 'slope', 'step', 'ditch', 'rough', 'hills'):
        parse_course(named_course(kind))
    with pytest.raises(TerrainError):
        named_course('course')


def test_height_model_matches_pybullet_ray_casts():
    t = Terrain(COURSE, resolution=0.01)
    client = BulletClient(connection_mode=pb.DIRECT)
    try:
        t.build(client)
        rng = np.random.default_rng(0)
        errors = []
        for _ in range(1500):
            x, y = rng.uniform(-2.9, t.x_end - 0.1), rng.uniform(-1.9, 1.9)
            hit = client.rayTest([x, y, 5.0], [x, y, -5.0])[0]
            assert hit[0] >= 0, (x, y)
            errors.append(hit[3][2] - t.height(x, y))
        assert np.max(np.abs(errors)) < 1e-5
    finally:
        client.disconnect()


def test_hills_slope_about_both_axes():
    t = Terrain('hills:3:0.1:1.0:2:8')
    p = t.patches[0]
    gx, gy = np.gradient(p.heights, p.dx, p.dy)
    inner = slice(40, -40)
    assert np.max(np.abs(gx[inner])) > 0.1 and np.max(np.abs(gy[inner])) > 0.1


def test_same_seed_same_rough_ground():
    a = Terrain('rough:1:0.04:0.3:7').patches[0].heights
    b = Terrain('rough:1:0.04:0.3:7').patches[0].heights
    c = Terrain('rough:1:0.04:0.3:8').patches[0].heights
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.max(np.abs(a)) == pytest.approx(0.04, rel=0.05)


def test_a_feature_may_name_its_own_ground():
    assert parse_course('flat:1,slope:5:2@lete_sand', grounds=True) == [
        ('flat', [1.0], None), ('slope', [5.0, 2.0], 'lete_sand')]
    with pytest.raises(TerrainError, match='unknown ground'):
        parse_course('flat:1@quicksand')
    t = Terrain('flat:1,flat:2@rigid,flat:1')        # coplanar, but not one ground: 4 boxes
    assert [s.ground for s in t.segments] == [None, 'rigid', None]
    assert t.grounds == {'rigid'}
    client = BulletClient(connection_mode=pb.DIRECT)
    try:
        bodies = t.build(client, default_ground='lete_sand')
        assert list(bodies.values()) == ['lete_sand', 'rigid', 'lete_sand']
        friction = [client.getDynamicsInfo(b, -1)[1] for b in bodies]
        assert friction == [0.0, 1.0, 0.0]      # soil bodies: the soil law's forces only
    finally:
        client.disconnect()
