"""rover_control.model.tree: the one walk of the kinematic tree, against the chain rule written
out with numpy (T_parent_child(q) = origin @ Rot(axis, q), ``Joint.transform``)."""

import numpy as np
import pytest

from rover_control.model.description import load_rover
from rover_control.model.resources import vehicles
from rover_control.model.tree import TreeWalk


def reference_poses(model, q):
    poses = {model.root: np.eye(4)}
    for joint in model.joints.values():
        poses[joint.child] = poses[joint.parent] @ joint.transform(q.get(joint.name, 0.0))
    return poses


@pytest.mark.parametrize('vehicle', vehicles())
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_the_walk_is_the_chain_rule(vehicle, seed):
    model = load_rover(vehicle)
    rng = np.random.default_rng(seed)
    q = {name: float(rng.uniform(-0.6, 0.6)) for name in model.movable_joints}
    ref = reference_poses(model, q)
    full = TreeWalk(model, rotate_leaf_wheels=True).at(q)
    for link, pose in ref.items():
        r, p = full.links[link]
        assert np.allclose(np.array(r).reshape(3, 3), pose[:3, :3], atol=1e-12), link
        assert np.allclose(p, pose[:3, 3], atol=1e-12), link
    for name, joint in model.joints.items():
        frame = ref[joint.parent] @ joint.origin()
        origin, axis = full.frames[name]
        assert np.allclose(origin, frame[:3, 3], atol=1e-12)
        assert np.allclose(axis, frame[:3, :3] @ joint.axis, atol=1e-12)
    # without the wheels' spin: the same everywhere but the spun wheel links' orientation
    walk = TreeWalk(model)
    leaf = walk.at(q)
    wheel_joints = {w.joint for w in model.wheels}
    assert set(walk.key_joints) == set(model.movable_joints) - wheel_joints
    for name, joint in model.joints.items():
        assert np.allclose(leaf.frames[name], full.frames[name], atol=1e-12)
        if name not in wheel_joints:
            assert np.allclose(leaf.links[joint.child][0], full.links[joint.child][0])


def test_the_last_angles_are_cached_and_bad_ones_refused():
    model = load_rover()
    walk = TreeWalk(model)
    q = {'left_rocker_joint': 0.1}
    first = walk.at(q)
    assert walk.at(dict(q)) is first                   # same angles: the same poses
    assert walk.at({'left_rocker_joint': 0.2}) is not first
    assert walk.at({**q, 'front_left_wheel_joint': 5.0}).key == first.key   # spin: no matter
    with pytest.raises(ValueError, match='left_rocker_joint'):
        walk.at({'left_rocker_joint': float('nan')})
