"""
Helpers for tests over a real DDS graph: a private domain per test and an in-test peer node.

Every test leases its own ROS_DOMAIN_ID (DomainLease) and keeps discovery on localhost; only
processes the test started are ever signalled.
"""

import itertools
import os
import subprocess
import sys
import time

from furuta_ros.tools.graph import DomainLease, graph_environment, NodeSpec, Process
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

_DOMAINS = itertools.cycle(range(1, 20))
LOSSLESS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                      reliability=ReliabilityPolicy.RELIABLE)


def next_domain():
    """
    Return the next test domain id free at this moment: 1..19, clear of the supervisor's range.

    Free means no lease holds it, so a second suite on the machine (another clone's CI) does
    not hand the same id to a test that leases it strictly (run_scenario, run_graph).
    """
    for _ in range(19):
        candidate = next(_DOMAINS)
        try:
            DomainLease(candidate).__enter__().__exit__()
        except RuntimeError:
            continue
        return candidate
    raise RuntimeError('every test domain 1..19 is leased')


# A call whose answer is the same when sent twice is sent again after this long without an
# answer (Peer.call's resend_after_s: a server can drop its first answer to a new client).
RESEND_S = 2.0


class Peer:
    """An rclpy node in the test process, on the test's domain."""

    def __init__(self, domain_id):
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('test_peer', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.subscriptions = {}
        self._clients = {}

    def collect(self, msg_type, topic, qos=LOSSLESS):
        """Subscribe and return the list the messages are appended to."""
        received = []
        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic,
                                                                  received.append, qos)
        self._collected = getattr(self, '_collected', []) + [received]
        return received

    def drain(self, quiet_s=0.5, timeout_s=10.0):
        """
        Spin until no collected message has arrived for ``quiet_s`` (``timeout_s`` at most).

        A writer that ends its stream waits until our reader has acknowledged every message,
        which is when the middleware holds them, not when they have been taken: thousands
        may still wait for their callbacks, one per ``spin_once``.
        """
        def count():
            return sum(len(received) for received in getattr(self, '_collected', []))
        deadline = time.monotonic() + timeout_s
        last, quiet_since = count(), time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - quiet_since < quiet_s:
            self.executor.spin_once(timeout_sec=0.01)
            if count() != last:
                last, quiet_since = count(), time.monotonic()

    def wait_matched(self, topic, publishers=1, timeout_s=30.0):
        """Spin until our subscription to ``topic`` has matched that many publishers."""
        subscription = self.subscriptions[topic]
        return self.wait_until(lambda: subscription.get_publisher_count() >= publishers,
                               timeout_s)

    def spin_for(self, seconds):
        """Process callbacks for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_until(self, predicate, timeout_s=30.0):
        """Spin until ``predicate()`` holds; return whether it did."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def call(self, srv_type, name, request, timeout_s=10.0, resend_after_s=None):
        """
        Call a service and return its response (None on timeout).

        ``resend_after_s``, for a request that may be sent twice (a refusal, a query): send it
        again after that long without an answer, until ``timeout_s``. A server that has not yet
        matched a new client's response reader drops its answer, as rmw_fastrtps logs it
        ("failed to send response (timeout): client will not receive response",
        rmw_response.cpp:153 of the Jazzy wheel): on a loaded host the first call of a client
        made just after the server appeared can get no answer at all.
        """
        # One client per service: each new client's first call is the one at risk.
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        client = self._clients[key]
        if not client.wait_for_service(timeout_sec=timeout_s):
            return None
        deadline = time.monotonic() + timeout_s
        while True:
            future = client.call_async(request)
            wait_s = max(0.0, deadline - time.monotonic())
            self.executor.spin_until_future_complete(
                future, timeout_sec=min(wait_s, resend_after_s or wait_s))
            if future.done() or time.monotonic() >= deadline or resend_after_s is None:
                return future.result()
            client.remove_pending_request(future)

    def close(self):
        """Destroy the node and shut its context down."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        self.context.destroy()


class Graph:
    """Processes started by one test, on its own domain; stopped (only these) at the end."""

    def __init__(self, domain_id, log_dir):
        self.domain_id = domain_id
        self.env = graph_environment(domain_id)
        self.log_dir = log_dir
        self.processes = []

    def start(self, name, params_files=(), **params):
        """Start node ``name`` as ``ros2 run`` would; return its Process."""
        process = Process(NodeSpec(name, tuple(params_files), params), self.env, self.log_dir)
        self.processes.append(process)
        return process

    def stop(self):
        """Stop every process this test started."""
        for process in reversed(self.processes):
            process.stop()


class _FirstFreeLease:
    """A DomainLease on ``domain_id`` or, if another suite holds it, the next free test id."""

    def __init__(self, domain_id):
        self.domain_id, self._held = domain_id, None

    def __enter__(self):
        """Lease the first free id of 1..19, starting at ``domain_id``."""
        for offset in range(19):
            candidate = (self.domain_id - 1 + offset) % 19 + 1
            try:
                self._held = DomainLease(candidate).__enter__()
            except RuntimeError:
                continue
            self.domain_id = candidate
            return self
        raise RuntimeError('every test domain 1..19 is leased')

    def __exit__(self, *exc):
        """Release the lease."""
        self._held.__exit__(*exc)


def lease(domain_id):
    """Return a lease of ``domain_id``, or of the next free test domain if it is taken."""
    return _FirstFreeLease(domain_id)


def running(pid):
    """Return whether process ``pid`` runs (a zombie no init has reaped yet does not)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as handle:
            return handle.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


# A loop that sleeps 1 ms and prints every gap of more than 5 ms between two wake-ups, in wall
# time. On this project's CI machine (a virtual machine) such gaps come from the host stopping
# every process at once for 30-100 ms a few times a second (docs/hardware.md).
_PROBE = """
import time
last = time.time()
while True:
    time.sleep(0.001)
    now = time.time()
    if now - last > 0.005:
        print(last, now, flush=True)
    last = now
"""


class PauseProbe:
    """A separate process that records when this machine stood still (gaps in a 1 ms sleep loop).

    A deadline asserted in wall time across several processes cannot hold through a stop of the
    whole machine; the probe measures those stops, so a test can assert the deadline on the time
    the machine actually ran. Load that keeps the probe off a core counts as a stop too, which can
    only excuse what it also did to the processes under test.
    """

    def __init__(self):
        self._popen = subprocess.Popen([sys.executable, '-u', '-c', _PROBE],
                                       stdout=subprocess.PIPE, text=True)
        self.gaps = []
        time.sleep(0.2)  # let the interpreter start before the window it is to watch

    def stop(self):
        """Stop the probe; return and keep its gaps, [(start, end)] in wall time."""
        self._popen.kill()
        out, _ = self._popen.communicate()
        self.gaps = [tuple(float(v) for v in line.split()) for line in out.splitlines()]
        return self.gaps

    def stopped_s(self, start, end):
        """Return how long the machine stood still within [start, end] (beyond the 1 ms sleep)."""
        total = 0.0
        for gap_start, gap_end in self.gaps:
            overlap = min(end, gap_end) - max(start, gap_start)
            total += max(0.0, overlap - 0.001)
        return total
