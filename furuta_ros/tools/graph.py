"""
``furuta-ros run``: the node graph as separate OS processes, supervised, on a private domain.

Each node is started as ``ros2 run`` would start it (the installed executable, with
``--ros-args --params-file`` and its parameters after precedence: tools/compose.py), on a ROS
domain leased for this run (a lock file per domain id, so two runs on one machine never share
one) with discovery kept on localhost. The supervisor
is itself a small rclpy node that collects /joint_states and the commands, so a run reports its
outcome (balanced or fell, the paper's metrics) without a recorder.
"""

import contextlib
from dataclasses import dataclass
import fcntl
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Optional

import numpy as np

from .compose import NodeSpec, PLANTS
from ..core.contract import COMMAND_TOPIC, DISTURBANCE_TOPIC, JOINT_NAMES, ns_from_stamp
from ..core.contract import RECORDED_TOPICS, STATE_TOPIC
from ..core.metrics import FALL_LIMIT_RAD
from ..core.params import config_dir

__all__ = ['DomainLease', 'graph_environment', 'NodeSpec', 'private_domain', 'Process',
           'run_graph']

PACKAGE = 'furuta_ros'
DOMAIN_RANGE = (20, 99)
LOCK_DIR = os.path.join(tempfile.gettempdir(), 'furuta_ros_domains')
DISCOVERY_RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
DDS_PROFILES = 'FASTRTPS_DEFAULT_PROFILES_FILE'


