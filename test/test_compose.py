"""The one composition of the graph (tools/compose.py): precedence, filters, mistakes."""

import importlib
import os

from furuta_ros.core.params import ParameterError
from furuta_ros.tools.compose import hardware_graph, MODEL_PARAMETERS, MODEL_PREFIXES
from furuta_ros.tools.compose import NodeSpec, plant_of, sim_graph
from furuta_ros.tools.graph import private_domain
import pytest
import rclpy
import yaml

pytestmark = pytest.mark.unit


@pytest.fixture(scope='module')
def domain():
    """Lease a domain, discovery on localhost, for the node classes built in this process."""
    with private_domain() as domain_id:
        yield domain_id


def _by_name(nodes):
    return {spec.name: spec for spec in nodes}


def test_explicit_arguments_beat_the_user_file_which_beats_the_scenario(tmp_path):
    user = tmp_path / 'user.yaml'
    user.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'plant': {'gravity_mps2': 9.8}}},
        'plant_simulator': {'ros__parameters': {'rate_hz': 500.0, 'mode': 'lockstep'}},
        'disturbance_injector': {'ros__parameters': {'start_s': 2.0}}}))
    nodes = _by_name(sim_graph('disturbed', 'moreno', 'realtime', duration_s=3.0,
                               params_files=(str(user),)))
    plant = nodes['plant_simulator'].parameters()
    assert plant['mode'] == 'realtime'  # the argument, not the user's file
    assert plant['rate_hz'] == 500.0  # the user's file, not the scenario's 1000
    assert plant['duration_s'] == 3.0  # the argument, not the scenario's 10
    assert plant['plant.gravity_mps2'] == 9.8  # the user's /**, not the reading's 9.81
    assert plant['initial_positions_rad'][1] == pytest.approx(0.5235987755982988)  # scenario
    assert nodes['disturbance_injector'].parameters()['start_s'] == 2.0
    assert nodes['controller'].parameters()['controller_type'] == 'moreno'


def test_a_wildcard_model_parameter_reaches_only_the_nodes_that_declare_it(tmp_path):
    user = tmp_path / 'user.yaml'
    user.write_text('/**:\n  ros__parameters:\n    plant:\n      gravity_mps2: 9.8\n')
    nodes = _by_name(sim_graph('nominal', params_files=(str(user),), record=str(tmp_path / 'b')))
    assert nodes['controller'].parameters()['plant.gravity_mps2'] == 9.8
    for name in ('disturbance_injector', 'recorder'):
        assert not any(key.startswith('plant.') for key in nodes[name].parameters()), name


def test_each_node_gets_one_file_keyed_by_its_name(tmp_path):
    spec = plant_of(sim_graph('disturbed', mode='lockstep'))
    with open(spec.write_parameters(str(tmp_path)), encoding='utf-8') as handle:
        document = yaml.safe_load(handle)
    assert list(document) == ['plant_simulator']
    params = document['plant_simulator']['ros__parameters']
    assert params['mode'] == 'lockstep' and params['plant']['reading'] == 'pendulum_length'


def test_the_hardware_graph_has_the_driver_last_and_the_fake_on_request():
    names = [spec.name for spec in hardware_graph(fake=True)]
    assert names == ['fake_device', 'controller', 'hardware_driver']
    assert plant_of(hardware_graph(port='/dev/x')).parameters()['port'] == '/dev/x'


@pytest.mark.parametrize('call, says', [
    (lambda: sim_graph('nosuch'), "unknown scenario 'nosuch'"),
    (lambda: sim_graph(controller='pid'), "unknown controller 'pid'"),
    (lambda: sim_graph(mode='fast'), "unknown mode 'fast'"),
    (lambda: sim_graph(duration_s=float('inf')), 'duration'),
    (lambda: sim_graph(duration_s=-1.0), 'duration'),
    (lambda: sim_graph(reading='nosuch'), "unknown reading 'nosuch'"),
    (lambda: sim_graph(motor='nosuch'), "unknown motor 'nosuch'"),
    (lambda: sim_graph(extra={'nosuch': {}}), "no node 'nosuch'"),
])
def test_a_composition_mistake_is_a_parameter_error(call, says):
    with pytest.raises(ParameterError, match=says):
        call()


NODE_CLASSES = {
    'plant_simulator': ('plant_simulator', 'PlantSimulator', ()),
    'controller': ('controller', 'ControllerNode', ()),
    'disturbance_injector': ('disturbance_injector', 'DisturbanceInjector', ()),
    'arm_reference': ('arm_reference', 'ArmReferenceNode', ()),
    'recorder': ('recorder', 'Recorder', ('output:={tmp}/bag',)),
    'fake_device': ('fake_device', 'FakeDevice', ('port:={tmp}/tty',)),
    'hardware_driver': ('hardware_driver', 'HardwareDriver', ('port:={tmp}/none',)),
    'replayer': ('replayer', 'Replayer', ('bag:={tmp}/replayed',)),
}


def _prepare(name, tmp_path):
    """Create what a node needs to start: the replayer a bag of one state."""
    if name == 'replayer' and not (tmp_path / 'replayed').exists():
        from furuta_ros.bag.writer import BagWriter
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
        writer = BagWriter(str(tmp_path / 'replayed'))
        writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        writer.write('/joint_states', serialize_message(JointState()), 1)
        writer.close()


