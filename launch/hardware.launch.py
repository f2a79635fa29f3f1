"""
Launch the controller against the real robot (Armandpl/furuta) or its emulator.

    ros2 launch furuta_ros hardware.launch.py port:=/dev/ttyACM0
    ros2 launch furuta_ros hardware.launch.py fake:=true port:=/tmp/furuta_fake_device

The nodes and their parameters come from furuta_ros.tools.compose.hardware_graph, with the
precedence its module docstring gives. With ``autostart:=false`` the driver waits for
``ros2 lifecycle set /hardware_driver configure`` (the pendulum must hang down then: that RESET
zeroes the encoders) and ``activate``. Ctrl-C ends the launch; the driver commands zero torque
before it exits. The arguments are listed below (``... hardware.launch.py -s``).
"""

ARGUMENTS = (
    ('port', '/dev/ttyACM0', 'serial port (or the fake device symlink)'),
    ('controller_type', '', "dual_ann, sign, shl, moreno, sicard or lqr; '': the robot's "
                            '(config/controller_armandpl.yaml: lqr)'),
    ('fake', 'false', 'true: start fake_device at the port'),
    ('autostart', 'true', 'configure and activate the driver at start'),
    ('swing_up', 'false', 'true: swing up from hanging, then balance (the torque gate opens '
                          'for a still, hanging pendulum too)'),
    ('params_file', '', 'one more parameter file for every node'),
    ('record', 'false', 'true: record the graph to an MCAP bag (the recorder node)'),
    ('bag', 'furuta_hardware_bag', 'the bag directory'),
)


def _graph(arg):
    from furuta_ros.tools.compose import hardware_graph
    from furuta_ros.tools.launch_graph import files, flag
    return hardware_graph(
        port=arg['port'], controller=arg['controller_type'] or None,
        fake=flag(arg['fake'], 'fake'),
        autostart=flag(arg['autostart'], 'autostart'), params_files=files(arg['params_file']),
        swing_up=flag(arg['swing_up'], 'swing_up'),
        record=arg['bag'] if flag(arg['record'], 'record') else None)


def generate_launch_description():
    """Return the launch description of the hardware graph."""
    from furuta_ros.tools.launch_graph import describe
    return describe(ARGUMENTS, _graph)
