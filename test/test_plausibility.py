"""
Single absurd values, in the core: plausibility, the guarded laws, finite parameter ranges.

The graph side (a rogue publisher, a second plant, a flood) is test/test_rogue_peers.py.
"""

import math
import struct
import warnings

from furuta_ros.core import disturbance
from furuta_ros.core.cdr import torque_from_serialized_command
from furuta_ros.core.contract import InvalidMessage, joint_torques, state_from_joint_state
from furuta_ros.core.contract import torque_from_command
from furuta_ros.core.controllers import CONTROLLER_TYPES, load_controller, PARAMETER_SPECS
from furuta_ros.core.controllers import make_controller, spec_value
from furuta_ros.core.params import ParameterError
from furuta_ros.core.plant import check_step, FurutaPlant, PlantParams, rk4_step
from furuta_ros.core.plausibility import sampling_rate_bound, StampGate, StateBounds
from furuta_ros.core.plausibility import TorqueBlockWatch
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

pytestmark = pytest.mark.unit

PLANT = PlantParams.load()
BOUNDS = StateBounds(sampling_rate_bound(1000.0))
finite = st.floats(allow_nan=False, allow_infinity=False)
extreme = st.one_of(finite, st.sampled_from([1e308, -1e308, 1e-308, 5e-324, 0.0, -0.0]))


def _controller(kind):
    return load_controller(kind, 1e-3, PLANT)


def _closed_loop(controller, steps, rogue_at=None):
    """Run ``controller`` on the plant from 30 deg; a q1 = 1e308 state replaces step rogue_at."""
    plant = FurutaPlant(PLANT, 1e-3, initial_state=(0.0, math.radians(30.0), 0.0, 0.0))
    worst_after = 0.0
    for k in range(steps):
        q0, q1, dq0, dq1 = plant.state
        measured = (q0, 1e308, dq0, dq1) if k == rogue_at else plant.state
        torque = controller.step(k * 1e-3, *measured)
        assert math.isfinite(torque)
        plant.step(torque)
        if k > steps - 1000:
            worst_after = max(worst_after, abs(plant.state[1]))
    return worst_after


@pytest.mark.parametrize('kind', CONTROLLER_TYPES)
def test_one_state_of_1e308_is_survived_by_every_law(kind):
    """The reported case: q1 = 1e308 once, at 3 s. The law resets, says why, and balances."""
    clean = _closed_loop(_controller(kind), 8000)
    controller = _controller(kind)
    worst = _closed_loop(controller, 8000, rogue_at=3000)
    assert controller.recoveries == 1
    assert 'reset to its initial state' in controller.last_recovery
    # Balanced over the last second, as the run without the rogue state is.
    assert worst < max(math.radians(3.0), 2.0 * clean), (worst, clean)


@pytest.mark.simulation
@settings(max_examples=300, deadline=None)
@given(kind=st.sampled_from(CONTROLLER_TYPES), values=st.lists(
    st.tuples(extreme, extreme, extreme, extreme), min_size=1, max_size=6))
def test_no_finite_input_gives_a_non_finite_command(kind, values):
    controller = _controller(kind)
    for i, state in enumerate(values):
        torque = controller.step(i * 1e-3, *state)
        assert math.isfinite(torque)
        assert abs(torque) <= controller.max_torque_nm
        assert all(math.isfinite(v) for v in controller.signals)


@settings(max_examples=300, deadline=None)
@given(position=st.lists(extreme, min_size=2, max_size=2),
       velocity=st.lists(extreme, min_size=2, max_size=2))
def test_a_parsed_state_is_finite_and_a_plausible_one_bounded(position, velocity):
    state = state_from_joint_state(['arm_joint', 'pendulum_joint'], position, velocity)
    assert all(math.isfinite(v) for v in state)
    try:
        BOUNDS.check(state)
    except InvalidMessage as error:
        assert 'rad' in str(error)
        return
    assert abs(state[1]) <= math.pi + 1e-9
    assert max(abs(state[2]), abs(state[3])) <= BOUNDS.max_rate_radps


@settings(max_examples=200, deadline=None)
@given(value=st.floats())
def test_commands_and_disturbances_parse_to_finite_torques_or_refuse(value):
    for parse in (lambda: torque_from_command([value]),
                  lambda: joint_torques(['pendulum_joint'], [value])[1]):
        try:
            assert math.isfinite(parse())
        except InvalidMessage:
            assert not math.isfinite(value)


def _parsed(parse):
    """Return ('torque', value) or ('refused', reason) for one parser call."""
    try:
        return 'torque', parse()
    except InvalidMessage as error:
        return 'refused', str(error)


dimensions = st.lists(st.builds(MultiArrayDimension, label=st.text(max_size=9),
                                size=st.integers(0, 2**32 - 1),
                                stride=st.integers(0, 2**32 - 1)), max_size=3)


