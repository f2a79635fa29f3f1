"""The hardware side without a graph: protocol bytes, link resync, emulator, motor, safety."""

import contextlib
import itertools
import math
import multiprocessing
import os
import select
import threading
import time

from furuta_ros.analysis import armandpl, qube
from furuta_ros.core.controllers import load_controller, make_swingup
from furuta_ros.core.motor import MotorParams
from furuta_ros.core.params import load_parameters, ParameterError
from furuta_ros.core.plant import DEFAULT_PLANT_FILE, energy, PlantParams
from furuta_ros.core.simulate import Scenario, simulate
from furuta_ros.hardware import protocol
from furuta_ros.hardware.emulator import (DeviceClock, FirmwareEmulator, MOTOR_COUNTS,
                                          PENDULUM_COUNTS, quantise, VelocityFilter)
from furuta_ros.hardware.exchange import AnswerEstimator, ExchangeLoop, ExchangeSettings
from furuta_ros.hardware.exchange import make_observer
from furuta_ros.hardware.link import DeviceClient, LinkError, open_pty, SerialLink
from furuta_ros.hardware.safety import DriverLimits, SafetySupervisor, state_from_answer
from furuta_ros.hardware.scheduling import drop_realtime_priority, set_cpu_affinity
from furuta_ros.hardware.scheduling import set_realtime_priority
from furuta_ros.hardware.selftest import run_self_test, SelfTestError, SelfTestSettings
import numpy as np
import pytest

pytestmark = pytest.mark.unit

PLANT = PlantParams.load(DEFAULT_PLANT_FILE)


# -- protocol: byte for byte, from the facts of the issue --

def test_packets_are_byte_exact():
    assert protocol.pack_reset() == bytes.fromhex('10 02 00 00 00 00 00 00 00 00 00')
    # STEP, negative, duty 0x1234 little-endian.
    assert protocol.pack_step(True, 0x1234) == bytes.fromhex('10 02 01 01 34 12 00 00 00 00 00')
    assert protocol.pack_step(False, 65535) == bytes.fromhex('10 02 01 00 ff ff 00 00 00 00 00')
    # STEP_PID: float32 1.0 = 00 00 80 3f, -2.0 = 00 00 00 c0.
    assert protocol.pack_step_pid(1.0, -2.0) == bytes.fromhex(
        '10 02 02 00 00 80 3f 00 00 00 c0')
    with pytest.raises(ValueError):
        protocol.pack_step(False, 65536)


def test_answers_parse_from_hand_written_bytes():
    data = bytes.fromhex(
        '0000803f'    # motor position 1.0 rad
        '00000040'    # pendulum position 2.0 rad
        '0000003f'    # motor velocity 0.5 rad/s
        '000000bf'    # pendulum velocity -0.5 rad/s
        '40420f00'    # timestamp 1 000 000 us
        '01'          # direction: negative
        '0080')       # duty 0x8000
    assert len(data) == protocol.ANSWER_SIZE == 23
    answer = protocol.parse_answer(data)
    assert answer == protocol.Answer(1.0, 2.0, 0.5, -0.5, 1_000_000, True, 0x8000)
    assert protocol.pack_answer(answer) == data
    sent = protocol.Command(protocol.STEP, negative=True, duty=0x8000)
    assert protocol.parse_answer(data, sent) == answer
    with pytest.raises(protocol.ProtocolError, match='out of step'):
        protocol.parse_answer(data, protocol.Command(protocol.STEP, negative=False, duty=5))
    with pytest.raises(protocol.ProtocolError, match='not a bool'):
        protocol.parse_answer(data[:20] + b'\x07' + data[21:])
    with pytest.raises(protocol.ProtocolError, match='22 bytes'):
        protocol.parse_answer(data[:22])


def test_firmware_parser_drops_garbage_until_the_start_sequence():
    parser = protocol.PacketParser()
    step = protocol.pack_step(False, 100)
    # Garbage (with a lone 0x10 in it), a packet split across reads, a second packet.
    commands = parser.feed(b'\x55\x10\xaa\x00' + step[:5])
    assert commands == [] and parser.dropped_bytes == 4
    commands = parser.feed(step[5:] + protocol.pack_reset())
    assert commands == [protocol.Command(protocol.STEP, duty=100),
                        protocol.Command(protocol.RESET)]
    # A start sequence split across reads is kept; an unknown command type is dropped whole.
    assert parser.feed(b'\x10') == [] and parser.feed(b'\x02\x09' + b'\x00' * 8) == []
    assert parser.bad_packets == 1


def _responder(master, faults, stop):
    """
    Answer every packet on ``master`` as the firmware does, until ``stop``.

    ``faults`` gives each answer's fault in turn (``garbage``, ``truncate``, ``drop`` or None);
    once it runs out, the answers are sound.
    """
    device = FirmwareEmulator(PLANT, initial_state=(0.0, 0.0, 0.0, 0.0))
    parser = protocol.PacketParser()
    now = 0.0
    while not stop.is_set():
        if not select.select([master], [], [], 0.01)[0]:
            continue
        try:
            data = os.read(master, 256)
        except OSError:
            return
        for command in parser.feed(data):
            now += 0.001
            answer = protocol.pack_answer(device.handle(command, now))
            fault = next(faults, None)
            if fault == 'garbage':
                answer = b'\xde\xad\xbe\xef\x01' + answer
            elif fault == 'truncate':
                answer = answer[:10]
            if fault != 'drop':
                os.write(master, answer)


@contextlib.contextmanager
def pty_device(port, target, first, *rest):
    """
    Open a pseudo-terminal at ``port`` answered by ``target(master, first, stop, *rest)``.

    On leaving, the responder thread is stopped and joined before the descriptors close: a
    thread still reading a closed descriptor number would read the next test's pseudo-
    terminal when the number is reused, and answer its packets from another device.
    """
    master, slave, _ = open_pty(port)
    stop = threading.Event()
    thread = threading.Thread(target=target, args=(master, first, stop) + rest, daemon=True)
    thread.start()
    try:
        yield master
    finally:
        stop.set()
        thread.join(timeout=5.0)
        os.close(master)
        os.close(slave)


