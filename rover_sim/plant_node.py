"""The ``plant`` node: the pybullet rover (rover_sim.plant) on ROS 2 topics, in place of hardware.

Subscribes ``wheel_torque_cmd`` and ``steering_cmd``; publishes, once per control period,
``/clock`` (sim time), ``joint_states``, ``imu``, ``ground_truth/odom``,
``ground_truth/contacts`` (per wheel: position contact angle, rad; velocity 1 in contact;
effort normal force, N), on a soil ``ground`` also ``ground_truth/slip`` (position slip ratio,
velocity slip angle, rad, effort drawbar pull, N) and ``ground_truth/sinkage`` (position
sinkage, m, velocity the soil's torque on the rim, N m, effort the wheel load, N), and, at
1 Hz, ``diagnostics``; once, at start-up, the URDF it built
on ``robot_description`` (std_msgs/String, transient local, as robot_state_publisher expects).
The plant is the clock: every stamp it writes, diagnostics included, is its sim time, whatever
its own ``use_sim_time``; the other nodes run with ``use_sim_time: true`` (their params files).
Frames (REP 105): the truth in ``map`` (``world_frame``), the body in ``base_link``.

Threads: one. ``main`` runs ``run_loop``: the node steps the physics, publishes, and, while it
waits for the next physics step or period (real time) or for the controllers' answer
(lock-step), spins the executor, whose callbacks only validate and store commands. A command is
therefore taken the moment it arrives whenever the plant is idle, and never preempts a physics
step in progress. (A physics thread beside an executor thread, as before, made the two contend
for the GIL: measured in a traced 250 Hz pipeline run, tick start to ``joint_states`` 1.2 ms
median instead of the ~0.7 ms a period costs alone, and commands reaching their callback up to
0.9 ms late at p90.)

Pacing: ``real_time_factor`` 1.0 keeps sim time with the wall clock, N runs N times faster,
0 runs as fast as the CPU allows. When commands take effect, in real time
(``command_timing``):

* ``arrival`` (the default), as on hardware: the physics runs on the wall clock. Each physics
  step starts at its own wall time with the newest command that had arrived by then (rmw's
  received timestamp: one that came after the step was due, while the plant was late for it,
  still publishing or descheduled, waits for the next step), and a period's state goes out
  when its sim time is due. A command therefore acts from the first physics step due after it
  arrives, at least one step after the state it answers:
  the controllers' computation and transport are an actuation delay, which the plant reports
  (``actuation_delay_p50_ms``/``_p99_ms`` in diagnostics: sim time from a state's stamp to the
  step its answer was first applied at). The physics of the next period runs while the
  controllers compute, so their deadline is the whole period.
* ``period``: each period is computed ahead of the wall clock. At the period's start the plant
  applies the answer to the last state, steps the whole period and publishes its state at
  once, up to a period before its sim time. On time, an answer acts over the whole next period
  with no delay in sim time, as in lock-step; but the physics is then inside the controllers'
  deadline (the period minus the plant's step and publication).

Either way a state published, or a period stepped, before the answer to the previous state
arrived is a missed cycle (``missed_cycles``). A physics step or a period that starts more
than a physics step late (an overrun: the process was starved or stopped) starts at once and
re-anchors the pacing there, as a real-time control loop skips a missed deadline
(ros2_control's controller manager does the same): it never runs steps back to back to catch
up, so sim time never runs ahead of the wall clock (times ``real_time_factor``) by more than a
physics step, a command timeout in sim time is never shorter in wall time, and one stall costs
one late state, not a burst of them. Sim time then lags the wall clock by what was lost
(``overruns`` and ``overrun_time_s`` in diagnostics). With ``lockstep`` the control loop
waits (up to ``lockstep_timeout`` s of wall time) for a ``wheel_torque_cmd`` stamped with the
latest published state (and, once steering commands come, the ``steering_cmd`` answering it)
before stepping a period as ``period`` does, so a batch run at any speed sees the controllers
exactly as an on-time real-time run with ``period`` timing would, and the same seed and
commands give the same trajectory. A batch run without lock-step (real_time_factor 0) also
steps whole periods.

Safety: a command with NaN/inf, the wrong length or unknown/missing wheel names, torques
beyond the motor limit or steering angles beyond the joint limits (what the motors cannot do:
a unit mistake or a corrupted message, never clamped into something plausible), or a stamp
out of order (before the previous accepted command: from the past) or after the latest state
published (a command can only answer a state that exists) is rejected (diagnostic + throttled
log) and never applied; when no valid ``wheel_torque_cmd`` has arrived for
``command_timeout`` s (sim time) the plant drops to zero torque and brakes the wheels, and
releases them when commands return.
A controller that knows it cannot drive (its own inputs went stale) asks for the brake at once
with a ``wheel_torque_cmd`` whose ``effort`` is empty and whose ``velocity`` is 0 for every
wheel (hold the wheels at zero speed); the next torque command releases it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
import math
import threading
import time
from typing import Optional

from geometry_msgs.msg import Quaternion, Vector3
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.executors import ExternalShutdownException, ShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from rover_control.model.description import DEFAULT_VEHICLE, load_rover
from rover_control.model.plausibility import StampOrder
from rover_control.model.settings import from_values, params_of
from rover_control.ros.node_common import (Diagnostics, ERROR, OK, Param, ParamSet,
                                           REALTIME_PRIORITY, run, stamp_seconds, WARN)
from rover_control.ros.wheel_msgs import read_wheel_array, wheel_array, WheelArrayError
from rover_sim.plant import PlantConfig, PlantError, RoverPlant
from rover_sim.terrain import named_course, Terrain, TerrainError

TERRAINS = ('flat', 'slope', 'step', 'ditch', 'rough', 'hills', 'course')
TIMINGS = ('arrival', 'period')   # command_timing: see the module docstring, "Pacing"

PARAMS = [
    Param('vehicle', DEFAULT_VEHICLE, 'vehicle description: a file name in config/vehicles/ '
          '(without .yaml) or a path to one',
          read_only=True),
    Param('terrain', 'flat', 'terrain kind', choices=TERRAINS, read_only=True),
    Param('terrain_course', '', "course string when terrain is 'course' (see rover_sim.terrain)",
          read_only=True),
    Param('terrain_feature_x', 1.0, 'distance from the start to the obstacle', 'm', 0.0, 50.0,
          read_only=True),
    Param('terrain_slope_deg', 20.0, 'slope angle', 'deg', -45.0, 45.0, read_only=True),
    Param('terrain_slope_length', 4.0, 'slope length along x', 'm', 0.1, 50.0, read_only=True),
    Param('terrain_step_height', 0.10, 'step height (negative: down)', 'm', -0.5, 0.5,
          read_only=True),
    Param('terrain_ditch_depth', 0.032, 'ditch depth', 'm', 0.001, 0.5, read_only=True),
    Param('terrain_ditch_width', 0.073, 'ditch width', 'm', 0.001, 2.0, read_only=True),
    Param('terrain_rough_amplitude', 0.04, 'rough ground peak height', 'm', 0.0, 0.3,
          read_only=True),
    Param('terrain_rough_wavelength', 0.3, 'rough ground bump length', 'm', 0.02, 5.0,
          read_only=True),
    Param('terrain_rough_length', 4.0, 'rough / hills patch length', 'm', 0.2, 50.0,
          read_only=True),
    Param('terrain_seed', 0, 'seed of random terrain', '', 0, 2 ** 31 - 1, read_only=True),
    Param('terrain_resolution', 0.02, 'heightfield spacing', 'm', 0.002, 0.1, read_only=True),
    *params_of(PlantConfig),
    Param('control_rate', 100.0, 'rate of the published state and of command sampling', 'Hz',
          1.0, 1000.0, read_only=True),
    Param('real_time_factor', 1.0, 'sim seconds per wall second; 0 = as fast as possible', '',
          0.0, 1000.0),
    Param('lockstep', False, 'wait each period for the wheel_torque_cmd answering the last '
          'joint_states (stamp >= its stamp)', read_only=True),
    Param('command_timing', 'arrival', "real time: 'arrival' steps the physics on the wall "
          'clock and applies a command from the first physics step after it arrives, as '
          "hardware does; 'period' computes each period ahead of the wall clock and applies "
          'the answer to a state over the whole next period (lock-step and batch runs always '
          'do)', choices=TIMINGS, read_only=True),
    Param('lockstep_timeout', 0.5, 'longest wall-time wait for that answer', 's', 0.001, 60.0),
    Param('command_timeout', 0.2, 'hold the wheels when wheel_torque_cmd is older', 's',
          0.01, 10.0),
    Param('world_frame', 'map', 'frame of the ground truth (REP 105: the fixed world frame)',
          read_only=True),
    Param('base_frame', 'base_link', 'frame of the rover body (and the IMU)', read_only=True),
    replace(REALTIME_PRIORITY, description=REALTIME_PRIORITY.description
            + '; not applied in a batch run (real_time_factor 0 at start-up)'),
]
BRAKE = object()   # a stored wheel_torque_cmd that asks for the brake
_LIVE_NOISE = ('gyro_noise', 'accel_noise', 'orientation_noise', 'joint_position_noise',
               'joint_velocity_noise')


def sim_time_msg(t: float):
    """Sim time (s) as builtin_interfaces/Time."""
    return Time(nanoseconds=int(round(t * 1e9))).to_msg()


def fitting_time_step(control_rate: float, time_step: float) -> float:
    """The largest physics step (s) at most ``time_step`` (s) of which one control period
    (1 / ``control_rate``, Hz) is a whole number."""
    period = 1.0 / control_rate
    return period / max(1, math.ceil(period / time_step - 1e-6))


def check_period(v) -> Optional[str]:
    """Why ``control_rate`` and ``time_step`` don't fit, or None: each control period must be a
    whole number of physics steps, else periods alternate between n and n + 1 steps and the
    state comes out at uneven intervals (at 250 Hz with 2.5 ms steps: every 2.5 or 5 ms)."""
    period = 1.0 / v.control_rate
    steps = period / v.time_step
    if round(steps) >= 1 and abs(steps - round(steps)) <= 1e-6 * steps:
        return None
    fit = fitting_time_step(v.control_rate, v.time_step)
    return (f'the control period 1/control_rate = {1e3 * period:g} ms is not a whole number '
            f'of time_step = {1e3 * v.time_step:g} ms physics steps ({steps:.3g}): use '
            f'time_step {fit:.6g} s (the period / {round(period / fit)})')


def check_ground(v, applied_friction, rigid: bool) -> Optional[str]:
    """Why a ``friction`` change cannot apply, or None: with no rigid ground in the course
    (``rigid`` False) the soil law gives every wheel force."""
    if not rigid and applied_friction is not None and v.friction != applied_friction:
        return (f'the ground is {v.ground} everywhere: its soil law, not friction, gives the '
                'wheel forces')
    return None


def make_terrain(v) -> Terrain:
    """The Terrain the parameters describe (raises TerrainError with a reason)."""
    course = named_course(v.terrain, feature_x=v.terrain_feature_x,
                          slope_deg=v.terrain_slope_deg, slope_length=v.terrain_slope_length,
                          step_height=v.terrain_step_height, ditch_depth=v.terrain_ditch_depth,
                          ditch_width=v.terrain_ditch_width,
                          rough_amplitude=v.terrain_rough_amplitude,
                          rough_wavelength=v.terrain_rough_wavelength,
                          rough_length=v.terrain_rough_length, seed=v.terrain_seed,
                          course=v.terrain_course)
    return Terrain(course, resolution=v.terrain_resolution, seed=v.terrain_seed)


class PlantNode(Node):
    """Thin ROS wrapper of RoverPlant; see the module docstring."""

    def __init__(self, **kwargs):
        """Publishes the initial state; the stepping is ``run_loop(executor)`` (``main``) or
        the caller's ``tick()`` (rover_control.tools.inprocess). ``kwargs`` go to rclpy's Node."""
        super().__init__('plant', **kwargs)
        self._applied_friction = None
        self.params = ParamSet(self, PARAMS, validate=self._validate)
        v = self.params.values
        self.model = load_rover(v.vehicle)
        try:
            terrain = make_terrain(v)
        except TerrainError as exc:
            raise ValueError(f'terrain: {exc}') from None
        config = from_values(PlantConfig, v)
        try:
            self.plant = RoverPlant(self.model, terrain, config)
        except PlantError as exc:
            raise ValueError(str(exc)) from None
        self.period = 1.0 / v.control_rate
        self.wheel_names = self.model.wheel_names
        self.steer_names = tuple(ch.name for ch in self.model.steering_channels)
        limit = self.model.wheel_torque_limit
        self._torque_bounds = {'effort': (-limit, limit)}
        joints = [self.model.joints[ch.joint] for ch in self.model.steering_channels]
        self._steer_lo = np.array([j.lower for j in joints])
        self._steer_hi = np.array([j.upper for j in joints])
        # a command answers a published state: never after the latest one
        self._torque_order = StampOrder('wheel_torque_cmd', ahead=1e-6)
        self._steering_order = StampOrder('steering_cmd', ahead=1e-6)

        self.pub_clock = self.create_publisher(Clock, '/clock', 10)
        # The URDF, once, latched for late joiners (robot_state_publisher's QoS: reliable,
        # transient local, depth 1).
        self.pub_description = self.create_publisher(
            String, 'robot_description',
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.pub_description.publish(String(data=self.plant.urdf))
        self.pub_joints = self.create_publisher(JointState, 'joint_states', 10)
        self.pub_imu = self.create_publisher(Imu, 'imu', 10)
        self.pub_odom = self.create_publisher(Odometry, 'ground_truth/odom', 10)
        self.pub_contacts = self.create_publisher(JointState, 'ground_truth/contacts', 10)
        # the loop figures sort 2000 latencies: only for a status that goes out
        # stamped with the sim time of the last /clock (the plant's own clock)
        self.diag = Diagnostics(self, refresh=self.loop_figures,
                                stamp=lambda: sim_time_msg(max(self._published_stamp, 0.0)))
        self.create_subscription(JointState, 'wheel_torque_cmd', self._on_torque, 10)
        self.create_subscription(JointState, 'steering_cmd', self._on_steering, 10)

        self._torque = None          # latest valid torques (not yet applied)
        self._torque_stamp = -math.inf
        self._steering_stamp = None      # latest steering_cmd stamp (None: none ever came)
        self._torque_time = None     # sim time a valid command last arrived
        self._torque_arrival = -math.inf   # time.monotonic() the latest one arrived
        self._steering = None
        self._published_stamp = -math.inf
        self._stop = threading.Event()
        self.brake_requests = 0
        self.missed_lockstep = 0
        # Loop timing: system-clock time each state went out, and how long its answer took.
        self._sent_wall = {}          # state stamp (s) -> time.time_ns() when published
        self._latencies = deque(maxlen=2000)   # s, state published -> its wheel_torque_cmd
        self._answered_stamp = -math.inf
        self.cycles = 0               # periods since the first command
        self.missed_cycles = 0        # of those, published (arrival) or stepped (period)
        #                               before the answer to the previous state arrived
        self.overruns = 0             # times real-time pacing fell behind and re-anchored
        self.overrun_time = 0.0       # sim s those overruns lost (not replayed)
        self._hold_wall = None        # system-clock time (s) the current hold began
        # s of sim time from a state's stamp to the physics step its answer was first applied at
        self._delays = deque(maxlen=2000)
        self._wall0 = self._sim0 = None   # pacing anchor: wall time (monotonic) of sim time
        self._rate_window = deque(maxlen=200)  # wall times of recent ticks
        self._applied_friction = v.friction
        self.pub_soil = None
        if self.plant.soils:
            self.pub_soil = (self.create_publisher(JointState, 'ground_truth/slip', 10),
                             self.create_publisher(JointState, 'ground_truth/sinkage', 10))
        if self.plant.startup_output:
            self.get_logger().debug(f'pybullet start-up output: {self.plant.startup_output}')
        self.get_logger().info(
            f'plant: {self.model.name} on {terrain.course!r}, ground {v.ground}'
            f'{", friction " + str(v.friction) if self.plant.has_rigid_ground else ""}, '
            f'step {v.time_step:g} s, {v.control_rate:g} Hz, real-time factor '
            f'{v.real_time_factor:g}, command timing {self.command_timing(v)}')
        self._executor = None        # the executor run_loop spins while it waits
        self._reported_holding = None   # the holding state diagnostics last said at once
        self._imu_cov = None            # (config, covariances) of the last imu
        self._publish_state()

    def realtime_priority_waived(self):
        """Why ``realtime_priority`` is not applied, or None: a batch run (real_time_factor 0
        at start-up) has no deadline, and a SCHED_FIFO plant stepping flat out would starve
        every normal-priority node and recorder on the machine."""
        if self.params.values.real_time_factor <= 0.0:
            return 'batch run, real_time_factor 0: no deadline'
        return None

    def _validate(self, v) -> Optional[str]:
        plant = getattr(self, 'plant', None)
        return check_period(v) or check_ground(v, self._applied_friction,
                                               plant is None or plant.has_rigid_ground)

    # -- commands (executor callbacks, run while the loop waits): validate and store ---------
    def _on_torque(self, msg: JointState, info):
        """``info``: rclpy's message info; its ``received_timestamp`` (ns, system clock) is when
        the message arrived, which may be before this callback runs (a physics step)."""
        try:
            if not len(msg.effort) and len(msg.velocity):
                # A brake request: velocity 0 for every wheel, no effort (see the docstring).
                rates = read_wheel_array(msg, self.wheel_names, ('velocity',))['velocity']
                if np.any(rates != 0.0):
                    raise WheelArrayError('velocity commands other than 0 (brake) are not '
                                          'supported: send torques in effort')
                tau = BRAKE
            else:
                tau = read_wheel_array(msg, self.wheel_names, ('effort',),
                                       self._torque_bounds)['effort']
        except WheelArrayError as exc:
            self.diag.reject('wheel_torque_cmd', str(exc))
            return
        stamp = stamp_seconds(msg.header.stamp)
        received = info.get('received_timestamp') or time.time_ns()
        reason = self._torque_order.check(stamp, self._published_stamp)
        if reason:
            self.diag.reject('wheel_torque_cmd', reason)
            return
        sent = self._sent_wall.pop(round(stamp, 6), None)
        if sent is not None and received >= sent:   # (a step of the system clock: skipped)
            self._latencies.append(1e-9 * (received - sent))
        if stamp > self._answered_stamp:
            self._answered_stamp = stamp
        self._torque = tau
        self._torque_stamp = stamp
        self._torque_time = self.plant.time
        # when it arrived on the monotonic clock the pacing runs on (arrival timing)
        self._torque_arrival = time.monotonic() - max(time.time_ns() - received, 0) * 1e-9

    def _on_steering(self, msg: JointState):
        try:
            angles = read_wheel_array(msg, self.steer_names, ('position',))['position']
            outside = (angles < self._steer_lo) | (angles > self._steer_hi)
            if outside.any():
                raise WheelArrayError(
                    'angles beyond the joint limits for '
                    f'{[n for n, o in zip(self.steer_names, outside) if o]}: {angles.tolist()}')
        except WheelArrayError as exc:
            self.diag.reject('steering_cmd', str(exc))
            return
        stamp = stamp_seconds(msg.header.stamp)
        reason = self._steering_order.check(stamp, self._published_stamp)
        if reason:
            self.diag.reject('steering_cmd', reason)
            return
        self._steering = angles
        self._steering_stamp = (stamp if self._steering_stamp is None
                                else max(self._steering_stamp, stamp))

    # -- the control loop ----------------------------------------------------------------------
    def run_loop(self, executor):
        """The control loop, in the calling thread, until the node stops or the context shuts
        down: per period, wait (lock-step: for the answer; real time: until the period is due)
        by spinning ``executor``, whose callbacks only validate and store commands, then step.
        See the module docstring, "Threads" and "Pacing"."""
        self._executor = executor
        self._anchor()
        rtf_seen = self.params.values.real_time_factor
        try:
            while not self._stop.is_set():
                v = self.params.values
                if v.real_time_factor != rtf_seen:  # re-anchor pacing on a live change
                    rtf_seen = v.real_time_factor
                    self._anchor()
                if v.lockstep:
                    self._wait_for_answer(v.lockstep_timeout)
                elif rtf_seen <= 0:
                    executor.spin_once(timeout_sec=0.0)   # take what came during the tick
                if rtf_seen > 0 and self.command_timing(v) == 'arrival':
                    self._period_on_the_clock(rtf_seen)
                    continue
                self.tick()
                if rtf_seen > 0:
                    self._wait_until_due(rtf_seen)
        except (ExternalShutdownException, ShutdownException):
            return
        except Exception as exc:  # noqa: BLE001 - report, never die silently
            if self._stop.is_set() or not self.context.ok():
                return  # shutting down (Ctrl-C invalidates the publishers first)
            self.diag.update(ERROR, f'control loop stopped: {exc!r}')
            self.get_logger().error(f'control loop stopped: {exc!r}')
            raise

    @staticmethod
    def command_timing(v) -> str:
        """When commands take effect under parameters ``v`` (module docstring, "Pacing"):
        'lockstep', 'period' (also every batch run) or 'arrival'."""
        if v.lockstep:
            return 'lockstep'
        return v.command_timing if v.real_time_factor > 0 else 'period'

    def _anchor(self):
        """Pace from here: the plant's sim time now is due at the wall time now."""
        self._wall0, self._sim0 = time.monotonic(), self.plant.time

    def _due(self, sim_time: float, rtf: float) -> float:
        """Wall time (time.monotonic) at which ``sim_time`` (s) is due at ``rtf`` x real time."""
        return self._wall0 + (sim_time - self._sim0) / rtf

    def _wait_until_due(self, rtf: float):
        """Spin until the plant's sim time is due on the wall clock. Late by less than a
        physics step (jitter), take what came and go on, on the same time grid; later than
        that (an overrun: the process was stalled or starved), take what came and re-anchor:
        the lost wall time is not replayed, so sim time never runs ahead of the wall clock
        times ``rtf`` by more than a physics step (module docstring, "Pacing")."""
        due = self._due(self.plant.time, rtf)
        late = time.monotonic() - due
        if late < 0.0:
            self._spin_until(due)
            return
        self._executor.spin_once(timeout_sec=0.0)
        if late > self.plant.config.time_step / rtf:
            self._anchor()
            self.overruns += 1
            self.overrun_time += late * rtf

    def _period_on_the_clock(self, rtf: float):
        """One control period with ``command_timing`` 'arrival' (module docstring, "Pacing"):
        each physics step starts at its wall time with the newest command, and the state goes
        out when its sim time is due."""
        def before_step():
            # A command that came after the step was due acts from the next step, as it would
            # on hardware, also when the plant is late for this one (still publishing, or
            # descheduled: then the pacing re-anchors, but the step was due at its time).
            due = self._due(self.plant.time, rtf)
            self._wait_until_due(rtf)
            self._apply_commands(self.params.values, arrived_by=due)
        self.plant.advance(self.period, before_step=before_step)
        self._wait_until_due(rtf)
        self._count_cycle()
        self._publish_state()

    def _spin_until(self, deadline: float):
        """Run the executor's callbacks as they come until ``deadline`` (time.monotonic)."""
        while not self._stop.is_set():
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return
            self._executor.spin_once(timeout_sec=remaining)

    def tick(self):
        """One control period as ``command_timing`` 'period' (lock-step, batch and in-process
        runs): apply the commands received, step the physics, publish."""
        self._count_cycle()
        self._apply_commands(self.params.values)
        self.plant.advance(self.period)
        self._publish_state()

    def _count_cycle(self):
        """Before a period's state goes out (arrival) or its physics starts (period): was the
        last state answered? (Counted from the first command on.)"""
        if self._torque_time is not None:
            self.cycles += 1
            if self._answered_stamp < self._published_stamp - 1e-9:
                self.missed_cycles += 1
        self._rate_window.append(time.monotonic())

    def _wait_for_answer(self, timeout: float):
        """Lock-step: block until the wheel_torque_cmd answering the last state arrives, and,
        once any steering_cmd has arrived, the steering_cmd answering it too: the kinematics is
        then part of the handshake, so the plant cannot run ahead of it (in lock-step the data
        time advances as fast as the slowest answer; a node outside the handshake would fall
        behind in data time whenever it gets less CPU, and its output would look stale).

        Until the first command ever arrives the plant waits indefinitely, re-publishing its
        state every 0.2 s for subscribers that join late (controllers take a repeated stamp
        as no new information), so a batch run never starts without its controller. After
        that it waits at most ``timeout`` s of wall time and counts a missed cycle.
        """
        deadline = time.monotonic() + timeout
        republish = time.monotonic() + 0.2
        while not self._stop.is_set():
            steering_done = (self._steering_stamp is None   # no steering source (yet)
                             or self._steering_stamp >= self._published_stamp - 1e-9)
            if self._torque_stamp >= self._published_stamp - 1e-9 and steering_done:
                return
            first = self._torque_time is None
            now = time.monotonic()
            if not first and now >= deadline:
                self.missed_lockstep += 1
                return
            self._executor.spin_once(timeout_sec=min(deadline - now if not first else 0.2,
                                                     max(republish - now, 0.0)) + 1e-4)
            if first and time.monotonic() >= republish:
                republish = time.monotonic() + 0.2
                self._republish()

    def _apply_commands(self, v, arrived_by: Optional[float] = None):
        """Apply the commands received (``arrived_by``, time.monotonic: only a wheel_torque_cmd
        that arrived by then; a later one stays for the next step), the live parameters, and
        the hold when the commands are stale."""
        if arrived_by is not None and self._torque_arrival > arrived_by:
            torque = None
        else:
            torque, self._torque = self._torque, None
        steering, self._steering = self._steering, None
        last = self._torque_time
        if v.friction != self._applied_friction:
            self.plant.set_friction(v.friction)
            self._applied_friction = v.friction
        noise = {k: getattr(v, k) for k in _LIVE_NOISE}
        if any(getattr(self.plant.config, k) != x for k, x in noise.items()):
            self.plant.config = replace(self.plant.config, **noise)
        if steering is not None:       # within the joint limits (checked on arrival)
            self.plant.command_steering(steering)
        stale = last is None or self.plant.time - last > v.command_timeout
        if torque is BRAKE:
            self.plant.hold()
            self.brake_requests += 1
        elif torque is not None and not stale:
            self._delays.append(self.plant.time - self._torque_stamp)
            self.plant.command_torques(torque)    # within the motor limit (checked on arrival)
        elif stale and not self.plant.holding:
            self.plant.hold()
        if not self.plant.holding:
            self._hold_wall = None
        elif self._hold_wall is None:
            self._hold_wall = time.time()

    def _republish(self):
        """Send the last state again, unchanged (no new noise drawn)."""
        for pub, msg in self._last_msgs:
            pub.publish(msg)

    def _publish_state(self):
        """This period's state. The two messages the traction controller's tick waits for,
        joint_states and then imu, go first; /clock and the ground truth after them, off the
        loop's critical path (``rover_bench pipeline`` times it from the joint_states)."""
        p = self.plant
        t = p.time
        stamp = sim_time_msg(t)
        v = self.params.values

        js = p.joint_state()
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(js.names)
        msg.position, msg.velocity, msg.effort = (js.position.tolist(), js.velocity.tolist(),
                                                  js.effort.tolist())
        sent = time.time_ns()   # the system clock: rmw's received_timestamp is on it
        self.pub_joints.publish(msg)

        imu = p.imu()
        im = Imu()
        im.header.stamp = stamp
        im.header.frame_id = v.base_frame
        q, w, a = (imu.orientation.tolist(), imu.angular_velocity.tolist(),
                   imu.linear_acceleration.tolist())
        im.orientation = Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
        im.angular_velocity = Vector3(x=w[0], y=w[1], z=w[2])
        im.linear_acceleration = Vector3(x=a[0], y=a[1], z=a[2])
        (im.orientation_covariance, im.angular_velocity_covariance,
         im.linear_acceleration_covariance) = self._imu_covariances(p.config)
        self.pub_imu.publish(im)

        clock = Clock(clock=stamp)
        self.pub_clock.publish(clock)

        base = p.base_state()
        od = Odometry()
        od.header.stamp = stamp
        od.header.frame_id = v.world_frame
        od.child_frame_id = v.base_frame
        pos, q = base.position, base.orientation
        od.pose.pose.position.x, od.pose.pose.position.y, od.pose.pose.position.z = (
            float(pos[0]), float(pos[1]), float(pos[2]))
        od.pose.pose.orientation = Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
        rot = base.rotation
        lin, ang = rot.T @ base.linear_velocity, rot.T @ base.angular_velocity
        od.twist.twist.linear = Vector3(x=lin[0], y=lin[1], z=lin[2])
        od.twist.twist.angular = Vector3(x=ang[0], y=ang[1], z=ang[2])
        self.pub_odom.publish(od)  # truth: exact, so its covariances are honestly zero

        c = p.contacts()
        contacts = wheel_array(self.wheel_names, stamp, v.world_frame, position=c.angle,
                               velocity=c.in_contact.astype(float), effort=c.normal_force)
        self.pub_contacts.publish(contacts)
        self._last_msgs = ((self.pub_joints, msg), (self.pub_imu, im), (self.pub_clock, clock),
                           (self.pub_odom, od), (self.pub_contacts, contacts))
        if self.pub_soil is not None:
            soil = p.soil_truth()
            slip = wheel_array(self.wheel_names, stamp, v.world_frame, position=soil.slip,
                               velocity=soil.slip_angle, effort=soil.pull)
            sinkage = wheel_array(self.wheel_names, stamp, v.world_frame,
                                  position=soil.sinkage, velocity=soil.torque,
                                  effort=soil.load)
            self.pub_soil[0].publish(slip)
            self.pub_soil[1].publish(sinkage)
            self._last_msgs += ((self.pub_soil[0], slip), (self.pub_soil[1], sinkage))
        self._published_stamp = t
        self._sent_wall[round(t, 6)] = sent
        if len(self._sent_wall) > 500:   # unanswered states: forget the oldest
            for key in sorted(self._sent_wall)[:250]:
                del self._sent_wall[key]
        self._update_diagnostics(v, c)

    def _imu_covariances(self, cfg) -> tuple:
        """The imu's three covariance matrices (row-major 3x3) from the noise settings,
        computed again only when the plant's config changes (a live noise parameter)."""
        if self._imu_cov is None or self._imu_cov[0] is not cfg:
            self._imu_cov = (cfg, (_diag3(cfg.orientation_noise ** 2),
                                   _diag3(cfg.gyro_noise ** 2 + cfg.gyro_bias ** 2),
                                   _diag3(cfg.accel_noise ** 2 + cfg.accel_bias ** 2)))
        return self._imu_cov[1]

    def _update_diagnostics(self, v, contacts):
        p = self.plant
        last = self._torque_time
        if last is None:
            level, message = OK, 'holding: no wheel_torque_cmd yet'
        elif p.holding and p.time - last > v.command_timeout:
            level, message = WARN, (f'holding: wheel_torque_cmd stale '
                                    f'({p.time - last:.2f} s > {v.command_timeout} s)')
        elif p.holding:
            # the controller's own decision (idle, or its inputs not to be trusted): it says why
            level, message = OK, 'holding: brake requested by the controller'
        else:
            level, message = OK, 'running'
        level_before = self.diag.level
        self.diag.update(level, message, sim_time=p.time, holding=p.holding,
                         brake_requests=self.brake_requests,
                         held_since_wall=('' if self._hold_wall is None
                                          else f'{self._hold_wall:.6f}'),
                         lockstep_missed=self.missed_lockstep,
                         command_timing=self.command_timing(v),
                         wheels_in_contact=int(contacts.in_contact.sum()),
                         body_contacts=contacts.body_contacts, ground=p.config.ground,
                         soil=','.join(p.soils) or 'none',
                         friction=(p.config.friction if p.has_rigid_ground else 'soil law'))
        # Holding or releasing is reported at once, also when the level stays the same (OK
        # while driving and while holding on request): update() publishes at once only
        # on a change of level, and the 1 Hz status would say it up to a second late.
        if p.holding != self._reported_holding:
            self._reported_holding = p.holding
            if self.diag.level == level_before:
                self.diag.publish()

    def loop_figures(self) -> dict:
        """Control-loop timing for diagnostics and benchmarks: loop rate over the last 200
        periods (Hz, wall), latency from a state's publication to the arrival (rmw's received
        timestamp, system clock) of the wheel_torque_cmd stamped with it (ms, median and 99th
        percentile of the last 2000), the actuation delay (ms of sim time from a state's stamp
        to the physics step its answer was first applied at, the same percentiles), missed
        cycles (states published, or periods stepped, before the answer to the previous state
        arrived) since the first command, and overruns (times the real-time pacing fell
        more than a physics step behind and re-anchored) since the start, with the sim time
        they lost (s, not replayed); the system-clock time of the report (``wall_time``, s: the
        status is stamped with sim time)."""
        out = {'cycles': self.cycles, 'missed_cycles': self.missed_cycles,
               'overruns': self.overruns, 'overrun_time_s': round(self.overrun_time, 4),
               'wall_time': f'{time.time():.6f}'}
        w = self._rate_window
        if len(w) > 1 and w[-1] > w[0]:
            out['loop_rate_hz'] = round((len(w) - 1) / (w[-1] - w[0]), 2)
        for key, values in (('latency', self._latencies), ('actuation_delay', self._delays)):
            if values:
                x = sorted(values)
                out[f'{key}_p50_ms'] = round(1000 * x[len(x) // 2], 3)
                out[f'{key}_p99_ms'] = round(1000 * x[min(len(x) - 1, int(0.99 * len(x)))], 3)
        return out

    def destroy_node(self):
        self._stop.set()
        self.plant.close()
        return super().destroy_node()


def _diag3(var: float) -> list:
    return [float(var), 0.0, 0.0, 0.0, float(var), 0.0, 0.0, 0.0, float(var)]


def main(args=None):
    return run(PlantNode, args, loop=PlantNode.run_loop)


if __name__ == '__main__':
    raise SystemExit(main())
