"""
recorder: records topics as serialized CDR into an MCAP bag in rosbag2's Jazzy layout.

Subscriptions are ``raw=True`` (no deserialize-serialize round trip), and are drained in
batches: every ``poll_period_s`` the node takes every waiting message of every subscription
(rclpy's ``take_message``) instead of paying an executor dispatch for each one, which cost about
100 us a message here, 40 % of a core at the contract's 3 kHz of messages. The file is written by
a writer thread behind a queue (furuta_ros.bag.writer.QueuedBagWriter), because closing a chunk
stalls for milliseconds. Log time = receive time on the node clock (sim time under
``use_sim_time``), publish time = the message's source timestamp, as rosbag2 records them.

The topics of the contract are subscribed at once with their known types, so nothing published
after the recorder starts is missed; any other topic in ``topics`` is subscribed when a
publisher shows its type. A topic's channel (with the publishers' offered QoS profiles and type
hash, read from the graph) is written with its first message. SIGINT and SIGTERM close the bag
cleanly; after a SIGKILL, ``furuta-ros bag repair`` recovers every complete chunk.
"""

import bisect
from datetime import datetime
import importlib
import math
import os
import struct
import time

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

from . import qos
from .runtime import Parameters, run_node, running
from ..bag import layout
from ..bag.writer import QueuedBagWriter
from ..core.contract import CLOCK_TOPIC, ns_of, RECORDED_TOPICS, sec_nanosec, TOPIC_TYPES
from ..core.params import ParameterError, require_float, require_int

CONTRACT_TYPES = {name: TOPIC_TYPES[name] for name in RECORDED_TOPICS}
DEFAULT_TOPICS = list(RECORDED_TOPICS)
_CLOCK = struct.Struct('<iI')


def message_class(type_name):
    """Return the Python class of ``pkg/msg/Type``."""
    package, namespace, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


def _received_ns(info):
    """Return the middleware's receive stamp of a message (system time, ns)."""
    return info.get('received_timestamp') or time.time_ns()


def bag_qos(profile):
    """Return an rclpy QoSProfile as rosbag2 serialises an offered profile."""
    def duration(value):
        ns = value.nanoseconds
        if ns >= 2 ** 63 - 1:
            return None  # infinite: rosbag2 writes RMW_DURATION_INFINITE
        sec, nsec = sec_nanosec(ns)
        return {'sec': sec, 'nsec': nsec}
    return layout.qos_profile(
        history=profile.history.name.lower(), depth=profile.depth,
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(), deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan), liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


class IdleClock:
    """
    How long the main stream has been silent, counted in the recorder's own running time.

    A recorder that was itself held up (a stopped process, a stall of the machine) could not
    take anything meanwhile, so the stall does not count as silence: the clock starts again at
    the first poll after a gap of more than ``stall_s`` between polls. What the middleware could
    not deliver during the stall comes only when the writer resends it, and a RELIABLE reader
    delivers nothing newer before that gap is filled: after a 3 s SIGSTOP the resending began
    up to 3.6 s after the resume, sometimes later (Fast DDS's periodic heartbeat, which makes
    a reader ask again, is every 3 s: ``WriterTimes::heartbeat_period``). So a silence that
    began within ``after_stall_s`` of a stall counts as idle only after
    ``max(idle_s, after_stall_s)``; the plant waits as long for its readers at the end
    (runtime.wait_for_acks).
    """

    def __init__(self, idle_s: float, stall_s: float = 1.0, after_stall_s: float = 10.0):
        self.idle_s = idle_s
        self.stall_s = stall_s
        self.after_stall_s = after_stall_s
        self._silent_since = None  # None until the main stream's first message
        self._stalled_at = None
        self._last_poll = None

    def poll(self, now: float, took_main: bool) -> bool:
        """
        Note one poll at ``now`` (monotonic s); return True if the stream is idle at it.

        The verdict is the poll's own: a stall that falls between a poll and the use of its
        verdict shows at the next poll, never as silence.
        """
        if self._last_poll is not None and now - self._last_poll > self.stall_s:
            self._stalled_at = now
            if self._silent_since is not None:
                self._silent_since = now
        self._last_poll = now
        if took_main:
            self._silent_since = now
        return self.expired(now)

    def expired(self, now: float) -> bool:
        """Return True once the stream has started, then been silent long enough at ``now``."""
        if self.idle_s <= 0.0 or self._silent_since is None:
            return False
        needed = self.idle_s
        if (self._stalled_at is not None
                and self._silent_since - self._stalled_at < self.after_stall_s):
            needed = max(needed, self.after_stall_s)
        return now - self._silent_since > needed