@settings(max_examples=300, deadline=None)
@given(dims=dimensions, data_offset=st.integers(0, 2**32 - 1),
       data=st.lists(st.floats(), max_size=3))
def test_a_command_read_in_place_equals_the_middlewares_own_serialisation(dims, data_offset,
                                                                          data):
    """Fast DDS's serialiser is the oracle: every layout it writes reads back as the message."""
    msg = Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=data_offset),
                            data=data)
    serialized = serialize_message(msg)
    in_place = _parsed(lambda: torque_from_serialized_command(serialized))
    assert in_place == _parsed(lambda: torque_from_command(data))
    for cut in range(len(serialized)):  # every truncation is refused, never misread
        assert _parsed(lambda: torque_from_serialized_command(serialized[:cut]))[0] == 'refused'


def test_a_big_endian_command_is_read_and_other_encapsulations_are_left_to_the_middleware():
    big_endian = b'\x00\x00\x00\x00' + struct.pack('>III', 0, 0, 1) + bytes(4) + struct.pack(
        '>d', -1.25)
    assert torque_from_serialized_command(big_endian) == -1.25
    xcdr2 = b'\x00\x07' + big_endian[2:]
    assert torque_from_serialized_command(xcdr2) is None


@settings(max_examples=300, deadline=None)
@given(payload=st.binary(max_size=64))
def test_any_bytes_give_a_finite_torque_none_or_a_refusal(payload):
    outcome, value = _parsed(lambda: torque_from_serialized_command(b'\x00\x01' + payload))
    assert outcome == 'refused' or math.isfinite(value)


@pytest.mark.parametrize('state, words', [
    ((0.0, 1e308, 0.0, 0.0), 'not wrapped'),
    ((0.0, 4.0, 0.0, 0.0), 'not wrapped'),
    ((2e6, 0.0, 0.0, 0.0), 'arm angle'),
    ((0.0, 0.0, 1e6, 0.0), 'arm rate'),
    ((0.0, 0.0, 0.0, -4000.0), 'pendulum rate'),
])
def test_implausible_states_are_refused_with_the_value_that_fails(state, words):
    with pytest.raises(InvalidMessage, match=words):
        BOUNDS.check(state)


def test_the_rate_bound_is_above_what_the_plant_reaches_in_seconds_of_full_torque():
    """The bound pi * 1 kHz against a fall from upright, the arm at its limit for 3 s."""
    state, peak = (0.0, 0.01, 0.0, 0.0), 0.0
    for _ in range(3000):
        state = rk4_step(PLANT, state, 50.0, 0.0, 1e-3)
        peak = max(peak, abs(state[2]), abs(state[3]))
    assert 500.0 < peak < BOUNDS.max_rate_radps / 3.0  # 876 rad/s


def test_a_stamp_ahead_of_the_clock_is_refused_and_cannot_lock_the_stream_out():
    gate = StampGate(ahead_tolerance_s=0.05, restart_after=10)
    now = 1_000_000_000_000
    assert gate.admit(now - 1000, now) is None
    # One hour ahead: refused, so the real stream goes on.
    assert 'ahead' in gate.admit(now + 3600 * 10**9, now)
    assert gate.admit(now, now) is None
    # Ahead within the tolerance: accepted; the real stream is refused for 10 states at most.
    assert gate.admit(now + 40_000_000, now) is None
    outcomes = []
    for k in range(1, 12):
        reason = gate.admit(now + k * 1_000_000, now + k * 1_000_000)
        outcomes.append((reason is None, gate.restarted))
    assert outcomes == [(False, False)] * 9 + [(True, True), (True, False)]


def test_reset_forgets_the_last_stamp():
    gate = StampGate(ahead_tolerance_s=0.05)
    assert gate.admit(5_000, None) is None
    assert gate.admit(4_000, None) is not None
    gate.reset()
    assert gate.admit(4_000, None) is None


def test_a_duplicate_or_a_reordered_stamp_is_still_refused():
    gate = StampGate(ahead_tolerance_s=0.05, restart_after=10)
    for stamp in (1, 2, 3):
        assert gate.admit(stamp * 10**6, None) is None
    assert gate.admit(3 * 10**6, None) is not None
    assert gate.admit(2 * 10**6, None) is not None
    assert gate.admit(4 * 10**6, None) is None


def test_an_rk4_step_that_diverges_is_refused_with_the_rate_needed():
    with pytest.raises(ParameterError, match='at least 3.6'):
        FurutaPlant(PLANT, 1.0)
    check_step(PLANT, 1e-3)
    # The refused step does diverge (or leave the plausible rates); the slowest accepted one
    # does not.
    for dt, holds in ((1.0, False), (2.5 / 9.2, True)):
        state = (0.0, 3.0, 0.0, 0.0)
        with np.errstate(all='ignore'), warnings.catch_warnings():
            warnings.simplefilter('ignore')
            for _ in range(200):
                state = rk4_step(PLANT, state, 0.0, 0.0, dt)
                if not all(math.isfinite(v) for v in state):
                    break
        plausible = all(math.isfinite(v) for v in state) and max(
            abs(state[2]), abs(state[3])) < 100.0
        assert plausible == holds


