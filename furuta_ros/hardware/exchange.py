"""
The driver's exchange loop, in a process of its own: the port, the safety rules, the deadlines.

The hardware driver node is a ROS 2 process: its publishes can block inside the middleware and
its Python threads share one interpreter lock (rclpy holds it while publishing). A loop there
holds the motor's last duty for as long as the node stands still, and its command watchdog
cannot fire while it stands. So the loop that talks to the device runs here, in a child
process without rclpy (``ExchangeProcess`` starts it), like the real-time thread of a
ros2_control hardware interface:

- at each deadline (``period_s``) it sends one STEP with the torque the SafetySupervisor lets
  through (furuta_ros.hardware.safety) converted to a duty by the motor model, and reads the
  answer; states go to the node through a pipe, with their measurement time;
- the node's commands come through another pipe, each with the monotonic time the node received
  it: a command older than ``command_timeout_s`` gives zero torque, whether the controller died
  or the node itself stopped passing commands on;
- if the node dies, the pipe closes: the loop sends zero duty, closes the port and ends;
- a failed port is reopened with exponential backoff; its link fault stays until ``reset``.

Messages are tuples; node -> loop: ``('command', torque, received_ns, basis)`` (``basis``: the
number of the newest state the node had published), requests ``('configure', reset_device)``,
``('activate',)``, ``('deactivate',)``, ``('estop',)``, ``('reset',)``, ``('release',)``,
``('stop',)``, each answered by ``('reply', name, success, message)``. Loop -> node:
``('state', number, stamp_ns, q0, q1, dq0, dq1, applied_torque, duty, device_us)`` while active
(the torque and duty of the packet before the one this state answers: the device measures a
state before it applies its packet's duty, firmware.ino lines 128-134, so these are the ones it
applied over the period that ended at the state; ``device_us`` the answer's own timestamp, the
device's clock at the measurement),
``('status', dict)`` every ``stats_period_s``, ``('warn', text)``, ``('info', text)``.
"""

from dataclasses import dataclass, field
import math
import multiprocessing
import os
import queue
import signal
import threading
import time
from typing import Optional

from . import protocol
from .link import DeviceClient, LinkError, SerialLink
from .safety import DriverLimits, SafetySupervisor, state_from_answer
from .scheduling import drop_realtime_priority, set_cpu_affinity, set_realtime_priority
from .selftest import run_self_test, SelfTestError, SelfTestSettings
from ..core.motor import MotorParams
from ..core.observer import ObserverNoise, StateObserver
from ..core.plant import PlantParams
from ..core.timing import LatencyHistogram, LoopStats

LINK_COUNTERS = ('exchanges', 'timeouts', 'short_answers', 'bad_answers')
REQUESTS = ('configure', 'activate', 'deactivate', 'estop', 'reset', 'release', 'stop')
RESET_SETTLE_S = 10 * 0.005  # ten of the firmware's velocity filter tau (firmware.ino line 52)


@dataclass(frozen=True)
class ExchangeSettings:
    """Everything the exchange loop needs (the driver's parameters)."""

    port: str
    baud: int = 921600
    period_s: float = 0.001
    answer_timeout_s: float = 0.005
    link_timeout_s: float = 0.5
    backoff_s: tuple = (0.1, 2.0)
    stats_period_s: float = 1.0
    command_grace_s: float = 0.0005
    realtime_priority: int = 0
    cpu_affinity: int = -1
    limits: DriverLimits = field(default_factory=DriverLimits)
    motor: MotorParams = field(default_factory=MotorParams)
    self_test: Optional[SelfTestSettings] = None  # None: no self-test at configure
    # The velocities published: the firmware's (None) or the observer's on this model.
    plant: Optional[PlantParams] = None
    observer_noise: ObserverNoise = field(default_factory=ObserverNoise)


