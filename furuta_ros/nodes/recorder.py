"""
recorder: records topics as serialized CDR into an MCAP bag in rosbag2's Jazzy layout.

Subscriptions are ``raw=True`` (no deserialize-serialize round trip); the file is written by a
writer thread behind a queue (furuta_ros.bag.writer.QueuedBagWriter), because closing a chunk
stalls for milliseconds. Log time = receive time on the node clock (sim time under
``use_sim_time``), publish time = the message's source timestamp, as rosbag2 records them.

The topics of the contract are subscribed at once with their known types, so nothing published
after the recorder starts is missed; any other topic in ``topics`` is subscribed when a
publisher shows its type. A topic's channel (with the publishers' offered QoS profiles and type
hash, read from the graph) is written with its first message. SIGINT and SIGTERM close the bag
cleanly; after a SIGKILL, ``furuta-ros bag repair`` recovers every complete chunk.
"""

from datetime import datetime
from functools import partial
import importlib
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .runtime import declare, parameter_values, reject_undeclared, run_node
from ..bag import layout
from ..bag.writer import QueuedBagWriter

CONTRACT_TYPES = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/effort_controller/commands': 'std_msgs/msg/Float64MultiArray',
    '/disturbance': 'sensor_msgs/msg/JointState',
    '/controller/internals': 'std_msgs/msg/Float64MultiArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
}
DEFAULT_TOPICS = list(CONTRACT_TYPES)


def message_class(type_name):
    """Return the Python class of ``pkg/msg/Type``."""
    package, namespace, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


def bag_qos(profile):
    """Return an rclpy QoSProfile as rosbag2 serialises an offered profile."""
    def duration(value):
        ns = value.nanoseconds
        if ns >= 2 ** 63 - 1:
            return None  # infinite: rosbag2 writes RMW_DURATION_INFINITE
        return {'sec': ns // 10 ** 9, 'nsec': ns % 10 ** 9}
    return layout.qos_profile(
        history=profile.history.name.lower(), depth=profile.depth,
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(), deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan), liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


# RELIABLE: every publisher of the contract offers RELIABLE and the recorder must lose nothing
# (a RELIABLE reader would not match a BEST_EFFORT writer; topics discovered later adapt, as
# rosbag2 does). VOLATILE: matches every writer, TRANSIENT_LOCAL ones included. A deep history,
# because the callback only enqueues and the writer thread may lag through a chunk flush.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


class Recorder(Node):
    """The recorder node (see the module docstring)."""

    def __init__(self):
        super().__init__('recorder')
        names = []
        for name, default, description in (
                ('topics', DEFAULT_TOPICS, 'topics to record'),
                ('output', '', 'bag directory to create; default furuta_bag_<date>_<time>'),
                ('discovery_period_s', 0.2, 'how often topics of unknown type are looked up'),
                ('executor', 'events', 'events: fast, publish time = receive time (its '
                                       '(msg, info) callbacks crash in rclpy 7.1.6); single: '
                                       'publish time = source timestamp, slower'),
                ('stop_after_idle_s', 0.0, 'close the bag and exit once no message has '
                                           'arrived for this long (wall time); 0: never'),
                ('custom_data', [''], 'key=value entries for the bag metadata custom_data '
                                      '(furuta-ros run writes scenario, controller, mode, '
                                      'reading)')):
            declare(self, name, default, description, read_only=True)
            names.append(name)
        reject_undeclared(self)
        values = parameter_values(self, names)
        self.output = values['output'] or datetime.now().strftime('furuta_bag_%Y%m%d_%H%M%S')
        self.executor_kind = values['executor']
        custom = dict(entry.split('=', 1) for entry in values['custom_data'] if '=' in entry)
        self.writer = QueuedBagWriter(self.output, custom_data=custom)
        self.counts = {}
        self._registered = set()
        self._pending = []
        for topic in values['topics']:
            if topic in CONTRACT_TYPES:
                self._subscribe(topic, CONTRACT_TYPES[topic], RECORD_QOS)
            else:
                self._pending.append(topic)
        self.create_timer(values['discovery_period_s'], self._discover)
        self.stop_after_idle_s = values['stop_after_idle_s']
        self._last_message = None
        self._finished = False
        self.get_logger().info(f'recording {len(values["topics"])} topics into {self.output}')

    def _subscribe(self, topic, type_name, qos):
        self.counts[topic] = 0
        callback = (partial(self._on_message_info, topic, type_name)
                    if self.executor_kind == 'single' else
                    partial(self._on_message, topic, type_name))
        self.create_subscription(message_class(type_name), topic, callback, qos, raw=True)

    def finished(self):
        """Return True once idle for stop_after_idle_s after the first message."""
        if self.stop_after_idle_s > 0.0 and self._last_message is not None and (
                time.monotonic() - self._last_message > self.stop_after_idle_s):
            if not self._finished:
                self._finished = True
                self.get_logger().info(f'idle for {self.stop_after_idle_s:g} s: closing')
            return True
        return False

    def _discover(self):
        for topic in list(self._pending):
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._pending.remove(topic)
            reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for p in publishers)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                             reliability=ReliabilityPolicy.RELIABLE if reliable
                             else ReliabilityPolicy.BEST_EFFORT)
            self._subscribe(topic, publishers[0].topic_type, qos)
            self.get_logger().info(f'recording {topic} ({publishers[0].topic_type})')

    def _register(self, topic, type_name):
        publishers = self.get_publishers_info_by_topic(topic)
        profiles = [bag_qos(p.qos_profile) for p in publishers]
        type_hash = str(publishers[0].topic_type_hash) if publishers else ''
        self.writer.add_topic(topic, type_name, profiles, type_hash)
        self._registered.add(topic)

    def _on_message(self, topic, type_name, data):
        if topic not in self._registered:
            self._register(topic, type_name)
        self._last_message = time.monotonic()
        self.counts[topic] += 1
        self.writer.write(topic, data, self.get_clock().now().nanoseconds)

    def _on_message_info(self, topic, type_name, data, info):
        if topic not in self._registered:
            self._register(topic, type_name)
        self._last_message = time.monotonic()
        self.counts[topic] += 1
        self.writer.write(topic, data, self.get_clock().now().nanoseconds,
                          info.get('source_timestamp'))

    def close(self):
        """Close the bag: queued messages, summary, metadata.yaml."""
        self.writer.close()
        total = sum(self.counts.values())
        self.get_logger().info(f'closed {self.output}: {total} messages '
                               f'({", ".join(f"{t} {n}" for t, n in self.counts.items())})')


def main(args=None):
    """Run the recorder node."""
    return run_node(Recorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