@pytest.mark.realtime
def test_the_host_resynchronises_after_garbage_and_truncated_answers(tmp_path):
    """A responder on a real pseudo-terminal misbehaves, then behaves; the host keeps up."""
    port = str(tmp_path / 'tty')
    with pty_device(port, _responder, iter(['garbage', 'truncate', 'drop'])):
        link = SerialLink(port)
        # 0.5 s, not the driver's 5 ms: this VM stops the responder thread for up to ~0.1 s,
        # and the counts below must be the faults', not the VM's.
        client = DeviceClient(link, timeout_s=0.5)
        try:
            sent = protocol.Command(protocol.STEP, duty=1000)
            packet = protocol.pack_step(False, 1000)
            results = [client.exchange(packet, sent) for _ in range(5)]
        finally:
            link.close()
    assert results[0] is None and client.bad_answers == 1  # 5 garbage bytes: out of step
    assert results[1] is None and client.short_answers == 1
    assert results[2] is None and client.timeouts == 1
    assert all(r is not None and r.duty == 1000 for r in results[3:])  # back in step


@pytest.mark.realtime
@pytest.mark.parametrize('dropped, configured', [(0, True), (3, True), (10 ** 6, False)])
def test_configure_resends_reset_until_the_device_answers(tmp_path, dropped, configured):
    """Lost RESET answers cost resends within link_timeout_s; a silent device fails configure."""
    port = str(tmp_path / 'tty')
    loop = ExchangeLoop(ExchangeSettings(port=port, answer_timeout_s=0.05, link_timeout_s=1.0),
                        send=lambda message: None)
    with pty_device(port, _responder, itertools.repeat('drop', dropped)):
        try:
            success, text = loop._request_configure(True)
            timeouts = loop.client.timeouts if loop.client is not None else None
        finally:
            loop._close_port()
    assert success is configured, text
    if configured:
        assert timeouts >= dropped and 'device reset' in text
    else:
        assert 'no answer to RESET within 1 s' in text


def _wall_clock_responder(master, device, stop, faults=None):
    """
    Answer every packet on ``master`` with ``device``, on the wall clock.

    ``faults``, a dict, maps a fault to how many answers it applies to from now on: ``stray``
    sends one stray byte before each answer (the host reads them a byte out of step),
    ``reboot`` (any count) restarts the device's clock.
    """
    faults = faults if faults is not None else {}
    parser = protocol.PacketParser()
    start = time.monotonic()
    while not stop.is_set():
        if not select.select([master], [], [], 0.01)[0]:
            continue
        try:
            data = os.read(master, 256)
        except OSError:
            return
        for command in parser.feed(data):
            now = time.monotonic() - start
            if faults.pop('reboot', None):
                device = FirmwareEmulator(device.plant, device.motor, device.state, now_s=now)
            answer = protocol.pack_answer(device.handle(command, now))
            if faults.get('stray', 0) > 0:
                faults['stray'] -= 1
                answer = b'\x00' + answer
            os.write(master, answer)


def _exchanges_with_a_faulty_device(tmp_path, faults, count):
    """Return the client and its results of ``count`` zero-duty exchanges, one sound first."""
    port = str(tmp_path / 'tty')
    device = FirmwareEmulator(PLANT, initial_state=(0.0, math.pi, 0.0, 0.0))
    sent, packet = protocol.Command(protocol.STEP), protocol.pack_step(False, 0)
    with pty_device(port, _wall_clock_responder, device, faults):
        link = SerialLink(port)
        client = DeviceClient(link, timeout_s=0.5)
        try:
            time.sleep(0.2)  # the device has been up for 200 ms
            results = [client.exchange(packet, sent)]
            faults.update(faults.pop('after_first', {}))
            for _ in range(count):
                results.append(client.exchange(packet, sent))
                time.sleep(0.001)
        finally:
            link.close()
    return client, results


@pytest.mark.realtime
def test_answers_a_byte_out_of_step_are_refused_however_many_come_in_a_row(tmp_path):
    """
    Forty answers in a row read a byte late are all refused; the sound ones after are taken.

    At zero duty early in the device's uptime, such an answer passes every check but the
    clock's (the bool is the stamp's top byte, the echo the bool and the duty's low byte: all
    zero); its stamp is the true one times 256.
    """
    hanging = FirmwareEmulator(PLANT, initial_state=(0.0, math.pi, 0.0, 0.0))
    answer = protocol.pack_answer(hanging.handle(protocol.Command(protocol.STEP), 0.05))
    shifted = protocol.parse_answer(b'\x00' + answer[:-1], protocol.Command(protocol.STEP))
    assert shifted.timestamp_us == 256 * 50_000
    client, results = _exchanges_with_a_faulty_device(
        tmp_path, {'after_first': {'stray': 40}}, 45)
    assert results[0] is not None
    assert results[1:41] == [None] * 40 and client.bad_answers == 40
    assert all(r is not None for r in results[41:])
    assert 'device clock went from' in client.last_error


@pytest.mark.realtime
def test_a_rebooted_device_s_new_clock_is_taken_after_20_ms(tmp_path):
    """Its stamps start again from zero and count at the host's rate: taken, not refused."""
    client, results = _exchanges_with_a_faulty_device(
        tmp_path, {'after_first': {'reboot': 1}}, 60)
    assert results[0] is not None and results[1] is None
    refused = results.index(next(r for r in results[1:] if r is not None))
    assert 3 <= refused <= 40 and all(r is not None for r in results[refused:])
    assert results[refused].timestamp_us < results[0].timestamp_us


@pytest.mark.realtime
def test_configure_lets_the_firmwares_velocity_estimate_settle_after_reset(tmp_path):
    """A reconfigure with the arm 1 rad off zero: the RESET spike (-190 rad/s) is waited out."""
    port = str(tmp_path / 'tty')
    device = FirmwareEmulator(PLANT, initial_state=(1.0, math.pi, 0.0, 0.0), held=True)
    loop = ExchangeLoop(ExchangeSettings(port=port, answer_timeout_s=0.05, link_timeout_s=1.0),
                        send=lambda message: None)
    with pty_device(port, _wall_clock_responder, device):
        try:
            assert loop._request_configure(True)[0]
            answer = loop.client.exchange(protocol.pack_step(False, 0),
                                          protocol.Command(protocol.STEP))
        finally:
            loop._close_port()
    state = state_from_answer(answer, DriverLimits())
    assert state[0] == 0.0 and abs(state[2]) < 0.1  # counted from zero, and at rest