def make_observer(settings: ExchangeSettings) -> Optional[StateObserver]:
    """Return the state observer the settings ask for (furuta_ros.core.observer), or None."""
    if settings.plant is None:
        return None
    counts = (protocol.MOTOR_COUNTS, protocol.PENDULUM_COUNTS)
    return StateObserver(settings.plant, settings.motor, settings.period_s,
                         [2.0 * math.pi / n for n in counts], settings.observer_noise)


class AnswerEstimator:
    """
    The state to publish from each answer: measured angles, the observer's velocities if any.

    The answer to a packet carries the state the device stored before that packet's duty took
    effect (firmware.ino lines 128-134), so between one answer and the next the device applied
    the first one's packet's duty, over the interval their stamps give.
    """

    def __init__(self, observer: Optional[StateObserver]):
        self.observer = observer
        self._last_stamp_us, self._last_duty = None, 0.0

    def restart(self):
        """Start the estimate again from the next answer."""
        self._last_stamp_us = None
        if self.observer is not None:
            self.observer.reset()

    def lost(self, duty_sent: float):
        """
        Note a packet that went unanswered: the device most likely applies its duty anyway.

        The estimate goes on from the next answer, over the interval the stamps give (the
        observer starts again only after a gap of RESTART_AFTER_PERIODS periods): a restart
        would hand the law the firmware's velocities, steps of 3 rad/s, at every lost answer.
        """
        self._last_duty = duty_sent

    def state(self, measured: tuple, answer: protocol.Answer, duty_sent: float) -> tuple:
        """Return (q0, q1, dq0, dq1) for ``answer`` to the packet of duty ``duty_sent``."""
        if self.observer is None:
            return measured
        elapsed_s = -1.0  # no previous answer: the observer starts again
        if self._last_stamp_us is not None:
            elapsed_s = ((answer.timestamp_us - self._last_stamp_us)
                         % protocol.STAMP_WRAP) * 1e-6
        estimate = self.observer.update(measured, self._last_duty, elapsed_s)
        self._last_stamp_us, self._last_duty = answer.timestamp_us, duty_sent
        return tuple(measured[:2]) + tuple(estimate[2:])


