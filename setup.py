"""ament_python package rover_control: metadata identical to package.xml."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'rover_control'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config/nodes', sorted(glob('config/nodes/*.yaml'))),
        ('share/' + PACKAGE + '/config/vehicles', sorted(glob('config/vehicles/*.yaml'))),
        ('share/' + PACKAGE + '/config/terrains', sorted(glob('config/terrains/*.yaml'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rover_control developers',
    maintainer_email='rover-control@example.org',
    description=('Rough-terrain control for wheeled rovers: wheel-ground contact-angle '
                 'estimation, rocker-bogie kinematics and odometry, slip estimation with LQ '
                 'traction control, quasi-static torque optimisation (OSQP), and a pybullet '
                 'plant standing in for the hardware.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant = rover_sim.plant_node:main',
            'contact_angle_estimator = rover_control.nodes.contact_angle_node:main',
            'kinematics = rover_control.nodes.kinematics_node:main',
            'traction_controller = rover_control.nodes.traction_node:main',
            'torque_optimizer = rover_control.nodes.torque_optimizer_node:main',
            'path_planner = rover_control.nodes.path_planner_node:main',
            'path_follower = rover_control.nodes.path_follower_node:main',
            'rover_bench = rover_control.tools.bench.cli:main',
            'rover_scenario = rover_control.tools.scenario:main',
            'rover_demo = rover_control.tools.demo:main',
            'rover_goal = rover_control.tools.goal_run:main',
        ],
    },
)
