"""Closed-loop performance: all five nodes as separate processes, as ``ros2 run`` starts them.

1. Real time at the control rate (100 Hz by default) for ``--seconds`` of wall time on rough
   ground at 0.1 m/s: sustained loop rate (control periods stepped per second between two
   plant reports; overruns, periods that ended late, re-anchor the plant's pacing),
   end-to-end latency from a ``joint_states`` stamp to
   the ``wheel_torque_cmd`` carrying that stamp (measured inside the plant: publication of the
   state to arrival of its answer, wall clock; median and p99 of the plant's last 2000), missed
   cycles (periods the plant stepped before the answer to the previous state arrived) and the
   CPU share of each node (/proc).
   Baseline (``--baseline``, default on), right after run 1 at the same rate and duration: the
   same plant with the four controllers replaced by messaging-only relays
   (``rover_control.tools.bench.relay``: same node names, topics, types, QoS and output rates, no
   computation). Same figures, and real / baseline ratios of latency and CPU: what the
   baseline costs is rclpy / DDS messaging, the rest is the controllers' own work.
2. The same at rising control rates (``--rates``, empty: skipped): the highest rate held with
   under 1% missed cycles and at least 99% of it sustained.
3. A batch run (``--batch-seconds`` simulated, 0: skipped): the plant in lock-step as fast as
   the CPU allows; its real-time factor.

The bench's own client only publishes ``cmd_vel`` (20 Hz) and reads ``diagnostics`` (1 Hz),
so it adds next to nothing to the load it measures.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time

RATES = (100.0, 150.0, 200.0, 250.0, 300.0, 400.0)
COURSE = 'flat:0.5,rough:30:0.03:0.3:1'


def add_arguments(parser):
    parser.add_argument('--rate', type=float, default=100.0, help='control rate of run 1, Hz')
    parser.add_argument('--seconds', type=float, default=20.0, help='wall seconds, run 1')
    parser.add_argument('--sweep-seconds', type=float, default=10.0,
                        help='wall seconds per rate of the sweep')
    parser.add_argument('--rates', default=','.join(f'{r:g}' for r in RATES),
                        help='rates to sweep, Hz')
    parser.add_argument('--batch-seconds', type=float, default=10.0,
                        help='simulated seconds of run 3 (0: skip it)')
    parser.add_argument('--command-timing', choices=('arrival', 'period'), default='arrival',
                        help="the plant's command_timing in the real-time runs (docs/design.md, "
                        '"The plant")')
    parser.add_argument('--realtime-priority', type=int, default=0,
                        help="the plant's and the traction controller's realtime_priority "
                        '(SCHED_FIFO; 0, the default: normal scheduling; docs/design.md, '
                        '"The plant")')
    parser.add_argument('--baseline', action=argparse.BooleanOptionalAction, default=True,
                        help='also run the plant with messaging-only relays instead of the '
                        'controllers (same rate and duration as run 1)')


def _plant_values(diagnostics) -> dict:
    return dict(diagnostics.get('plant', {}))


def _start_relays(group, priority: int = 0):
    """The four controllers' messaging-only stand-ins, under the controllers' names, with the
    real nodes' parameter files (of which a relay reads only ``use_sim_time`` and
    ``realtime_priority``) and the real traction controller's ``priority``."""
    from rover_control.model.resources import node_config
    from rover_control.tools.scenario import NODES
    for role in NODES[1:]:
        group.start(role, [sys.executable, '-m', 'rover_control.tools.bench.relay', role,
                           '--ros-args', '--params-file', str(node_config(role)),
                           '-p', f'realtime_priority:={int(priority)}'])


