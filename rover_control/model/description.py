"""Rover description: a tree of links and joints plus loop-closing constraints, read from config/.

One description feeds everything: ``rover_control.model.urdf`` writes the URDF the pybullet plant
loads from it, and the controllers take link lengths, wheel positions and Jacobians from it.

Frames and units: SI (m, kg, rad). Every pose is in the frame of ``base_link`` (REP 103: x
forward, y left, z up) unless a name says otherwise. A joint's origin is the child frame's pose
in its parent's frame, as in URDF: ``T_parent_child(q) = Trans(xyz) @ Rpy(rpy) @ Rot(axis, q)``.

Example::

    >>> model = load_rover('rocker_bogie_6w')
    >>> model.wheel_names[:3]
    ('front_left', 'middle_left', 'rear_left')
    >>> model.wheel_centres()[0]          # front left wheel centre, level suspension (m)
    array([ 0.26 ,  0.215, -0.14 ])
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Iterable, Mapping, Optional

import numpy as np
import yaml

from rover_control.model.spatial import axis_angle_matrix, cross, homogeneous, rpy_matrix
from rover_control.model.tree import TreeWalk

JOINT_KINDS = ('passive', 'steering', 'wheel', 'fixed')
CONSTRAINT_KINDS = ('gear', 'point')


class RoverConfigError(ValueError):
    """The rover description is malformed; the message names the offending entry."""


# --------------------------------------------------------------------------------------------
# Description
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Shape:
    """A solid used for collision, visual and inertia.

    kind is 'box' (size = (lx, ly, lz), m), 'cylinder' (radius, length, m; axis = local z)
    or 'sphere' (radius, m). xyz (m) and rpy (rad) place the shape in its link frame.
    """

    kind: str
    size: tuple = ()
    radius: float = 0.0
    length: float = 0.0
    xyz: tuple = (0.0, 0.0, 0.0)
    rpy: tuple = (0.0, 0.0, 0.0)

    @property
    def volume(self) -> float:
        """Volume, m^3."""
        if self.kind == 'box':
            return float(np.prod(self.size))
        if self.kind == 'sphere':
            return 4.0 / 3.0 * math.pi * self.radius ** 3
        return math.pi * self.radius ** 2 * self.length

    def inertia_about_centre(self, mass: float) -> np.ndarray:
        """3x3 inertia (kg m^2) of a uniform solid of ``mass`` kg about its centre, link axes."""
        if self.kind == 'box':
            lx, ly, lz = self.size
            local = mass / 12.0 * np.diag([ly ** 2 + lz ** 2, lx ** 2 + lz ** 2,
                                           lx ** 2 + ly ** 2])
        elif self.kind == 'sphere':
            local = 0.4 * mass * self.radius ** 2 * np.eye(3)
        else:
            r, h = self.radius, self.length
            ixx = mass * (3.0 * r ** 2 + h ** 2) / 12.0
            local = np.diag([ixx, ixx, 0.5 * mass * r ** 2])
        rot = rpy_matrix(self.rpy)
        return rot @ local @ rot.T


@dataclass(frozen=True)
class Inertial:
    """Mass (kg), centre of mass (m, link frame) and inertia about it (kg m^2, link axes)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Link:
    """A rigid body of the rover: ``shapes`` give its look and inertia, ``collision`` (the
    same shapes unless said otherwise) what touches the ground."""

    name: str
    inertial: Inertial
    shapes: tuple
    collision: tuple
    is_wheel: bool = False


