"""IK / FK throughput and odometry accuracy against the plant's ground truth.

``rover_bench kinematics`` prints a table and, last, one JSON line: inverse and forward
kinematics calls per second (with a baseline measured side by side: ``model.link_poses`` calls
per second, so the ratio is comparable across loaded machines), and the odometry error against
``RoverPlant.base_state()`` as % of distance travelled on flat ground (a 2 m square) and on a
rough course, with the heading drift in degrees per metre; and the full stack's odometry on
courses where the wheels' kinematics fail (``stack_odometry``).

The rover is driven in-process (no ROS): the kinematics' IK turns (v, w) into wheel rates and
steering, a minimal per-wheel PI loop (wheel rate -> torque; a stand-in for the traction
controller) tracks the rates, and FK + Odometry integrate the noisy joint states and IMU, the
same chain as the kinematics node. Segments end on the odometry's own distance / heading, as a
user's script would; the error is measured against the truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
import tempfile
import time
from typing import Optional, Sequence

import numpy as np

from rover_control.control.kinematics import (CommandLimits, CommandShaper, FKNoise, Odometry,
                                              RoverKinematics, steering_settled)
from rover_control.model.description import DEFAULT_VEHICLE, load_rover, RoverModel
from rover_control.model.spatial import euler_from_quaternion, yaw_of
from rover_sim.terrain import named_course

FLAT_COURSE = 'flat:30'
ROUGH_COURSE = named_course('rough')   # 4 m of bumps up to 4 cm, 0.3 m wavelength, from x = 1
ROUGH_START_X = 0.8                    # m: start just before the bumps
GOAL_FLAT_PCT = 2.0
GOAL_ROUGH_PCT = 5.0
# Seed 001's terrains: each patch is 3 m long from x = 1 m; the S-curve starts on the level
# run-up, 0.3 m to the right of the patch's centre line, and ends past it.
BSPLINE_TERRAINS = ('saddle', 'valley_ridge', 'random_patch')
BSPLINE_START_Y = -0.3
GOAL_TERRAIN_PCT = 5.0
GOAL_MODEL_DEG = 1.0        # the 3D model's roll and pitch RMS against the plant's
# The full stack's odometry (stack_odometry): course (a wheel-diameter step, {d}; 3D hills; the
# rough patch) and friction
STACK_COURSES = {'step': ('flat:0.5,step:{d},flat:1.0', 0.75),
                 'hills': ('flat:0.5,hills:3:0.08:0.6:7:10,flat:0.5', 0.7),
                 'rough': (ROUGH_COURSE, 0.8)}
STACK_CONTROLLERS = {'speed_pi': ('speed_pi', False), 'lq+ff': ('lq', True)}
GOAL_STACK_PCT = 2.0


# --------------------------------------------------------------------------------------------
# A minimal wheel speed loop (stand-in for the traction controller)
# --------------------------------------------------------------------------------------------

@dataclass
class WheelSpeedLoop:
    """Per-wheel PI: torque = kp (omega_ref - omega) + ki integral, clamped to the motor limit.

    kp: N m s/rad. ki: N m/rad. limit: N m. The integrator stops winding while saturated.
    kp is bounded by the unloaded wheel: its own inertia (about 6e-4 kg m^2) sampled every 0.01 s
    goes unstable above kp ~ 2 I / dt = 0.13; loaded, the rover's mass makes it sluggish.
    """

    n: int
    kp: float = 0.1
    ki: float = 2.0
    limit: float = 3.0
    integral: np.ndarray = field(default=None)

    def __post_init__(self):
        self.integral = np.zeros(self.n)

    def reset(self):
        self.integral[:] = 0.0

    def torques(self, ref: np.ndarray, rate: np.ndarray, dt: float) -> np.ndarray:
        err = np.asarray(ref, dtype=float) - np.asarray(rate, dtype=float)
        raw = self.kp * err + self.ki * (self.integral + err * dt)
        saturated = np.abs(raw) > self.limit
        self.integral = np.where(saturated, self.integral, self.integral + err * dt)
        return np.clip(raw, -self.limit, self.limit)


# --------------------------------------------------------------------------------------------
# Driving the plant in-process
# --------------------------------------------------------------------------------------------

@dataclass
class Segment:
    """('line', metres, m/s) drives straight; ('turn', rad, rad/s) turns in place; ('arc',
    metres, m/s, rad/s) drives an arc; ('wave', metres, m/s, rad/s) a smooth S-bend, yaw rate
    w sin(2 pi d / metres) after d m of it; ('wait', s) stands still."""

    kind: str
    amount: float
    v: float = 0.0
    w: float = 0.0


def square(side: float = 2.0, v: float = 0.3, w: float = 0.8, turns: int = 4) -> list:
    """A square with left in-place turns (REP 103: + yaw)."""
    out = []
    for _ in range(turns):
        out += [Segment('line', side, v=v), Segment('turn', math.pi / 2.0, w=w)]
    return out


@dataclass
class DriveResult:
    """What a drive measured. Errors in m (odom frame, horizontal unless named), angles rad."""

    distance: float            # truth horizontal path length, m
    final_error: float         # |odom xy - truth xy| at the end, m
    max_error: float           # largest xy error along the way, m
    z_error: float             # |odom z - truth z| at the end, m
    heading_error: float       # |odom yaw - truth yaw| at the end, rad
    sim_time: float            # s
    residual_rms: float        # mean FK residual rms, m/s
    steps: int
    sigma_xy: float = 0.0          # the odometry's own 1-sigma xy uncertainty at the end, m
    alt_heading_source: str = ''   # the other odometry heading source, fed the same FK
    alt_final_error: float = 0.0
    alt_heading_error: float = 0.0
    trace: list = field(default_factory=list, repr=False)

    @property
    def error_pct(self) -> float:
        return 100.0 * self.final_error / max(self.distance, 1e-9)

    @property
    def heading_drift_deg_per_m(self) -> float:
        return math.degrees(self.heading_error) / max(self.distance, 1e-9)

    @property
    def alt_error_pct(self) -> float:
        return 100.0 * self.alt_final_error / max(self.distance, 1e-9)

    @property
    def alt_heading_drift_deg_per_m(self) -> float:
        return math.degrees(self.alt_heading_error) / max(self.distance, 1e-9)


def joint_dicts(sample) -> tuple:
    """(q, qdot) dicts from a plant JointSample."""
    q = dict(zip(sample.names, (float(v) for v in sample.position)))
    qd = dict(zip(sample.names, (float(v) for v in sample.velocity)))
    return q, qd


def drive(plant, kin: RoverKinematics, segments: Sequence[Segment], period: float = 0.01,
          heading_source: str = 'imu', use_contact_angles: bool = False,
          use_gyro: bool = True, settle_threshold: float = 0.15,
          limits: CommandLimits = CommandLimits(max_linear_speed=0.5, max_angular_speed=1.5),
          max_time: float = 120.0, noise: FKNoise = FKNoise(),
          loop: Optional[WheelSpeedLoop] = None, on_step=None) -> DriveResult:
    """Drive ``segments`` on ``plant`` with IK + PI loop, integrate odometry, compare to truth.

    use_contact_angles: feed the plant's truth contact angles to IK and FK (an upper bound on
    what the contact-angle estimator can give); otherwise the kinematics run without them.
    on_step: called as ``on_step(t, plant)`` after every control period (a recorder).
    """
    model = kin.model
    steer_joints = kin.steering_joints
    wheel_joints = [w.joint for w in model.wheels]
    if loop is None:
        loop = WheelSpeedLoop(len(wheel_joints), limit=model.wheel_torque_limit)
    shaper = CommandShaper(limits)
    sigma_o = max(plant.config.orientation_noise, 1e-4)
    odom = Odometry(heading_source=heading_source, orientation_noise=sigma_o)
    alt_source = 'fk' if heading_source == 'imu' else 'imu'
    odom_alt = Odometry(heading_source=alt_source, orientation_noise=sigma_o)
    truth0 = plant.base_state()
    p0 = truth0.position.copy()
    yaw0 = yaw_of(truth0.rotation)
    r0 = np.array([[math.cos(yaw0), math.sin(yaw0), 0.0],
                   [-math.sin(yaw0), math.cos(yaw0), 0.0], [0.0, 0.0, 1.0]])
    distance = 0.0
    prev_xy = p0[:2].copy()
    max_err = 0.0
    residuals = []
    trace = []
    t = 0.0
    steps = 0
    seg_i = 0
    seg_start = None
    for seg in segments:
        if seg.kind not in ('line', 'turn', 'arc', 'wave', 'wait'):
            raise ValueError(f'unknown segment kind {seg.kind!r}')
    while seg_i < len(segments) and t < max_time:
        js = plant.joint_state(noisy=True)
        imu = plant.imu(noisy=True)
        q, qd = joint_dicts(js)
        angles = plant.contacts().angle if use_contact_angles else None
        fk = kin.forward(q, qd, attitude=imu.orientation, contact_angles=angles,
                         gyro=imu.angular_velocity if use_gyro else None, noise=noise)
        state = odom.update(t, fk, attitude=imu.orientation)
        odom_alt.update(t, fk, attitude=imu.orientation)
        residuals.append(fk.residual_rms)
        # segment progress, on the odometry (what a script would see)
        seg = segments[seg_i]
        if seg_start is None:
            seg_start = (state.distance, _odom_yaw(state), t)
        done = False
        if seg.kind in ('line', 'arc', 'wave'):
            done = state.distance - seg_start[0] >= seg.amount
        elif seg.kind == 'turn':
            turned = abs(_unwrap(_odom_yaw(state) - seg_start[1]))
            # unwrap is enough: turns are < 2 pi and updates are small
            done = turned >= seg.amount - 0.5 * abs(seg.w) * period
        else:
            done = t - seg_start[2] >= seg.amount
        if done:
            seg_i += 1
            seg_start = None
            shaper.hold()
            if seg_i >= len(segments):
                break
            continue
        v_cmd = seg.v if seg.kind in ('line', 'arc', 'wave') else 0.0
        w_cmd = seg.w if seg.kind in ('turn', 'arc') else 0.0
        if seg.kind == 'wave':
            w_cmd = seg.w * math.sin(2.0 * math.pi * (state.distance - seg_start[0])
                                     / seg.amount)
        # Slow down at the end of a segment so it does not overshoot.
        if seg.kind in ('line', 'arc'):
            remaining = seg.amount - (state.distance - seg_start[0])
            v_cmd = math.copysign(min(abs(v_cmd), max(0.05, 1.5 * remaining)), v_cmd)
        elif seg.kind == 'turn':
            remaining = seg.amount - abs(_unwrap(_odom_yaw(state) - seg_start[1]))
            w_cmd = math.copysign(min(abs(w_cmd), max(0.15, 2.0 * remaining)), w_cmd)
        shaper.set_command(v_cmd, w_cmd, t)
        v, w = shaper.step(t)
        current = np.array([q[j] for j in steer_joints])
        ik = kin.inverse(v, w, q=q, contact_angles=angles, attitude=imu.orientation,
                         current_steering=current)
        settled, _ = steering_settled(ik.steering, current, settle_threshold)
        if not settled:
            shaper.hold()
            ref = np.zeros(len(wheel_joints))
        else:
            ref = ik.rolling_rate
        rates = np.array([qd[j] for j in wheel_joints])
        plant.command_steering(ik.steering)
        plant.command_torques(loop.torques(ref, rates, period))
        plant.advance(period)
        t += period
        steps += 1
        if on_step is not None:
            on_step(t, plant)
        truth = plant.base_state()
        xy = truth.position[:2]
        distance += float(np.linalg.norm(xy - prev_xy))
        prev_xy = xy.copy()
        truth_odom = r0 @ (truth.position - p0)
        err = float(np.linalg.norm(state.position[:2] - truth_odom[:2]))
        max_err = max(max_err, err)
        trace.append((t, *state.position, *truth_odom))
    # final comparison after one more FK/odometry update at the end state
    js = plant.joint_state(noisy=True)
    imu = plant.imu(noisy=True)
    q, qd = joint_dicts(js)
    angles = plant.contacts().angle if use_contact_angles else None
    fk = kin.forward(q, qd, attitude=imu.orientation, contact_angles=angles,
                     gyro=imu.angular_velocity if use_gyro else None, noise=noise)
    state = odom.update(t, fk, attitude=imu.orientation)
    alt = odom_alt.update(t, fk, attitude=imu.orientation)
    truth = plant.base_state()
    truth_odom = r0 @ (truth.position - p0)
    final = float(np.linalg.norm(state.position[:2] - truth_odom[:2]))
    yaw_truth = _unwrap(yaw_of(truth.rotation) - yaw0)
    heading_error = abs(_unwrap(_odom_yaw(state) - yaw_truth))
    return DriveResult(distance=distance, final_error=final, max_error=max(max_err, final),
                       z_error=abs(float(state.position[2] - truth_odom[2])),
                       heading_error=heading_error, sim_time=t,
                       residual_rms=float(np.mean(residuals)) if residuals else 0.0,
                       steps=steps, trace=trace,
                       sigma_xy=float(math.sqrt(state.pose_covariance[0, 0]
                                                + state.pose_covariance[1, 1])),
                       alt_heading_source=alt_source,
                       alt_final_error=float(np.linalg.norm(alt.position[:2] - truth_odom[:2])),
                       alt_heading_error=abs(_unwrap(_odom_yaw(alt) - yaw_truth)))


def _odom_yaw(state) -> float:
    return yaw_of(state.rotation)


def _unwrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _plant(model: RoverModel, course: str, seed: int, **cfg):
    from rover_sim.plant import PlantConfig, RoverPlant
    from rover_sim.terrain import Terrain
    return RoverPlant(model, Terrain(course), PlantConfig(seed=seed, **cfg))


# --------------------------------------------------------------------------------------------
# Throughput
# --------------------------------------------------------------------------------------------

def _rate(fn, min_time: float) -> float:
    n = 0
    t0 = time.perf_counter()
    while True:
        fn()
        n += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time:
            return n / elapsed


def throughput(model: RoverModel, min_time: float = 0.5) -> dict:
    """IK and FK calls per second, and model.link_poses calls per second as the baseline."""
    kin = RoverKinematics(model)
    q = {n: 0.05 for n in model.joints_of_kind('passive')}
    ik = kin.inverse(0.3, 0.4, q=q)
    qd = {w.joint: float(ik.rolling_rate[k]) for k, w in enumerate(model.wheels)}
    q.update(zip(kin.steering_joints, ik.steering))
    gyro = np.array([0.0, 0.0, 0.4])
    base = _rate(lambda: model.link_poses(q), min_time)
    ik_rate = _rate(lambda: kin.inverse(0.3, 0.4, q=q), min_time)
    fk_rate = _rate(lambda: kin.forward(q, qd, gyro=gyro), min_time)
    return {'ik_calls_per_s': ik_rate, 'fk_calls_per_s': fk_rate,
            'link_poses_calls_per_s': base, 'ik_per_link_poses': ik_rate / base,
            'fk_per_link_poses': fk_rate / base}


# --------------------------------------------------------------------------------------------
# rover_bench entry points
# --------------------------------------------------------------------------------------------

def add_arguments(parser):
    parser.add_argument('--rover', '--vehicle', dest='rover', default=DEFAULT_VEHICLE,
                        help='vehicle (name in config/vehicles/ or path)')
    parser.add_argument('--side', type=float, default=2.0, help='flat square side, m')
    parser.add_argument('--speed', type=float, default=0.3, help='driving speed, m/s')
    parser.add_argument('--rough-course', default=ROUGH_COURSE,
                        help='terrain course string for the rough run')
    parser.add_argument('--rough-length', type=float, default=3.0,
                        help='distance driven on the rough course, m')
    parser.add_argument('--rough-start-x', type=float, default=ROUGH_START_X,
                        help='start x on the rough course, m')
    parser.add_argument('--seed', type=int, default=1, help='plant noise seed')
    parser.add_argument('--heading', choices=('imu', 'fk'), default='imu',
                        help='odometry heading source')
    parser.add_argument('--contact-angles', action='store_true',
                        help='also run the rough course with the truth contact angles')
    parser.add_argument('--terrains', default=','.join(BSPLINE_TERRAINS),
                        help='B-spline terrains (config/terrains/) to drive the S-curve over, '
                        'comma separated; "" for none')
    parser.add_argument('--quick', action='store_true', help='shorter runs (a smoke test)')
    parser.add_argument('--stack-courses', default=','.join(STACK_COURSES),
                        help="the full stack's odometry on these courses (comma-separated, of "
                        f"{', '.join(STACK_COURSES)}; '' for none)")


def s_curve(v: float = 0.1, radius: float = 1.5, scale: float = 1.0) -> list:
    """Straight, a smooth S-bend (left then right, tightest radius ``radius`` m), straight:
    4.2 m at ``scale`` 1, for a vehicle that cannot turn in place (seed 001's articulated one:
    radius >= 0.73 m); the yaw rate changes continuously, so the steering never waits."""
    return [Segment('line', 0.8 * scale, v=v), Segment('wave', 2.8 * scale, v=v, w=v / radius),
            Segment('line', 0.6 * scale, v=v)]


def turns_in_place(kin: RoverKinematics) -> bool:
    """Whether the vehicle can turn on the spot (its IK gives a yaw rate at zero speed)."""
    ik = kin.inverse(0.0, 0.5)
    return not ik.hold and ik.w > 0.25


class _TruthRecorder:
    """``drive``'s on_step: per control period the truth the 3D model is compared with: t,
    base_link x, y, z, roll, pitch, yaw, the steering and roll joints, the front point's x, y
    (the steering joint's origin, world)."""

    def __init__(self, model: RoverModel, rows: list):
        from rover_control.vehicles import layout_of
        axles = layout_of(model).axles()
        self.steering, self.roll = axles.steering, axles.roll
        self.front = model.joint_frames({})[self.steering][0]
        self.rows = rows

    def __call__(self, t: float, plant):
        base = plant.base_state()
        q = plant.joint_positions()
        front = base.position + base.rotation @ self.front
        self.rows.append((t, *base.position, *euler_from_quaternion(base.orientation),
                          q[self.steering], q[self.roll], front[0], front[1]))


def front_path(truth: np.ndarray, spacing: float = 0.02) -> tuple:
    """(row indices, path points (N, 2), their chord arc length, m) of the front point's
    positions in ``truth`` (``_TruthRecorder`` rows), from where it starts moving, a point
    every ``spacing`` m."""
    front = truth[:, 9:11]
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(front, axis=0).T))]
    rows = [int(np.searchsorted(arc, 0.002))]
    for i in range(rows[0], len(front)):
        if arc[i] - arc[rows[-1]] >= spacing:
            rows.append(i)
    rows = np.array(rows)
    path = front[rows]
    return rows, path, np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))]


