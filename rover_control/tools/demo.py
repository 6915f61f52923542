"""``make demo``: the whole stack over the seed-002 course, twice, and what each mode bought.

Starts the five nodes as separate processes exactly as ``ros2 run rover_control <exe>
--ros-args --params-file config/nodes/<exe>.yaml`` does (no launch system), drives them with
``cmd_vel``, and runs the course twice: the baseline every rover stack uses (``speed_pi``:
a speed PI per wheel) and slip control with the torque optimiser's feedforward (``lq`` + ff).
Prints a progress line, then a summary table; writes for each run a CSV and a PNG figure, and
a summary.json, under ``runs/demo/``. Then it sends the rover to a goal across a B-spline
terrain (``tools.goal_run.report_nodes``: the five nodes, ``path_planner`` and ``path_follower``
as processes in real time, the goal on ``goal_pose``) and draws the planned and the driven
path over the terrain's height map (``runs/demo/goal.png``). Ctrl-C stops everything it
started.

The course (seed 002's obstacles in one run): a level approach, the 32 x 73 mm ditch, the
100 mm curb, a 25 degree slope, at friction 0.8 (where both modes can cross; `rover_bench
climb` and `rover_bench traction` find the lowest frictions).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

DEMO_COURSE = ('flat:0.6,ditch:0.032:0.073,flat:0.6,step:0.1,flat:0.6,slope:25:1.2,'
               'flat:0.4')


def _args(argv):
    p = argparse.ArgumentParser(prog='rover_demo', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--course', default=DEMO_COURSE, help='terrain course string')
    p.add_argument('--friction', type=float, default=0.8, help='wheel-ground friction')
    p.add_argument('--speed', type=float, default=0.1, help='commanded speed, m/s')
    p.add_argument('--out', default='runs/demo', help='output directory')
    p.add_argument('--real-time', action='store_true',
                   help='pace at wall-clock speed (default: lock-step, as fast as possible)')
    p.add_argument('--no-goal', action='store_true', help='skip the go-to-goal run')
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = _args(argv)
    from rover_control.tools.scenario import run_and_report, Scenario
    common = dict(course=args.course, friction=args.friction, speed=args.speed,
                  real_time=args.real_time)
    runs = [Scenario(name='speed_pi', mode='speed_pi', feedforward=False, **common),
            Scenario(name='lq_ff', mode='lq', feedforward=True, **common)]
    rc = run_and_report(runs, Path(args.out))
    if rc or args.no_goal:
        return rc
    from rover_control.tools.goal_run import GoalRun, report_nodes
    # across the shipped random B-spline patch, 3 m ahead and 1 m to the side (GoalRun's default)
    return report_nodes(GoalRun(name='goal'), Path(args.out))


if __name__ == '__main__':
    sys.exit(main())
