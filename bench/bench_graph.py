"""
Speed and timing of the node graph against the floor of Python ROS 2 on this machine.

In one run: (1) a bare rclpy echo pair: this process publishes sensor_msgs/JointState at 1 kHz on
absolute deadlines and ``bench/echo_node.py`` (another process) answers each with a
std_msgs/Float64MultiArray; then the same in lockstep (publish, wait for the answer, repeat);
(2) our plant_simulator and controller (dual_ann) in realtime and in lockstep, each with the
EventsExecutor and with the default SingleThreadedExecutor. It prints round-trip latency
(publish -> command received: p50, p99, max), achieved rate, the share of cycles whose command
arrived before the next step, lockstep steps per second, and the ratios ours / bare. The three
measurements take turns, ``--repeats`` rounds of them, and each target is judged on the median
of its per-round figure: the machine's speed drifts by tens of per cent within minutes.

Run: ``make bench-graph`` (``.venv/bin/python bench/bench_graph.py [--seconds S]
[--repeats R]``).
"""

import argparse
import os
import re
import subprocess
import sys
import time

from furuta_ros.nodes.runtime import make_executor
from furuta_ros.tools.graph import DDS_PROFILES, DomainLease, graph_environment, NodeSpec
from furuta_ros.tools.graph import run_graph
import numpy as np
from provenance import write_results
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

HERE = os.path.dirname(os.path.abspath(__file__))
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                 reliability=ReliabilityPolicy.RELIABLE)
PERIOD_NS = 1_000_000


class EchoDriver:
    """This process's side of the bare echo: publishes states, times the answers."""

    def __init__(self, executor_kind, context):
        self.node = rclpy.create_node('echo_driver', context=context)
        self.pub = self.node.create_publisher(JointState, '/joint_states', QOS)
        self.node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                      self._on_reply, QOS)
        self.executor = make_executor(executor_kind, context)
        self.executor.add_node(self.node)
        self.msg = JointState(name=['arm_joint', 'pendulum_joint'], position=[0.0, 0.0],
                              velocity=[0.0, 0.0], effort=[0.0, 0.0])
        self.sent_ns, self.replies, self.latencies = None, 0, []

    def _on_reply(self, _msg):
        now = time.monotonic_ns()
        self.replies += 1
        if self.sent_ns is not None:
            self.latencies.append((now - self.sent_ns) * 1e-9)
            self.sent_ns = None

    def publish(self):
        self.sent_ns = time.monotonic_ns()
        self.pub.publish(self.msg)

    def wait_for_echo(self, timeout_s=20.0):
        deadline = time.monotonic() + timeout_s
        while self.node.count_publishers('/effort_controller/commands') == 0:
            self.executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError('the echo node never appeared')
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def realtime(self, seconds):
        """Publish at 1 kHz on absolute deadlines, spinning between them; return stats."""
        served = []
        tic = time.monotonic()
        start, k = time.monotonic_ns(), 0
        while time.monotonic() - tic < seconds:
            k += 1
            deadline = start + k * PERIOD_NS
            while True:
                remaining = deadline - time.monotonic_ns()
                if remaining <= 0:
                    break
                self.executor.spin_once(timeout_sec=remaining * 1e-9)
            served.append(self.sent_ns is None)
            self.publish()
        wall = time.monotonic() - tic
        return _latency_summary(self.latencies, len(served) / wall, np.mean(served[1:]))

    def lockstep(self, steps):
        """Publish, spin until the answer is in, repeat; return steps per second."""
        tic = time.monotonic()
        for _ in range(steps):
            before = self.replies
            self.publish()
            while self.replies == before:
                self.executor.spin_once(timeout_sec=0.1)
        return steps / (time.monotonic() - tic)

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def _latency_summary(latencies, rate_hz, served):
    values = np.array(latencies) if latencies else np.array([np.nan])
    return {'latency_p50_s': float(np.percentile(values, 50)),
            'latency_p99_s': float(np.percentile(values, 99)),
            'latency_max_s': float(np.max(values)), 'rate_hz': float(rate_hz),
            'served_fraction': float(served)}


def bare(executor_kind, seconds, steps):
    """Measure the bare echo pair with ``executor_kind`` on both sides."""
    with DomainLease() as lease:
        env = graph_environment(lease.domain_id)
        # This process is one side of the echo: the same DDS settings as the other.
        os.environ.update({name: env[name] for name in (
            'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', DDS_PROFILES)})
        echo = subprocess.Popen([sys.executable, os.path.join(HERE, 'echo_node.py'),
                                 executor_kind], env=env)
        # A context of its own, destroyed at the end with its DDS participant: one left
        # behind stays on the graph of a domain the next measurement may lease again.
        context = rclpy.Context()
        rclpy.init(context=context)
        driver = EchoDriver(executor_kind, context)
        try:
            driver.wait_for_echo()
            realtime = driver.realtime(seconds)
            realtime['lockstep_steps_per_s'] = driver.lockstep(steps)
        finally:
            driver.close()
            driver.executor.shutdown()
            rclpy.try_shutdown(context=context)
            context.destroy()
            echo.terminate()
            echo.wait()
    return realtime