@pytest.mark.realtime
def test_a_reset_starts_the_velocity_estimate_again_from_the_devices(tmp_path):
    """
    The fallen pendulum set up again in one step (the fake device's hold), then ~/reset.

    The observer, carried on, read the step as hundreds of rad/s, and the first state after
    the reset latched ``runaway`` again. Started again, it reads the device at rest.
    """
    port = str(tmp_path / 'tty')
    device = FirmwareEmulator(PLANT, initial_state=(0.5, math.pi - 0.1, 0.0, 0.0))
    loop = ExchangeLoop(ExchangeSettings(port=port, answer_timeout_s=0.05, link_timeout_s=1.0,
                                         plant=PLANT), send=lambda message: None)

    def next_state():
        answer = loop.client.exchange(protocol.pack_step(False, 0),
                                      protocol.Command(protocol.STEP))
        state = loop.estimator.state(state_from_answer(answer, loop.settings.limits), answer,
                                     0.0)
        loop.supervisor.observe(state, time.monotonic(), 0.0)
        return state

    with pty_device(port, _wall_clock_responder, device):
        try:
            assert loop._request_configure(True)[0]
            swinging = [next_state() for _ in range(100)]
            device.place((0.0, math.radians(30.0), 0.0, 0.0))
            assert loop._request_reset()[0]
            after = [next_state() for _ in range(20)]
        finally:
            loop._close_port()
    assert max(abs(s[3]) for s in swinging) > 0.1  # the observer ran: it follows the swing
    assert max(abs(v) for s in after for v in s[2:]) < 1.0, after[:3]
    assert not loop.supervisor.tripped, loop.supervisor.faults


def _in_child(request, value, answer):
    # A thread started before the request: it must be pinned too (DDS starts its threads
    # before the fake device asks).
    threading.Thread(target=time.sleep, args=(5.0,), daemon=True).start()
    done, message = request(value)
    answer.send((done, message, os.sched_getscheduler(0), os.sched_getparam(0).sched_priority,
                 [os.sched_getaffinity(int(tid)) for tid in os.listdir('/proc/self/task')]))


def fifo_then_dropped(priority):
    """Ask for SCHED_FIFO at ``priority``, then drop it as the exchange loop does at its end."""
    done, message = set_realtime_priority(priority)
    return done, f'{message}; had {drop_realtime_priority()}'


def in_child(request, value):
    """
    Call ``request(value)`` in a fresh process; return what it got.

    (done, message, policy, priority, the affinity of each of its threads).
    """
    context = multiprocessing.get_context('spawn')
    reader, writer = context.Pipe(duplex=False)
    child = context.Process(target=_in_child, args=(request, value, writer))
    child.start()
    try:
        return reader.recv()
    finally:
        child.join(10.0)


@pytest.mark.realtime
def test_the_exchange_loop_asks_for_sched_fifo_and_says_what_it_got():
    """What the loop reports (its `scheduling` figure) is what the kernel applied."""
    done, message, policy, priority, _ = in_child(set_realtime_priority, 50)
    if done:  # root or CAP_SYS_NICE, or an rtprio limit of 50 at least
        assert message == 'SCHED_FIFO, priority 50'
        assert (policy, priority) == (os.SCHED_FIFO, 50)
    else:
        assert 'refused' in message and policy == os.SCHED_OTHER
    done, message, policy, _, _ = in_child(set_realtime_priority, 100)  # beyond 1-99: refused
    assert not done and 'realtime priority 100 refused' in message
    assert policy == os.SCHED_OTHER
    assert set_realtime_priority(0) == (False, 'normal scheduling')
    # The loop's end (run_exchange): back to normal scheduling before the process exits.
    done, message, policy, priority, _ = in_child(fifo_then_dropped, 50)
    assert message.endswith('had SCHED_FIFO' if done else 'had normal scheduling'), message
    assert (policy, priority) == (os.SCHED_OTHER, 0)


@pytest.mark.realtime
def test_cpu_affinity_pins_every_thread_of_the_process_and_says_what_it_got():
    """What the loop and the fake report (their `cpus`) is where each of their threads runs."""
    cpu = os.cpu_count() - 1
    done, message, _, _, affinities = in_child(set_cpu_affinity, cpu)
    assert done and message == str(cpu)
    assert len(affinities) >= 2 and all(a == {cpu} for a in affinities)
    everywhere = os.sched_getaffinity(0)
    done, message, _, _, affinities = in_child(set_cpu_affinity, -1)
    assert (done, message) == (False, 'any') and all(a == everywhere for a in affinities)
    done, message, _, _, _ = in_child(set_cpu_affinity, 4096)  # no such core
    assert not done and message.startswith('cpu 4096 refused')


@pytest.mark.realtime
def test_a_missing_port_is_a_link_error(tmp_path):
    with pytest.raises(LinkError, match='cannot open'):
        SerialLink(str(tmp_path / 'nothing'))
    plain = tmp_path / 'file'
    plain.write_text('')
    with pytest.raises(LinkError, match='not a usable serial port'):
        SerialLink(str(plain))


# -- the emulated firmware --

def test_encoders_are_quantised_and_counted_from_reset():
    device = FirmwareEmulator(PLANT, initial_state=(0.3, 0.2, 0.0, 0.0), held=True)
    # The answer to RESET carries what the loop pass before it stored: the old counts.
    before = device.handle(protocol.Command(protocol.RESET), 0.0)
    assert before.motor_position == pytest.approx(quantise(0.3, MOTOR_COUNTS))
    answer = device.handle(protocol.Command(protocol.STEP), 0.001)
    # The arm counts from where it was at RESET; the pendulum from hanging, as pi - q1 in
    # upstream's directions (upright = +-pi).
    assert answer.motor_position == 0.0
    assert answer.pendulum_position == pytest.approx(quantise(math.pi - 0.2, PENDULUM_COUNTS))
    assert quantise(0.01, MOTOR_COUNTS) == 0.0  # below one count of 2 pi / 400
    assert quantise(0.016, MOTOR_COUNTS) == pytest.approx(2 * math.pi / 400)
    device.state = (0.3 + 0.05, 0.2, 0.0, 0.0)
    answer = device.handle(protocol.Command(protocol.STEP), 0.002)
    assert answer.motor_position == pytest.approx(3 * 2 * math.pi / 400)  # 0.05 rad = 3.18 counts
    reset_here = FirmwareEmulator(PLANT, initial_state=(0.0, 0.2, 0.0, 0.0), pendulum_zero='reset',
                                  held=True)
    reset_here.handle(protocol.Command(protocol.RESET), 0.0)
    assert reset_here.handle(protocol.Command(protocol.STEP), 0.001).pendulum_position == 0.0


@pytest.mark.parametrize('signs', [(1.0, -1.0), (1.0, 1.0), (-1.0, -1.0)])
def test_the_driver_reads_back_our_state_when_its_signs_match_the_devices(signs):
    state = (0.4, 0.3, 0.0, 0.0)
    device = FirmwareEmulator(PLANT, initial_state=state, held=True, encoder_signs=signs)
    device.handle(protocol.Command(protocol.STEP), 0.001)
    answer = device.handle(protocol.Command(protocol.STEP), 0.002)
    limits = DriverLimits(arm_sign=signs[0], pendulum_sign=signs[1])
    read = state_from_answer(answer, limits)
    assert read[0] == pytest.approx(0.4, abs=2 * math.pi / MOTOR_COUNTS)
    assert read[1] == pytest.approx(0.3, abs=2 * math.pi / PENDULUM_COUNTS)
    default = state_from_answer(answer, DriverLimits())
    if signs == (1.0, -1.0):  # the package's defaults are upstream's robot
        assert default == read
    if signs[1] == 1.0:  # and read a pendulum counted the other way with the wrong sign
        assert default[1] == pytest.approx(-0.3, abs=1e-3)


