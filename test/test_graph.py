"""The node graph over real DDS: real processes, one private ROS domain per test."""

import math
import signal
import time

from builtin_interfaces.msg import Time
from furuta_ros.core.contract import ns_from_stamp
from furuta_ros.core.controllers import load_controller
from furuta_ros.core.metrics import FALL_LIMIT_RAD
from furuta_ros.core.plant import PlantParams
from furuta_ros.core.simulate import Pulse, Scenario, simulate
from furuta_ros.tools.run import run_scenario
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .graph_helpers import next_domain, RESEND_S

pytestmark = pytest.mark.graph

DT = 1e-3


@pytest.fixture
def run_domain():
    """Return a domain for run_scenario, which leases it itself."""
    return next_domain()


def offline(duration_s, disturbances=()):
    plant = PlantParams.load()
    controller = load_controller('dual_ann', DT, plant)
    return simulate(plant, controller, Scenario(duration_s=duration_s,
                                                disturbances=disturbances))


def test_lockstep_through_the_graph_equals_the_offline_simulator(run_domain):
    run = run_scenario('disturbed', mode='lockstep', duration_s=2.0, domain_id=run_domain,
                       extra={'disturbance_injector': {'start_s': 0.5}})
    reference = offline(2.0, (Pulse(0.5, 0.1, 0.5),))
    assert run.states == len(reference.t) == 2001 and run.missing_periods == 0
    assert np.max(np.abs(run.graph.state - reference.state)) < 1e-9
    assert np.max(np.abs(run.graph.commands[:2001] - reference.u)) < 1e-9
    # The plant echoed the pulse it applied: over the periods 0.5 s .. 0.6 s.
    applied = run.graph.effort[1:, 1]  # state k carries the torque of period k - 1
    assert np.array_equal(applied, reference.disturbance[:-1, 1])
    assert not run.fell and all(code == 0 for code in run.exit_codes.values())


def test_swing_up_through_the_graph_equals_the_offline_run(run_domain):
    """Mode swingup (scenario_swingup.yaml): from hanging, caught by dual_ann, as offline."""
    from furuta_ros.core.controllers import make_swingup
    from furuta_ros.core.metrics import swingup_metrics
    run = run_scenario('swingup', mode='lockstep', domain_id=run_domain)
    plant = PlantParams.load()
    controller = make_swingup(load_controller('dual_ann', DT, plant, max_torque_nm=4.0), {},
                              plant)
    reference = simulate(plant, controller, Scenario(
        duration_s=6.0, initial_state=(0.0, math.pi, 0.0, 0.0), fall_limit_rad=math.inf))
    assert run.states == len(reference.t) == 6001 and run.missing_periods == 0
    expected = reference.state.copy()
    expected[:, 1] = (expected[:, 1] + math.pi) % (2.0 * math.pi) - math.pi  # q1 wrapped
    assert np.max(np.abs(run.graph.state - expected)) < 1e-9
    state = run.graph.state
    outcome = swingup_metrics(run.graph.t, state[:, 1], state[:, 3], run.graph.commands[:6001])
    assert outcome['success'] and outcome['time_to_upright_s'] < 3.0
    assert not run.fell and run.metrics['time_to_upright_s'] == outcome['time_to_upright_s']


def test_arm_tracking_through_the_graph_equals_the_offline_run(run_domain):
    """scenario_tracking.yaml: the arm_reference node's sine on /arm_reference, followed."""
    from furuta_ros.core.simulate import ArmReference
    run = run_scenario('tracking', mode='lockstep', duration_s=6.0, domain_id=run_domain)
    plant = PlantParams.load()
    controller = load_controller('dual_ann', DT, plant, arm_lambda=3.0)
    reference = simulate(plant, controller, Scenario(
        duration_s=6.0, arm_reference=ArmReference('sine', 0.5, 0.2, 2.0)))
    assert run.states == len(reference.t) == 6001 and run.missing_periods == 0
    assert np.max(np.abs(run.graph.state - reference.state)) < 1e-9
    assert np.max(np.abs(run.graph.state[:, 0] - reference.q0_d)[reference.t > 5.0]) < 0.3


