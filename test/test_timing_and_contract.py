"""Loop statistics, disturbance schedules and message rules against known answers."""

import ast
import math
import os

from furuta_ros.core import disturbance
from furuta_ros.core.contract import (
    InvalidMessage, joint_torques, state_from_joint_state, torque_from_command, wrap_angle)
from furuta_ros.core.simulate import Pulse
from furuta_ros.core.timing import LoopStats
import numpy as np
import pytest
from rclpy.qos import QoSProfile

pytestmark = pytest.mark.unit


def test_loop_stats_of_a_known_sequence():
    stats = LoopStats(1e-3, capacity=4)
    for period, late, served, age in ((1e-3, 0.0, True, 2e-4), (2e-3, 1.5e-3, False, 1.2e-3),
                                      (1e-3, 0.0, True, 3e-4), (0.0, 0.0, True, 1e-4)):
        stats.record(period, late, served, age)
    s = stats.summary()
    assert s['period_mean_s'] == pytest.approx(1e-3)
    assert s['period_std_s'] == pytest.approx(np.std([1e-3, 2e-3, 1e-3, 0.0]))
    assert (s['period_max_s'], s['period_min_s']) == (2e-3, 0.0)
    assert s['overruns'] == 1.0 and s['served_fraction'] == 0.75
    assert s['command_age_max_s'] == pytest.approx(1.2e-3)
    stats.record(1e-3, 0.0, True, 0.0)  # wraps: the window holds the last four cycles
    assert stats.summary()['overruns'] == 1.0 and stats.summary()['total_cycles'] == 5.0
    stats.window_reset()
    assert stats.summary() == {}
    stats.record(1e-3, 0.0, False, 0.0)
    assert stats.summary()['served_fraction'] == 0.0 and stats.total_overruns == 1


def test_schedule_holds_each_joint_until_its_next_event():
    schedule = disturbance.Schedule(disturbance.pulse(5.0, 0.1, 0.5))
    assert schedule.torques(disturbance.to_ns(4.999)) == (0.0, 0.0)
    assert schedule.torques(disturbance.to_ns(5.0)) == (0.0, 0.5)
    assert schedule.torques(disturbance.to_ns(5.0999)) == (0.0, 0.5)
    assert schedule.torques(disturbance.to_ns(5.1)) == (0.0, 0.0)
    assert not schedule.add(disturbance.Event(5_000_000_000, 1, 0.5))  # duplicate ignored
    schedule.add(disturbance.Event(1_000_000_000, 0, -0.2))  # out of order, other joint
    assert schedule.torques(disturbance.to_ns(5.05)) == (-0.2, 0.5)


def test_pulse_covers_exactly_its_periods_at_1khz():
    on = [k for k in range(6000) if Pulse(5.0, 0.1, 0.5).torques(k * 1e-3)[1] != 0.0]
    assert on == list(range(5000, 5100))


def test_scenarios_from_parameters():
    assert disturbance.events_from_parameters({'kind': 'none'}, 10.0) == []
    assert len(disturbance.events_from_parameters({}, 10.0)) == 2  # the paper's pulse
    train = disturbance.events_from_parameters(
        {'kind': 'periodic', 'start_s': 1.0, 'period_s': 2.0, 'duration_s': 0.5}, 10.0)
    assert [e.time_ns / 1e9 for e in train][:4] == [1.0, 1.5, 3.0, 3.5] and len(train) == 10
    a = disturbance.events_from_parameters({'kind': 'noise', 'seed': 3, 'start_s': 0.0}, 1.0)
    b = disturbance.events_from_parameters({'kind': 'noise', 'seed': 3, 'start_s': 0.0}, 1.0)
    assert a == b and len(a) == 101 and np.std([e.torque_nm for e in a[:-1]]) > 0.01
    step = disturbance.events_from_parameters({'kind': 'step', 'joint': 'arm_joint'}, 1.0)
    assert step == [disturbance.Event(5_000_000_000, 0, 0.5)]
    with pytest.raises(ValueError, match='kind'):
        disturbance.events_from_parameters({'kind': 'sawtooth'}, 1.0)
    with pytest.raises(ValueError, match='period_s'):
        disturbance.events_from_parameters({'kind': 'periodic', 'period_s': 0.05}, 1.0)


def test_joint_state_rules():
    names = ['pendulum_joint', 'arm_joint', 'wheel']
    assert state_from_joint_state(names, [0.1, 0.2, 9.0], [1.0, 2.0, 9.0]) == (0.2, 0.1, 2.0,
                                                                               1.0)
    for bad, reason in (([], 'no joint names'), (['arm_joint'], 'must name'),):
        with pytest.raises(InvalidMessage, match=reason):
            state_from_joint_state(bad, [0.0] * len(bad), [0.0] * len(bad))
    with pytest.raises(InvalidMessage, match='2 names but 1 positions'):
        state_from_joint_state(names[:2], [0.0], [0.0, 0.0])
    with pytest.raises(InvalidMessage, match='non-finite'):
        state_from_joint_state(names[:2], [0.0, math.nan], [0.0, 0.0])
    with pytest.raises(InvalidMessage, match='non-finite'):
        state_from_joint_state(names[:2], [0.0, 0.0], [math.inf, 0.0])


