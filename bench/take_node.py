"""
The floor of recording in Python ROS 2 here: take each message of the recorder's topics, keep none.

Started by bench_bag.py as its own process beside the recorder, so both see the same traffic:
``python bench/take_node.py``. The same raw subscriptions and QoS as the recorder, drained
every 10 ms the same way, and nothing written: what receiving alone costs (DDS delivery,
which runs on the middleware's own threads, plus rclpy's take).
"""

import time

from furuta_ros.nodes import qos
from furuta_ros.nodes.recorder import CONTRACT_TYPES, message_class
import rclpy
from rclpy.node import Node

POLL_PERIOD_S = 0.01


class Take(Node):
    """Subscribe the contract topics raw; drop every message."""

    def __init__(self):
        super().__init__('take_floor')
        self.subscriptions_ = [
            self.create_subscription(message_class(type_name), topic, lambda _msg: None,
                                     qos.RECORD, raw=True)
            for topic, type_name in CONTRACT_TYPES.items()]
        self.taken = 0

    def drain(self):
        """Take every waiting message of every subscription; return how many."""
        taken = 0
        for subscription in self.subscriptions_:
            with subscription.handle:
                while subscription.handle.take_message(subscription.msg_type, True):
                    taken += 1
        self.taken += taken
        return taken


def main():
    """Drain until interrupted."""
    rclpy.init()
    node = Take()
    try:
        while rclpy.ok():
            if not node.drain():
                time.sleep(POLL_PERIOD_S)
    except KeyboardInterrupt:
        pass
    finally:
        print(f'taken {node.taken}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