class ExchangeLoop:
    """
    The loop itself (see the module docstring); ``send`` delivers messages to the node.

    Runs in the child process (``run_exchange``); tests can run it in a thread.
    """

    def __init__(self, settings, send):
        self.settings = settings
        self.send = send
        self.supervisor = SafetySupervisor(settings.limits)
        self.stats = LoopStats(settings.period_s)
        self.rtt = LatencyHistogram()
        self.loop_delay = LatencyHistogram()  # from measuring a state to applying its answer
        self.link = self.client = None
        self.counters = dict.fromkeys(LINK_COUNTERS, 0)  # over the whole run, reopens included
        self.configured = self.active = self.stopped = False
        self.reconnects = 0
        self.scheduling = 'normal scheduling'  # run_exchange's SCHED_FIFO request, if any
        self.cpus = 'any'  # run_exchange's affinity request, if any
        self.published = 0
        self.waited = 0  # cycles that waited for the answer to the newest state
        self._backoff_s = settings.backoff_s[0]
        self._reconnect_at = None
        self._last_answer_s = None
        self._command, self._command_ns, self._command_basis = None, None, None
        self._measured_ns = {}  # state number -> monotonic ns of its answer (the last few)
        self._state = None
        self._sent = (0.0, 0.0)  # (torque, duty fraction) of the last packet sent
        self.estimator = AnswerEstimator(make_observer(settings))

    # -- the loop --
    def run(self, inbox):
        """Serve ``inbox`` (a multiprocessing Connection) and the device until stopped."""
        period = int(round(self.settings.period_s * 1e9))
        grace = int(round(self.settings.command_grace_s * 1e9))
        start = last_tick = time.monotonic_ns()
        next_status = start
        k = 0
        while not self.stopped:
            k += 1
            deadline = start + k * period
            self._take_messages(inbox, deadline)
            if self._awaiting_command():
                self.waited += 1
                self._take_messages(inbox, deadline + grace, until=self._answered)
            now = time.monotonic_ns()
            if now - deadline > period:
                k = (now - start) // period  # a missed tick is not made up for
            if now >= next_status:
                self._send_status()
                next_status = now + int(self.settings.stats_period_s * 1e9)
            if self.supervisor.unreported:  # latched in the last cycle or by a request
                self._report_latched()
            if self.stopped or not self.configured:
                continue
            if self.link is None:
                self._try_reconnect()
                continue
            self._cycle(now, deadline, last_tick)
            last_tick = now
        self._release()

    def _awaiting_command(self):
        """
        Return True while the controller's answer to the newest published state is missing.

        The controller answers each state with one command; the node tags each command with the
        number of the newest state it had published. Where the link's round trip and the path
        through the node, DDS and the controller take about one period together, the answer
        misses the next deadline more often than not, and the loop's delay doubles; waiting up
        to ``command_grace_s`` for it applies it one period earlier (docs/hardware.md).
        """
        return (self.active and self.settings.command_grace_s > 0.0 and self.published > 0
                and (self._command_basis or 0) < self.published)

    def _answered(self):
        return not self._awaiting_command()

    def _take_messages(self, inbox, deadline_ns, until=None):
        """Handle messages until the deadline or ``until()`` (all that are waiting, at least)."""
        while not self.stopped and not (until and until()):
            remaining = max(deadline_ns - time.monotonic_ns(), 0) * 1e-9
            try:
                if not inbox.poll(remaining):
                    return
                message = inbox.recv()
            except (EOFError, OSError):
                self._host_lost()
                return
            self.handle(message)

    def _host_lost(self):
        """Stop: the node died (its end of the pipe closed); run() then zeroes and closes."""
        self.stopped = True

    # -- messages from the node --
    def handle(self, message):
        """Apply one message from the node."""
        kind = message[0]
        if kind == 'command':
            _, torque, received_ns, basis = message
            self._command, self._command_ns, self._command_basis = torque, received_ns, basis
            return
        if kind not in REQUESTS:
            self.send(('warn', f'unknown message {kind!r} ignored'))
            return
        success, text = getattr(self, f'_request_{kind}')(*message[1:])
        self.send(('reply', kind, success, text))

    def _request_configure(self, reset_device):
        passed = ''
        try:
            self._connect()
            if reset_device:
                self._reset_device()
            if self.settings.self_test is not None:
                passed = '; ' + self._self_test()
        except (LinkError, SelfTestError) as error:
            self._close_port()
            return False, str(error)
        self.configured = True
        return True, (f'{self.settings.port} open' + (', device reset' if reset_device else '')
                      + passed)

    def _self_test(self):
        """Pulse the motor and read the directions back (furuta_ros.hardware.selftest)."""
        def exchange(negative, duty):
            return self.client.exchange(protocol.pack_step(negative, duty),
                                        protocol.Command(protocol.STEP, negative=negative,
                                                         duty=duty))
        return run_self_test(exchange, self.settings.limits, self.settings.self_test,
                             self.settings.period_s)

    def _reset_device(self):
        """
        Send RESET until the device answers, for ``link_timeout_s`` at most.

        The host keeps in step by resending after a timeout (the protocol's answers carry no
        start sequence), and RESET is idempotent, so a lost answer costs one more RESET, not the
        configure: a host that stands still for longer than one 5 ms answer timeout (a
        virtual machine does, for up to 0.1 s) must not fail it.
        """
        deadline = time.monotonic() + self.settings.link_timeout_s
        while self.client.exchange(protocol.pack_reset()) is None:
            if time.monotonic() >= deadline:
                raise LinkError(f'no answer to RESET within {self.settings.link_timeout_s:g} s:'
                                f' {self.client.last_error}')
        self._settle_velocity_filter()
        self.estimator.restart()

    def _settle_velocity_filter(self):
        """
        Exchange zero duty for RESET_SETTLE_S: the firmware's velocity estimate spikes at RESET.

        RESET zeroes the encoders but not the positions the firmware's filter remembers, so the
        next loop pass sees the arm jump to zero within microseconds (firmware.ino lines 57 and
        151): about -190 rad/s per rad the arm was off zero, decaying with tau = 5 ms, which
        latched a spurious ``runaway`` fault. Ten tau leave e^-10 of it. (More than 500 ms
        after the last packet the firmware's state had frozen and the jump spreads over that
        time: no spike.)
        """
        zero = protocol.pack_step(False, 0)
        sent = protocol.Command(protocol.STEP)
        settled = time.monotonic() + RESET_SETTLE_S
        while time.monotonic() < settled:
            self.client.exchange(zero, sent)

    def _request_activate(self):
        self.active = True
        self.supervisor.close_gate()
        return True, 'torque enabled'

    def _request_deactivate(self):
        self.active = False
        self._send_zero()
        return True, 'zero torque'

    def _request_estop(self):
        self.supervisor.latch('estop', 'e-stop requested')
        return True, 'e-stop latched: zero torque until ~/reset'

    def _request_reset(self):
        if self.link is None:
            return False, 'the port is not open: nothing to reset yet'
        cleared = self.supervisor.reset()
        self._command, self._command_ns = None, None  # a fresh command is needed
        # A hand has set the robot up again, against the observer's model (as before the
        # gate opens): its estimate starts again from the device's own velocities. Carried on,
        # a pendulum set at its pose faster than the model's dynamics gave an estimate off by
        # hundreds of rad/s, whose first state after the reset latched runaway again.
        self.estimator.restart()
        return True, ('cleared: ' + ', '.join(sorted(cleared))) if cleared else 'no fault'

    def _request_release(self):
        self._release()
        return True, 'zero torque, port closed'

    def _request_stop(self):
        self.stopped = True
        return True, 'stopping'

    # -- the port --
    def _connect(self):
        self.link = SerialLink(self.settings.port, self.settings.baud)
        self.client = DeviceClient(self.link, self.settings.answer_timeout_s)
        self._last_answer_s = time.monotonic()
        self.estimator.restart()

    def _close_port(self):
        if self.client is not None:
            for name in LINK_COUNTERS:
                self.counters[name] += getattr(self.client, name)
        if self.link is not None:
            self.link.close()
        self.link = self.client = None

    def _send_zero(self):
        """Best effort: command zero duty once (the device's own watchdog is the backstop)."""
        self._sent = (0.0, 0.0)
        if self.client is None:
            return
        try:
            self.client.exchange(protocol.pack_step(False, 0))
        except LinkError:
            pass

    def _release(self):
        self.active = self.configured = False
        self._send_zero()
        self._close_port()
        self._reconnect_at = None

    def _lose_link(self, error):
        self.supervisor.latch('link', str(error))
        self.send(('warn', f'link lost: {error}; reopening in {self._backoff_s:g} s'))
        self._close_port()
        self._schedule_reconnect()

    def _schedule_reconnect(self):
        self._reconnect_at = time.monotonic() + self._backoff_s
        self._backoff_s = min(2.0 * self._backoff_s, self.settings.backoff_s[1])

    def _try_reconnect(self):
        if self._reconnect_at is None or time.monotonic() < self._reconnect_at:
            return
        try:
            self._connect()
        except LinkError as error:
            self.send(('warn', f'reopen failed: {error}; next in {self._backoff_s:g} s'))
            self._schedule_reconnect()
            return
        self.reconnects += 1
        self._backoff_s = self.settings.backoff_s[0]
        self._reconnect_at = None
        self.send(('warn', f'reconnected to {self.settings.port}; torque stays off until '
                           '~/reset'))

    # -- one cycle --
    def _cycle(self, now_ns, deadline_ns, last_tick_ns):
        age = None if self._command_ns is None else (now_ns - self._command_ns) * 1e-9
        arm_angle, arm_speed = (self._state[0], self._state[2]) if self._state else (0.0, 0.0)
        wanted = self.supervisor.torque(self._command if self.active else None, age, arm_angle)
        duty, applied = self.settings.motor.duty_for(wanted, arm_speed) if wanted else (0.0, 0.0)
        if wanted and self._command_basis in self._measured_ns:
            self.loop_delay.record((now_ns - self._measured_ns[self._command_basis]) * 1e-9)
        negative, duty_u16 = protocol.duty_of(duty)
        sent = protocol.Command(protocol.STEP, negative=negative, duty=duty_u16)
        # A state's effort and duty are the last packet's: the device applied them over the
        # period that ended at the state (the simulator's convention), this packet's after it.
        before, self._sent = self._sent, (applied, protocol.fraction_of(negative, duty_u16))
        tic = time.monotonic_ns()
        try:
            answer = self.client.exchange(protocol.pack_step(negative, duty_u16), sent)
        except LinkError as error:
            self._lose_link(error)
            return
        measured_ns = time.monotonic_ns()
        self.rtt.record((measured_ns - tic) * 1e-9)
        self.stats.record((now_ns - last_tick_ns) * 1e-9, (now_ns - deadline_ns) * 1e-9,
                          answer is not None, age if age is not None else math.inf)
        if answer is None:
            self.estimator.lost(protocol.fraction_of(negative, duty_u16))
            self._exchange_failed()
            return
        self._last_answer_s = measured_ns * 1e-9
        state = self.estimator.state(state_from_answer(answer, self.settings.limits), answer,
                                     protocol.fraction_of(negative, duty_u16))
        self._state = state
        closed = self.supervisor.gate is None
        self.supervisor.observe(state, measured_ns * 1e-9, applied)
        if closed and self.supervisor.gate is not None:
            # Until now a hand may have held the pendulum, against the observer's model.
            self.estimator.restart()
        if self.active:
            self.published += 1
            self._measured_ns[self.published] = measured_ns
            self._measured_ns.pop(self.published - 64, None)
            self.send(('state', self.published, time.time_ns()) + state + before
                      + (answer.timestamp_us,))

    def _exchange_failed(self):
        self.send(('warn', f'exchange failed: {self.client.last_error}'))
        silent_s = time.monotonic() - self._last_answer_s
        if silent_s >= self.settings.link_timeout_s:
            self.supervisor.latch('link', f'no valid answer for {silent_s * 1e3:.0f} ms: '
                                          f'{self.client.last_error}')

    def _report_latched(self):
        """Say which faults have latched since the last report (any cause, any place)."""
        for name, message in self.supervisor.take_unreported():
            self.send(('warn', f'fault latched: {name}: {message}: zero torque until ~/reset'))

    # -- status --
    def status(self):
        """Return the loop's figures: state, faults, counters, loop and latency statistics."""
        supervisor = self.supervisor
        counters = dict(self.counters)
        if self.client is not None:
            for name in LINK_COUNTERS:
                counters[name] += getattr(self.client, name)
        figures = {'faults': dict(supervisor.faults), 'warnings': dict(supervisor.warnings),
                   'link': 'open' if self.link is not None else 'closed',
                   'reconnects': self.reconnects, 'published_states': self.published,
                   'waited_for_command': self.waited,
                   'active': self.active, 'configured': self.configured, 'pid': os.getpid(),
                   'torque_gate': supervisor.gate or 'closed',
                   'scheduling': self.scheduling, 'cpus': self.cpus,
                   **counters}
        summary = self.stats.summary()
        self.stats.window_reset()
        figures.update({k: f'{v:.9g}' for k, v in summary.items()})
        for name, histogram in (('rtt', self.rtt), ('loop_delay', self.loop_delay)):
            for q in (50, 90, 99):
                value = histogram.percentile(q)
                if value is not None:
                    figures[f'{name}_p{q}_s'] = f'{value:.6f}'
            if histogram.count:
                figures[f'{name}_max_s'] = f'{histogram.max_s:.6f}'
        return figures

    def _send_status(self):
        self.send(('status', self.status()))


