"""
The ROS 2 nodes: thin rclpy wrappers around furuta_ros.core, one module and main() per node.

Each callback converts a message, calls the core, publishes. No maths lives here.
"""
