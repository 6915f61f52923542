"""Scenario runs of the whole stack: the five nodes as separate processes, driven by ``cmd_vel``.

This is a launch-free driver, and an example of one: it starts the installed executables
exactly as ``ros2 run rover_control <exe> --ros-args --params-file config/nodes/<exe>.yaml`` does,
sends ``cmd_vel``, records the topics, stops every process it started (when done, on error,
on Ctrl-C), and writes a summary, a CSV of the run and a PNG figure.

The plant runs in lock-step (it waits each period for the ``wheel_torque_cmd`` answering its
latest ``joint_states``) as fast as the CPU allows, so a run is as the controllers would see it
in real time, only quicker; ``--real-time`` runs it at wall-clock speed instead.

    rover_scenario --terrain ditch --friction 0.5 --mode lq --speed 0.055
    rover_scenario --course 'flat:1,step:0.1,flat:2' --mode speed_pi --no-feedforward
    rover_scenario --terrain step --transport inprocess    # same nodes, one process, no DDS

Summary figures: crossed (base_link reached the finish line past the last feature), time,
distance, mean and peak |slip| (all wheels, while driving), energy per metre (positive
mechanical work of the six motors, sum of max(tau * omega, 0) dt, per metre travelled), peak
torque, contact-angle RMS error (estimate vs pybullet truth, samples the estimator flags
observed on wheels in contact), odometry error (final position of ``odom`` vs truth, % of the
distance travelled), states recorded (the share of the plant's states this driver recorded
with truth and joint_states: under 100 when a real-time run at a high rate outpaced it).
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import sys
import time
from typing import Callable, Optional

import numpy as np

from rover_control.model.description import DEFAULT_VEHICLE

NODES = ('plant', 'contact_angle_estimator', 'kinematics', 'torque_optimizer',
         'traction_controller')
# seed 002's course in one run: flat approach, the 32 x 73 mm ditch, the 100 mm curb, a slope
SEED002_COURSE = 'flat:1.0,ditch:0.032:0.073,flat:1.0,step:0.1,flat:1.0,slope:25:1.5,flat:0.5'


@dataclass
class Scenario:
    """One run. Units: m, m/s, s; friction is the Coulomb coefficient."""

    name: str = 'run'
    course: str = SEED002_COURSE
    friction: float = 0.8
    mode: str = 'lq'                 # traction_controller mode: speed_pi | lq
    feedforward: bool = True         # add the torque optimiser's feedforward
    speed: float = 0.055             # commanded forward speed
    max_time: float = 240.0          # simulated seconds before giving up
    stuck_time: float = 20.0         # simulated seconds without 2 cm of progress = stuck
    real_time: bool = False          # pace at wall-clock speed instead of lock-step
    transport: str = 'processes'     # processes (as ros2 run) | inprocess (no DDS)
    seed: int = 0
    vehicle: str = DEFAULT_VEHICLE               # every node's read-only `vehicle`
    params: dict = field(default_factory=dict)   # node -> {parameter: value} overrides
    nodes: tuple = NODES                          # which nodes to start (the plant always)

    def finish_x(self) -> float:
        """base_link x at which the rover has crossed: its rear wheel 0.1 m past the course."""
        from rover_sim.terrain import RUN_OUT, Terrain
        return Terrain(self.course).x_end - RUN_OUT + 0.5


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _pitch_from_quat(q) -> float:
    """REP 103 pitch (rad, positive nose down) of a geometry_msgs/Quaternion."""
    from rover_control.model.spatial import euler_from_quaternion
    return float(euler_from_quaternion((q.x, q.y, q.z, q.w))[1])


class _Recorder:
    """Topic -> {stamp: message}, the latest message per stamp."""

    def __init__(self, io, topic, msg_type):
        self.by_stamp: dict = {}
        self.last = None
        io.subscribe(topic, msg_type, self._cb)

    def _cb(self, msg):
        self.by_stamp[_stamp(msg)] = msg
        self.last = msg


class _Processes:
    """Transport: the nodes as separate processes (as ``ros2 run`` starts them) and a
    RosClient in this process."""

    def __init__(self, out_dir: Path, name: str, client=None, group=None):
        from rover_control.tools.launching import ProcessGroup
        from rover_control.tools.ros_client import RosClient
        self.own_group, self.own_client = group is None, client is None
        self.group = group or ProcessGroup(out_dir / 'logs' / name, os.environ)
        self.client = client or RosClient(f'scenario_{os.getpid()}')

    def subscribe(self, topic, msg_type, callback):
        self.client.node.create_subscription(msg_type, topic, callback, 200)

    def publisher(self, topic, msg_type):
        return self.client.publisher(topic, msg_type).publish

    def start(self, overrides, nodes):
        start_stack(self.group, overrides, nodes)

    def wait_for(self, predicate, timeout) -> bool:
        return self.client.wait_for(predicate, timeout)

    def advance(self):
        self.client.spin_for(0.05)
        dead = self.group.dead()
        if dead:
            raise RuntimeError(f'{dead} stopped during the run:\n' + self.group.logs())

    def logs(self) -> str:
        return self.group.logs()

    def cpu(self) -> dict:
        return {n: p.cpu_seconds() for n, p in self.group.procs.items() if n in NODES}

    def close(self):
        if self.own_group:
            self.group.stop_all()
        else:
            for node in NODES:
                if node in self.group.procs:
                    self.group.stop(node)
        if self.own_client:
            self.client.close()


class _InProcess:
    """Transport: rover_control.tools.inprocess.InProcessStack (the same node classes, no DDS)."""

    def __init__(self):
        self.stack = None
        self._subs = []

    def subscribe(self, topic, msg_type, callback):
        self._subs.append((topic, callback))

    def publisher(self, topic, msg_type):
        return lambda msg: self.stack.publish(topic, msg)

    def start(self, overrides, nodes):
        from rover_control.tools.inprocess import InProcessStack
        self.stack = InProcessStack(nodes=nodes, overrides=overrides)
        for topic, callback in self._subs:
            self.stack.subscribe(topic, callback)

    def wait_for(self, predicate, timeout) -> bool:
        for _ in range(100):
            if predicate():
                return True
            self.stack.step()
        return predicate()

    def advance(self):
        for _ in range(10):
            self.stack.step()

    def logs(self) -> str:
        return ''

    def cpu(self) -> dict:
        return dict(self.stack.cpu) if self.stack else {}

    def close(self):
        if self.stack is not None:
            self.stack.close()


def run_scenario(sc: Scenario, out_dir: Path, progress: Optional[Callable[[str], None]] = None,
                 client=None, group=None, outputs: bool = True,
                 contacts_hook: Optional[Callable] = None) -> dict:
    """Run ``sc``; returns the summary dict (and writes ``<name>.csv``, ``<name>.png`` unless
    ``outputs`` is false; the recorded table is then in ``summary['table']``).

    ``contacts_hook(stamp, plant)``, in-process only: called every period with the state's
    stamp (s) and the ``rover_sim.plant.RoverPlant`` just stepped, for the truth
    ``ground_truth/contacts`` does not carry (``plant.contacts()``, e.g. ``normal_coherence``;
    ``plant.contact_points()``).

    With ``sc.transport == 'processes'`` rclpy must be initialised and ROS_DOMAIN_ID set by the
    caller (``client``, a RosClient, and ``group``, a ProcessGroup, may be given to reuse them);
    with ``'inprocess'`` rclpy must not be initialised (the stack owns it).
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from rover_control.tools.ros_client import velocity_command

    from rover_control.model.description import load_rover

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = load_rover(sc.vehicle)
    finish = sc.finish_x()
    io = (_InProcess() if sc.transport == 'inprocess'
          else _Processes(out_dir, sc.name, client, group))
    try:
        plant = {'terrain': 'course', 'terrain_course': sc.course, 'friction': sc.friction,
                 'seed': sc.seed, 'real_time_factor': 1.0 if sc.real_time else 0.0,
                 'lockstep': not sc.real_time, 'lockstep_timeout': 2.0}
        plant.update(sc.params.get('plant', {}))
        overrides = {
            'plant': plant,
            'traction_controller': {'mode': sc.mode, 'use_feedforward': sc.feedforward,
                                    **sc.params.get('traction_controller', {})},
            'torque_optimizer': {'friction': sc.friction,
                                 **sc.params.get('torque_optimizer', {})},
        }
        for node in NODES[1:]:
            if node not in overrides and node in sc.params:
                overrides[node] = dict(sc.params[node])
        for node in NODES:
            overrides[node] = {'vehicle': sc.vehicle, **overrides.get(node, {})}
        topics = {'truth': ('ground_truth/odom', Odometry),
                  'contacts': ('ground_truth/contacts', JointState),
                  'joints': ('joint_states', JointState), 'odom': ('odom', Odometry),
                  'slip': ('slip', JointState), 'angles': ('contact_angles', JointState),
                  'ff': ('wheel_torque_feedforward', JointState)}
        rec = {key: _Recorder(io, topic, msg_type) for key, (topic, msg_type) in topics.items()}
        required = {}
        io.subscribe('required_friction', Float64,
                     lambda m: required.__setitem__(_latest(rec['joints']), m.data))
        diagnostics = {}

        def on_diag(msg):
            for s in msg.status:
                diagnostics[s.name] = (s.level, s.message)
        io.subscribe('diagnostics', DiagnosticArray, on_diag)
        publish_cmd = io.publisher('cmd_vel', TwistStamped)
        count = [0]

        def drive(msg):   # cmd_vel at 20 Hz of sim time, stamped with the state it follows
            count[0] += 1
            if count[0] % 5:
                return
            publish_cmd(velocity_command(sc.speed, stamp=msg.header.stamp))
        io.subscribe('joint_states', JointState, drive)
        if contacts_hook is not None:
            if sc.transport != 'inprocess':
                raise ValueError('contacts_hook needs the inprocess transport')
            io.subscribe('ground_truth/contacts', JointState,
                         lambda m: contacts_hook(_stamp(m), io.stack.plant.plant))

        io.start(overrides, sc.nodes)
        if not io.wait_for(lambda: rec['truth'].last is not None, 90.0):
            raise RuntimeError('no state from the plant:\n' + io.logs())
        x0 = rec['truth'].last.pose.pose.position.x
        wall0 = time.monotonic()
        best_x, best_t, last_print = x0, 0.0, -1.0
        outcome = 'timeout'
        while True:
            io.advance()
            truth = rec['truth'].last
            t, x = _stamp(truth), truth.pose.pose.position.x
            if x > best_x + 0.02:
                best_x, best_t = x, t
            if progress and t - last_print >= 1.0:
                last_print = t
                progress(f'{sc.name}: sim {t:6.1f} s  x {x:5.2f} / {finish:.2f} m  '
                         f'({t / max(time.monotonic() - wall0, 1e-6):.1f}x real time)')
            if x >= finish:
                outcome = 'crossed'
                break
            if t - best_t > sc.stuck_time:
                outcome = 'stuck'
                break
            if t > sc.max_time:
                break
            if abs(_pitch_from_quat(truth.pose.pose.orientation)) > math.radians(70):
                outcome = 'tipped over'
                break
        wall = time.monotonic() - wall0
        cpu = io.cpu()
    finally:
        io.close()
    table = _table(model, rec, required)
    summary = _summary(sc, model, table, outcome, finish, wall)
    summary['diagnostics'] = {k: v[1] for k, v in diagnostics.items()}
    summary['cpu_s'] = {k: round(v, 2) for k, v in cpu.items() if v is not None}
    if outputs:
        _write_csv(out_dir / f'{sc.name}.csv', table)
        _plot(out_dir / f'{sc.name}.png', sc, model, table)
        summary['csv'] = str(out_dir / f'{sc.name}.csv')
        summary['figure'] = str(out_dir / f'{sc.name}.png')
    else:
        summary['table'] = table
    return summary


