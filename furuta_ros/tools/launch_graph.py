"""
The composed graph (tools/compose.py) as launch_ros actions, for the launch files.

Only the launch files import this module: it needs launch and launch_ros, which a PyPI-wheel
environment without the ROS 2 tools does not have. It uses nothing newer than launch 3.4.0 and
launch_ros 0.26.0 (Jazzy's first releases): ``OpaqueFunction``, ``OnProcessExit``, ``Node``.
"""

import tempfile

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch_ros.actions import Node

from .compose import plant_of


def describe(arguments, compose):
    """
    Return the LaunchDescription of a launch file: its arguments, then the composed graph.

    :param arguments: ``(name, default, description)`` of each launch argument.
    :param compose: ``compose(arguments) -> [NodeSpec]``, called with the arguments' values
        once launch has resolved them.
    """
    declared = [DeclareLaunchArgument(name, default_value=default, description=description)
                for name, default, description in arguments]

    def graph(context):
        return launch_actions(compose(context.launch_configurations))
    return LaunchDescription(declared + [OpaqueFunction(function=graph)])


def files(text):
    """Return a launch argument that names one parameter file as a tuple (empty if unset)."""
    return (text,) if text else ()


def flag(text, name):
    """Return a launch argument's true/false as a bool, or raise ValueError."""
    value = text.strip().lower()
    if value not in ('true', 'false'):
        raise ValueError(f'{name}:={text!r} must be true or false')
    return value == 'true'


def seconds(text, name):
    """Return a launch argument as a float number of seconds, None if empty."""
    text = text.strip()
    if not text:
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f'{name}:={text!r} is not a number of seconds') from None


def launch_actions(nodes):
    """
    Return a Node action per spec, and the handler that ends the launch with the plant.

    Each node gets its parameters after precedence as one file (``NodeSpec.write_parameters``)
    in a fresh temporary directory, as launch_ros does with the dictionaries it is given.
    """
    directory = tempfile.mkdtemp(prefix='furuta_launch_')
    actions = {spec.name: Node(package='furuta_ros', executable=spec.name, name=spec.name,
                               output='screen', parameters=[spec.write_parameters(directory)],
                               remappings=list(spec.remaps))
               for spec in nodes}
    ending = RegisterEventHandler(OnProcessExit(target_action=actions[plant_of(nodes).name],
                                                on_exit=_plant_exited))
    return list(actions.values()) + [ending]


def _plant_exited(event, _context):
    if event.returncode != 0:
        # Launch exits 0 whatever its processes do; an exception makes it exit 1.
        raise RuntimeError(f'{event.action.name} exited with code {event.returncode}')
    return [EmitEvent(event=Shutdown(reason=f'{event.action.name} has ended its run'))]
