"""
The floor of Python ROS 2 on this machine: a node that answers each JointState with a command.

Started by bench_graph.py as its own process: ``python bench/echo_node.py events|single``.
"""

import sys

from furuta_ros.nodes.runtime import make_executor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                 reliability=ReliabilityPolicy.RELIABLE)


class Echo(Node):
    """Publish ``[0.0]`` for every state received: no maths at all."""

    def __init__(self):
        super().__init__('echo')
        self.pub = self.create_publisher(Float64MultiArray, '/effort_controller/commands', QOS)
        self.reply = Float64MultiArray(data=[0.0])
        self.create_subscription(JointState, '/joint_states', self._on_state, QOS)

    def _on_state(self, msg):
        self.reply.data[0] = msg.position[0] if msg.position else 0.0
        self.pub.publish(self.reply)


def main():
    """Spin the echo node with the executor named on the command line."""
    rclpy.init()
    node = Echo()
    executor = make_executor(sys.argv[1] if len(sys.argv) > 1 else 'events')
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
