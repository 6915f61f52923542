"""Plain-float 3x3 matrices and 3-vectors for hot paths.

A rotation is a row-major 9-tuple of floats, a vector a 3-tuple. For the handful of products a
kinematic tree walk does per control period these are several times faster than numpy on 3x3
arrays (no array allocation, no dispatch). Pure: no rclpy, no units of their own (they carry
whatever the caller's vectors are in; angles in rad).
"""

from __future__ import annotations

import math

import numpy as np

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
