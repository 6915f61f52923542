"""Go to a goal in the plant: plan, then follow the plan with the full stack (issue 20).

The planner (``rover_control.planning.planner.Planner``) plans on the course's surface
(``planning.course``) from the rover's first odometry pose to the goal through the sub-goals;
the follower (``planning.follower.PathFollower``) turns the latest odometry into ``cmd_vel``
every ``COMMAND_EVERY`` control periods (20 Hz of sim time); the plant and the five nodes run
lock-stepped in this process (``tools.inprocess.InProcessStack``: the nodes' own classes, no
DDS), as fast as the CPU allows (``run_goal``). These are the pure modules the
``path_planner`` and ``path_follower`` nodes wrap, with the nodes' defaults; the nodes
themselves run their timers on the steady clock, which a lock-stepped run cannot drive (their
ROS behaviour is test_path_nodes'). ``run_goal_nodes`` runs the nodes themselves as processes
in real time (``make demo``).

What is measured, from the plant's truth:

* arrival: the follower says 'arrived' (on odometry), then ``settle`` s with no command; the
  final error is the distance (m) from the reference point's true position (base_link's
  origin, or the articulated vehicle's front point, ``paths.reference_point``) to the goal;
* tracking: the largest distance (m) of the true reference point from the planned path;
* required friction: the torque optimiser's ``required_friction`` (the least friction any
  torque distribution needs at the pose the stack estimates), its peak of 0.2 s means: the
  stack's own prediction along the driven path;
* realised friction use: each wheel's |tangential force| / normal force from
  ``RoverPlant.contacts()`` (each control period's mean contact forces), the forces averaged
  over ``WINDOW`` periods (0.2 s: the contact's step-to-step noise is not a friction demand),
  over wheels carrying at least ``MIN_LOAD_SHARE`` of an even share of the weight (a wheel
  barely touching has a ratio of two small numbers); its peak and 99th percentile over the
  drive, from the first command to arrival, and the share of periods in which a loaded wheel
  slid (its use at the friction coefficient: the realised use cannot exceed it, so a peak
  at mu says the wheels slid, not that the prediction held).

    rover_goal --goal 3,1 --course 'flat:0.3,bspline:random_patch,flat:2'
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Callable, Optional

import numpy as np

from rover_control.model.description import DEFAULT_VEHICLE

MIN_LOAD_SHARE = 0.2          # of weight / wheel count: wheels below it are not counted
WINDOW = 20                   # control periods (0.2 s) the realised friction use is averaged over
ARRIVAL = 0.25                # m: a benchmark counts a run arrived within this of the goal
COMMAND_EVERY = 5             # control periods between commands (20 Hz at the plant's 100 Hz)
PATCH_COURSE = 'flat:0.3,bspline:random_patch,flat:2'


@dataclass
class GoalRun:
    """One run. Units: m, s; ``goal`` and ``waypoints`` (x, y) in the odom / world frame (the
    rover starts at the origin facing +x); ``planner`` and ``follower``: overrides of
    ``PlannerSettings`` and ``FollowerSettings`` (the planner's ``friction`` defaults to the
    plant's)."""

    name: str = 'goal'
    vehicle: str = DEFAULT_VEHICLE
    course: str = PATCH_COURSE
    friction: float = 0.8
    goal: tuple = (3.0, 1.0)
    waypoints: tuple = ()
    planner: dict = field(default_factory=dict)
    follower: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)     # {node: {parameter: value}} for the stack
    max_time: float = 150.0                        # sim s of driving before giving up
    stuck_time: float = 20.0                       # sim s without 2 cm of progress: stuck
    settle: float = 1.0                            # sim s after arrival
    seed: int = 0


def plan_for(run: GoalRun, start: tuple):
    """The ``PlanResult`` of ``run`` from ``start`` = (x, y, heading) of the reference point."""
    from rover_control.model.description import load_rover
    from rover_control.planning.course import course_surface
    from rover_control.planning.planner import Planner, PlannerSettings
    settings = PlannerSettings(**{'friction': run.friction, **run.planner}).validated()
    planner = Planner(load_rover(run.vehicle), course_surface(run.course), settings)
    return planner.plan(start, run.goal, list(run.waypoints))


