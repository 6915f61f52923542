"""The private APIs the package relies on, each used in one place, pinned to the versions in
requirements.txt: an upgrade of rclpy or OSQP fails here first, by name, before anything
subtler breaks.

* ``rover_control/ros/executor.py``: rclpy's wait set (``rclpy_implementation.WaitSet``), the
  entities' ``handle`` objects, ``Subscription._callback_type`` (``takes_message_only``).
* ``rover_control/ros/node_common.py``: ``Node._parameter_overrides`` (an integer override of a
  double parameter is converted before rclpy declares it).
* ``rover_control/optimization/torque_optimizer.py``: OSQP's compiled ``osqp.ext_builtin``
  solver (``OSQPSolver``, ``OSQPSettings``, ``CSC``, ``osqp_set_default_settings``) called
  directly, without the ``osqp.OSQP`` wrapper.
"""

from importlib.metadata import version
import inspect
from pathlib import Path
import re

import pytest

PINS = dict(re.findall(r'^([A-Za-z0-9_.\-]+)(?:\[[^\]]*\])?==(\S+)',
                       (Path(__file__).resolve().parent.parent / 'requirements.txt').read_text(),
                       re.M))


@pytest.mark.parametrize('dist', ['ros-jazzy-rclpy', 'osqp'])
def test_the_installed_version_is_the_pinned_one(dist):
    assert version(dist) == PINS[dist], (
        f'{dist} {version(dist)} installed, {PINS[dist]} pinned: re-check the private APIs '
        'listed in test/test_pinned_apis.py against it, then move the pin')


def test_the_rclpy_internals_are_there():
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.node import Node
    from rclpy.subscription import Subscription
    assert hasattr(rclpy_implementation, 'WaitSet')
    assert {'MessageOnly', 'WithMessageInfo'} <= set(Subscription.CallbackType.__members__)
    assert 'self._callback_type = ' in inspect.getsource(Subscription)
    assert '_parameter_overrides' in Node.__init__.__code__.co_names


def test_the_osqp_extension_is_there():
    from osqp import ext_builtin
    for name in ('OSQPSolver', 'OSQPSettings', 'CSC', 'osqp_set_default_settings'):
        assert hasattr(ext_builtin, name), name
