"""
Launch the controller against the real robot (Armandpl/furuta) or its emulator.

    ros2 launch furuta_ros hardware.launch.py port:=/dev/ttyACM0 controller_type:=dual_ann
    ros2 launch furuta_ros hardware.launch.py fake:=true        # fake_device at the port

Arguments: port (the serial port; with fake:=true, where the fake device puts its symlink),
controller_type, fake (true: start fake_device too), autostart (true: the driver configures
and activates itself; false: drive it with `ros2 lifecycle set /hardware_driver ...`),
params_file (one more parameter file, applied last), record and bag (as in sim.launch.py).
The pendulum must hang down when the driver configures: that RESET zeroes the encoders.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

TOPICS = ['/joint_states', '/effort_controller/commands', '/controller/internals',
          '/diagnostics']


def generate_launch_description():
    """Return the launch description of the hardware graph."""
    config = PathJoinSubstitution([FindPackageShare('furuta_ros'), 'config'])
    port = LaunchConfiguration('port')
    params_file = LaunchConfiguration('params_file')
    arguments = [
        DeclareLaunchArgument('port', default_value='/dev/ttyACM0',
                              description='serial port (or the fake device symlink)'),
        DeclareLaunchArgument('controller_type', default_value='dual_ann',
                              description='dual_ann, sign, shl, moreno, sicard or lqr'),
        DeclareLaunchArgument('fake', default_value='false',
                              description='start fake_device at the port'),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='configure and activate the driver at start'),
        DeclareLaunchArgument('params_file',
                              default_value=PathJoinSubstitution([config, 'controller.yaml']),
                              description='one more parameter file, applied last'),
        DeclareLaunchArgument('record', default_value='false',
                              description='record the contract topics to an MCAP bag'),
        DeclareLaunchArgument('bag', default_value='furuta_hardware_bag',
                              description='bag path'),
    ]
    fake = Node(
        package='furuta_ros', executable='fake_device', name='fake_device', output='screen',
        parameters=[PathJoinSubstitution([config, 'fake_device.yaml']), {'port': port}],
        condition=IfCondition(LaunchConfiguration('fake')))
    controller = Node(
        package='furuta_ros', executable='controller', name='controller', output='screen',
        parameters=[PathJoinSubstitution([config, 'controller.yaml']), params_file,
                    {'controller_type': LaunchConfiguration('controller_type')}])
    driver = Node(
        package='furuta_ros', executable='hardware_driver', name='hardware_driver',
        output='screen',
        parameters=[PathJoinSubstitution([config, 'hardware_driver.yaml']),
                    PathJoinSubstitution([config, 'motor_armandpl.yaml']), params_file,
                    {'port': port, 'autostart': LaunchConfiguration('autostart')}])
    recorder = ExecuteProcess(
        cmd=['ros2', 'bag', 'record', '-s', 'mcap', '-o', LaunchConfiguration('bag')] + TOPICS,
        output='screen', condition=IfCondition(LaunchConfiguration('record')))
    return LaunchDescription(arguments + [fake, controller, driver, recorder])
