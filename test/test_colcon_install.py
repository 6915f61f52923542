"""`colcon build` installs the package the way `ros2 run` expects on a real ROS 2 machine."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_ENTRIES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'config', 'launch',
                   'rover_control', 'rover_sim')


def console_scripts():
    """Executable names declared in setup.py."""
    text = (ROOT / 'setup.py').read_text()
    block = text[text.index("'console_scripts': ["):]
    block = block[:block.index(']')]
    return sorted(line.split('=')[0].strip().strip("'") for line in block.splitlines()[1:]
                  if '=' in line)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'rover_control'
    src.mkdir(parents=True)
    for entry in PACKAGE_ENTRIES:
        path = ROOT / entry
        if path.is_dir():
            shutil.copytree(path, src / entry, ignore=shutil.ignore_patterns('__pycache__'))
        else:
            shutil.copy2(path, src / entry)
    colcon = Path(sys.prefix) / 'bin' / 'colcon'
    result = subprocess.run([str(colcon), 'build', '--base-paths', 'src'], cwd=ws,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return ws


def test_every_executable_is_installed_under_lib_rover_control(workspace):
    lib = workspace / 'install' / 'rover_control' / 'lib' / 'rover_control'
    names = console_scripts()
    assert {'plant', 'kinematics', 'contact_angle_estimator', 'traction_controller',
            'torque_optimizer'} <= set(names)
    for name in names:
        exe = lib / name
        assert exe.is_file() and os.access(exe, os.X_OK), name


def test_ament_index_marker_and_config_are_installed(workspace):
    share = workspace / 'install' / 'rover_control' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'rover_control').is_file()
    assert (share / 'rover_control' / 'package.xml').is_file()
    config = share / 'rover_control' / 'config'
    installed = {str(p.relative_to(config)) for p in config.glob('*/*.yaml')}
    assert installed == {str(p.relative_to(ROOT / 'config'))
                         for p in (ROOT / 'config').glob('*/*.yaml')}
    assert {'nodes/plant.yaml', 'vehicles/rocker_bogie_6w.yaml'} <= installed


def test_launch_file_is_installed_where_ros2_launch_finds_it(workspace):
    launch_dir = workspace / 'install' / 'rover_control' / 'share' / 'rover_control' / 'launch'
    assert (launch_dir / 'rover.launch.py').read_text() == (
        ROOT / 'launch' / 'rover.launch.py').read_text()


def test_installed_plant_starts_and_joins_the_graph(workspace, processes, ros):
    prefix = workspace / 'install' / 'rover_control'
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    env = dict(processes.env)
    env['AMENT_PREFIX_PATH'] = str(prefix)   # what `source install/setup.bash` sets
    env['PYTHONPATH'] = os.pathsep.join([str(site), env.get('PYTHONPATH', '')]).rstrip(':')
    processes.env = env
    # the installed copy, not this checkout, is what runs: config from share/ via ament_index
    probe = subprocess.run(
        [sys.executable, '-c', 'import rover_sim, rover_control.model.resources as r; '
         "print(rover_sim.__file__); print(r.vehicle_path('rocker_bogie_6w'))"],
        env=env, cwd=workspace, capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0, probe.stderr
    module_file, config_file = probe.stdout.split()
    assert module_file.startswith(str(site)) and config_file.startswith(str(prefix / 'share'))
    proc = processes.start('plant', [str(prefix / 'lib' / 'rover_control' / 'plant'),
                                     '--ros-args', '--params-file',
                                     str(prefix / 'share' / 'rover_control' / 'config' /
                                         'nodes' / 'plant.yaml')])
    assert ros.wait_for_node('plant', 30.0), proc.log_text()
    assert proc.running
