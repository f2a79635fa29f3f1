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

    # Two-argument (message, info) callbacks crash rclpy 7.1.6's EventsExecutor.
    executor_kind = 'single'

    def __init__(self):
        super().__init__('recorder')
        names = []
        for name, default, description in (
                ('topics', DEFAULT_TOPICS, 'topics to record'),
                ('output', '', 'bag directory to create; default furuta_bag_<date>_<time>'),
                ('discovery_period_s', 0.2, 'how often topics of unknown type are looked up'),
                ('custom_data', [''], 'key=value entries for the bag metadata custom_data '
                                      '(furuta-ros run writes scenario, controller, mode, '
                                      'reading)')):
            declare(self, name, default, description, read_only=True)
            names.append(name)
        reject_undeclared(self)
        values = parameter_values(self, names)
        self.output = values['output'] or datetime.now().strftime('furuta_bag_%Y%m%d_%H%M%S')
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
        self.get_logger().info(f'recording {len(values["topics"])} topics into {self.output}')

    def _subscribe(self, topic, type_name, qos):
        self.counts[topic] = 0
        self.create_subscription(message_class(type_name), topic,
                                 partial(self._on_message, topic, type_name), qos, raw=True)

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

    def _on_message(self, topic, type_name, data, info):
        if topic not in self._registered:
            self._register(topic, type_name)
        self.counts[topic] += 1
        self.writer.write(topic, data, self.get_clock().now().nanoseconds,
                          info.get('source_timestamp') if isinstance(info, dict) else None)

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