def start_stack(group, overrides: dict, nodes=NODES, namespace: str = '',
                params_files: Optional[dict] = None, ros_args=()):
    """Start the nodes as ``ros2 run`` would: ``<exe> --ros-args --params-file
    config/nodes/<exe>.yaml -p ...``; the controllers first, so a lock-stepped plant finds them
    listening. ``overrides``: {node: {parameter: value}}. ``namespace`` (e.g. '/rover1'):
    ``-r __ns:=<namespace>`` for every node, whose processes are then named
    ``rover1_<node>``; ``params_files``: {node: [more params files, after
    config/nodes/<exe>.yaml]}; ``ros_args``: more ``--ros-args`` arguments for every node
    (e.g. a ``/clock`` remap)."""
    from rover_control.model.resources import node_config
    prefix = namespace.strip('/').replace('/', '_')
    extra = (['-r', f'__ns:={namespace}'] if namespace else []) + list(ros_args)
    for node in NODES[1:] + NODES[:1]:
        if node in nodes or node == 'plant':
            files = [node_config(node), *(params_files or {}).get(node, ())]
            group.start_node(node, name=f'{prefix}_{node}' if prefix else node,
                             params_files=files, params=overrides.get(node, {}),
                             extra_ros_args=extra)


def _latest(recorder) -> float:
    return _stamp(recorder.last) if recorder.last is not None else 0.0


