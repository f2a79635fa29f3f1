"""
Many graph runs through nodes started once: component containers, loaded run after run.

``GraphSession`` leases a domain and starts one container process per node (nodes/container.py:
``plant_simulator_container``, ``controller_container``...), each as ``ros2 run furuta_ros
container`` would. A run loads its nodes into them through composition's ``load_node`` service,
with the parameters the run's processes would read from their files (compose.NodeSpec), the
plant last, as tools/graph.py starts them; the plant's end of the run unloads it, and the
others are then unloaded. Every node of a run is built anew, so a run starts from the state a
fresh process starts from, and its results equal those of fresh processes (test_session.py,
lockstep to 1e-9). Before the next run the session waits until the graph shows none of the
last run's endpoints, so no message of one run reaches the next.

What a run no longer pays: the processes' start (an interpreter importing rclpy and numpy,
about a second each on the 2-vCPU machine, several at once) and the discovery of new DDS
participants. What it still pays: endpoint discovery and the plant's wait for its readers.
"""

import os
import re
import time

from rclpy.parameter import Parameter

from .compose import PLANTS
from .graph import _Collector, _wait_for_peers, DomainLease, executable, graph_environment
from .graph import DISCOVERY_RANGE, GraphResult, Process
from ..core.contract import CLOCK_TOPIC, COMMAND_TOPIC, DISTURBANCE_TOPIC, STATE_TOPIC
from ..nodes.container import PACKAGE, PLUGIN_OF

__all__ = ['GraphSession', 'SessionError', 'sessions_available']

CONTRACT_TOPICS = (STATE_TOPIC, COMMAND_TOPIC, DISTURBANCE_TOPIC, CLOCK_TOPIC)
_UNLOADED = re.compile(r'\]: unloaded /?(\S+) \(uid (\d+)\): exit (-?\d+)')
LOAD_TIMEOUT_S = 30.0  # a load builds a node: parameters, endpoints (a loaded machine: seconds)
QUERY_RESEND_S = 1.0  # a query (list_nodes) without an answer this long is sent again


class SessionError(RuntimeError):
    """A container that cannot be reached or has died: the session cannot go on."""


def sessions_available():
    """
    Return None if sessions can run here, else why not (one line).

    Their services are composition_interfaces', which comes with a ROS 2 install (and with
    ../shared/ros2tools, which make demo and make test install) but not from PyPI.
    """
    try:
        import composition_interfaces.srv  # noqa: F401
    except ImportError:
        return ('composition_interfaces is not installed (a ROS 2 install or the ros2tools '
                'bundle has it; PyPI does not)')
    return None


class _Container:
    """One container process and the clients of its composition services."""

    def __init__(self, role, executor_kind, env, log_dir, collector):
        from composition_interfaces.srv import ListNodes, LoadNode, UnloadNode
        self.role, self.name = role, f'{role}_container'
        command = executable('container') + [
            '--ros-args', '-r', f'__node:={self.name}', '-p', f'executor:={executor_kind}']
        self.process = Process(None, env, log_dir, command=command, log_name=self.name)
        node = collector.node
        prefix = f'/{self.name}/_container/'
        self.load = node.create_client(LoadNode, prefix + 'load_node')
        self.unload = node.create_client(UnloadNode, prefix + 'unload_node')
        self.list = node.create_client(ListNodes, prefix + 'list_nodes')
        self.types = (LoadNode, UnloadNode, ListNodes)

    def log_offset(self):
        """Return the size of the log so far (where this run's lines begin)."""
        self.process._log.flush()
        return os.path.getsize(self.process.log_path)

    def log_since(self, offset):
        """Return what the container printed since ``offset``."""
        self.process._log.flush()
        with open(self.process.log_path, 'rb') as handle:
            handle.seek(offset)
            return handle.read().decode('utf-8', errors='replace')