def realised_friction_use(forces: np.ndarray, min_load: float, friction: float,
                          window: int = WINDOW) -> tuple:
    """(per control period, the largest friction use of a loaded wheel, of the forces'
    means over the last ``window`` periods; the share of periods in which some loaded wheel
    slid, its period's own use at least 0.98 ``friction``). ``forces``: rows (t, N_1..N_n,
    T_1..T_n, L_1..L_n) in N, N 0 off the ground; a wheel is loaded when its mean N is at
    least ``min_load`` N."""
    if len(forces) < window:
        return np.zeros(0), 0.0
    n = (forces.shape[1] - 1) // 3
    kernel = np.ones(window) / window
    mean = np.apply_along_axis(lambda c: np.convolve(c, kernel, mode='valid'), 0, forces[:, 1:])
    normal, tangential = mean[:, :n], np.hypot(mean[:, n:2 * n], mean[:, 2 * n:])
    loaded = normal >= min_load
    use = np.where(loaded, tangential / np.maximum(normal, 1e-9), 0.0).max(axis=1)
    raw_n = forces[:, 1:n + 1]
    raw = np.hypot(forces[:, n + 1:2 * n + 1], forces[:, 2 * n + 1:]) / np.maximum(raw_n, 1e-9)
    slid = ((raw >= 0.98 * friction) & (raw_n >= min_load)).any(axis=1)
    return use, float(np.mean(slid))


def _peak_of_means(samples: list, span: float = 0.2) -> Optional[float]:
    """Largest mean of (t, value) samples over ``span`` s (as many consecutive samples as
    their median spacing puts in it); None with too few samples."""
    samples = [(t, v) for t, v in samples if math.isfinite(v)]
    if len(samples) < 3:
        return None
    values = np.array([v for _, v in samples])
    dt = float(np.median(np.diff([t for t, _ in samples])))
    window = max(1, int(round(span / dt))) if dt > 0 else 1
    if len(values) < window:
        return None
    return round(float(np.max(np.convolve(values, np.ones(window) / window, mode='valid'))), 4)


def _polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance (m) of each of ``points`` (N, 2) from the polyline ``line`` (M, 2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.einsum('pmk,mk->pm', points[:, None, :] - a[None], ab) / np.maximum(
        np.einsum('mk,mk->m', ab, ab), 1e-12)
    t = np.clip(t, 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - nearest, axis=2), axis=1)


