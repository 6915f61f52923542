"""Whole-stack scenario runs: the figures a user reads are computed from what happened."""

import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from rover_control.tools.scenario import _summary, Scenario, summary_table


@pytest.fixture(scope='module')
def short_run(tmp_path_factory):
    """The five node classes in-process over a 5 cm step at 0.1 m/s (lq with feedforward), run
    by ``rover_scenario --transport inprocess`` in a subprocess (the in-process stack owns
    rclpy; this pytest process may have it initialised for other tests)."""
    out = tmp_path_factory.mktemp('scenario')
    exe = Path(sys.prefix) / 'lib' / 'rover_control' / 'rover_scenario'
    result = subprocess.run([str(exe), '--course', 'flat:0.45,step:0.05,flat:0.6',
                             '--friction', '0.8', '--mode', 'lq', '--speed', '0.1',
                             '--transport', 'inprocess', '--name', 'step', '--out', str(out)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return json.loads((out / 'summary.json').read_text())[0], out


def test_crosses_and_reports_consistent_figures(short_run):
    summary, out = short_run
    assert summary['outcome'] == 'crossed'
    assert summary['distance_m'] == pytest.approx(summary['finish_x_m'], abs=0.1)
    # time: distance at roughly the commanded speed (a step slows it a little)
    assert summary['distance_m'] / summary['time_s'] == pytest.approx(0.1, rel=0.3)
    assert 0.0 < summary['mean_abs_slip'] < 0.2
    assert 0.0 < summary['peak_torque_Nm'] <= 3.0
    assert summary['energy_per_m_J'] > 0.0
    assert summary['contact_angle_rms_deg'] < 5.0
    assert summary['odometry_error_pct'] < 5.0
    assert 0.0 < summary['peak_required_friction'] < 0.8
    assert summary['states_recorded_pct'] == 100.0   # in-process: every state is seen
    nodes = {'plant', 'traction_controller', 'kinematics', 'torque_optimizer',
             'contact_angle_estimator'}
    assert set(summary['cpu_s']) >= nodes


def test_writes_the_csv_and_the_figure(short_run):
    summary, out = short_run
    csv = Path(summary['csv'])
    rows = csv.read_text().splitlines()
    header = rows[0].split(',')
    assert {'t', 'x', 'speed', 'slip_0', 'torque_5', 'angle_est_0', 'angle_true_0'} <= set(header)
    data = np.array([[float(v) for v in r.split(',')] for r in rows[1:]])
    t = data[:, header.index('t')]
    assert np.all(np.diff(t) > 0) and t[-1] - t[0] == pytest.approx(summary['time_s'], abs=0.05)
    png = Path(summary['figure'])
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20000
    text = summary_table([summary])
    assert 'crossed' in text and 'energy (J/m)' in text


def test_rover_scenario_command_runs_the_processes(tmp_path):
    """The console script, end to end with the five processes, on a short level course."""
    exe = Path(sys.prefix) / 'lib' / 'rover_control' / 'rover_scenario'
    result = subprocess.run([str(exe), '--course', 'flat:0.3', '--speed', '0.15',
                             '--friction', '0.8', '--mode', 'speed_pi', '--no-feedforward',
                             '--name', 'short', '--out', str(tmp_path)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())[0]
    assert summary['outcome'] == 'crossed'
    assert (tmp_path / 'short.csv').is_file() and (tmp_path / 'short.png').is_file()
    assert 'outcome' in result.stdout and 'crossed' in result.stdout


def test_bad_course_is_refused_with_a_reason(tmp_path):
    exe = Path(sys.prefix) / 'lib' / 'rover_control' / 'rover_scenario'
    result = subprocess.run([str(exe), '--course', 'wobble:1', '--out', str(tmp_path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'unknown feature' in result.stderr


def test_states_the_recorder_missed_neither_lose_energy_nor_go_unsaid(model):
    """10 s at 100 Hz, 1 N m at 2 rad/s on six wheels (12 W), 1 m travelled: 120 J/m. With
    every other joint_states lost the energy is the same and the summary says half the states
    were recorded."""
    n = 1001
    t = np.linspace(0.0, 10.0, n)
    wheels = np.ones((n, 6))
    tab = {'t': t, 'x': t / 10.0, 'y': np.zeros(n), 'odom_x': t / 10.0, 'odom_y': np.zeros(n),
           'required_friction': np.full(n, 0.3), 'torque': wheels, 'omega': 2.0 * wheels,
           'slip': 0.1 * wheels, 'angle_est': 0.0 * wheels, 'angle_true': 0.0 * wheels,
           'observed': wheels, 'in_contact': wheels,
           'speed': np.full(n, 0.1), 'speed_y': np.where(np.arange(n) % 2, 0.01, -0.01)}
    sc = Scenario(name='synthetic')
    full = _summary(sc, model, tab, 'crossed', 1.0, 10.0)
    assert full['energy_per_m_J'] == pytest.approx(120.0)
    assert full['lateral_to_forward'] == pytest.approx(0.1)   # mean |v_y| / mean |v_x|
    assert full['states_recorded_pct'] == 100.0
    gappy = dict(tab, omega=tab['omega'].copy())
    gappy['omega'][1::2] = np.nan
    half = _summary(sc, model, gappy, 'crossed', 1.0, 10.0)
    assert half['energy_per_m_J'] == pytest.approx(120.0)
    assert half['states_recorded_pct'] == pytest.approx(50.0, abs=0.1)