class DomainLease:
    """Hold an exclusive ROS_DOMAIN_ID for the life of a run (released on exit or crash)."""

    def __init__(self, domain_id=None):
        self.domain_id, self._handle = domain_id, None

    def __enter__(self):
        """Lease the requested domain, or the first free one in DOMAIN_RANGE."""
        os.makedirs(LOCK_DIR, exist_ok=True)
        candidates = [self.domain_id] if self.domain_id is not None else range(
            DOMAIN_RANGE[0], DOMAIN_RANGE[1] + 1)
        for candidate in candidates:
            handle = open(os.path.join(LOCK_DIR, f'{candidate}.lock'), 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self.domain_id, self._handle = candidate, handle
            return self
        raise RuntimeError(f'no free ROS domain id in {candidates}')

    def __exit__(self, *_):
        """Release the lease."""
        self._handle.close()


@contextlib.contextmanager
def private_domain():
    """
    Lease a domain and keep this process's discovery on localhost while it is held.

    For nodes built inside this process (tools/paramdoc.py, the tests that build node
    classes): rcl reads ROS_AUTOMATIC_DISCOVERY_RANGE at ``rclpy.init``, so the nodes built
    meanwhile meet nobody else's. Yields the domain id.
    """
    with DomainLease() as lease:
        before = os.environ.get(DISCOVERY_RANGE)
        os.environ[DISCOVERY_RANGE] = 'LOCALHOST'
        try:
            yield lease.domain_id
        finally:
            if before is None:
                os.environ.pop(DISCOVERY_RANGE, None)
            else:
                os.environ[DISCOVERY_RANGE] = before


def executable(name):
    """
    Return the command that starts node ``name`` the way ``ros2 run furuta_ros name`` does.

    Looks in ``lib/furuta_ros`` of every AMENT_PREFIX_PATH entry (a colcon install), then beside
    the running interpreter (a virtual environment's console scripts); falls back to
    ``python -m furuta_ros.nodes.<name>``.
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes:
        path = os.path.join(prefix, 'lib', PACKAGE, name)
        if os.access(path, os.X_OK):
            return [path]
    beside = os.path.join(os.path.dirname(sys.executable), name)
    if os.access(beside, os.X_OK):
        return [beside]
    found = shutil.which(name)
    if found:
        return [found]
    return [sys.executable, '-m', f'{PACKAGE}.nodes.{name}']


def fast_acks_profile():
    """Return config/dds/fast_acks.xml: reliable writers' heartbeats every 50 ms."""
    return os.path.join(config_dir(), 'dds', 'fast_acks.xml')


def graph_environment(domain_id):
    """
    Return the environment of a run's processes: its domain, discovery on localhost.

    And, unless the user names a profiles file of their own, config/dds/fast_acks.xml: the
    plant's wait for its readers' acknowledgements at the end of a run then takes
    milliseconds, not Fast DDS's 3 s heartbeat period.
    """
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env[DISCOVERY_RANGE] = 'LOCALHOST'
    env.setdefault(DDS_PROFILES, fast_acks_profile())
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


class Process:
    """A started node process whose output goes to a log file."""

    def __init__(self, spec, env, log_dir, command=None, log_name=None):
        self.spec = spec
        self.log_path = os.path.join(log_dir, f'{log_name or spec.name}.log')
        self._log = open(self.log_path, 'w', encoding='utf-8')
        if command is None:
            command = executable(spec.name) + spec.ros_arguments(log_dir)
        self.popen = subprocess.Popen(command, env=env, stdout=self._log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      start_new_session=True)

    def poll(self):
        """Return the exit code, or None while running."""
        return self.popen.poll()

    def stop(self, timeout_s=5.0):
        """SIGINT, then SIGKILL after ``timeout_s``; return the exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        self._log.close()
        return self.popen.returncode

    def log(self):
        """Return what the process printed."""
        if not self._log.closed:
            self._log.flush()
        with open(self.log_path, encoding='utf-8', errors='replace') as handle:
            return handle.read()


@dataclass
class GraphResult:
    """What the supervisor saw: states (as the controller saw them), commands, exit codes."""

    stamps_ns: np.ndarray
    state: np.ndarray
    effort: np.ndarray
    commands: np.ndarray
    exit_codes: dict
    logs: dict
    interrupted: bool = False
    states_seen: int = 0  # all the states that arrived, kept or not (KEPT_SAMPLES)
    commands_seen: int = 0
    late_fall_ns: Optional[int] = None  # the stamp of a fall after the kept states, if any

    @property
    def t(self):
        """Time since the first state, s."""
        return (self.stamps_ns - self.stamps_ns[0]) * 1e-9 if len(self.stamps_ns) else (
            np.zeros(0))


# The supervisor keeps the first 10 minutes of a run at 1 kHz (600,000 states, 36 MB); past
# them it only counts and watches for a fall, so its memory stays flat however long a run goes.
KEPT_SAMPLES = 600_000
_BLOCK = 60_000


class _Columns:
    """Float columns that grow by blocks up to ``capacity`` rows, then keep no more."""

    def __init__(self, width, capacity=KEPT_SAMPLES, dtype=float):
        self.width, self.capacity, self.dtype = width, capacity, dtype
        self._data = np.empty((0, width), dtype=dtype)
        self.rows = 0  # kept
        self.seen = 0  # offered

    def append(self, row):
        """Keep ``row`` if there is room; return False once the capacity is reached."""
        self.seen += 1
        if self.rows >= self.capacity:
            return False
        if self.rows == len(self._data):
            grown = np.empty((min(len(self._data) + _BLOCK, self.capacity), self.width),
                             dtype=self.dtype)
            grown[:self.rows] = self._data[:self.rows]
            self._data = grown
        self._data[self.rows] = row
        self.rows += 1
        return True

    def array(self):
        """Return the kept rows (a copy)."""
        return self._data[:self.rows].copy()


class _Collector:
    """
    The supervisor's rclpy side: collects /joint_states and commands of the run.

    The first ``KEPT_SAMPLES`` of each are kept; later ones are counted, and the first later
    state beyond the fall limit is remembered (``late_fall_ns``), so a long run's fall is
    reported though its states are not kept.
    """

    def __init__(self, domain_id, subscribe=True):
        import rclpy
        from ..nodes.qos import RECORD
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('furuta_run_supervisor', context=self.context)
        self._types = (JointState, Float64MultiArray, RECORD)
        self._subscriptions = []
        self._clear()
        if subscribe:
            self.start_collecting()
        from rclpy.experimental import EventsExecutor
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _clear(self):
        self.stamps = _Columns(1, dtype=np.int64)
        self.states = _Columns(6)  # q0, q1, dq0, dq1, effort arm, effort pendulum
        self.commands = _Columns(1)
        self.late_fall_ns = None

    def start_collecting(self):
        """Subscribe to the states and commands, into empty columns."""
        state_type, command_type, lossless = self._types  # every sample, as the recorder
        self._clear()
        self._subscriptions = [
            self.node.create_subscription(state_type, STATE_TOPIC, self._on_state, lossless),
            self.node.create_subscription(command_type, COMMAND_TOPIC, self._on_command,
                                          lossless)]

    def stop_collecting(self):
        """Destroy the subscriptions: nothing of this run reaches the next one's columns."""
        for subscription in self._subscriptions:
            self.node.destroy_subscription(subscription)
        self._subscriptions = []

    def _on_state(self, msg):
        names = list(msg.name)
        try:
            arm, pendulum = names.index(JOINT_NAMES[0]), names.index(JOINT_NAMES[1])
            position, velocity = msg.position, msg.velocity
            effort = list(msg.effort)
            efforts = ((effort[arm], effort[pendulum]) if len(effort) == len(names)
                       else (0.0, 0.0))
            row = (position[arm], position[pendulum], velocity[arm], velocity[pendulum],
                   *efforts)
        except (ValueError, IndexError):
            return  # not the contract's: the controller rejects it, and so does this record
        stamp = ns_from_stamp(msg.header.stamp)
        if self.states.append(row):
            self.stamps.append(stamp)
        elif self.late_fall_ns is None and abs(row[1]) > FALL_LIMIT_RAD:
            self.late_fall_ns = stamp

    def _on_command(self, msg):
        self.commands.append(msg.data[0] if len(msg.data) == 1 else float('nan'))

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and self.context.ok():
            self.executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(),
                                                              0.0)))

    def publishers(self, topic):
        return self.node.count_publishers(topic)

    def recorder_subscribes(self, topic):
        return any(info.node_name == 'recorder'
                   for info in self.node.get_subscriptions_info_by_topic(topic))

    def subscribers(self, topic):
        return self.node.count_subscribers(topic)

    def close(self):
        # All of it, down to the DDS participant: one left behind stays matched on a domain
        # the next run reuses, and its unread subscriptions throttle that run's publishers.
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        self.rclpy.try_shutdown(context=self.context)
        self.context.destroy()