def test_velocity_filter_is_the_firmwares():
    tau, dt = 0.005, 0.001
    velocity_filter = VelocityFilter(tau)
    velocity_filter.update(0.0, dt)
    # A ramp of 1 rad/s: v_k = (2 dt + (2 tau - dt) v_k-1) / (dt + 2 tau), so 1 - v_k falls by
    # (2 tau - dt) / (2 tau + dt) a pass (firmware.ino line 151).
    values = [velocity_filter.update(k * dt, dt) for k in range(1, 30)]
    ratio = (2 * tau - dt) / (2 * tau + dt)
    assert values == pytest.approx([1.0 - ratio ** k for k in range(1, 30)], rel=1e-12)


def test_a_reset_off_zero_spikes_the_firmwares_velocity_estimate():
    device = FirmwareEmulator(PLANT, initial_state=(1.0, 0.2, 0.0, 0.0), held=True)
    device.handle(protocol.Command(protocol.STEP), 0.1)
    device.handle(protocol.Command(protocol.RESET), 0.2)
    answer = device.handle(protocol.Command(protocol.STEP), 0.2005)  # one pass later
    # The encoders jumped by -1 rad in one 0.5 ms pass: -2 / (dt + 2 tau) = -190 rad/s.
    assert answer.motor_velocity == pytest.approx(-2 * quantise(1.0, MOTOR_COUNTS) / 0.0105,
                                                  rel=1e-6)
    later = device.handle(protocol.Command(protocol.STEP), 0.25)
    assert abs(later.motor_velocity) < 1e-3 * abs(answer.motor_velocity)


def test_while_the_watchdog_holds_the_motor_off_the_state_freezes():
    device = FirmwareEmulator(PLANT, initial_state=(0.0, 0.5, 0.0, 0.0))  # falling
    device.handle(protocol.Command(protocol.STEP), 0.0)
    device.advance(0.6)
    frozen = device.handle(protocol.Command(protocol.STEP), 1.2)
    # firmware.ino lines 137-141: the pass returns before reading the encoders, so the answer
    # holds the state of 0.5 s, though the pendulum has fallen on since.
    assert frozen.timestamp_us == pytest.approx(500_000, abs=600)
    moving = device.handle(protocol.Command(protocol.STEP), 1.3)
    assert moving.pendulum_position != frozen.pendulum_position
    assert moving.timestamp_us == pytest.approx(1_300_000, abs=1)


def test_the_device_watchdog_turns_the_motor_off_after_500_ms():
    device = FirmwareEmulator(PLANT, initial_state=(0.0, math.pi, 0.0, 0.0))  # hanging, at rest
    device.handle(protocol.Command(protocol.STEP, duty=20000), 0.0)
    device.advance(0.499)
    assert device.duty != 0.0 and device.watchdog_trips == 0
    device.advance(0.6)
    assert device.duty == 0.0 and device.watchdog_trips == 1
    before = energy(PLANT, device.state)
    device.advance(1.5)  # no torque, no friction: the energy stays what it was
    assert energy(PLANT, device.state) == pytest.approx(before, abs=1e-9)
    assert before > energy(PLANT, (0.0, math.pi, 0.0, 0.0)) + 0.1  # the 0.5 s of duty did work


def test_the_device_clock_leaves_out_the_emulators_own_pauses():
    clock = DeviceClock(max_step_s=0.02, wall_s=100.0)
    readings = [clock.read(wall) for wall in (100.001, 100.011, 100.091, 100.092)]
    # 10 ms steps are simulated in full; the 80 ms the emulator stood still count 20 ms.
    assert readings == pytest.approx([0.001, 0.011, 0.031, 0.032])
    assert clock.pauses == 1 and clock.paused_s == pytest.approx(0.06)
    wall_time = DeviceClock(max_step_s=0.0, wall_s=0.0)
    assert wall_time.read(5.0) == 5.0 and wall_time.pauses == 0
    with pytest.raises(ValueError):
        DeviceClock(max_step_s=-1.0, wall_s=0.0)


def test_a_held_pendulum_is_released_by_the_first_duty():
    device = FirmwareEmulator(PLANT, initial_state=(0.0, 0.5, 0.0, 0.0), held=True)
    device.handle(protocol.Command(protocol.STEP, duty=0), 0.5)
    assert device.state == (0.0, 0.5, 0.0, 0.0)
    device.handle(protocol.Command(protocol.STEP, duty=1), 0.6)
    device.advance(0.7)
    assert device.state[1] > 0.5  # falling


# -- the motor model --

def test_motor_model_inverts_and_saturates():
    motor = MotorParams()
    assert motor.stall_torque_nm == pytest.approx(6.25 * 0.235 * 24.0 / 8.0)
    for torque, speed in ((1.0, 0.0), (-2.0, 3.0), (0.5, -5.0)):
        duty, applied = motor.duty_for(torque, speed)
        assert applied == pytest.approx(torque) and motor.torque_at(duty, speed) == applied
    duty, applied = motor.duty_for(10.0, 2.0)
    assert duty == 1.0 and applied == pytest.approx(motor.torque_at(1.0, 2.0)) and applied < 4.41


# -- the safety supervisor --

def test_supervisor_zeroes_stale_saturates_and_limits_the_arm():
    supervisor = SafetySupervisor(DriverLimits(max_torque_nm=2.0, command_timeout_s=0.05,
                                               arm_soft_limit_rad=3.0))
    supervisor.observe((0.0, 0.0, 0.0, 0.0), 0.0, 0.0)  # upright: the torque gate opens
    assert supervisor.torque(1.0, 0.01, 0.0) == 1.0
    assert supervisor.torque(5.0, 0.01, 0.0) == 2.0
    assert supervisor.torque(1.0, 0.06, 0.0) == 0.0 and 'stale_command' in supervisor.warnings
    assert supervisor.torque(1.0, 0.01, 3.5) == 0.0  # outward at +3.5 rad
    assert supervisor.torque(-1.0, 0.01, 3.5) == -1.0  # back towards the centre
    assert supervisor.torque(None, None, 0.0) == 0.0