def run_goal(run: GoalRun, progress: Optional[Callable[[str], None]] = None) -> dict:
    """Plan and drive ``run``; the summary (module docstring). Keys: outcome ('arrived',
    'stuck', 'timeout', 'no plan', 'tipped over'), final_error_m, time_s (sim, first command
    to arrival), plan (its length, energy, peak friction use, candidates, planning time) or
    the planner's message, tracking_error_m, friction_use_peak / _p99, and the arrays
    planned_xy, driven_xy (reference point, truth) for figures."""
    from rover_control.model.description import load_rover
    from rover_control.model.spatial import euler_from_quaternion
    from rover_control.planning.follower import follow_geometry, FollowerSettings, PathFollower
    from rover_control.planning.paths import reference_point
    from rover_control.ros.node_common import stamp_seconds
    from rover_control.tools.inprocess import InProcessStack
    from rover_control.tools.ros_client import velocity_command
    from rover_control.tools.scenario import NODES
    from rover_sim.plant import GRAVITY

    model = load_rover(run.vehicle)
    offset, radius = follow_geometry(model)
    follower = PathFollower(FollowerSettings(**run.follower).validated(), radius)
    weight_share = model.total_mass * GRAVITY / len(model.wheels)
    overrides = {'plant': {'terrain': 'course', 'terrain_course': run.course,
                           'friction': run.friction, 'seed': run.seed, 'real_time_factor': 0.0,
                           'lockstep': True, 'lockstep_timeout': 2.0},
                 'torque_optimizer': {'friction': run.friction}}
    for node, values in run.params.items():
        overrides.setdefault(node, {}).update(values)
    for node in NODES:
        overrides.setdefault(node, {}).setdefault('vehicle', run.vehicle)

    state = dict(odom=None, truth=None, stamp=0.0, tilt=0.0, js_stamp=None, driving=False)
    driven, uses = [], []

    def pose_of(msg):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = float(euler_from_quaternion((q.x, q.y, q.z, q.w))[2])
        return (*reference_point(p.x, p.y, yaw, offset), yaw)

    def on_odom(msg):
        state['odom'] = (stamp_seconds(msg.header.stamp), pose_of(msg))

    def on_truth(msg):
        q = msg.pose.pose.orientation
        roll, pitch, _ = euler_from_quaternion((q.x, q.y, q.z, q.w))
        state.update(truth=pose_of(msg), tilt=max(abs(roll), abs(pitch)),
                     stamp=stamp_seconds(msg.header.stamp))

    def on_js(msg):      # commands are stamped with the state they answer
        state['js_stamp'] = msg.header.stamp

    required = []        # (sim s, the torque optimiser's required friction) while driving

    def on_required(msg):
        if state['driving']:
            required.append((state['stamp'], msg.data))

    summary = dict(name=run.name, vehicle=run.vehicle, course=run.course,
                   friction=run.friction, goal=list(run.goal),
                   waypoints=[list(w) for w in run.waypoints])
    stack = InProcessStack(nodes=NODES, overrides=overrides)
    try:
        stack.subscribe('odom', on_odom)
        stack.subscribe('ground_truth/odom', on_truth)
        stack.subscribe('joint_states', on_js)
        stack.subscribe('required_friction', on_required)
        for _ in range(200):
            if state['odom'] is not None and state['truth'] is not None:
                break
            stack.step()
        if state['odom'] is None:
            raise RuntimeError('no odometry from the stack')
        start = state['odom'][1]
        t0 = time.perf_counter()
        result = plan_for(run, start)
        summary['planning_time_s'] = round(time.perf_counter() - t0, 3)
        summary['candidates'] = result.tried
        summary['rejected'] = dict(result.rejected)
        if result.plan is None:
            summary.update(outcome='no plan', message=result.message)
            return summary
        plan = result.plan
        samples = plan.path.sample_steps(max(1, int(math.ceil(plan.length / 0.02))))
        planned = np.column_stack([samples.x, samples.y])
        follower.set_path(samples.x, samples.y)
        summary['plan'] = dict(length_m=round(plan.length, 4), energy_j=round(plan.energy, 3),
                               peak_friction_use=round(plan.peak_friction_use, 4),
                               heading_offsets=[round(o, 4) for o in plan.offsets])
        t_first = state['stamp']
        state['driving'] = True
        best, best_t, outcome, arrived_at = -math.inf, t_first, 'timeout', None
        wall0, last_print, periods = time.perf_counter(), -1.0, 0
        while True:
            stack.step()
            periods += 1
            t = state['stamp']
            if periods % COMMAND_EVERY == 0 and arrived_at is None:
                stamp, pose = state['odom']
                cmd = follower.step(t, *pose, stamp)
                stack.publish('cmd_vel', velocity_command(cmd.v, cmd.w,
                                                          stamp=state['js_stamp']))
                if cmd.state == 'arrived':
                    arrived_at = t
                    state['driving'] = False
            truth = state['truth']
            driven.append(truth[:2])
            if arrived_at is None:
                c = stack.plant.plant.contacts()
                uses.append(np.r_[t, np.where(c.in_contact, c.normal_force, 0.0),
                                  c.traction_force, c.lateral_force])
                if follower.progress > best + 0.02:
                    best, best_t = follower.progress, t
            if progress and t - last_print >= 1.0:
                last_print = t
                progress(f'{run.name}: sim {t:6.1f} s  progress {max(follower.progress, 0):5.2f}'
                         f' / {plan.length:.2f} m  '
                         f'({t / max(time.perf_counter() - wall0, 1e-6):.1f}x real time)')
            if arrived_at is not None:
                if t - arrived_at >= run.settle:
                    outcome = 'arrived'
                    break
                continue
            if t - best_t > run.stuck_time:
                outcome = 'stuck'
                break
            if t - t_first > run.max_time:
                break
            if state['tilt'] > math.radians(70):
                outcome = 'tipped over'
                break
    finally:
        stack.close()
    driven = np.array(driven)
    goal = np.asarray(run.goal[:2], dtype=float)
    forces = np.array(uses) if uses else np.zeros((0, 1 + 3 * len(model.wheels)))
    use, sliding = realised_friction_use(forces, MIN_LOAD_SHARE * weight_share, run.friction)
    summary.update(
        outcome=outcome,
        final_error_m=round(float(np.hypot(*(driven[-1] - goal))), 4),
        time_s=round(((arrived_at if arrived_at is not None else t) - t_first), 2),
        tracking_error_m=round(float(np.max(_polyline_distance(driven[::5], planned))), 4),
        friction_use_peak=round(float(np.max(use)), 4) if len(use) else None,
        friction_use_p99=round(float(np.percentile(use, 99)), 4) if len(use) else None,
        sliding_share=round(sliding, 4),
        required_friction_peak=_peak_of_means(required),
        planned_xy=planned, driven_xy=driven, contact_forces=forces)
    return summary


