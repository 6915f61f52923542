"""The full stack on a course, for the vehicle tests: ``rover_scenario --transport inprocess``
(the five nodes lock-stepped in one process) in a subprocess, because the in-process stack owns
rclpy and this pytest process may have it initialised for other tests."""

import json
import subprocess
import sys


def run_course(vehicle: str, course: str, speed: float, tmp_path, name: str,
               friction: float = 0.8, max_time: float = 120.0, args=()) -> dict:
    """The run's summary (``rover_scenario``'s summary.json entry; ``args``: more of its
    options); fails the test with the run's output tail when it did not finish."""
    result = subprocess.run([sys.executable, '-m', 'rover_control.tools.scenario',
                             '--vehicle', vehicle, '--course', course,
                             '--friction', str(friction), '--speed', str(speed),
                             '--max-time', str(max_time), '--transport', 'inprocess',
                             '--name', name, '--out', str(tmp_path), *args],
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())[0]
    print(json.dumps({k: v for k, v in summary.items() if not isinstance(v, (dict, list))}))
    return summary
