"""
The one composition of the node graph, for ``furuta-ros run`` and both launch files.

``sim_graph`` and ``hardware_graph`` return the nodes of a run as ``NodeSpec``s: executable,
parameters, remappings. ``furuta-ros run`` starts them as processes (tools/graph.py), and
``launch/sim.launch.py`` and ``launch/hardware.launch.py`` turn the same specs into launch_ros
``Node`` actions (through ``OpaqueFunction``), so the path a user takes is the path the tests
take.

Parameter precedence, lowest first, the same for every node:

1. the node's declared defaults (its code);
2. the package's files for it: the plant reading (``/**``) and friction, the node's own
   ``config/<node>.yaml``, the reading's motor (simulator) and gains (controller);
3. the scenario file (``config/scenario_<name>.yaml`` or a path);
4. the user's parameter files (``params_file:=``, ``--params-file``), in the order given;
5. explicit arguments (``controller_type:=``, ``mode:=``, ``duration:=``...) and the settings
   the run itself needs (how many subscribers the plant waits for, the lockstep timeouts).

Within one file, its ``/**`` section applies before the node's own section. Each node gets the
result as one parameter file keyed by its name (``NodeSpec.write_parameters``): rcl applies every
``/**`` entry of all files before any node-keyed one, whatever their order, so passing the files
through would let a package default beat the user's ``/**`` file or a launch argument.
"""

from dataclasses import dataclass, field
import math
import os

import yaml

from ..core.controllers import CONTROLLER_TYPES
from ..core.params import config_dir, config_path, load_parameters, ParameterError
from ..core.params import split_parameters
from ..core.plant import plant_reading_file, READINGS

# The model parameters a ``/**`` file gives, and the nodes that declare them.
MODEL_PREFIXES = ('plant.', 'friction.', 'motor.')
# test_compose.py checks this table against what each node declares.
MODEL_PARAMETERS = {'plant_simulator': MODEL_PREFIXES, 'fake_device': MODEL_PREFIXES,
                    'controller': ('plant.', 'friction.'), 'hardware_driver': MODEL_PREFIXES}
MODES = ('realtime', 'lockstep')
PLANTS = ('plant_simulator', 'hardware_driver')
# The QUBE-Servo 2 runs as a reading of its own: its plant for every node, its motor for the
# simulator, its gains for the controller (docs/model.md, "The Quanser QUBE-Servo 2").
QUBE = 'qube_servo2'
RUN_READINGS = READINGS + (QUBE,)


@dataclass
class NodeSpec:
    """
    One node of the graph: its executable (= node name), parameters and remappings.

    :param params_files: parameter files (paths or names in ``config/``), applied in order.
    :param params: explicit values, applied last.
    :param remaps: ``(from, to)`` topic or service remappings.
    """

    name: str
    params_files: tuple = ()
    params: dict = field(default_factory=dict)
    remaps: tuple = ()

    def parameters(self):
        """
        Return the node's parameters after precedence: {dotted name: value}.

        A ``/**`` section's model parameters (``plant.*``, ``friction.*``, ``motor.*``) reach
        only the nodes that declare them: a node refuses parameters it does not have, and a
        user's ``/**`` file is meant for the nodes that model the pendulum.
        """
        values = {}
        for path in self.params_files:
            shared, own = split_parameters(path, self.name)
            values.update({name: value for name, value in shared.items()
                           if self._takes(name)})
            values.update(own)
        values.update(self.params)
        return values

    def _takes(self, name):
        prefix = name.split('.', 1)[0] + '.'
        return prefix not in MODEL_PREFIXES or prefix in MODEL_PARAMETERS.get(self.name, ())

    def write_parameters(self, directory):
        """Write ``parameters()`` as one file keyed by the node's name; return its path."""
        os.makedirs(directory, exist_ok=True)
        path = os.path.join(directory, f'{self.name}.params.yaml')
        document = {self.name: {'ros__parameters': _nest(self.parameters())}}
        with open(path, 'w', encoding='utf-8') as handle:
            yaml.safe_dump(document, handle, default_flow_style=False, sort_keys=True)
        return path

    def ros_arguments(self, directory):
        """Return the ``--ros-args`` part of the node's command line."""
        args = ['--ros-args', '--params-file', self.write_parameters(directory)]
        for source, target in self.remaps:
            args += ['-r', f'{source}:={target}']
        return args


