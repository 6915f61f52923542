"""Rotations, quaternions and cross products: the one place the package writes them.

Conventions: a quaternion is ``(x, y, z, w)`` (ROS, scipy's ``as_quat``), the rotation it
gives maps body coordinates into world coordinates (``v_world = R v_body``); roll-pitch-yaw is
URDF / REP 103's fixed-axis convention, ``R = Rz(yaw) Ry(pitch) Rx(roll)``; angles in rad; no
units of their own otherwise (vectors carry the caller's). Pure: numpy only, no rclpy.

Two forms of the same maths:

* numpy (3x3 arrays, (n, 3) rows): for set-up and batch work, and where a caller holds arrays;
* plain floats (a 3x3 matrix as a row-major 9-tuple, a vector as a 3-tuple): for the hot
  paths of the kinematic tree walk and the traction loop, where numpy's per-call overhead
  (about 1 us per operation on a 3-vector) would be most of the cost.

``test/test_spatial.py`` holds every function against ``scipy.spatial.transform.Rotation``
(the reference: scipy is not used here because a Rotation object costs tens of microseconds to
build, more than the products these paths make).
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np


class SpatialError(ValueError):
    """A quaternion that is not a rotation (zero, non-finite, or not 4 components)."""


# --------------------------------------------------------------------------------------------
# numpy forms
# --------------------------------------------------------------------------------------------

def rot_x(a: float) -> np.ndarray:
    """Rotation matrix about x by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation matrix about y by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation matrix about z by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_matrix(rpy: Iterable[float]) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) to a rotation matrix: Rz(y) Ry(p) Rx(r)."""
    r, p, y = (float(v) for v in rpy)
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def skew(v: Sequence[float]) -> np.ndarray:
    """[v]x, the 3x3 matrix with [v]x u = v x u."""
    x, y, z = (float(c) for c in v)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def axis_angle_matrix(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rotation by ``angle`` rad about the unit vector ``axis`` (Rodrigues' formula)."""
    return np.array(axis_rotation9(as_vec3(axis), float(angle))).reshape(3, 3)


def homogeneous(rotation: np.ndarray, translation: Iterable[float]) -> np.ndarray:
    """4x4 homogeneous transform from a 3x3 rotation and a translation."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = np.asarray(translation, dtype=float)
    return t


def quaternion_matrix(q: Sequence[float]) -> np.ndarray:
    """3x3 rotation of a quaternion (x, y, z, w), normalised first. Raises SpatialError for a
    zero or non-finite one."""
    return np.array(quaternion_mat9(q)).reshape(3, 3)


def matrix_quaternion(r) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix (Shepperd's method; the sign is
    that of the largest of w, x, y, z)."""
    return np.array(mat9_quaternion(np.asarray(r, dtype=float).reshape(9).tolist()))


def world_up_in_body(q: Sequence[float]) -> np.ndarray:
    """The world's +z in body coordinates, R^T e_z (the third row of R), of a body -> world
    quaternion (x, y, z, w). Raises SpatialError for a zero or non-finite one."""
    x, y, z, w = _unit_quaternion(q)
    return np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])


def quaternion_angle(a: Sequence[float], b: Sequence[float]) -> float:
    """Rotation angle (rad, [0, pi]) between the rotations of two quaternions (x, y, z, w),
    either sign of either."""
    dot = abs(sum(x * y for x, y in zip(a, b)))
    na = math.sqrt(sum(x * x for x in a))
    nb = math.sqrt(sum(x * x for x in b))
    return 2.0 * math.acos(min(1.0, dot / (na * nb)))


def euler_from_quaternion(q: Sequence[float]) -> np.ndarray:
    """(roll, pitch, yaw), rad, of a quaternion (x, y, z, w): R = Rz(yaw) Ry(pitch) Rx(roll),
    pitch in [-pi/2, pi/2]. At pitch +-pi/2 (gimbal lock: only roll -+ yaw is defined) yaw is
    taken as 0."""
    m = quaternion_mat9(q)
    pitch = math.asin(max(-1.0, min(1.0, -m[6])))
    if math.hypot(m[0], m[3]) < 1e-9:
        return np.array([math.atan2(m[1] if m[6] < 0.0 else -m[1], m[4]), pitch, 0.0])
    return np.array([math.atan2(m[7], m[8]), pitch, math.atan2(m[3], m[0])])


def yaw_of(r: np.ndarray) -> float:
    """Yaw (rad) of a rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return math.atan2(r[1, 0], r[0, 0])


def wrap_angle(a: float) -> float:
    """``a`` wrapped into (-pi, pi]."""
    out = math.fmod(a + math.pi, 2.0 * math.pi)
    if out <= 0.0:
        out += 2.0 * math.pi
    return out - math.pi


_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


def cross(a, b) -> np.ndarray:
    """a x b over the last axis, broadcasting: 3-vectors, (n, 3) rows against rows, or one
    3-vector against every row (np.cross is several times slower on these small arrays)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return a.take(_NEXT, -1) * b.take(_PREV, -1) - a.take(_PREV, -1) * b.take(_NEXT, -1)


def cross_each(w: Sequence[float], p: np.ndarray) -> np.ndarray:
    """w x p_k for every row p_k of an (n, 3) array, as p @ [w]x^T (faster than ``cross`` with
    one side broadcast)."""
    w0, w1, w2 = float(w[0]), float(w[1]), float(w[2])
    return p @ np.array([[0.0, w2, -w1], [-w2, 0.0, w0], [w1, -w0, 0.0]])


