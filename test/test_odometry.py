"""Odometry where the wheels' kinematics fail: over a wheel-high step, where a wheel pressed
against the step's wall turns without moving the rover as the FK assumes. The kinematics node
integrates the traction controller's body_velocity (IMU-fused, slipping wheels rejected), so
the odometry holds; from the wheels alone it was 9.4% of the distance on this course
(docs/benchmarks.md, "Kinematics"). The full stack lock-stepped in one process
(``stack_runs.run_course``)."""

import pytest
from stack_runs import run_course

pytestmark = pytest.mark.slow


def test_odometry_over_a_wheel_high_step_within_2_percent(tmp_path):
    summary = run_course('rocker_bogie_6w', 'flat:0.5,step:0.12,flat:1.0', 0.055, tmp_path,
                         'step', friction=0.75, args=('--mode', 'speed_pi', '--no-feedforward'))
    assert summary['outcome'] == 'crossed'
    assert summary['odometry_error_pct'] <= 2.0, summary['odometry_error_pct']
