"""Idle runs of the in-process stack (``rover_control.tools.inprocess``: the five node classes and
the plant, lock-stepped), for ``test_idle.py``. Run as a script, it prints one JSON line per case:

    python test/idle_run.py lq:flat speed_pi:slope ...

Per case, with the traction controller in MODE on GROUND (``flat``: level ground; ``slope``: the
rover spawned on a 15 degree incline, facing up it):

1. no command ever: ``IDLE`` s of sim time from the first state the plant publishes;
2. then ``DRIVE`` s of ``cmd_vel`` at ``SPEED`` m/s (20 Hz of sim time), then none: ``IDLE``
   s counted from ``SETTLE`` s after the last command (the kinematics keeps a command for its
   ``cmd_timeout``, 0.5 s, then ramps it down).

Reported for each idle period: the largest horizontal distance (m) of base_link from where it
was at the period's start (``ground_truth/odom``), and the largest ground speed the traction
controller estimates for any wheel there (``slip``, velocity, m/s). Progress goes to stderr.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np

IDLE = 60.0     # s of sim time
DRIVE = 5.0     # s
SETTLE = 1.0    # s after the last command before an idle period counts
SPEED = 0.08    # m/s
SLOPE_DEG = 15.0
GROUNDS = {
    'flat': {'terrain': 'flat'},
    # the incline starts at x = 0.0 (base_link's start) and the rover is spawned 1.5 m up it,
    # every wheel on the incline
    'slope': {'terrain': 'course', 'terrain_course': f'slope:{SLOPE_DEG:g}:4', 'start_x': 1.5},
}


def run_case(mode: str, ground: str) -> dict:
    from rover_control.tools.inprocess import InProcessStack
    from rover_control.tools.ros_client import velocity_command

    overrides = {'plant': {**GROUNDS[ground], 'real_time_factor': 0.0},
                 'traction_controller': {'mode': mode}}
    stack = InProcessStack(overrides=overrides)
    truth = []            # (sim s, x, y)
    speed_est = []        # (sim s, largest |estimated wheel ground speed| m/s)
    driving = {'until': -1.0, 'count': 0}

    def on_truth(msg):
        p = msg.pose.pose.position
        truth.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, p.x, p.y))

    def on_slip(msg):
        if len(msg.velocity):
            speed_est.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                              float(np.max(np.abs(msg.velocity)))))

    def on_joints(msg):
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        driving['count'] += 1
        if t < driving['until'] and driving['count'] % 5 == 0:
            stack.publish('cmd_vel', velocity_command(SPEED, stamp=msg.header.stamp))

    stack.subscribe('ground_truth/odom', on_truth)
    stack.subscribe('slip', on_slip)
    stack.subscribe('joint_states', on_joints)

    def run_until(t_end):
        while not truth or truth[-1][0] < t_end:
            stack.step()
            if stack.periods % 1000 == 0:
                print(f'  {mode}:{ground} sim {stack.time:6.1f} s', file=sys.stderr, flush=True)

    def idle_figures(t0, t1):
        rows = np.array([r for r in truth if t0 <= r[0] <= t1])
        travel = np.hypot(rows[:, 1] - rows[0, 1], rows[:, 2] - rows[0, 2])
        est = [v for t, v in speed_est if t0 <= t <= t1]
        return {'travel_m': float(travel.max()), 'samples': int(len(rows)),
                'span_s': float(rows[-1, 0] - rows[0, 0]),
                'max_wheel_speed_estimate': max(est) if est else None}

    try:
        stack.drain()
        run_until(0.0)
        t_first = truth[0][0]
        run_until(t_first + IDLE)
        never = idle_figures(t_first, t_first + IDLE)
        t_drive = truth[-1][0]
        x_drive = np.array(truth[-1][1:])
        driving['until'] = t_drive + DRIVE
        run_until(t_drive + DRIVE)
        driven = float(np.hypot(*(np.array(truth[-1][1:]) - x_drive)))
        t_idle = t_drive + DRIVE + SETTLE
        run_until(t_idle + IDLE)
        after = idle_figures(t_idle, t_idle + IDLE)
    finally:
        stack.close()
    return {'mode': mode, 'ground': ground, 'never_commanded': never,
            'driven_m': driven, 'after_driving': after}


def main(argv) -> int:
    from rover_control.tools.launching import claim_ros_domain, ros_env
    claim = claim_ros_domain()    # the node classes create DDS participants: keep them private
    os.environ.update(ros_env(claim.domain_id))
    for case in argv:
        mode, ground = case.split(':')
        print(json.dumps(run_case(mode, ground)), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
