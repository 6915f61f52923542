"""The path_planner and path_follower nodes over ROS, launch-free (issue 20): each node started as
a process, fed odometry, goals and plans from this process (wall time), its outputs recorded.

Every wait is for an event, with a generous deadline: the nodes' subscriptions may match this
process's publishers late on a loaded machine, so the inputs are re-sent until the answer
comes.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry, Path
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
DEADLINE = 60.0      # s of wall time for any one event


def status(diag, name):
    """(latest DiagnosticStatus of node ``name`` or None, its values as a dict)."""
    for msg in reversed(diag.messages):
        for s in msg.status:
            if s.name == name:
                return s, {kv.key: kv.value for kv in s.values}
    return None, {}


def odom_msg(ros, x=0.0, y=0.0, yaw=0.0):
    msg = Odometry()
    msg.header.stamp = ros.node.get_clock().now().to_msg()
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return msg


def goal_msg(ros, x, y):
    msg = PoseStamped()
    msg.header.stamp = ros.node.get_clock().now().to_msg()
    msg.header.frame_id = 'odom'
    msg.pose.position.x, msg.pose.position.y = x, y
    msg.pose.orientation.w = 1.0
    return msg


def feed_until(ros, predicate, send, period=0.05, goal_every=None, send_goal=None,
               timeout=DEADLINE):
    """Call ``send()`` every ``period`` s (and ``send_goal()`` every ``goal_every`` s) while
    spinning, until ``predicate()`` holds; False after ``timeout`` s of wall time."""
    deadline = time.monotonic() + timeout
    next_goal = time.monotonic() + (goal_every or 0.0)
    while not predicate():
        if time.monotonic() > deadline:
            return False
        if send is not None:
            send()
        if send_goal is not None and time.monotonic() >= next_goal:
            send_goal()
            next_goal = time.monotonic() + goal_every
        ros.spin_for(period)
    return True


def start_planner(processes, params_dir, **params):
    params.setdefault('use_sim_time', False)
    return processes.start_node('path_planner', params_files=[params_dir / 'path_planner.yaml'],
                                params=params)


def test_planner_plans_to_the_goal_on_flat_ground(processes, ros, params_dir):
    """No odometry yet: a goal gets a diagnostic and no plan. With fresh odometry at the origin
    a goal 3 m ahead and 1 m to the left gets a latched plan in the odom frame from the start to
    the goal, its headings along the path, and diagnostics with the candidates and the chosen
    path's figures."""
    start_planner(processes, params_dir)
    plans = []
    ros.node.create_subscription(Path, 'plan', plans.append, LATCHED)
    diag = ros.record('diagnostics', DiagnosticArray)
    odom = ros.publisher('odom', Odometry)
    goal = ros.publisher('goal_pose', PoseStamped)
    assert ros.wait_for_node('path_planner', 30.0), processes.logs()

    def no_odometry():
        s, _ = status(diag, 'path_planner')
        return s is not None and 'no plan: no odometry yet' in s.message
    assert feed_until(ros, no_odometry, None, goal_every=0.5,
                      send_goal=lambda: goal.publish(goal_msg(ros, 3.0, 1.0))), processes.logs()
    assert not plans

    assert feed_until(ros, lambda: bool(plans), lambda: odom.publish(odom_msg(ros)),
                      goal_every=2.0, send_goal=lambda: goal.publish(goal_msg(ros, 3.0, 1.0))
                      ), processes.logs()
    path = plans[-1]
    assert path.header.frame_id == 'odom'
    assert len(path.poses) >= 10
    first, last = path.poses[0].pose.position, path.poses[-1].pose.position
    assert math.hypot(first.x, first.y) < 1e-6
    assert math.hypot(last.x - 3.0, last.y - 1.0) < 1e-6
    q = path.poses[0].pose.orientation
    assert abs(2.0 * math.atan2(q.z, q.w)) < 1e-6          # starts along the odometry heading
    steps = [math.hypot(b.pose.position.x - a.pose.position.x,
                        b.pose.position.y - a.pose.position.y)
             for a, b in zip(path.poses, path.poses[1:])]
    assert max(steps) <= 0.05 + 1e-9
    assert feed_until(ros, lambda: 'plan_length_m' in status(diag, 'path_planner')[1], None)
    s, values = status(diag, 'path_planner')
    assert s.message.startswith('plan to (3.00, 1.00)'), s.message
    assert int(values['candidates_tried']) >= 1
    assert int(values['candidates_feasible']) >= 1
    assert abs(float(values['plan_length_m']) - sum(steps)) < 0.01
    assert float(values['plan_peak_friction_use']) <= float(values['friction_use_limit'])
    assert float(values['planning_time_ms']) > 0.0


