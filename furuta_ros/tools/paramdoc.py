"""
The parameter reference (docs/parameters.md), generated from what each node declares.

Each node is built as ``ros2 run`` builds it, with its defaults, and its declared parameters are
read back with their descriptors: name, type, default, read-only, description. So the reference
cannot drift from the code; ``test_compose.py`` regenerates it and compares it with the file.

    python -m furuta_ros.tools.paramdoc > docs/parameters.md
"""

import importlib
import os
import sys
import tempfile

from .graph import private_domain

# node -> (module, class, the start values it needs here: name -> value with {tmp}).
NODES = {
    'plant_simulator': ('plant_simulator', 'PlantSimulator', {}),
    'controller': ('controller', 'ControllerNode', {}),
    'disturbance_injector': ('disturbance_injector', 'DisturbanceInjector', {}),
    'arm_reference': ('arm_reference', 'ArmReferenceNode', {}),
    'recorder': ('recorder', 'Recorder', {'output': '{tmp}/bag'}),
    'replayer': ('replayer', 'Replayer', {'bag': '{tmp}/replayed'}),
    'fake_device': ('fake_device', 'FakeDevice', {'port': '{tmp}/tty'}),
    'hardware_driver': ('hardware_driver', 'HardwareDriver', {'port': '{tmp}/none'}),
}
_TYPE_NAMES = {1: 'bool', 2: 'integer', 3: 'double', 4: 'string', 7: 'integer[]',
               8: 'double[]', 9: 'string[]'}


def prepare(name: str, tmp: str):
    """Create what a node needs to start here: the replayer a bag of one state."""
    if name == 'replayer' and not os.path.exists(os.path.join(tmp, 'replayed')):
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState

        from ..bag.writer import BagWriter
        from ..core.contract import STATE_TOPIC, TOPIC_TYPES
        writer = BagWriter(os.path.join(tmp, 'replayed'))
        writer.add_topic(STATE_TOPIC, TOPIC_TYPES[STATE_TOPIC])
        writer.write(STATE_TOPIC, serialize_message(JointState()), 1)
        writer.close()


def declared(name: str, tmp: str, domain_id: int) -> dict:
    """Build node ``name`` on ``domain_id``; return {parameter: (type, value, read_only, doc)}."""
    import rclpy
    module, class_name, start = NODES[name]
    prepare(name, tmp)
    args = ['--ros-args'] + [item for key, value in start.items()
                             for item in ('-p', f'{key}:={value.format(tmp=tmp)}')]
    rclpy.init(args=args, domain_id=domain_id)  # the node classes take the default context
    try:
        node = getattr(importlib.import_module(f'furuta_ros.nodes.{module}'), class_name)()
        found = {}
        for parameter, value in node._parameters.items():
            descriptor = node.describe_parameter(parameter)
            found[parameter] = (_TYPE_NAMES.get(descriptor.type, str(descriptor.type)),
                                value.value, descriptor.read_only, descriptor.description)
        close = getattr(node, 'close', None)
        if close is not None:
            close()
        node.destroy_node()
        return found
    finally:
        rclpy.try_shutdown()


def _value(value):
    if isinstance(value, str):
        return f'`{value!r}`' if value else "`''`"
    if hasattr(value, '__len__'):
        items = [f'{v:g}' if isinstance(v, float) else repr(v) for v in value]
        return '`[' + ', '.join(items) + ']`'
    return f'`{value:g}`' if isinstance(value, float) else f'`{value}`'


def render(by_node: dict) -> str:
    """Return the Markdown reference for {node: declared(node)}."""
    lines = ['# Parameter reference', '',
             'Generated from what each node declares (`python -m furuta_ros.tools.paramdoc > '
             'docs/parameters.md`; `test_compose.py` checks it is current). Defaults are the '
             "node's own, before any parameter file; the launch files and `furuta-ros run` add "
             'the files of `config/` (docs/ros2.md: the parameter precedence). Read-only '
             'parameters are read at start; the others may change with `ros2 param set`.', '']
    for name, parameters in by_node.items():
        start = NODES[name][2]
        lines += [f'## {name}', '', '| parameter | type | default | changes | description |',
                  '|---|---|---|---|---|']
        for parameter, (kind, value, read_only, description) in sorted(parameters.items()):
            if parameter == 'use_sim_time':
                continue
            shown = 'set at start' if parameter in start else _value(value)
            lines.append(f'| `{parameter}` | {kind} | {shown} | '
                         f'{"read-only" if read_only else "runtime"} | '
                         f'{_cell(description)} |')
        lines.append('')
    return '\n'.join(lines)


def _cell(text):
    """Return ``text`` on one line with its pipes escaped, as a Markdown table cell."""
    return ' '.join(text.replace('|', '\\|').split())


def reference() -> str:
    """Build every node in a scratch directory; return the reference."""
    with tempfile.TemporaryDirectory() as tmp, private_domain() as domain_id:
        return render({name: declared(name, tmp, domain_id) for name in NODES})


if __name__ == '__main__':
    sys.stdout.write(reference())
