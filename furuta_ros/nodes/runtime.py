"""
Node plumbing shared by every node: parameters from specs, the executor, the Jazzy main idiom.

The EventsExecutor of rclpy 7.1.6 (rclpy.experimental) serves a 1 kHz stream far better than
the default executor, but its ``spin()`` busy-loops and ignores signals; bounded
``spin_once(timeout_sec=...)`` loops work, so every node spins that way (docs/benchmarks.md).
"""

import math
import os
import re
import signal
import socket
import sys
import threading
import time

from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
import rclpy
from rclpy._rclpy_pybind11 import RCLError, RMWError
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from . import qos
from ..core.cdr import torque_from_serialized_command
from ..core.contract import InvalidMessage, ns_from_stamp, sec_nanosec, STATE_TOPIC
from ..core.contract import torque_from_command
from ..core.params import ParameterError, read_yaml, require_float

EXECUTORS = ('events', 'single')
_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


# Set by SIGINT or SIGTERM: every loop of a node checks it (``running``), so the node finishes
# its cycle, closes (zero torque, last log lines, files) while its context is still valid, and
# only then shuts rclpy down. rclpy's own handlers shut the context down from the signal
# handler instead: every publish, log or take still under way then fails ("publisher's context
# is invalid", "Failed to publish log message to rosout", a FATAL in a callback).
STOP = threading.Event()
STOPPING_ACK_S = 0.3  # how long a stopping node waits for its readers' acknowledgements


def running(node):
    """
    Return True while no stop was asked for and the node's context is up.

    A stop is asked for the whole process (``STOP``) or for one node (``stop_requested``,
    set by the container that unloads it: nodes/container.py).
    """
    return (not STOP.is_set() and not getattr(node, 'stop_requested', False)
            and rclpy.ok(context=node.context))


def _on_stop_signal(_signum, _frame):
    # Every signal only asks: a terminal's Ctrl-C reaches a launch's nodes twice (from the
    # terminal, then from launch). A node that does not stop is _StopWatch's to end.
    STOP.set()


def install_stop_handlers():
    """Make SIGINT and SIGTERM ask for a clean stop (``STOP``) instead of killing rclpy."""
    STOP.clear()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _on_stop_signal)
    _StopWatch.start()


class _StopWatch:
    """
    A thread that sees a stop signal even while the main thread is inside the middleware.

    Python runs a signal handler only between bytecodes of the main thread, so a main thread
    blocked in a C++ call would never see the signal. The wake-up fd is written by the C-level
    handler at once: this thread then sets ``STOP`` itself and, should the node still not be on
    its way out (``close()`` not begun within ``STUCK_S``) or hang in rclpy's teardown after
    ``close()`` (``TEARDOWN_S``), ends the process with one line on stderr.
    """

    STUCK_S = 2.0
    TEARDOWN_S = 0.5
    closing = threading.Event()
    closed = threading.Event()
    _socket = None

    @classmethod
    def start(cls):
        if cls._socket is not None:
            return
        cls._socket, writer = socket.socketpair()
        writer.setblocking(False)
        cls._writer = writer  # kept open for the life of the process
        signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
        threading.Thread(target=cls._watch, name='stop_watch', daemon=True).start()

    @classmethod
    def _watch(cls):
        cls._socket.recv(1)
        STOP.set()
        if not cls.closing.wait(cls.STUCK_S):
            cls._exit(1, f'no clean stop within {cls.STUCK_S:g} s of the signal')
        cls.closed.wait()
        time.sleep(cls.TEARDOWN_S)
        cls._exit(0, f'rclpy teardown took over {cls.TEARDOWN_S:g} s after close')

    @staticmethod
    def _exit(code, reason):
        print(f'[WARN] stop: {reason}: exiting', file=sys.stderr, flush=True)
        os._exit(code)


