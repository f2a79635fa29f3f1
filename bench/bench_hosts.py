"""
Round trip across two emulated hosts against the same host, in one run.

Hosts are Linux network namespaces on one bridge (test/hosts.py; root). bench_graph.py's
bare echo (its EchoDriver publishing JointState at 1 kHz, ``bench/echo_node.py`` answering
each) runs three ways: both on one host with Fast DDS's default transports (shared memory),
both on one host over UDP alone (config/dds/udp_only.xml), and across the two hosts (UDP
over the veth pairs and the bridge). Discovery is multicast.env's. It prints round-trip
latency (p50, p99), the share of cycles answered before the next, lockstep steps per second,
and the ratios to the same-host run; writes bench/results/hosts.json.

Run: ``make bench-hosts`` (``.venv/bin/python bench/bench_hosts.py [--seconds S]``).
"""

import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # the repository, for test/hosts.py

from test.hosts import Hosts, HostsUnavailable  # noqa: E402  (the repository's test/)

from furuta_ros.core.params import config_dir  # noqa: E402
from furuta_ros.tools.graph import DomainLease, graph_environment  # noqa: E402
from provenance import write_results  # noqa: E402

CASES = (('same host, shared memory', 'a', {}),
         ('same host, UDP only', 'a', {'udp_only': True}),
         ('across hosts, UDP', 'b', {}))


def inside(seconds, steps):
    """Run the echo driver here (inside the driver's host) and print its figures as JSON."""
    import rclpy
    from bench_graph import EchoDriver
    context = rclpy.Context()
    rclpy.init(context=context)
    driver = EchoDriver('events', context)
    try:
        driver.wait_for_echo()
        figures = driver.realtime(seconds)
        figures['lockstep_steps_per_s'] = driver.lockstep(steps)
    finally:
        driver.close()
        rclpy.try_shutdown(context=context)
    print(json.dumps(figures))


def measure(hosts, echo_host, options, domain_id, seconds, steps):
    """Return the echo driver's figures on host a with the echo node on ``echo_host``."""
    env = graph_environment(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'  # multicast.env, inside the namespaces
    if options.get('udp_only'):
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = os.path.join(config_dir(), 'dds', 'udp_only.xml')
    echo = hosts.popen(echo_host, [sys.executable, os.path.join(HERE, 'echo_node.py'),
                                   'events'], env=env)
    try:
        done = subprocess.run(hosts.command('a', [sys.executable, os.path.abspath(__file__),
                                                  '--inside', '--seconds', str(seconds),
                                                  '--steps', str(steps)]),
                              env=env, capture_output=True, text=True, timeout=120 + seconds)
    finally:
        echo.terminate()
        echo.wait(timeout=10)
    if done.returncode != 0:
        raise RuntimeError(f'the echo driver failed: {done.stderr[-2000:]}')
    return json.loads(done.stdout.strip().splitlines()[-1])


def main():
    """Measure the three cases, print them with their ratios, write hosts.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--steps', type=int, default=5000)
    parser.add_argument('--inside', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inside:
        inside(args.seconds, args.steps)
        return 0
    results = {'seconds': args.seconds, 'steps': args.steps, 'cases': {}}
    try:
        with Hosts('a', 'b') as hosts, DomainLease() as lease:
            for name, echo_host, options in CASES:
                results['cases'][name] = measure(hosts, echo_host, options, lease.domain_id,
                                                 args.seconds, args.steps)
    except HostsUnavailable as error:
        print(f'bench-hosts: {error}')
        return 1
    same = results['cases'][CASES[0][0]]
    for name, figures in results['cases'].items():
        print(f'{name:26s} latency p50 {1e6 * figures["latency_p50_s"]:6.0f} us '
              f'({figures["latency_p50_s"] / same["latency_p50_s"]:.2f} x), p99 '
              f'{1e6 * figures["latency_p99_s"]:6.0f} us, served '
              f'{100 * figures["served_fraction"]:6.2f} %, lockstep '
              f'{figures["lockstep_steps_per_s"]:6.0f} steps/s '
              f'({figures["lockstep_steps_per_s"] / same["lockstep_steps_per_s"]:.2f} x)')
    write_results('hosts', 'make bench-hosts', results)
    return 0


if __name__ == '__main__':
    sys.exit(main())