@dataclass(frozen=True)
class Joint:
    """A one-degree-of-freedom joint (or a fixed one) from ``parent`` link to ``child`` link.

    kind: 'passive' (free revolute), 'steering' (position-controlled revolute), 'wheel'
    (torque-controlled continuous), 'fixed'. lower/upper in rad (None for a wheel),
    damping in N m s/rad, velocity_limit in rad/s, effort_limit in N m. A passive joint may
    carry a torsion spring: torque -stiffness (q - rest) (stiffness in N m/rad, rest in rad;
    stiffness 0 is a free joint). ``sprung`` says it has one.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    lower: Optional[float] = None
    upper: Optional[float] = None
    damping: float = 0.0
    velocity_limit: float = 10.0
    effort_limit: float = 10.0
    stiffness: float = 0.0
    rest: float = 0.0

    @property
    def sprung(self) -> bool:
        return self.stiffness > 0.0

    def origin(self) -> np.ndarray:
        """4x4 pose of the joint frame (at q = 0) in the parent frame."""
        return homogeneous(rpy_matrix(self.rpy), self.xyz)

    def transform(self, q: float) -> np.ndarray:
        """4x4 pose of the child frame in the parent frame at joint angle q (rad)."""
        if self.kind == 'fixed' or q == 0.0:
            return self.origin()
        return self.origin() @ homogeneous(axis_angle_matrix(self.axis, q), np.zeros(3))


@dataclass(frozen=True)
class Wheel:
    """A driven wheel: its name on every topic, its link, axle joint and optional steering."""

    name: str
    link: str
    joint: str
    steering: Optional[str]


@dataclass(frozen=True)
class SteeringChannel:
    """One steering joint and the wheels it turns (indices into model.wheels).

    ``name`` is what ``steering_cmd`` calls it: the wheel's name when the joint turns one wheel
    (a steered corner), the joint's name when it turns several (an articulated axle).
    """

    name: str
    joint: str
    wheels: tuple


@dataclass(frozen=True)
class Constraint:
    """A loop-closing constraint the tree alone does not express.

    gear: joints (a, b) held at q_a = ratio * q_b (the rocker differential has ratio -1).
    point: the point ``point_a`` (m, frame of link_a) coincides with ``point_b`` (link_b).
    """

    name: str
    kind: str
    joints: tuple = ()
    ratio: float = 0.0
    links: tuple = ()
    point_a: tuple = ()
    point_b: tuple = ()


@dataclass
class RoverModel:
    """The whole rover: links, joints (tree order), wheels (topic order), constraints.

    Attributes:
        wheel_radius, wheel_width: m.  wheel_torque_limit: N m.  wheel_max_speed: rad/s.
        steering_rate_limit: rad/s.  steering_torque_limit: N m.
        wheel_collision: 'sphere' or 'cylinder', the wheels' contact shape in the plant.
        layout: the vehicle layout, a module of ``rover_control.vehicles`` (default generic).
    """

    name: str
    description: str
    root: str
    links: dict
    joints: dict
    wheels: tuple
    constraints: tuple
    wheel_radius: float
    wheel_width: float
    wheel_torque_limit: float
    wheel_max_speed: float
    steering_rate_limit: float
    steering_torque_limit: float
    steering_position_gain: float
    wheel_collision: str = 'sphere'
    source: str = ''
    layout: str = 'generic'
    _parent_joint: dict = field(default_factory=dict, repr=False)
    _walk: object = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        self._parent_joint = {j.child: j for j in self.joints.values()}

    # -- names --------------------------------------------------------------------------------
    @property
    def wheel_names(self) -> tuple:
        """Wheel names in the order of every per-wheel array."""
        return tuple(w.name for w in self.wheels)

    @property
    def steered_wheels(self) -> tuple:
        """The wheels that have a steering joint, in wheel order."""
        return tuple(w for w in self.wheels if w.steering)

    @property
    def steering_channels(self) -> tuple:
        """The steering joints as ``SteeringChannel``s, in the order of their first wheel: the
        entries of every steering array (``steering_cmd``, the IK's steering angles)."""
        joints: dict = {}
        for k, w in enumerate(self.wheels):
            if w.steering:
                joints.setdefault(w.steering, []).append(k)
        return tuple(SteeringChannel(name=self.wheels[ks[0]].name if len(ks) == 1 else joint,
                                     joint=joint, wheels=tuple(ks))
                     for joint, ks in joints.items())

    @property
    def movable_joints(self) -> tuple:
        """Names of all non-fixed joints, in tree order: the columns of every Jacobian."""
        return tuple(n for n, j in self.joints.items() if j.kind != 'fixed')

    def joints_of_kind(self, kind: str) -> tuple:
        """Names of the joints of one kind ('passive', 'steering', 'wheel'), tree order."""
        return tuple(n for n, j in self.joints.items() if j.kind == kind)

    @property
    def total_mass(self) -> float:
        """Mass of the whole rover, kg."""
        return float(sum(link.inertial.mass for link in self.links.values()))

    # -- kinematics ---------------------------------------------------------------------------
    def chain(self, link: str) -> list:
        """The joints from the root down to ``link``, root first."""
        out = []
        while link != self.root:
            joint = self._parent_joint[link]
            out.append(joint)
            link = joint.parent
        return out[::-1]

    def link_poses(self, q: Optional[Mapping[str, float]] = None) -> dict:
        """4x4 pose of every link frame in base_link, for joint angles ``q`` (rad; missing = 0;
        every joint turned, the wheels' spin too): ``rover_control.model.tree.TreeWalk``."""
        tree = self._tree().at(q)
        return {link: homogeneous(np.array(r).reshape(3, 3), p)
                for link, (r, p) in tree.links.items()}

    def joint_frames(self, q: Optional[Mapping[str, float]] = None) -> dict:
        """Per joint: (origin point, unit axis), both in base_link, at joint angles ``q``."""
        frames = self._tree().at(q).frames
        return {name: (np.array(o), np.array(a)) for name, (o, a) in frames.items()}

    def _tree(self) -> TreeWalk:
        if self._walk is None:
            self._walk = TreeWalk(self, rotate_leaf_wheels=True)
        return self._walk

    def wheel_centres(self, q: Optional[Mapping[str, float]] = None) -> np.ndarray:
        """(n_wheels, 3) wheel-centre positions in base_link, m."""
        poses = self.link_poses(q)
        return np.array([poses[w.link][:3, 3] for w in self.wheels])

    def wheel_axles(self, q: Optional[Mapping[str, float]] = None) -> np.ndarray:
        """(n_wheels, 3) unit axle directions in base_link (positive spin = rolling forward)."""
        poses = self.link_poses(q)
        return np.array([poses[w.link][:3, :3] @ self.joints[w.joint].axis for w in self.wheels])

    def point_jacobian(self, link: str, point: Iterable[float],
                       q: Optional[Mapping[str, float]] = None) -> np.ndarray:
        """(3, n_movable) Jacobian d(p)/d(q) of a point fixed in ``link``, base_link coordinates.

        ``point`` is in the link frame (m); columns follow ``movable_joints``; every joint is
        revolute, so column j is axis_j x (p - origin_j) for joints on the chain, else zero.
        """
        poses = self.link_poses(q)
        p = poses[link] @ np.append(np.asarray(point, dtype=float), 1.0)
        frames = self.joint_frames(q)
        on_chain = {j.name for j in self.chain(link)}
        cols = []
        for name in self.movable_joints:
            if name in on_chain:
                origin, axis = frames[name]
                cols.append(cross(axis, p[:3] - origin))
            else:
                cols.append(np.zeros(3))
        return np.array(cols).T


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------

def _vec(value, n: int, where: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise RoverConfigError(f'{where}: expected {n} finite numbers, got {value!r}')
    return arr


def _mirror_name(name: str) -> str:
    return name.replace('left', 'right').replace('Left', 'Right')


def _mirror_rpy(rpy) -> list:
    # Reflection y -> -y maps Rx(r) to Rx(-r), Ry(p) to Ry(p), Rz(y) to Rz(-y).
    r, p, y = rpy
    return [-r, p, -y]


def _mirror_entry(entry: dict) -> dict:
    """The right-hand twin of a left-hand link entry (names and y coordinates mirrored)."""
    out = {k: v for k, v in entry.items() if k != 'mirror'}
    out['name'] = _mirror_name(entry['name'])
    if 'parent' in entry:
        out['parent'] = _mirror_name(entry['parent'])
    if 'joint' in entry:
        j = dict(entry['joint'])
        j['name'] = _mirror_name(j['name'])
        x, y, z = j.get('xyz', [0.0, 0.0, 0.0])
        j['xyz'] = [x, -y, z]
        j['rpy'] = _mirror_rpy(j.get('rpy', [0.0, 0.0, 0.0]))
        out['joint'] = j
    shapes = []
    for shape in entry.get('shapes', []):
        ((kind, spec),) = shape.items()
        spec = dict(spec)
        for key in ('xyz', 'from', 'to'):
            if key in spec:
                x, y, z = spec[key]
                spec[key] = [x, -y, z]
        if 'rpy' in spec:
            spec['rpy'] = _mirror_rpy(spec['rpy'])
        shapes.append({kind: spec})
    if shapes:
        out['shapes'] = shapes
    return out


def _parse_shape(shape: dict, where: str) -> Shape:
    if not isinstance(shape, dict) or len(shape) != 1:
        raise RoverConfigError(f'{where}: a shape is a one-key mapping (box, cylinder or bar)')
    ((kind, spec),) = shape.items()
    xyz = tuple(_vec(spec.get('xyz', [0, 0, 0]), 3, where))
    rpy = tuple(_vec(spec.get('rpy', [0, 0, 0]), 3, where))
    if kind == 'box':
        size = tuple(_vec(spec['size'], 3, where))
        if min(size) <= 0:
            raise RoverConfigError(f'{where}: box size must be positive, got {size}')
        return Shape('box', size=size, xyz=xyz, rpy=rpy)
    if kind == 'cylinder':
        radius, length = float(spec['radius']), float(spec['length'])
        if radius <= 0 or length <= 0:
            raise RoverConfigError(f'{where}: cylinder radius and length must be positive')
        return Shape('cylinder', radius=radius, length=length, xyz=xyz, rpy=rpy)
    if kind == 'bar':
        a, b = _vec(spec['from'], 3, where), _vec(spec['to'], 3, where)
        width, thick = (float(v) for v in spec['size'])
        d = b - a
        length = float(np.linalg.norm(d))
        if length <= 0 or width <= 0 or thick <= 0:
            raise RoverConfigError(f'{where}: bar needs distinct ends and positive size')
        # Box x along the bar: yaw then pitch (URDF rpy) takes +x onto d.
        yaw = math.atan2(d[1], d[0])
        pitch = -math.atan2(d[2], math.hypot(d[0], d[1]))
        return Shape('box', size=(length, width, thick), xyz=tuple((a + b) / 2.0),
                     rpy=(0.0, pitch, yaw))
    raise RoverConfigError(f'{where}: unknown shape kind {kind!r}')


def _inertial(mass: float, shapes: tuple, where: str) -> Inertial:
    if mass <= 0:
        raise RoverConfigError(f'{where}: mass must be positive, got {mass}')
    if not shapes:
        raise RoverConfigError(f'{where}: a link needs at least one shape')
    volumes = np.array([s.volume for s in shapes])
    masses = mass * volumes / volumes.sum()
    centres = np.array([s.xyz for s in shapes])
    com = masses @ centres / mass
    inertia = np.zeros((3, 3))
    for shape, m, c in zip(shapes, masses, centres):
        d = c - com
        inertia += shape.inertia_about_centre(m) + m * (d @ d * np.eye(3) - np.outer(d, d))
    return Inertial(mass=mass, com=com, inertia=inertia)


def rover_from_dict(cfg: dict, source: str = '') -> RoverModel:
    """Build a RoverModel from the parsed YAML mapping; raises RoverConfigError when malformed."""
    try:
        wheel_cfg = cfg['wheel']
        radius = float(wheel_cfg['radius'])
        width = float(wheel_cfg['width'])
        wheel_mass = float(wheel_cfg['mass'])
        wheel_collision = str(wheel_cfg.get('collision', 'sphere'))
        rotor_inertia = float(wheel_cfg.get('rotor_inertia', 0.0))
        steer_cfg = cfg.get('steering', {})
        entries = []
        for entry in cfg['links']:
            entries.append(entry)
            if entry.get('mirror'):
                entries.append(_mirror_entry(entry))
    except (KeyError, TypeError) as exc:
        raise RoverConfigError(f'{source}: missing or malformed entry {exc}') from exc
    if radius <= 0 or width <= 0:
        raise RoverConfigError(f'{source}: wheel radius and width must be positive')
    if not rotor_inertia >= 0.0:
        raise RoverConfigError(f'{source}: wheel rotor_inertia must be >= 0 kg m^2')
    if wheel_collision not in ('sphere', 'cylinder'):
        raise RoverConfigError(f'{source}: wheel collision must be sphere or cylinder, '
                               f'got {wheel_collision!r}')
    wheel_shape = Shape('cylinder', radius=radius, length=width, rpy=(math.pi / 2.0, 0.0, 0.0))
    wheel_contact = wheel_shape if wheel_collision == 'cylinder' else Shape('sphere',
                                                                            radius=radius)

    links, joints = {}, {}
    root = None
    torque_limit = float(wheel_cfg.get('torque_limit', 3.0))
    max_speed = float(wheel_cfg.get('max_speed', 15.0))
    steer_torque = float(steer_cfg.get('torque_limit', 6.0))
    steer_rate = float(steer_cfg.get('rate_limit', 1.5))
    for entry in entries:
        name = entry.get('name')
        where = f'{source}: link {name!r}'
        if not name or name in links:
            raise RoverConfigError(f'{where}: every link needs a unique name')
        is_wheel = bool(entry.get('wheel', False))
        if is_wheel:
            shapes, collision = (wheel_shape,), (wheel_contact,)
            mass = float(entry.get('mass', wheel_mass))
        else:
            shapes = tuple(_parse_shape(s, where) for s in entry.get('shapes', []))
            collision = shapes
            mass = float(entry.get('mass', 0.0))
        inertial = _inertial(mass, shapes, where)
        if is_wheel and rotor_inertia > 0.0:
            # The gear motor's rotor, reflected through the gearbox (ratio^2 * J_rotor), turns
            # with the wheel about its axle. A rigid body's inertia must obey the triangle
            # inequality, so it is added as a thin disc: J about the axle, J/2 about the other
            # two axes (those only slow the steering a little).
            axis = _vec(entry.get('joint', {}).get('axis', [0, 1, 0]), 3, where)
            axis = axis / np.linalg.norm(axis)
            disc = rotor_inertia * (0.5 * np.eye(3) + 0.5 * np.outer(axis, axis))
            inertial = Inertial(mass=inertial.mass, com=inertial.com,
                                inertia=inertial.inertia + disc)
        links[name] = Link(name=name, inertial=inertial, shapes=shapes, collision=collision,
                           is_wheel=is_wheel)
        if 'parent' not in entry:
            if root is not None:
                raise RoverConfigError(f'{where}: two root links ({root!r} and {name!r})')
            root = name
            continue
        parent = entry['parent']
        if parent not in links:
            raise RoverConfigError(f'{where}: parent {parent!r} must be listed before its child')
        jc = entry.get('joint')
        if not isinstance(jc, dict) or 'name' not in jc:
            raise RoverConfigError(f'{where}: a child link needs a joint with a name')
        kind = jc.get('kind')
        if kind not in JOINT_KINDS:
            raise RoverConfigError(f'{where}: joint kind {kind!r} not one of {JOINT_KINDS}')
        axis = _vec(jc.get('axis', [0, 1, 0]), 3, where)
        if np.linalg.norm(axis) < 1e-9:
            raise RoverConfigError(f'{where}: joint axis must be non-zero')
        lower, upper = jc.get('lower'), jc.get('upper')
        if kind in ('passive', 'steering'):
            if lower is None or upper is None or not float(lower) < float(upper):
                raise RoverConfigError(f'{where}: {kind} joint needs lower < upper (rad)')
            lower, upper = float(lower), float(upper)
        if kind == 'wheel':
            vel, effort = max_speed, torque_limit
        elif kind == 'steering':
            vel, effort = steer_rate, steer_torque
        else:
            vel, effort = float(jc.get('velocity_limit', 10.0)), float(jc.get('effort', 10.0))
        stiffness, rest = float(jc.get('stiffness', 0.0)), float(jc.get('rest', 0.0))
        if stiffness and kind != 'passive':
            raise RoverConfigError(f'{where}: only a passive joint can carry a spring '
                                   '(stiffness)')
        if not (math.isfinite(stiffness) and stiffness >= 0.0 and math.isfinite(rest)):
            raise RoverConfigError(f'{where}: spring stiffness must be >= 0 (N m/rad) and '
                                   'rest finite (rad)')
        jname = jc['name']
        if jname in joints:
            raise RoverConfigError(f'{where}: duplicate joint name {jname!r}')
        joints[jname] = Joint(name=jname, kind=kind, parent=parent, child=name,
                              xyz=_vec(jc.get('xyz', [0, 0, 0]), 3, where),
                              rpy=_vec(jc.get('rpy', [0, 0, 0]), 3, where),
                              axis=axis / np.linalg.norm(axis), lower=lower, upper=upper,
                              damping=float(jc.get('damping', 0.0)), velocity_limit=vel,
                              effort_limit=effort, stiffness=stiffness, rest=rest)
    if root is None:
        raise RoverConfigError(f'{source}: no root link (a link without a parent)')

    wheels = []
    for w in cfg.get('wheels', []):
        where = f'{source}: wheel {w.get("name")!r}'
        joint = joints.get(w.get('joint'))
        if joint is None or joint.kind != 'wheel' or joint.child != w.get('link'):
            raise RoverConfigError(f'{where}: joint must be the wheel joint of its link')
        steer = w.get('steering')
        if steer is not None and (steer not in joints or joints[steer].kind != 'steering'):
            raise RoverConfigError(f'{where}: steering {steer!r} is not a steering joint')
        wheels.append(Wheel(name=w['name'], link=w['link'], joint=w['joint'], steering=steer))
    wheel_joints = {n for n, j in joints.items() if j.kind == 'wheel'}
    if {w.joint for w in wheels} != wheel_joints or len(wheels) != len(wheel_joints):
        raise RoverConfigError(f'{source}: the wheels list must name every wheel joint once')
    if len({w.name for w in wheels}) != len(wheels):
        raise RoverConfigError(f'{source}: wheel names must be unique')

    constraints = []
    for c in cfg.get('constraints', []):
        where = f'{source}: constraint {c.get("name")!r}'
        kind = c.get('kind')
        if kind == 'gear':
            pair = tuple(c.get('joints', ()))
            if len(pair) != 2 or any(j not in joints for j in pair):
                raise RoverConfigError(f'{where}: gear needs two known joints')
            constraints.append(Constraint(name=c['name'], kind='gear', joints=pair,
                                          ratio=float(c['ratio'])))
        elif kind == 'point':
            pair = tuple(c.get('links', ()))
            if len(pair) != 2 or any(n not in links for n in pair):
                raise RoverConfigError(f'{where}: point needs two known links')
            constraints.append(Constraint(name=c['name'], kind='point', links=pair,
                                          point_a=tuple(_vec(c['point_a'], 3, where)),
                                          point_b=tuple(_vec(c['point_b'], 3, where))))
        else:
            raise RoverConfigError(f'{where}: kind {kind!r} not one of {CONSTRAINT_KINDS}')

    return RoverModel(name=str(cfg.get('name', 'rover')),
                      description=str(cfg.get('description', '')), root=root, links=links,
                      joints=joints, wheels=tuple(wheels), constraints=tuple(constraints),
                      wheel_radius=radius, wheel_width=width, wheel_torque_limit=torque_limit,
                      wheel_max_speed=max_speed, steering_rate_limit=steer_rate,
                      steering_torque_limit=steer_torque,
                      steering_position_gain=float(steer_cfg.get('position_gain', 0.3)),
                      wheel_collision=wheel_collision, source=source,
                      layout=str(cfg.get('layout', 'generic')))


DEFAULT_VEHICLE = 'rocker_bogie_6w'    # config/vehicles/rocker_bogie_6w.yaml


def load_rover(vehicle: str = DEFAULT_VEHICLE) -> RoverModel:
    """Load a vehicle description: a path to a YAML file, or a vehicle name (a file in the
    package's ``config/vehicles/``)."""
    from rover_control.model.resources import vehicle_path
    path = vehicle_path(vehicle)
    with open(path, encoding='utf-8') as f:
        cfg = yaml.safe_load(f)
    if not isinstance(cfg, dict):
        raise RoverConfigError(f'{path}: not a YAML mapping')
    return rover_from_dict(cfg, source=str(Path(path)))
