"""Go to a goal in the plant (issue 20): the six-wheel rover, planned on a B-spline patch and
following the plan with the full stack (``rover_control.tools.goal_run``: the planner and the
follower the path_planner and path_follower nodes wrap, the five nodes and the plant
lock-stepped in one process), sent to a goal 3 m ahead and 1 m to the side, arrives within
0.15 m of it (the plant's truth). The follower stops within 0.05 m on odometry (its
``goal_tolerance``; the default 0.1 m would leave the odometry's error 0.05 m)."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

TOLERANCE = 0.15      # m, true reference point to the goal


def test_the_six_wheel_rover_reaches_a_goal_across_a_bspline_patch(tmp_path):
    course = 'flat:0.3,bspline:random_patch,flat:2'
    result = subprocess.run([sys.executable, '-m', 'rover_control.tools.goal_run',
                             '--vehicle', 'rocker_bogie_6w', '--course', course,
                             '--goal', '3,1', '--goal-tolerance', '0.05', '--out', str(tmp_path)],
                            capture_output=True, text=True, timeout=900)
    summary = json.loads((tmp_path / 'summary.json').read_text())
    print(json.dumps({k: v for k, v in summary.items() if k != 'rejected'}))
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert summary['outcome'] == 'arrived', summary
    assert summary['final_error_m'] <= TOLERANCE, summary
    # it went through the patch, not around it, and along the plan
    assert summary['plan']['length_m'] >= 3.16, summary
    assert summary['tracking_error_m'] < 0.1, summary
    assert (tmp_path / 'goal.png').stat().st_size > 10_000
