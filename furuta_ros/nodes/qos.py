"""
Named QoS profiles of the topic contract, each with the reason for its choice.

A RELIABLE subscriber does not match a BEST_EFFORT publisher, so every publisher whose stream
must reach the recorder without loss is RELIABLE; a subscriber that only wants the newest
sample keeps a depth of 1.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# /joint_states from the plant or the driver. RELIABLE: the recorder must lose nothing and a
# lockstep controller must see every state. KEEP_LAST 2000 (2 s at 1 kHz): a RELIABLE writer
# overwrites samples a reader has not acknowledged once its history is full, so the history
# must cover the longest stall of a reader (a recorder closing a chunk), without ever blocking
# the 1 kHz loop as KEEP_ALL would.
STATE_PUBLISHER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)

# The controller's subscription to /joint_states. RELIABLE (lockstep needs every state), depth
# 1: a state that waits behind a newer one is stale for control, so the newest wins.
STATE_CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)

# /effort_controller/commands. RELIABLE, deep for the same reason, so the recorder sees every
# command; the plant keeps the newest only (depth 1): the motor applies the latest command
# (zero-order hold).
COMMAND_PUBLISHER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)
COMMAND_PLANT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)

# /disturbance: events published ahead of their time. The injector's writer is RELIABLE and
# TRANSIENT_LOCAL with a deep history, so a TRANSIENT_LOCAL reader that joins late (a recorder
# asking for it) still gets the schedule. The plant's reader is VOLATILE: a TRANSIENT_LOCAL
# reader would refuse every plain (VOLATILE) publisher, such as `ros2 topic pub`.
DISTURBANCE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DISTURBANCE_PLANT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)

# /clock in lockstep. RELIABLE writer (matches rclpy's BEST_EFFORT clock reader and a
# recorder), deep like the state stream so a recorder loses no tick; the nodes' own clock
# readers keep only the newest.
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)

# Controller internals and loop statistics: RELIABLE for the recorder, a modest depth.
SIGNALS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

# A one-shot look at the state stream (the injector's time origin): newest sample only, and
# BEST_EFFORT so it costs the 1 kHz publisher no acknowledgements.
STATE_PEEK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
