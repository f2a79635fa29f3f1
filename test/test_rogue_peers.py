"""
A rogue in the graph: absurd messages, a second plant or controller, a flood, bad parameters.

Real node processes on the test's own domain; the test's peer node plays the rogue. Each case
asserts that the node keeps running (or refuses to start, in one line), says what happened, and
that the pendulum keeps balancing where physics allows.
"""

import math
import os
import re
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.srv import ChangeState
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .graph_helpers import Graph, next_domain, RESEND_S

pytestmark = pytest.mark.graph


def _stamp_ns(ns):
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _state(stamp_ns, q1=0.2, dq0=0.0):
    msg = JointState(name=['arm_joint', 'pendulum_joint'], position=[0.0, q1],
                     velocity=[dq0, 0.0])
    msg.header.stamp = _stamp_ns(stamp_ns)
    return msg


def _now_ns():
    return time.time_ns()


def _set(peer, node, name, value):
    kinds = {bool: ('bool_value', ParameterType.PARAMETER_BOOL),
             float: ('double_value', ParameterType.PARAMETER_DOUBLE)}
    field, kind = kinds[type(value)]
    parameter = Parameter(name=name, value=ParameterValue(type=kind, **{field: value}))
    response = peer.call(SetParameters, f'/{node}/set_parameters',
                         SetParameters.Request(parameters=[parameter]),
                         resend_after_s=RESEND_S)  # the same answer if sent twice
    return response.results[0]


def test_the_controller_refuses_absurd_states_and_reset_forgets_the_stream(graph, peer):
    controller = graph.start('controller')
    commands = peer.collect(Float64MultiArray, '/effort_controller/commands')
    pub = peer.node.create_publisher(JointState, '/joint_states', 10)
    assert peer.wait_until(lambda: pub.get_subscription_count() > 0)
    peer.spin_for(0.5)
    now = _now_ns()
    rogue = [_state(now, q1=1e308),  # finite, so the contract alone let it through
             _state(now + 1, dq0=1e6),
             _state(now + 3600 * 10**9)]  # one hour ahead
    for msg in [_state(now - 10**6)] + rogue + [_state(now + 10**6)]:
        pub.publish(msg)
        peer.spin_for(0.05)
    assert peer.wait_until(lambda: len(commands) >= 2, 5.0)
    peer.spin_for(0.3)
    assert len(commands) == 2  # the first and the last: none of the rogue ones
    assert all(math.isfinite(c.data[0]) and abs(c.data[0]) < 5.0 for c in commands)
    # A stamp older than the last one is refused until ~/reset forgets the stream.
    pub.publish(_state(now - 5 * 10**8))
    peer.spin_for(0.3)
    assert len(commands) == 2
    response = peer.call(Trigger, '/controller/reset', Trigger.Request(),
                         resend_after_s=RESEND_S)
    assert response.success and 'stamp' in response.message
    pub.publish(_state(now - 4 * 10**8))
    assert peer.wait_until(lambda: len(commands) == 3, 5.0)
    assert controller.poll() is None
    log = controller.log()
    for reason in ('not wrapped', 'arm rate', 'ahead of', 'not newer'):
        assert reason in log, reason


def _balanced_graph(graph, controller='dual_ann', **plant):
    graph.start('controller', controller_type=controller)
    graph.start('disturbance_injector', kind='none')
    return graph.start('plant_simulator', wait_for_subscribers=2, **plant)


def _upright_over(states, seconds):
    """Return the largest |q1| (deg) of the plant's last ``seconds`` of ``states``."""
    # The peer hears its own rogue states too; the plant's are wrapped and not from the future.
    soon = _now_ns() + 10**9
    tail = [s for s in states if abs(s.position[1]) <= math.pi
            and s.header.stamp.sec * 10**9 + s.header.stamp.nanosec < soon]
    tail = tail[-int(seconds * 1000):]
    return max(abs(math.degrees(s.position[1])) for s in tail)


def _send_until_rejected(peer, publisher, make_state, diagnostics, reason, timeout_s=10.0):
    """Publish ``make_state()`` every 20 ms until the controller reports ``reason``."""
    def reported():
        return any(reason in kv.value for array in diagnostics[-3:] for status in array.status
                   if status.name == 'controller: law' for kv in status.values
                   if kv.key == 'last_rejection')
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        publisher.publish(make_state())
        if peer.wait_until(reported, 0.02):
            return True
    return False


