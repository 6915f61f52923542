"""``make demo``: the plant node drives the rover over a course, and the demo reports.

Until the controllers drive it, this is the foundation's demo: it starts the installed ``plant``
executable exactly as ``ros2 run rover_control plant --ros-args --params-file ...`` would (in
lock-step, as fast as the CPU allows), answers every ``joint_states`` with wheel torques from a
plain per-wheel PI loop holding one wheel rate (no traction control, no steering), records the
truth topics, and prints what the rover did; then it writes a CSV and a PNG figure under
``runs/``. Ctrl-C stops everything it started.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path
import sys
import time

DEFAULT_COURSE = 'flat:1.0,step:0.05,flat:1.0,slope:15:1.5,flat:1.0'


def _args(argv):
    p = argparse.ArgumentParser(prog='rover_demo', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--course', default=DEFAULT_COURSE, help='terrain course string')
    p.add_argument('--speed', type=float, default=0.15, help='wheel rim speed r*omega, m/s')
    p.add_argument('--duration', type=float, default=60.0, help='longest simulated run, s')
    p.add_argument('--friction', type=float, default=0.8, help='wheel-ground friction')
    p.add_argument('--out', default='runs/demo', help='output directory')
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = _args(argv)
    from rover_control.launching import claim_ros_domain, ProcessGroup, ros_env
    claim = claim_ros_domain()
    os.environ.update(ros_env(claim.domain_id))
    import rclpy
    from nav_msgs.msg import Odometry
    import numpy as np
    from sensor_msgs.msg import JointState

    from rover_control.geometry import load_rover
    from rover_control.resources import config_path
    from rover_control.ros_client import RosClient
    from rover_control.wheel_msgs import wheel_array

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = load_rover()
    from rover_sim.terrain import Terrain
    finish = Terrain(args.course).x_end - 3.0 + 1.0   # 1 m into the level run-out
    print(f'rover_demo: ROS_DOMAIN_ID={claim.domain_id}; course {args.course!r} (finish at '
          f'x = {finish:.2f} m); wheel rim speed {args.speed} m/s; friction {args.friction}',
          flush=True)
    rclpy.init()
    group = ProcessGroup(out / 'logs', os.environ)
    client = None
    try:
        group.start_node('plant', params_files=[config_path('plant.yaml')],
                         params={'terrain': 'course', 'terrain_course': args.course,
                                 'friction': args.friction, 'real_time_factor': 0.0,
                                 'lockstep': True})
        client = RosClient('rover_demo')
        odom = client.record('ground_truth/odom', Odometry)
        contacts = client.record('ground_truth/contacts', JointState)
        pub = client.publisher('wheel_torque_cmd', JointState)
        wheel_joints = [w.joint for w in model.wheels]
        rate = args.speed / model.wheel_radius
        integral = np.zeros(len(wheel_joints))
        kp, ki, dt = 0.8, 4.0, 0.01   # N m s/rad, N m/rad, s (the plant's control period)

        def answer(msg):
            omega = np.array([msg.velocity[msg.name.index(j)] for j in wheel_joints])
            err = rate - omega
            integral[:] = np.clip(integral + err * dt, -1.0, 1.0)
            tau = np.clip(kp * err + ki * integral, -model.wheel_torque_limit,
                          model.wheel_torque_limit)
            pub.publish(wheel_array(model.wheel_names, msg.header.stamp, effort=tau))
        client.node.create_subscription(JointState, 'joint_states', answer, 100)
        if not client.wait_for(lambda: len(odom) > 0, 60.0):
            raise RuntimeError('no data from the plant:\n' + group.logs())
        wall0 = time.monotonic()
        last_print = 0.0
        while True:
            client.spin_for(0.1)
            if group.dead():
                raise RuntimeError('the plant stopped:\n' + group.logs())
            t = _stamp(odom.last)
            if t - last_print >= 1.0:
                last_print = t
                x = odom.last.pose.pose.position.x
                print(f'\r  sim {t:5.1f} s   x = {x:5.2f} / {finish:.2f} m', end='',
                      flush=True)
            if t >= args.duration or odom.last.pose.pose.position.x >= finish:
                break
        print()
        wall = time.monotonic() - wall0
    except KeyboardInterrupt:
        print('\ninterrupted; stopping the plant')
        return 130
    finally:
        if client is not None:
            client.close()
        group.stop_all()
        rclpy.try_shutdown()
        claim.release()

    rows = []
    by_time = {_stamp(m): m for m in contacts.messages}
    for m in odom.messages:
        t = _stamp(m)
        c = by_time.get(t)
        if c is None:
            continue
        q = m.pose.pose.orientation
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q.w * q.y - q.z * q.x))))
        rows.append([t, m.pose.pose.position.x, m.pose.pose.position.z,
                     m.twist.twist.linear.x, math.degrees(pitch)]
                    + [math.degrees(a) for a in c.position] + list(c.effort))
    names = model.wheel_names
    header = (['t_s', 'x_m', 'z_m', 'speed_mps', 'pitch_deg']
              + [f'contact_angle_{n}_deg' for n in names] + [f'normal_force_{n}_N' for n in names])
    with open(out / 'demo.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    data = np.array(rows)
    fig_path = _plot(data, names, out / 'demo.png')
    dist = data[-1, 1] - data[0, 1]
    print('\nwhat the rover did')
    print(f'  simulated {data[-1, 0]:.1f} s in {wall:.1f} s of wall time '
          f'(x{data[-1, 0] / wall:.1f} real time)')
    print(f'  distance {dist:.2f} m, mean speed {dist / data[-1, 0]:.3f} m/s, '
          f'climbed {data[:, 2].max() - data[0, 2]:.3f} m')
    print(f'  pitch from {data[:, 4].min():.1f} to {data[:, 4].max():.1f} deg '
          '(REP 103: negative is nose up)')
    print(f'  smallest wheel load {data[:, 5 + len(names):].min():.1f} N, largest '
          f'{data[:, 5 + len(names):].max():.1f} N')
    print(f'  CSV {out / "demo.csv"}, figure {fig_path}')
    return 0


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _plot(data, names, path: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    x = data[:, 1]
    axes[0].plot(x, data[:, 3])
    axes[0].set_ylabel('speed (m/s)')
    axes[1].plot(x, data[:, 4], label='body pitch')
    for k, n in enumerate(names):
        axes[1].plot(x, data[:, 5 + k], lw=0.8, label=f'contact angle {n}')
    axes[1].set_ylabel('deg')
    axes[1].legend(fontsize=7, ncol=2)
    for k, n in enumerate(names):
        axes[2].plot(x, data[:, 5 + len(names) + k], lw=0.8, label=n)
    axes[2].set_ylabel('normal force (N)')
    axes[2].set_xlabel('x (m)')
    axes[2].legend(fontsize=7, ncol=3)
    fig.suptitle('rover_demo: constant wheel rate over the course (pybullet truth)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == '__main__':
    sys.exit(main())