class GraphSession:
    """
    Containers on a leased domain, and ``run(nodes)`` through them, one run after another.

    Use as a context manager; leaving it stops the containers (SIGINT, then SIGKILL).
    """

    def __init__(self, domain_id=None, log_dir=None):
        self._lease = DomainLease(domain_id)
        self.log_dir = log_dir
        self.collector = None
        self.containers = {}
        self.env = None
        self.runs = 0

    def __enter__(self):
        """Lease the domain; start the supervisor node (containers start on first use)."""
        import tempfile
        self._lease.__enter__()
        try:
            self.log_dir = self.log_dir or tempfile.mkdtemp(prefix='furuta_session_')
            os.makedirs(self.log_dir, exist_ok=True)
            self.env = graph_environment(self._lease.domain_id)
            os.environ[DISCOVERY_RANGE] = 'LOCALHOST'  # for the in-process collector
            self.collector = _Collector(self._lease.domain_id, subscribe=False)
        except BaseException:  # noqa: B902 - the lease goes back whatever stopped the start
            self._lease.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *_):
        """Stop every container, close the supervisor, release the domain."""
        try:
            for container in self.containers.values():
                container.process.stop()
            if self.collector is not None:
                self.collector.close()
        finally:
            self._lease.__exit__(None, None, None)

    @property
    def domain_id(self):
        """Return the session's ROS domain id."""
        return self._lease.domain_id

    # -- containers -----------------------------------------------------------------------
    def _container(self, role, executor_kind='events'):
        if role not in self.containers:
            container = _Container(role, executor_kind, self.env, self.log_dir, self.collector)
            self.containers[role] = container
            self._wait_for_service(container, container.load, LOAD_TIMEOUT_S)
            self._confirm_matched(container)
        return self.containers[role]

    def _confirm_matched(self, container):
        """
        Return once the container has matched the response readers of our three clients.

        A server answers a client whose response reader it has not matched yet into the void
        (rmw_fastrtps: "client will not receive response", rmw_response.cpp:153), and a load
        cannot be sent twice (two nodes). A query can: list_nodes, sent until answered. Our
        participant announces its readers through one reliable SEDP subscriptions writer
        (Fast DDS EDPSimple.cpp, c_EntityId_SEDPSubWriter), in the order they were made: a
        container that has matched the list client's reader, made last, has matched the load
        and unload clients' too.
        """
        self._call(container, container.list, container.types[2].Request(),
                   resend_after_s=QUERY_RESEND_S)

    def _wait_for_service(self, container, client, timeout_s):
        self._wait_until(container, client.service_is_ready, f'no {client.srv_name}',
                         timeout_s, lambda: self.collector.spin_for(0.05))

    def _wait_until(self, container, ready, missing, timeout_s, spin):
        """Spin until ``ready()``; SessionError once the container exits or time is up."""
        if not self._spun_until(container, ready, timeout_s, spin):
            raise SessionError(f'{container.name}: {missing} within {timeout_s:g} s')

    def _spun_until(self, container, ready, timeout_s, spin):
        """Spin until ``ready()`` (True) or for ``timeout_s`` (False), the container alive."""
        deadline = time.monotonic() + timeout_s
        while not ready():
            self._check_alive(container)
            if time.monotonic() > deadline:
                return False
            spin()
        return True

    def _check_alive(self, container):
        code = container.process.poll()
        if code is not None:
            raise SessionError(f'{container.name} exited with {code}: '
                               f'{_last_words(container.log_since(0))}')

    def _call(self, container, client, request, timeout_s=LOAD_TIMEOUT_S, resend_after_s=None):
        """Call and return the answer; ``resend_after_s``: send again after that long."""
        self._wait_for_service(container, client, timeout_s)
        deadline = time.monotonic() + timeout_s
        while True:
            future = client.call_async(request)
            left_s = deadline - time.monotonic()
            if resend_after_s is None or left_s <= resend_after_s:
                self._wait_until(container, future.done, f'no answer from {client.srv_name}',
                                 max(left_s, 0.0), self._spin_briefly)
                return future.result()
            if self._spun_until(container, future.done, resend_after_s, self._spin_briefly):
                return future.result()
            client.remove_pending_request(future)

    def _spin_briefly(self):
        self.collector.executor.spin_once(timeout_sec=0.01)

    def _load(self, spec, container):
        request = container.types[0].Request()
        request.package_name, request.plugin_name = PACKAGE, PLUGIN_OF[spec.name]
        request.parameters = [Parameter(name, value=_parameter_value(value)).to_parameter_msg()
                              for name, value in sorted(spec.parameters().items())]
        request.remap_rules = [f'{source}:={target}' for source, target in spec.remaps]
        response = self._call(container, container.load, request)
        if not response.success:
            return container, None, response.error_message
        return container, response.unique_id, None

    def _listed(self, container):
        response = self._call(container, container.list, container.types[2].Request(),
                              resend_after_s=QUERY_RESEND_S)
        return set(response.unique_ids)

    def _unload(self, container, uid):
        request = container.types[1].Request()
        request.unique_id = uid
        self._call(container, container.unload, request)

    # -- a run ----------------------------------------------------------------------------
    def run(self, nodes, timeout_s=300.0, log_dir=None, collect=True, together=()):
        """
        Run ``nodes`` (NodeSpecs, one per node name) once; return a GraphResult.

        As tools/graph.py ``run_graph``: the plant is loaded last, once the others are on the
        graph; the run ends when the plant's run has (or ``timeout_s`` has passed), then the
        others are unloaded, the recorder last (``_unload_all``).
        ``logs`` hold what each node's container printed during this run (also written to
        ``log_dir/<node>.log``); ``exit_codes`` are the nodes' (2: it refused to load).

        :param together: names of nodes loaded into one container (``together``), whose
            executor then serves them all on one thread: a lockstep chain with no process
            hand-off (each node's own container otherwise).
        """
        collector = self.collector
        specs = sorted(nodes, key=lambda spec: spec.name in PLANTS)  # the plant last
        hosts = {spec.name: self._container(*_placement(spec, together)) for spec in specs}
        offsets = {name: container.log_offset() for name, container in hosts.items()}
        loaded, codes, refusals, interrupted = {}, {}, {}, False
        if collect:
            collector.start_collecting()
        try:
            for spec in specs:
                if spec.name in PLANTS:
                    _wait_for_peers(collector, {name: hosts[name].process
                                                for name in loaded}, 30.0, settle_s=0.2)
                container, uid, error = self._load(spec, hosts[spec.name])
                if error is not None:
                    refusals[spec.name] = error
                    codes[spec.name] = 2
                    break
                loaded[spec.name] = (container, uid)
            else:
                interrupted = self._wait_for_end(loaded, timeout_s)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            self._unload_all(loaded)
            collector.stop_collecting()
            self._wait_for_quiet(5.0)
        shared = [name for name in hosts if name in together]
        logs = {name: _lines_of(container.log_since(offsets[name]), name, len(shared) > 1
                                and name in shared) for name, container in hosts.items()}
        for name, error in refusals.items():
            logs[name] += f'[ERROR] cannot load {name}: {error}\n'
        for name in loaded:
            codes[name] = _exit_code(logs[name], name)
        if log_dir is not None:
            os.makedirs(log_dir, exist_ok=True)
            for name, text in logs.items():
                with open(os.path.join(log_dir, f'{name}.log'), 'w', encoding='utf-8') as out:
                    out.write(text)
        self.runs += 1
        states = collector.states.array()
        return GraphResult(
            stamps_ns=collector.stamps.array()[:, 0], state=states[:, :4],
            effort=states[:, 4:], commands=collector.commands.array()[:, 0],
            exit_codes=codes, logs=logs, interrupted=interrupted,
            states_seen=collector.states.seen, commands_seen=collector.commands.seen,
            late_fall_ns=collector.late_fall_ns)

    def _wait_for_end(self, loaded, timeout_s):
        """Spin until the plant is unloaded, a node ended by failure, or the timeout."""
        plant = next((name for name in PLANTS if name in loaded), None)
        others = [name for name in loaded if name not in PLANTS and name != 'recorder']
        deadline = time.monotonic() + timeout_s
        # The graph says when a node has gone (unloaded): a look at this process's own graph
        # cache, where asking the containers would cost the plant's loop a service call.
        # A node counts as gone once it has been seen and is no longer; once a second the
        # plant's container is asked too (a plant that ended before it was ever seen).
        seen, next_ask = set(), time.monotonic() + 1.0
        while plant is not None and time.monotonic() < deadline:
            self.collector.spin_for(0.1)
            if not self.collector.context.ok():
                return True
            for container in self.containers.values():
                self._check_alive(container)
            names = set(self.collector.node.get_node_names())
            seen |= names & {plant, *others}
            if seen - names:
                break  # the run ended, or a node ended early (refused, failed)
            if time.monotonic() > next_ask:
                container, uid = loaded[plant]
                if uid not in self._listed(container):
                    break
                next_ask = time.monotonic() + 1.0
        self.collector.spin_for(0.1)  # the last states in flight
        return False

    def _unload_all(self, loaded, timeout_s=10.0):
        """
        Unload the nodes in the order their streams end: the plant, the others, the recorder.

        Each node waits, as it closes, until its readers have acknowledged what it published
        (the plant at the end of its run, the controller and the injector in ``close``): the
        recorder, unloaded last, drains its readers and closes the bag with all of it.
        """
        def rank(name):
            return 0 if name in PLANTS else 2 if name == 'recorder' else 1

        for level in (0, 1, 2):
            batch = [(container, uid) for name, (container, uid) in loaded.items()
                     if rank(name) == level]
            for container, uid in batch:
                if uid in self._listed(container):
                    self._unload(container, uid)
            deadline = time.monotonic() + timeout_s
            while any(uid in self._listed(container) for container, uid in batch):
                if time.monotonic() > deadline:
                    raise SessionError(f'nodes still loaded {timeout_s:g} s after they were '
                                       'unloaded')
                self.collector.spin_for(0.02)

    def _wait_for_quiet(self, timeout_s):
        """Wait until the graph shows no endpoint on the contract's topics (the last run's)."""
        node = self.collector.node
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not any(node.count_publishers(topic) or node.count_subscribers(topic)
                       for topic in CONTRACT_TOPICS):
                return
            self.collector.spin_for(0.02)
        raise SessionError(f"the last run's endpoints are still on the graph after "
                           f'{timeout_s:g} s')