def run_graph(nodes, domain_id=None, timeout_s=300.0, log_dir=None, stream=None, collect=True):
    """
    Start the nodes, the plant last; wait until the plant exits; return a GraphResult.

    ``nodes`` are NodeSpecs; the one named plant_simulator or hardware_driver is the plant.
    The others are stopped (SIGINT, then SIGKILL) when it has exited.

    The plant is started once the other nodes are on the graph, so the first states are not
    published into the void. ``collect=False`` keeps the supervisor off the state stream (it
    then only watches the processes): what a benchmark of the nodes alone wants.
    """
    log_dir = log_dir or tempfile.mkdtemp(prefix='furuta_run_')
    os.makedirs(log_dir, exist_ok=True)
    plant_names = PLANTS
    with DomainLease(domain_id) as lease:
        env = graph_environment(lease.domain_id)
        os.environ[DISCOVERY_RANGE] = 'LOCALHOST'  # for the in-process collector
        collector = _Collector(lease.domain_id, subscribe=collect)
        processes, interrupted = {}, False
        try:
            for spec in nodes:
                if spec.name not in plant_names:
                    processes[spec.name] = Process(spec, env, log_dir)
            _wait_for_peers(collector, processes, 30.0)
            for spec in nodes:
                if spec.name in plant_names:
                    processes[spec.name] = Process(spec, env, log_dir)
            plant = next((processes[n] for n in plant_names if n in processes), None)
            deadline = time.monotonic() + timeout_s
            while plant is not None and plant.poll() is None and time.monotonic() < deadline:
                collector.spin_for(0.1)
                if not collector.context.ok():
                    interrupted = True
                    break
                if any(p.poll() not in (None, 0) for p in processes.values() if p is not plant):
                    break  # a node died: stop the run and report it
            collector.spin_for(0.3)  # the last states in flight
            drain_deadline = time.monotonic() + 60.0
            recorders = [p for n, p in processes.items() if n == 'recorder']
            while any(p.poll() is None for p in recorders) and (
                    time.monotonic() < drain_deadline):
                collector.spin_for(0.1)  # a recorder closes itself once it has caught up
        except KeyboardInterrupt:
            interrupted = True
        finally:
            codes = {name: process.stop() for name, process in reversed(processes.items())}
            logs = {name: process.log() for name, process in processes.items()}
            collector.close()
    if stream is not None:
        for name, code in codes.items():
            if code not in (0, -signal.SIGINT):
                stream.write(f'{name} exited with {code}; its log:\n{logs[name][-2000:]}\n')
    states = collector.states.array()
    return GraphResult(
        stamps_ns=collector.stamps.array()[:, 0], state=states[:, :4], effort=states[:, 4:],
        commands=collector.commands.array()[:, 0], exit_codes=codes, logs=logs,
        interrupted=interrupted, states_seen=collector.states.seen,
        commands_seen=collector.commands.seen, late_fall_ns=collector.late_fall_ns)


def _wait_for_peers(collector, processes, timeout_s, settle_s=1.5):
    """
    Wait until the started nodes' publishers are visible (or one of them has died).

    With a recorder, then ``settle_s`` more: the time its readers take to match the writers
    of processes just started (a session's loaded nodes, whose participants know each other
    already, take less).
    """
    wanted = []
    if 'controller' in processes:
        wanted.append(COMMAND_TOPIC)
    if 'disturbance_injector' in processes:
        wanted.append(DISTURBANCE_TOPIC)
    recorded = RECORDED_TOPICS if 'recorder' in processes else ()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        collector.spin_for(0.05)
        if (all(collector.publishers(topic) > 0 for topic in wanted)
                and all(collector.recorder_subscribes(topic) for topic in recorded)):
            if recorded:
                # Its readers are on the graph; give the writers time to match them, so the
                # first message of every topic is in the bag (a loaded machine is slow here).
                collector.spin_for(settle_s)
            return
        if any(p.poll() is not None for p in processes.values()):
            return