def _table(model, rec, required) -> dict:
    """Columns aligned on the plant's state stamps (NaN where a topic has no sample)."""
    names = model.wheel_names
    wheel_joints = [w.joint for w in model.wheels]
    stamps = sorted(rec['truth'].by_stamp)
    n, k = len(stamps), len(names)
    cols = {c: np.full(n, np.nan) for c in ('t', 'x', 'y', 'z', 'pitch', 'speed', 'speed_y',
                                            'odom_x',
                                            'odom_y', 'required_friction')}
    per = {c: np.full((n, k), np.nan) for c in ('omega', 'torque', 'slip', 'angle_est',
                                                'observed', 'angle_true', 'in_contact',
                                                'normal_force', 'ff_torque')}
    joints = model.movable_joints
    per['orientation'] = np.full((n, 4), np.nan)          # truth, (x, y, z, w) body -> world
    per['joint_pos'] = np.full((n, len(joints)), np.nan)  # model.movable_joints order, rad
    req_t = np.array(sorted(required)) if required else np.zeros(0)
    for i, s in enumerate(stamps):
        m = rec['truth'].by_stamp[s]
        p = m.pose.pose.position
        cols['t'][i], cols['x'][i], cols['y'][i], cols['z'][i] = s, p.x, p.y, p.z
        q = m.pose.pose.orientation
        cols['pitch'][i] = _pitch_from_quat(q)
        per['orientation'][i] = (q.x, q.y, q.z, q.w)
        cols['speed'][i] = m.twist.twist.linear.x      # base_link frame (truth)
        cols['speed_y'][i] = m.twist.twist.linear.y
        o = rec['odom'].by_stamp.get(s)
        if o is not None:
            cols['odom_x'][i], cols['odom_y'][i] = o.pose.pose.position.x, o.pose.pose.position.y
        js = rec['joints'].by_stamp.get(s)
        if js is not None:
            idx = [js.name.index(j) for j in wheel_joints]
            per['omega'][i] = np.asarray(js.velocity)[idx]
            per['torque'][i] = np.asarray(js.effort)[idx]
            pos = dict(zip(js.name, js.position))
            per['joint_pos'][i] = [pos.get(j, np.nan) for j in joints]
        for key, topic, field_ in (('slip', 'slip', 'position'),
                                   ('angle_est', 'angles', 'position'),
                                   ('observed', 'angles', 'velocity'),
                                   ('angle_true', 'contacts', 'position'),
                                   ('in_contact', 'contacts', 'velocity'),
                                   ('normal_force', 'contacts', 'effort'),
                                   ('ff_torque', 'ff', 'effort')):
            msg = rec[topic].by_stamp.get(s)
            if msg is not None and len(getattr(msg, field_)) == k:
                order = [list(msg.name).index(nm) for nm in names]
                per[key][i] = np.asarray(getattr(msg, field_))[order]
        if len(req_t):
            j = np.searchsorted(req_t, s, side='right') - 1
            if j >= 0:
                cols['required_friction'][i] = required[req_t[j]]
    cols.update(per)
    return cols


