"""
The ROS user's paths with the real ROS 2 tools.

colcon build, ros2 run, ros2 launch, ros2 param, ros2 lifecycle, ros2 service, Ctrl-C.

Every command is typed as the README gives it, against a ``colcon build`` of a copy of this
tree, on a ROS domain leased for the test with discovery on localhost. These tests skip, and
say why, only where neither a ROS 2 install nor the ros2tools bundle is there (ros2_tools.py).
"""

import json
import math
import os
import re
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from furuta_ros.bag.reader import BagReader
from furuta_ros.core.controllers import load_controller
from furuta_ros.core.motor import MotorParams
from furuta_ros.core.plant import PlantParams
from furuta_ros.core.simulate import Pulse, Scenario, simulate
import numpy as np
import psutil
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .graph_helpers import lease, next_domain, Peer, running
from .ros2_tools import colcon_build, Command, require, ROOT, ros2, ros2_environment
from .ros2_tools import unclean_lines

# One xdist worker for the module: its module-scoped fixture is built once.
pytestmark = [pytest.mark.package, pytest.mark.xdist_group('ros2_cli')]

EXECUTABLES = ('arm_reference', 'container', 'controller', 'disturbance_injector', 'fake_device',
               'furuta-ros', 'hardware_driver', 'plant_simulator', 'recorder', 'replayer')
LOSSLESS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                      reliability=ReliabilityPolicy.RELIABLE)
OBSERVE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                     reliability=ReliabilityPolicy.BEST_EFFORT)
LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                    reliability=ReliabilityPolicy.BEST_EFFORT)
# A requirement for each stop, not a statistic: every node ends within 1 s of SIGINT or
# SIGTERM, and so does a launch after Ctrl-C. Measured on 2 vCPUs: 0.22-0.52 s for a node,
# 0.32-0.37 s for a launch (docs/ros2.md), a margin of 2x over the slowest.
STOP_DEADLINE_S = 1.0
LAUNCH_STOP_DEADLINE_S = 1.0
# The catch of the robot from 10 deg is asserted where the driver's loop delay stays within this
# at p90 (test_hardware_launch_with_the_fake_device_driven_by_ros2_lifecycle).
CATCH_DELAY_P90_S = 0.005
STOP_ROUNDS = int(os.environ.get('FURUTA_STOP_ROUNDS', '1'))  # per signal and node


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Return the environment of a sourced ``colcon build`` of this package."""
    env, why_not = ros2_environment()
    if env is None:
        require(why_not)
    work = tmp_path_factory.mktemp('ws')
    return colcon_build(env, str(work))


@pytest.fixture
def domain_env(workspace):
    """Return the workspace environment on a domain of this test's own."""
    with lease(next_domain()) as held:
        env = dict(workspace, ROS_DOMAIN_ID=str(held.domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        yield env, held.domain_id
        # `ros2 node`, `topic`, `param` start a daemon on the test's domain, which outlives the
        # test: stop it, so no participant of this test stays on a domain the next one leases.
        ros2(env, 'daemon', 'stop', timeout_s=30)


@pytest.fixture
def commands(tmp_path):
    """Start ``ros2`` commands for one test; kill whatever of them is left at its end."""
    started = []

    def start(*args, env, name='command'):
        command = Command(list(args), env, str(tmp_path / f'{name}_{len(started)}.log'),
                          cwd=str(tmp_path))
        started.append(command)
        return command
    yield start
    for command in started:
        command.close()


def test_ros2_pkg_executables_lists_every_node(workspace):
    out = ros2(workspace, 'pkg', 'executables', 'furuta_ros')
    assert out.returncode == 0, out.stderr
    assert sorted(line.split()[1] for line in out.stdout.splitlines()) == sorted(EXECUTABLES)


def test_the_readme_launch_runs_moreno_in_lockstep_and_ends_with_the_plant(
        domain_env, commands, tmp_path):
    """
    README: ros2 launch ... controller_type:=moreno mode:=lockstep scenario:=disturbed.

    The plant starts once the controller and the injector (2 subscribers of /joint_states)
    are matched; this test's reader is counted too (``wait_for_subscribers: 3``), or the
    lockstep run can be 6 s on before a loaded machine matches it.
    """
    env, domain = domain_env
    wait = tmp_path / 'wait.yaml'
    wait.write_text('plant_simulator:\n  ros__parameters:\n    wait_for_subscribers: 3\n')
    peer = Peer(domain)
    states = peer.collect(JointState, '/joint_states', LOSSLESS)
    try:
        launch = commands('ros2', 'launch', 'furuta_ros', 'sim.launch.py',
                          'controller_type:=moreno', 'mode:=lockstep', 'scenario:=disturbed',
                          f'params_file:={wait}', env=env, name='launch')
        deadline = time.monotonic() + 240.0
        while launch.popen.poll() is None and time.monotonic() < deadline:
            peer.spin_for(0.1)
        peer.spin_for(0.5)
        code = launch.wait(1.0)
    finally:
        peer.close()
    log = launch.output()
    assert code == 0, log[-3000:]
    assert unclean_lines(log) == [], log[-3000:]
    assert '[plant_simulator]: done:' in log and 'escalating' not in log
    plant = PlantParams.load()
    reference = simulate(plant, load_controller('moreno', 1e-3, plant),
                         Scenario(duration_s=10.0, disturbances=(Pulse(5.0, 0.1, 0.5),)))
    assert reference.fell  # Moreno falls after the pulse: the time must be the offline one
    state = np.array([(m.position[0], m.position[1], m.velocity[0], m.velocity[1])
                      for m in states])
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in states])
    # The plant waited for this reader: every state from the first, each compared with the
    # offline one of the same stamp.
    index = np.round(stamps * 1000.0).astype(int)
    assert np.array_equal(index, np.arange(index[0], 10001)) and index[0] < 5000, index[:3]
    within = index < len(reference.t)
    offline = reference.state[index[within]]
    assert np.max(np.abs(stamps[within] - reference.t[index[within]])) < 1e-9
    assert np.max(np.abs(state[within][:, [0, 2, 3]] - offline[:, [0, 2, 3]])) < 1e-9
    # The plant wraps q1 to [-pi, pi): compare the angle itself.
    wrapped = np.angle(np.exp(1j * (state[within, 1] - offline[:, 1])))
    assert np.max(np.abs(wrapped)) < 1e-9
    fall = np.nonzero(np.abs(state[:, 1]) > math.pi / 2)[0][0]
    assert abs(stamps[fall] - reference.fall_time_s) < 1e-9


