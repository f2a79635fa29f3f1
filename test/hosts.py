"""
Hosts emulated by Linux network namespaces on one bridge, for the across-host tests.

Each host is a network namespace with its own loopback and one interface, ``eth0``, joined
by a veth pair to a bridge that lives in a namespace of its own (the switch): the hosts see
one another and nothing else, so DDS discovery (multicast, unicast peers, a discovery server)
and data stay between them. Unplugging a host's cable is ``link(host, up=False)``: its veth
end on the switch goes down.

Everything is created by ``Hosts.__enter__`` under names unique to this process, and removed
by ``__exit__`` even when the test fails: the processes started in the hosts first (SIGINT,
then SIGKILL), then any process still inside them, then the namespaces, whose deletion takes
their interfaces along. A test process killed before its ``__exit__`` (SIGKILL, a CI
timeout) leaves its namespaces: the next ``Hosts.__enter__`` removes those whose process
(the pid in their name) no longer runs. Creating a namespace needs root (CAP_SYS_ADMIN); without it
``HostsUnavailable`` says why, and the tests skip with that reason.
"""

import importlib.util
import itertools
import os
import re
import signal
import subprocess
import time

_COUNTER = itertools.count()
SUBNET = '10.231.7'  # a private /24 that exists only inside the test's own namespaces
MULTICAST = '224.0.0.0/4'


class HostsUnavailable(RuntimeError):
    """Network namespaces cannot be created here."""


def _ip(*args, check=True):
    return subprocess.run(('ip',) + args, capture_output=True, text=True, check=check,
                          timeout=20)


class Hosts:
    """``with Hosts('a', 'b', 'c') as hosts``: hosts a, b, c on one switch, removed after."""

    def __init__(self, *names):
        self.names = names
        tag = f'fr{os.getpid()}x{next(_COUNTER) % 100}'  # 12 characters at most
        self._switch = f'{tag}sw'
        self._namespaces = {name: f'{tag}{name}' for name in names}
        # Interface names hold 15 characters at most: the cables are numbered.
        self._cables = {name: f'{tag}c{index}' for index, name in enumerate(names)}
        self.addresses = {name: f'{SUBNET}.{index + 1}' for index, name in enumerate(names)}
        self._created = []
        self._processes = []

    def __enter__(self):
        """Create the switch and the hosts; raise HostsUnavailable where that is refused."""
        try:
            sweep_orphans()
            self._namespace(self._switch)
            _ip('-n', self._switch, 'link', 'add', 'br0', 'type', 'bridge')
            _ip('-n', self._switch, 'link', 'set', 'br0', 'up')
            for name in self.names:
                self._plug(name)
        except (OSError, subprocess.SubprocessError) as error:
            self._remove()
            detail = getattr(error, 'stderr', '') or error
            raise HostsUnavailable(f'cannot create network namespaces: {detail}') from None
        return self

    def __exit__(self, *_):
        """Stop what ran in the hosts and remove every namespace created."""
        self._remove()

    def _namespace(self, namespace):
        _ip('netns', 'add', namespace)
        self._created.append(namespace)

    def _plug(self, name):
        namespace, cable = self._namespaces[name], self._cables[name]
        self._namespace(namespace)
        _ip('link', 'add', cable, 'type', 'veth', 'peer', 'name', f'{cable}p')
        _ip('link', 'set', cable, 'netns', namespace)
        _ip('link', 'set', f'{cable}p', 'netns', self._switch)
        _ip('-n', namespace, 'link', 'set', cable, 'name', 'eth0')
        _ip('-n', self._switch, 'link', 'set', f'{cable}p', 'master', 'br0')
        _ip('-n', self._switch, 'link', 'set', f'{cable}p', 'up')
        _ip('-n', namespace, 'addr', 'add', f'{self.addresses[name]}/24', 'dev', 'eth0')
        _ip('-n', namespace, 'link', 'set', 'eth0', 'up')
        _ip('-n', namespace, 'link', 'set', 'lo', 'up')
        # DDS discovery multicasts to 239.255.0.1: without a route the host has none to use.
        _ip('-n', namespace, 'route', 'add', MULTICAST, 'dev', 'eth0')

    def command(self, name, argv):
        """Return ``argv`` as run on host ``name``."""
        return ['ip', 'netns', 'exec', self._namespaces[name]] + list(argv)

    def popen(self, name, argv, **kwargs) -> subprocess.Popen:
        """Start ``argv`` on host ``name`` in a session of its own; it is stopped on exit."""
        process = subprocess.Popen(self.command(name, argv), start_new_session=True, **kwargs)
        self._processes.append(process)
        return process

    def link(self, name, up):
        """Plug (``up``) or unplug host ``name``'s cable at the switch."""
        _ip('-n', self._switch, 'link', 'set', f'{self._cables[name]}p', 'up' if up else 'down')

    def interfaces_down(self, name):
        """Take every interface of host ``name`` down, its loopback included: no IP at all."""
        for interface in ('eth0', 'lo'):
            _ip('-n', self._namespaces[name], 'link', 'set', interface, 'down')

    def _remove(self):
        for process in self._processes:
            _stop(process)
        for namespace in reversed(self._created):
            _delete(namespace)
        self._created.clear()


def clock_offset(env, offset_s):
    """
    Return ``env`` for a process whose system clock reads ``offset_s`` off the host's.

    libfaketime (requirements-test.txt) preloaded: CLOCK_REALTIME, the clock of the stamps
    (rcutils' system time, Python's time.time), reads ``offset_s`` seconds off; the monotonic
    clocks stay true (DONT_FAKE_MONOTONIC), as on a computer whose wall clock alone is set
    wrong. Every process started with it on a host is that host's clock.
    """
    spec = importlib.util.find_spec('libfaketime')
    if spec is None:
        raise RuntimeError('libfaketime is not installed (requirements-test.txt)')
    library = os.path.join(spec.submodule_search_locations[0], 'vendor', 'libfaketime', 'src',
                           'libfaketime.so.1')
    preload = ':'.join(filter(None, (library, env.get('LD_PRELOAD'))))
    return {**env, 'LD_PRELOAD': preload, 'FAKETIME': f'{offset_s:+.6f}',
            'DONT_FAKE_MONOTONIC': '1'}


_OURS = re.compile(r'fr(\d+)x\d+')


def sweep_orphans():
    """Remove the namespaces (and what runs in them) of test processes that have ended."""
    listed = _ip('netns', 'list', check=False).stdout.splitlines()
    for namespace in (line.split(' ', 1)[0] for line in listed):
        match = _OURS.match(namespace)
        if match and not os.path.exists(f'/proc/{match.group(1)}'):
            _delete(namespace)


def _delete(namespace):
    for pid in _ip('netns', 'pids', namespace, check=False).stdout.split():
        try:
            os.kill(int(pid), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass
    _ip('netns', 'del', namespace, check=False)


def _stop(process, timeout_s=5.0):
    if process.poll() is not None:
        return
    try:
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    except ProcessLookupError:
        pass
    deadline = time.monotonic() + 1.0
    while process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