def _placement(spec, together):
    """Return (container role, executor kind) of node ``spec``."""
    if spec.name in together:
        return 'together', 'events'
    kind = spec.parameters().get('executor', 'single' if spec.name == 'recorder' else 'events')
    return spec.name, kind


def _last_words(log):
    """
    Return the last line of a container's ``log``; for a traceback, also the package's frame.

    A traceback's last line names the error, not the place: its innermost frame in this
    package's code does (the frames below it are rclpy's).
    """
    lines = log.strip().splitlines()
    if not lines:
        return '(no output)'
    starts = [k for k, line in enumerate(lines) if line.startswith('Traceback')]
    frames = [line.strip() for line in lines[starts[-1]:] if line.lstrip().startswith('File "')
              and f'{os.sep}{PACKAGE}{os.sep}' in line] if starts else []
    return f'{lines[-1]} (in {frames[-1]})' if frames else lines[-1]


def _lines_of(log, name, shared):
    """Return the lines of a container's log that are node ``name``'s (all when not shared)."""
    if not shared:
        return log
    marks = (f'[{name}]', f' /{name} (uid ')
    return ''.join(line for line in log.splitlines(keepends=True)
                   if any(mark in line for mark in marks))


def _parameter_value(value):
    """Return ``value`` as a parameter takes it (a tuple as a list)."""
    return list(value) if isinstance(value, tuple) else value


def _exit_code(log, name):
    """Return the exit code the container logged when it unloaded node ``name``."""
    codes = [int(match.group(3)) for match in _UNLOADED.finditer(log)
             if match.group(1).rsplit('/', 1)[-1] == name]
    return codes[-1] if codes else -1
