"""The pybullet plant: the rover and its terrain, standing in for the robot hardware.

No rclpy here: ``rover_sim.plant_node`` wraps this class. The plant owns one pybullet client in
DIRECT mode (headless), a fixed physics step, explicit solver settings and one seeded
``numpy.random.Generator`` that feeds all sensor noise, so the same seed and the same commands
give the same trajectory.

Actuation: every wheel joint is torque controlled (pybullet's default velocity motor disabled,
commands clamped to the motor torque limit); every steering joint is position controlled, its
target moving at most ``steering_rate_limit`` rad/s; passive joints are free, except that a
sprung one (``Joint.stiffness``, a torsion spring) gets the torque -stiffness (q - rest) every
physics step from its angle at the step's start. ``hold()`` drops the drive torque and brakes
every wheel (a velocity motor holding zero speed with at most the motor torque), which is what
the plant does when its commands go stale.

Loop closures: a 'gear' constraint of the description becomes a pybullet JOINT_GEAR
constraint with position correction, so the rocker differential holds q_left = -q_right and the
body pitch is the mean of the two rocker pitches. A 'point' constraint (a four-bar loop)
becomes a JOINT_POINT2POINT, its two points converted from the link frames to the links'
inertial frames, which is where pybullet takes them. The rover spawns with every joint at 0,
so a closed loop's zero must be an assembled pose.

Ground (``ground``, and a course feature's own, ``rover_sim.terrain``): pybullet multiplies
the lateral friction coefficients of the two touching bodies. A rigid terrain body is given
coefficient 1.0 and each wheel the wheel-ground coefficient ``friction``, so the contact is
Coulomb friction with mu = ``friction`` (isotropic: cone friction enabled). A soil body is given
0, so pybullet keeps only the normal contact there, and ``rover_sim.soil`` applies the soil
law's forces each physics step (``soil_truth()`` reports slip, slip angle, sinkage, pull, load
and torque per wheel). Other rover links touch rigid ground with ``body_friction`` and soil
without friction.

Sensors, all in SI units: joint positions (rad) and rates (rad/s) with optional Gaussian noise;
an IMU at the base_link origin giving orientation (with noise), angular velocity (rad/s, body
frame, noise + constant bias) and specific force (m/s^2, body frame, the control period's mean
acceleration minus gravity, noise + constant bias). Truth for tests: base_link pose and twist,
and per-wheel contacts (contact angle, normal force, traction force), averaged over the physics
steps of the last control period.

Contact angle of a wheel: the angle, in the wheel's plane, between the ground tangent at the
contact and the horizontal; positive when the ground rises ahead of the wheel (a wheel on a
20 degree upward slope has +20 degrees). From the force-weighted mean contact normal n (ground
to wheel), the axle a and the wheel's horizontal heading f = a x z / |a x z|, with u = f x a:
rho = atan2(-n.f, n.u).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import os
import tempfile
from typing import Callable, Optional

import numpy as np

from rover_control.contact import ground_law, GROUNDS
from rover_control.model.description import RoverModel
from rover_control.model.settings import check, setting
from rover_control.model.spatial import cross, matrix_quaternion, quaternion_matrix, rpy_matrix
from rover_control.model.urdf import rover_urdf
# pybullet prints its build time on import (and argv[0]= on connecting, RoverPlant): kept off
# the console, for the plant node to log at debug level (rover_sim.bullet)
from rover_sim.bullet import BulletClient, OwnsClient, pb, PYBULLET_IMPORT_OUTPUT
from rover_sim.c_output import captured_c_output
from rover_sim.soil import SoilContact, SoilStep
from rover_sim.terrain import Terrain

GRAVITY = 9.81  # m/s^2


class PlantError(ValueError):
    """A plant setting or command is invalid; the message says which and why."""


@dataclass(frozen=True)
class PlantConfig:
    """Plant settings (the plant node's parameters of the same names). Units: s, m, rad, N m;
    noise figures are standard deviations."""

    ground: str = setting('rigid', "rigid (pybullet's Coulomb contact, friction) or a soil "
                          'preset (rover_control.contact.soils): its law gives the wheel '
                          'forces', choices=GROUNDS, read_only=True)
    friction: float = setting(0.8, 'wheel-ground Coulomb friction coefficient (rigid ground)',
                              '', 0.0, 5.0)
    body_friction: float = setting(0.3, 'friction of other links on the ground', '', 0.0, 5.0,
                                   read_only=True)
    time_step: float = setting(1.0 / 400.0, 'physics step', 's', 1e-4, 0.02, read_only=True)
    solver_iterations: int = setting(50, 'pybullet solver iterations (an upper bound)', '', 1,
                                     1000, read_only=True)
    seed: int = setting(0, 'seed of all sensor noise', '', 0, 2 ** 31 - 1, read_only=True)
    settle_time: float = setting(0.5, 'simulated with the wheels braked before the run starts '
                                 '(longer on steep slopes)', 's', 0.0, 30.0, read_only=True)
    start_x: float = setting(0.0, 'spawn x of base_link', 'm', -3.0, 100.0, read_only=True)
    start_y: float = setting(0.0, 'spawn y of base_link', 'm', -10.0, 10.0, read_only=True)
    start_yaw: float = setting(0.0, 'spawn heading', 'rad', -math.pi, math.pi, read_only=True)
    gyro_noise: float = setting(0.002, 'gyro white noise (1 sigma)', 'rad/s', 0.0, 1.0)
    gyro_bias: float = setting(0.0005, 'gyro constant bias (1 sigma, drawn at start)', 'rad/s',
                               0.0, 1.0, read_only=True)
    accel_noise: float = setting(0.02, 'accelerometer white noise (1 sigma)', 'm/s^2', 0.0,
                                 10.0)
    accel_bias: float = setting(0.01, 'accelerometer constant bias (1 sigma, drawn at start)',
                                'm/s^2', 0.0, 10.0, read_only=True)
    orientation_noise: float = setting(0.002, 'attitude noise per axis (1 sigma)', 'rad', 0.0,
                                       1.0)
    joint_position_noise: float = setting(0.0005, 'encoder angle noise (1 sigma)', 'rad', 0.0,
                                          1.0)
    joint_velocity_noise: float = setting(0.005, 'encoder rate noise (1 sigma)', 'rad/s', 0.0,
                                          10.0)

    def validated(self) -> 'PlantConfig':
        """Return self, or raise PlantError naming the first bad field."""
        return check(self, PlantError)


@dataclass
class JointSample:
    """Joint names (model order), positions (rad), rates (rad/s), applied efforts (N m)."""

    names: tuple
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass
class ImuSample:
    """IMU at the base_link origin: orientation quaternion (x, y, z, w, world), angular
    velocity (rad/s, body), specific force (m/s^2, body; +9.81 up when at rest)."""

    orientation: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray


@dataclass
class BaseState:
    """Truth: base_link position (m, world), orientation (x, y, z, w), linear velocity of the
    base_link origin and angular velocity (world frame, m/s and rad/s)."""

    position: np.ndarray
    orientation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation body -> world."""
        return quaternion_matrix(self.orientation)


@dataclass
class ContactSample:
    """Truth per wheel (wheel order), averaged over the last control period.

    angle: contact angle, rad (the last in-contact value while a wheel is in the air);
    normal_force, traction_force: N (traction along the contact tangent, + driving forward);
    lateral_force: N along the axle; in_contact: bool; normal: (n, 3) unit ground normals
    (world); point: (n, 3) mean contact points (world, m); body_contacts: count of non-wheel
    links touching the ground; normal_coherence: per wheel |sum Fn n| / sum Fn over the
    period's contact points, 1 when they all share one normal (one contact, as every
    quasi-static model here assumes), less when the wheel touches at two places at once
    (about 0.71 for a floor and a wall), NaN in the air.
    """

    angle: np.ndarray
    normal_force: np.ndarray
    traction_force: np.ndarray
    lateral_force: np.ndarray
    in_contact: np.ndarray
    normal: np.ndarray
    point: np.ndarray
    body_contacts: int = 0
    normal_coherence: Optional[np.ndarray] = None


@dataclass(frozen=True)
class ContactPoint:
    """One of pybullet's contact points between a rover link and the ground, after the last
    physics step, in base_link (m; unit normal from the ground into the rover).

    link: the rover link's name; wheel: its wheel index (wheel order), or -1 for any other
    link; normal_force: N, pybullet's, of that step; distance: m, pybullet's contact distance
    (negative: penetrating; positive: a point within the collision margin, not yet touching);
    velocity: (3,) m/s, the rover's material point there relative to the (fixed) ground, in
    base_link axes (its part along the ground is how fast the link slides over it).
    """

    link: str
    wheel: int
    point: np.ndarray
    normal: np.ndarray
    normal_force: float
    distance: float
    velocity: np.ndarray


@dataclass
class CommandReport:
    """What became of a command: the values applied and which were clamped."""

    applied: np.ndarray
    clamped: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


class RoverPlant(OwnsClient):
    """The rover on a terrain in pybullet.

    Args:
        model: the rover description (rover_control.model.description.RoverModel).
        terrain: the ground (rover_sim.terrain.Terrain).
        config: PlantConfig; validated here.
    """

    def __init__(self, model: RoverModel, terrain: Terrain, config: PlantConfig = PlantConfig()):
        self.model = model
        self.terrain = terrain
        self.config = config.validated()
        with captured_c_output() as connect_output:
            self.client = BulletClient(connection_mode=pb.DIRECT)
        # what pybullet printed (import and connection), off stdout: the node logs it at debug
        self.startup_output = '\n'.join(t for t in (PYBULLET_IMPORT_OUTPUT, connect_output.text)
                                        if t)
        self._cid = self.client._client
        self._urdf = rover_urdf(self.model)
        self.reset()

    @property
    def urdf(self) -> str:
        """The URDF text the plant loaded (generated from the rover description)."""
        return self._urdf

    # -- set-up -------------------------------------------------------------------------------
    def _load_urdf(self, **kwargs) -> int:
        """Load the rover's URDF (generated from the geometry file) through a temporary file,
        removed at once: pybullet reads it only while loading, and a process killed later
        leaves nothing behind in the temporary directory."""
        fd, path = tempfile.mkstemp(prefix=f'{self.model.name}_', suffix='.urdf')
        try:
            with os.fdopen(fd, 'w') as f:
                f.write(self._urdf)
            return self.client.loadURDF(path, **kwargs)
        finally:
            os.unlink(path)

    def reset(self, config: Optional[PlantConfig] = None):
        """Rebuild the world from scratch (same seed -> same noise), optionally new settings."""
        if config is not None:
            self.config = config.validated()
        cfg = self.config
        c = self.client
        c.resetSimulation()
        c.setGravity(0.0, 0.0, -GRAVITY)
        c.setPhysicsEngineParameter(fixedTimeStep=cfg.time_step,
                                    numSolverIterations=cfg.solver_iterations,
                                    numSubSteps=0, deterministicOverlappingPairs=1,
                                    enableConeFriction=1, solverResidualThreshold=1e-6,
                                    erp=0.2, contactERP=0.2, frictionERP=0.2)
        self.rng = np.random.default_rng(cfg.seed)
        # {body id: its ground}: a soil body has friction 0 (pybullet multiplies the two
        # coefficients, so a wheel's friction acts on rigid bodies only)
        self.ground = self.terrain.build(c, friction=1.0, default_ground=cfg.ground)
        self._ground_set = set(self.ground)
        self._soil_of_body = {b: g for b, g in self.ground.items() if g != 'rigid'}
        self.body = self._load_urdf(useFixedBase=False,
                                    flags=c.URDF_USE_INERTIA_FROM_FILE)
        self._index = {}
        for i in range(c.getNumJoints(self.body)):
            self._index[c.getJointInfo(self.body, i)[1].decode()] = i
        missing = set(self.model.joints) - set(self._index)
        if missing:
            raise PlantError(f'URDF lacks joints {sorted(missing)}')
        m = self.model
        self.joint_names = m.movable_joints
        self._joint_ids = [self._index[n] for n in self.joint_names]
        self._wheel_ids = [self._index[w.joint] for w in m.wheels]
        steer = m.steering_channels
        self._steer_ids = [self._index[ch.joint] for ch in steer]
        self._steer_lo = np.array([m.joints[ch.joint].lower for ch in steer])
        self._steer_hi = np.array([m.joints[ch.joint].upper for ch in steer])
        self._link_wheel = {self._index[w.joint]: k for k, w in enumerate(m.wheels)}
        self._link_names = {i: m.joints[name].child if name in m.joints else name
                            for name, i in self._index.items()}
        self._link_names[-1] = m.root
        self._wheel_axes = np.array([m.joints[w.joint].axis for w in m.wheels])
        sprung = [j for j in m.joints.values() if j.sprung]
        self._spring_ids = [self._index[j.name] for j in sprung]
        self._spring_k = np.array([j.stiffness for j in sprung])
        self._spring_rest = np.array([j.rest for j in sprung])
        dyn = c.getDynamicsInfo(self.body, -1)
        self._base_com_local = np.array(dyn[3])
        # pybullet's base frame is the base link's inertial frame: its centre of mass, and its
        # principal axes (the URDF importer diagonalises an inertia with products of inertia,
        # e.g. a body whose shapes are off-centre in x and z). base_link = inertial @ this.
        self._base_inertial_rot = quaternion_matrix(dyn[4])
        # Free every joint (pybullet adds a velocity motor to each), then set friction.
        c.setJointMotorControlArray(self.body, self._joint_ids, c.VELOCITY_CONTROL,
                                    forces=[0.0] * len(self._joint_ids))
        for link in [-1] + list(range(c.getNumJoints(self.body))):
            mu = cfg.friction if link in self._link_wheel else cfg.body_friction
            c.changeDynamics(self.body, link, lateralFriction=mu, rollingFriction=0.0,
                             spinningFriction=0.0, restitution=0.0, linearDamping=0.0,
                             angularDamping=0.0)
        for jid in self._wheel_ids:  # the motors' no-load speed
            c.changeDynamics(self.body, jid, maxJointVelocity=m.wheel_max_speed)
        weight = GRAVITY * m.total_mass / len(m.wheels)
        # one SoilContact per soil ground of the course
        self.soils = {g: SoilContact(self._cid, self.body, self._wheel_ids, self._wheel_axes,
                                     m.wheel_radius, ground_law(g, m.wheel_radius,
                                                                m.wheel_width, weight))
                      for g in sorted(set(self._soil_of_body.values()))}
        self._step_contact = {}      # soil ground -> the last step's (load, normal, point)
        self.constraints = []
        for con in m.constraints:
            self.constraints.append(self._add_constraint(con))
        self.time = 0.0
        self.steps = 0
        self._target_time = 0.0
        self._base_cache = None
        n = len(m.wheels)
        self._torque = np.zeros(n)
        self._torque_list = self._torque.tolist()
        self._holding = True
        self._steer_target = np.zeros(len(self._steer_ids))
        self._steer_cmd = np.zeros(len(self._steer_ids))
        self._steer_unsent = True   # the position motors need their first target
        self._gyro_bias = self.rng.normal(0.0, cfg.gyro_bias, 3) if cfg.gyro_bias else np.zeros(3)
        self._accel_bias = (self.rng.normal(0.0, cfg.accel_bias, 3) if cfg.accel_bias
                            else np.zeros(3))
        self._spawn()
        self._last_angle = np.array([self.terrain.profile_angle(cfg.start_x)] * n)
        self._begin_period()
        self._contacts_cache = None
        self._acc_final = (self._acc, 0, 0)
        self._soil_final = (self._soil_sum, self._soil_count)
        self._prev_velocity = self.base_state().linear_velocity
        if cfg.settle_time > 0:
            self.advance(cfg.settle_time)
        self.time = 0.0  # the run starts once the rover has settled
        self.steps = 0
        self._target_time = 0.0
        self._base_cache = None

    def _add_constraint(self, con) -> int:
        c = self.client
        if con.kind == 'gear':
            a, b = (self._index[j] for j in con.joints)
            axis = self.model.joints[con.joints[0]].axis.tolist()
            cid = c.createConstraint(self.body, a, self.body, b, c.JOINT_GEAR, axis,
                                     [0, 0, 0], [0, 0, 0])
            # pybullet's gear row is qdot_a + gearRatio * qdot_b = 0, so gearRatio = -ratio.
            c.changeConstraint(cid, gearRatio=-con.ratio, maxForce=1e4, erp=0.2)
            return cid
        la, lb = (self._link_of(name) for name in con.links)
        # pybullet takes the points in each link's inertial (centre-of-mass) frame
        pa, pb_ = (self._in_inertial_frame(link, point)
                   for link, point in ((la, con.point_a), (lb, con.point_b)))
        cid = c.createConstraint(self.body, la, self.body, lb, c.JOINT_POINT2POINT, [0, 0, 0],
                                 pa, pb_)
        c.changeConstraint(cid, maxForce=1e5)
        return cid

    def _in_inertial_frame(self, link: int, point) -> list:
        """A point given in a link's frame (m), in that link's inertial frame."""
        info = self.client.getDynamicsInfo(self.body, link)
        rot = quaternion_matrix(info[4])
        return (rot.T @ (np.asarray(point, dtype=float) - np.array(info[3]))).tolist()

    def _link_of(self, link_name: str) -> int:
        if link_name == self.model.root:
            return -1
        for joint in self.model.joints.values():
            if joint.child == link_name:
                return self._index[joint.name]
        raise PlantError(f'no link {link_name!r}')

    def _spawn(self):
        """Place the rover, suspension level, wheels 3 mm above the ground, pitched and rolled
        to the plane through the ground beneath its wheels."""
        cfg = self.config
        centres = self.model.wheel_centres()
        r = self.model.wheel_radius
        cy, sy = math.cos(cfg.start_yaw), math.sin(cfg.start_yaw)
        yaw_m = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        pts = (yaw_m @ centres.T).T + np.array([cfg.start_x, cfg.start_y, 0.0])
        ground = np.array([self.terrain.height(p[0], p[1]) for p in pts])
        # Least-squares plane z = a + b x + c y through the ground points (body axes).
        local = centres[:, :2]
        coeffs, *_ = np.linalg.lstsq(np.c_[np.ones(len(local)), local], ground, rcond=None)
        pitch = -math.atan(coeffs[1])
        roll = math.atan(coeffs[2] * math.cos(pitch))
        rot = rpy_matrix([roll, pitch, cfg.start_yaw])
        world = (rot @ centres.T).T + np.array([cfg.start_x, cfg.start_y, 0.0])
        clearance = min(world[k, 2] - r - self.terrain.height(world[k, 0], world[k, 1])
                        for k in range(len(world)))
        origin = np.array([cfg.start_x, cfg.start_y, 0.003 - clearance])
        quat = matrix_quaternion(rot @ self._base_inertial_rot)
        self.client.resetBasePositionAndOrientation(
            self.body, (origin + rot @ self._base_com_local).tolist(), quat.tolist())
        for jid in self._joint_ids:
            self.client.resetJointState(self.body, jid, 0.0, 0.0)

    # -- commands -----------------------------------------------------------------------------
    def command_torques(self, torques) -> CommandReport:
        """Set the wheel motor torques (N m, wheel order), clamped to the torque limit."""
        tau = np.asarray(torques, dtype=float).reshape(-1)
        if tau.shape != (len(self._wheel_ids),) or not np.all(np.isfinite(tau)):
            raise PlantError(f'need {len(self._wheel_ids)} finite wheel torques, got {tau!r}')
        limit = self.model.wheel_torque_limit
        applied = np.clip(tau, -limit, limit)
        self._torque = applied
        self._torque_list = applied.tolist()
        if self._holding:  # release the brake: a velocity motor left on would fight the torque
            self.client.setJointMotorControlArray(self.body, self._wheel_ids,
                                                  self.client.VELOCITY_CONTROL,
                                                  forces=[0.0] * len(self._wheel_ids))
        self._holding = False
        return CommandReport(applied=applied.copy(), clamped=np.abs(tau) > limit)

    def hold(self):
        """Zero drive torque and brake every wheel (until the next command_torques)."""
        self._torque = np.zeros(len(self._wheel_ids))
        self._torque_list = self._torque.tolist()
        self._holding = True

    @property
    def holding(self) -> bool:
        """True while the wheels are braked by hold()."""
        return self._holding

    def command_steering(self, angles) -> CommandReport:
        """Set steering targets (rad, steered-wheel order), clamped to the joint limits."""
        a = np.asarray(angles, dtype=float).reshape(-1)
        if a.shape != (len(self._steer_ids),) or not np.all(np.isfinite(a)):
            raise PlantError(f'need {len(self._steer_ids)} finite steering angles, got {a!r}')
        applied = np.clip(a, self._steer_lo, self._steer_hi)
        self._steer_target = applied
        return CommandReport(applied=applied.copy(), clamped=applied != a)

    # -- stepping -----------------------------------------------------------------------------
    # The hot path calls pybullet's functions with the client id directly: BulletClient's
    # attribute lookup costs more than a contact query at these step rates.
    def step(self):
        """One physics step with the current commands."""
        cid = self._cid
        dt = self.config.time_step
        nw = len(self._wheel_ids)
        if self._holding:
            pb.setJointMotorControlArray(self.body, self._wheel_ids, pb.VELOCITY_CONTROL,
                                         targetVelocities=[0.0] * nw,
                                         forces=[self.model.wheel_torque_limit] * nw,
                                         physicsClientId=cid)
        else:
            pb.setJointMotorControlArray(self.body, self._wheel_ids, pb.TORQUE_CONTROL,
                                         forces=self._torque_list, physicsClientId=cid)
        if self._steer_ids and (self._steer_unsent or
                                not np.array_equal(self._steer_cmd, self._steer_target)):
            self._steer_unsent = False
            max_step = self.model.steering_rate_limit * dt
            self._steer_cmd = self._steer_cmd + np.clip(self._steer_target - self._steer_cmd,
                                                        -max_step, max_step)
            n = len(self._steer_ids)
            # position targets persist in pybullet: re-sent only while the ramp moves
            pb.setJointMotorControlArray(
                self.body, self._steer_ids, pb.POSITION_CONTROL,
                targetPositions=self._steer_cmd.tolist(), targetVelocities=[0.0] * n,
                forces=[self.model.steering_torque_limit] * n,
                positionGains=[self.model.steering_position_gain] * n,
                velocityGains=[1.0] * n, physicsClientId=cid)
        if self._spring_ids:
            states = pb.getJointStates(self.body, self._spring_ids, physicsClientId=cid)
            q = np.array([js[0] for js in states])
            torque = -self._spring_k * (q - self._spring_rest)
            pb.setJointMotorControlArray(self.body, self._spring_ids, pb.TORQUE_CONTROL,
                                         forces=torque.tolist(), physicsClientId=cid)
        for g, contact in self._step_contact.items():
            self._soil_acc(self.soils[g].apply(*contact))
        pb.stepSimulation(physicsClientId=cid)
        self.steps += 1
        self.time = self.steps * dt
        self._accumulate_contacts()

    def advance(self, duration: float, before_step: Optional[Callable[[], None]] = None) -> int:
        """Step until ``duration`` s more have been simulated (on the time-step grid).

        ``before_step``, if given, is called before each physics step (``self.time`` is then
        the step's start, s): the real-time plant node waits there for the step's wall time
        and applies the commands that arrived meanwhile (``command_timing`` 'arrival').
        Returns the number of physics steps taken. Sensor readings then describe this period.
        """
        if not (math.isfinite(duration) and duration >= 0):
            raise PlantError(f'duration must be finite and >= 0, got {duration}')
        # An absolute target keeps periods that are not a whole number of steps from drifting.
        self._target_time += duration
        target = int(round(self._target_time / self.config.time_step))
        self._begin_period()
        n = 0
        while self.steps < target:
            if before_step is not None:
                before_step()
            self.step()
            n += 1
        self._end_period()
        return n

    def _begin_period(self):
        # per wheel: [sum Fn, sum Fn*n (3), sum friction force (3), sum Fn*point (3)]
        self._acc = [[0.0] * 10 for _ in self._wheel_ids]
        self._acc_steps = 0
        self._acc_body = 0
        n = len(self._wheel_ids)
        self._soil_sum = np.zeros((len(SoilStep.FIELDS), n))
        self._soil_count = np.zeros(n)
        self._period_start_time = self.time

    def _soil_acc(self, st: SoilStep):
        self._soil_sum += np.array([getattr(st, f) for f in SoilStep.FIELDS]) * st.in_contact
        self._soil_count += st.in_contact

    def _accumulate_contacts(self):
        self._acc_steps += 1
        body_contacts = 0
        ground, wheel_of, acc = self._ground_set, self._link_wheel, self._acc
        soil_of = self._soil_of_body
        # soil: this step's load, normal and point sums per soil ground and wheel
        step = {g: [[0.0] * 7 for _ in acc] for g in self.soils} if self.soils else None
        for cp in pb.getContactPoints(bodyA=self.body, physicsClientId=self._cid):
            if cp[2] not in ground:
                continue
            k = wheel_of.get(cp[3])
            if k is None:
                body_contacts += 1
                continue
            fn, n, pt = cp[9], cp[7], cp[6]
            f1, d1, f2, d2 = cp[10], cp[11], cp[12], cp[13]
            a = acc[k]
            a[0] += fn
            a[1] += fn * n[0]
            a[2] += fn * n[1]
            a[3] += fn * n[2]
            a[4] += f1 * d1[0] + f2 * d2[0]
            a[5] += f1 * d1[1] + f2 * d2[1]
            a[6] += f1 * d1[2] + f2 * d2[2]
            a[7] += fn * pt[0]
            a[8] += fn * pt[1]
            a[9] += fn * pt[2]
            if step is not None and cp[2] in soil_of:
                e = step[soil_of[cp[2]]][k]
                e[0] += fn
                e[1] += fn * n[0]
                e[2] += fn * n[1]
                e[3] += fn * n[2]
                e[4] += fn * pt[0]
                e[5] += fn * pt[1]
                e[6] += fn * pt[2]
        if body_contacts > self._acc_body:
            self._acc_body = body_contacts
        if step is not None:          # plain floats: six wheels, every physics step
            for name, sums in step.items():
                loads, normals, points = [], [], []
                for e in sums:
                    f = e[0]
                    s = math.sqrt(e[1] * e[1] + e[2] * e[2] + e[3] * e[3]) or 1e-12
                    g = f if f > 0.0 else 1.0
                    loads.append(f)
                    normals.append((e[1] / s, e[2] / s, e[3] / s))
                    points.append((e[4] / g, e[5] / g, e[6] / g))
                self._step_contact[name] = (loads, normals, points)

    def _end_period(self):
        state = self.base_state()
        elapsed = self.time - self._period_start_time
        if elapsed > 0:
            self._accel_world = (state.linear_velocity - self._prev_velocity) / elapsed
        else:
            self._accel_world = np.zeros(3)
        self._prev_velocity = state.linear_velocity
        self._acc_final = (self._acc, self._acc_steps, self._acc_body)
        self._soil_final = (self._soil_sum, self._soil_count)

    # -- sensors ------------------------------------------------------------------------------
    def base_state(self) -> BaseState:
        """Truth pose and twist of base_link (world frame)."""
        if self._base_cache is not None and self._base_cache[0] == self.steps:
            return self._base_cache[1]
        com, quat = pb.getBasePositionAndOrientation(self.body, physicsClientId=self._cid)
        v_com, w = pb.getBaseVelocity(self.body, physicsClientId=self._cid)
        rot = quaternion_matrix(quat) @ self._base_inertial_rot.T      # base_link's axes
        offset = rot @ self._base_com_local
        w = np.array(w)
        state = BaseState(position=np.array(com) - offset, orientation=matrix_quaternion(rot),
                          linear_velocity=np.array(v_com) - cross(w, offset),
                          angular_velocity=w)
        self._base_cache = (self.steps, state)
        return state

    def joint_state(self, noisy: bool = True) -> JointSample:
        """Every movable joint (model order): angle, rate and applied effort.

        Wheel effort is the drive torque applied (or the brake torque while holding); steering
        effort is the position motor's torque; passive joints report 0.
        """
        states = self.client.getJointStates(self.body, self._joint_ids)
        pos = np.array([s[0] for s in states])
        vel = np.array([s[1] for s in states])
        effort = np.array([s[3] for s in states])
        for k, jid in enumerate(self._wheel_ids):
            i = self._joint_ids.index(jid)
            if not self._holding:
                effort[i] = self._torque[k]
        cfg = self.config
        if noisy and cfg.joint_position_noise > 0:
            pos = pos + self.rng.normal(0.0, cfg.joint_position_noise, pos.shape)
        if noisy and cfg.joint_velocity_noise > 0:
            vel = vel + self.rng.normal(0.0, cfg.joint_velocity_noise, vel.shape)
        return JointSample(names=self.joint_names, position=pos, velocity=vel, effort=effort)

    def imu(self, noisy: bool = True) -> ImuSample:
        """IMU reading for the last control period (see the module docstring)."""
        cfg = self.config
        state = self.base_state()
        rot = state.rotation
        gyro = rot.T @ state.angular_velocity
        accel = rot.T @ (self._accel_world + np.array([0.0, 0.0, GRAVITY]))
        quat = state.orientation
        if noisy:
            gyro = gyro + self._gyro_bias + (self.rng.normal(0.0, cfg.gyro_noise, 3)
                                             if cfg.gyro_noise else 0.0)
            accel = accel + self._accel_bias + (self.rng.normal(0.0, cfg.accel_noise, 3)
                                                if cfg.accel_noise else 0.0)
            if cfg.orientation_noise:
                d = self.rng.normal(0.0, cfg.orientation_noise, 3)
                quat = matrix_quaternion(rot @ rpy_matrix(d))
        return ImuSample(orientation=np.asarray(quat, dtype=float), angular_velocity=gyro,
                         linear_acceleration=accel)

    def _contacts_from_acc(self) -> ContactSample:
        if self._contacts_cache is not None and self._contacts_cache[0] == self.steps:
            return self._contacts_cache[1]
        acc_list, acc_steps, acc_body = self._acc_final
        steps = max(acc_steps, 1)
        acc = np.array(acc_list)
        states = pb.getLinkStates(self.body, self._wheel_ids, computeForwardKinematics=1,
                                  physicsClientId=self._cid)
        rots = np.array([pb.getMatrixFromQuaternion(st[5]) for st in states]).reshape(-1, 3, 3)
        axle = np.einsum('kij,kj->ki', rots, self._wheel_axes)
        force = acc[:, 0] / steps
        in_contact = force > 1e-6
        safe = np.where(in_contact, acc[:, 0], 1.0)
        nsum = np.linalg.norm(acc[:, 1:4], axis=1)
        nvec = acc[:, 1:4] / np.maximum(nsum, 1e-12)[:, None]
        coherence = np.where(in_contact, nsum / safe, np.nan)
        # heading f = axle x z (horizontal), up u = f x axle, tangent t = axle x n
        heading = np.stack([axle[:, 1], -axle[:, 0], np.zeros(len(axle))], axis=1)
        heading /= np.maximum(np.hypot(axle[:, 0], axle[:, 1]), 1e-12)[:, None]
        up = cross(heading, axle)
        tangent = cross(axle, nvec)
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1), 1e-12)[:, None]
        friction = acc[:, 4:7] / steps
        angle = np.where(in_contact,
                         np.arctan2(-np.sum(nvec * heading, axis=1), np.sum(nvec * up, axis=1)),
                         self._last_angle)
        self._last_angle = angle
        mask = in_contact[:, None]
        traction = np.where(in_contact, np.sum(friction * tangent, axis=1), 0.0)
        lateral = np.where(in_contact, np.sum(friction * axle, axis=1), 0.0)
        if self.soils:       # on soil the tangential forces are the soil law's, not pybullet's
            total = self._soil_final[0]
            fields = SoilStep.FIELDS
            traction = traction + total[fields.index('pull')] / steps
            lateral = lateral + total[fields.index('lateral')] / steps
        sample = ContactSample(angle=angle, normal_force=force, traction_force=traction,
                               lateral_force=lateral, in_contact=in_contact,
                               normal=np.where(mask, nvec, 0.0),
                               point=np.where(mask, acc[:, 7:10] / safe[:, None], 0.0),
                               body_contacts=acc_body, normal_coherence=coherence)
        self._contacts_cache = (self.steps, sample)
        return sample

    @property
    def has_rigid_ground(self) -> bool:
        """True when some terrain body is rigid (where ``friction`` acts)."""
        return len(self._soil_of_body) < len(self.ground)

    def soil_truth(self) -> Optional[SoilStep]:
        """Soil truth of the last control period per wheel (``rover_sim.soil.SoilStep``), each
        field the mean over the physics steps the wheel was on soil (0 where it never was);
        None when the course has no soil."""
        if not self.soils:
            return None
        total, count = self._soil_final
        mean = total / np.maximum(count, 1.0)
        return SoilStep(*mean, in_contact=count > 0)

    def contacts(self) -> ContactSample:
        """Truth contacts of the last control period (see ContactSample); computed on the
        first call after the period (ask every period for the last-in-contact angles to
        track)."""
        return self._contacts_from_acc()

    def contact_points(self) -> list:
        """Every contact point of the rover with the ground after the last physics step
        (``ContactPoint``, base_link frame): what a quasi-static model of more than one
        contact per wheel, or of links other than wheels on the ground, needs. Asked for on
        demand (one pybullet query), never by the control loop."""
        base = self.base_state()
        rot_t, origin = base.rotation.T, base.position
        # link index -> (a point of the link, its velocity, the link's angular velocity), world;
        # the base's from base_state (its origin), the others' at their centre of mass
        motion = {-1: (origin, base.linear_velocity, base.angular_velocity)}
        out = []
        for cp in pb.getContactPoints(bodyA=self.body, physicsClientId=self._cid):
            if cp[2] not in self._ground_set:
                continue
            link = cp[3]
            if link not in motion:
                st = pb.getLinkState(self.body, link, computeLinkVelocity=1,
                                     computeForwardKinematics=1, physicsClientId=self._cid)
                motion[link] = (np.array(st[0]), np.array(st[6]), np.array(st[7]))
            ref, v, w = motion[link]
            on_rover = np.array(cp[5])
            out.append(ContactPoint(link=self._link_names[link],
                                    wheel=self._link_wheel.get(link, -1),
                                    point=rot_t @ (np.array(cp[6]) - origin),
                                    normal=rot_t @ np.array(cp[7]), normal_force=float(cp[9]),
                                    distance=float(cp[8]),
                                    velocity=rot_t @ (v + cross(w, on_rover - ref))))
        return out

    def joint_positions(self) -> dict:
        """Noise-free joint angles by name, rad (for tests and truth)."""
        js = self.joint_state(noisy=False)
        return dict(zip(js.names, js.position))

    def pitch_plane_angles(self) -> tuple:
        """Truth angles in the body's pitch plane: (body, rockers), rad, REP 103 sign
        (positive nose down).

        Each is the angle, about the body's y axis, from the horizontal line of the body's x-z
        plane to a link's x axis: the body's own x axis, and every link hung from the root by
        a passive joint (the rockers, joint order). A working differential makes the body
        angle the mean of the rocker angles. Without roll the body angle is its pitch.
        """
        body_rot = self.base_state().rotation
        y_b = body_rot[:, 1]
        h = cross(y_b, [0.0, 0.0, 1.0])
        h /= np.linalg.norm(h)
        u = cross(h, y_b)

        def angle(x_axis):
            return -math.atan2(x_axis @ u, x_axis @ h)

        rockers = []
        for name, joint in self.model.joints.items():
            if joint.parent == self.model.root and joint.kind == 'passive':
                rot = quaternion_matrix(self.client.getLinkState(
                    self.body, self._index[name], computeForwardKinematics=1)[5])
                rockers.append(angle(rot[:, 0]))
        return angle(body_rot[:, 0]), np.array(rockers)

    def set_friction(self, friction: float):
        """Change the wheel-ground friction coefficient now."""
        if not 0.0 <= friction <= 5.0:
            raise PlantError(f'friction {friction} outside [0, 5]')
        if not self.has_rigid_ground:
            raise PlantError(f'the ground is {self.config.ground} everywhere: its soil law, '
                             'not a friction coefficient, gives the wheel forces')
        for jid in self._wheel_ids:
            self.client.changeDynamics(self.body, jid, lateralFriction=friction)
        self.config = replace(self.config, friction=friction)