@pytest.mark.alone  # a realtime graph that must balance and publish 1000 states in 1.5 s
def test_one_rogue_state_and_an_absurd_disturbance_cannot_stop_the_loop(graph, peer):
    """q1 = 1e308 and a stamp an hour ahead: balanced; 1e308 N m: clamped, the plant runs."""
    states = peer.collect(JointState, '/joint_states')
    diagnostics = peer.collect(DiagnosticArray, '/diagnostics')
    plant = _balanced_graph(graph, duration_s=0.0)
    assert peer.wait_until(lambda: len(states) > 2000, 30.0)
    rogue = peer.node.create_publisher(JointState, '/joint_states', 10)
    assert peer.wait_until(lambda: rogue.get_subscription_count() >= 2, 10.0)
    # The controller keeps the newest state only (qos.STATE_CONTROL): a plant's state that
    # arrives before the controller takes a rogue one replaces it, so each rogue state is sent
    # again until the controller's diagnostics give its reason for rejecting it.
    for rogue_state, reason in ((lambda: _state(_now_ns(), q1=1e308), 'not wrapped'),
                                (lambda: _state(_now_ns() + 3600 * 10**9), 'ahead of')):
        assert _send_until_rejected(peer, rogue, rogue_state, diagnostics, reason), reason
    peer.spin_for(3.0)
    assert _upright_over(states, 1.0) < 3.0
    # Both nodes saw the second publisher of /joint_states and said so on /diagnostics.
    assert peer.wait_until(lambda: any(
        status.level == status.ERROR and 'joint_states' in status.message
        for array in diagnostics for status in array.status
        if status.name == 'controller: states'), 5.0)
    assert any(status.level == status.ERROR for array in diagnostics for status in array.status
               if status.name == 'plant_simulator: states')
    peer.node.destroy_publisher(rogue)
    # The pendulum's own physics decide the rest: 50 N m for 1 ms topples it, but the plant
    # runs on with finite states.
    disturbance = peer.node.create_publisher(JointState, '/disturbance', 10)
    assert peer.wait_until(lambda: disturbance.get_subscription_count() >= 1, 10.0)
    pulse = JointState(name=['pendulum_joint'], effort=[1e308])
    pulse.header.stamp = _stamp_ns(_now_ns() + 10**8)
    off = JointState(name=['pendulum_joint'], effort=[0.0])
    off.header.stamp = _stamp_ns(_now_ns() + 10**8 + 10**6)
    disturbance.publish(pulse)
    disturbance.publish(off)
    count = len(states)
    peer.spin_for(1.5)
    assert len(states) > count + 1000
    assert all(math.isfinite(v) for s in states for v in (*s.position, *s.velocity))
    assert plant.poll() is None
    graph.stop()
    controller_log = '\n'.join(p.log() for p in graph.processes if 'controller' in p.log_path)
    assert 'not wrapped' in controller_log and 'ahead of' in controller_log
    assert '2 publishers, where there must be one, on /joint_states' in controller_log
    assert 'clamped' in plant.log()
    assert '1 other publisher(s), where this node must be the only one' in plant.log()


FLOOD = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'bench',
                     'rogue_flood.py')


def zero_torque_s(log):
    """Return the seconds the plant's watchdog held zero torque, from its log."""
    total, since = 0.0, None
    for line in log.splitlines():
        match = re.match(r'\[\w+\] \[([\d.]+)\]', line)
        if match is None:
            continue
        if 'no fresh command' in line:
            since = float(match.group(1))
        elif 'commands resumed' in line and since is not None:
            total, since = total + float(match.group(1)) - since, None
    return total