def gate_passes(supervisor, q1_deg, dq1=0.0):
    """Observe the pendulum at ``q1_deg``; return True if a torque reaches the motor."""
    supervisor.observe((0.0, math.radians(q1_deg), 0.0, dq1), 0.0, 0.0)
    return supervisor.torque(0.1, 0.0, 0.0) == 0.1


def test_the_torque_gate_waits_for_the_catch_window_and_closes_after_a_fall():
    """A hand lifts the pendulum from hanging: no torque until it is within 15 deg."""
    supervisor = SafetySupervisor(DriverLimits())
    lifted = [gate_passes(supervisor, q1) for q1 in (180.0, 120.0, 60.0, 20.0, 15.5)]
    assert lifted == [False] * 5
    assert 'within 15 deg of upright' in supervisor.warnings['torque_gate']
    assert gate_passes(supervisor, 14.0) and 'torque_gate' not in supervisor.warnings
    assert gate_passes(supervisor, -44.0)  # balancing, knocked: still driven
    assert not gate_passes(supervisor, -46.0)  # fallen: released
    assert not gate_passes(supervisor, -30.0)  # a hand brings it back: not yet
    assert gate_passes(supervisor, 10.0)
    supervisor.reset()
    assert not supervisor.gate  # activation and ~/reset close it
    assert gate_passes(supervisor, 5.0)


def test_the_swing_up_gate_opens_on_a_pendulum_hanging_still_and_stays_open():
    supervisor = SafetySupervisor(DriverLimits(torque_gate='catch_or_hanging'))
    assert not gate_passes(supervisor, 175.0, dq1=2.0)  # still swinging
    assert not gate_passes(supervisor, 150.0)  # held by a hand, 30 deg off hanging
    assert gate_passes(supervisor, -172.0)
    assert all(gate_passes(supervisor, q1, 5.0) for q1 in (120.0, 90.0, -60.0, 0.0))
    off = SafetySupervisor(DriverLimits(torque_gate='off'))
    assert gate_passes(off, 90.0)


@pytest.mark.parametrize('values, message', [
    ({'torque_gate': 'open'}, 'torque_gate must be one of catch, catch_or_hanging, off'),
    ({'catch_window_deg': 30.0, 'release_deg': 20.0}, 'release_deg must be >= catch_window'),
    ({'catch_window_deg': 0.0}, 'catch_window_deg'),
])
def test_bad_torque_gate_parameters_are_refused(values, message):
    with pytest.raises(ParameterError, match=message):
        DriverLimits.from_parameters(values)


@pytest.mark.parametrize('state, fault', [
    ((13.0, 0.0, 0.0, 0.0), 'revolution_limit'),
    ((0.0, 0.0, 41.0, 0.0), 'runaway'),
    ((0.0, 0.0, 0.0, -61.0), 'runaway'),
])
def test_supervisor_latches_limits_until_reset(state, fault):
    supervisor = SafetySupervisor(DriverLimits())
    supervisor.observe(state, 0.0, 0.0)
    assert fault in supervisor.faults and supervisor.torque(1.0, 0.0, 0.0) == 0.0
    supervisor.observe((0.0, 0.0, 0.0, 0.0), 0.001, 0.0)  # back in range: still latched
    assert supervisor.tripped
    assert [name for name, _ in supervisor.take_unreported()] == [fault]  # said once
    supervisor.observe(state, 0.0015, 0.0)
    assert supervisor.take_unreported() == []  # latched already: not said again
    assert fault in supervisor.reset() and supervisor.torque(1.0, 0.0, 0.0) == 0.0  # gate
    supervisor.observe((0.0, 0.0, 0.0, 0.0), 0.002, 0.0)
    assert supervisor.torque(1.0, 0.0, 0.0) == 1.0
    supervisor.observe(state, 0.003, 0.0)  # after a reset, latched anew: said anew
    assert [name for name, _ in supervisor.take_unreported()] == [fault]


def test_supervisor_detects_frozen_encoders_only_under_torque():
    supervisor = SafetySupervisor(DriverLimits(stale_encoder_s=0.2, stale_torque_nm=0.05))
    for k in range(500):  # 0.5 s without torque, frozen: a pendulum at rest is not a fault
        supervisor.observe((0.1, 0.2, 0.0, 0.0), k * 1e-3, 0.0)
    assert not supervisor.tripped
    for k in range(500, 699):
        supervisor.observe((0.1, 0.2, 0.0, 0.0), k * 1e-3, 0.5)
    assert not supervisor.tripped  # 199 ms under torque
    supervisor.observe((0.1, 0.2, 0.0, 0.0), 0.701, 0.5)
    assert 'stale_encoder' in supervisor.faults


def test_device_angles_map_to_the_contract():
    limits = DriverLimits()  # upstream's robot: the pendulum from hanging is pi - q1
    upright = protocol.Answer(0.5, math.pi, 1.0, -2.0, 0, False, 0)
    assert state_from_answer(upright, limits) == pytest.approx((0.5, 0.0, 1.0, 2.0))
    other_way = protocol.Answer(0.5, -math.pi + 0.1, 1.0, -2.0, 0, False, 0)
    assert state_from_answer(other_way, limits)[1] == pytest.approx(-0.1)
    counted_as_ours = DriverLimits(pendulum_sign=1.0)
    assert state_from_answer(upright, counted_as_ours) == pytest.approx((0.5, 0.0, 1.0, -2.0))
    assert state_from_answer(other_way, counted_as_ours)[1] == pytest.approx(0.1)
    flipped = DriverLimits(arm_sign=-1.0, pendulum_sign=1.0)
    assert state_from_answer(upright, flipped) == pytest.approx((-0.5, 0.0, -1.0, -2.0))


# -- the whole chain without DDS --