def model_against_truth(model: RoverModel, name: str, course: str, truth: np.ndarray,
                        spacing: float = 0.02, ds: float = 0.02) -> dict:
    """Seed 001's 3D kinematic model fed the plant's front-point path (``front_path``), started
    from the plant's pose, steering by its 'track' law (the angle the 3D vehicle needs to
    follow that path): RMS and max of model - truth of roll, pitch, the steering and roll
    joints (deg) and elevation (mm) over the path (the truth interpolated at the model's arc
    lengths), and the model's cost per RK4 step (us)."""
    from rover_control.planning.course import course_surface
    from rover_control.vehicles.articulated_3d import Articulated3D, Pose
    m3 = Articulated3D(model, course_surface(course))
    keep, path, s_path = front_path(truth, spacing)
    t0 = time.perf_counter()
    tr = m3.follow_path(path, start=Pose(*truth[keep[0], 1:9]), law='track', ds=ds)
    cost = (time.perf_counter() - t0) / max(len(tr.s) - 1, 1)
    out = {'us_per_step': 1e6 * cost, 'path_m': float(tr.s[-1])}
    for key, col, scale, unit in (('roll', 4, 180 / math.pi, 'deg'),
                                  ('pitch', 5, 180 / math.pi, 'deg'),
                                  ('z', 3, 1000.0, 'mm'),
                                  ('theta', 7, 180 / math.pi, 'deg'),
                                  ('gamma', 8, 180 / math.pi, 'deg')):
        e = (getattr(tr, key) - np.interp(tr.s, s_path, truth[keep, col])) * scale
        out[f'{key}_rms_{unit}'] = float(np.sqrt(np.mean(e ** 2)))
        out[f'{key}_max_{unit}'] = float(np.max(np.abs(e)))
    return out


