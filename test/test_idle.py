"""Idle means still (issue 16): with no command, none yet or none any more, the rover holds.

The five node classes and the plant in-process, lock-stepped (``idle_run.py``, run in two
subprocesses: the in-process stack owns rclpy), both traction modes, on level ground and facing
up a 15 degree incline: at most 5 mm of travel in 60 s of sim time with no command ever sent,
and in the 60 s after 5 s of driving. The estimators must not turn standstill noise into
motion either: no wheel's estimated ground speed above 2 cm/s while idle (the noise floor the
slip ratio's denominator uses, ``TractionParams.speed_floor``). The real-time, separate-process
case of an idle rover is in ``test_fault_volleys.py`` (20 s idle after each volley).
"""

import json
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

CASES = [f'{mode}:{ground}' for mode in ('speed_pi', 'lq') for ground in ('flat', 'slope')]
TRAVEL = 0.005          # m
SPEED_NOISE = 0.02      # m/s


@pytest.fixture(scope='module')
def runs():
    script = Path(__file__).with_name('idle_run.py')
    halves = [CASES[0::2], CASES[1::2]]        # two processes, one per core
    procs = [subprocess.Popen([sys.executable, str(script), *half], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for half in halves]
    results = {}
    try:
        for p in procs:
            out, err = p.communicate(timeout=1800)
            assert p.returncode == 0, err[-3000:]
            for line in out.splitlines():
                r = json.loads(line)
                results[f'{r["mode"]}:{r["ground"]}'] = r
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    return results


@pytest.mark.parametrize('case', CASES)
def test_an_idle_rover_holds_still(runs, case):
    r = runs[case]
    print(case, json.dumps(r))
    never, after = r['never_commanded'], r['after_driving']
    for period in (never, after):
        assert period['span_s'] >= 59.9 and period['samples'] > 5000, period
    assert r['driven_m'] > 0.25, r                 # it did drive (5 s at 0.08 m/s)
    assert never['travel_m'] <= TRAVEL, (case, 'no command ever', never)
    assert after['travel_m'] <= TRAVEL, (case, 'after driving', after)
    for period in (never, after):
        assert period['max_wheel_speed_estimate'] is not None, period
        assert period['max_wheel_speed_estimate'] < SPEED_NOISE, (case, period)