def run_chain(controller_type, seconds, extra_delay=0, stall_every=0, stall_s=0.02,
              plant=PLANT, motor=None, start_deg=30.0, overrides=None,
              files=('controller.yaml',), swing_overrides=None, velocity_estimate='observer',
              period_s=1e-3):
    """
    Emulated firmware + the driver's conversions and limits + a controller, every ``period_s``.

    The state a command is computed from is one period old when it is applied (it came with
    the previous answer); ``extra_delay`` periods more model a slower loop. Every
    ``stall_every`` periods the host stands still for ``stall_s`` while the device runs on with
    the last duty. With ``swing_overrides`` (a dict, may be empty) the controller is the
    swing-up supervisor (``swingup.*`` from ``files``, then these) around ``controller_type``,
    and the driver's torque gate opens for a still, hanging pendulum. Return (supervisor,
    device, peak applied torque, controller).
    """
    motor = motor or MotorParams()
    if swing_overrides is None:
        # The paper's catch from 30 deg: the torque gate's window opened to the start.
        limits = DriverLimits(catch_window_deg=max(DriverLimits.catch_window_deg,
                                                   start_deg + 5.0))
    else:
        limits = DriverLimits(torque_gate='catch_or_hanging')
    supervisor = SafetySupervisor(limits)
    device = FirmwareEmulator(plant, motor, (0.0, math.radians(start_deg), 0.0, 0.0), held=True)
    answer = device.handle(protocol.Command(protocol.RESET), 0.0)
    controller = load_controller(controller_type, 1e-3, plant=plant, files=files,
                                 **(overrides or {}))
    if swing_overrides is not None:
        values = load_parameters(files, 'controller')
        values.update({f'swingup.{name}': v for name, v in swing_overrides.items()})
        controller = make_swingup(controller, values, plant)
    estimator = AnswerEstimator(make_observer(ExchangeSettings(
        port='', motor=motor, plant=plant if velocity_estimate == 'observer' else None)))
    if velocity_estimate == 'true':  # what no driver has: the emulated pendulum's own state
        estimator.state = lambda measured, answer, duty: device.state
    pending = [0.0] * extra_delay
    peak = applied = duty = 0.0
    t = 0.0
    for k in range(1, int(round(seconds / period_s)) + 1):
        t += period_s + (stall_s if stall_every and k % stall_every == 0 else 0.0)
        state = estimator.state(state_from_answer(answer, limits), answer, duty)
        supervisor.observe(state, t, applied)
        pending.append(controller.step(t, *state))
        wanted = supervisor.torque(pending.pop(0), 0.0, state[0])
        duty, applied = motor.duty_for(wanted, state[2])
        sent = protocol.duty_of(duty)
        duty = protocol.fraction_of(*sent)
        answer = device.handle(protocol.Command(protocol.STEP, *sent), t)
        peak = max(peak, abs(applied))
    return supervisor, device, peak, controller


def upright(device, tolerance_deg=1.0):
    """Return True if the emulated pendulum is within ``tolerance_deg`` of upright."""
    return abs(math.remainder(device.state[1], 2.0 * math.pi)) < math.radians(tolerance_deg)


@pytest.mark.parametrize('controller_type', ['dual_ann', 'lqr'])
def test_the_chain_balances_through_quantised_filtered_encoders_and_the_motor(controller_type):
    supervisor, device, peak, _ = run_chain(controller_type, 6.0)
    assert not supervisor.tripped
    assert upright(device)  # upright after 6 s
    assert peak == pytest.approx(DriverLimits().max_torque_nm)  # the catch from 30 deg saturates


@pytest.mark.simulation
def test_the_loop_delay_and_stalls_each_controller_tolerates():
    """
    With the firmware's velocities the dual ANN loses the pendulum to a few ms of delay.

    Measured on the whole chain (quantised encoders, the motor, the paper's plant), with the
    host standing still for 20 ms every 0.5 s while the motor keeps its duty (docs/hardware.md):
    - the firmware's velocities: the dual ANN balances with 1 and 2 periods of extra delay, is
      3.3 deg off upright at 15 s with 3 and trips a fault (the arm winds up past 2 turns) with
      4; LQR with 4 periods and 50 ms stalls is 0.3 deg off;
    - the driver's observer (its default): the dual ANN is within 0.03 deg at 15 s with 6
      periods, and within 0.13 deg with 50 ms stalls.
    Through DDS on this machine the loop's delay is 1.1-1.3 ms at the median with a tail of
    3-4 ms at p90 (``loop_delay_*`` on the driver's /diagnostics).
    """
    def run(controller_type, extra_delay, stall_s, velocity_estimate):
        return run_chain(controller_type, 15.0, extra_delay, stall_every=500, stall_s=stall_s,
                         velocity_estimate=velocity_estimate)[:2]

    for extra_delay in (1, 2):
        supervisor, device = run('dual_ann', extra_delay, 0.02, 'firmware')
        assert not supervisor.tripped and upright(device)
    supervisor, device = run('dual_ann', 3, 0.02, 'firmware')
    assert not supervisor.tripped and upright(device, 5.0) and not upright(device, 1.0)
    supervisor, _ = run('dual_ann', 4, 0.02, 'firmware')
    assert 'revolution_limit' in supervisor.faults
    supervisor, device = run('lqr', 4, 0.05, 'firmware')
    assert not supervisor.tripped and upright(device, 1.0)
    for extra_delay, stall_s in ((6, 0.02), (1, 0.05)):
        supervisor, device = run('dual_ann', extra_delay, stall_s, 'observer')
        assert not supervisor.tripped and upright(device, 0.5)


ROBOT_FILES = ('controller.yaml', 'controller_armandpl.yaml')


@pytest.mark.simulation
def test_the_robot_s_gains_are_the_derived_ones():
    """config/controller_armandpl.yaml holds what analysis derives from the two plants."""
    robot = PlantParams.load('plant_armandpl.yaml')
    values = load_parameters(ROBOT_FILES, 'controller')
    assert values['lqr.r_weight'] == pytest.approx(armandpl.lqr_r_weight(PLANT, robot),
                                                   rel=1e-3)
    derived = qube.derived_gains(PLANT, robot, MotorParams.load(
        'motor_armandpl.yaml').stall_torque_nm)
    assert values['dual_ann.arm_rate_weight'] == pytest.approx(derived['rho'], rel=1e-3)
    assert values['dual_ann.torque_scale'] == pytest.approx(derived['torque_scale'], rel=1e-3)
    assert values['dual_ann.arm_lambda'] == pytest.approx(armandpl.dual_ann_arm_lambda(
        robot, values['dual_ann.lambda'], values['dual_ann.arm_rate_weight']), rel=1e-3)


@pytest.mark.simulation
@pytest.mark.parametrize('start_deg', [5.0, 14.9])
def test_the_robot_s_lqr_balances_the_emulated_robot_behind_its_winding(start_deg):
    """
    The Armandpl/furuta robot's plant, 24 V motor with its 30 ms winding, encoders, firmware.

    Released inside the torque gate's window, up to its edge: LQR with r from the paper's
    torque margin over gravity (analysis.armandpl.lqr_r_weight, 28.8) holds it within 1 deg,
    with the file's 0.5 N m limit and without; Bryson's rule with the stall torque (r = 0.05)
    spends the driver's whole 4 N m on it.
    """
    robot = PlantParams.load('plant_armandpl.yaml')
    motor = MotorParams.load('motor_armandpl.yaml')
    for limit in (None, math.inf):
        supervisor, device, _, _ = run_chain(
            'lqr', 6.0, plant=robot, motor=motor, start_deg=start_deg, files=ROBOT_FILES,
            overrides={} if limit is None else {'max_torque_nm': limit})
        assert not supervisor.tripped and upright(device, 1.0) and abs(device.state[0]) < 1.0
    supervisor, device, peak, _ = run_chain(
        'lqr', 6.0, plant=robot, motor=motor, start_deg=start_deg, files=ROBOT_FILES,
        overrides={'r_weight': 1.0 / motor.stall_torque_nm ** 2, 'max_torque_nm': math.inf})
    assert not supervisor.tripped and upright(device, 5.0)
    assert peak == pytest.approx(DriverLimits().max_torque_nm)