def test_command_and_disturbance_rules():
    assert torque_from_command([0.25]) == 0.25
    for bad in ([], [1.0, 2.0]):
        with pytest.raises(InvalidMessage, match='one torque'):
            torque_from_command(bad)
    with pytest.raises(InvalidMessage, match='non-finite'):
        torque_from_command([math.nan])
    assert joint_torques(['pendulum_joint'], [0.5]) == {1: 0.5}
    with pytest.raises(InvalidMessage, match='unknown joint'):
        joint_torques(['elbow'], [0.5])
    with pytest.raises(InvalidMessage, match='one effort per joint'):
        joint_torques(['arm_joint'], [])


def test_wrap_angle():
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(0.3) == pytest.approx(0.3)


def test_latency_histogram_percentiles_of_a_known_set():
    from furuta_ros.core.timing import LatencyHistogram
    histogram = LatencyHistogram(bin_s=1e-6)
    assert histogram.percentile(50) is None
    for us in range(1, 101):  # 1 .. 100 us, one each
        histogram.record(us * 1e-6 - 0.5e-6)
    assert histogram.percentile(50) == pytest.approx(50e-6)
    assert histogram.percentile(99) == pytest.approx(99e-6)
    assert histogram.percentile(100) == pytest.approx(100e-6)
    assert histogram.max_s == pytest.approx(99.5e-6)
    histogram.record(5.0)  # beyond the range: counted in the last bin, max kept exactly
    assert histogram.count == 101 and histogram.max_s == 5.0


def _string_constants(path):
    """Yield (line, text) of every string constant of a module but its docstrings."""
    tree = ast.parse(open(path).read())
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    for node in ast.walk(tree):
        if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                and id(node) not in docstrings):
            yield node.lineno, node.value


def test_every_topic_name_is_spelled_in_the_contract_only():
    """Nodes, recorder, tools, analysis and launch files import the names from core.contract."""
    from furuta_ros.core import contract
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    names = {topic.name for topic in contract.TOPICS}
    found = []
    for folder in ('furuta_ros', 'launch'):
        for directory, _, files in os.walk(os.path.join(root, folder)):
            for name in files:
                path = os.path.join(directory, name)
                if not name.endswith('.py') or path == contract.__file__:
                    continue
                found += [f'{os.path.relpath(path, root)}:{line}: {text}'
                          for line, text in _string_constants(path) if text in names]
    assert found == []


def test_the_contract_s_qos_roles_are_profiles_and_its_types_resolve():
    from furuta_ros.core.contract import RECORDED_TOPICS, TOPICS
    from furuta_ros.nodes import qos
    from furuta_ros.nodes.recorder import DEFAULT_TOPICS, message_class
    for topic in TOPICS:
        for role in topic.publisher_qos + topic.subscriber_qos:
            assert isinstance(getattr(qos, role), QoSProfile), (topic.name, role)
        assert message_class(topic.type_name).__name__ == topic.type_name.split('/')[-1]
    assert DEFAULT_TOPICS == list(RECORDED_TOPICS)


def test_the_one_stamp_conversion_round_trips_and_takes_arrays():
    from furuta_ros.core.contract import ns_from_stamp, ns_of, sec_nanosec

    class Stamp:
        sec, nanosec = 1_797_760_347, 234_564_604

    ns = ns_from_stamp(Stamp)
    assert ns == 1_797_760_347_234_564_604 and sec_nanosec(ns) == (Stamp.sec, Stamp.nanosec)
    assert sec_nanosec(0) == (0, 0) and sec_nanosec(999_999_999) == (0, 999_999_999)
    sec = np.array([0, 1, 2**31 - 1], dtype=np.int64)
    nanosec = np.array([5, 0, 999_999_999], dtype=np.int64)
    assert list(ns_of(sec, nanosec)) == [5, 10**9, (2**31 - 1) * 10**9 + 999_999_999]


def test_no_module_converts_a_stamp_by_hand():
    """The nanoseconds of a ROS time are computed in core.contract only (ns_of, sec_nanosec)."""
    from furuta_ros.core import contract
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found = []
    for directory, _, files in os.walk(os.path.join(root, 'furuta_ros')):
        for name in files:
            path = os.path.join(directory, name)
            if not name.endswith('.py') or path == contract.__file__:
                continue
            for number, line in enumerate(open(path), 1):
                code = line.split('#')[0]
                if '1_000_000_000' in code or '10 ** 9' in code or '.sec *' in code:
                    found.append(f'{os.path.relpath(path, root)}:{number}: {line.strip()}')
    assert found == []
