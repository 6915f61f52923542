"""Plant speed: physics steps/s and real-time factor, headless and with ROS publishing.

Three runs side by side, same rover, terrain and physics step (1/240 s unless told) and
control rate (``--control-rate``; default: the whole number of steps per period nearest to
100 Hz, as the plant node requires: 120 Hz for 1/240 s steps, 100 Hz for 1/400 s):
  headless-driving: RoverPlant alone, a wheel-speed P loop at the control rate (1 rad/s);
  headless-held:    RoverPlant alone, wheels braked (what the plant node does uncommanded);
  ros-held:         the plant node in this process at real_time_factor 0, publishing
                    /clock, joint_states, imu, ground truth at the control rate, wheels
                    braked, stepped as its control loop does in a batch run (take the
                    commands that came, tick).
The ROS overhead is the ratio ros-held / headless-held.
"""

from __future__ import annotations

import time

import numpy as np

from rover_control.model.description import load_rover
from rover_sim.plant import PlantConfig, RoverPlant
from rover_sim.terrain import named_course, Terrain


def add_arguments(parser):
    parser.add_argument('--time-step', type=float, default=1.0 / 240.0, help='physics step, s')
    parser.add_argument('--sim-seconds', type=float, default=20.0, help='per run')
    parser.add_argument('--terrain', default='flat', help='flat | rough | ...')
    parser.add_argument('--control-rate', type=float, default=None,
                        help='Hz (default: a whole number of steps per period, nearest 100 Hz)')


def control_rate(args) -> float:
    """``--control-rate``, or the rate of the whole number of steps nearest to 10 ms."""
    if args.control_rate:
        return float(args.control_rate)
    return 1.0 / (max(1, round(0.01 / args.time_step)) * args.time_step)


def _headless(args, drive: bool) -> dict:
    model = load_rover()
    plant = RoverPlant(model, Terrain(named_course(args.terrain, feature_x=0.5)),
                       PlantConfig(time_step=args.time_step))
    period = 1.0 / control_rate(args)
    wheel_idx = [plant.joint_names.index(w.joint) for w in model.wheels]
    if not drive:
        plant.hold()
    t0 = time.perf_counter()
    steps0 = plant.steps
    while plant.time < args.sim_seconds:
        js = plant.joint_state()
        plant.imu()
        plant.base_state()
        if drive:
            plant.command_torques(np.clip(0.5 * (1.0 - js.velocity[wheel_idx]), -3, 3))
        plant.advance(period)
    wall = time.perf_counter() - t0
    steps = plant.steps - steps0
    plant.close()
    return {'steps_per_s': steps / wall, 'real_time_factor': plant.time / wall}


def _ros_held(args) -> dict:
    from rclpy.executors import SingleThreadedExecutor

    from rover_control.tools.launching import private_ros
    from rover_sim.plant_node import PlantNode
    with private_ros(args=['--ros-args', '-p', f'time_step:={args.time_step!r}', '-p',
                           'real_time_factor:=0.0', '-p', f'terrain:={args.terrain}', '-p',
                           'terrain_feature_x:=0.5', '-p',
                           f'control_rate:={control_rate(args)!r}']):
        node = PlantNode()
        assert node.params.values.real_time_factor == 0.0
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        t_start, sim_start = time.perf_counter(), node.plant.time
        steps_start = node.plant.steps
        while node.plant.time - sim_start < args.sim_seconds:
            executor.spin_once(timeout_sec=0.0)    # what run_loop does in a batch run
            node.tick()
        wall = time.perf_counter() - t_start
        sim = node.plant.time - sim_start
        steps = node.plant.steps - steps_start
        node.destroy_node()
    return {'steps_per_s': steps / wall, 'real_time_factor': sim / wall}


def run(args):
    drive = _headless(args, drive=True)
    held = _headless(args, drive=False)
    ros = _ros_held(args)
    rate = control_rate(args)
    rows = [('headless, driving', drive), ('headless, wheels held', held),
            (f'ROS node, {rate:g} Hz publishing, held', ros)]
    lines = [f'rover rocker_bogie_6w, terrain {args.terrain}, physics step '
             f'{args.time_step:.6g} s, control rate {rate:g} Hz, {args.sim_seconds:g} s '
             'simulated per run',
             f'{"run":<38}{"steps/s":>10}{"real-time factor":>18}']
    for name, r in rows:
        lines.append(f'{name:<38}{r["steps_per_s"]:>10.0f}{r["real_time_factor"]:>18.1f}')
    overhead = ros['real_time_factor'] / held['real_time_factor']
    lines.append(f'ROS publishing keeps {overhead:.0%} of the headless speed')
    figures = {
        'time_step_s': args.time_step, 'terrain': args.terrain,
        'physics_steps_per_s': round(drive['steps_per_s']),
        'real_time_factor_headless': round(drive['real_time_factor'], 2),
        'real_time_factor_headless_held': round(held['real_time_factor'], 2),
        'control_rate_hz': round(rate, 3),
        'real_time_factor_ros': round(ros['real_time_factor'], 2),
        'ros_over_headless_ratio': round(overhead, 3),
        'goal_headless_rtf_at_least': 20.0,
    }
    return '\n'.join(lines), figures
