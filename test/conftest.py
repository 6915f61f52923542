"""Shared fixtures. DDS hygiene: this test session holds a ROS_DOMAIN_ID no other run on the
machine holds, discovery stays on localhost, and every process a test starts is stopped by PID
in a finally block (the ``processes`` fixture).

No full garbage collection during a test, one after each test that talks to nodes instead: the
tests record thousands of messages, and a full collection over them stopped this process, the
observer, for 0.26 s in a 150 s probe (beside a 100 Hz ticker process, whose messages stopped
arriving for exactly as long); a 1 s stall in a CI run was most likely the same. The nodes ran
on time and their messages arrived late, which timed tests took for late nodes. Young objects
are still collected as usual."""

import gc
import os

import pytest

from rover_control.tools.launching import claim_ros_domain, ProcessGroup, ros_env

# Before anything initialises rclpy: the whole session (and its children) use this domain.
_DOMAIN = claim_ros_domain()
os.environ.update(ros_env(_DOMAIN.domain_id))

_threshold0, _threshold1, _ = gc.get_threshold()
gc.set_threshold(_threshold0, _threshold1, 1_000_000)   # no automatic full collection


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Two pytest-xdist groups (``make test``: ``-n 2 --dist loadgroup``, one group per worker):
    the ``realtime`` tests, one after another, and the rest (pytest.ini)."""
    for item in items:
        group = 'realtime' if item.get_closest_marker('realtime') else 'background'
        item.add_marker(pytest.mark.xdist_group(group))


_background = []      # set once this worker has made itself background


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """On a worker of a two-worker run, the first test that is not ``realtime`` makes that
    worker (and so its children) a background process for good, before its fixtures start
    anything: SCHED_IDLE, which runs only on CPU time nothing else wants (nice 19 where the
    policy is not available). The other worker runs the real-time stacks, whose deadlines a
    CPU-bound neighbour would otherwise eat; the background tests are lock-stepped or pure, so
    this changes only how long they take."""
    if (_background or int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1')) < 2
            or item.get_closest_marker('realtime') is not None):
        return
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        os.setpriority(os.PRIO_PROCESS, 0, 19)
    _background.append(True)


@pytest.fixture(scope='module')
def model():
    """The six-wheel rover description (config/vehicles/rocker_bogie_6w.yaml)."""
    from rover_control.model.description import load_rover
    return load_rover('rocker_bogie_6w')


@pytest.fixture(scope='module')
def qs(model):
    """Its quasi-static model (rover_control.optimization.quasi_static)."""
    from rover_control.optimization.quasi_static import QuasiStaticModel
    return QuasiStaticModel(model)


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
    from rover_control.tools.ros_client import RosClient
    client = RosClient(f'test_client_{os.getpid()}')
    try:
        yield client
    finally:
        client.close()
        gc.collect()    # the full collection held back during the test (module docstring)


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
def params_dir():
    """The directory of the nodes' shipped params files (config/nodes, source checkout)."""
    from rover_control.model.resources import node_config
    return node_config('plant').parent
