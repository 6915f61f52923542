"""Parameters as ``ros2 param`` users meet them: an integer where a double is declared is taken
(from a params file and over the SetParameters service), every range is the real one (the
rover's motor limit, not a round number), choices are in the descriptor's constraints."""

import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.parameter import Parameter

from rover_control.model.description import load_rover
from rover_control.ros.node_common import Param, ParamSet

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

MODEL = load_rover('rocker_bogie_6w')


def test_paramset_takes_an_integer_for_a_double(rclpy_session):
    """In this process (no service): a start-up override and a set_parameters call, each an
    integer for a double, become that double; a string choice is refused with a reason."""
    node = rclpy.create_node('paramset_probe', parameter_overrides=[
        Parameter('gain', value=1), Parameter('count', value=3)])
    try:
        params = ParamSet(node, [Param('gain', 0.2, 'a gain', '', 0.0, 5.0),
                                 Param('count', 2, 'a count', '', 0, 10),
                                 Param('mode', 'a', 'a choice', choices=('a', 'b'))])
        gain = node.get_parameter('gain')
        assert gain.type_ == Parameter.Type.DOUBLE and gain.value == 1.0
        assert params.values.gain == 1.0 and isinstance(params.values.gain, float)
        assert node.get_parameter('count').type_ == Parameter.Type.INTEGER   # ints stay ints
        result = node.set_parameters([Parameter('gain', value=4)])[0]
        assert result.successful, result.reason
        assert node.get_parameter('gain').value == 4.0 and isinstance(params.values.gain, float)
        result = node.set_parameters([Parameter('gain', value=6)])[0]    # range still checked
        assert not result.successful and 'out of range' in result.reason.lower()
        assert params.values.gain == 4.0
        result = node.set_parameters([Parameter('mode', value='c')])[0]
        assert not result.successful and 'not one of' in result.reason
        assert node.describe_parameter('mode').additional_constraints == 'one of: a, b'
    finally:
        node.destroy_node()


def test_the_nodes_take_integers_for_doubles_and_advertise_the_real_ranges(
        processes, ros, params_dir, tmp_path):
    """``ros2 param set /traction_controller speed_kp 1`` (an INTEGER over the service) and
    ``speed_kp: 1`` in a params file both give 1.0; ``ros2 param describe`` shows the motor
    limit of the rover config as the torque ranges and the choices as constraints."""
    extra = tmp_path / 'integers.yaml'
    extra.write_text('/**:\n  ros__parameters:\n    speed_kp: 1\n    speed_ki: 2\n')
    processes.start_node('traction_controller',
                         params_files=[params_dir / 'traction_controller.yaml', extra])
    processes.start_node('torque_optimizer', params_files=[params_dir / 'torque_optimizer.yaml'],
                         params={'torque_max': 2})
    for node in ('traction_controller', 'torque_optimizer'):
        assert ros.wait_for_node(node, 30.0), processes.logs()
    got = ros.get_parameters('traction_controller', 'speed_kp', 'speed_ki', timeout=20.0)
    assert got == {'speed_kp': 1.0, 'speed_ki': 2.0}
    assert all(isinstance(v, float) for v in got.values())
    assert ros.get_parameters('torque_optimizer', 'torque_max', timeout=20.0) == {
        'torque_max': 2.0}

    result = ros.set_parameters('traction_controller', speed_kp=0, timeout=20.0)['speed_kp']
    assert result.successful, result.reason               # an INTEGER 0 for the DOUBLE
    assert ros.get_parameters('traction_controller', 'speed_kp')['speed_kp'] == 0.0
    result = ros.set_parameters('traction_controller', speed_kp=1)['speed_kp']
    assert result.successful, result.reason
    assert ros.get_parameters('traction_controller', 'speed_kp')['speed_kp'] == 1.0

    limit = MODEL.wheel_torque_limit
    desc = ros.describe_parameters('traction_controller', 'torque_limit', 'mode', 'speed_kp',
                                   timeout=20.0)
    assert desc['speed_kp'].type == ParameterType.PARAMETER_DOUBLE
    rng = desc['torque_limit'].floating_point_range[0]
    assert (rng.from_value, rng.to_value) == (0.0, limit)
    assert desc['mode'].additional_constraints == 'one of: speed_pi, lq'
    result = ros.set_parameters('traction_controller', torque_limit=limit + 0.5)['torque_limit']
    assert not result.successful and 'out of range' in result.reason.lower()
    result = ros.set_parameters('traction_controller', mode='pid')['mode']
    assert not result.successful and 'not one of' in result.reason

    desc = ros.describe_parameters('torque_optimizer', 'torque_min', 'torque_max', 'objective')
    for name in ('torque_min', 'torque_max'):
        rng = desc[name].floating_point_range[0]
        assert (rng.from_value, rng.to_value) == (-limit, limit)
    assert desc['objective'].additional_constraints.startswith('one of: ')
    assert 'min_friction_ratio' in desc['objective'].additional_constraints


def test_the_torque_ranges_are_the_nodes_own_vehicles(processes, ros, params_dir):
    """With ``vehicle`` set to the five-wheel rover (motor limit 4 N m, the default vehicle's is
    3), a start-up torque_limit of 4 N m is taken and the advertised ranges are its limits:
    the ranges are declared after the vehicle is read, not from the default vehicle."""
    five = load_rover('four_bar_fork_5w').wheel_torque_limit
    assert five > MODEL.wheel_torque_limit
    processes.start_node('traction_controller', name='traction_5w',
                         params_files=[params_dir / 'traction_controller.yaml'],
                         params={'vehicle': 'four_bar_fork_5w', 'torque_limit': five},
                         extra_ros_args=['-r', '__node:=traction_5w'])
    processes.start_node('torque_optimizer', name='optimizer_5w',
                         params_files=[params_dir / 'torque_optimizer.yaml'],
                         params={'vehicle': 'four_bar_fork_5w', 'torque_max': five},
                         extra_ros_args=['-r', '__node:=optimizer_5w'])
    for node in ('traction_5w', 'optimizer_5w'):
        assert ros.wait_for_node(node, 30.0), processes.logs()
    assert ros.get_parameters('traction_5w', 'torque_limit', timeout=20.0) == {
        'torque_limit': five}
    rng = ros.describe_parameters('traction_5w', 'torque_limit',
                                  timeout=20.0)['torque_limit'].floating_point_range[0]
    assert (rng.from_value, rng.to_value) == (0.0, five)
    assert ros.get_parameters('optimizer_5w', 'torque_max', timeout=20.0) == {'torque_max': five}
    rng = ros.describe_parameters('optimizer_5w', 'torque_min',
                                  timeout=20.0)['torque_min'].floating_point_range[0]
    assert (rng.from_value, rng.to_value) == (-five, five)


def test_every_shipped_params_file_sets_only_declared_parameters_to_allowed_values():
    """config/nodes/<node>.yaml against the one declaration of each parameter: a misspelt name
    or an out-of-range value in a shipped file fails here, not at a user's start-up."""
    from rover_control.model.resources import node_parameters
    from rover_control.tools.docs import node_params
    for node, params in node_params().items():
        declared = {p.name: p for p in params}
        values = node_parameters(node)
        assert values, f'config/nodes/{node}.yaml sets nothing'
        for name, value in values.items():
            if name == 'use_sim_time':          # rclpy's own
                assert value is True, (node, name, value)
                continue
            assert name in declared, f'config/nodes/{node}.yaml: {name} is not a parameter'
            p = declared[name]
            if p.is_double and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)            # as ParamSet takes it
            assert p.problem(value) is None, (node, p.problem(value))