def _summary(sc, model, tab, outcome, finish, wall) -> dict:
    t, x = tab['t'], tab['x']
    n = len(t)
    if n < 2:
        return {'name': sc.name, 'outcome': 'no data', 'crossed': False}
    dist = float(np.sum(np.hypot(np.diff(x), np.diff(tab['y']))))
    moving = t > t[0] + 1.0   # skip the first second (start-up transients)
    slip = np.abs(tab['slip'][moving])
    # Energy over the joint_states recorded: each sample's power until the next one, so a
    # recorder that missed states (a real-time run at a high rate) bridges the gap with the
    # last power instead of counting it as none.
    have = np.isfinite(tab['torque']).all(axis=1) & np.isfinite(tab['omega']).all(axis=1)
    power = np.sum(np.maximum(tab['torque'][have] * tab['omega'][have], 0.0), axis=1)
    energy = float(np.sum(power[1:] * np.diff(t[have])))
    period = float(np.median(np.diff(t)))   # s, the plant's (most stamps are one period apart)
    est, true = tab['angle_est'], tab['angle_true']
    ok = (tab['observed'] > 0.5) & (tab['in_contact'] > 0.5) & np.isfinite(est)
    err = (est - true)[ok]
    disp = np.array([x[-1] - x[0], tab['y'][-1] - tab['y'][0]])
    odom_end = np.array([tab['odom_x'][np.isfinite(tab['odom_x'])][-1:],
                         tab['odom_y'][np.isfinite(tab['odom_y'])][-1:]]).reshape(-1)
    odom_err = (float(np.linalg.norm(odom_end - disp)) / max(dist, 1e-6) * 100.0
                if odom_end.size == 2 else float('nan'))
    req = tab['required_friction'][np.isfinite(tab['required_friction'])]
    return {
        'name': sc.name, 'mode': sc.mode, 'feedforward': sc.feedforward,
        'friction': sc.friction, 'speed_cmd_mps': sc.speed, 'course': sc.course,
        'outcome': outcome, 'crossed': outcome == 'crossed', 'finish_x_m': round(finish, 3),
        'time_s': round(float(t[-1] - t[0]), 2), 'distance_m': round(dist, 3),
        'mean_abs_slip': _r(np.nanmean(slip)) if slip.size else None,
        'peak_abs_slip': _r(np.nanmax(slip)) if slip.size else None,
        'energy_per_m_J': _r(energy / max(dist, 1e-6)),
        'peak_torque_Nm': _r(np.nanmax(np.abs(tab['torque']))),
        # mean |lateral| over mean |forward| body speed after the first second (truth)
        'lateral_to_forward': _r(np.nanmean(np.abs(tab['speed_y'][moving]))
                                 / max(float(np.nanmean(np.abs(tab['speed'][moving]))), 1e-9))
        if np.any(moving) else None,
        'contact_angle_rms_deg': _r(math.degrees(float(np.sqrt(np.mean(err ** 2)))))
        if err.size else None,
        'contact_angle_observed_fraction': _r(float(np.mean(tab['observed'][moving] > 0.5))),
        'odometry_error_pct': _r(odom_err),
        'peak_required_friction': _r(float(np.max(req))) if req.size else None,
        'wall_time_s': round(wall, 1),
        'real_time_factor': round(float(t[-1] - t[0]) / max(wall, 1e-6), 2),
        # of the plant's states over the run, those recorded with ground truth and joint_states
        'states_recorded_pct': _r(100.0 * np.count_nonzero(have)
                                  / (round((t[-1] - t[0]) / period) + 1), 1),
    }