def run_goal_nodes(run: GoalRun, log_dir: Path, progress: Optional[Callable[[str], None]] = None,
                   deadline: float = 300.0) -> dict:
    """``run`` with the installed nodes as separate processes in real time, as ``ros2 run``
    starts them: the plant (real-time pacing), the five controller nodes, ``path_planner`` (its
    ``terrain_course`` the plant's course) and ``path_follower``; this process publishes the
    sub-goals on ``waypoints`` and the goal on ``goal_pose`` (re-sent until a plan comes), and
    records ``plan``, ``ground_truth/odom`` and the follower's diagnostics until it says
    'arrived' (then ``settle`` s more), at most ``deadline`` s of wall time. rclpy must be
    initialised and ROS_DOMAIN_ID set by the caller. The summary has the keys of
    ``run_goal``'s that the topics give (no realised friction use: the contact forces are not
    on a topic)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from rover_control.model.description import load_rover
    from rover_control.model.resources import node_config
    from rover_control.model.spatial import euler_from_quaternion
    from rover_control.nodes.path_planner_node import NO_ODOMETRY
    from rover_control.planning.follower import follow_geometry
    from rover_control.planning.paths import reference_point
    from rover_control.ros.node_common import stamp_seconds
    from rover_control.tools.launching import ProcessGroup
    from rover_control.tools.ros_client import RosClient
    from rover_control.tools.scenario import NODES, start_stack

    offset, _ = follow_geometry(load_rover(run.vehicle))
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    client = RosClient(f'goal_run_{run.name}')
    group = ProcessGroup(Path(log_dir), os.environ)
    plans, states, driven = [], [], []
    summary = dict(name=run.name, vehicle=run.vehicle, course=run.course,
                   friction=run.friction, goal=list(run.goal),
                   waypoints=[list(w) for w in run.waypoints], transport='processes')

    def on_truth(msg):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = float(euler_from_quaternion((q.x, q.y, q.z, q.w))[2])
        driven.append((stamp_seconds(msg.header.stamp),
                       *reference_point(p.x, p.y, yaw, offset)))

    def on_diag(msg):
        for st in msg.status:
            if st.name == 'path_follower':
                values = {kv.key: kv.value for kv in st.values}
                states.append(values.get('state', ''))
            elif st.name == 'path_planner' and st.level == DiagnosticStatus.ERROR:
                summary['planner_error'] = st.message
    try:
        node = client.node
        node.create_subscription(Odometry, 'ground_truth/odom', on_truth, 100)
        node.create_subscription(DiagnosticArray, 'diagnostics', on_diag, 100)
        node.create_subscription(PathMsg, 'plan', plans.append, latched)
        odom = client.record('odom', Odometry, keep=10)
        goal_pub = client.publisher('goal_pose', PoseStamped)
        way_pub = node.create_publisher(PathMsg, 'waypoints', 10)
        plant = {'terrain': 'course', 'terrain_course': run.course, 'friction': run.friction,
                 'seed': run.seed, 'real_time_factor': 1.0, 'lockstep': False}
        overrides = {'plant': plant, 'torque_optimizer': {'friction': run.friction}}
        for name, values in run.params.items():
            overrides.setdefault(name, {}).update(values)
        for name in NODES:
            overrides.setdefault(name, {}).setdefault('vehicle', run.vehicle)
        start_stack(group, overrides)
        group.start_node('path_planner', params_files=[node_config('path_planner')],
                         params={'vehicle': run.vehicle, 'terrain_course': run.course,
                                 'friction': run.friction, **run.planner})
        group.start_node('path_follower', params_files=[node_config('path_follower')],
                         params={'vehicle': run.vehicle, **run.follower})
        if not client.wait_for(lambda: driven, 90.0):
            raise RuntimeError('no ground truth from the plant:\n' + group.logs())
        for name in ('path_planner', 'path_follower', 'kinematics'):
            if not client.wait_for_node(name, 60.0):
                raise RuntimeError(f'{name} did not come up:\n' + group.logs())
        if not client.wait_for(lambda: len(odom) > 0, 60.0):
            raise RuntimeError('no odometry from the kinematics node:\n' + group.logs())
        client.spin_for(1.0)     # the planner's odometry subscription has usually matched too
        summary.pop('planner_error', None)
        if progress:
            progress(f'{run.name}: nodes up; sending the goal')

        def goal_msg():
            msg = PoseStamped()
            msg.header.frame_id = 'odom'
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.pose.position.x, msg.pose.position.y = (float(v) for v in run.goal[:2])
            msg.pose.orientation.w = 1.0
            return msg
        way = PathMsg()
        way.header.frame_id = 'odom'
        for x, y in run.waypoints:
            pose = PoseStamped()
            pose.header.frame_id = 'odom'
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            pose.pose.orientation.w = 1.0
            way.poses.append(pose)
        t0 = time.monotonic()
        while not plans and 'planner_error' not in summary:
            if time.monotonic() - t0 > 60.0:
                raise RuntimeError('no plan in 60 s:\n' + group.logs())
            way_pub.publish(way)
            client.spin_for(0.2)
            goal_pub.publish(goal_msg())
            client.spin_for(2.0)
            if summary.get('planner_error') == f'no plan: {NO_ODOMETRY}':
                summary.pop('planner_error')   # its odometry had not arrived yet: send again
        if not plans:
            summary.update(outcome='no plan', message=summary['planner_error'])
            return summary
        first = driven[-1][0]
        arrived_at, last_print, outcome = None, 0.0, 'timeout'
        while time.monotonic() - t0 < deadline:
            client.spin_for(0.1)
            now = driven[-1][0]
            if arrived_at is None and states and states[-1] == 'arrived':
                arrived_at = now
            if arrived_at is not None and now - arrived_at >= run.settle:
                outcome = 'arrived'
                break
            if progress and now - last_print >= 2.0:
                last_print = now
                progress(f'{run.name}: sim {now:6.1f} s  at ({driven[-1][1]:.2f}, '
                         f'{driven[-1][2]:.2f}) m, follower {states[-1] if states else "-"}')
    finally:
        group.stop_all()
        client.close()
    plan = plans[-1]
    planned = np.array([(p.pose.position.x, p.pose.position.y) for p in plan.poses])
    xy = np.array([d[1:] for d in driven if d[0] >= first])
    goal = np.asarray(run.goal[:2], dtype=float)
    summary.update(outcome=outcome, final_error_m=round(float(np.hypot(*(xy[-1] - goal))), 4),
                   time_s=round((arrived_at if arrived_at is not None else driven[-1][0])
                                - first, 2),
                   tracking_error_m=round(float(np.max(_polyline_distance(xy[::5], planned))),
                                          4),
                   plan={'length_m': round(float(np.sum(np.hypot(*np.diff(planned, axis=0).T))),
                                           4)},
                   planned_xy=planned, driven_xy=xy)
    return summary


def report_nodes(run: GoalRun, out: Path) -> int:
    """``run_goal_nodes`` in a private ROS domain, printed and saved: ``<out>/goal.png`` (the
    planned and driven paths over the height map) and ``<out>/goal_summary.json``. 0 when the
    rover arrived within ``ARRIVAL`` of the goal."""
    from rover_control.tools.launching import private_ros
    try:
        with private_ros() as claim:
            print(f'{run.name}: goal {run.goal} on {run.course} (ROS_DOMAIN_ID='
                  f'{claim.domain_id}): the five nodes, path_planner and path_follower in real '
                  'time', flush=True)
            summary = run_goal_nodes(run, out / f'{run.name}_logs', progress=_line)
    except KeyboardInterrupt:
        print('\ninterrupted: every node this run started has been stopped')
        return 130
    print()
    out.mkdir(parents=True, exist_ok=True)
    figure = out / f'{run.name}.png'
    if 'driven_xy' in summary:
        plot_runs(figure, run.course, [summary], title=f'{run.name}: planned (dashed) and '
                  f'driven (solid) path, {run.vehicle}')
    (out / f'{run.name}_summary.json').write_text(json.dumps(public(summary), indent=1,
                                                             default=float))
    print(f'{run.name}: {summary["outcome"]}, {summary.get("final_error_m", math.nan):.3f} m '
          f'from the goal after {summary.get("time_s", math.nan):.1f} s, plan '
          f'{summary.get("plan", {}).get("length_m", math.nan):.2f} m, tracked within '
          f'{summary.get("tracking_error_m", math.nan):.3f} m: {figure}')
    ok = summary['outcome'] == 'arrived' and summary['final_error_m'] <= ARRIVAL
    return 0 if ok else 1


def _line(text: str):
    print('\r' + text.ljust(90), end='', flush=True)


def plot_runs(path: Path, course: str, runs: list, title: str = '') -> None:
    """PNG of the course's height map with each run's planned (dashed) and driven (solid)
    path, start, sub-goals and goal. ``runs``: summaries of ``run_goal`` on ``course``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from rover_control.planning.course import course_surface
    surface = course_surface(course)
    x0, x1, y0, y1 = surface.bounds
    xs = [0.0, *[x for r in runs for x in np.asarray(r.get('driven_xy', np.zeros((0, 2))))[:, 0]],
          *[r['goal'][0] for r in runs]]
    xa, xb = max(x0, min(xs) - 0.5), min(x1, max(xs) + 0.5)
    gx, gy = np.meshgrid(np.linspace(xa, xb, 300), np.linspace(y0, y1, 200))
    z = 1000 * surface.derivatives(gx, gy)[0]
    fig, ax = plt.subplots(figsize=(8.5, 5.2))
    lim = max(float(np.max(np.abs(z))), 1.0)
    im = ax.imshow(z, origin='lower', extent=(xa, xb, y0, y1), cmap='BrBG_r', vmin=-lim,
                   vmax=lim, interpolation='bilinear')
    fig.colorbar(im, ax=ax, label='terrain height (mm)')
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for k, r in enumerate(runs):
        c = colors[k % len(colors)]
        label = r['name']
        if 'driven_xy' in r:
            d = np.asarray(r['driven_xy'])
            ax.plot(d[:, 0], d[:, 1], '-', color=c, lw=3.0, alpha=0.8,
                    label=f'{label}: driven ({r["outcome"]}, {r["final_error_m"]:.3f} m off)')
        if 'planned_xy' in r:
            p = np.asarray(r['planned_xy'])
            ax.plot(p[:, 0], p[:, 1], '--', color='k', lw=1.2, label=f'{label}: planned')
        for w in r.get('waypoints', ()):
            ax.plot(*w, 'o', color=c, mfc='none', ms=8)
        ax.plot(*r['goal'][:2], '*', color=c, ms=14, mec='k')
    ax.plot(0.0, 0.0, 'ks', ms=7, label='start')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_aspect('equal')
    ax.set_xlim(xa, xb)
    ax.set_ylim(y0, y1)
    ax.legend(loc='lower right', fontsize=8)
    ax.set_title(title or f'planned and driven paths on {course}')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def public(summary: dict) -> dict:
    """The summary without its arrays (for JSON and tables)."""
    return {k: v for k, v in summary.items() if not isinstance(v, np.ndarray)}


