"""Shared fixtures. DDS hygiene: this test session holds a ROS_DOMAIN_ID no other run on the
machine holds, discovery stays on localhost, and every process a test starts is stopped by PID
in a finally block (the ``processes`` fixture)."""

import os

import pytest

from rover_control.launching import claim_ros_domain, ProcessGroup, ros_env

# Before anything initialises rclpy: the whole session (and its children) use this domain.
_DOMAIN = claim_ros_domain()
os.environ.update(ros_env(_DOMAIN.domain_id))


@pytest.fixture(scope='session')
def ros_domain():
    """The ROS_DOMAIN_ID of this test session."""
    return _DOMAIN.domain_id


@pytest.fixture(scope='session')
def rclpy_session():
    """rclpy initialised once for the session (tests that talk to nodes)."""
    import rclpy
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()


@pytest.fixture
def ros(rclpy_session):
    """A RosClient (what `ros2 topic` / `ros2 param` do), closed after the test."""
    from rover_control.ros_client import RosClient
    client = RosClient(f'test_client_{os.getpid()}')
    try:
        yield client
    finally:
        client.close()


@pytest.fixture
def processes(tmp_path, request):
    """A ProcessGroup whose processes are stopped by PID when the test ends, pass or fail.
    Their logs are printed (shown by pytest on failure)."""
    group = ProcessGroup(tmp_path / 'logs', os.environ)
    try:
        yield group
    finally:
        group.stop_all()
        print(group.logs())


@pytest.fixture(scope='session')
def config_dir():
    """The package's config directory (source checkout)."""
    from rover_control.resources import config_path
    return config_path('plant.yaml').parent
