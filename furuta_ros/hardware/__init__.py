"""
The real robot's side, without rclpy.

The Armandpl/furuta serial protocol, its motor model, an emulator of its firmware, the serial
link, and the hardware driver's safety supervisor.
"""