def test_the_qube_launch_records_every_state_and_ends_by_itself(
        domain_env, commands, tmp_path):
    """README: ros2 launch ... reading:=qube_servo2 mode:=lockstep duration:=1.5 record:=true."""
    env, _ = domain_env
    bag = tmp_path / 'qube'
    launch = commands('ros2', 'launch', 'furuta_ros', 'sim.launch.py', 'reading:=qube_servo2',
                      'mode:=lockstep', 'duration:=1.5', 'record:=true', f'bag:={bag}',
                      env=env, name='launch')
    code = launch.wait(240.0)
    log = launch.output()
    assert code == 0, log[-3000:]
    assert unclean_lines(log) == [] and 'escalating' not in log, log[-3000:]
    # Its plant, its 10 V motor and its gains (config/controller_qube_servo2.yaml: 0.05 N m).
    assert 'reading qube_servo2' in log and 'motor 10 V' in log, log[-3000:]
    assert '[controller]: dual_ann (balance) at 1000 Hz nominal, limit 0.05 N m' in log
    with BagReader(str(bag)) as reader:
        assert reader.topics['/joint_states'][1] == 1501  # every state of 1.5 s, and the first
        assert reader.topics['/effort_controller/commands'][1] == 1501


def test_the_launch_runs_an_identified_plant_file(domain_env, commands, tmp_path):
    """
    docs/identification.md: ros2 launch ... sim.launch.py params_file:=.../plant_identified.yaml.

    The file is written by identify's own writer, with a friction level of exactly 0 (a
    plant without pendulum Coulomb friction), for every node of the launch.
    """
    from furuta_ros.analysis.identification import write_plant_file
    from furuta_ros.core.plant import FrictionParams, PlantParams
    env, _ = domain_env
    plant = PlantParams.load('plant_uniform_rods.yaml').with_friction(
        FrictionParams((1e-3, 2e-5), (5e-3, 0.0), (4e-3, 0.0), (0.05, 0.05)))
    identified = tmp_path / 'plant_identified.yaml'
    write_plant_file(plant, {'created': 'now', 'bags': ['bags/excite'],
                             'nominal_files': ['plant_uniform_rods.yaml']}, str(identified))
    bag = tmp_path / 'identified'
    launch = commands('ros2', 'launch', 'furuta_ros', 'sim.launch.py', 'mode:=lockstep',
                      'duration:=1.5', f'params_file:={identified}', 'record:=true',
                      f'bag:={bag}', env=env, name='launch')
    code = launch.wait(240.0)
    log = launch.output()
    assert code == 0, log[-3000:]
    assert unclean_lines(log) == [], log[-3000:]
    assert 'reading identified, friction on' in log, log[-3000:]
    with BagReader(str(bag)) as reader:
        assert reader.topics['/joint_states'][1] == 1501


def _param(env, node, name, timeout_s=30.0):
    # A graph query can miss a node that is up (discovery: ros2tools README, item 10): retry.
    deadline = time.monotonic() + timeout_s
    while True:
        out = ros2(env, 'param', 'get', node, name)
        if out.returncode == 0 or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout.strip().split(': ', 1)[-1].strip()


def _wait_for_node(env, node, timeout_s=60.0):
    _param(env, node, 'use_sim_time', timeout_s)


@pytest.mark.alone
def test_sim_launch_arguments_take_effect_then_ctrl_c(domain_env, commands, tmp_path):
    """Every argument, read back with ros2 param get; param set and service calls; Ctrl-C."""
    env, domain = domain_env
    user = tmp_path / 'mine.yaml'
    user.write_text('/**:\n  ros__parameters:\n    plant:\n      gravity_mps2: 9.80\n'
                    'controller:\n  ros__parameters:\n    dual_ann:\n      f_w: 90.0\n')
    bag = tmp_path / 'bag'
    launch = commands('ros2', 'launch', 'furuta_ros', 'sim.launch.py', 'controller_type:=sign',
                      'mode:=realtime', 'scenario:=disturbed', 'reading:=point_mass',
                      'motor:=qube_servo2', 'friction:=true', f'params_file:={user}',
                      'duration:=0', 'record:=true', f'bag:={bag}', env=env, name='launch')
    _wait_for_node(env, '/plant_simulator')
    _wait_for_node(env, '/controller')
    assert _param(env, '/controller', 'controller_type') == 'sign'
    assert _param(env, '/plant_simulator', 'mode') == 'realtime'
    assert _param(env, '/plant_simulator', 'plant.reading') == 'point_mass'
    assert _param(env, '/plant_simulator', 'motor.enabled') == 'True'
    assert _param(env, '/plant_simulator', 'friction.enabled') == 'True'
    assert _param(env, '/plant_simulator', 'duration_s') == '0.0'
    assert _param(env, '/disturbance_injector', 'start_s') == '5.0'  # the scenario's
    # params_file beats the scenario and the package's files, for /** and node keys alike.
    assert _param(env, '/plant_simulator', 'plant.gravity_mps2') == '9.8'
    assert _param(env, '/controller', 'plant.gravity_mps2') == '9.8'
    assert _param(env, '/controller', 'dual_ann.f_w') == '90.0'
    assert _param(env, '/recorder', 'output') == str(bag)

    out = ros2(env, 'param', 'set', '/controller', 'max_torque_nm', '0.01')
    assert out.returncode == 0 and 'successful' in out.stdout.lower(), out.stdout
    refused = ros2(env, 'param', 'set', '/controller', 'dual_ann.kv', '0.0')
    assert 'Setting parameter failed' in refused.stderr, refused.stdout + refused.stderr
    assert _param(env, '/controller', 'dual_ann.kv') == '1.0'
    # A gain: sign's corrective term is U2 = sign_gain * sign(r), eq. (48).
    out = ros2(env, 'param', 'set', '/controller', 'dual_ann.sign_gain', '2.5')
    assert out.returncode == 0 and 'successful' in out.stdout.lower(), out.stdout
    peer = Peer(domain)
    try:
        # Subscriptions made after the changes see only what was published after them (the
        # publishers are volatile); a backlog in this test process cannot mix in older ones.
        newest = peer.collect(Float64MultiArray, '/effort_controller/commands', LATEST)
        internals = peer.collect(Float64MultiArray, '/controller/internals', LATEST)
        assert peer.wait_matched('/effort_controller/commands', 1, 30.0)
        assert peer.wait_matched('/controller/internals', 1, 30.0)
        assert peer.wait_until(lambda: len(newest) >= 50 and len(internals) >= 50, 30.0)
        assert max(abs(m.data[0]) for m in newest) <= 0.01
        names = internals[0].layout.dim[0].label.split(',')
        u_cor = {abs(m.data[names.index('u_cor')]) for m in internals}
        assert u_cor <= {2.5, 0.0} and 2.5 in u_cor, u_cor
    finally:
        peer.close()
    _reset_succeeds(env, '/controller/reset', '/plant_simulator/reset')
    log = _ctrl_c_ends_cleanly(launch)
    assert '[recorder]: closed' in log and (bag / 'metadata.yaml').is_file()