# --------------------------------------------------------------------------------------------
# Plain-float forms (a 3x3 matrix is a row-major 9-tuple, a vector a 3-tuple)
# --------------------------------------------------------------------------------------------

IDENTITY9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def as_mat9(m) -> tuple:
    """A 3x3 array as a row-major 9-tuple of floats."""
    return tuple(float(x) for x in np.asarray(m, dtype=float).reshape(9))


def as_vec3(v) -> tuple:
    """The first three entries of v as a 3-tuple of floats."""
    return (float(v[0]), float(v[1]), float(v[2]))


def matmul9(a: tuple, b: tuple) -> tuple:
    """a @ b of two 3x3 9-tuples."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return (a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
            a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8)


def matvec9(a: tuple, v: tuple) -> tuple:
    """a @ v of a 3x3 9-tuple and a 3-vector."""
    x, y, z = v
    return (a[0] * x + a[1] * y + a[2] * z, a[3] * x + a[4] * y + a[5] * z,
            a[6] * x + a[7] * y + a[8] * z)


def axis_rotation9(k: tuple, angle: float) -> tuple:
    """Rotation by ``angle`` rad about the unit axis k (Rodrigues' formula) as a 9-tuple."""
    c, s = math.cos(angle), math.sin(angle)
    v = 1.0 - c
    x, y, z = k
    return (c + x * x * v, x * y * v - z * s, x * z * v + y * s,
            y * x * v + z * s, c + y * y * v, y * z * v - x * s,
            z * x * v - y * s, z * y * v + x * s, c + z * z * v)


# a coordinate axis (+-e_x, +-e_y, +-e_z) -> (index, sign), for matmul_axis9
AXIS_CODES = {(1.0, 0.0, 0.0): (0, 1.0), (0.0, 1.0, 0.0): (1, 1.0), (0.0, 0.0, 1.0): (2, 1.0),
              (-1.0, 0.0, 0.0): (0, -1.0), (0.0, -1.0, 0.0): (1, -1.0),
              (0.0, 0.0, -1.0): (2, -1.0)}


def matmul_axis9(r: tuple, code: tuple, angle: float) -> tuple:
    """r @ Rot(sign e_i, angle) for a coordinate axis (``AXIS_CODES``): two columns of r mix,
    the same product as ``matmul9(r, axis_rotation9(axis, angle))`` at a third of the cost."""
    i, sign = code
    c, s = math.cos(angle), sign * math.sin(angle)
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
    if i == 1:      # Ry: col0' = c col0 - s col2, col2' = s col0 + c col2
        return (c * r0 - s * r2, r1, s * r0 + c * r2, c * r3 - s * r5, r4, s * r3 + c * r5,
                c * r6 - s * r8, r7, s * r6 + c * r8)
    if i == 2:      # Rz: col0' = c col0 + s col1, col1' = -s col0 + c col1
        return (c * r0 + s * r1, c * r1 - s * r0, r2, c * r3 + s * r4, c * r4 - s * r3, r5,
                c * r6 + s * r7, c * r7 - s * r6, r8)
    # Rx: col1' = c col1 + s col2, col2' = -s col1 + c col2
    return (r0, c * r1 + s * r2, c * r2 - s * r1, r3, c * r4 + s * r5, c * r5 - s * r4,
            r6, c * r7 + s * r8, c * r8 - s * r7)


def turn3(k: tuple, c: float, s: float, v: tuple) -> tuple:
    """Rot(k, psi) v for the unit axis k, c = cos psi, s = sin psi (Rodrigues' formula,
    v c + (k x v) s + k (k . v)(1 - c))."""
    kx, ky, kz = k
    x, y, z = v
    d = (kx * x + ky * y + kz * z) * (1.0 - c)
    return (x * c + (ky * z - kz * y) * s + kx * d, y * c + (kz * x - kx * z) * s + ky * d,
            z * c + (kx * y - ky * x) * s + kz * d)


def cross3(a: tuple, b: tuple) -> tuple:
    """a x b of two 3-tuples."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def unit3(v: tuple, floor: float = 1e-12) -> tuple:
    """v / |v|, |v| floored at ``floor``."""
    n = max(math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), floor)
    return (v[0] / n, v[1] / n, v[2] / n)


def _unit_quaternion(q) -> tuple:
    if len(q) != 4:
        raise SpatialError(f'a quaternion has 4 components (x, y, z, w), got {len(q)}')
    x, y, z, w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not 1e-9 <= n < math.inf:        # also false for NaN
        raise SpatialError(f'quaternion {tuple(q)!r} is not a finite non-zero rotation')
    return x / n, y / n, z / n, w / n


def quaternion_mat9(q: Sequence[float]) -> tuple:
    """``quaternion_matrix`` as a row-major 9-tuple (normalised first; SpatialError for a zero
    or non-finite quaternion)."""
    x, y, z, w = _unit_quaternion(q)
    return (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y))


def mat9_quaternion(m) -> tuple:
    """``matrix_quaternion`` of a row-major 9-sequence of floats, as a 4-tuple."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, s / 4)
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2.0
        q = (s / 4, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2.0
        q = ((m01 + m10) / s, s / 4, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2.0
        q = ((m02 + m20) / s, (m12 + m21) / s, s / 4, (m10 - m01) / s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
