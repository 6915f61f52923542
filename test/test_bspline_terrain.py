"""B-spline terrain: the surface and its derivatives, the terrain files, and the plant's
heightfield built from it (checked against pybullet ray casts)."""

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient
import pytest
import yaml

from rover_control.model.bspline_terrain import BSplineTerrain, load_terrain, TerrainFileError
from rover_sim.terrain import parse_course, Terrain, TerrainError

SHIPPED = ('saddle', 'valley_ridge', 'random_patch')
RESOLUTION = 0.02      # m: the plant's heightfield within 2 mm of each shipped spline


def quadratic(x, y):
    """z = 0.1 x^2 - 0.05 y^2 + 0.02 x y (m): in the bicubic spline space, so reproduced."""
    return 0.1 * x ** 2 - 0.05 * y ** 2 + 0.02 * x * y


def quadratic_terrain():
    xs, ys = 0.3 + np.arange(9) * 0.25, -1.0 + np.arange(7) * 0.3
    gx, gy = np.meshgrid(xs, ys, indexing='ij')
    return BSplineTerrain(quadratic(gx, gy), 0.25, 0.3, x0=0.3, y0=-1.0), gx, gy


def off_grid_points(t, n=200, seed=0):
    x0, x1, y0, y1 = t.bounds
    rng = np.random.default_rng(seed)
    return rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)


def test_spline_passes_through_its_control_heights():
    rng = np.random.default_rng(4)
    h = rng.uniform(-0.1, 0.1, (8, 6))
    t = BSplineTerrain(h, 0.2, 0.3, x0=-0.5, y0=0.1)
    gx, gy = np.meshgrid(t.xs, t.ys, indexing='ij')
    assert np.max(np.abs(t.height(gx, gy) - h)) < 1e-9
    assert t.bounds == pytest.approx((-0.5, 0.9, 0.1, 1.6))


def test_a_bicubic_representable_surface_is_exact_off_the_grid():
    # The interpolating bicubic spline reproduces any polynomial of degree <= 3 in x and in y,
    # so values and derivatives agree to rounding.
    t, _, _ = quadratic_terrain()
    x, y = off_grid_points(t)
    assert np.max(np.abs(t.height(x, y) - quadratic(x, y))) < 1e-9
    zx, zy = t.gradient(x, y)
    assert np.max(np.abs(zx - (0.2 * x + 0.02 * y))) < 1e-8
    assert np.max(np.abs(zy - (-0.1 * y + 0.02 * x))) < 1e-8
    c = t.curvature(x, y)
    assert np.max(np.abs(c.zxx - 0.2)) < 1e-6
    assert np.max(np.abs(c.zxy - 0.02)) < 1e-6
    assert np.max(np.abs(c.zyy + 0.1)) < 1e-6
    ax, ay = 0.2 * x + 0.02 * y, -0.1 * y + 0.02 * x
    g = 1.0 + ax ** 2 + ay ** 2
    assert np.max(np.abs(c.gaussian - (0.2 * -0.1 - 0.02 ** 2) / g ** 2)) < 1e-6
    mean = ((1 + ay ** 2) * 0.2 - 2 * ax * ay * 0.02 + (1 + ax ** 2) * -0.1) / (2 * g ** 1.5)
    assert np.max(np.abs(c.mean - mean)) < 1e-6


def test_normal_is_unit_and_perpendicular_to_the_tangents():
    t, _, _ = quadratic_terrain()
    x, y = off_grid_points(t, seed=1)
    n = t.normal(x, y)
    zx, zy = t.gradient(x, y)
    assert n.shape == (len(x), 3)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert np.all(n[:, 2] > 0)
    tx = np.stack([np.ones_like(zx), np.zeros_like(zx), zx], axis=1)
    ty = np.stack([np.zeros_like(zy), np.ones_like(zy), zy], axis=1)
    assert np.max(np.abs(np.sum(n * tx, axis=1))) < 1e-12
    assert np.max(np.abs(np.sum(n * ty, axis=1))) < 1e-12
    assert t.normal(1.0, 0.0).shape == (3,)
    assert isinstance(t.height(1.0, 0.0), float)


def test_queries_outside_the_bounds_are_refused():
    t, _, _ = quadratic_terrain()
    with pytest.raises(ValueError, match='outside'):
        t.height(0.0, 0.0)
    with pytest.raises(ValueError, match='outside'):
        t.gradient(np.array([1.0, 1.0]), np.array([0.0, 5.0]))
    x, y = t.clamp([0.0, 5.0], [-3.0, 0.2])
    assert list(x) == [0.3, 2.3] and list(y) == pytest.approx([-1.0, 0.2])


def test_saddle_has_negative_gaussian_curvature_at_its_centre():
    t = load_terrain('saddle')
    x0, x1, y0, y1 = t.bounds
    c = t.curvature((x0 + x1) / 2, (y0 + y1) / 2)
    assert c.gaussian < 0 and c.zxx > 0 and c.zyy < 0


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_terrains_load_and_are_level_at_both_x_ends(name):
    t = load_terrain(name)
    assert t.name == name
    x0, x1, y0, y1 = t.bounds
    assert x0 == 0.0 and y0 == pytest.approx(-y1)
    assert 2.0 <= x1 - x0 <= 4.0 and 0.2 <= t.dx <= 0.3 and 0.2 <= t.dy <= 0.3
    ys = np.linspace(y0, y1, 50)
    for x in (x0, x1):
        assert np.max(np.abs(t.height(np.full_like(ys, x), ys))) < 1e-9
    gx, gy = np.meshgrid(np.linspace(x0, x1, 60), ys, indexing='ij')
    peak = np.max(np.abs(t.height(gx, gy)))
    assert 0.05 < peak < 0.2
    assert load_terrain(name + '.yaml').heights.shape == t.heights.shape