def _component(env, *args, timeout_s=60.0):
    """``ros2 component ARGS``, again while the CLI has not yet seen the container (item 10)."""
    deadline = time.monotonic() + timeout_s
    while True:
        out = ros2(env, 'component', *args)
        if 'Unable to find container' not in out.stdout + out.stderr or (
                time.monotonic() > deadline):
            return out
        time.sleep(0.5)


def test_ros2_component_loads_lists_and_unloads_nodes_in_the_container(domain_env, commands):
    """The container under ``ros2 run``, driven by ``ros2 component`` as a container is."""
    env, _ = domain_env
    container = commands('ros2', 'run', 'furuta_ros', 'container', '--ros-args', '-r',
                         '__node:=furuta_container', env=env, name='container')
    _wait_for_node(env, '/furuta_container')
    out = _component(env, 'load', '/furuta_container', 'furuta_ros',
                     'furuta_ros::ControllerNode', '-p', 'controller_type:=lqr')
    assert ("Loaded component 1 into '/furuta_container' container node as '/controller'"
            in out.stdout), out.stdout + out.stderr
    assert _param(env, '/controller', 'controller_type') == 'lqr'
    listed = _component(env, 'list', '/furuta_container')
    assert listed.stdout.split() == ['1', '/controller'], listed.stdout
    # Refusals carry the node's one line (the CLI capitalises the message's first letter).
    unknown = _component(env, 'load', '/furuta_container', 'furuta_ros', 'furuta_ros::Nope')
    assert 'unknown plugin' in unknown.stderr.lower() and unknown.returncode != 0, unknown
    bad = _component(env, 'load', '/furuta_container', 'furuta_ros',
                     'furuta_ros::PlantSimulator', '-p', 'rate_hz:=-5.0')
    assert 'rate_hz' in bad.stderr and bad.returncode != 0, bad.stdout + bad.stderr
    out = _component(env, 'unload', '/furuta_container', '1')
    assert "Unloaded component 1 from '/furuta_container'" in out.stdout, out.stdout + out.stderr
    assert _component(env, 'list', '/furuta_container').stdout.split() == []
    container.interrupt(signal.SIGINT)
    assert container.wait(10.0) == 0, container.output()
    log = container.output()
    assert unclean_lines(log) == [], log
    assert 'unloaded /controller (uid 1): exit 0' in log and 'done: published=' in log


COMPOSED_LAUNCH = """
from launch import LaunchDescription
from launch_ros.actions import ComposableNodeContainer
from launch_ros.descriptions import ComposableNode


def generate_launch_description():
    nodes = [ComposableNode(package='furuta_ros', plugin='furuta_ros::ControllerNode',
                            name='controller', parameters=[{'controller_type': 'lqr'}]),
             ComposableNode(package='furuta_ros', plugin='furuta_ros::PlantSimulator',
                            name='plant_simulator',
                            parameters=[{'mode': 'lockstep', 'duration_s': 1.0}])]
    return LaunchDescription([ComposableNodeContainer(
        name='furuta_container', namespace='', package='furuta_ros', executable='container',
        composable_node_descriptions=nodes)])
"""


def test_launch_ros_composes_plant_and_controller_into_one_container(
        domain_env, commands, tmp_path):
    """launch_ros's ComposableNodeContainer: both nodes in one process, lockstep, served."""
    env, _ = domain_env
    path = tmp_path / 'composed.launch.py'
    path.write_text(COMPOSED_LAUNCH)
    launch = commands('ros2', 'launch', str(path), env=env, name='launch')
    deadline = time.monotonic() + 120.0
    while 'unloaded /plant_simulator' not in launch.output() and time.monotonic() < deadline:
        time.sleep(0.5)
    log = launch.output()
    assert "Loaded node '/controller'" in log and "Loaded node '/plant_simulator'" in log, log
    done = [line for line in log.splitlines() if '[plant_simulator]: done:' in line]
    assert done and 'periods=1000,' in done[0] and 'served_fraction=1,' in done[0], log
    assert 'unloaded /plant_simulator (uid 2): exit 0' in log
    # The container stops within a node's deadline. The launch takes up to 1 s more: the ROS
    # node launch_ros keeps for loading components spins with timeout_sec=1.0, and its
    # shutdown joins that thread (launch_ros/ros_adapters.py:77 and :88, launch_ros 0.26.6).
    pid = int(re.search(r'\[container-1\]: process started with pid \[(\d+)\]', log).group(1))
    sent = launch.interrupt(signal.SIGINT)
    while running(pid) and time.monotonic() - sent < 10.0:
        time.sleep(0.002)
    container_took = time.monotonic() - sent
    code = launch.wait(30.0)
    launch_took = time.monotonic() - sent
    log = launch.output()
    assert code == 0 and unclean_lines(log) == [], log[-3000:]
    assert container_took < STOP_DEADLINE_S, (container_took, log[-2000:])
    assert launch_took < LAUNCH_STOP_DEADLINE_S + 1.0, (launch_took, log[-2000:])
    assert 'unloaded /controller (uid 1): exit 0' in log
    print(f'Ctrl-C: the container exited after {container_took:.3f} s, the launch after '
          f'{launch_took:.3f} s')


def _lifecycle_set(env, commands, peer, transition):
    """``ros2 lifecycle set /hardware_driver TRANSITION``, the peer spinning meanwhile."""
    command = commands('ros2', 'lifecycle', 'set', '/hardware_driver', transition, env=env,
                       name=transition)
    assert peer.wait_until(lambda: command.popen.poll() is not None, 60.0)
    out = command.output()
    assert command.popen.returncode == 0 and 'Transitioning successful' in out, out