@pytest.mark.realtime
def test_realtime_graph_balances_from_30_deg(run_domain):
    run = run_scenario('nominal', mode='realtime', duration_s=5.0, domain_id=run_domain)
    assert not run.fell
    assert run.states >= 4900  # every period published (a few may be in flight at the end)
    # Near upright over the last second (median: one VM stall must not decide the test).
    assert np.median(np.abs(run.graph.state[-1000:, 1])) < math.radians(2.0)
    assert run.metrics['settling_time_s'] is not None


def _stamp(seconds):
    return Time(sec=int(seconds), nanosec=int(round((seconds % 1) * 1e9)))


def _state(stamp_s, names=('arm_joint', 'pendulum_joint'), position=(0.0, 0.2),
           velocity=(0.0, 0.0)):
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity))
    msg.header.stamp = _stamp(stamp_s)
    return msg


def test_controller_rejects_malformed_states_and_keeps_running(graph, peer):
    controller = graph.start('controller')
    commands = peer.collect(Float64MultiArray, '/effort_controller/commands')
    pub = peer.node.create_publisher(JointState, '/joint_states', 10)
    assert peer.wait_until(lambda: pub.get_subscription_count() > 0)
    peer.spin_for(0.5)
    for msg in (_state(1.0),
                _state(1.001, position=(0.0, math.nan)),
                _state(1.002, names=('arm_joint',), position=(0.0,), velocity=(0.0,)),
                _state(1.003, position=(0.0, 0.2, 0.3)),
                _state(1.004, velocity=(math.inf, 0.0)),
                _state(0.5),  # stamp going backwards
                _state(1.0),  # duplicate stamp
                _state(1.005)):
        pub.publish(msg)
        peer.spin_for(0.05)
    assert peer.wait_until(lambda: len(commands) >= 2, 5.0)
    peer.spin_for(0.5)
    assert len(commands) == 2  # the first and the last state only
    assert all(math.isfinite(c.data[0]) for c in commands)
    assert controller.poll() is None  # still running
    log = controller.log()
    for reason in ('non-finite', 'must name', 'names but', 'not newer'):
        assert reason in log, reason


def _publishers_matched(peer, *topics_and_types, latched=False):
    """Create publishers in the test's peer; return them once each has a matched reader."""
    from rclpy.qos import DurabilityPolicy, QoSProfile
    qos = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL) if latched else 10
    publishers = [peer.node.create_publisher(kind, topic, qos) for topic, kind in topics_and_types]
    assert peer.wait_until(lambda: all(p.get_subscription_count() > 0 for p in publishers))
    peer.spin_for(0.5)
    return publishers


def test_the_injector_times_events_from_zero_under_sim_time(graph, peer):
    """A first look that missed the plant's first states must not move the pulse late."""
    from rosgraph_msgs.msg import Clock
    graph.start('disturbance_injector', use_sim_time=True, start_s=0.5, lookahead_s=5.0)
    events = peer.collect(JointState, '/disturbance')
    states, clock = _publishers_matched(peer, ('/joint_states', JointState), ('/clock', Clock))
    states.publish(_state(0.3))  # the first state it sees: the 300th of the run
    for k in range(300, 500):
        clock.publish(Clock(clock=Time(sec=0, nanosec=k * 1_000_000)))
        peer.spin_for(0.002)
    assert peer.wait_until(lambda: len(events) >= 2, 10.0)
    starts = [e.header.stamp.sec + e.header.stamp.nanosec * 1e-9 for e in events]
    assert starts[:2] == pytest.approx([0.5, 0.6])


