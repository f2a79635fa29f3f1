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

# /joint_states from the lockstep plant: as deep as the recorder's reader (RECORD), since a
# lockstep run goes on at 1.3-2 kHz of sim time while a stopped recorder takes nothing; 2000
# covered 1-1.5 s of it (a recorder stopped for 3 s lost 1186 of 8001 states). KEEP_LAST, so
# the loop never blocks; the depth costs memory only while a reader lags.
STATE_PUBLISHER_LOCKSTEP = keep_last(10000)

# The controller's subscription to /joint_states. RELIABLE (lockstep needs every state), depth
# 1: a state that waits behind a newer one is stale for control, so the newest wins. With depth
# 100 the controller answered every state of a backlog in turn after a stall of the machine,
# each answer older than the plant's state: the dual ANN, at its delay margin on this machine,
# fell in 2 of 4 realtime runs (0 of 3 with depth 1).
STATE_CONTROL = keep_last(1)

# /effort_controller/commands. RELIABLE, deep for the same reason as the states, so the
# recorder sees every command.
COMMAND_PUBLISHER = keep_last(2000)
# The plant's reader: depth 1, the newest command wins (zero-order hold). A reader's history is
# one queue for all writers, and a message does not say which writer sent it (rclpy 7.1's
# MessageInfo has no publisher gid), so a rogue flood competes with the controller here. Measured
# with bench/bench_flood.py (NaN commands at 10 kHz for 3 s, docs/robustness.md): depth 1 and 10
# balanced in every run, depth 100 fell in 2 of 3, because a full deep queue makes every valid
# command wait behind a backlog of rogue ones (a delay the dual ANN does not tolerate). The
# plant's parameter command_queue_depth sets it.
COMMAND_PLANT = keep_last(1)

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
# recorder), deep like the lockstep state stream so a recorder loses no tick; the nodes' own
# clock readers keep only the newest.
CLOCK = keep_last(10000)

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