@pytest.mark.simulation
def test_the_robots_lqr_catch_from_10_deg_tolerates_5_ms_of_loop_delay():
    """
    The catch of test_ros2_cli's lifecycle launch, offline: the loop at 740 Hz (1.35 ms).

    The command applied 4 periods (5.4 ms) after its state was measured holds the robot within
    1 deg at 4 s; with 5 periods (6.75 ms) it is further off. That launch asserts its catch only
    where the driver's loop delay stayed within 5 ms at p90.
    """
    robot = PlantParams.load('plant_armandpl.yaml')
    motor = MotorParams.load('motor_armandpl.yaml')

    def run(extra_delay):
        return run_chain('lqr', 4.0, extra_delay, plant=robot, motor=motor, start_deg=10.0,
                         files=ROBOT_FILES, period_s=1.35e-3)[:2]

    supervisor, device = run(3)
    assert not supervisor.tripped and upright(device, 1.0)
    supervisor, device = run(4)
    assert not upright(device, 1.0)


@pytest.mark.simulation
@pytest.mark.parametrize('start_deg', [5.0, 10.0])
def test_the_dual_ann_s_derived_gains_hold_the_robot_through_the_driver_s_observer(start_deg):
    """
    The QUBE-Servo 2's derivation on the robot's plant, behind the robot's motor and encoders.

    With the driver's observer (furuta_ros.core.observer) and the derived arm weight
    (analysis.armandpl.dual_ann_arm_lambda) the law holds the emulated robot for 10 s, the arm
    within 1.5 rad; with the firmware's arm rate (400 counts per turn through a 5 ms filter:
    steps of 3 rad/s, each 0.8 N m through the back-EMF compensation) it falls, and without
    the arm weight the arm drifts to the soft limit, where the torque stops (docs/hardware.md,
    "Gains for the robot").
    """
    robot = PlantParams.load('plant_armandpl.yaml')
    motor = MotorParams.load('motor_armandpl.yaml')
    start = (0.0, math.radians(start_deg), 0.0, 0.0)
    scenario = Scenario(name='robot', duration_s=6.0, initial_state=start,
                        plant_files=('plant_armandpl.yaml',))
    controller = load_controller('dual_ann', 1e-3, plant=robot, files=ROBOT_FILES)
    assert not simulate(robot, controller, scenario).fell

    def run(**options):
        return run_chain('dual_ann', 10.0, plant=robot, motor=motor, start_deg=start_deg,
                         files=ROBOT_FILES, **options)[:3]

    supervisor, device, peak = run()
    assert not supervisor.tripped and upright(device, 3.0) and peak < 0.1
    assert abs(device.state[0]) < 1.5
    _, device, _ = run(velocity_estimate='firmware')
    assert not upright(device, 45.0)


@pytest.mark.simulation
def test_the_dual_ann_holds_the_robot_at_the_graph_s_loop_rate_not_below_it():
    """
    The dual ANN needs about 700 Hz on the robot; the graph here runs at 740-920 Hz.

    The hardware graph's loop on this two-core machine: 1.1-1.35 ms mean period (the driver's
    ``period_mean_s``), the command one period late. The dual ANN holds the robot there, and
    loses it at 1.6 ms even with the true state: it needs about 700 Hz (docs/hardware.md).
    LQR holds it at 2 ms.
    """
    robot = PlantParams.load('plant_armandpl.yaml')
    motor = MotorParams.load('motor_armandpl.yaml')

    def run(controller_type, period_s, velocity_estimate='observer'):
        return run_chain(controller_type, 10.0, 1, plant=robot, motor=motor, start_deg=8.0,
                         files=ROBOT_FILES, period_s=period_s,
                         velocity_estimate=velocity_estimate)[:2]

    for period_s in (1.1e-3, 1.35e-3):
        supervisor, device = run('dual_ann', period_s)
        assert not supervisor.tripped and upright(device, 3.0), period_s
    _, device = run('dual_ann', 1.6e-3, 'true')
    assert not upright(device, 45.0)
    supervisor, device = run('lqr', 2e-3)
    assert not supervisor.tripped and upright(device, 1.0)


@pytest.mark.simulation
def test_without_the_arm_weight_the_dual_ann_lets_the_robot_s_arm_drift_to_its_soft_limit():
    """
    Hold the robot with lambda0 = 0 (the paper's form) until the arm reaches its soft limit.

    From 10 deg the arm is 3.7 rad out at 10 s, and at the soft limit (one turn) before 30 s,
    where the torque stops and the pendulum falls.
    """
    robot = PlantParams.load('plant_armandpl.yaml')
    supervisor, device, _, _ = run_chain(
        'dual_ann', 30.0, plant=robot, motor=MotorParams.load('motor_armandpl.yaml'),
        start_deg=10.0, files=ROBOT_FILES, overrides={'arm_lambda': 0.0})
    assert not upright(device, 45.0) and abs(device.state[0]) > 6.0


@pytest.mark.simulation
def test_the_dual_ann_catches_the_robot_from_13_deg_not_from_the_gate_s_edge():
    """
    The dual ANN's catch on the emulated robot ends between 13 and 14.9 deg; friction ends it.

    With the observer it holds the robot from 13 deg, not from 14.9; without the arm's
    friction (8e-3 N m Coulomb, a fifth of the law's 0.04 N m) it holds it from 14.9 deg even
    behind the winding. The catch window for it is 10 deg (docs/hardware.md).
    """
    robot = PlantParams.load('plant_armandpl.yaml')
    motor = MotorParams.load('motor_armandpl.yaml')
    for start_deg, plant, holds in ((13.0, robot, True), (14.9, robot, False),
                                    (14.9, robot.without_friction(), True)):
        supervisor, device, _, _ = run_chain('dual_ann', 6.0, plant=plant, motor=motor,
                                             start_deg=start_deg, files=ROBOT_FILES)
        assert upright(device, 3.0) == holds, (start_deg, plant.friction)


