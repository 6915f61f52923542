"""The ``path_planner`` node: a terrain-aware path from the odometry pose to a goal (seed 001).

A thin wrapper of ``rover_control.planning.planner`` (``Planner``: candidates, the steering and
friction checks, the ranking; see its module docstring for the method).

Inputs:

* ``odom`` (nav_msgs/Odometry): the start. Its age is measured from its arrival on the steady
  clock: odometry that has not arrived for ``odom_timeout`` s is stale, and a goal then gets a
  diagnostic (ERROR) and no plan.
* ``goal_pose`` (geometry_msgs/PoseStamped, the topic RViz's goal tool publishes): each goal
  starts one planning. Its heading is used only with ``use_goal_heading`` (else the path ends
  along its last chord). A goal in another frame than the odometry's is refused (this node
  does no tf lookup); an empty frame_id counts as the odometry's frame.
* ``waypoints`` (nav_msgs/Path): the sub-goals of the following goals, in order, headings
  ignored; they stay until the next ``waypoints`` (an empty Path clears them).

Output: ``plan`` (nav_msgs/Path, frame: the odometry's ``header.frame_id``, ``odom`` if empty),
latched (transient local, reliable, depth 1: a follower started later still gets it); poses
every ``plan_spacing`` m along the chosen path with its headings (z = 0: the path is planar,
the reference point projected on the horizontal plane). The path is the vehicle's reference
point's: base_link's origin, or for the articulated vehicle its front point (the steering
joint's origin, ``RoverModel.joint_frames({})``, ahead of base_link: the start is the odometry
pose moved by that offset, its heading the odometry yaw, the steering angle at the start taken
as the steady one of the start curvature since this node does not read joint_states).
``diagnostics``: candidates tried, feasible, rejected by reason, the chosen path's peak
friction use, energy and length, the planning time; no feasible path: ERROR with the planner's
message (and a log line) and no plan, never a plan that breaks a limit.

The terrain: ``terrain_course``, a plant course string (``rover_sim.terrain``), placed as the
plant places it (``rover_control.planning.course``: the rover starts at the world origin, which
is where odometry starts: odom is taken as the world frame, so odometry drift shifts the
terrain under the plan). Only courses of ``flat`` pieces and at most one ``bspline:NAME`` patch
can be planned on; any other feature is refused at start-up.

Threading: planning takes up to a few seconds, so it runs in one worker thread; the node keeps
answering (odometry, parameters, diagnostics) meanwhile. A goal arriving while a plan is being
computed replaces any goal still waiting; the newest waiting goal is planned next. The worker
touches no ROS entity: its result is published from a steady 20 Hz timer in the executor's
thread.

Parameters: the planner's settings (``PlannerSettings``: objective, friction, margins, the
heading grid...) are live: a change takes effect at the next goal (the planner is rebuilt).
``vehicle`` and ``terrain_course`` are read-only.
"""

from __future__ import annotations

import math
import threading
import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from rover_control.model.description import DEFAULT_VEHICLE, load_rover
from rover_control.model.settings import from_values, params_of
from rover_control.model.spatial import euler_from_quaternion
from rover_control.planning.course import course_surface
from rover_control.planning.paths import reference_offset, reference_point
from rover_control.planning.placement import PlacementError
from rover_control.planning.planner import Planner, PlannerError, PlannerSettings
from rover_control.ros.node_common import Diagnostics, ERROR, OK, Param, ParamSet, run

NO_ODOMETRY = 'no odometry yet'   # why a goal got no plan before any odom arrived
PARAMS = [
    Param('vehicle', DEFAULT_VEHICLE, 'vehicle description: a file name in config/vehicles/ '
          '(without .yaml) or a path to one', read_only=True),
    Param('terrain_course', 'flat:30', 'the ground planned on: a plant course string '
          '(rover_sim.terrain) of flat pieces and at most one bspline:NAME patch; set it to '
          "the plant's course", read_only=True),
] + params_of(PlannerSettings) + [
    Param('use_goal_heading', False, "end the path at the goal pose's heading (else along "
          'its last chord)'),
    Param('plan_spacing', 0.05, 'spacing of the poses of the published plan', 'm', 0.005, 1.0),
    Param('odom_timeout', 1.0, 'odometry that has not arrived for this long is stale: a goal '
          'then gets no plan', 's', 0.01, 60.0),
]


