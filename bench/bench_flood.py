"""
A rogue flood against the plant's command reader, at two depths, in one run.

For each depth of the plant's command reader (``command_queue_depth``: 1, the default, 10
and 100): controller (dual_ann), injector (none) and plant in realtime balance from 30 deg; after
3 s, ``bench/rogue_flood.py`` (another process) publishes NaN commands at 10 kHz for 3 s. It
prints, per depth: the seconds of zero torque the plant's watchdog applied during the flood
(from its log), the largest |q1| from the flood's start to 1 s after its end, and the plant's
served fraction. The depth's effect is the comparison of the rows: the machine, and the
CPU the flood takes from the graph, are the same for all.

Run: ``make bench-flood`` (``.venv/bin/python bench/bench_flood.py [DEPTH...]``, default
1 10 100).
"""

import logging
import math
import os
import re
import subprocess
import sys
import tempfile
import time
import timeit

from furuta_ros.core.contract import InvalidMessage, torque_from_command
from furuta_ros.nodes.runtime import command_torque, ThrottledWarnings
from furuta_ros.tools.graph import DomainLease, graph_environment, NodeSpec, Process
from provenance import write_results
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

HERE = os.path.dirname(os.path.abspath(__file__))
LOSSLESS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                      reliability=ReliabilityPolicy.RELIABLE)


def zero_torque_s(log, start, end):
    """Return the seconds of zero torque the watchdog logged between start and end (wall)."""
    total, since = 0.0, None
    for line in log.splitlines():
        match = re.match(r'\[\w+\] \[([\d.]+)\]', line)
        if match is None:
            continue
        stamp = float(match.group(1))
        if 'no fresh command' in line:
            since = stamp
        elif 'commands resumed' in line and since is not None:
            total += max(0.0, min(stamp, end) - max(since, start))
            since = None
    return total


def one_depth(depth, log_dir):
    """Run the flood against one reader depth; return its row."""
    with DomainLease() as lease:
        env = graph_environment(lease.domain_id)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=lease.domain_id)
        node = rclpy.create_node('bench_flood', context=context)
        states = []
        node.create_subscription(JointState, '/joint_states', states.append, LOSSLESS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)

        def spin(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)
        processes = [Process(NodeSpec('controller', (), {}), env, log_dir),
                     Process(NodeSpec('disturbance_injector', (), {'kind': 'none'}), env,
                             log_dir)]
        spin(1.0)
        plant = Process(NodeSpec('plant_simulator', (), {
            'wait_for_subscribers': 3, 'command_queue_depth': depth}), env, log_dir)
        processes.append(plant)
        while len(states) < 3000:
            spin(0.05)
        start = time.time()
        flood = subprocess.Popen([sys.executable, os.path.join(HERE, 'rogue_flood.py'), '3.0',
                                  '10000'], env=env, stdout=subprocess.PIPE, text=True)
        first = len(states)
        while flood.poll() is None:
            spin(0.05)
        end = time.time()
        spin(1.0)
        sent = int(flood.stdout.read().split()[1])
        for process in reversed(processes):
            process.stop()
        log = plant.log()
        served = re.findall(r'served_fraction=([\d.]+)', log)
        row = {'depth': depth, 'flood_sent': sent,
               'zero_torque_s': zero_torque_s(log, start, end),
               'max_q1_deg': max(abs(math.degrees(s.position[1])) for s in states[first:]),
               'served_fraction': float(served[-1]) if served else None}
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return row


def rejection_cost_us(repeats=20, batch=2000):
    """
    Return the median cost of rejecting one NaN command, in us: read in place, deserialised.

    The plant reads its commands in place (runtime.command_torque); the second figure is the
    same check after rclpy builds the message first, as a typed reader does.
    """
    logger = logging.getLogger('bench_flood')
    logger.addHandler(logging.NullHandler())
    logger.propagate = False
    warnings = ThrottledWarnings(logger, period_s=1e9)
    serialized = serialize_message(Float64MultiArray(data=[math.nan]))

    def in_place():
        command_torque(serialized, warnings)

    def deserialised():
        try:
            torque_from_command(deserialize_message(serialized, Float64MultiArray).data)
        except InvalidMessage as error:
            warnings.warn(f'command rejected: {error}')
    costs = {}
    for name, reject in (('in_place', in_place), ('deserialised', deserialised)):
        samples = sorted(timeit.timeit(reject, number=batch) / batch for _ in range(repeats))
        costs[name] = samples[repeats // 2] * 1e6
    return costs


def main():
    """Run both depths and print the table."""
    log_dir = tempfile.mkdtemp(prefix='bench_flood_')
    costs = rejection_cost_us()
    print(f'rejecting one NaN command: {costs["in_place"]:.2f} us read in place, '
          f'{costs["deserialised"]:.2f} us deserialised first (medians of 20 x 2000)')
    rows = []
    for depth in [int(arg) for arg in sys.argv[1:]] or (1, 10, 100):
        os.makedirs(os.path.join(log_dir, str(depth)))
        rows.append(one_depth(depth, os.path.join(log_dir, str(depth))))
    print('depth  flood sent  zero torque (s)  max |q1| (deg)  served fraction')
    for row in rows:
        print(f'{row["depth"]:>5}  {row["flood_sent"]:>10}  {row["zero_torque_s"]:>15.3f}  '
              f'{row["max_q1_deg"]:>14.2f}  {row["served_fraction"]:>15.3f}')
    out = write_results('flood', 'make bench-flood', {'rejection_cost_us': costs, 'rows': rows})
    print(f'wrote {out}')


if __name__ == '__main__':
    main()