def test_the_robot_s_swingup_gains_are_the_derived_ones():
    """The swingup section of controller_armandpl.yaml is analysis.armandpl.swingup_gains."""
    derived = armandpl.swingup_gains(PLANT, PlantParams.load('plant_armandpl.yaml'),
                                     MotorParams.load('motor_armandpl.yaml'))
    values = load_parameters(ROBOT_FILES, 'controller')
    for name, value in derived.items():
        assert values[f'swingup.{name}'] == pytest.approx(value, rel=1e-4), name
    # The paper's dimensionless energy gain c k alone would leave the robot's pendulum short
    # of upright: the friction bound is the larger.
    assert derived['k_energy'] > 4.0 * 50.0 * PLANT.k[2] / PlantParams.load(
        'plant_armandpl.yaml').k[2]


def test_the_derived_swingup_brings_the_robot_s_model_up_behind_a_torque_source():
    """Offline, no motor: the derived gains (no rate servo) swing up and catch within 3 s."""
    robot = PlantParams.load('plant_armandpl.yaml')
    values = load_parameters(ROBOT_FILES, 'controller')
    values['swingup.arm_rate_servo'] = 0.0
    controller = make_swingup(load_controller('lqr', 1e-3, plant=robot, files=ROBOT_FILES),
                              values, robot)
    scenario = Scenario(name='robot swing-up', duration_s=6.0,
                        initial_state=(0.0, math.pi, 0.0, 0.0), fall_limit_rad=math.inf,
                        plant_files=('plant_armandpl.yaml',))
    result = simulate(robot, controller, scenario)
    caught = result.t[np.argmax(result.signals['balancing'] > 0.5)]
    assert result.signals['catches'][-1] == 1 and 0.0 < caught < 3.0
    assert abs(math.remainder(result.state[-1, 1], 2.0 * math.pi)) < math.radians(1.0)
    assert np.abs(result.state[:, 0]).max() < 2.0 * math.pi  # inside the arm's soft limit


@pytest.mark.simulation
def test_the_robot_swings_up_from_hanging_through_its_motor_only_with_the_rate_servo():
    """
    The whole chain under 24 V and the file's 0.5 N m: swing-up, catch, LQR, in 10 s.

    Without the rate servo the torque the law asks for (14 mN m from rest) is spent by the
    back-EMF within the period, and the driver's compensation works from an arm rate that
    moves in 3 rad/s steps: the arm barely turns and the pendulum stays down.
    """
    robot = PlantParams.load('plant_armandpl.yaml')
    motor = MotorParams.load('motor_armandpl.yaml')
    supervisor, device, peak, controller = run_chain(
        'lqr', 10.0, plant=robot, motor=motor, start_deg=180.0, files=ROBOT_FILES,
        swing_overrides={})
    assert not supervisor.tripped and controller.catches == 1 and controller.balancing
    assert upright(device, 1.0) and abs(device.state[0]) < 2.0 * math.pi
    assert peak <= 0.5 + 1e-9
    supervisor, device, _, controller = run_chain(
        'lqr', 10.0, plant=robot, motor=motor, start_deg=180.0, files=ROBOT_FILES,
        swing_overrides={'arm_rate_servo': 0.0})
    assert controller.catches == 0 and not upright(device, 90.0)


# -- the configure self-test (hardware/selftest.py) --

class EmulatedLink:
    """The emulated robot behind ``run_self_test``'s exchange, on a clock of its own."""

    def __init__(self, encoder_signs=(1.0, -1.0), initial=(0.0, math.pi, 0.0, 0.0),
                 answer_every=1, held=False):
        self.device = FirmwareEmulator(PlantParams.load('plant_armandpl.yaml'),
                                       MotorParams.load('motor_armandpl.yaml'), initial,
                                       encoder_signs=encoder_signs, held=held)
        self.now = 0.0
        self.count = 0
        self.answer_every = answer_every
        self.device.handle(protocol.Command(protocol.RESET), 0.0)

    def clock(self):
        return self.now

    def exchange(self, negative, duty):
        self.now += 1e-3
        self.count += 1
        answer = self.device.handle(protocol.Command(protocol.STEP, negative, duty), self.now)
        return answer if self.count % self.answer_every == 0 else None


def self_test(link):
    return run_self_test(link.exchange, DriverLimits(), SelfTestSettings(), 1e-3, link.clock)


def test_the_self_test_passes_the_robot_as_upstream_wires_it():
    link = EmulatedLink()
    summary = self_test(link)
    assert summary.startswith('self-test passed: 1000 answers/s'), summary
    assert link.device.duty == 0.0  # zero duty again at the end
    assert 0.04 < link.device.state[0] < 0.15  # the arm turned 0.08 rad, no more


@pytest.mark.parametrize('signs, reason', [((1.0, 1.0), 'pendulum_sign is reversed'),
                                           ((-1.0, -1.0), 'arm_sign is reversed')])
def test_the_self_test_refuses_a_reversed_direction(signs, reason):
    link = EmulatedLink(encoder_signs=signs)
    with pytest.raises(SelfTestError, match=reason):
        self_test(link)
    assert link.device.duty == 0.0


def test_the_self_test_refuses_a_pendulum_off_hanging_a_slow_link_and_a_dead_motor():
    with pytest.raises(SelfTestError, match='29.8 deg from hanging'):
        self_test(EmulatedLink(initial=(0.0, math.pi - 0.52, 0.0, 0.0), held=True))
    with pytest.raises(SelfTestError, match='answers/s, below 100'):
        self_test(EmulatedLink(answer_every=20))
    link = EmulatedLink()
    link.device.frozen = True  # the encoders stop counting: as if nothing moved
    with pytest.raises(SelfTestError, match='turned the arm'):
        self_test(link)


@pytest.mark.realtime
def test_a_host_held_up_before_it_reads_an_answer_does_not_refuse_the_next_one():
    """
    The device counts from the earlier packet's sending to the later answer's reading.

    A host that read one answer 20 ms late (a stall of its own) sees the next answer's stamp
    20 ms on after 1 ms of its reads: in step, as the device's clock is. A stamp 256 times too
    far (a byte out of step) is still refused.
    """
    client = DeviceClient(link=None)
    client._check_stamp(1_000, 0.0000, 0.0210)  # sent at 0, read 21 ms later
    client._check_stamp(21_500, 0.0212, 0.0220)  # the next exchange: 1 ms on
    with pytest.raises(protocol.ProtocolError, match='out of step'):
        client._check_stamp(21_500 + 256 * 1_000, 0.0221, 0.0230)
    with pytest.raises(protocol.ProtocolError, match='out of step'):
        client._check_stamp(21_400, 0.0231, 0.0240)  # backwards