def _rough_segments(length: float, v: float) -> list:
    # straight over the bumps, then a gentle left arc back onto them
    return [Segment('line', 0.6 * length, v=v),
            Segment('arc', 0.4 * length, v=v, w=0.25 * v / 0.3)]


def _figures(prefix: str, r: DriveResult) -> dict:
    return {f'{prefix}_distance_m': r.distance, f'{prefix}_error_pct': r.error_pct,
            f'{prefix}_max_error_m': r.max_error, f'{prefix}_z_error_m': r.z_error,
            f'{prefix}_heading_drift_deg_per_m': r.heading_drift_deg_per_m,
            f'{prefix}_residual_rms_m_s': r.residual_rms,
            f'{prefix}_odom_sigma_xy_m': r.sigma_xy,
            f'{prefix}_{r.alt_heading_source}_heading_error_pct': r.alt_error_pct,
            f'{prefix}_{r.alt_heading_source}_heading_drift_deg_per_m':
                r.alt_heading_drift_deg_per_m}


def stack_odometry(vehicle: str, courses: Sequence[str], speed: float = 0.055,
                   progress=print) -> list:
    """The five nodes lock-stepped in one process (``rover_scenario --transport inprocess``) on
    each of ``courses`` (keys of STACK_COURSES), with both controllers, the odometry from the
    traction controller's body_velocity (``velocity_source`` 'estimate', the default) and from
    the wheels alone ('wheels'), side by side. Rows: (course, controller, {source: summary})."""
    from rover_control.tools.scenario import run_scenario, Scenario
    model = load_rover(vehicle)
    rows = []
    with tempfile.TemporaryDirectory(prefix='rover_bench_kinematics_') as out:
        for name in courses:
            course, friction = STACK_COURSES[name]
            course = course.format(d=f'{2.0 * model.wheel_radius:g}')
            for label, (mode, ff) in STACK_CONTROLLERS.items():
                runs = {}
                for source in ('estimate', 'wheels'):
                    progress(f'stack odometry: {name}, {label}, velocity from the {source}')
                    sc = Scenario(name=f'{name}_{mode}_{source}', course=course,
                                  friction=friction, mode=mode, feedforward=ff, speed=speed,
                                  vehicle=vehicle, transport='inprocess',
                                  params={'kinematics': {'velocity_source': source}})
                    runs[source] = run_scenario(sc, Path(out), outputs=False)
                    runs[source].pop('table', None)
                rows.append((name, course, label, runs))
    return rows