def test_planner_without_a_feasible_path_says_why_and_publishes_none(
        processes, ros, params_dir):
    """Friction 0.05 against a rolling resistance of 0.1: every wheel needs more traction than
    the ground gives, on flat ground too; the goal gets an ERROR naming the friction
    rejections, and no plan."""
    start_planner(processes, params_dir, friction=0.05, rolling_resistance=0.1)
    plans = []
    ros.node.create_subscription(Path, 'plan', plans.append, LATCHED)
    diag = ros.record('diagnostics', DiagnosticArray)
    odom = ros.publisher('odom', Odometry)
    goal = ros.publisher('goal_pose', PoseStamped)
    assert ros.wait_for_node('path_planner', 30.0), processes.logs()

    def refused():
        s, _ = status(diag, 'path_planner')
        return s is not None and 'no feasible path' in s.message
    assert feed_until(ros, refused, lambda: odom.publish(odom_msg(ros)), goal_every=2.0,
                      send_goal=lambda: goal.publish(goal_msg(ros, 3.0, 1.0))), processes.logs()
    s, values = status(diag, 'path_planner')
    level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
    assert level == 2, s.message                                # ERROR
    assert 'friction' in s.message
    assert int(values['rejected_candidates.friction']) == int(values['candidates_tried']) >= 1
    assert 'plan_length_m' not in values
    assert not plans
    assert 'no feasible path' in processes.logs()


def test_follower_drives_a_straight_plan_and_stops_when_odometry_goes_stale(processes, ros,
                                                                            params_dir):
    """A straight 3 m plan along x and odometry at its start: a forward cmd_vel (TwistStamped)
    with no turn; once odometry stops, zero twists and the state 'stale'."""
    processes.start_node('path_follower', params_files=[params_dir / 'path_follower.yaml'],
                         params={'use_sim_time': False, 'odom_timeout': 0.5})
    cmd = ros.record('cmd_vel', TwistStamped)
    diag = ros.record('diagnostics', DiagnosticArray)
    odom = ros.publisher('odom', Odometry)
    plan_pub = ros.node.create_publisher(Path, 'plan', LATCHED)
    assert ros.wait_for_node('path_follower', 30.0), processes.logs()
    plan = Path()
    plan.header.frame_id = 'odom'
    for k in range(31):
        pose = PoseStamped()
        pose.header.frame_id = 'odom'
        pose.pose.position.x = 0.1 * k
        pose.pose.orientation.w = 1.0
        plan.poses.append(pose)
    plan_pub.publish(plan)     # latched: the follower gets it whenever it matches

    def forward():
        return any(m.twist.linear.x > 0.05 for m in cmd.messages)
    assert feed_until(ros, forward, lambda: odom.publish(odom_msg(ros))), processes.logs()
    moving = next(m for m in cmd.messages if m.twist.linear.x > 0.05)
    assert abs(moving.twist.angular.z) < 1e-6
    assert moving.twist.linear.x <= 0.1 + 1e-9                 # the set speed

    n = len(cmd)

    def stopped():
        return any(m.twist.linear.x == 0.0 and m.twist.angular.z == 0.0
                   for m in cmd.messages[n:])
    assert feed_until(ros, stopped, None), processes.logs()    # no more odometry
    assert feed_until(ros, lambda: status(diag, 'path_follower')[1].get('state') == 'stale',
                      None), processes.logs()
    assert 'odometry' in status(diag, 'path_follower')[0].message