def _nest(flat):
    """Turn dotted names back into the nested mappings of a parameter file."""
    nested = {}
    for name, value in flat.items():
        *heads, leaf = name.split('.')
        level = nested
        for head in heads:
            level = level.setdefault(head, {})
        level[leaf] = list(value) if isinstance(value, tuple) else value
    return nested


def scenario_file(name):
    """Return the parameter file of scenario ``name`` (a name in config/ or a path)."""
    if os.path.isfile(name):
        return name
    try:
        return config_path(f'scenario_{name}.yaml')
    except FileNotFoundError:
        known = sorted(n[len('scenario_'):-len('.yaml')] for n in _config_names('scenario_'))
        raise ParameterError(f'unknown scenario {name!r}: not a file, and not one of '
                             f'{known}') from None


def _config_names(prefix):
    return [n for n in os.listdir(config_dir()) if n.startswith(prefix) and n.endswith('.yaml')]


def reading_files(reading, friction=False, motor=None, plant_file=None):
    """
    Return (plant files for all nodes, the simulator's own, the controller's own).

    :param motor: a ``config/motor_<motor>.yaml`` for the simulator; None: the reading's own
        (the QUBE's 10 V motor, none for Table 1's readings).
    :param plant_file: a plant parameter file (``furuta-ros identify``'s) in place of the
        reading's plant, for every node.
    """
    if reading == QUBE:
        plant, simulator, controller = (('plant_qube_servo2.yaml',), ('motor_qube_servo2.yaml',),
                                        ('controller_qube_servo2.yaml',))
    else:
        if reading not in READINGS:
            raise ParameterError(f'unknown reading {reading!r}: one of {list(RUN_READINGS)}')
        plant, simulator, controller = (plant_reading_file(reading),), (), ()
    if plant_file is not None:
        plant = (config_path(plant_file),)
    if friction:
        plant += ('friction_adams.yaml',)
    if motor is not None:
        simulator = (_named_file('motor', motor),)
    return plant, simulator, controller


def _named_file(kind, name):
    try:
        return config_path(f'{kind}_{name}.yaml')
    except FileNotFoundError:
        known = sorted(n[len(kind) + 1:-len('.yaml')] for n in _config_names(kind + '_'))
        raise ParameterError(f'unknown {kind} {name!r}: one of {known}') from None


def _check(controller, mode, duration_s):
    if controller not in CONTROLLER_TYPES:
        raise ParameterError(f'unknown controller {controller!r}: one of '
                             f'{list(CONTROLLER_TYPES)}')
    if mode not in MODES:
        raise ParameterError(f'unknown mode {mode!r}: one of {list(MODES)}')
    if duration_s is not None and not (isinstance(duration_s, (int, float))
                                       and math.isfinite(duration_s) and duration_s >= 0.0):
        raise ParameterError(f'duration {duration_s!r} must be a finite number of seconds >= 0 '
                             '(0 runs until stopped)')