def test_controller_rejects_bad_arm_references_and_keeps_running(graph, peer):
    controller = graph.start('controller')  # dual_ann as printed: arm_lambda 0
    commands = peer.collect(Float64MultiArray, '/effort_controller/commands')
    references, states = _publishers_matched(peer, ('/arm_reference', JointState),
                                             ('/joint_states', JointState), latched=True)
    for names, position in ((['pendulum_joint'], [1.0]), (['arm_joint'], [math.nan]),
                            (['arm_joint'], [0.5])):
        msg = JointState(name=names, position=position)
        msg.header.stamp = _stamp(0.5)
        references.publish(msg)
        peer.spin_for(0.05)
    states.publish(_state(1.0))  # the valid reference is due: refused, as printed r has no e0
    assert peer.wait_until(lambda: len(commands) >= 1, 5.0)
    peer.spin_for(0.3)
    assert controller.poll() is None and math.isfinite(commands[-1].data[0])
    log = controller.log()
    for reason in ('must name arm_joint', 'finite velocity', 'arm reference ignored'):
        assert reason in log, reason


def test_plant_rejects_bad_commands_and_disturbances(graph, peer):
    plant = graph.start('plant_simulator', wait_for_subscribers=1, command_timeout_s=5.0,
                        wait_for_controller=False,
                        initial_positions_rad=[0.0, math.pi])  # hanging: stays finite
    states = peer.collect(JointState, '/joint_states')
    commands = peer.node.create_publisher(Float64MultiArray, '/effort_controller/commands', 10)
    disturbances = peer.node.create_publisher(JointState, '/disturbance', 10)
    assert peer.wait_until(lambda: len(states) > 100)
    for data in ([1.0, 2.0], [], [math.nan]):
        commands.publish(Float64MultiArray(data=data))
        peer.spin_for(0.05)
    # Bytes no Float64MultiArray serialises to (rclpy publishes bytes as they are): plain CDR
    # cut short, and an encapsulation the plant leaves to the middleware, which cannot read it.
    for payload in (b'\x00\x01\x00\x00' + b'\xff' * 20, b'\x12\x34\x56\x78' + b'\x01' * 20):
        commands.publish(payload)
        peer.spin_for(0.05)
    commands.publish(Float64MultiArray(data=[0.3]))
    peer.spin_for(0.05)
    disturbances.publish(JointState(name=['elbow'], effort=[1.0]))
    disturbances.publish(JointState(name=['pendulum_joint'], effort=[0.0]))  # stamp 0: late
    # The valid command reaches the applied effort; beside another test on two cores that
    # took longer than the 0.35 s a fixed wait gave it.
    assert peer.wait_until(lambda: states[-1].effort[0] == pytest.approx(0.3), 10.0)
    peer.spin_for(0.1)
    efforts = np.array([s.effort[0] for s in states])
    assert np.all(np.isfinite(efforts)) and efforts[-1] == pytest.approx(0.3)
    assert plant.poll() is None
    log = plant.log()
    assert 'one torque' in log and 'non-finite' in log and 'unknown joint' in log
    assert 'truncated' in log and 'could not be read' in log
    assert 'late by' in log


@pytest.mark.realtime
def test_killing_the_controller_zeroes_the_torque_within_the_watchdog(graph, peer):
    timeout_s = 0.05
    graph.start('controller', ('controller.yaml',))
    plant = graph.start('plant_simulator', ('plant_simulator.yaml',), wait_for_subscribers=2,
                        command_timeout_s=timeout_s)
    states = peer.collect(JointState, '/joint_states')
    assert peer.wait_until(lambda: len(states) > 1500, 30.0)
    victim = graph.processes[0]
    victim.popen.send_signal(signal.SIGKILL)
    killed_ns = peer.node.get_clock().now().nanoseconds
    # Watchdog + scheduling slack; then wait for 100 states that late, however long the
    # machine takes to deliver them (a fixed spin saw 97 in 0.5 s on a stalled VM).
    after_ns = killed_ns + int((timeout_s + 0.05) * 1e9)

    def stamps():
        return np.array([ns_from_stamp(s.header.stamp) for s in states])
    peer.wait_until(lambda: np.count_nonzero(stamps() > after_ns) > 100, 10.0)
    stamped = stamps()
    arm = np.array([s.effort[0] for s in states])
    assert np.any(arm[stamped < killed_ns] != 0.0)  # it was being controlled
    late = stamped > after_ns
    assert np.count_nonzero(late) > 100 and np.all(arm[late] == 0.0)
    assert plant.poll() is None and 'no fresh command' in plant.log()


