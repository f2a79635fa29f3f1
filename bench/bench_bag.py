"""
Recording and analysis speed: recorder CPU at 1 kHz, and analysing a 10-minute 1 kHz bag.

(1) plant_simulator (realtime, 1 kHz) + controller + recorder on the default topics for
``--seconds``; the recorder's CPU time is read from /proc while it records, as a share of one
core, beside the plant's and the controller's and beside the floor measured in the same run:
``bench/take_node.py``, which takes the same messages the same way and keeps none. (2) a
10-minute bag at 1 kHz (JointState, commands and controller internals, 1.8 million messages,
written by our writer) is analysed with ``furuta_ros.analysis.bags.load_bag`` + the metrics;
its wall time is the figure.

Run: ``make bench-bag`` (``.venv/bin/python bench/bench_bag.py``); results in
bench/results/bag.json.
"""

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from furuta_ros.analysis.bags import load_bag, run_metrics
from furuta_ros.bag.writer import BagWriter
from furuta_ros.tools.graph import DomainLease, graph_environment, NodeSpec, Process
from provenance import write_results
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

HERE = os.path.dirname(os.path.abspath(__file__))
TICKS = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid):
    """Return user + system CPU seconds of a process (from /proc)."""
    with open(f'/proc/{pid}/stat', encoding='utf-8') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def recorder_cpu(seconds, work):
    """Record a realtime run; return each process's CPU share over the steady part."""
    bag = os.path.join(work, 'recorded')
    with DomainLease() as lease:
        env = graph_environment(lease.domain_id)
        specs = [NodeSpec('recorder', (), {'output': bag}),
                 NodeSpec('controller', ('controller.yaml',)),
                 NodeSpec('plant_simulator', ('plant_simulator.yaml',),
                          {'wait_for_subscribers': 3, 'duration_s': seconds + 4.0})]
        # The floor, in the same run: the same subscriptions drained the same way, no file.
        floor = subprocess.Popen([sys.executable, os.path.join(HERE, 'take_node.py')],
                                 env=env, stdout=subprocess.PIPE, text=True)
        processes = [Process(spec, env, work) for spec in specs]
        pids = {p.spec.name: p.popen.pid for p in processes}
        pids['take_floor'] = floor.pid
        try:
            time.sleep(4.0)  # start-up and the first states
            before = {name: cpu_seconds(pid) for name, pid in pids.items()}
            tic = time.monotonic()
            time.sleep(seconds)
            wall = time.monotonic() - tic
            after = {name: cpu_seconds(pid) for name, pid in pids.items()}
        finally:
            for process in reversed(processes):
                process.stop()
            floor.send_signal(signal.SIGINT)
            floor.communicate(timeout=20)
    shares = {name: (after[name] - before[name]) / wall for name in before}
    with_bag = load_bag(bag)
    shares['recorded_states'] = len(with_bag.t)
    return shares


def ten_minute_bag(path, seconds=600):
    """Write a bag of ``seconds`` at 1 kHz: states, commands, internals."""
    writer = BagWriter(path)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    writer.add_topic('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray')
    writer.add_topic('/controller/internals', 'std_msgs/msg/Float64MultiArray')
    state = JointState(name=['arm_joint', 'pendulum_joint'], position=[0.0, 0.0],
                       velocity=[0.0, 0.0], effort=[0.0, 0.0])
    command = Float64MultiArray(data=[0.0])
    internals = serialize_message(Float64MultiArray(data=[0.0] * 17))
    for k in range(seconds * 1000):
        t_ns = k * 1_000_000
        state.header.stamp.sec, state.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        state.position[1] = 0.5 * 0.999 ** k
        command.data[0] = 0.001 * (k % 100)
        writer.write('/joint_states', serialize_message(state), t_ns)
        writer.write('/effort_controller/commands', serialize_message(command), t_ns + 300)
        writer.write('/controller/internals', internals, t_ns + 310)
    writer.close()


def main():
    """Measure, print and write bench/results/bag.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--bag-minutes', type=float, default=10.0)
    args = parser.parse_args()
    work = tempfile.mkdtemp(prefix='furuta_bench_bag_')
    try:
        shares = recorder_cpu(args.seconds, work)
        print(f'recording the default topics at 1 kHz for {args.seconds:g} s: recorder '
              f'{100 * shares["recorder"]:.1f} % of one core (target < 15 %; '
              f'{shares["recorder"] / shares["take_floor"]:.2f} x the '
              f'{100 * shares["take_floor"]:.1f} % of taking the same messages and keeping '
              f'none), plant '
              f'{100 * shares["plant_simulator"]:.1f} %, controller '
              f'{100 * shares["controller"]:.1f} %; {shares["recorded_states"]} states in the '
              f'bag')
        bag = os.path.join(work, 'ten_minutes')
        tic = time.perf_counter()
        ten_minute_bag(bag, int(args.bag_minutes * 60))
        written = time.perf_counter() - tic
        tic = time.perf_counter()
        run = load_bag(bag)
        run_metrics(run)
        analysed = time.perf_counter() - tic
        print(f'a {args.bag_minutes:g}-minute 1 kHz bag ({len(run.t)} states, 3 topics): '
              f'analysed in {analysed:.2f} s (target < 10 s); writing it took {written:.1f} s')
        results = {'recorder_cpu_share': shares['recorder'],
                   'take_floor_cpu_share': shares['take_floor'],
                   'plant_cpu_share': shares['plant_simulator'],
                   'controller_cpu_share': shares['controller'],
                   'recorded_states': shares['recorded_states'],
                   'analysis_wall_s': analysed, 'bag_states': len(run.t)}
        write_results('bag', 'make bench-bag', results)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
