"""The ``torque_optimizer`` node: quasi-static contact forces and optimal wheel torques (OSQP).

A thin wrapper of ``rover_control.optimization.quasi_static`` (the rover's equilibrium, seeds 000
/ 001) and ``rover_control.optimization.torque_optimizer`` (the programmes and their OSQP solvers).

Inputs:

* ``joint_states`` (sensor_msgs/JointState): the passive and steering joint angles. Every
  message can trigger one optimisation, at most ``rate`` per second of data time (the
  ``joint_states`` stamps: the node behaves the same with sim time or wall time).
* ``imu`` (sensor_msgs/Imu): the attitude gives the gravity direction in the body frame; the
  specific force, low-passed (``acceleration_filter``) and weighted
  (``acceleration_weight``), gives the measured acceleration (load ``w = g - k a`` per unit
  mass). Without a fresh IMU the body is taken as level and the diagnostics say so.
* ``contact_angles`` (JointState, wheel names: position = angle, velocity = 1 observed / 0
  not, effort = 1-sigma): wheels not observed, or every wheel when the topic is absent or
  older than ``input_timeout``, take the angle of the body's own x-y plane (ground parallel to
  the body), and the diagnostics say so.

Outputs, stamped with the ``joint_states`` stamp they were computed from:

* ``wheel_torque_feedforward`` (JointState, wheel names): effort = wheel torque N m, position =
  predicted normal force N, velocity = friction used by that wheel (polygon gauge, = |T|/N
  without lateral force).
* ``required_friction`` (std_msgs/Float64): the least friction coefficient any torque
  distribution needs in this configuration (s*, whatever the objective); when no distribution
  holds within the motor limits (status relaxed) the friction the best effort uses.
* ``diagnostics``: status (optimal / friction_limited / relaxed / failed) as OK / WARN / WARN /
  ERROR, the broken and active constraints, required friction, friction used, OSQP status,
  iterations, solves and solve time, the whole cycle's time, the input sources.

Bad input (missing joints, NaN, angles beyond the joint limits, a malformed contact_angles, an
imu ``plausibility.ImuCheck`` refuses: non-unit quaternion, rates or specific force beyond the
rover's, an attitude jump; stamps out of order, a joint_states stamp from the past or far ahead)
is rejected with a reason and never used; nothing is published for a cycle that could not be
computed, so a consumer sees the feedforward go stale rather than wrong. A restarted clock
(``plausibility.Timeline``: a few joint_states in a row on it) resets the inputs.

Parameters (live unless read-only) map onto ``OptimizerSettings``; a change takes effect at the
next cycle, a change of the friction polygon rebuilds the solvers.
"""

from __future__ import annotations

import math
import time

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rover_control.contact import ground_law, GROUNDS
from rover_control.model.description import DEFAULT_VEHICLE, load_rover
from rover_control.model.plausibility import ImuCheck, PhysicalBounds, StampOrder, Timeline
from rover_control.model.settings import from_values, params_of
from rover_control.optimization.quasi_static import (GRAVITY, load_per_unit_mass,
                                                     QuasiStaticError, QuasiStaticModel,
                                                     up_from_quaternion)
from rover_control.optimization.torque_optimizer import (OptimizerError, OptimizerSettings,
                                                         TorqueOptimizer)
from rover_control.ros.node_common import (accepted_contact_angles, Diagnostics, ERROR,
                                           imu_values, OK, Param, ParamSet, run, stamp_seconds,
                                           WARN)
from rover_control.ros.wheel_msgs import read_joint_state, wheel_array, WheelArrayError

_MOTOR_LIMIT = load_rover().wheel_torque_limit

PARAMS = [
    Param('vehicle', DEFAULT_VEHICLE, 'vehicle description: a file name in config/vehicles/ '
          '(without .yaml) or a path to one', read_only=True),
    Param('ground', 'rigid', 'the ground: rigid (friction is the estimate) or a soil preset '
          '(rover_control.contact.soils), whose law sets friction and lateral_friction_ratio; '
          "set it to the plant's ground", choices=GROUNDS, read_only=True),
    # torque_min / torque_max range over the default vehicle's motor limit here (the docs); over
    # the node's own vehicle's when it declares them
] + params_of(OptimizerSettings, ranges={'torque_min': (-_MOTOR_LIMIT, _MOTOR_LIMIT),
                                         'torque_max': (-_MOTOR_LIMIT, _MOTOR_LIMIT)}) + [
    Param('rate', 50.0, 'highest optimisation rate (data time)', 'Hz', 0.1, 1000.0),
    Param('acceleration_weight', 1.0, 'share of the measured acceleration in the load '
          '(0: gravity only)', '', 0.0, 1.0),
    Param('acceleration_filter', 0.1, 'time constant of the low-pass on the IMU specific '
          'force (0: none)', 's', 0.0, 10.0),
    Param('input_timeout', 0.5, 'imu / contact_angles older than this are not used', 's',
          0.01, 10.0),
    Param('compare_equal_torques', False, 'also evaluate equal torques each cycle (their '
          'required friction goes to the diagnostics; costs a few solves)'),
]
_LEVEL = {'optimal': OK, 'friction_limited': WARN, 'relaxed': WARN, 'failed': ERROR}