def ours(executor_kind, mode, seconds):
    """Run plant_simulator + controller (dual_ann); return the plant's run summary."""
    sim = mode == 'lockstep'
    # The controller times itself by the states' stamps; it needs no /clock even in lockstep.
    nodes = [NodeSpec('controller', ('controller.yaml',), {'executor': executor_kind}),
             NodeSpec('plant_simulator', ('scenario_nominal.yaml',),
                      {'mode': mode, 'duration_s': seconds, 'executor': executor_kind,
                       'wait_for_subscribers': 1, 'command_timeout_s': 1.0 if sim else 0.02})]
    result = run_graph(nodes, timeout_s=seconds * 20 + 60, collect=False)
    line = [ln for ln in result.logs['plant_simulator'].splitlines() if 'done:' in ln]
    if not line:
        raise RuntimeError('the plant did not finish:\n' + result.logs['plant_simulator'])
    return {k: float(v) for k, v in re.findall(r'(\w+)=([-+.\deE]+)', line[-1])}


def _median(values):
    return float(np.median(values))


def measure(kind, seconds, steps, repeats):
    """Return the figures of ``repeats`` rounds (bare, ours realtime, ours lockstep) in turn."""
    rounds = []
    for _ in range(repeats):
        # One after the other in each round: a ratio within a round compares two runs a
        # minute apart, not two moods of a shared machine far apart.
        rounds.append({'bare': bare(kind, seconds, steps),
                       'ours_realtime': ours(kind, 'realtime', seconds),
                       'ours_lockstep': ours(kind, 'lockstep', seconds)})
    ratios = {
        'lockstep_ratio': [r['ours_lockstep']['rate_hz'] / r['bare']['lockstep_steps_per_s']
                           for r in rounds],
        'served_gap_pp': [100 * (r['bare']['served_fraction']
                                 - r['ours_realtime']['served_fraction']) for r in rounds],
        'latency_p50_ratio': [r['ours_realtime'].get('latency_p50_s', np.nan)
                              / r['bare']['latency_p50_s'] for r in rounds]}
    return {'rounds': rounds, **ratios,
            'median': {name: _median(values) for name, values in ratios.items()}}


def _print(kind, figures):
    print(f'--- executor: {kind} ({len(figures["rounds"])} rounds)')
    for index, r in enumerate(figures['rounds'], 1):
        b, rt, ls = r['bare'], r['ours_realtime'], r['ours_lockstep']
        print(f'round {index}: bare realtime served {100 * b["served_fraction"]:6.2f} %, p50 '
              f'{1e6 * b["latency_p50_s"]:4.0f} us, p99 {1e6 * b["latency_p99_s"]:4.0f} us; '
              f'ours served {100 * rt["served_fraction"]:6.2f} %, p50 '
              f'{1e6 * rt.get("latency_p50_s", np.nan):4.0f} us, p99 '
              f'{1e6 * rt.get("latency_p99_s", np.nan):4.0f} us, overruns '
              f'{rt["overruns"]:.0f}; lockstep bare {b["lockstep_steps_per_s"]:5.0f}, ours '
              f'{ls["rate_hz"]:5.0f} steps/s')
    median = figures['median']
    print(f'median over the rounds: lockstep ours / bare {median["lockstep_ratio"]:.2f} x '
          '(target >= 0.8); served in time, bare minus ours '
          f'{median["served_gap_pp"]:.2f} points (target <= 0.5); latency p50 ours / bare '
          f'{median["latency_p50_ratio"]:.2f} (target <= 1.1)')


def main():
    """Measure, print and write bench/results/graph.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--steps', type=int, default=5000)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--executors', nargs='+', default=['events', 'single'],
                        choices=['events', 'single'])
    args = parser.parse_args()
    results = {'seconds': args.seconds, 'steps': args.steps, 'repeats': args.repeats}
    for kind in args.executors:
        results[kind] = measure(kind, args.seconds, args.steps, args.repeats)
    for kind in args.executors:
        _print(kind, results[kind])
    write_results('graph', 'make bench-graph', results)
    return 0


if __name__ == '__main__':
    sys.exit(main())