@pytest.mark.realtime
def test_a_flood_of_invalid_commands_cannot_starve_the_valid_ones(graph, peer):
    """
    Ten thousand NaN commands a second for 3 s, from another process: the valid ones get through.

    The plant rejects a NaN command read in place, in a fifth of the time a deserialised one
    takes (bench/bench_flood.py, which also compares reader depths; docs/robustness.md). On a
    2-core machine the flood competes with the graph for CPU: the pendulum stayed up in most
    bench runs, but fell in some, when the plant got the CPU to take only a fraction of the
    rogue messages. So the test asserts what the plant controls: it runs on, rejects, reports
    the rogue, and the watchdog held zero torque for less than two thirds of the flood.
    """
    states = peer.collect(JointState, '/joint_states')
    plant = _balanced_graph(graph, duration_s=0.0)
    assert peer.wait_until(lambda: len(states) > 2000, 30.0)
    flood = subprocess.Popen([sys.executable, FLOOD, '3.0', '10000'], env=graph.env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    before = len(states)
    assert peer.wait_until(lambda: flood.poll() is not None, 60.0)
    peer.spin_for(0.5)
    output = flood.stdout.read()
    assert int(output.split()[1]) > 6000, output  # twice the valid 1 kHz, on a loaded host
    assert len(states) - before > 3000
    assert all(math.isfinite(v) for s in states for v in (*s.position, *s.velocity))
    assert plant.poll() is None
    graph.stop()
    log = plant.log()
    assert 'command rejected' in log
    assert zero_torque_s(log) < 2.0  # of the flood's 3 s (docs/robustness.md: 0.05-1.67 s)
    assert 'other publisher' not in log and 'where there must be one' in log


def test_a_second_plant_and_a_second_controller_refuse_to_run(graph, peer, tmp_path):
    states = peer.collect(JointState, '/joint_states')
    # LQR: starting two more processes takes this 2-core machine's CPU for a second, a delay
    # the dual ANN at its margin does not always survive (docs/hardware.md); the peers are
    # the question here.
    first = _balanced_graph(graph, controller='lqr', duration_s=0.0)
    assert peer.wait_until(lambda: len(states) > 2500, 30.0)  # its diagnostics give its age
    (tmp_path / 'newcomers').mkdir()  # their logs apart from the first ones' (same names)
    newcomers = Graph(graph.domain_id, str(tmp_path / 'newcomers'))
    second_plant = newcomers.start('plant_simulator', wait_for_subscribers=2)
    second_controller = newcomers.start('controller')
    graph.processes.extend([second_plant, second_controller])  # stopped with the graph
    for process in (second_plant, second_controller):
        deadline = time.monotonic() + 30.0
        while process.poll() is None and time.monotonic() < deadline:
            peer.spin_for(0.1)
        assert process.poll() == 1, process.log()
        assert 'refusing to run two' in process.log()
    # The first ones run on. Until discovery showed a newcomer the older node (up to 3 s on
    # this machine, docs/robustness.md), both ran, and the controller answered two plants'
    # states: whether the pendulum survives that is physics, not asserted here.
    count = len(states)
    assert peer.wait_until(lambda: len(states) > count + 1000, 10.0)  # its stream goes on
    assert first.poll() is None
    assert all(p.poll() is None for p in graph.processes if p not in (second_plant,
                                                                      second_controller))


def test_runtime_changes_that_would_break_the_loop_are_refused(graph, peer):
    graph.start('controller')
    graph.start('plant_simulator', wait_for_subscribers=0, wait_for_controller=False,
                initial_positions_rad=[0.0, math.pi])
    assert peer.wait_until(lambda: peer.node.count_publishers('/joint_states') > 0, 30.0)
    peer.spin_for(0.5)
    refused = _set(peer, 'plant_simulator', 'use_sim_time', True)
    assert not refused.successful and 'use_sim_time' in refused.reason
    for name, value in (('dual_ann.f_w', math.inf), ('dual_ann.kv', 1e300),
                        ('max_torque_nm', 1e5), ('dual_ann.arm_setpoint', -math.inf)):
        result = _set(peer, 'controller', name, value)
        assert not result.successful, name
    assert _set(peer, 'controller', 'dual_ann.f_w', 120.0).successful


@pytest.mark.parametrize('name, params, words', [
    ('plant_simulator', {'rate_hz': 1.0}, 'diverges'),
    ('plant_simulator', {'initial_positions_rad': [0.0, math.nan]}, 'finite'),
    ('plant_simulator', {'initial_positions_rad': [0.0, 1e308]}, 'outside'),
    ('plant_simulator', {'initial_velocities_radps': [math.inf, 0.0]}, 'finite'),
    ('controller', {'dual_ann.kv': math.inf}, 'finite'),
    ('controller', {'dual_ann.e1_delay_s': 1e6}, 'outside'),
    ('disturbance_injector', {'kind': 'noise', 'hold_s': 1e-6}, 'hold_s'),
    ('disturbance_injector', {'kind': 'periodic', 'period_s': 2e-6, 'duration_s': 1e-6},
     'period_s'),
    ('recorder', {'chunk_size_kib': 0}, 'chunk_size_kib'),
])
def test_absurd_start_parameters_are_refused_in_one_line(graph, tmp_path, name, params, words):
    if name == 'recorder':
        params = {**params, 'output': str(tmp_path / 'bag')}
    process = graph.start(name, **params)
    deadline = time.monotonic() + 30.0
    while process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.poll() == 2
    lines = [line for line in process.log().splitlines() if line.strip()]
    assert lines[-1].startswith('[ERROR] invalid parameters') and words in lines[-1], lines
    assert not os.path.exists(tmp_path / 'bag')  # a refused recorder leaves nothing behind


def test_a_recorder_refuses_an_existing_bag_in_one_line(graph, tmp_path):
    (tmp_path / 'bag').mkdir()
    process = graph.start('recorder', output=str(tmp_path / 'bag'))
    assert process.popen.wait(timeout=30) == 2
    assert 'exists already' in process.log().splitlines()[-1]


def test_an_unavailable_lifecycle_transition_is_refused_and_the_driver_runs_on(graph, peer):
    driver = graph.start('hardware_driver', port='/dev/furuta_no_such_port')
    assert peer.wait_until(
        lambda: peer.node.count_publishers('/joint_states') > 0 or driver.poll() is not None,
        30.0)
    for transition_id in (3, 4):  # activate and deactivate, while unconfigured
        request = ChangeState.Request()
        request.transition.id = transition_id
        response = peer.call(ChangeState, '/hardware_driver/change_state', request,
                             resend_after_s=RESEND_S)  # refused again if sent twice
        assert response is not None and not response.success
    request = ChangeState.Request()
    request.transition.label = 'configure'
    response = peer.call(ChangeState, '/hardware_driver/change_state', request,
                         resend_after_s=RESEND_S)  # fails again if sent twice
    # The port does not exist: a failed configure, no crash.
    assert response is not None and not response.success
    peer.spin_for(0.5)
    assert driver.poll() is None
    log = driver.log()
    assert 'refused: not available in state unconfigured' in log
    assert 'FATAL' not in log and 'Traceback' not in log


def test_a_run_whose_plant_dies_is_reported_as_failed():
    """furuta-ros run with a plant that refuses its parameters: FAILED, never balanced."""
    from furuta_ros.tools.run import failures, run_scenario
    result = run_scenario('nominal', duration_s=1.0, domain_id=next_domain(),
                          extra={'plant_simulator': {'rate_hz': 1.0}})
    lines = failures(result)
    assert any(line.startswith('plant_simulator exited 2: [ERROR] invalid parameters')
               for line in lines), lines
    assert 'no state arrived from the plant' in lines


def test_the_supervisor_keeps_a_bounded_record_and_still_sees_a_late_fall():
    import numpy as np
    from furuta_ros.tools import graph as supervised
    columns = supervised._Columns(2, capacity=1000)
    kept = [columns.append((float(k), 0.0)) for k in range(2500)]
    assert kept.count(True) == 1000 and columns.seen == 2500
    assert np.array_equal(columns.array()[:, 0], np.arange(1000.0))
    assert columns._data.nbytes == 1000 * 2 * 8  # never more than the capacity
    # The collector's side: states past the kept ones are counted, and a fall among them is
    # what the outcome reports.
    from furuta_ros.tools.run import outcome
    collector = object.__new__(supervised._Collector)
    collector.stamps = supervised._Columns(1, capacity=100, dtype=np.int64)
    collector.states = supervised._Columns(6, capacity=100)
    collector.commands = supervised._Columns(1, capacity=100)
    collector.late_fall_ns = None
    for k in range(300):
        msg = _state(k * 10**6, q1=0.01 if k < 250 else 2.0)
        msg.effort = [0.0, 0.0]
        collector._on_state(msg)
        collector._on_command(Float64MultiArray(data=[0.0]))
    result = supervised.GraphResult(
        stamps_ns=collector.stamps.array()[:, 0], state=collector.states.array()[:, :4],
        effort=collector.states.array()[:, 4:], commands=collector.commands.array()[:, 0],
        exit_codes={}, logs={}, states_seen=collector.states.seen,
        commands_seen=collector.commands.seen, late_fall_ns=collector.late_fall_ns)
    summary = outcome(result, 'nominal', 'dual_ann', 'realtime', 'pendulum_length')
    assert summary.states == 300 and summary.fell
    assert summary.fall_time_s == pytest.approx(0.25)
