"""
replayer: publishes a bag's messages again, with their recorded timing or in lockstep.

Timed replay: message i goes out at ``start + (log_time_i - log_time_0) / rate`` on the wall
clock (``rate`` 2.0 replays twice as fast), from ``start_offset_s`` into the bag, optionally in a
``loop``, with /clock from the bag's log times (``publish_clock``). ``topics`` selects, ``remap``
renames (``from=to``; not ``:=``, which the ROS argument parser would take for its own).
Messages are published as the serialized bytes recorded: nothing is decoded.

Lockstep replay (``lockstep_reply`` set, e.g. ``/effort_controller/commands``): each message is
published once the answer to the previous one has arrived on that topic (``reply_timeout_s`` at
most). Replaying a run's /joint_states into a fresh controller this way reproduces the commands
it recorded, bit for bit where the maths is deterministic: a regression test for controllers.
"""

import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from . import qos
from .recorder import message_class
from .runtime import Parameters, run_node, running
from .runtime import stamp_from_ns, wait_for_acks
from ..bag.reader import BagReader
from ..core.contract import CLOCK_TOPIC
from ..core.params import ParameterError, require_float


class Replayer(Node):
    """The replayer node (see the module docstring)."""

    def __init__(self, **node_options):
        super().__init__('replayer', **node_options)
        parameters = Parameters(self)
        parameters.add_all((
            ('bag', '', 'bag directory or .mcap file to replay'),
            ('rate', 1.0, 'replay speed factor'),
            ('start_offset_s', 0.0, 'skip this much of the bag'),
            ('topics', [''], 'topics to replay (empty: all but /clock)'),
            ('remap', [''], 'from=to topic renames'),
            ('loop', False, 'start again at the end'),
            ('publish_clock', False, 'publish /clock from the log times'),
            ('lockstep_reply', '', 'topic whose message releases the next one'),
            ('reply_timeout_s', 5.0, 'lockstep: wait this long for each reply'),
            ('wait_for_subscribers_s', 10.0, 'wait for a subscriber per topic first')))
        values = parameters.values()
        if not values['bag']:
            raise ParameterError('replayer: parameter bag (a bag path) is required')
        # Finite ranges, checked before the bag is read (docs/robustness.md).
        require_float(values, 'rate', 1e-3, 1e3)
        require_float(values, 'start_offset_s', 0.0, 1e7)
        require_float(values, 'reply_timeout_s', 1e-3, 600.0)
        require_float(values, 'wait_for_subscribers_s', 0.0, 3600.0)
        self.values = values
        self.remap = dict(entry.split('=', 1) for entry in values['remap'] if '=' in entry)
        self.messages = self._load(values)
        self.replay_pubs = {}
        with BagReader(values['bag']) as reader:
            types = {topic: type_name for topic, (type_name, _) in reader.topics.items()}
        for topic in sorted({m.topic for m in self.messages}):
            self.replay_pubs[topic] = self.create_publisher(
                message_class(types[topic]), self.remap.get(topic, topic), qos.REPLAY)
        self.clock_pub = (self.create_publisher(Clock, CLOCK_TOPIC, qos.REPLAY)
                          if values['publish_clock'] else None)
        self.replies = 0
        if values['lockstep_reply']:
            reply_type = types.get(values['lockstep_reply'], 'std_msgs/msg/Float64MultiArray')
            self.create_subscription(message_class(reply_type), values['lockstep_reply'],
                                     self._on_reply, qos.REPLAY)
        self.published = 0
        self._done = False
        self.get_logger().info(f'replaying {len(self.messages)} messages of '
                               f'{sorted(self.replay_pubs)} from {values["bag"]}')

    def _load(self, values):
        topics = [t for t in values['topics'] if t]
        with BagReader(values['bag']) as reader:
            chosen = topics or [t for t in reader.topics if t != CLOCK_TOPIC]
            messages = list(reader.messages(chosen))
        if messages:
            first = messages[0].log_time_ns + int(values['start_offset_s'] * 1e9)
            messages = [m for m in messages if m.log_time_ns >= first]
        return messages

    def _on_reply(self, _msg):
        self.replies += 1

    def drive(self, executor):
        """Replay on the executor's thread (called by runtime.spin)."""
        def spin_once(timeout_s):
            executor.spin_once(timeout_sec=max(timeout_s, 0.0))
        self._wait_for_subscribers(spin_once)
        while running(self):
            if self.values['lockstep_reply']:
                self._replay_lockstep(spin_once)
            else:
                self._replay_timed(spin_once)
            if not self.values['loop'] or self._done:
                break
        wait_for_acks(self, self.replay_pubs.values())
        self.get_logger().info(f'replayed {self.published} messages')
        self._done = True

    def _wait_for_subscribers(self, spin_once):
        deadline = time.monotonic() + self.values['wait_for_subscribers_s']
        while time.monotonic() < deadline and running(self):
            if all(p.get_subscription_count() > 0 for p in self.replay_pubs.values()):
                end = time.monotonic() + 0.3
                while time.monotonic() < end:
                    spin_once(0.02)
                return
            spin_once(0.02)

    def _publish(self, message):
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=stamp_from_ns(message.log_time_ns)))
        self.replay_pubs[message.topic].publish(message.data)
        self.published += 1

    def _replay_timed(self, spin_once):
        if not self.messages:
            return
        first, start = self.messages[0].log_time_ns, time.monotonic_ns()
        rate = self.values['rate']
        for message in self.messages:
            due = start + int((message.log_time_ns - first) / rate)
            while running(self):
                left = due - time.monotonic_ns()
                if left <= 0:
                    break
                spin_once(min(left * 1e-9, 0.05))
            if not running(self):
                return
            self._publish(message)

    def _replay_lockstep(self, spin_once):
        timeout_ns = int(self.values['reply_timeout_s'] * 1e9)
        for message in self.messages:
            if not running(self):
                return
            before = self.replies
            self._publish(message)
            deadline = time.monotonic_ns() + timeout_ns
            while self.replies == before and running(self):
                left = deadline - time.monotonic_ns()
                if left <= 0:
                    self.get_logger().warning(f'no reply to message {self.published}')
                    break
                spin_once(min(left * 1e-9, 0.05))

    def finished(self):
        """Return True once the replay is over."""
        return self._done

    def close(self):
        """Stop replaying (node shutdown)."""
        self._done = True


def main(args=None):
    """Run the replayer node."""
    return run_node(Replayer, args)


if __name__ == '__main__':
    raise SystemExit(main())
