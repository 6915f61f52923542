"""rover_bench pipeline's baseline: the messaging-only relays start, spin and answer the plant."""

import math
import subprocess
import sys

from rover_control.tools.bench import pipeline
from rover_control.tools.scenario import NODES


def test_relay_refuses_an_unknown_role():
    out = subprocess.run([sys.executable, '-m', 'rover_control.tools.bench.relay', 'planner'],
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
    # command_timing 'arrival' (the default): the first physics step after a state starts as it
    # goes out, before any answer can come, so an answer acts one 2.5 ms step later at least
    assert r['actuation_delay_p50_ms'] >= 2.5 - 1e-6
    assert r['actuation_delay_p99_ms'] >= r['actuation_delay_p50_ms']
    # cycles over the interval between two plant reports: at most the requested rate (the
    # plant never runs periods back to back to catch up), give or take the stamps' rounding
    assert 0.0 < r['sustained_rate_hz'] <= 100.0 * 1.02
    assert r['overruns'] >= 0


def test_a_rate_is_held_only_without_misses_and_when_sustained():
    ok = {'rate_hz': 250.0, 'missed_fraction': 0.005, 'sustained_rate_hz': 249.0}
    assert pipeline._held(ok)
    assert not pipeline._held({**ok, 'missed_fraction': 0.02})
    assert not pipeline._held({**ok, 'sustained_rate_hz': 240.0})   # overruns cost periods
    assert not pipeline._held({**ok, 'sustained_rate_hz': None})