def _reset_succeeds(env, *services):
    for service in services:
        out = ros2(env, 'service', 'call', service, 'std_srvs/srv/Trigger')
        assert out.returncode == 0 and 'success=True' in out.stdout, out.stdout + out.stderr


def _ctrl_c_ends_cleanly(launch):
    """Ctrl-C a launch (SIGINT to its group); assert it ends cleanly in time; return its log."""
    sent = launch.interrupt(signal.SIGINT)
    code = launch.wait(30.0)
    took = time.monotonic() - sent
    log = launch.output()
    assert code == 0, log[-3000:]
    assert unclean_lines(log) == [], unclean_lines(log)
    assert 'process has died' not in log and 'escalating' not in log, log[-3000:]
    assert took < LAUNCH_STOP_DEADLINE_S, (took, log[-2000:])
    print(f'Ctrl-C to exit: {took:.3f} s')
    return log


def _stop_and_measure(command, signum):
    """Stop a ``ros2 run`` as a user does: Ctrl-C to its group, or SIGTERM to the node."""
    if signum == signal.SIGINT:
        sent = command.interrupt(signal.SIGINT)
    else:
        # The node itself, as ros2 launch and `kill PID` do (not its own children: the
        # driver's exchange process is the driver's to stop).
        nodes = psutil.Process(command.popen.pid).children(recursive=False)
        assert nodes, 'ros2 run has no child process'
        sent = time.monotonic()
        for node in nodes:
            node.send_signal(signal.SIGTERM)
    code = command.wait(10.0)
    return code, time.monotonic() - sent, unclean_lines(command.output())


def _run(commands, env, node, *params):
    args = ['ros2', 'run', 'furuta_ros', node]
    if params:
        args += ['--ros-args'] + [item for p in params for item in ('-p', p)]
    return commands(*args, env=env, name=node)


def _sim_group(commands, env, tmp_path, round_name):
    """Plant, controller, injector, arm reference and recorder, running at 1 kHz."""
    return {
        'recorder': _run(commands, env, 'recorder', f'output:={tmp_path}/bag_{round_name}'),
        'controller': _run(commands, env, 'controller'),
        'disturbance_injector': _run(commands, env, 'disturbance_injector', 'start_s:=0.5'),
        'arm_reference': _run(commands, env, 'arm_reference'),
        'plant_simulator': _run(commands, env, 'plant_simulator', 'wait_for_subscribers:=2'),
    }


def _hardware_group(commands, env, tmp_path, round_name):
    port = f'{tmp_path}/tty_{round_name}'
    core = os.cpu_count() - 1
    return {
        'fake_device': _run(commands, env, 'fake_device', f'port:={port}',
                            f'cpu_affinity:={core}'),
        'controller': _run(commands, env, 'controller', 'controller_type:=lqr'),
        'hardware_driver': _run(commands, env, 'hardware_driver', f'port:={port}',
                                'autostart:=true', f'cpu_affinity:={core}'),
    }


def _replayer_group(commands, env, tmp_path, round_name):
    bags = sorted(p for p in tmp_path.glob('bag_*') if (p / 'metadata.yaml').is_file())
    return {'replayer': _run(commands, env, 'replayer', f'bag:={bags[0]}', 'loop:=true')}


@pytest.mark.alone
@pytest.mark.parametrize('group, order', [
    (_sim_group, ('disturbance_injector', 'arm_reference', 'controller', 'plant_simulator',
                  'recorder')),
    (_hardware_group, ('controller', 'hardware_driver', 'fake_device')),
])
def test_every_node_stops_cleanly_under_ros2_run(domain_env, commands, tmp_path, group, order):
    """SIGINT (Ctrl-C) and SIGTERM to each node of a running graph: 0, no trace, within 1 s."""
    env, _ = domain_env
    results = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        for round_index in range(STOP_ROUNDS):
            nodes = group(commands, env, tmp_path, f'{signum.name}{round_index}')
            time.sleep(6.0)  # up, matched, and the loops running
            for name in order:
                assert nodes[name].popen.poll() is None, nodes[name].output()[-2000:]
            for name in order:
                results.append((name, signum.name, *_stop_and_measure(nodes[name], signum)))
    for name in order:  # shown with -s: the stops tried and the slowest, per node
        took = [r[3] for r in results if r[0] == name]
        print(f'{name}: {len(took)} stops, slowest {max(took):.3f} s')
    unclean = [r for r in results if r[2] != 0 or r[3] >= STOP_DEADLINE_S or r[4]]
    assert unclean == [], unclean
    if group is _sim_group:  # the replayer, on a bag the recorder wrote above
        for signum in (signal.SIGINT, signal.SIGTERM):
            for round_index in range(STOP_ROUNDS):
                replay = _replayer_group(commands, env, tmp_path, signum.name)['replayer']
                time.sleep(3.0)
                code, took, lines = _stop_and_measure(replay, signum)
                assert (code, lines) == (0, []) and took < STOP_DEADLINE_S, replay.output()


