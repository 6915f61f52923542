"""The launch-free environment children get (``rover_control.tools.launching.ros_env``)."""

import os
import subprocess
import sys

from rover_control.tools.launching import ros_env


def test_children_get_the_domain_localhost_discovery_and_udp():
    env = ros_env(42, base={'PATH': '/usr/bin'})
    assert env['ROS_DOMAIN_ID'] == '42'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'
    assert env['PATH'] == '/usr/bin'


def test_a_transport_the_caller_chose_is_kept():
    env = ros_env(42, base={'FASTDDS_BUILTIN_TRANSPORTS': 'DEFAULT'})
    assert env['FASTDDS_BUILTIN_TRANSPORTS'] == 'DEFAULT'


def test_fast_dds_takes_the_setting_without_complaint():
    """Fast DDS reads the variable when rclpy creates its participant, and says so on stderr
    when it does not understand the value (checked: an empty value gives 'Wrong value')."""
    code = ('import rclpy\nrclpy.init()\nn = rclpy.create_node("transport_probe")\n'
            'n.destroy_node()\nrclpy.shutdown()\n')
    done = subprocess.run([sys.executable, '-c', code], env=ros_env(int(os.environ.get(
        'ROS_DOMAIN_ID', '0'))), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert 'FASTDDS_BUILTIN_TRANSPORTS' not in done.stderr, done.stderr