def test_random_generator_is_deterministic(tmp_path):
    def write(seed):
        path = tmp_path / f'r{seed}.yaml'
        path.write_text(yaml.safe_dump({'spacing': [0.25, 0.25], 'generator': {
            'kind': 'random', 'nx': 8, 'ny': 6, 'amplitude': 0.05, 'seed': seed}}))
        return load_terrain(path).heights
    a, b, c = write(3), write(3), write(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.shape == (8, 6) and np.max(np.abs(a)) == pytest.approx(0.05)


def test_a_heights_file_loads_with_its_origin(tmp_path):
    path = tmp_path / 'grid.yaml'
    path.write_text(yaml.safe_dump({'name': 'g', 'spacing': [0.2, 0.25], 'origin': [1.0, -0.5],
                                    'heights': [[0.0] * 5, [0.1] * 5, [0.2] * 5, [0.0] * 5]}))
    t = load_terrain(str(path))
    assert t.bounds == pytest.approx((1.0, 1.6, -0.5, 0.5))
    assert t.height(1.2, 0.3) == pytest.approx(0.1)


@pytest.mark.parametrize('cfg, key', [
    ({'spacing': [0.2, 0.2]}, 'heights'),
    ({'spacing': [0.2, 0.2], 'heights': [[0.0] * 4, [0.0] * 3, [0.0] * 4, [0.0] * 4]},
     'heights'),
    ({'spacing': [0.2, 0.2], 'heights': [[0.0] * 4] * 3}, 'heights'),
    ({'spacing': [0.2, 0.2], 'heights': [[0.0] * 3] * 5}, 'heights'),
    ({'spacing': [0.2, 0.2], 'heights': [['a'] * 4] * 4}, 'heights'),
    ({'spacing': [0.0, 0.2], 'heights': [[0.0] * 4] * 4}, 'spacing'),
    ({'spacing': [0.2, -1], 'heights': [[0.0] * 4] * 4}, 'spacing'),
    ({'heights': [[0.0] * 4] * 4}, 'spacing'),
    ({'spacing': [0.2, 0.2], 'generator': {'kind': 'wobbly'}}, 'kind'),
    ({'spacing': [0.2, 0.2], 'generator': {'kind': 'random', 'nx': 8, 'ny': 8,
                                           'amplitude': 0.1}}, 'seed'),
    ({'spacing': [0.5, 0.5], 'generator': {'kind': 'saddle', 'size': [1.0, 3.0],
                                           'amplitude': 0.1}}, 'at least 4'),
])
def test_bad_terrain_files_are_refused_clearly(tmp_path, cfg, key):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(TerrainFileError, match=key) as err:
        load_terrain(path)
    assert 'bad.yaml' in str(err.value)
    assert isinstance(err.value, ValueError)


def test_a_missing_terrain_file_is_refused_clearly():
    with pytest.raises(TerrainFileError, match='no_such_terrain'):
        load_terrain('no_such_terrain')


def test_bspline_course_feature_parses():
    assert parse_course('flat:1,bspline:saddle@lete_sand', grounds=True) == [
        ('flat', [1.0], None), ('bspline', ['saddle'], 'lete_sand')]
    for bad in ('bspline:no_such_terrain', 'bspline:'):
        with pytest.raises(TerrainError):
            parse_course(bad)


@pytest.mark.parametrize('name', ['saddle', 'valley_ridge', 'random_patch'])
def test_plant_heightfield_matches_the_spline(name):
    spline = load_terrain(name)
    sx0, sx1, sy0, sy1 = spline.bounds
    t = Terrain(f'flat:0.5,step:0.05,bspline:{name},flat:0.5', resolution=RESOLUTION)
    patch = t.patches[0]
    x_start, z_offset = 0.5, 0.05
    assert patch.x0 == x_start and patch.x1 == pytest.approx(x_start + sx1 - sx0)
    assert t.x_end == pytest.approx(patch.x1 + 0.5 + 3.0)
    client = BulletClient(connection_mode=pb.DIRECT)
    try:
        t.build(client)
        rng = np.random.default_rng(0)
        n = 400
        xs = rng.uniform(x_start, patch.x1, n)
        ys = rng.uniform(-t.width / 2 + 0.01, t.width / 2 - 0.01, n)
        hits = client.rayTestBatch([[x, y, 5.0] for x, y in zip(xs, ys)],
                                   [[x, y, -5.0] for x, y in zip(xs, ys)])
        assert all(h[0] >= 0 for h in hits)
        ray = np.array([h[3][2] for h in hits])
        # y beyond the spline's bounds: the height at the nearest bound (clamped)
        want = z_offset + spline.height(xs - x_start + sx0, np.clip(ys, sy0, sy1))
        assert np.max(np.abs(ray - want)) <= 2e-3
        model = np.array([t.height(x, y) for x, y in zip(xs, ys)])
        assert np.max(np.abs(ray - model)) < 1e-6
    finally:
        client.disconnect()
    assert t.height(x_start + 1e-9, 0.0) == pytest.approx(z_offset, abs=1e-6)
    assert t.height(patch.x1 + 0.25, 0.0) == pytest.approx(z_offset)
