"""rover_bench pipeline's baseline: the messaging-only relays start, spin and answer the plant."""

import math
import subprocess
import sys

from rover_control.bench import pipeline
from rover_control.scenario import NODES


def test_relay_refuses_an_unknown_role():
    out = subprocess.run([sys.executable, '-m', 'rover_control.bench.relay', 'planner'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert 'usage' in out.stderr and 'traction_controller' in out.stderr


def test_baseline_run_closes_the_loop(rclpy_session):
    r = pipeline._run(100.0, 2.0, lockstep=False, warmup=1.0, relays=True)
    # every relay spins its executor (its 1 Hz diagnostics status arrives) ...
    assert r['nodes_reporting'] == sorted(NODES)
    assert set(r['cpu_share']) == set(NODES)
    # ... and the traction relay answers each state with a command carrying its stamp
    assert r['cycles'] > 0
    assert math.isfinite(r['latency_p50_ms']) and r['latency_p50_ms'] > 0.0
    assert r['latency_p99_ms'] >= r['latency_p50_ms']
