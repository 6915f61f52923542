"""``node_common.set_realtime_priority`` puts every thread of a process under SCHED_FIFO, or
refuses with a reason and leaves all of them at normal scheduling. Run in a child process, so
the test session's own scheduling is never touched. It is opt-in: the declared default and every
shipped params file leave the scheduling alone (a SCHED_FIFO node starves every normal process
on a busy machine, ``ros2`` tools and other nodes included)."""

import json
import os
import shutil
import subprocess
import sys

import pytest
import yaml

from rover_control.model.resources import node_config
from rover_control.ros.node_common import REALTIME_PRIORITY

# the children inherit this process's scheduling: on the `realtime` worker it is the normal
# policy (the other one runs SCHED_IDLE, test/conftest.py)
pytestmark = pytest.mark.realtime

CHILD = r'''
import json, os, threading, time
from rover_control.ros.node_common import set_realtime_priority
stop = threading.Event()
workers = [threading.Thread(target=stop.wait) for _ in range(3)]
for w in workers:
    w.start()
refused = set_realtime_priority(PRIORITY)
late = threading.Thread(target=stop.wait)   # started after: inherits from the main thread
late.start()
policies = {t: os.sched_getscheduler(int(t)) for t in os.listdir('/proc/self/task')}
prios = {t: os.sched_getparam(int(t)).sched_priority for t in policies}
stop.set()
print(json.dumps({'refused': refused, 'policies': policies, 'prios': prios,
                  'fifo': os.SCHED_FIFO, 'other': os.SCHED_OTHER}))
'''


def _child(priority: int, prefix=()) -> dict:
    out = subprocess.run([*prefix, sys.executable, '-c', CHILD.replace('PRIORITY', str(priority))],
                         capture_output=True, text=True, timeout=60, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_every_thread_is_switched_or_none_is():
    r = _child(7)
    policies = set(r['policies'].values())
    assert len(r['policies']) >= 5           # main, three workers, the late one
    if r['refused'] is None:
        assert policies == {r['fifo']}
        assert set(r['prios'].values()) == {7}
    else:                                    # e.g. not root and no rtprio limit
        assert 'SCHED_FIFO 7 refused' in r['refused']
        assert policies == {r['other']}
    if os.geteuid() == 0:
        assert r['refused'] is None, r['refused']


def test_zero_leaves_the_scheduling_alone():
    r = _child(0)
    assert r['refused'] is None
    assert set(r['policies'].values()) == {r['other']}


@pytest.mark.skipif(shutil.which('setpriv') is None, reason='needs util-linux setpriv')
def test_refused_without_the_right():
    """Without CAP_SYS_NICE (dropped from the bounding set; the rtprio limit is 0) the request
    is refused with a reason, and no thread is left switched."""
    r = _child(7, prefix=['setpriv', '--bounding-set=-sys_nice'])
    if r['refused'] is None:
        pytest.skip('this machine grants SCHED_FIFO without CAP_SYS_NICE (rtprio limit > 0)')
    assert 'SCHED_FIFO 7 refused' in r['refused']
    assert set(r['policies'].values()) == {r['other']}


def test_off_by_default_and_in_every_shipped_params_file():
    assert REALTIME_PRIORITY.default == 0
    found = 0
    for path in sorted(node_config('plant').parent.glob('*.yaml')):
        for section in (yaml.safe_load(path.read_text()) or {}).values():
            if isinstance(section, dict) and 'ros__parameters' in section:
                values = section['ros__parameters']
                if 'realtime_priority' in values:
                    found += 1
                    assert values['realtime_priority'] == 0, path.name
    assert found >= 2      # the plant's and the traction controller's