def _start_and_wait(process, seconds=60.0):
    deadline = time.monotonic() + seconds
    while process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    return process.poll()


@pytest.mark.parametrize('node,params,message', [
    ('controller', {'dual_ann.lambda': -1.0}, 'lambda'),
    ('controller', {'dual_ann.lamda': 3.0}, 'unknown parameters'),
    ('controller', {'controller_type': 'pid'}, 'pid'),
    ('plant_simulator', {'mode': 'fast'}, 'mode'),
    ('plant_simulator', {'plant.pendulum_mass_kg': 0.0}, 'pendulum_mass_kg'),
    ('disturbance_injector', {'kind': 'sawtooth'}, 'kind'),
    ('controller', {'mode': 'fly'}, 'mode'),
    ('arm_reference', {'kind': 'square'}, 'kind'),
    ('controller', {'mode': 'swingup', 'swingup.catch_deg': 60.0}, 'catch_rad < release_rad'),
    ('hardware_driver', {'realtime_priority': 200}, 'realtime_priority'),
    ('hardware_driver', {'reconnect_backoff_s': [2.0, 1.0]}, 'reconnect_backoff_s'),
    ('hardware_driver', {'command_grace_s': -0.001}, 'command_grace_s'),
    ('fake_device', {'max_step_s': -1.0}, 'max_step_s'),
    ('fake_device', {'cpu_affinity': 4096}, 'cpu_affinity'),
    ('fake_device', {'realtime_priority': 100}, 'realtime_priority'),
    ('hardware_driver', {'cpu_affinity': 4096}, 'cpu_affinity'),
    ('plant_simulator', {'motor.enabled': True, 'motor.resistance_ohm': -8.4}, 'resistance_ohm'),
    ('controller', {'dual_ann.arm_rate_weight': 0.0}, 'arm_rate_weight'),
    ('controller', {'controller_type': 'sicard', 'sicard.torque_scale': 0.0}, 'torque_scale'),
])
def test_invalid_parameters_stop_the_node_with_a_clear_error(graph, node, params, message):
    process = graph.start(node, **params)
    assert _start_and_wait(process) == 2
    log = process.log()
    assert 'invalid parameters' in log and message in log


def _set(peer, name, value):
    kind = ParameterType.PARAMETER_INTEGER if isinstance(value, int) else (
        ParameterType.PARAMETER_DOUBLE)
    field = 'integer_value' if isinstance(value, int) else 'double_value'
    parameter = Parameter(name=name, value=ParameterValue(type=kind, **{field: value}))
    response = peer.call(SetParameters, '/controller/set_parameters',
                         SetParameters.Request(parameters=[parameter]), timeout_s=30.0,
                         resend_after_s=RESEND_S)
    assert response is not None, f'no answer from /controller/set_parameters for {name}'
    return response.results[0]


@pytest.mark.parametrize('mode,accepted', [('balance', False), ('swingup', True)])
def test_the_swing_up_service_works_in_swingup_mode_only(graph, peer, mode, accepted):
    graph.start('controller', mode=mode)
    response = peer.call(Trigger, '/controller/swing_up', Trigger.Request(), timeout_s=30.0,
                         resend_after_s=RESEND_S)
    assert response is not None and response.success == accepted, response
    assert ('mode:=swingup' in response.message) != accepted


def test_gains_change_at_runtime_and_bad_values_are_refused(graph, peer):
    graph.start('controller')
    assert _set(peer, 'dual_ann.kv', 2.0).successful
    refused = _set(peer, 'dual_ann.kv', -1.0)
    assert not refused.successful and 'kv' in refused.reason
    assert not _set(peer, 'dual_ann.hidden_neurons', 3).successful  # a size: read-only
    assert not _set(peer, 'max_torque_nm', 0.0).successful
    reset = peer.call(Trigger, '/controller/reset', Trigger.Request(), resend_after_s=RESEND_S)
    assert reset is not None and reset.success


