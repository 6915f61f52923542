"""The walk of a vehicle's kinematic tree: every link's pose and every joint's frame in
base_link at joint angles q, in plain floats, cached for the last distinct angles.

Chain rule (seed 002 eq. (8), the D-H chain body -> differential -> rocker -> bogie ->
steering -> axle, written per joint as in URDF): ``T_parent_child(q) = origin @ Rot(axis, q)``
(``Joint.transform``), so a link's pose is its parent's times that, and a joint's frame is its
origin point and its axis in base_link (the axis is fixed in the child frame). Rotations are
row-major 9-tuples, points and axes 3-tuples (``rover_control.model.spatial``): for the few
products per joint a control period needs, several times faster than numpy.

A wheel's own spin moves nothing below it when nothing hangs from the wheel, so by default those
angles are not part of the key and the wheel links are left at zero spin
(``rotate_leaf_wheels=True`` rotates them too, for the links' full poses).

Pure: no rclpy. Lengths in m, angles in rad.
"""

from __future__ import annotations

import math
from typing import Mapping, Optional

from rover_control.model.spatial import (as_mat9, as_vec3, AXIS_CODES, axis_rotation9,
                                         IDENTITY9, matmul9, matmul_axis9, matvec9)


class TreePoses:
    """The tree at one set of joint angles (read-only by convention: shared by every caller
    with the same angles).

    links: {link: (rotation 9-tuple, origin 3-tuple)} in base_link; frames: {joint: (origin,
    unit axis)} in base_link (as ``RoverModel.joint_frames``); key: the angles, in
    ``TreeWalk.key_joints`` order.
    """

    __slots__ = ('links', 'frames', 'key')

    def __init__(self, links: dict, frames: dict, key: tuple):
        self.links, self.frames, self.key = links, frames, key


class TreeWalk:
    """The walk of ``model``'s tree (a RoverModel: ``joints`` in tree order, ``wheels``,
    ``root``); see the module docstring."""

    def __init__(self, model, rotate_leaf_wheels: bool = False):
        wheel_links = {w.link for w in model.wheels}
        parents = {j.parent for j in model.joints.values()}
        self.root = model.root
        self._steps = []
        keys = []
        for name, j in model.joints.items():          # tree order: a parent before its child
            origin = j.origin()
            rot9 = as_mat9(origin[:3, :3])
            leaf_wheel = j.kind == 'wheel' and j.child in wheel_links and j.child not in parents
            rotates = j.kind != 'fixed' and (rotate_leaf_wheels or not leaf_wheel)
            if rotates:
                keys.append(name)
            axis = as_vec3(j.axis)
            self._steps.append((name, j.parent, j.child, None if rot9 == IDENTITY9 else rot9,
                                as_vec3(origin[:3, 3]), axis, AXIS_CODES.get(axis),
                                len(keys) - 1 if rotates else None))
        self.key_joints = tuple(keys)
        self._cache: Optional[TreePoses] = None

    def key(self, q: Optional[Mapping[str, float]]) -> tuple:
        """The angles of ``key_joints`` in q (rad; missing = 0) as a tuple of floats."""
        q = q or {}
        return tuple([float(q.get(name, 0.0)) for name in self.key_joints])

    def at(self, q: Optional[Mapping[str, float]] = None, key: Optional[tuple] = None
           ) -> TreePoses:
        """The poses at joint angles ``q`` (or at ``key``, angles in ``key_joints`` order).
        Raises ValueError for a non-finite angle."""
        if key is None:
            key = self.key(q)
        cache = self._cache
        if cache is not None and cache.key == key:
            return cache
        if not math.isfinite(sum(key)):     # NaN / inf anywhere (or absurdly large angles)
            bad = [n for n, a in zip(self.key_joints, key) if not math.isfinite(a)]
            raise ValueError(f'joint angles must be finite: {", ".join(bad) or key}')
        links = {self.root: (IDENTITY9, (0.0, 0.0, 0.0))}
        frames = {}
        for name, parent, child, rot9, pos, axis, code, kidx in self._steps:
            rp, pp = links[parent]
            rf = rp if rot9 is None else matmul9(rp, rot9)
            x, y, z = pos
            pf = (rp[0] * x + rp[1] * y + rp[2] * z + pp[0],
                  rp[3] * x + rp[4] * y + rp[5] * z + pp[1],
                  rp[6] * x + rp[7] * y + rp[8] * z + pp[2])
            if code is None:
                frames[name] = (pf, matvec9(rf, axis))
            else:       # a coordinate axis (times +-1): a column of the frame's rotation
                i, sign = code
                frames[name] = (pf, (sign * rf[i], sign * rf[3 + i], sign * rf[6 + i]))
            angle = 0.0 if kidx is None else key[kidx]
            if angle == 0.0:
                links[child] = (rf, pf)
            elif code is None:
                links[child] = (matmul9(rf, axis_rotation9(axis, angle)), pf)
            else:
                links[child] = (matmul_axis9(rf, code, angle), pf)
        self._cache = TreePoses(links, frames, key)
        return self._cache