def settings_from(v) -> OptimizerSettings:
    """OptimizerSettings from a parameter snapshot."""
    return from_values(OptimizerSettings, v)


class TorqueOptimizerNode(Node):
    """Thin ROS wrapper of QuasiStaticModel and TorqueOptimizer (module docstring)."""

    def __init__(self):
        super().__init__('torque_optimizer')
        self._torque_limit = math.inf

        def vehicle_ranges(read_only):
            self.model = load_rover(read_only['vehicle'])
            lim = self._torque_limit = self.model.wheel_torque_limit
            return {'torque_min': (-lim, lim), 'torque_max': (-lim, lim)}
        self.params = ParamSet(self, PARAMS, validate=self._validate, ranges=vehicle_ranges)
        v = self.params.values
        self.qs = QuasiStaticModel(self.model)
        wheels = len(self.model.wheels)
        self.law = ground_law(v.ground, self.model.wheel_radius, self.model.wheel_width,
                              self.model.total_mass * GRAVITY / wheels)
        self.opt = TorqueOptimizer(self.qs, settings_from(v), self.law)
        self._friction_source = ('estimate' if self.law.friction_limit() is None else
                                 f'{v.ground} law')
        self._params_seen = self.params.version
        self.wheel_names = self.model.wheel_names
        self.needed = tuple(n for n in self.model.movable_joints
                            if self.model.joints[n].kind in ('passive', 'steering'))
        bounds = PhysicalBounds.from_rover(self.model)
        self._joint_limits = bounds.joint_bounds(self.model)
        self._timeline = Timeline('joint_states')
        self._imu_check = ImuCheck(bounds)
        self._contact_order = StampOrder('contact_angles')

        self.pub_ff = self.create_publisher(JointState, 'wheel_torque_feedforward', 10)
        self.pub_required = self.create_publisher(Float64, 'required_friction', 10)
        self.diag = Diagnostics(self)
        self.create_subscription(JointState, 'joint_states', self._on_joints, 10)
        self.create_subscription(Imu, 'imu', self._on_imu, 10)
        self.create_subscription(JointState, 'contact_angles', self._on_contact_angles, 10)

        self._data_time = None        # latest joint_states stamp (s): the node's "now"
        self._last_cycle = None       # data time of the last optimisation
        self._imu = None              # (data time, quaternion, filtered specific force)
        self._contact = None          # (data time, angles with NaN where unobserved)
        self._cycles = 0
        self._skipped = 0
        self.get_logger().info(
            f'torque_optimizer: {self.model.name}, objective {v.objective}, ground {v.ground}, '
            f'friction {self.opt.settings.friction:.3g} (lateral ratio '
            f'{self.opt.settings.lateral_friction_ratio:.3g}), torques [{v.torque_min}, '
            f'{v.torque_max}] N m, at most {v.rate} Hz')

    def _validate(self, v):
        try:
            settings_from(v).validated(self._torque_limit)
        except OptimizerError as exc:
            return str(exc)
        return None

    # -- inputs (store only) ------------------------------------------------------------------
    def _now(self) -> float:
        return self._data_time if self._data_time is not None else 0.0

    def _on_imu(self, msg: Imu):
        # Plain floats: this runs for every imu message (100 Hz), the cycle at most at rate.
        t, quat, gyro, force = imu_values(msg)
        if quat is None:
            self.diag.reject('imu', 'no orientation estimate (REP 145)')
            return
        reason = self._imu_check.check(t, quat, gyro, force, self._data_time)
        if reason:
            self.diag.reject('imu', reason)
            return
        tau = self.params.values.acceleration_filter
        if self._imu is not None and tau > 0.0:
            dt = t - self._imu[3]
            k = 1.0 - math.exp(-dt / tau) if dt > 0.0 else 0.0
            force = tuple(p + k * (f - p) for p, f in zip(self._imu[2], force))
        self._imu = (self._now(), quat, force, t)

    def _on_contact_angles(self, msg: JointState):
        angles = accepted_contact_angles(msg, self.wheel_names, self._contact_order,
                                         self._data_time, self.diag)
        if angles is None:
            return
        self._contact = (self._now(), angles)

    # -- the cycle ----------------------------------------------------------------------------
    def _on_joints(self, msg: JointState):
        t = stamp_seconds(msg.header.stamp)
        verdict, why = self._timeline.check(t)
        if verdict == 'reject':
            self.diag.reject('joint_states', why)
            return
        if verdict == 'restart':
            self.get_logger().warning(f'{why}: inputs reset')
            self._imu = self._contact = None
            self._last_cycle = None
            self._imu_check.reset()
            self._contact_order.reset()
        self._data_time = t
        v = self.params.values
        if self._last_cycle is not None and t - self._last_cycle < 1.0 / v.rate - 1e-9:
            self._timeline.commit(t)      # the clock goes on; the message is not used
            self._skipped += 1
            return
        if self.params.version != self._params_seen:
            self._params_seen = self.params.version
            self.opt.update_settings(settings_from(v))
        try:
            q = read_joint_state(msg, self.needed, ('position',),
                                 self._joint_limits)['position']
        except WheelArrayError as exc:
            self.diag.reject('joint_states', str(exc))
            self.diag.update(ERROR, f'no output: {exc}')
            return
        self._timeline.commit(t)
        t0 = time.perf_counter()
        up, force, imu_state = self._fresh_imu(t, v)
        try:
            rho, ca_state = self._contact_angles(t, v, q, up)
            load = load_per_unit_mass(up, force, v.acceleration_weight)
            eq = self.qs.equilibrium(q, rho, up, load)
            sol = self.opt.solve(eq)
            equal = (self.opt.evaluate(eq, pattern=np.ones(len(self.wheel_names)))
                     if v.compare_equal_torques else None)
        except (QuasiStaticError, OptimizerError) as exc:
            self.diag.reject('cycle', str(exc))
            self.diag.update(ERROR, f'no output: {exc}')
            return
        self._last_cycle = t
        self.pub_ff.publish(wheel_array(self.wheel_names, msg.header.stamp,
                                        position=sol.normal, velocity=sol.friction_used,
                                        effort=sol.torques))
        self.pub_required.publish(Float64(data=float(sol.required_friction)))
        self._cycles += 1
        self._report(v, sol, equal, imu_state, ca_state, time.perf_counter() - t0)

    def _fresh_imu(self, t, v):
        """(up in the body frame, specific force or None, state text)."""
        level = np.array([0.0, 0.0, 1.0])
        if self._imu is None:
            return level, None, 'none yet (level body assumed)'
        arrived, quat, force, _ = self._imu
        if t - arrived > v.input_timeout:
            return level, None, f'stale ({t - arrived:.2f} s; level body assumed)'
        return up_from_quaternion(quat), force, 'ok'

    def _contact_angles(self, t, v, q, up):
        if self._contact is None:
            return (self.qs.body_plane_contact_angles(q, up),
                    'none (ground parallel to the body assumed)')
        arrived, angles = self._contact
        if t - arrived > v.input_timeout:
            return (self.qs.body_plane_contact_angles(q, up),
                    f'stale ({t - arrived:.2f} s; ground parallel to the body assumed)')
        observed = np.isfinite(angles)
        if observed.all():
            return angles, f'{len(angles)}/{len(angles)} observed'
        rho = np.where(observed, angles, self.qs.body_plane_contact_angles(q, up))
        return rho, (f'{int(observed.sum())}/{len(angles)} observed (others: ground parallel '
                     'to the body)')

    def _report(self, v, sol, equal, imu_state, ca_state, cycle_time):
        level = _LEVEL.get(sol.status, ERROR)
        if sol.status == 'optimal':
            message = f'{sol.objective}: optimal'
        elif sol.status == 'friction_limited':
            message = (f'friction {self.opt.settings.friction:g} ({self._friction_source}) below '
                       f'the required '
                       f'{sol.required_friction:.3f}: least-slipping best effort')
        elif sol.status == 'relaxed':
            message = f'no distribution within the limits ({sol.broken}): relaxed best effort'
        else:
            message = f'solver failed ({sol.solver_status}): zero torques'
        notes = []
        if imu_state != 'ok':
            notes.append(f'imu {imu_state}')
            level = max(level, WARN)
        if 'observed' not in ca_state or 'others' in ca_state:
            notes.append(f'contact_angles {ca_state}')
        if notes:
            message += '; ' + '; '.join(notes)
        extra = {}
        if equal is not None:
            extra['equal_torques_required_friction'] = equal.required_friction
        self.diag.update(level, message, status=sol.status, broken=sol.broken or 'none',
                         active=sol.active or 'none', objective=sol.objective,
                         required_friction=sol.required_friction,
                         friction_of_solution=sol.friction_of_solution,
                         friction_estimate=self.opt.settings.friction,
                         friction_source=self._friction_source, solver_status=sol.solver_status,
                         osqp_iterations=sol.iterations, osqp_solves=sol.solves,
                         ratio_iterations=sol.ratio_iterations,
                         osqp_solve_time_ms=1e3 * sol.solve_time,
                         optimisation_time_ms=1e3 * sol.wall_time,
                         cycle_time_ms=1e3 * cycle_time, residual=sol.residual,
                         imu=imu_state, contact_angles=ca_state, cycles=self._cycles,
                         skipped_for_rate=self._skipped, **extra)


def main(args=None):
    return run(TorqueOptimizerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