def run(args) -> tuple:
    model = load_rover(args.rover)
    kin = RoverKinematics(model)
    figures = throughput(model, min_time=0.2 if args.quick else 0.5)
    side = 0.5 if args.quick else args.side
    rough_len = 1.0 if args.quick else args.rough_length
    rows = []
    if turns_in_place(kin):
        with _plant(model, FLAT_COURSE, args.seed, start_y=-side / 2.0) as plant:
            flat = drive(plant, kin, square(side, v=args.speed), heading_source=args.heading)
        rows.append((f'flat {side:g} m square', FLAT_COURSE, flat))
    else:
        scale = 0.5 if args.quick else 1.0
        with _plant(model, FLAT_COURSE, args.seed) as plant:
            flat = drive(plant, kin, s_curve(args.speed, scale=scale),
                         heading_source=args.heading, max_time=400.0)
        rows.append((f'flat S-curve {4.2 * scale:g} m', FLAT_COURSE, flat))
    with _plant(model, args.rough_course, args.seed, start_x=args.rough_start_x) as plant:
        rough = drive(plant, kin, _rough_segments(rough_len, args.speed),
                      heading_source=args.heading)
    rows.append(('rough', args.rough_course, rough))
    figures.update(_figures('flat', flat))
    figures.update(_figures('rough', rough))
    terrains = [t for t in args.terrains.split(',') if t]
    articulated = model.layout == 'articulated'
    model_rows = []
    for name in terrains:
        course = f'flat:1,bspline:{name},flat:3'
        truth = []
        recorder = _TruthRecorder(model, truth) if articulated else None
        with _plant(model, course, args.seed, start_y=BSPLINE_START_Y) as plant:
            r = drive(plant, kin, s_curve(args.speed, scale=0.5 if args.quick else 1.0),
                      heading_source=args.heading, max_time=400.0, on_step=recorder)
        rows.append((f'{name} S-curve', course, r))
        figures.update(_figures(name, r))
        if articulated:
            fig = model_against_truth(model, name, course, np.array(truth))
            model_rows.append((name, fig))
            figures.update({f'{name}_model_{k}': v for k, v in fig.items()})
    figures['terrains_goal_met'] = all(figures[f'{name}_error_pct'] <= GOAL_TERRAIN_PCT
                                       for name in terrains)
    if model_rows:
        figures['model_goal_met'] = all(
            f['roll_rms_deg'] <= GOAL_MODEL_DEG and f['pitch_rms_deg'] <= GOAL_MODEL_DEG
            for _, f in model_rows)
    if args.contact_angles:
        with _plant(model, args.rough_course, args.seed, start_x=args.rough_start_x) as plant:
            rough_ca = drive(plant, kin, _rough_segments(rough_len, args.speed),
                             heading_source=args.heading, use_contact_angles=True)
        rows.append(('rough + truth contact angles', args.rough_course, rough_ca))
        figures.update(_figures('rough_truth_contact_angles', rough_ca))
    figures.update({'heading_source': args.heading, 'rough_course': args.rough_course,
                    'goal_flat_pct': GOAL_FLAT_PCT, 'goal_rough_pct': GOAL_ROUGH_PCT,
                    'flat_goal_met': flat.error_pct <= GOAL_FLAT_PCT,
                    'rough_goal_met': rough.error_pct <= GOAL_ROUGH_PCT})
    stack_rows = stack_odometry(args.rover, [c for c in args.stack_courses.split(',') if c])
    for name, course, label, runs in stack_rows:
        for source, summary in runs.items():
            key = f'stack_{name}_{label.replace("+", "_")}_{source}'
            figures[f'{key}_odometry_error_pct'] = summary['odometry_error_pct']
            figures[f'{key}_outcome'] = summary['outcome']
            figures[f'{key}_contact_angle_rms_deg'] = summary['contact_angle_rms_deg']
    if stack_rows:
        figures['stack_goal_met'] = all(runs['estimate']['odometry_error_pct'] <= GOAL_STACK_PCT
                                        for _, _, _, runs in stack_rows)
    alt = flat.alt_heading_source
    lines = [f'IK {figures["ik_calls_per_s"]:.0f} calls/s, FK {figures["fk_calls_per_s"]:.0f} '
             f'calls/s (baseline model.link_poses {figures["link_poses_calls_per_s"]:.0f}/s: '
             f'IK {figures["ik_per_link_poses"]:.2f}x, FK {figures["fk_per_link_poses"]:.2f}x)',
             f'odometry heading from {args.heading} (in brackets: from {alt}, same drive)',
             f'{"run":30s} {"dist m":>7s} {"err m":>7s} {"err %":>6s} {"max m":>6s} '
             f'{"z m":>6s} {"deg/m":>6s} {"resid":>7s} {"sigma":>6s} {"[err %":>7s} '
             f'{"deg/m]":>7s}']
    for name, course, r in rows:
        lines.append(f'{name:30s} {r.distance:7.2f} {r.final_error:7.3f} {r.error_pct:6.2f} '
                     f'{r.max_error:6.3f} {r.z_error:6.3f} {r.heading_drift_deg_per_m:6.3f} '
                     f'{r.residual_rms:7.4f} {r.sigma_xy:6.3f} {r.alt_error_pct:7.2f} '
                     f'{r.alt_heading_drift_deg_per_m:7.3f}')
    lines.append(f'rough course: {args.rough_course}; resid: mean FK residual rms, m/s; '
                 "sigma: the odometry's own final 1-sigma xy, m")
    met = {True: 'met', False: 'NOT met'}
    if model_rows:
        lines.append("3D kinematic model (vehicles/articulated_3d.py) along the plant's "
                     'front-point path, against its truth (deg, mm; rms / max):')
        lines.append(f'{"terrain":14s} {"roll":>13s} {"pitch":>13s} {"elevation":>13s} '
                     f'{"steering":>13s} {"roll joint":>13s} {"us/step":>8s}')
        for name, f in model_rows:
            lines.append(f'{name:14s} ' + ' '.join(
                f'{f[k + "_rms_" + u]:6.3f}/{f[k + "_max_" + u]:6.3f}'
                for k, u in (('roll', 'deg'), ('pitch', 'deg'), ('z', 'mm'), ('theta', 'deg'),
                             ('gamma', 'deg'))) + f' {f["us_per_step"]:8.0f}')
        per_step = float(np.mean([f['us_per_step'] for _, f in model_rows]))
        baseline = 1e6 / figures['link_poses_calls_per_s']
        figures['model_step_per_link_poses'] = per_step / baseline
        lines.append(f'goal: roll and pitch RMS <= {GOAL_MODEL_DEG:g} deg '
                     f'({met[figures["model_goal_met"]]}); an RK4 step costs '
                     f'{per_step / baseline:.0f} bare model.link_poses calls ({baseline:.0f} us '
                     'each in this run)')
    if stack_rows:
        lines.append('full stack (five nodes, in-process, 0.055 m/s): odometry error, % of '
                     'distance, velocity from the estimate [from the wheels alone]')
        lines.append(f'{"course":8s} {"controller":10s} {"outcome":>8s} {"odom %":>7s} '
                     f'{"[wheels %]":>10s} {"dist m":>7s}')
        for name, course, label, runs in stack_rows:
            e, w = runs['estimate'], runs['wheels']
            lines.append(f'{name:8s} {label:10s} {e["outcome"]:>8s} '
                         f'{e["odometry_error_pct"]:7.2f} {w["odometry_error_pct"]:10.2f} '
                         f'{e["distance_m"]:7.2f}')
        named = [f'{name} {course}' for name, course, label, _ in stack_rows
                 if label == 'speed_pi']
        lines.append('courses: ' + '; '.join(named))
        lines.append(f'goal: full stack <= {GOAL_STACK_PCT:g}% on every course '
                     f'({met[figures["stack_goal_met"]]})')
    lines.append(f'goals: flat <= {GOAL_FLAT_PCT:g}% ({met[figures["flat_goal_met"]]}), '
                 f'rough <= {GOAL_ROUGH_PCT:g}% ({met[figures["rough_goal_met"]]})'
                 + (f', B-spline terrains <= {GOAL_TERRAIN_PCT:g}% '
                    f'({met[figures["terrains_goal_met"]]})' if terrains else ''))
    return '\n'.join(lines), {k: (round(v, 6) if isinstance(v, float) else v)
                              for k, v in figures.items()}
