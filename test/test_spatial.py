"""rover_control.model.spatial against scipy.spatial.transform.Rotation (the reference)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rover_control.model import spatial

RNG = np.random.default_rng(7)
QUATS = np.vstack([Rotation.random(200, random_state=3).as_quat(),
                   # near the branches of Shepperd's method and the singular pitch
                   Rotation.from_euler('xyz', [[0, 0, math.pi], [math.pi, 0, 0], [0, math.pi, 0],
                                               [0.3, math.pi / 2, 0.2], [-2.5, math.pi / 2, 0.4],
                                               [0.3, -math.pi / 2, 0.2], [2.0, -math.pi / 2, -1.0],
                                               [0, 0, 0]]).as_quat()])


def test_quaternion_matrix_and_back():
    for q in QUATS:
        r = Rotation.from_quat(q).as_matrix()
        assert np.allclose(spatial.quaternion_matrix(q), r, atol=1e-12)
        assert np.allclose(spatial.quaternion_matrix(3.7 * q), r, atol=1e-12)   # normalised
        back = spatial.matrix_quaternion(r)
        assert np.linalg.norm(back) == pytest.approx(1.0)
        assert min(np.linalg.norm(back - q), np.linalg.norm(back + q)) < 1e-9
        assert np.allclose(spatial.quaternion_mat9(q), r.reshape(9), atol=1e-12)
        assert np.allclose(spatial.mat9_quaternion(r.reshape(9).tolist()), back, atol=1e-15)


@pytest.mark.parametrize('bad', [(0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0),
                                 (math.inf, 0.0, 0.0, 1.0)])
def test_a_quaternion_that_is_no_rotation_is_refused(bad):
    for f in (spatial.quaternion_matrix, spatial.quaternion_mat9, spatial.world_up_in_body):
        with pytest.raises(spatial.SpatialError):
            f(bad)


def test_elementary_and_rpy_rotations():
    for a in np.linspace(-3.0, 3.0, 13):
        for axis, f in (('x', spatial.rot_x), ('y', spatial.rot_y), ('z', spatial.rot_z)):
            assert np.allclose(f(a), Rotation.from_euler(axis, a).as_matrix(), atol=1e-12)
    for rpy in RNG.uniform(-3.0, 3.0, (50, 3)):
        ref = Rotation.from_euler('xyz', rpy).as_matrix()    # extrinsic x, y, z = Rz Ry Rx
        assert np.allclose(spatial.rpy_matrix(rpy), ref, atol=1e-12)


def test_euler_yaw_and_up():
    for q in QUATS:
        rot = Rotation.from_quat(q)
        rpy = spatial.euler_from_quaternion(q)
        assert np.allclose(spatial.rpy_matrix(rpy), rot.as_matrix(), atol=1e-7)
        assert -math.pi / 2 <= rpy[1] <= math.pi / 2
        r = rot.as_matrix()
        assert spatial.yaw_of(r) == pytest.approx(math.atan2(r[1, 0], r[0, 0]))
        assert np.allclose(spatial.world_up_in_body(q), rot.inv().apply([0.0, 0.0, 1.0]),
                           atol=1e-12)
    for rpy in RNG.uniform([-3, -1.5, -3], [3, 1.5, 3], (50, 3)):
        q = Rotation.from_euler('xyz', rpy).as_quat()
        assert np.allclose(spatial.euler_from_quaternion(q), rpy, atol=1e-9)
        assert spatial.yaw_of(spatial.quaternion_matrix(q)) == pytest.approx(rpy[2])


def test_axis_angle_forms_agree_with_rotvec():
    for _ in range(100):
        k = RNG.normal(size=3)
        k /= np.linalg.norm(k)
        a = RNG.uniform(-4.0, 4.0)
        ref = Rotation.from_rotvec(a * k).as_matrix()
        assert np.allclose(spatial.axis_angle_matrix(k, a), ref, atol=1e-12)
        assert np.allclose(spatial.axis_rotation9(tuple(k), a), ref.reshape(9), atol=1e-12)
        v = tuple(RNG.normal(size=3))
        assert np.allclose(spatial.turn3(tuple(k), math.cos(a), math.sin(a), v), ref @ v,
                           atol=1e-12)
    for axis, code in spatial.AXIS_CODES.items():
        r = tuple(Rotation.random(random_state=5).as_matrix().reshape(9))
        a = 0.7
        ref = np.array(r).reshape(3, 3) @ Rotation.from_rotvec(a * np.array(axis)).as_matrix()
        assert np.allclose(spatial.matmul_axis9(r, code, a), ref.reshape(9), atol=1e-12)


def test_quaternion_angle():
    for _ in range(50):
        a, b = Rotation.random(2, random_state=int(RNG.integers(1e6)))
        ref = (a.inv() * b).magnitude()
        assert spatial.quaternion_angle(a.as_quat(), b.as_quat()) == pytest.approx(ref, abs=1e-6)
        assert spatial.quaternion_angle(a.as_quat(), -b.as_quat()) == pytest.approx(ref, abs=1e-6)


def test_products_and_cross():
    a, b = RNG.normal(size=(2, 3, 3))
    v = RNG.normal(size=3)
    m9a, m9b = spatial.as_mat9(a), spatial.as_mat9(b)
    assert np.allclose(spatial.matmul9(m9a, m9b), (a @ b).reshape(9))
    assert np.allclose(spatial.matvec9(m9a, spatial.as_vec3(v)), a @ v)
    assert spatial.IDENTITY9 == spatial.as_mat9(np.eye(3))
    rows_a, rows_b = RNG.normal(size=(2, 6, 3))
    assert np.allclose(spatial.cross(rows_a, rows_b), np.cross(rows_a, rows_b))
    assert np.allclose(spatial.cross(v, rows_b), np.cross(v, rows_b))
    assert np.allclose(spatial.cross_each(v, rows_b), np.cross(v, rows_b))
    assert np.allclose(spatial.cross(v, rows_a[0]), np.cross(v, rows_a[0]))
    assert np.allclose(spatial.cross3(tuple(v), tuple(rows_a[0])), np.cross(v, rows_a[0]))
    assert np.allclose(spatial.skew(v) @ rows_a[0], np.cross(v, rows_a[0]))
    u = spatial.unit3(tuple(v))
    assert np.allclose(u, v / np.linalg.norm(v))
    h = spatial.homogeneous(a, v)
    assert np.allclose(h[:3, :3], a) and np.allclose(h[:3, 3], v) and h[3, 3] == 1.0


def test_wrap_angle():
    for a in np.linspace(-20.0, 20.0, 401):
        w = spatial.wrap_angle(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
    assert spatial.wrap_angle(math.pi) == pytest.approx(math.pi)
