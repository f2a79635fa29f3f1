"""
Launch the controller against the real robot (Armandpl/furuta) or its emulator.

    ros2 launch furuta_ros hardware.launch.py port:=/dev/ttyACM0 controller_type:=dual_ann
    ros2 launch furuta_ros hardware.launch.py fake:=true port:=/tmp/furuta_fake_device

The nodes and their parameters come from furuta_ros.tools.compose.hardware_graph, with the
precedence its module docstring gives. Arguments: port (the serial port; with fake:=true,
where the fake device puts its symlink), controller_type, fake (true: start fake_device too),
autostart (true: the driver configures and activates itself; false: drive it with
``ros2 lifecycle set /hardware_driver ...``), params_file (one more parameter file for every
node), record (true: the recorder writes an MCAP bag) and bag (its path). The pendulum must
hang down when the driver configures: that RESET zeroes the encoders. Ctrl-C ends the launch;
the driver commands zero torque before it exits.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction

ARGUMENTS = (
    ('port', '/dev/ttyACM0', 'serial port (or the fake device symlink)'),
    ('controller_type', 'dual_ann', 'dual_ann, sign, shl, moreno, sicard or lqr'),
    ('fake', 'false', 'true: start fake_device at the port'),
    ('autostart', 'true', 'configure and activate the driver at start'),
    ('params_file', '', 'one more parameter file for every node'),
    ('record', 'false', 'true: record the graph to an MCAP bag (the recorder node)'),
    ('bag', 'furuta_hardware_bag', 'the bag directory'),
)


def _graph(context):
    from furuta_ros.tools.compose import hardware_graph
    from furuta_ros.tools.launch_graph import flag, launch_actions
    arg = context.launch_configurations
    return launch_actions(hardware_graph(
        port=arg['port'], controller=arg['controller_type'], fake=flag(arg['fake'], 'fake'),
        autostart=flag(arg['autostart'], 'autostart'),
        params_files=(arg['params_file'],) if arg['params_file'] else (),
        record=arg['bag'] if flag(arg['record'], 'record') else None))


def generate_launch_description():
    """Return the launch description of the hardware graph."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, default, description in ARGUMENTS] + [OpaqueFunction(function=_graph)])
