"""launch/rover.launch.py names only executables and params files the package has, and builds a
node action for each; with the launch system installed it runs and the five nodes come up."""

import ast
import importlib.util
from pathlib import Path
import sys
import types

import pytest
from test_colcon_install import console_scripts   # the setup.py entry points

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILE = ROOT / 'launch' / 'rover.launch.py'
FIVE = {'plant', 'contact_angle_estimator', 'kinematics', 'traction_controller',
        'torque_optimizer'}


def _nodes_assignment():
    """The NODES tuple of the launch file, read from its syntax tree (nothing imported)."""
    tree = ast.parse(LAUNCH_FILE.read_text())
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign) and any(getattr(t, 'id', '') == 'NODES'
                                                for t in stmt.targets):
            return ast.literal_eval(stmt.value)
    raise AssertionError('no NODES in the launch file')


def _load_launch_module():
    spec = importlib.util.spec_from_file_location('rover_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_executable_and_params_file_it_names_exists():
    nodes = _nodes_assignment()
    executables = [exe for exe, _ in nodes]
    assert set(executables) == FIVE and len(executables) == 5
    assert set(executables) <= set(console_scripts())        # setup.py entry points
    for _, params_file in nodes:
        assert (ROOT / 'config' / 'nodes' / params_file).is_file(), params_file


def test_it_builds_one_node_per_executable_with_its_params_file(monkeypatch):
    """generate_launch_description() against stand-ins of launch / launch_ros that record what
    they are given: every node of the package, its own name, the shared namespace argument,
    output on the screen, and its params file from the installed share directory."""
    made = {'nodes': [], 'arguments': []}

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

    def node(**kwargs):
        made['nodes'].append(kwargs)
        return ('node', kwargs['executable'])

    def argument(name, **kwargs):
        made['arguments'].append(name)
        return ('argument', name)

    stubs = {
        'launch': types.SimpleNamespace(LaunchDescription=lambda actions: list(actions)),
        'launch.actions': types.SimpleNamespace(DeclareLaunchArgument=argument),
        'launch.substitutions': types.SimpleNamespace(LaunchConfiguration=LaunchConfiguration),
        'launch_ros': types.SimpleNamespace(),
        'launch_ros.actions': types.SimpleNamespace(Node=node),
        'ament_index_python.packages': types.SimpleNamespace(
            get_package_share_directory=lambda package: str(ROOT)),   # config/ is beside it
    }
    for name, module in stubs.items():
        monkeypatch.setitem(sys.modules, name, module)
    description = _load_launch_module().generate_launch_description()
    assert made['arguments'] == ['namespace']
    assert ('argument', 'namespace') in description
    assert {n['executable'] for n in made['nodes']} == FIVE
    for n in made['nodes']:
        assert n['package'] == 'rover_control' and n['name'] == n['executable']
        assert n['namespace'].name == 'namespace' and n['output'] == 'screen'
        (params_file,) = n['parameters']
        assert Path(params_file) == ROOT / 'config' / 'nodes' / f'{n["executable"]}.yaml'
        assert Path(params_file).is_file()


def test_it_runs_where_the_launch_system_is_installed(processes, ros, tmp_path):
    """Skipped here (no launch package in the venv): run it under a namespace and see the five
    nodes join the graph there."""
    pytest.importorskip('launch_ros')
    if not hasattr(pytest.importorskip('launch'), 'LaunchService'):
        pytest.skip('no launch package (only the launch/ folder of this checkout)')
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        get_package_share_directory('rover_control')
    except PackageNotFoundError:
        pytest.skip('rover_control is not in the ament index (source the colcon install)')
    code = ('import sys\nfrom launch import LaunchService\n'
            'from launch.actions import IncludeLaunchDescription\n'
            'from launch.launch_description_sources import PythonLaunchDescriptionSource\n'
            'service = LaunchService()\n'
            'service.include_launch_description(IncludeLaunchDescription(\n'
            '    PythonLaunchDescriptionSource(sys.argv[1]),\n'
            "    launch_arguments={'namespace': '/launched'}.items()))\n"
            'sys.exit(service.run())\n')
    processes.start('launch', [sys.executable, '-c', code, str(LAUNCH_FILE)])
    for name in sorted(FIVE):
        assert ros.wait_for_node(f'/launched/{name}', 60.0), processes.logs()