def sim_graph(scenario='nominal', controller='dual_ann', mode='realtime', duration_s=None,
              reading=READINGS[0], friction=False, motor=None, params_files=(), record=None,
              custom_data=(), extra=None, remaps=None, supervised=False, plant_file=None):
    """
    Return the NodeSpecs of one simulated run, the plant last.

    :param scenario: a ``config/scenario_<name>.yaml`` name or a parameter file path.
    :param duration_s: plant time to run; None: the scenario's; 0: until stopped.
    :param params_files: the user's parameter files, for every node (precedence 4).
    :param record: a bag directory: adds the recorder, which closes the bag once idle.
    :param extra: {node name: {parameter: value}}, applied last of all.
    :param remaps: {node name: ((from, to), ...)}.
    :param supervised: ``furuta-ros run``'s collector also subscribes to /joint_states.
    :param plant_file: a plant parameter file in place of the reading's (reading_files).
    """
    _check(controller, mode, duration_s)
    scenario_path = scenario_file(scenario)
    user = tuple(config_path(path) for path in params_files)
    plant_files, simulator_files, controller_files = reading_files(reading, friction, motor,
                                                                   plant_file)
    lockstep = mode == 'lockstep'
    extra, remaps = extra or {}, remaps or {}
    tracking = bool(load_parameters([scenario_path], 'arm_reference'))
    # Subscribers the plant waits for before its first state: the controller, the first look
    # of the injector (and of the arm reference), the recorder, furuta-ros run's collector.
    readers = 2 + bool(tracking) + bool(record) + bool(supervised)
    plant = {'mode': mode, 'wait_for_subscribers': readers}
    if duration_s is not None:
        plant['duration_s'] = float(duration_s)
    if lockstep:
        plant['command_timeout_s'] = 1.0  # wall time to wait for each answer
    # The controller keeps time by the states' stamps and reads no clock, so it needs no
    # /clock even in lockstep; the injector's and the arm reference's timers run on sim time
    # there, and publish their events ahead (5 s, 2 s of sim time), which a lockstep run can
    # outrun many times over on a busy machine otherwise.
    nodes = [
        NodeSpec('controller', plant_files + ('controller.yaml',) + controller_files
                 + (scenario_path,) + user, {'controller_type': controller}),
        NodeSpec('disturbance_injector', ('disturbance_injector.yaml', scenario_path) + user,
                 {'use_sim_time': lockstep, **({'lookahead_s': 5.0} if lockstep else {})}),
        NodeSpec('plant_simulator', plant_files + simulator_files
                 + ('plant_simulator.yaml', scenario_path) + user, plant),
    ]
    if tracking:
        nodes.insert(1, NodeSpec('arm_reference', (scenario_path,) + user,
                                 {'use_sim_time': lockstep,
                                  **({'lookahead_s': 2.0} if lockstep else {})}))
    if record:
        name = os.path.splitext(os.path.basename(scenario))[0]
        custom = [f'scenario={name}', f'controller={controller}', f'mode={mode}',
                  f'reading={reading}', f'friction={str(friction).lower()}', *custom_data]
        if plant_file is not None:
            custom.append(f'plant={os.path.abspath(plant_file)}')
        # The recorder closes the bag by itself once the stream has stopped: whatever it
        # still had to take from DDS when the plant finished is then in the bag.
        nodes.insert(0, NodeSpec('recorder', user, {
            'output': os.path.abspath(record), 'use_sim_time': lockstep,
            'stop_after_idle_s': 3.0, 'custom_data': custom}))
    return _finish(nodes, extra, remaps)


# The controller on the robot: its model (LQR and the swing-up are designed on it) and gains.
ROBOT_CONTROLLER_FILES = ('plant_armandpl.yaml', 'controller.yaml', 'controller_armandpl.yaml')


def hardware_graph(port='/dev/ttyACM0', controller=None, fake=False, autostart=True,
                   params_files=(), record=None, extra=None, remaps=None, swing_up=False):
    """
    Return the NodeSpecs of a run on the robot (or on ``fake_device``), the driver last.

    :param controller: the controller type; None: the robot's (config/controller_armandpl.yaml).
    :param fake: start ``fake_device`` at ``port`` too.
    :param autostart: the driver configures and activates itself; False leaves it to
        ``ros2 lifecycle set /hardware_driver ...``.
    :param swing_up: the controller swings the pendulum up from hanging (``mode: swingup``)
        and the driver's torque gate opens for a still, hanging pendulum too
        (``torque_gate: catch_or_hanging``); False: torque only inside the catch window.
    """
    if controller is not None:
        _check(controller, 'realtime', None)
    user = tuple(config_path(path) for path in params_files)
    extra, remaps = extra or {}, remaps or {}
    controller_params = {'controller_type': controller} if controller else {}
    driver_params = {'port': port, 'autostart': bool(autostart)}
    if swing_up:
        controller_params['mode'] = 'swingup'
        driver_params['torque_gate'] = 'catch_or_hanging'
    nodes = [
        NodeSpec('controller', ROBOT_CONTROLLER_FILES + user, controller_params),
        NodeSpec('hardware_driver', ('hardware_driver.yaml', 'motor_armandpl.yaml') + user,
                 driver_params),
    ]
    if fake:
        nodes.insert(0, NodeSpec('fake_device', ('fake_device.yaml',) + user, {'port': port}))
    if record:
        nodes.insert(0, NodeSpec('recorder', user, {
            'output': os.path.abspath(record),
            'custom_data': [f'controller={controller or "robot default"}', 'mode=hardware']}))
    return _finish(nodes, extra, remaps)


def _finish(nodes, extra, remaps):
    unknown = sorted((set(extra) | set(remaps)) - {spec.name for spec in nodes})
    if unknown:
        raise ParameterError(f'no node {unknown[0]!r} in this graph')
    for spec in nodes:
        spec.params.update(extra.get(spec.name, {}))
        spec.remaps = tuple(remaps.get(spec.name, ()))
    return nodes


def plant_of(nodes):
    """Return the spec of the plant (simulator or driver) among ``nodes``."""
    return next(spec for spec in nodes if spec.name in PLANTS)
