"""Contact-angle estimation against pybullet truth: closed form vs filter over a fixed course.

The rover drives a course with a step, a ditch, a rough patch, a slope and 3D hills at 0.05 m/s (a
minimal per-wheel PI speed loop, wheel rate -> torque, every wheel at v / r: the real traction
controller lives elsewhere) with the plant's encoder and IMU noise on. The estimator sees only
``plant.joint_state()`` and ``plant.imu()``; truth is ``plant.contacts().angle``. Both the
closed form and the filter are run on the same samples. Errors are taken over the samples in
which the wheel touches the ground (truth is undefined in the air); "observed" is the
estimator's own flag.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np

from rover_control.estimation.contact_angles import ContactAngleEstimator, EstimatorConfig
from rover_control.model.description import load_rover, RoverModel
from rover_sim.plant import PlantConfig, RoverPlant
from rover_sim.terrain import Terrain

SPEED = 0.05        # m/s, the benchmark speed
PERIOD = 0.01       # s, control / estimation period (the plant node's default 100 Hz)
# feature spacing: the 0.52 m wheelbase plus a wheel clears one feature before the next
COURSE = ('flat:0.35,step:0.06,flat:0.75,ditch:0.032:0.073,flat:0.75,'
          'rough:1.2:0.03:0.3:3,flat:0.7,slope:20:1.5,flat:0.7,hills:3:0.08:0.6:7:10')
# base_link x ranges (m) in which each feature is crossed (the hills: 6.02-9.02 m of course)
SEGMENTS = (('step', 0.0, 1.05), ('ditch', 1.05, 1.90), ('rough', 1.90, 3.15),
            ('slope', 3.15, 4.20), ('hills', 5.72, 9.32))


class WheelSpeedLoop:
    """Per-wheel PI from wheel joint rate (rad/s) to torque (N m), with anti-windup.

    Gains are sized for this rover: the rover's mass seen at one wheel is about
    m r^2 / 6 = 0.008 kg m^2, so kp = 0.1 N m s/rad closes the loop at ~12 rad/s.
    """

    def __init__(self, model: RoverModel, kp: float = 0.1, ki: float = 0.5):
        self.kp, self.ki = kp, ki
        self.limit = model.wheel_torque_limit
        self.integral = np.zeros(len(model.wheels))
        joints = model.movable_joints
        self.index = [joints.index(w.joint) for w in model.wheels]

    def torques(self, rates_all: np.ndarray, target: float, dt: float) -> np.ndarray:
        """Torques for joint rates (movable_joints order) and a wheel-rate target (rad/s)."""
        err = target - rates_all[self.index]
        self.integral = np.clip(self.integral + self.ki * err * dt, -self.limit, self.limit)
        return np.clip(self.kp * err + self.integral, -self.limit, self.limit)


@dataclass
class DriveLog:
    """Per-sample records of a drive (arrays, wheel order on the last axis)."""

    t: list = field(default_factory=list)
    x: list = field(default_factory=list)
    truth: list = field(default_factory=list)
    in_contact: list = field(default_factory=list)
    cf: list = field(default_factory=list)
    cf_obs: list = field(default_factory=list)
    kf: list = field(default_factory=list)
    kf_obs: list = field(default_factory=list)
    kf_sigma: list = field(default_factory=list)
    slip: list = field(default_factory=list)

    def arrays(self) -> dict:
        return {k: np.array(v) for k, v in self.__dict__.items()}


def drive(plant: RoverPlant, estimator: ContactAngleEstimator, duration: float,
          speed: float = SPEED, period: float = PERIOD, x_stop: float = math.inf) -> dict:
    """Drive straight at ``speed`` for ``duration`` s (or until base_link passes ``x_stop``),
    feeding the estimator each period; returns DriveLog arrays."""
    model = plant.model
    loop = WheelSpeedLoop(model)
    log = DriveLog()
    target = speed / model.wheel_radius
    t_end = plant.time + duration
    while plant.time < t_end - 1e-9:
        js = plant.joint_state()
        plant.command_torques(loop.torques(js.velocity, target, period))
        plant.advance(period)
        js = plant.joint_state()
        imu = plant.imu()
        est = estimator.update(plant.time, js.names, js.position, js.velocity,
                               imu.orientation, imu.angular_velocity)
        c = plant.contacts()
        x = float(plant.base_state().position[0])
        log.t.append(plant.time)
        log.x.append(x)
        log.truth.append(c.angle.copy())
        log.in_contact.append(c.in_contact.copy())
        log.cf.append(est.closed_form_angle)
        log.cf_obs.append(est.closed_form_observed)
        log.kf.append(est.filter_angle)
        log.kf_obs.append(est.filter_observed)
        log.kf_sigma.append(est.filter_sigma)
        log.slip.append(est.slip)
        if x > x_stop:
            break
    return log.arrays()


def error_stats(estimate: np.ndarray, observed: np.ndarray, truth: np.ndarray,
                valid: np.ndarray) -> dict:
    """RMS and worst error (deg) over observed valid samples, fraction observed, RMS over all
    valid samples."""
    err = np.degrees(np.abs(estimate - truth))
    obs = observed & valid
    n_valid = int(valid.sum())
    out = {'samples': n_valid,
           'observed_fraction': float(obs.sum() / n_valid) if n_valid else 0.0,
           'rms_observed_deg': float(np.sqrt(np.mean(err[obs] ** 2))) if obs.any() else math.nan,
           'worst_observed_deg': float(err[obs].max()) if obs.any() else math.nan,
           'rms_all_deg': float(np.sqrt(np.mean(err[valid] ** 2))) if n_valid else math.nan}
    return out


def add_arguments(parser):
    parser.add_argument('--course', default=COURSE, help='terrain course string')
    parser.add_argument('--speed', type=float, default=SPEED, help='m/s')
    parser.add_argument('--period', type=float, default=PERIOD, help='estimation period, s')
    parser.add_argument('--duration', type=float, default=220.0, help='longest drive, s')
    parser.add_argument('--seed', type=int, default=0, help='sensor noise seed')
    parser.add_argument('--friction', type=float, default=0.8, help='wheel-ground mu')


def run(args):
    model = load_rover('rocker_bogie_6w')
    noise = PlantConfig(seed=args.seed, friction=args.friction)
    cfg = EstimatorConfig(gyro_noise=noise.gyro_noise,
                          joint_velocity_noise=noise.joint_velocity_noise,
                          attitude_noise=noise.orientation_noise)
    t0 = time.perf_counter()
    plant = RoverPlant(model, Terrain(args.course), noise)
    try:
        log = drive(plant, ContactAngleEstimator(model, cfg), args.duration, args.speed,
                    args.period, x_stop=SEGMENTS[-1][2])
    finally:
        plant.close()
    wall = time.perf_counter() - t0
    rows, figures = [], {}
    x = log['x']
    segs = [(name, (x >= lo) & (x < hi)) for name, lo, hi in SEGMENTS]
    # 'planar': the course up to the slope (step, ditch, rough, slope: no lateral slope), the
    # course of the first goals; 'all': the whole drive
    segs.append(('planar', x < SEGMENTS[3][2]))
    segs.append(('all', np.ones(len(x), dtype=bool)))
    for name, rows_mask in segs:
        valid = log['in_contact'] & rows_mask[:, None]
        for est, key, obs in (('closed_form', 'cf', 'cf_obs'), ('filter', 'kf', 'kf_obs')):
            st = error_stats(log[key], log[obs], log['truth'], valid)
            figures[f'{name}.{est}'] = st
            rows.append(f'{name:7s} {est:12s} {st["rms_observed_deg"]:8.2f} '
                        f'{st["worst_observed_deg"]:8.2f} {100 * st["observed_fraction"]:7.1f} '
                        f'{st["rms_all_deg"]:8.2f} {st["samples"]:8d}')
    head = (f'course {args.course}\nspeed {args.speed} m/s, period {args.period} s, '
            f'simulated {log["t"][-1]:.1f} s, final x {x[-1]:.2f} m\n'
            f'noise: joint angle {noise.joint_position_noise} rad, joint rate '
            f'{noise.joint_velocity_noise} rad/s, gyro {noise.gyro_noise} rad/s '
            f'(bias {noise.gyro_bias}), accel {noise.accel_noise} m/s^2 (bias '
            f'{noise.accel_bias}), attitude {noise.orientation_noise} rad\n'
            'errors over wheel-in-contact samples (deg); observed = estimator flag\n'
            f'{"segment":7s} {"estimator":12s} {"rms_obs":>8s} {"worst":>8s} {"obs%":>7s} '
            f'{"rms_all":>8s} {"samples":>8s}')
    all_kf, rough_kf = figures['all.filter'], figures['rough.filter']
    planar_kf = figures['planar.filter']
    step_kf, hills_kf = figures['step.filter'], figures['hills.filter']
    goals = {'planar_rms_observed_le_2deg': planar_kf['rms_observed_deg'] <= 2.0,
             'rough_observed_ge_80pct': rough_kf['observed_fraction'] >= 0.8,
             'planar_worst_observed_le_10deg': planar_kf['worst_observed_deg'] <= 10.0,
             # every in-contact sample, observed or not (issue 21)
             'rms_all_le_2deg': all_kf['rms_all_deg'] <= 2.0,
             'step_rms_all_le_2deg': step_kf['rms_all_deg'] <= 2.0,
             'hills_rms_all_le_2_5deg': hills_kf['rms_all_deg'] <= 2.5,
             'observed_ge_90pct': all_kf['observed_fraction'] >= 0.9}
    figures['goals_met'] = goals
    rows.append('goals (filter): ' + ', '.join(f'{k} {"met" if ok else "NOT met"}'
                                               for k, ok in goals.items()))
    figures['simulated_s'] = float(log['t'][-1])
    figures['estimation_wall_s'] = round(wall, 2)
    return head + '\n' + '\n'.join(rows), figures