def _pair(text: str) -> tuple:
    x, y = (float(v) for v in text.split(','))
    return x, y


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='rover_goal', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--vehicle', default=DEFAULT_VEHICLE)
    p.add_argument('--course', default=PATCH_COURSE, help='plant course string (flat pieces and '
                   'at most one bspline:NAME patch)')
    p.add_argument('--friction', type=float, default=0.8)
    p.add_argument('--goal', type=_pair, default=(3.0, 1.0), help='x,y (m)')
    p.add_argument('--waypoint', type=_pair, action='append', default=[],
                   help='x,y (m) of a sub-goal, in order (repeat)')
    p.add_argument('--objective', default='risk', help='distance | energy | risk')
    p.add_argument('--speed', type=float, default=None, help="follower's speed (m/s)")
    p.add_argument('--goal-tolerance', type=float, default=None,
                   help="follower's goal_tolerance (m): it stops this close on odometry")
    p.add_argument('--out', default='runs/goal', help='output directory (summary.json, PNG)')
    a = p.parse_args(argv)
    run = GoalRun(vehicle=a.vehicle, course=a.course, friction=a.friction, goal=a.goal,
                  waypoints=tuple(a.waypoint), planner={'objective': a.objective},
                  follower={k: v for k, v in (('speed', a.speed),
                                              ('goal_tolerance', a.goal_tolerance))
                            if v is not None})
    summary = run_goal(run, progress=lambda s: print(s, flush=True))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    plot_runs(out / 'goal.png', run.course, [summary])
    (out / 'summary.json').write_text(json.dumps(public(summary), indent=1))
    print(json.dumps({k: v for k, v in public(summary).items() if k != 'rejected'}))
    print(f'figure: {out / "goal.png"}')
    return 0 if summary['outcome'] == 'arrived' else 1


if __name__ == '__main__':
    sys.exit(main())
