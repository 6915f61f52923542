"""The five nodes with their shipped params files, for a machine with ROS 2 installed.

    ros2 launch rover_control rover.launch.py
    ros2 launch rover_control rover.launch.py namespace:=/rover1

Each node is started as ``ros2 run rover_control <executable> --ros-args --params-file
share/rover_control/config/nodes/<executable>.yaml`` would start it. The params files are keyed
``/**`` and so apply under any namespace; every node runs on the plant's ``/clock``
(``use_sim_time: true`` in the files). A second simulated rover on the same ROS domain also
needs its own clock topic (each plant is a clock): see the README, "Namespaces".

The imports are inside ``generate_launch_description``, so the file can be read (and its
``NODES`` checked, ``test/test_launch_file.py``) where the launch system is not installed.
"""

PACKAGE = 'rover_control'
# (executable, params file in share/rover_control/config/nodes); the node names are the
# executables'
NODES = (
    ('contact_angle_estimator', 'contact_angle_estimator.yaml'),
    ('kinematics', 'kinematics.yaml'),
    ('torque_optimizer', 'torque_optimizer.yaml'),
    ('traction_controller', 'traction_controller.yaml'),
    ('plant', 'plant.yaml'),
)


def generate_launch_description():
    import os

    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    config = os.path.join(get_package_share_directory(PACKAGE), 'config', 'nodes')
    namespace = LaunchConfiguration('namespace')
    actions = [DeclareLaunchArgument('namespace', default_value='',
                                     description='namespace of every node and topic (but /clock), '
                                     'e.g. /rover1')]
    for executable, params_file in NODES:
        actions.append(Node(package=PACKAGE, executable=executable, name=executable,
                            namespace=namespace, output='screen',
                            parameters=[os.path.join(config, params_file)]))
    return LaunchDescription(actions)