class Parameters:
    """
    The one way a node declares its parameters, then reads them.

    ``add`` declares one with a descriptor (its type from the default; read-only unless said
    otherwise) and returns its value; ``values`` refuses every parameter a file or ``-p`` set
    that the node does not declare, then returns {name: value} of the declared ones (lists as
    lists), for the node's checks (core.params).
    """

    def __init__(self, node):
        self.node = node
        self.names = []

    def add(self, name: str, default, description: str, read_only: bool = True):
        """Declare ``name`` and return its value."""
        self.names.append(name)
        return _declare(self.node, name, default, description, read_only)

    def add_all(self, rows) -> None:
        """Declare every (name, default, description) of ``rows``, read-only."""
        for name, default, description in rows:
            self.add(name, default, description)

    def values(self) -> dict:
        """Refuse undeclared parameters (ParameterError); return the declared ones' values."""
        _reject_undeclared(self.node)
        values = {}
        for name in self.names:
            value = self.node.get_parameter(name).value
            values[name] = list(value) if hasattr(value, '__len__') and not isinstance(
                value, str) else value
        return values


def _declare(node, name, default, description, read_only):
    if isinstance(default, (list, tuple)) and all(isinstance(v, str) for v in default):
        default = list(default)
        kind = ParameterType.PARAMETER_STRING_ARRAY
    elif isinstance(default, (list, tuple)):
        default = [float(v) for v in default]
        kind = ParameterType.PARAMETER_DOUBLE_ARRAY
    else:
        kind = _TYPES[type(default)]
    descriptor = ParameterDescriptor(description=description, read_only=read_only, type=kind)
    return node.declare_parameter(name, default, descriptor).value


def _reject_undeclared(node):
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    declared = set(node._parameters) if hasattr(node, '_parameters') else set()
    unknown = sorted(name for name in overrides if name not in declared
                     and name not in ('use_sim_time', 'start_type_description_service'))
    if unknown:
        raise ParameterError(f'{node.get_name()}: unknown parameters {unknown}')


class ThrottledWarnings:
    """
    Warn at most once per ``period_s`` for each kind of problem (its text without numbers).

    rclpy's ``throttle_duration_sec`` throttles per call site, so one bad stream would hide a
    different problem reported from the same place.
    """

    def __init__(self, logger, period_s=1.0):
        self.logger, self.period_s = logger, period_s
        self.counts = {}
        self._kinds = {}
        self._last = {}

    def warn(self, reason, error=False):
        """Count ``reason`` and log it unless its kind was logged less than period_s ago."""
        kind = self._kinds.get(reason)
        if kind is None:
            # A flood repeats one reason: its kind is looked up, not parsed, each time after
            # the first (the regular expression cost 13 us of the 15 us a rejection took).
            if len(self._kinds) > 1000:
                self._kinds.clear()
            kind = self._kinds[reason] = re.sub(r'[-+]?\d[\d.e+-]*', '#', reason)
        self.counts[kind] = self.counts.get(kind, 0) + 1
        now = time.monotonic()
        if now - self._last.get(kind, -math.inf) >= self.period_s:
            self._last[kind] = now
            log = self.logger.error if error else self.logger.warning
            log(f'{reason} ({self.counts[kind]} of this kind so far)')


def spin_until(spin_once, deadline_ns):
    """
    Spin (``spin_once(timeout_s)``) until a monotonic deadline, and at least once.

    A deadline loop whose cycle ran late would otherwise take no callback in that cycle: a
    plant whose step outlasts its period would then never take a command at all.
    """
    remaining = deadline_ns - time.monotonic_ns()
    spin_once(max(remaining, 0) * 1e-9)
    while (remaining := deadline_ns - time.monotonic_ns()) > 0:
        spin_once(remaining * 1e-9)