@pytest.mark.parametrize('kind', sorted(set(PARAMETER_SPECS)))
def test_every_controller_parameter_has_a_finite_range(kind):
    for spec in PARAMETER_SPECS[kind]:
        if spec.kind in ('float', 'floats', 'int'):
            assert math.isfinite(spec.low) and math.isfinite(spec.high), spec.name


@pytest.mark.parametrize('value', [math.inf, -math.inf, math.nan, 1e300])
def test_runtime_and_start_refuse_the_same_absurd_gains(value):
    spec = {s.name: s for s in PARAMETER_SPECS['dual_ann']}
    for name in ('f_w', 'kv', 'lambda'):
        with pytest.raises(ParameterError):
            spec_value(spec[name], value)
        with pytest.raises(ParameterError):
            make_controller('dual_ann', {f'dual_ann.{name}': value}, 1e-3)
    with pytest.raises(ParameterError):
        spec_value(spec['e1_delay_s'], 1e6)


@pytest.mark.parametrize('values', [
    {'kind': 'noise', 'hold_s': 1e-6},
    {'kind': 'periodic', 'period_s': 2e-6, 'duration_s': 1e-6},
    {'kind': 'pulse', 'torque_nm': 1e308},
    {'kind': 'pulse', 'start_s': 1e300},
])
def test_absurd_disturbance_schedules_are_refused_before_any_event(values):
    with pytest.raises(ParameterError):
        disturbance.iter_events_from_parameters(values, 3600.0)


def test_an_hour_of_noise_is_generated_lazily_and_forgotten_by_the_plant():
    events = disturbance.iter_events_from_parameters(
        {'kind': 'noise', 'hold_s': 1e-3, 'start_s': 0.0}, 3600.0)
    schedule = disturbance.Schedule()
    for k, event in zip(range(20000), events):
        schedule.add(event)
        schedule.torques(k * 10**6, forget_past=True)
    assert len(schedule) < 2 * 1024
    # The same values as the whole draw at once.
    whole = disturbance.events_from_parameters(
        {'kind': 'noise', 'hold_s': 1e-3, 'start_s': 0.0}, 2.5)
    lazy = disturbance.iter_events_from_parameters(
        {'kind': 'noise', 'hold_s': 1e-3, 'start_s': 0.0}, 3600.0)
    assert [e.torque_nm for e in whole[:2500]] == [next(lazy).torque_nm for _ in range(2500)]


def test_a_sim_time_stamp_far_ahead_is_refused_by_the_gap():
    """A lockstep stream (stamps far behind the wall clock) is guarded by the gap check."""
    gate = StampGate(ahead_tolerance_s=0.05, restart_after=10, max_gap_s=1.0)
    now = 1_800_000_000 * 10**9  # a wall clock: every sim-time stamp is far behind it
    assert gate.admit(5 * 10**9, now) is None
    assert 'after the last one' in gate.admit(1000 * 10**9, now)  # a rogue, 995 s ahead
    assert gate.admit(5 * 10**9 + 10**6, now) is None  # the real stream goes on


def test_a_stream_that_jumped_forward_is_followed_after_ten_states():
    gate = StampGate(ahead_tolerance_s=0.05, restart_after=10, max_gap_s=1.0)
    assert gate.admit(10**9, None) is None
    outcomes = [gate.admit(100 * 10**9 + k * 10**6, None) is None for k in range(11)]
    assert outcomes == [False] * 9 + [True, True]


def test_a_block_of_applied_torque_is_reported_once_torque_flows_again():
    watch = TorqueBlockWatch(min_blocked=3)
    # Torque flows: nothing to report; zero applied for a zero command is no block.
    assert [watch.observe(0.5, 0.5), watch.observe(0.0, 0.0), watch.observe(0.2, 0.0)] == (
        [None] * 3)
    # Four states of zero applied torque though the controller commanded: a block.
    assert [watch.observe(0.0, 1.0) for _ in range(4)] == [None] * 4
    assert watch.observe(0.3, 1.0) == 4  # torque flows again: reported once
    assert watch.observe(0.3, 1.0) is None
    # Shorter blocks (a command in flight) and states without effort are not reported.
    assert [watch.observe(0.0, 1.0), watch.observe(0.0, 1.0), watch.observe(0.1, 1.0)] == (
        [None] * 3)
    assert watch.observe(None, 1.0) is None
    assert TorqueBlockWatch(0).observe(0.0, 1.0) is None and TorqueBlockWatch(0).blocked == 0