def _exit_on_signal(signum, _frame):
    raise SystemExit(128 + signum)


def run_exchange(settings, inbox, outbox):
    """Entry point of the child process: run the loop until stopped or orphaned."""
    # Ctrl-C reaches the whole process group: the node stops the loop in its own shutdown, or
    # the loop stops itself when the node is gone. SIGTERM ends it through the cleanup below.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_on_signal)

    def send(message):
        try:
            outbox.send(message)
        except (BrokenPipeError, OSError):
            pass  # the node is gone; the inbox says so next

    loop = ExchangeLoop(settings, send)
    if settings.cpu_affinity >= 0:
        done, loop.cpus = set_cpu_affinity(settings.cpu_affinity)
        send(('info' if done else 'warn', f'exchange loop: cpu {loop.cpus}'))
    if settings.realtime_priority > 0:
        done, loop.scheduling = set_realtime_priority(settings.realtime_priority)
        send(('info' if done else 'warn', f'exchange loop: {loop.scheduling}'))
    try:
        loop.run(inbox)
    finally:
        loop._release()
        # Zero duty is sent: the rest (the report, the exit) runs at normal priority, or a
        # fake device pinned to this core at a lower one stalls and applies no zero.
        drop_realtime_priority()
        send(('status', loop.status()))
        outbox.close()