def test_plant_reset_service_returns_to_the_initial_state(graph, peer):
    graph.start('plant_simulator', wait_for_subscribers=1, command_timeout_s=5.0,
                wait_for_controller=False)
    states = peer.collect(JointState, '/joint_states')
    assert peer.wait_until(lambda: len(states) > 300)  # falling with zero torque
    assert abs(states[-1].position[1]) > math.radians(31.0)
    assert peer.call(Trigger, '/plant_simulator/reset', Trigger.Request(),
                     resend_after_s=RESEND_S).success
    count = len(states)

    def back_at_30_deg():
        return any(abs(s.position[1] - math.radians(30.0)) < math.radians(0.5)
                   for s in states[count:])
    # Waited for, not a fixed 50 ms: states published before the reset may still be arriving
    # (this peer reads 1 kHz in Python), and a virtual machine can stop every process for up
    # to ~0.1 s, longer than any fixed wait of a few periods.
    assert peer.wait_until(back_at_30_deg, 5.0)


def test_nodes_started_without_arguments_run_the_default_scenario(graph, peer):
    """As `ros2 run` starts them: default reading, q1 = 30 deg, dual_ann, realtime."""
    states = peer.collect(JointState, '/joint_states')
    graph.start('controller')
    assert peer.wait_until(
        lambda: peer.node.count_publishers('/effort_controller/commands') > 0, 60.0)
    graph.start('disturbance_injector')
    plant = graph.start('plant_simulator')
    assert peer.wait_until(lambda: len(states) > 3000, 60.0)
    assert list(states[0].name) == ['arm_joint', 'pendulum_joint']
    # Up to the default pulse at 5 s (the plant echoes it in effort[1]); this peer may have
    # matched seconds after the plant started, so the window is found, not assumed.
    pulse = next((i for i, s in enumerate(states) if s.effort[1] != 0.0), len(states))
    assert pulse > 500
    states = states[:pulse]
    # The plant starts once the controller subscribes; this peer may match a little later.
    assert 'reading pendulum_length' in plant.log()
    assert 'start q = [0.0000, 0.5236] rad' in plant.log()  # q1 = 30 deg
    assert 'realtime at 1000 Hz' in plant.log()
    # Caught and balanced: never fallen, and near upright in the last second before the pulse
    # (a realtime run on this VM wobbles with its stalls: the precision claims are lockstep's).
    assert all(abs(s.position[1]) < FALL_LIMIT_RAD for s in states)
    last_second = [abs(s.position[1]) for s in states[-1000:]]
    assert sorted(last_second)[len(last_second) // 2] < math.radians(5.0)
    assert all(process.poll() is None for process in graph.processes)


def test_the_qube_through_the_graph_equals_the_offline_run(run_domain):
    """``--reading qube_servo2``: its plant, its 10 V motor in the simulator, its gains."""
    run = run_scenario('nominal', mode='lockstep', duration_s=1.5, reading='qube_servo2',
                       domain_id=run_domain)
    plant = PlantParams.load('plant_qube_servo2.yaml')
    controller = load_controller('dual_ann', DT, plant, files=(
        'controller.yaml', 'controller_qube_servo2.yaml'))
    reference = simulate(plant, controller, Scenario(
        duration_s=1.5, plant_files=('plant_qube_servo2.yaml',),
        motor_files=('motor_qube_servo2.yaml',)))
    assert run.states == len(reference.t) and run.missing_periods == 0
    assert np.max(np.abs(run.graph.state - reference.state)) < 1e-9
    # The simulator echoes the torque the motor gave (the command saturated at its 10 V).
    assert np.max(np.abs(run.graph.effort[1:, 0] - reference.u[:-1])) < 1e-9
    assert np.max(np.abs(run.graph.effort[:, 0])) < 0.06
    assert not run.fell and all(code == 0 for code in run.exit_codes.values())