class _TakenHere(CallbackGroup):
    """The subscriptions drive() takes itself: an executor never waits on them nor takes."""

    def can_execute(self, entity):
        """Return False: rclpy's executors then leave the entity out of their wait set."""
        return False

    def beginning_execution(self, entity):
        """Never begin."""
        return False

    def ending_execution(self, entity):
        """Nothing began."""


class Recorder(Node):
    """The recorder node (see the module docstring)."""

    def __init__(self, **node_options):
        super().__init__('recorder', **node_options)
        self._taken_here = _TakenHere()
        self.executor_kind = 'single'  # honours _TakenHere (the events executor would not)
        parameters = Parameters(self)
        parameters.add_all((
            ('topics', DEFAULT_TOPICS, 'topics to record'),
            ('output', '', 'bag directory to create; default furuta_bag_<date>_<time>'),
            ('discovery_period_s', 0.2, 'how often topics of unknown type are looked up'),
            ('poll_period_s', 0.01, 'how often the subscriptions are drained'),
            ('chunk_size_kib', 768, 'MCAP chunk size (rosbag2 default 768 KiB); what a '
                                    'SIGKILL can lose at most'),
            ('stop_after_idle_s', 0.0, 'close the bag and exit once the first topic of '
                                       '`topics` has started and then had no message '
                                       'for this long (wall time); 0: never'),
            ('max_bag_size_b', 0, 'split into a new .mcap file past this size, bytes '
                                  '(ros2 bag record --max-bag-size); 0: never'),
            ('max_bag_duration_s', 0.0, 'split into a new .mcap file past this much log '
                                        'time, s (--max-bag-duration); 0: never'),
            ('custom_data', [''], 'key=value entries for the bag metadata custom_data '
                                  '(furuta-ros run writes scenario, controller, mode, '
                                  'reading)')))
        values = parameters.values()
        # Every value is checked before the bag directory is created: a refused start leaves
        # nothing behind that would block the next one.
        self.output = values['output'] or datetime.now().strftime('furuta_bag_%Y%m%d_%H%M%S')
        if os.path.exists(self.output):
            raise ParameterError(f'output {self.output} exists already: a bag is never '
                                 'overwritten (rosbag2 refuses too)')
        self.poll_period_s = require_float(values, 'poll_period_s', 1e-3, 1.0)
        self.discovery_period_s = require_float(values, 'discovery_period_s', 0.01, 60.0)
        # At least 1 KiB (a chunk must hold a message); at most 1 GiB, held in memory.
        chunk_kib = require_int(values, 'chunk_size_kib', 1, 1024 * 1024)
        self._drained = []
        malformed = [entry for entry in values['custom_data'] if entry and '=' not in entry]
        if malformed:
            raise ParameterError(f'custom_data entries must be key=value, got {malformed}')
        custom = dict(entry.split('=', 1) for entry in values['custom_data'] if '=' in entry)
        stop_after_idle_s = require_float(values, 'stop_after_idle_s', 0.0, 3600.0)
        # rosbag2's --max-bag-size and --max-bag-duration; 0: one file. The size is checked as
        # chunks are written, so a file ends at most one chunk past it (rosbag2's mcap plugin
        # takes 1024 bytes as its least split size).
        max_bytes = require_int(values, 'max_bag_size_b', 0, 2**50)
        if 0 < max_bytes < 1024:
            raise ParameterError(f'max_bag_size_b must be 0 or at least 1024, got {max_bytes}')
        max_duration_s = require_float(values, 'max_bag_duration_s', 0.0, 1e6)
        self.writer = QueuedBagWriter(self.output, chunk_size=1024 * chunk_kib,
                                      custom_data=custom, max_file_bytes=max_bytes,
                                      max_file_duration_ns=int(max_duration_s * 1e9))
        self.counts = {}
        self._registered = set()
        self._pending = []
        self._sim_time = self.get_parameter('use_sim_time').value
        # (receive stamp, sim time) of the latest /clock messages, to date each message by the
        # clock that had arrived when it arrived: see _sim_log_time.
        self._clock_history = []
        self._record_clock = CLOCK_TOPIC in values['topics']
        if self._sim_time and not self._record_clock:
            # Nothing spins this node's executor, so its TimeSource never sees /clock: the
            # recorder follows sim time from the /clock messages it takes itself.
            self._subscribe(CLOCK_TOPIC, CONTRACT_TYPES[CLOCK_TOPIC], qos.RECORD)
        for topic in values['topics']:
            if topic in CONTRACT_TYPES:
                self._subscribe(topic, CONTRACT_TYPES[topic], qos.RECORD)
            else:
                self._pending.append(topic)
        self.stop_after_idle_s = stop_after_idle_s
        self._idle = IdleClock(stop_after_idle_s)
        self._took_main = False
        self._held = []  # (received ns, topic, data, log ns, publish ns) not yet written
        self._finished = False
        self._main_topic = values['topics'][0] if values['topics'] else None
        self.get_logger().info(f'recording {len(values["topics"])} topics into {self.output}')

    def _subscribe(self, topic, type_name, qos):
        self.counts[topic] = 0
        # The callback never runs: drive() takes the messages itself, /clock last.
        subscription = self.create_subscription(message_class(type_name), topic,
                                                lambda _msg: None, qos, raw=True,
                                                callback_group=self._taken_here)
        self._drained.append((topic, type_name, subscription))
        self._drained.sort(key=lambda entry: entry[0] == CLOCK_TOPIC)

    def finished(self):
        """Return True once drive() has closed on idleness (runtime.spin then stops too)."""
        return self._finished

    def _idle_at_poll(self):
        """
        Note a poll; return True once the main stream has started, then stopped long enough.

        The main topic's messages only: /diagnostics go on at 1 Hz from nodes that outlive
        the plant, and the controller's last command follows the last state within ms.
        """
        idle = self._idle.poll(time.monotonic(), self._took_main)
        self._took_main = False
        if idle and not self._finished:
            self._finished = True
            self.get_logger().info(f'idle for {self.stop_after_idle_s:g} s: closing')
        return idle

    def _discover(self):
        for topic in list(self._pending):
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._pending.remove(topic)
            reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for p in publishers)
            self._subscribe(topic, publishers[0].topic_type,
                            qos.RECORD if reliable else qos.RECORD_BEST_EFFORT)
            self.get_logger().info(f'recording {topic} ({publishers[0].topic_type})')

    def _register(self, topic, type_name):
        publishers = self.get_publishers_info_by_topic(topic)
        profiles = [bag_qos(p.qos_profile) for p in publishers]
        type_hash = str(publishers[0].topic_type_hash) if publishers else ''
        self.writer.add_topic(topic, type_name, profiles, type_hash)
        self._registered.add(topic)

    def drive(self, executor):
        """Drain the subscriptions every poll_period_s until shutdown or idle (runtime.spin)."""
        next_discovery = 0.0
        while running(self):
            taken = self._take_all(self._sim_time)
            # Idle is judged after a take, in the recorder's own running time (IdleClock).
            idle = self._idle_at_poll()
            if not taken and idle:
                break
            if not taken:
                # The parameter services (ros2 param get /recorder ...) are served here; the
                # subscriptions are not the executor's (_TakenHere).
                executor.spin_once(timeout_sec=self.poll_period_s)
            if self._pending and time.monotonic() >= next_discovery:
                self._discover()
                next_discovery = time.monotonic() + self.discovery_period_s

    def _take_all(self, sim_time):
        """
        Take every waiting message; write, in receive order, those received before this batch.

        A message received after the batch began may still wait in a reader drained earlier in
        it, so it is held for the next batch: the file's messages stay in log-time order across
        topics, as rosbag2 writes them (each topic's messages of one batch written together
        broke that order at every batch).
        """
        watermark = time.time_ns()  # every message received before it is taken in this batch
        earlier_clocks = len(self._clock_history)
        # /clock is drained last: every message taken before it was received before every
        # /clock still waiting, so the clocks it may follow are all in the history by then.
        taken = [(topic, type_name, list(self._take(subscription)))
                 for topic, type_name, subscription in self._drained]
        if taken and taken[-1][0] == CLOCK_TOPIC:
            for data, info in taken[-1][2]:
                # rosgraph_msgs/Clock: CDR header, int32 sec, uint32 nanosec.
                sec, nanosec = _CLOCK.unpack_from(data, 4)
                self._clock_history.append((_received_ns(info), ns_of(sec, nanosec)))
        count = 0
        for topic, type_name, messages in taken:
            count += len(messages)
            if not messages or (topic == CLOCK_TOPIC and not self._record_clock):
                continue
            if topic not in self._registered:
                self._register(topic, type_name)  # queued ahead of its messages
            # Log time = receive time: sim time under use_sim_time, else the middleware's own
            # receive stamp (what rosbag2 calls recv_timestamp).
            for data, info in messages:
                received = _received_ns(info)
                self._held.append((received, topic, data, self._sim_log_time(received)
                                   if sim_time else received, info.get('source_timestamp')))
            self.counts[topic] += len(messages)
            if topic == self._main_topic:
                self._took_main = True
        # A message taken next time arrived after its topic was drained in this batch, so after
        # every clock but this batch's and the one before them.
        del self._clock_history[:max(earlier_clocks - 1, 0)]
        self._write_received_before(watermark)
        return count

    def _write_received_before(self, limit_ns):
        """Write the held messages received before ``limit_ns``, in receive order."""
        if not self._held:
            return
        self._held.sort(key=lambda entry: entry[0])
        split = bisect.bisect_left(self._held, limit_ns, key=lambda entry: entry[0])
        ready, self._held = self._held[:split], self._held[split:]
        if ready:
            self.writer.write_ordered([entry[1:] for entry in ready])

    @staticmethod
    def _take(subscription):
        """Yield every waiting (serialized message, message info) of a raw subscription."""
        with subscription.handle:
            while True:
                result = subscription.handle.take_message(subscription.msg_type, True)
                if result is None:
                    return
                yield result

    def _sim_log_time(self, received_ns):
        """
        Return the sim time of the latest /clock received no later than ``received_ns``.

        That is what a node clock following /clock read at the moment of receipt, which is how
        rosbag2 takes its log time. Taking the batch's latest clock instead would date a whole
        batch (poll_period_s of wall time, many ms of sim time in lockstep) by its last clock;
        the middleware's receive stamps put each message back behind the clock it followed.
        """
        history = self._clock_history
        index = bisect.bisect_right(history, received_ns, key=lambda entry: entry[0]) - 1
        # Before the first /clock, a node clock under sim time reads 0.
        return history[index][1] if index >= 0 else 0

    def close(self):
        """Close the bag: what DDS still holds for us, queued messages, summary, metadata.yaml."""
        # On SIGINT or SIGTERM too: rclpy is still up here (runtime.run_node), and what the
        # writers have had acknowledged is in our readers' queues.
        while self._take_all(self._sim_time):
            pass
        self._write_received_before(math.inf)
        self.writer.close()
        total = sum(self.counts.values())
        self.get_logger().info(f'closed {self.output}: {total} messages '
                               f'({", ".join(f"{t} {n}" for t, n in self.counts.items())})')


def main(args=None):
    """Run the recorder node."""
    return run_node(Recorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
