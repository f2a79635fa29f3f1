"""
Named QoS profiles of the topic contract, each with the reason for its choice.

A RELIABLE subscriber does not match a BEST_EFFORT publisher, so every publisher whose stream
must reach the recorder without loss is RELIABLE; a subscriber that only wants the newest
sample keeps a depth of 1.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

_RELIABLE, _BEST_EFFORT = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
_VOLATILE, _LATCHED = DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL


def keep_last(depth, reliability=_RELIABLE, durability=_VOLATILE):
    """Return a KEEP_LAST profile (every profile of the project is one)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


# /joint_states from the plant or the driver. RELIABLE: the recorder must lose nothing and a
# lockstep controller must see every state. KEEP_LAST 2000 (2 s at 1 kHz): a RELIABLE writer
# overwrites samples a reader has not acknowledged once its history is full, so the history
# must cover the longest stall of a reader (a recorder closing a chunk), without ever blocking
# the 1 kHz loop as KEEP_ALL would.
STATE_PUBLISHER = keep_last(2000)

# The controller's subscription to /joint_states, and the plant's to the command: RELIABLE
# (lockstep needs every state and every answer), and deep enough that a flood cannot push the
# valid stream out. A reader's history is one queue for all writers, and a message does not say
# which writer sent it, so with depth 1 a rogue publisher at 10 kHz overwrote the controller's
# commands before the plant took them (1.4 s of zero torque). Each node takes every message in
# its queue at each spin and the newest valid one wins (zero-order hold), so a deep queue costs
# nothing when there is no flood; 100 holds 10 ms of a 10 kHz flood (docs/robustness.md).
STATE_CONTROL = keep_last(100)

# /effort_controller/commands. RELIABLE, deep like the state stream, so the recorder sees
# every command.
COMMAND_PUBLISHER = keep_last(2000)
COMMAND_PLANT = keep_last(100)

# /disturbance: events published ahead of their time. The injector's writer is RELIABLE and
# TRANSIENT_LOCAL with a deep history, so a TRANSIENT_LOCAL reader that joins late (a recorder
# asking for it) still gets the schedule. The plant's reader is VOLATILE: a TRANSIENT_LOCAL
# reader would refuse every plain (VOLATILE) publisher, such as `ros2 topic pub`.
DISTURBANCE = keep_last(1000, durability=_LATCHED)
DISTURBANCE_PLANT = keep_last(1000)

# /arm_reference: samples published ahead of their time, like /disturbance (the same writer and
# reader durabilities, for the same reasons); deep enough for a second of samples at 1 kHz, and
# more, since the controller holds them until their time comes.
REFERENCE = keep_last(5000, durability=_LATCHED)
# The controller's reader is TRANSIENT_LOCAL too: it gets the samples published before the
# two matched (a lost first burst left a lockstep run without its reference). The price: a
# VOLATILE publisher does not match it (`ros2 topic pub --qos-durability transient_local`).
REFERENCE_CONTROL = keep_last(5000, durability=_LATCHED)

# /clock in lockstep. RELIABLE writer (matches rclpy's BEST_EFFORT clock reader and a
# recorder), deep like the state stream so a recorder loses no tick; the nodes' own clock
# readers keep only the newest.
CLOCK = keep_last(2000)

# Controller internals and loop statistics: RELIABLE for the recorder, a modest depth.
SIGNALS = keep_last(2000)

# A one-shot look at the state stream (the injector's time origin): newest sample only, and
# BEST_EFFORT so it costs the 1 kHz publisher no acknowledgements.
STATE_PEEK = keep_last(1, _BEST_EFFORT)

# The recorder's readers: RELIABLE (every contract publisher offers it and nothing may be lost;
# a RELIABLE reader would not match a BEST_EFFORT writer, so topics found by discovery adapt, as
# rosbag2 does), VOLATILE (matches every writer, TRANSIENT_LOCAL ones included), and a deep
# history, since the recorder drains its readers in batches. The run supervisor reads the same
# way.
RECORD = keep_last(10000)
RECORD_BEST_EFFORT = keep_last(10000, _BEST_EFFORT)

# A device emulator's ground truth: BEST_EFFORT, because a RELIABLE writer can block its
# caller when a reader lags (a test's Python reader once held the fake device's publish for
# 334 ms, and the driver waiting for answers meanwhile declared the link dead). Deep, so that a
# RELIABLE-less recorder reader still gets most of it.
TRUTH = keep_last(2000, _BEST_EFFORT)

# The replayer's writers: like the contract's publishers, so whatever records or controls
# downstream loses nothing and matches.
REPLAY = keep_last(2000)