@pytest.mark.graph
@pytest.mark.parametrize('name', sorted(NODE_CLASSES))
def test_the_model_parameter_table_is_what_each_node_declares(name, tmp_path, domain):
    """compose.MODEL_PARAMETERS is checked against the nodes themselves, not kept by hand."""
    module_name, class_name, params = NODE_CLASSES[name]
    node_class = getattr(importlib.import_module(f'furuta_ros.nodes.{module_name}'), class_name)
    _prepare(name, tmp_path)
    scheduling = os.sched_getscheduler(0)
    declared = _build(node_class, [p.format(tmp=tmp_path) for p in params], domain)
    assert isinstance(declared, dict), declared
    # A node built in a process of another's (a container) leaves its scheduling alone: the
    # fake device raises its loop's thread from the loop (drive), never from the constructor.
    assert os.sched_getscheduler(0) == scheduling, name
    prefixes = {prefix for prefix in MODEL_PREFIXES
                if any(key.startswith(prefix) for key in declared)}
    assert prefixes == set(MODEL_PARAMETERS.get(name, ())), name


@pytest.mark.graph
def test_the_parameter_reference_is_what_the_nodes_declare():
    """docs/parameters.md is generated from the nodes; regenerate it when a declaration changes."""
    from furuta_ros.tools.paramdoc import reference
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'docs',
                        'parameters.md')
    with open(path, encoding='utf-8') as handle:
        assert handle.read() == reference(), (
            'docs/parameters.md is stale: python -m furuta_ros.tools.paramdoc > '
            'docs/parameters.md')


def test_a_spec_of_explicit_values_needs_no_file(tmp_path):
    spec = NodeSpec('recorder', (), {'output': '/tmp/x', 'custom_data': ['a=b']})
    assert spec.ros_arguments(str(tmp_path))[:2] == ['--ros-args', '--params-file']


def test_remaps_reach_the_command_line(tmp_path):
    nodes = sim_graph(remaps={'controller': (('/joint_states', '/robot/joint_states'),)})
    controller = _by_name(nodes)['controller']
    args = controller.ros_arguments(str(tmp_path))
    assert args[-2:] == ['-r', '/joint_states:=/robot/joint_states']
    assert all('-r' not in spec.ros_arguments(str(tmp_path)) for spec in nodes
               if spec.name != 'controller')


def _build(node_class, params, domain_id):
    """Build a node class with ``name:=value`` parameters; return its parameters or error."""
    from rclpy.exceptions import ParameterException
    args = ['--ros-args'] + [item for p in params for item in ('-p', p)]
    rclpy.init(args=args, domain_id=domain_id)  # the node classes take the default context
    try:
        node = node_class()
        declared = dict(node._parameters)
        close = getattr(node, 'close', None)
        if close is not None:
            close()
        node.destroy_node()
        return declared
    except (ParameterError, ParameterException) as error:
        return error
    finally:
        rclpy.try_shutdown()


def _absurd(parameter):
    kind = parameter.type_
    if kind == parameter.Type.DOUBLE:
        return '1e300'
    if kind == parameter.Type.INTEGER:
        return str(2 ** 62)
    if kind == parameter.Type.DOUBLE_ARRAY:
        return '[' + ','.join(['1e300'] * len(parameter.value)) + ']'
    return None


def absurd_values_accepted(name, tmp_path, domain_id):
    """Return the numeric parameters of node ``name`` that take 1e300 (2**62) at start-up."""
    module_name, class_name, params = NODE_CLASSES[name]
    node_class = getattr(importlib.import_module(f'furuta_ros.nodes.{module_name}'), class_name)
    base = [p.format(tmp=tmp_path) for p in params]
    _prepare(name, tmp_path)
    declared = _build(node_class, base, domain_id)
    assert isinstance(declared, dict), declared
    accepted = []
    for index, (parameter_name, parameter) in enumerate(sorted(declared.items())):
        value = _absurd(parameter)
        if value is None or parameter_name == 'use_sim_time':
            continue
        own = [p.replace('/bag', f'/bag{index}') for p in base]  # a new recorder output
        built = _build(node_class, own + [f'{parameter_name}:={value}'], domain_id)
        if not isinstance(built, Exception):
            accepted.append(parameter_name)
    return accepted


# The builds of one node, each an rclpy init and shutdown, run in a child process of their own:
# after some hundred cycles in one process Fast DDS has hung in a shutdown (its async thread
# and the main thread each at 100 % of a core, for 30 minutes and more). A child that takes
# longer than BUILDS_TIMEOUT_S is killed and run once more; the hang is Fast DDS's, not the
# node's, and a second hang fails the test.
BUILDS_TIMEOUT_S = 240.0
_CHILD = """
import json, pathlib, sys
from test.test_compose import absurd_values_accepted
print(json.dumps(absurd_values_accepted(sys.argv[1], pathlib.Path(sys.argv[2]), int(sys.argv[3]))))
"""


@pytest.mark.graph
@pytest.mark.parametrize('name', sorted(NODE_CLASSES))
def test_every_numeric_parameter_of_every_node_has_a_finite_range(name, tmp_path, domain):
    """1e300 (2**62 for an integer) in any one numeric parameter: refused at start-up."""
    import json
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for attempt in range(2):
        (tmp_path / f'try{attempt}').mkdir()
        try:
            child = subprocess.run(
                [sys.executable, '-c', _CHILD, name, str(tmp_path / f'try{attempt}'),
                 str(domain)], cwd=root, capture_output=True, text=True,
                timeout=BUILDS_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            continue
        assert child.returncode == 0, child.stderr[-3000:]
        accepted = json.loads(child.stdout.strip().splitlines()[-1])
        assert accepted == [], f'{name} accepted absurd values of {accepted}'
        return
    pytest.fail(f'building {name} hung twice for {BUILDS_TIMEOUT_S:g} s (Fast DDS shutdown)')