@pytest.mark.parametrize('node, args, says', [
    ('plant_simulator', ['-p', 'rate_hz:=abc'], 'rate_hz'),
    ('plant_simulator', ['--params-file', 'RATE_INT'], 'rate_hz'),
    ('plant_simulator', ['--params-file', 'MALFORMED'], 'not valid YAML'),
    ('plant_simulator', ['-p', 'command_timeout_s:=.inf'], 'command_timeout_s'),
    ('plant_simulator', ['-p', 'duration_s:=.inf'], 'duration_s'),
    ('plant_simulator', ['-p', 'stats_period_s:=.inf'], 'stats_period_s'),
    ('controller', ['-p', 'dual_ann.kv:=0.0'], 'kv'),
    ('controller', ['-p', 'controller_type:=pid'], 'pid'),
    ('hardware_driver', ['-p', 'velocity_estimate:=kalman'], 'velocity_estimate'),
    ('hardware_driver', ['-p', 'observer.torque_noise_nm:=0.0'], 'torque_noise_nm'),
])
def test_a_start_up_mistake_is_one_line_and_exit_2(workspace, tmp_path, node, args, says):
    files = {'RATE_INT': 'plant_simulator:\n  ros__parameters:\n    rate_hz: 1000\n',
             'MALFORMED': 'plant_simulator:\n  ros__parameters:\n    rate_hz: [1000\n'}
    for index, arg in enumerate(args):
        if arg in files:
            path = tmp_path / f'{arg.lower()}.yaml'
            path.write_text(files[arg])
            args[index] = str(path)
    env = dict(workspace, ROS_DOMAIN_ID=str(next_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = ros2(env, 'run', 'furuta_ros', node, '--ros-args', *args)
    lines = [line for line in (out.stdout + out.stderr).splitlines()
             if line.strip() and not line.startswith('[ros2run]')]
    assert out.returncode == 2, (out.returncode, lines)
    assert len(lines) == 1 and says in lines[0], lines


@pytest.mark.parametrize('args, says', [
    (['nosuch'], "unknown scenario 'nosuch'"),
    (['MALFORMED'], 'not valid YAML'),
    (['nominal', '--duration', 'abc'], 'invalid float value'),
    (['nominal', '--duration', '-1'], 'duration'),
    (['nominal', '--duration', 'inf'], 'duration'),
    (['nominal', '--controller', 'pid'], "unknown controller 'pid'"),
    (['nominal', '--params-file', 'missing.yaml'], 'missing.yaml'),
])
def test_a_furuta_ros_run_mistake_is_one_line_and_exit_2(tmp_path, args, says):
    import subprocess
    import sys
    malformed = tmp_path / 'bad.yaml'
    malformed.write_text('plant_simulator:\n  ros__parameters:\n    rate_hz: [1000\n')
    args = [str(malformed) if arg == 'MALFORMED' else arg for arg in args]
    cli = os.path.join(os.path.dirname(sys.executable), 'furuta-ros')
    out = subprocess.run([cli, 'run', *args], capture_output=True, text=True, timeout=60)
    lines = [line for line in (out.stdout + out.stderr).splitlines() if line.strip()]
    if 'invalid float value' in says:  # argparse: its usage line, then the error
        lines = lines[-1:]
    assert out.returncode == 2, (out.returncode, lines)
    assert len(lines) == 1 and says in lines[0], lines


@pytest.mark.alone
def test_hardware_launch_with_the_fake_device_driven_by_ros2_lifecycle(domain_env, commands,
                                                                       tmp_path):
    """
    hardware.launch.py fake:=true autostart:=false with the package's defaults: the robot.

    Upstream's robot emulated (its plant, motor and winding, encoder directions), the
    pendulum held by hand 10 deg from upright, inside the torque gate's window; configure,
    activate: the robot's gains (config/controller_armandpl.yaml, LQR) catch and hold it, on
    the velocities of the driver's observer. The dual ANN (``controller_type:=dual_ann``,
    released at 8 deg) catches it in 2 of 3 launches on this two-core machine, where the loop
    runs at 740-920 Hz: it needs about 700 Hz (test_hardware.py), so it is not asserted here.

    The catch is asserted where the driver's loop answered in time during it: its loop delay
    (from measuring a state to applying the command computed from it, on /diagnostics) at most
    CATCH_DELAY_P90_S at p90. Beyond it the offline chain fails too (test_hardware.run_chain:
    the robot from 10 deg is held within 1 deg with 4 periods of 1.35 ms between measuring and
    applying, not with 5: test_hardware.py, "tolerates_5_ms_of_loop_delay"); on a host that
    slow the rest is asserted and the test skips with the figure.
    """
    env, domain = domain_env
    start_deg = 10.0
    port = tmp_path / 'ttyFURUTA'
    core = os.cpu_count() - 1
    setup = tmp_path / 'setup.yaml'  # the rig of test_hardware_graph.py: one core for both
    setup.write_text(f'fake_device:\n  ros__parameters:\n    cpu_affinity: {core}\n'
                     f'    initial_positions_rad: [0.0, {math.radians(start_deg)}]\n'
                     '    hold_until_torque: true\n'
                     f'hardware_driver:\n  ros__parameters:\n    cpu_affinity: {core}\n')
    launch = commands('ros2', 'launch', 'furuta_ros', 'hardware.launch.py', 'fake:=true',
                      f'port:={port}', 'autostart:=false', f'params_file:={setup}', env=env,
                      name='launch')
    _wait_for_node(env, '/hardware_driver')
    peer = Peer(domain)
    try:
        truth = peer.collect(JointState, '/fake_device/true_state', OBSERVE)
        diagnostics = peer.collect(DiagnosticArray, '/diagnostics')
        _lifecycle_set(env, commands, peer, 'configure')
        assert ros2(env, 'lifecycle', 'get', '/hardware_driver').stdout.startswith('inactive')
        # Watched from before the activation; no other ros2 command runs during the catch
        # (each one is a Python start-up competing with the 1 kHz loops on two cores).
        del truth[:]
        _lifecycle_set(env, commands, peer, 'activate')
        peer.spin_for(8.0)
    finally:
        peer.close()
    assert ros2(env, 'lifecycle', 'get', '/hardware_driver').stdout.startswith('active')
    errors = [math.degrees(abs(math.remainder(m.position[1], 2 * math.pi))) for m in truth]
    assert len(errors) > 400 and errors[0] > start_deg - 1.0, errors[:5]  # held until the push
    assert min(errors) < start_deg - 1.0, errors[::50]  # the first torque released it
    delay_p90 = _device_figure(diagnostics, 'loop_delay_p90_s')
    assert delay_p90 is not None  # recorded while the torque gate was open: the catch
    caught = next((k for k, error in enumerate(errors) if error < 1.0), None)
    held = sorted(errors[caught + 200:]) if caught is not None else [180.0]  # 2 s after it
    print(f'loop delay p90 {delay_p90 * 1e3:.1f} ms; caught '
          f'{"never" if caught is None else f"{caught / 100:.2f} s after activate"}; then '
          f'median {held[len(held) // 2]:.2f} deg, max {held[-1]:.1f} deg')
    _reset_succeeds(env, '/controller/reset', '/hardware_driver/reset')
    log = _ctrl_c_ends_cleanly(launch)
    assert '[hardware_driver]: done:' in log
    if delay_p90 > CATCH_DELAY_P90_S:
        pytest.skip(f"the driver's loop delay reached {delay_p90 * 1e3:.1f} ms at p90 during "
                    f'the catch (over {CATCH_DELAY_P90_S * 1e3:.0f} ms): a host too slow for '
                    "the robot's 1 kHz loop; the catch is not asserted")
    assert caught is not None, (errors[::20], log[-3000:])
    assert len(held) > 300, len(held)
    # Measured: median 0.02-0.03 deg, 0.1-0.2 deg at most (with the firmware's velocities:
    # 0.20 and 1.4).
    assert held[-1] < 15.0 and held[len(held) // 2] < 1.0, errors[::25]


def _device_figure(diagnostics, key):
    """Return the newest value of ``key`` on the driver's device status, as a float, or None."""
    for array in reversed(diagnostics):
        for status in array.status:
            values = {pair.key: pair.value for pair in status.values}
            if status.name.startswith('hardware_driver: device') and key in values:
                return float(values[key])
    return None


# Another builder's copy of upstream's robot, which no node but the emulator is told of: its
# masses, lengths and inertias 5-9 % off config/plant_armandpl.yaml, its motor's resistance
# 10 % and Kt = Ke 7 % off config/motor_armandpl.yaml (the winding's L as upstream's).
DRAWN_ROBOT = {
    'plant': {'arm_mass_kg': 0.0533 * 1.07, 'arm_length_m': 0.06399309 * 0.95,
              'arm_inertia_kgm2': 6.532683e-5 * 1.09, 'pendulum_mass_kg': 0.03149835 * 0.93,
              'pendulum_com_m': 0.08313951 * 1.05, 'pendulum_inertia_kgm2': 1.808875e-6 * 1.08},
    'motor': {'resistance_ohm': 8.0 * 1.10, 'torque_constant_nm_per_a': 0.235 * 0.93,
              'back_emf_constant_vs_per_rad': 0.235 * 0.93},
}
# upstream's friction (config/plant_armandpl.yaml), which the emulator applies
ROBOT_FRICTION = {'viscous_arm': 3e-4, 'coulomb_arm': 8e-3, 'viscous_pendulum': 2e-4}
ROBOT_EXCITATION_S = 35.0


def _section(node, groups):
    lines = [f'{node}:', '  ros__parameters:']
    for group, values in groups.items():
        lines.append(f'    {group}:')
        lines += [f'      {name}: {value!r}' for name, value in values.items()]
    return '\n'.join(lines) + '\n'


def _robot_truth(robot_file):
    """Return DRAWN_ROBOT's identifiable parameters by MOTOR_PARAMETERS name."""
    from furuta_ros.core.refine import BASE_PARAMETERS
    plant = PlantParams.load('plant_armandpl.yaml', robot_file, node_name='fake_device')
    motor = DRAWN_ROBOT['motor']
    gain = 6.25 * motor['torque_constant_nm_per_a'] / motor['resistance_ohm']
    return {**dict(zip(BASE_PARAMETERS, plant.k)), **ROBOT_FRICTION, 'motor_gain': gain,
            'back_emf_damping': 6.25 * gain * motor['back_emf_constant_vs_per_rad']}


@pytest.mark.alone
def test_the_robots_excitation_launch_identifies_a_robot_it_has_not_seen(
        domain_env, commands, tmp_path):
    """
    Record as docs/identification.md says on the robot, fake_device for the robot; identify.

    ``ros2 launch furuta_ros hardware.launch.py fake:=true params_file:=... record:=true``,
    35 s, Ctrl-C: the parameter file is the installed ``config/excitation_armandpl.yaml``
    with a fake_device section that makes the emulated robot DRAWN_ROBOT, so the driver and
    the controller know only the nominal robot and motor. Then ``furuta-ros identify`` on the
    bag, through the motor, with the pendulum weighed (``--nominal`` with its mass and centre
    of mass: they set e = m1 g l1, the scale volts leave open).

    The tolerances hold the record's spread: seven bags (2026-12-23 at 1584e83: six here,
    one through the nodes started one by one, on a host whose driver loop lagged 4-6 ms at
    the median) gave a within 1.8 %, b, c and d within 0.3 %, Kt within 0.06 %, R within
    2.9 % (a margin of 1.7), the arm's Coulomb level within 0.5 % and its viscous friction
    within 3.7 %, the pendulum's within 1.6 %. A bag whose driver latched a fault and held
    zero duty is refused by read_record with the reason. The arm's viscous friction is
    3e-4 N m s/rad behind a back-EMF damping 700 times it, seen only while the motor coasts:
    with the pendulum's encoder offset fitted (a2ace67) it came out +4.4 % alone, +13.2 % in
    a full suite on this two-core host (7.6 of its reported sigma) and +25.5 % in another
    (the suite at b4e22c1): its bias grows with the host's load, so it is printed, and held only
    to its sign (docs/identification.md).
    What makes the motor's scale and the arm's inertia come back: the fit's implicit
    friction (the robot's 0.01 rad/s law) and the excitation's PRBS steps
    (docs/identification.md, "Through the motor").
    """
    from furuta_ros.analysis.identification import read_record
    from furuta_ros.cli import main as cli_main
    env, _ = domain_env
    prefix = ros2(env, 'pkg', 'prefix', 'furuta_ros').stdout.strip()
    excitation = os.path.join(prefix, 'share', 'furuta_ros', 'config',
                              'excitation_armandpl.yaml')
    assert os.path.isfile(excitation), prefix
    robot = tmp_path / 'excitation_on_the_drawn_robot.yaml'
    with open(excitation, encoding='utf-8') as handle:
        robot.write_text(handle.read() + _section('fake_device', DRAWN_ROBOT))
    weighed = tmp_path / 'weighed.yaml'
    weighed.write_text(_section('/**', {'plant': {
        name: DRAWN_ROBOT['plant'][name] for name in ('pendulum_mass_kg', 'pendulum_com_m')}}))
    bag = tmp_path / 'robot_excite'
    launch = commands('ros2', 'launch', 'furuta_ros', 'hardware.launch.py', 'fake:=true',
                      f'port:={tmp_path / "ttyFURUTA"}', f'params_file:={robot}',
                      'record:=true', f'bag:={bag}', env=env, name='launch')
    _wait_for_node(env, '/hardware_driver')
    time.sleep(ROBOT_EXCITATION_S)
    log = _ctrl_c_ends_cleanly(launch)
    assert '[hardware_driver]: done:' in log and '(excitation) at' in log, log[-3000:]
    record = read_record(str(bag))
    # 1 kHz asked; the emulator's and the driver's Python loops share this host's cores, and on
    # a slow host the exchange ran at 640 Hz: the fit takes the device's own periods.
    assert record.volts is not None and len(record.volts) == len(record.t_s) > 15000
    assert np.mean(record.volts == 0.0) > 0.1  # the rests: 1 s in 4 of zero duty
    swing = np.max(np.abs(np.remainder(record.q[:, 1], 2.0 * math.pi) - math.pi))
    assert swing > 0.7, swing  # far enough to show b (b sin^2 q1 in the arm's inertia)
    out = tmp_path / 'identification'
    assert cli_main(['identify', str(bag), '--out', str(out), '--bootstrap', '0',
                     '--no-figures', '--nominal', 'plant_armandpl.yaml', str(weighed)]) == 0
    results = json.loads((out / 'identification.json').read_text())
    truth, estimates = _robot_truth(str(robot)), results['parameters']
    errors = {name: estimates[name]['value'] / value - 1.0 for name, value in truth.items()}
    motor, identified = DRAWN_ROBOT['motor'], results['motor']
    errors['Kt'] = (identified['torque_constant_nm_per_a']['value']
                    / motor['torque_constant_nm_per_a'] - 1.0)
    errors['R'] = identified['resistance_ohm']['value'] / motor['resistance_ohm'] - 1.0
    print({name: f'{100 * error:+.2f} %' for name, error in errors.items()})
    # R: -4.0 %, +1.05 % and +5.2 % in three bags on 12-24, with g and beta off together by
    # the same share (the motor's scale, from the 2 % inertial part of the arm's torque);
    # -1.45, -2.00 and -1.76 % in three with the substeps of long periods (4f237b0).
    tolerances = {'a': 0.05, 'b': 0.02, 'c': 0.02, 'd': 0.02, 'Kt': 0.02, 'R': 0.08,
                  'coulomb_arm': 0.05, 'viscous_pendulum': 0.05}
    assert estimates['viscous_arm']['value'] > 0.0
    assert all(abs(errors[name]) < limit for name, limit in tolerances.items()), errors
    assert results['validation']['verdict'] == 'better than nominal', results['validation']
    assert MotorParams.load(str(out / 'motor_identified.yaml')).gear_ratio == 6.25


@pytest.mark.alone
def test_hardware_launch_swings_the_fake_robot_up_from_hanging(domain_env, commands, tmp_path):
    """
    hardware.launch.py fake:=true swing_up:=true: the robot emulated as it starts, hanging.

    configure runs the self-test (the pulse, the directions); activate, with the pendulum
    hanging still, opens the torque gate (catch_or_hanging); the robot's swing-up gains (rate
    servo behind the 24 V motor) bring the pendulum up and LQR holds it, the arm inside its
    soft limit.
    """
    env, domain = domain_env
    port = tmp_path / 'ttyFURUTA'
    core = os.cpu_count() - 1
    setup = tmp_path / 'setup.yaml'
    setup.write_text(f'fake_device:\n  ros__parameters:\n    cpu_affinity: {core}\n'
                     f'hardware_driver:\n  ros__parameters:\n    cpu_affinity: {core}\n'
                     '    self_test: true\n')
    launch = commands('ros2', 'launch', 'furuta_ros', 'hardware.launch.py', 'fake:=true',
                      f'port:={port}', 'swing_up:=true', 'autostart:=false',
                      f'params_file:={setup}', env=env, name='launch')
    _wait_for_node(env, '/hardware_driver')
    peer = Peer(domain)
    try:
        truth = peer.collect(JointState, '/fake_device/true_state', OBSERVE)
        diagnostics = peer.collect(DiagnosticArray, '/diagnostics')
        assert peer.wait_until(lambda: len(truth) > 10, 30.0)
        _lifecycle_set(env, commands, peer, 'configure')
        peer.spin_for(3.0)  # the pulse's swing dies down: the gate wants a still pendulum
        del truth[:]
        _lifecycle_set(env, commands, peer, 'activate')
        peer.spin_for(12.0)
    finally:
        peer.close()
    errors = [math.degrees(abs(math.remainder(m.position[1], 2 * math.pi))) for m in truth]
    assert len(errors) > 1000 and errors[0] > 170.0, errors[:5]  # hanging at activate
    caught = next((k for k, error in enumerate(errors) if error < 1.0), None)
    assert caught is not None, (errors[::50], launch.output()[-3000:])
    held = sorted(errors[-300:])  # the last 3 s (100 Hz)
    arm = max(abs(m.position[0]) for m in truth)
    print(f'upright {caught / 100:.2f} s after activate; last 3 s: median '
          f'{held[len(held) // 2]:.2f} deg, max {held[-1]:.1f} deg; arm at most {arm:.2f} rad')
    assert held[-1] < 15.0 and held[len(held) // 2] < 1.0, errors[::25]
    assert arm < 2.0 * math.pi
    driver = [status for array in diagnostics for status in array.status
              if status.name == 'hardware_driver: device']
    assert driver and all(status.level != DiagnosticStatus.ERROR for status in driver), [
        status.message for status in driver if status.level == DiagnosticStatus.ERROR]
    log = _ctrl_c_ends_cleanly(launch)
    assert 'self-test passed' in log, log[-3000:]


@pytest.mark.alone
def test_the_self_test_refuses_to_configure_a_robot_wired_the_other_way(
        domain_env, commands, tmp_path):
    """
    The fake robot's pendulum encoder counts the other way; the driver's conventions do not.

    With ``self_test: true`` configure pulses the motor, sees the pendulum swing backwards and
    fails, with the reason in the log: the driver stays unconfigured, activate is not there.
    """
    env, domain = domain_env
    port = tmp_path / 'ttyFURUTA'
    setup = tmp_path / 'setup.yaml'
    setup.write_text('fake_device:\n  ros__parameters:\n    encoder_signs: [1.0, 1.0]\n'
                     'hardware_driver:\n  ros__parameters:\n    self_test: true\n')
    launch = commands('ros2', 'launch', 'furuta_ros', 'hardware.launch.py', 'fake:=true',
                      f'port:={port}', 'autostart:=false', f'params_file:={setup}', env=env,
                      name='launch')
    _wait_for_node(env, '/hardware_driver')
    out = ros2(env, 'lifecycle', 'set', '/hardware_driver', 'configure', timeout_s=60)
    assert 'Transitioning successful' not in out.stdout, out.stdout
    assert ros2(env, 'lifecycle', 'get', '/hardware_driver').stdout.startswith('unconfigured')
    out = ros2(env, 'lifecycle', 'set', '/hardware_driver', 'activate', timeout_s=60)
    assert 'Transitioning successful' not in out.stdout, out.stdout
    log = _ctrl_c_ends_cleanly(launch)
    assert 'configure failed: self-test:' in log and 'pendulum_sign is reversed' in log, (
        log[-3000:])


# docs/ros2.md, "Two computers": what the test puts in place of the page's placeholders (each
# must be on the page, once) and the emulated robot the driver's line talks to.
TWO_COMPUTER_PLACEHOLDERS = ('ROS_DOMAIN_ID=30', '192.168.1.10', '192.168.1.20', '/dev/ttyACM0')
DISCOVERY_VARIABLES = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                       'ROS_DISCOVERY_SERVER', 'ROS_LOCALHOST_ONLY')  # the page sets its own
HELD_AT_DEG = 10.0  # the robot held by hand 10 deg from upright, inside the torque gate's window
TWO_COMPUTERS_S = 15.0
CAUGHT_DEG = 5.0  # let go at 10 deg, caught: 0.01 deg after 15 s (2026-12-24)


def two_computer_commands():
    """Return docs/ros2.md's two-computer block, split at its comments: both, robot, laptop."""
    with open(os.path.join(ROOT, 'docs', 'ros2.md'), encoding='utf-8') as handle:
        section = handle.read().split('## Two computers', 1)[1]
    block = section.split('```sh\n', 1)[1].split('```', 1)[0]
    parts, current = {}, None
    for line in block.splitlines():
        if line.startswith('# '):
            current = next(name for name in ('both', 'robot', 'laptop') if name in line)
            parts[current] = []
        else:
            parts[current].append(line)
    return {name: '\n'.join(lines) + '\n' for name, lines in parts.items()}


def _the_robot_held(port):
    """fake_device on ``port``: the robot, its pendulum held HELD_AT_DEG from upright."""
    return (f'ros2 run furuta_ros fake_device --ros-args -p port:={port} '
            f'-p hold_until_torque:=true '
            f'-p "initial_positions_rad:=[0.0, {math.radians(HELD_AT_DEG)!r}]"\n')


@pytest.mark.alone
def test_the_two_computer_commands_of_the_docs_run_across_two_hosts(workspace, tmp_path):
    """
    docs/ros2.md's robot-and-laptop lines, typed as they are, on two emulated hosts.

    Each host runs the page's shell lines (static peers) against a colcon build; the page's
    placeholders (the domain, the two addresses, the serial port) become the test's own; the
    robot is fake_device, held by hand 10 deg from upright, started before the driver's line.
    The laptop's controller takes the robot's states and commands the robot across the link:
    the robot's LQR catches the pendulum and holds it, and the driver reports no fault.
    """
    from .hosts import Hosts, HostsUnavailable
    parts = two_computer_commands()
    assert set(parts) == {'both', 'robot', 'laptop'}, parts
    page = ''.join(parts.values())
    assert all(page.count(text) == 1 for text in TWO_COMPUTER_PLACEHOLDERS), page
    port = tmp_path / 'ttyACM0'
    try:
        hosts = Hosts('robot', 'laptop').__enter__()
    except HostsUnavailable as error:
        pytest.skip(str(error))
    try:
        with lease(next_domain()) as held:
            own = dict(zip(TWO_COMPUTER_PLACEHOLDERS, (
                f'ROS_DOMAIN_ID={held.domain_id}', hosts.addresses['robot'],
                hosts.addresses['laptop'], str(port))))

            def typed(text):
                for placeholder, value in own.items():
                    text = text.replace(placeholder, value)
                return text
            # The robot (fake_device, a user's own terminal) first; the page's lines after.
            scripts = {'device': typed(parts['both']) + _the_robot_held(port),
                       'robot': f'while [ ! -e {port} ]; do sleep 0.1; done\n'
                       + typed(parts['both']) + typed(parts['robot']),
                       'laptop': typed(parts['both']) + typed(parts['laptop'])}
            env = {k: v for k, v in workspace.items() if k not in DISCOVERY_VARIABLES}
            started = {}
            for name, script in scripts.items():
                (tmp_path / f'{name}.sh').write_text(script)
                log = open(tmp_path / f'{name}.log', 'w', encoding='utf-8')
                started[name] = hosts.popen('laptop' if name == 'laptop' else 'robot',
                                            ['bash', str(tmp_path / f'{name}.sh')],
                                            env=env, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, cwd=str(tmp_path))
            time.sleep(TWO_COMPUTERS_S)
            echo = subprocess.run(hosts.command('robot', ['bash', '-c', typed(parts['both']) + (
                'ros2 topic echo --once --field position /fake_device/true_state '
                'sensor_msgs/msg/JointState')]), env=env, capture_output=True, text=True,
                timeout=60)
            for name in ('laptop', 'robot', 'device'):  # Ctrl-C in each terminal, in turn
                os.killpg(started[name].pid, signal.SIGINT)
                started[name].wait(timeout=30)
    finally:
        hosts.__exit__(None, None, None)
    logs = {name: (tmp_path / f'{name}.log').read_text() for name in started}
    assert all(process.returncode == 0 for process in started.values()), logs
    assert all(unclean_lines(log) == [] for log in logs.values()), logs
    published = re.search(r'done: published=(\d+) commands, \d+ internals, rejected=(\d+)',
                          logs['laptop'])
    assert published and int(published.group(1)) > 1000, logs['laptop'][-3000:]
    done = re.search(r'\[hardware_driver\]: done: .*faults=(\S*)', logs['robot'])
    assert done and done.group(1) == '', logs['robot'][-3000:]
    numbers = re.findall(r'-?\d+\.\d*(?:e[-+]?\d+)?', echo.stdout)  # [q0, q1], as YAML
    assert len(numbers) == 2, (echo.stdout, echo.stderr)
    q1 = float(numbers[1])
    from_upright_deg = math.degrees(abs(math.remainder(q1, 2.0 * math.pi)))
    print(f'two computers: {published.group(1)} commands, pendulum {from_upright_deg:.2f} deg '
          f'from upright after {TWO_COMPUTERS_S:g} s')
    assert from_upright_deg < CAUGHT_DEG, (echo.stdout, logs['robot'][-2000:])  # caught, held