def _r(v, nd=4):
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def _write_csv(path: Path, tab: dict):
    names = []
    columns = []
    for key, arr in tab.items():
        if arr.ndim == 1:
            names.append(key)
            columns.append(arr)
        else:
            for j in range(arr.shape[1]):
                names.append(f'{key}_{j}')
                columns.append(arr[:, j])
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in zip(*columns):
            w.writerow([f'{v:.6g}' for v in row])


def _plot(path: Path, sc, model, tab):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    x = tab['x']
    names = model.wheel_names
    fig, ax = plt.subplots(6, 1, figsize=(10, 15), sharex=True)
    ax[0].plot(x, tab['speed'], label='actual (truth)')
    ax[0].axhline(sc.speed, color='k', ls='--', lw=0.8, label='commanded')
    ax[0].set_ylabel('speed (m/s)')
    ax[0].legend(fontsize=7)
    for j, nm in enumerate(names):
        ax[1].plot(x, tab['slip'][:, j], lw=0.7, label=nm)
        ax[2].plot(x, tab['torque'][:, j], lw=0.7, label=nm)
    ax[1].set_ylabel('slip ratio')
    ax[1].set_ylim(-1.05, 1.05)
    ax[1].legend(fontsize=6, ncol=3)
    ax[2].set_ylabel('wheel torque (N m)')
    for j, nm in enumerate(names[:3]):
        line, = ax[3].plot(x, np.degrees(tab['angle_true'][:, j]), lw=0.8, label=f'{nm} true')
        ax[3].plot(x, np.degrees(tab['angle_est'][:, j]), lw=0.8, ls='--', color=line.get_color(),
                   label=f'{nm} estimate')
    ax[3].set_ylabel('contact angle (deg)')
    ax[3].legend(fontsize=6, ncol=3)
    ax[4].plot(x, np.degrees(tab['pitch']))
    ax[4].set_ylabel('pitch (deg, + nose down)')
    ax[5].plot(x, tab['required_friction'], label='required (optimiser)')
    ax[5].axhline(sc.friction, color='k', ls='--', lw=0.8, label='actual mu')
    ax[5].set_ylabel('friction')
    ax[5].legend(fontsize=7)
    ax[5].set_xlabel('x (m)')
    ff = 'with' if sc.feedforward else 'without'
    fig.suptitle(f'{sc.name}: {sc.mode} {ff} feedforward, mu = {sc.friction}, '
                 f'{sc.speed} m/s\n{sc.course}', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


SUMMARY_ROWS = (('outcome', 'outcome'), ('time_s', 'time (s)'), ('distance_m', 'distance (m)'),
                ('mean_abs_slip', 'mean |slip|'), ('peak_abs_slip', 'peak |slip|'),
                ('energy_per_m_J', 'energy (J/m)'), ('peak_torque_Nm', 'peak torque (N m)'),
                ('contact_angle_rms_deg', 'contact angle RMS (deg)'),
                ('odometry_error_pct', 'odometry error (% dist)'),
                ('peak_required_friction', 'peak required mu'),
                ('real_time_factor', 'x real time'),
                ('states_recorded_pct', 'states recorded (%)'))


def summary_table(summaries: list) -> str:
    """Side-by-side text table of run summaries."""
    width = max(14, max(len(s['name']) for s in summaries) + 2)
    lines = [f'{"":<26}' + ''.join(f'{s["name"]:>{width}}' for s in summaries)]
    for key, label in SUMMARY_ROWS:
        cells = []
        for s in summaries:
            v = s.get(key)
            cells.append(f'{"-" if v is None else v!s:>{width}}')
        lines.append(f'{label:<26}' + ''.join(cells))
    return '\n'.join(lines)


def _parse(argv):
    p = argparse.ArgumentParser(prog='rover_scenario', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group()
    g.add_argument('--terrain', help='a named terrain: flat, slope, step, ditch, rough, hills')
    g.add_argument('--course', help='a course string (see rover_sim.terrain)')
    p.add_argument('--feature-x', type=float, default=1.0, help='m to the obstacle')
    p.add_argument('--slope-deg', type=float, default=20.0)
    p.add_argument('--step-height', type=float, default=0.10, help='m')
    p.add_argument('--friction', type=float, default=0.8)
    p.add_argument('--mode', choices=('speed_pi', 'lq'), default='lq')
    p.add_argument('--no-feedforward', action='store_true')
    p.add_argument('--speed', type=float, default=0.055, help='m/s')
    p.add_argument('--max-time', type=float, default=240.0, help='simulated s')
    p.add_argument('--real-time', action='store_true', help='wall-clock pacing')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--vehicle', default=None,
                   help='a vehicle file name in config/vehicles/ (default: the six-wheel rover)')
    p.add_argument('--transport', choices=('processes', 'inprocess'), default='processes',
                   help='processes: the installed executables, as ros2 run starts them; '
                        'inprocess: the same node classes in this process without DDS '
                        '(faster batch runs)')
    p.add_argument('--name', default=None)
    p.add_argument('--out', default='runs/scenario')
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = _parse(argv)
    from rover_sim.terrain import named_course, parse_course, TerrainError
    try:
        course = args.course or (named_course(args.terrain, feature_x=args.feature_x,
                                              slope_deg=args.slope_deg,
                                              step_height=args.step_height)
                                 if args.terrain else SEED002_COURSE)
        parse_course(course)              # a bad course string is refused before anything starts
    except TerrainError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    sc = Scenario(name=args.name or f'{args.mode}{"" if args.no_feedforward else "_ff"}',
                  course=course, friction=args.friction, mode=args.mode,
                  feedforward=not args.no_feedforward, speed=args.speed,
                  max_time=args.max_time, real_time=args.real_time, seed=args.seed,
                  transport=args.transport, vehicle=args.vehicle or DEFAULT_VEHICLE)
    return run_and_report([sc], Path(args.out))


def run_and_report(scenarios: list, out: Path) -> int:
    """Run scenarios one after another in a private ROS domain; print and save summaries."""
    import json

    from rover_control.tools.launching import private_ros
    summaries = []
    # rclpy for the driver's own node; an in-process stack owns rclpy itself
    try:
        with private_ros(init=any(sc.transport == 'processes' for sc in scenarios)) as claim:
            print(f'ROS_DOMAIN_ID={claim.domain_id} (export it to watch the topics with ros2 '
                  'topic echo)', flush=True)
            for sc in scenarios:
                print(f'{sc.name}: {sc.mode}, feedforward {sc.feedforward}, friction '
                      f'{sc.friction}, {sc.speed} m/s over {sc.course}', flush=True)
                summaries.append(run_scenario(sc, out, progress=_progress_line))
                print()
    except KeyboardInterrupt:
        print('\ninterrupted: every node this run started has been stopped')
        return 130
    print(summary_table(summaries))
    (out / 'summary.json').write_text(json.dumps(summaries, indent=2))
    for s in summaries:
        print(f'{s["name"]}: {s["csv"]}, {s["figure"]}')
    return 0


def _progress_line(text: str):
    print('\r  ' + text, end='', flush=True)


if __name__ == '__main__':
    sys.exit(main())