def make_executor(kind='events', context=None):
    """Return an executor: ``events`` (rclpy.experimental.EventsExecutor) or ``single``."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    raise ParameterError(f'executor must be one of {EXECUTORS}, got {kind!r}')


def wait_for_acks(node, publishers, timeout_s=10.0):
    """
    Wait (``timeout_s`` in all) until every RELIABLE reader has acknowledged ``publishers``.

    A RELIABLE writer that exits takes with it what its readers have not acknowledged: a node
    that ends a stream by itself (the plant at the end of its run, the replayer) calls this on
    each writer whose stream a recorder must get whole. Return True if all were acknowledged.
    10 s by default: a reader that was itself stopped for 3 s had what it missed resent up to
    3.6 s after it resumed, and once later than 5 s (recorder.IdleClock waits as long).
    """
    if not rclpy.ok(context=node.context):
        return False
    if STOP.is_set():
        timeout_s = min(timeout_s, STOPPING_ACK_S)  # asked to stop: within a second in all
    deadline = time.monotonic() + timeout_s
    acked = True
    for publisher in publishers:
        left = max(deadline - time.monotonic(), 0.0)
        acked = publisher.wait_for_all_acked(Duration(seconds=left)) and acked
    return acked


def stamp_from_ns(ns):
    """Return a builtin_interfaces/Time for integer nanoseconds."""
    sec, nanosec = sec_nanosec(ns)
    return Time(sec=sec, nanosec=nanosec)


class PlantTimeOrigin:
    """
    The plant's time origin, for a node that times events from it (injector, arm reference).

    0 under ``use_sim_time`` (the lockstep plant's clock starts there); else the stamp of the
    first /joint_states the node sees (the realtime plant's start). The look is one sample,
    newest only and BEST_EFFORT (``qos.STATE_PEEK``), so a busy node can see a later state
    first: under sim time that would move every event late, hence 0 there. ``ns`` is None
    until the plant has been seen running.
    """

    def __init__(self, node, state_topic, qos_profile):
        self.node = node
        self.ns = None
        self._peek = node.create_subscription(JointState, state_topic, self._on_state,
                                              qos_profile)

    def _on_state(self, msg):
        if self.ns is not None:
            return
        sim_time = self.node.get_parameter('use_sim_time').value
        self.ns = 0 if sim_time else ns_from_stamp(msg.header.stamp)
        self.node.get_logger().info(f'plant time origin: {self.ns * 1e-9:.6f} s')
        # One sample was all this node needed: stop receiving 1 kHz.
        self.node.destroy_subscription(self._peek)


class ScheduleAhead:
    """
    A schedule a node publishes ahead of its time, from the plant's time origin.

    The injector's events and the arm reference's samples alike: ``PARAMETERS`` are the
    rows both declare; the node's ``publish_due`` runs every ``publish_period_s`` and
    publishes what falls due before ``horizon_ns()``, once ``origin_ns`` is known.
    """

    PARAMETERS = (
        ('lookahead_s', 1.0, 'publish each event or sample this long before it applies, s'),
        ('publish_period_s', 0.05, 'how often the schedule is checked, s'))

    def __init__(self, node, values, publish_due):
        self.node = node
        self._origin = PlantTimeOrigin(node, STATE_TOPIC, qos.STATE_PEEK)
        self.lookahead_ns = int(1e9 * require_float(values, 'lookahead_s', 0.0, 60.0))
        node.create_timer(require_float(values, 'publish_period_s', 1e-3, 10.0), publish_due)

    @property
    def origin_ns(self):
        """Return the plant's time origin, or None until the plant has been seen running."""
        return self._origin.ns

    def horizon_ns(self) -> int:
        """Return the latest time to publish now: the node's clock plus the lookahead."""
        return self.node.get_clock().now().nanoseconds + self.lookahead_ns


def command_torque(serialized, warnings):
    """
    Return the torque of a serialized effort command (a raw reader's), or None after a warning.

    Read in place (core.cdr.torque_from_serialized_command): rejecting a flood's command
    costs 3 us instead of the 13 us of building its message first (docs/robustness.md).
    """
    try:
        torque = torque_from_serialized_command(serialized)
        if torque is None:
            torque = torque_from_command(_deserialized_command(serialized).data)
        return torque
    except InvalidMessage as error:
        warnings.warn(f'command rejected: {error}')
        return None


def _deserialized_command(serialized):
    """Deserialise a command in a form other than plain CDR, with the middleware's own code."""
    return deserialized(serialized, Float64MultiArray, 'command')


def deserialized(serialized, msg_type, what):
    """
    Return ``serialized`` deserialised by the middleware's own type support.

    :raises InvalidMessage: bytes the middleware cannot read as ``msg_type``.
    """
    try:
        return deserialize_message(serialized, msg_type)
    except RMWError as error:  # the middleware's error for bytes it cannot read
        raise InvalidMessage(f'{what} of {len(serialized)} bytes could not be read: '
                             f'{error}') from None


def spin(node, executor_kind='events', done=None):
    """
    Spin ``node`` in bounded steps until shutdown or ``done()`` is true.

    A node with a ``drive(executor)`` method runs its own loop on this thread instead (the
    lockstep plant: publishing, then spinning until the answer is in, with no thread hand-off).
    """
    executor = make_executor(executor_kind)
    executor.add_node(node)
    try:
        drive = getattr(node, 'drive', None)
        if drive is not None:
            drive(executor)
        while running(node) and not (done is not None and done()):
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=1.0)


def release(executor, node, timeout_s=5.0):
    """
    Remove ``node`` from ``executor``; return once the executor can call none of its callbacks.

    rclpy's EventsExecutor lets go of a removed node's entities only when it next spins:
    ``EventsExecutor::remove_node`` queues its entity update behind the events already queued
    (rclpy events_executor.cpp, ``remove_node`` and ``wake``). A message that arrived before
    then still reaches the node's callback, which, once the node is destroyed, raises
    InvalidHandle at its first publish and ends the process. A task queued after the removal
    runs after that update, so once it is done the node's entities are the executor's no more.
    """
    executor.remove_node(node)
    if rclpy.ok(context=node.context):
        executor.spin_until_future_complete(executor.create_task(lambda: None),
                                            timeout_sec=timeout_s)


def startup_error(error):
    """Return the one line that reports a start-up mistake, or None if ``error`` is no such."""
    if isinstance(error, ParameterError):
        return f'invalid parameters: {error}'
    if isinstance(error, ParameterException):
        # rclpy's own: a value of the wrong type (rate_hz:=abc, 1000 for a double), ...
        return f'invalid parameters: {error}'.replace('\n', ' ')
    if isinstance(error, RCLError) and 'param' in str(error).lower():
        # rcl's parser: a --params-file that is not a parameter file. Its message carries
        # rcl's error stack on several lines; the first says what and where.
        return f'invalid parameters: {str(error).splitlines()[0]}'
    return None


def check_params_files(argv):
    """
    Raise ParameterError for a ``--params-file`` that is missing or not YAML.

    rcl would report it too, but over two lines and with its parser's internals; read first,
    the mistake is one line that names the file and the place.
    """
    for flag, path in zip(argv, argv[1:]):
        if flag != '--params-file':
            continue
        if not os.path.isfile(path):
            raise ParameterError(f'--params-file {path}: no such file')
        read_yaml(path)


def _fail(line):
    print(f'[ERROR] {line}', file=sys.stderr, flush=True)
    return 2


def run_node(factory, args=None):
    """
    Run a node the Jazzy way: init, build, spin, clean up; return the process exit code.

    Invalid parameters end the process with code 2 and one clear error line. SIGINT and
    SIGTERM end it with code 0: the node closes (``close()``) while rclpy is still up.
    """
    install_stop_handlers()
    try:
        check_params_files(sys.argv if args is None else args)
    except ParameterError as error:
        return _fail(f'invalid parameters: {error}')
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as error:
        line = startup_error(error)
        if line is None:
            raise
        return _fail(line)
    node = None
    code = 0
    try:
        node = factory()
        spin(node, getattr(node, 'executor_kind', 'events'), getattr(node, 'finished', None))
        code = getattr(node, 'exit_code', 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ParameterException, RCLError) as error:
        line = startup_error(error)
        if line is None or node is not None:
            raise
        code = _fail(line)
    finally:
        _StopWatch.closing.set()
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
        _StopWatch.closed.set()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        # From here on the process only exits. Python's finalization puts handled signals
        # back to their default action, which kills: a launch's own SIGINT, which follows the
        # terminal's Ctrl-C, would end a node that has closed cleanly with -2. Finalization
        # leaves ignored signals ignored.
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, signal.SIG_IGN)
    return code