def settings_from(v) -> PlannerSettings:
    """PlannerSettings from a parameter snapshot."""
    return from_values(PlannerSettings, v)


def yaw_of_quaternion(q) -> float:
    """Yaw (rad) of a geometry_msgs Quaternion."""
    return float(euler_from_quaternion((q.x, q.y, q.z, q.w))[2])


def path_msg(plan, spacing: float, stamp, frame_id: str) -> Path:
    """nav_msgs/Path of a ``planner.Plan``: poses every ``spacing`` m (at most; both ends),
    orientation the path's heading about z, z = 0."""
    length = plan.path.length
    steps = max(1, int(math.ceil(length / spacing)))
    samples = plan.path.sample_steps(steps)
    msg = Path()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    for x, y, h in zip(samples.x, samples.y, samples.heading):
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.z = math.sin(float(h) / 2.0)
        pose.pose.orientation.w = math.cos(float(h) / 2.0)
        msg.poses.append(pose)
    return msg


class PathPlannerNode(Node):
    """Thin ROS wrapper of ``Planner`` (module docstring)."""

    def __init__(self):
        super().__init__('path_planner')
        self.params = ParamSet(self, PARAMS, validate=self._validate)
        v = self.params.values
        self.model = load_rover(v.vehicle)
        self.surface = course_surface(v.terrain_course)
        self.offset = reference_offset(self.model)
        try:
            self._planner = Planner(self.model, self.surface, settings_from(v))
        except (PlannerError, PlacementError) as exc:
            raise ValueError(f'path_planner: {exc}') from None
        self._planner_version = self.params.version
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.pub_plan = self.create_publisher(Path, 'plan', latched)
        self.diag = Diagnostics(self)
        self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, 10)
        self.create_subscription(Path, 'waypoints', self._on_waypoints, 10)

        self._odom = None             # (steady arrival s, x, y, yaw, frame_id)
        self._waypoints = []          # [(x, y)] in the odometry frame
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._job = None              # the goal waiting to be planned
        self._done = None             # (job, PlanResult or error text) to publish
        self._busy = False
        self._closing = False
        self._plans = 0
        self._goals = 0
        self._worker = threading.Thread(target=self._work, name='path_planner_worker',
                                        daemon=True)
        self._worker.start()
        self.create_timer(0.05, self._publish_done, clock=self._steady)
        self.diag.update(OK, 'waiting for a goal', vehicle=self.model.name,
                         terrain_course=v.terrain_course, plans=0, goals=0)
        self.get_logger().info(
            f'path_planner: {self.model.name} on {v.terrain_course!r}, objective '
            f'{v.objective}, friction {v.friction:g} (margin {v.margin:g}); planning in a '
            'worker thread')

    @staticmethod
    def _validate(v):
        try:
            settings_from(v).validated()
        except PlannerError as exc:
            return str(exc)
        return None

    def _now(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    # -- inputs ---------------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry):
        p = msg.pose.pose.position
        yaw = yaw_of_quaternion(msg.pose.pose.orientation)
        if not all(math.isfinite(c) for c in (p.x, p.y, yaw)):
            self.diag.reject('odom', 'non-finite pose')
            return
        self._odom = (self._now(), p.x, p.y, yaw, msg.header.frame_id or 'odom')

    def _frame_ok(self, kind: str, frame_id: str) -> bool:
        odom_frame = self._odom[4] if self._odom is not None else 'odom'
        if frame_id and frame_id != odom_frame:
            self.diag.reject(kind, f'frame {frame_id!r} is not the odometry frame '
                             f'{odom_frame!r} (no tf lookup here)')
            return False
        return True

    def _on_waypoints(self, msg: Path):
        if not self._frame_ok('waypoints', msg.header.frame_id):
            return
        points = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        if not all(math.isfinite(c) for pt in points for c in pt):
            self.diag.reject('waypoints', 'non-finite point')
            return
        self._waypoints = points
        self.get_logger().info(f'{len(points)} sub-goals for the next goals')

    def _on_goal(self, msg: PoseStamped):
        self._goals += 1
        v = self.params.values
        goal = msg.pose.position
        if not (math.isfinite(goal.x) and math.isfinite(goal.y)):
            self.diag.reject('goal_pose', 'non-finite position')
            return
        if not self._frame_ok('goal_pose', msg.header.frame_id):
            self.diag.update(ERROR, f'no plan: goal in frame {msg.header.frame_id!r}, not the '
                             'odometry frame')
            return
        if self._odom is None or self._now() - self._odom[0] > v.odom_timeout:
            why = (NO_ODOMETRY if self._odom is None else
                   f'odometry stale ({self._now() - self._odom[0]:.2f} s old, timeout '
                   f'{v.odom_timeout:g} s)')
            self.get_logger().error(f'goal ({goal.x:.2f}, {goal.y:.2f}): no plan: {why}')
            self.diag.update(ERROR, f'no plan: {why}', goals=self._goals)
            return
        _, x, y, yaw, frame = self._odom
        sx, sy = reference_point(x, y, yaw, self.offset)
        target = (goal.x, goal.y)
        if v.use_goal_heading:
            target += (yaw_of_quaternion(msg.pose.orientation),)
        job = dict(start=(sx, sy, yaw), goal=target, waypoints=list(self._waypoints),
                   frame=frame, settings=settings_from(v), version=self.params.version,
                   spacing=v.plan_spacing)
        with self._lock:
            replaced = self._job is not None
            self._job = job
            self._wake.notify()
        self.diag.update(OK, f'planning to ({goal.x:.2f}, {goal.y:.2f})'
                         + (' (a waiting goal was replaced)' if replaced else ''),
                         goals=self._goals)

    # -- the worker (no ROS calls) -------------------------------------------------------------
    def _work(self):
        while True:
            with self._lock:
                while self._job is None and not self._closing:
                    self._wake.wait()
                if self._closing:
                    return
                job, self._job = self._job, None
                self._busy = True
            t0 = time.perf_counter()
            try:
                if job['version'] != self._planner_version:
                    self._planner = Planner(self.model, self.surface, job['settings'])
                    self._planner_version = job['version']
                result = self._planner.plan(job['start'], job['goal'], job['waypoints'])
            except (PlannerError, PlacementError, ValueError) as exc:
                result = f'planning failed: {exc}'
            job['wall_time'] = time.perf_counter() - t0
            with self._lock:
                self._done = (job, result)
                self._busy = False

    def _publish_done(self):
        with self._lock:
            done, self._done = self._done, None
        if done is None:
            return
        job, res = done
        goal = job['goal']
        where = f'({goal[0]:.2f}, {goal[1]:.2f})'
        if isinstance(res, str):
            self.get_logger().error(f'goal {where}: no plan: {res}')
            self.diag.update(ERROR, f'no plan: {res}', planning_time_ms=1e3 * job['wall_time'])
            return
        rejected = {f'rejected_candidates.{k}': n for k, n in sorted(res.rejected.items())}
        common = dict(candidates_tried=res.tried, candidates_feasible=res.count('feasible'),
                      candidates_rejected=res.count('rejected'),
                      candidates_unrefined=res.count('unrefined'), objective=res.objective,
                      closure=res.closure, friction_use_limit=res.limit,
                      planning_time_ms=1e3 * res.times.get('total', job['wall_time']),
                      sub_goals=len(job['waypoints']), **rejected)
        if res.plan is None:
            self.get_logger().error(f'goal {where}: no feasible path: {res.message}')
            self.diag.values = {k: val for k, val in self.diag.values.items()
                                if not k.startswith('plan_')}
            self.diag.update(ERROR, f'no feasible path to {where}: {res.message}', **common)
            return
        plan = res.plan
        self.pub_plan.publish(path_msg(plan, job['spacing'], self.get_clock().now().to_msg(),
                                       job['frame']))
        self._plans += 1
        self.diag.update(OK, f'plan to {where}: {plan.length:.2f} m, peak friction use '
                         f'{plan.peak_friction_use:.3f} (limit {res.limit:.3f})', **common,
                         plan_length_m=plan.length, plan_energy_j=plan.energy,
                         plan_peak_friction_use=plan.peak_friction_use,
                         plan_heading_offsets=', '.join(f'{o:.3f}' for o in plan.offsets),
                         plans=self._plans)
        self.get_logger().info(
            f'plan to {where}: {plan.length:.2f} m, peak friction use '
            f'{plan.peak_friction_use:.3f}, energy {plan.energy:.1f} J, {res.tried} candidates '
            f'({res.count("rejected")} rejected), {1e3 * res.times.get("total", 0.0):.0f} ms')

    def destroy_node(self):
        with self._lock:
            self._closing = True
            self._wake.notify()
        self._worker.join(timeout=10.0)
        return super().destroy_node()


def main(args=None):
    return run(PathPlannerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
