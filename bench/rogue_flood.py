"""
A rogue publisher: NaN commands on /effort_controller/commands at a set rate, for a set time.

``python bench/rogue_flood.py SECONDS RATE_HZ``, on the domain of its environment. It waits for
a reader, publishes on absolute deadlines (batches catch up after a late wake-up) and prints
``sent N in S s``. Used by ``bench/bench_flood.py`` and ``test/test_rogue_peers.py``.
"""

import sys
import time

import rclpy
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64MultiArray


def main():
    """Flood, then report what was sent."""
    seconds, rate_hz = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('rogue_flood')
    pub = node.create_publisher(Float64MultiArray, '/effort_controller/commands',
                                QoSProfile(depth=1))
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    msg, sent = Float64MultiArray(data=[float('nan')]), 0
    start = time.monotonic()
    while (now := time.monotonic()) < start + seconds:
        while sent < int((now - start) * rate_hz):
            pub.publish(msg)
            sent += 1
        time.sleep(0.0002)
    print(f'sent {sent} in {time.monotonic() - start:.3f} s', flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