def _run(rate: float, seconds: float, lockstep: bool, warmup: float = 3.0,
         relays: bool = False, timing: str = 'arrival', priority: int = 0) -> dict:
    """One run of the five nodes (``relays``: the plant and the four relays); returns plant
    loop figures, CPU shares, the sim time and the nodes heard on ``diagnostics``."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped

    from rover_control.tools.launching import ProcessGroup
    from rover_control.tools.ros_client import RosClient, velocity_command
    from rover_control.tools.scenario import NODES, start_stack

    from rover_sim.plant_node import fitting_time_step
    # the plant's default step or the next smaller one that divides the control period
    time_step = fitting_time_step(rate, 0.0025)
    overrides = {'plant': {'terrain': 'course', 'terrain_course': COURSE,
                           'control_rate': float(rate), 'time_step': time_step,
                           'real_time_factor': 0.0 if lockstep else 1.0,
                           'lockstep': lockstep, 'lockstep_timeout': 2.0,
                           'command_timing': timing, 'realtime_priority': priority},
                 'traction_controller': {'realtime_priority': priority}}
    diag = {}

    def on_diag(msg):
        for s in msg.status:
            diag[s.name] = {kv.key: kv.value for kv in s.values}
            if s.name == 'plant':     # the plant's system clock when it reported
                diag[s.name]['_stamp'] = float(diag[s.name].get('wall_time', 'nan'))
    # The nodes' logs: in any error raised below, and removed with the directory after the run.
    logdir = tempfile.mkdtemp(prefix='rover_bench_pipeline_')
    client = RosClient(f'bench_pipeline_{os.getpid()}')
    try:
        with ProcessGroup(logdir, os.environ) as group:
            client.node.create_subscription(DiagnosticArray, 'diagnostics', on_diag, 50)
            pub = client.publisher('cmd_vel', TwistStamped)

            def spin(duration):
                end = time.monotonic() + duration
                while time.monotonic() < end:
                    pub.publish(velocity_command(0.1))
                    client.spin_for(0.05)
                    if group.dead():
                        raise RuntimeError(f'{group.dead()} died:\n{group.logs()}')
            if relays:
                _start_relays(group, priority)
            start_stack(group, overrides, nodes=() if relays else NODES)
            if not client.wait_for(lambda: 'plant' in diag and 'loop_rate_hz' in diag['plant'],
                                   60.0):
                raise RuntimeError('the plant never reported:\n' + group.logs())
            spin(warmup)
            v0 = _plant_values(diag)
            cpu0 = {n: group.procs[n].cpu_seconds() for n in NODES}
            wall0 = time.monotonic()
            spin(seconds)
            wall = time.monotonic() - wall0
            cpu1 = {n: group.procs[n].cpu_seconds() for n in NODES}
            client.spin_for(1.1)   # one more diagnostics period
            v1 = _plant_values(diag)
    finally:
        client.close()
        shutil.rmtree(logdir, ignore_errors=True)
    cycles = int(v1.get('cycles', 0)) - int(v0.get('cycles', 0))
    missed = int(v1.get('missed_cycles', 0)) - int(v0.get('missed_cycles', 0))
    overruns = int(v1.get('overruns', 0)) - int(v0.get('overruns', 0))
    window = v1.get('_stamp', 0.0) - v0.get('_stamp', 0.0)  # s between the two plant reports
    sim = float(v1.get('sim_time', 0)) - float(v0.get('sim_time', 0))
    return {
        'rate_hz': rate, 'lockstep': lockstep, 'wall_s': round(wall, 2),
        'sim_s': round(sim, 2), 'real_time_factor': round(sim / wall, 3) if wall else None,
        'loop_rate_hz': float(v1.get('loop_rate_hz', 'nan')),
        'sustained_rate_hz': round(cycles / window, 2) if window > 0 else None,
        'latency_p50_ms': float(v1.get('latency_p50_ms', 'nan')),
        'latency_p99_ms': float(v1.get('latency_p99_ms', 'nan')),
        'actuation_delay_p50_ms': float(v1.get('actuation_delay_p50_ms', 'nan')),
        'actuation_delay_p99_ms': float(v1.get('actuation_delay_p99_ms', 'nan')),
        'cycles': cycles, 'missed_cycles': missed, 'overruns': overruns,
        'missed_fraction': round(missed / cycles, 4) if cycles else None,
        'cpu_share': {n: round((cpu1[n] - cpu0[n]) / wall, 3) for n in NODES
                      if cpu0[n] is not None and cpu1[n] is not None},
        'nodes_reporting': sorted(n for n in diag if n in NODES),
    }


def _held(r: dict) -> bool:
    """A rate is held when under 1% of its cycles missed the answer and the plant sustained at
    least 99% of it (cycles between two plant reports over their stamps' interval: overruns
    re-anchor the pacing, so a loop that cannot keep up shows as a lower rate, not as periods
    run back to back)."""
    return (r['missed_fraction'] is not None and r['missed_fraction'] < 0.01
            and r['sustained_rate_hz'] is not None
            and r['sustained_rate_hz'] >= 0.99 * r['rate_hz'])


def _ratio(a, b):
    """a / b rounded, None when either is missing, NaN or b is 0."""
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return None
    return round(a / b, 2)


def _ratios(main: dict, base: dict) -> dict:
    """real / baseline: latency p50, p99, CPU share per process and in total."""
    cpu = {n: _ratio(c, base['cpu_share'].get(n)) for n, c in main['cpu_share'].items()}
    return {'latency_p50_ms': _ratio(main['latency_p50_ms'], base['latency_p50_ms']),
            'latency_p99_ms': _ratio(main['latency_p99_ms'], base['latency_p99_ms']),
            'cpu_share': cpu,
            'cpu_total': _ratio(sum(main['cpu_share'].values()),
                                sum(base['cpu_share'].values()))}


def _comparison(main: dict, base: dict, ratios: dict) -> list:
    """Table lines: run 1 and the baseline side by side."""
    def fmt(x, spec):
        return 'n/a' if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)
    rows = [('sustained loop rate, Hz', main['sustained_rate_hz'], base['sustained_rate_hz'],
             None, '.1f'),
            ('overruns', main['overruns'], base['overruns'], None, 'd'),
            ('latency p50, ms', main['latency_p50_ms'], base['latency_p50_ms'],
             ratios['latency_p50_ms'], '.2f'),
            ('latency p99, ms', main['latency_p99_ms'], base['latency_p99_ms'],
             ratios['latency_p99_ms'], '.2f'),
            ('missed cycles', main['missed_cycles'], base['missed_cycles'], None, 'd')]
    for n, c in main['cpu_share'].items():
        b = base['cpu_share'].get(n)
        rows.append((f'CPU {n}, %', 100 * c, None if b is None else 100 * b,
                     ratios['cpu_share'].get(n), '.0f'))
    rows.append(('CPU total, %', 100 * sum(main['cpu_share'].values()),
                 100 * sum(base['cpu_share'].values()), ratios['cpu_total'], '.0f'))
    lines = [f'  {"":<34}{"real":>9}{"baseline":>10}{"real/base":>11}']
    for label, a, b, r, spec in rows:
        lines.append(f'  {label:<34}{fmt(a, spec):>9}{fmt(b, spec):>10}{fmt(r, ".2f"):>11}')
    return lines


def run(args):
    from rover_control.tools.launching import private_ros
    lines = []
    with private_ros():
        timing, priority = args.command_timing, args.realtime_priority
        main = _run(args.rate, args.seconds, lockstep=False, timing=timing, priority=priority)
        base = (_run(args.rate, args.seconds, lockstep=False, relays=True, timing=timing,
                     priority=priority)
                if args.baseline else None)
        sweep = []
        best = None
        for rate in (float(r) for r in args.rates.split(',') if r):
            r = _run(rate, args.sweep_seconds, lockstep=False, timing=timing, priority=priority)
            sweep.append(r)
            print(f'  sweep {rate:g} Hz: loop {r["sustained_rate_hz"]:.1f} Hz, missed '
                  f'{100 * (r["missed_fraction"] or 0):.2f}%, latency p50 '
                  f'{r["latency_p50_ms"]:.2f} ms p99 {r["latency_p99_ms"]:.2f} ms', flush=True)
            if _held(r):
                best = max(best or 0.0, rate)
        batch = (_run(100.0, args.batch_seconds, lockstep=True, warmup=2.0)
                 if args.batch_seconds > 0 else None)
    lines.append(f'run 1: {args.rate:g} Hz real time for {main["wall_s"]} s (five nodes, '
                 f'separate processes, commands applied on {args.command_timing}, '
                 f'realtime_priority {args.realtime_priority})')
    lines.append(f'  sustained loop rate      {main["sustained_rate_hz"]:.1f} Hz '
                 f'({main["overruns"]} overruns)')
    lines.append(f'  latency state -> command p50 {main["latency_p50_ms"]:.2f} ms, '
                 f'p99 {main["latency_p99_ms"]:.2f} ms   (goals: <= 3 ms, <= 10 ms)')
    lines.append(f'  actuation delay          p50 {main["actuation_delay_p50_ms"]:.2f} ms, p99 '
                 f'{main["actuation_delay_p99_ms"]:.2f} ms of sim time (state stamp -> the '
                 'physics step its answer was first applied at)')
    lines.append(f'  missed cycles            {main["missed_cycles"]} of {main["cycles"]}')
    lines.append('  CPU share per node       ' + ', '.join(
        f'{n} {100 * c:.0f}%' for n, c in main['cpu_share'].items()))
    ratios = None
    if base is not None:
        ratios = _ratios(main, base)
        lines.append(f'baseline: the same plant, {args.rate:g} Hz for {base["wall_s"]} s, with '
                     'messaging-only relays (rover_control.tools.bench.relay) as the controllers')
        lines.extend(_comparison(main, base, ratios))
    if sweep:
        lines.append('run 2: rate sweep (real time)')
        lines.append(f'  {"rate Hz":>8}{"loop Hz":>9}{"missed %":>10}{"p50 ms":>8}'
                     f'{"p99 ms":>8}')
        for r in sweep:
            lines.append(f'  {r["rate_hz"]:>8g}{r["sustained_rate_hz"]:>9.1f}'
                         f'{100 * (r["missed_fraction"] or 0):>10.2f}'
                         f'{r["latency_p50_ms"]:>8.2f}{r["latency_p99_ms"]:>8.2f}')
        lines.append(f'  highest rate held (< 1% missed cycles, >= 99% of the rate sustained): '
                     f'{best} Hz   (goal: >= 250 Hz)')
    else:
        lines.append('run 2: rate sweep skipped (--rates empty)')
    if batch is not None:
        lines.append(f'run 3: batch, lock-step at 100 Hz: {batch["real_time_factor"]}x real '
                     'time')
    else:
        lines.append('run 3: batch skipped (--batch-seconds 0)')
    figures = {'rate_hz': args.rate, 'loop_rate_hz': main['loop_rate_hz'],
               'sustained_rate_hz': main['sustained_rate_hz'], 'overruns': main['overruns'],
               'latency_p50_ms': main['latency_p50_ms'],
               'latency_p99_ms': main['latency_p99_ms'],
               'actuation_delay_p50_ms': main['actuation_delay_p50_ms'],
               'actuation_delay_p99_ms': main['actuation_delay_p99_ms'],
               'command_timing': args.command_timing,
               'realtime_priority': args.realtime_priority,
               'missed_cycles': main['missed_cycles'], 'cycles': main['cycles'],
               'cpu_share': main['cpu_share'], 'sweep': sweep,
               'highest_rate_under_1pct_missed_hz': best,
               'batch_real_time_factor': batch['real_time_factor'] if batch else None,
               'baseline': base, 'ratio_to_baseline': ratios,
               'goals': {'latency_p50_ms': 3.0, 'latency_p99_ms': 10.0, 'rate_hz': 250.0}}
    return '\n'.join(lines), figures