class ExchangeProcess:
    """
    The node's handle on the exchange loop's process.

    ``on_message(message)`` is called on a reader thread for every state, status and log line;
    replies to ``request`` are returned to the caller. ``on_exit(exitcode)`` is called once if
    the process ends without being asked to.
    """

    def __init__(self, settings, on_message, on_exit):
        context = multiprocessing.get_context('spawn')  # no fork of a process with DDS threads
        inbox_reader, self._inbox = context.Pipe(duplex=False)
        self._outbox, outbox_writer = context.Pipe(duplex=False)
        self.process = context.Process(target=run_exchange, name='furuta_exchange',
                                       args=(settings, inbox_reader, outbox_writer),
                                       daemon=True)
        self.process.start()
        inbox_reader.close()  # the child's ends: closed here, so EOF reaches each side
        outbox_writer.close()
        self._on_message, self._on_exit = on_message, on_exit
        self._replies = queue.Queue()
        self._lock = threading.Lock()
        self._stopping = False
        self._reader = threading.Thread(target=self._read, name='exchange_reader', daemon=True)
        self._reader.start()

    @property
    def pid(self):
        """Return the child process id."""
        return self.process.pid

    def send(self, message):
        """Send a message to the loop; return False if it is gone."""
        try:
            with self._lock:
                self._inbox.send(message)
            return True
        except (BrokenPipeError, OSError):
            return False

    def request(self, name, *args, timeout_s=5.0):
        """Send a request and wait for its reply: return (success, message)."""
        while not self._replies.empty():
            self._replies.get_nowait()
        if not self.send((name,) + args):
            return False, 'the exchange process is not running'
        try:
            while True:
                reply = self._replies.get(timeout=timeout_s)
                if reply[0] == name:
                    return reply[1], reply[2]
        except queue.Empty:
            return False, f'no reply to {name} within {timeout_s:g} s'

    def _read(self):
        while True:
            try:
                message = self._outbox.recv()
            except (EOFError, OSError):
                break
            if message[0] == 'reply':
                self._replies.put(message[1:])
            else:
                self._on_message(message)
        self.process.join(1.0)
        if not self._stopping:
            self._on_exit(self.process.exitcode)

    def stop(self, timeout_s=3.0):
        """Ask the loop to end (zero torque, port closed) and wait for the process."""
        self._stopping = True
        self.request('stop', timeout_s=timeout_s)
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(1.0)
        self._reader.join(timeout_s)
        self._inbox.close()
