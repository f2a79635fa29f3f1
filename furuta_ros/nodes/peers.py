"""
Sole publishers: a node that must be alone on a topic watches the graph for a second writer.

The plant (and the driver) must be the only publisher of /joint_states, the controller the
only publisher of the command: two plants feed one controller two pendulums' states, two
controllers fight over one arm. A message does not say who sent it (rclpy 7.1's MessageInfo
holds timestamps and sequence numbers, not the publisher's gid), so the graph is where a second
writer shows: ``get_publishers_info_by_topic`` lists every writer with its node's name, a
duplicate of this node's own name included.

Discovery takes time: a plant that starts while another runs can begin before the graph shows
it the other's writer (1.6 s under load, once). So the newcomer is also found while both run: each
plant and controller puts its instance and its age (periods run, commands published) on
/diagnostics, and the one that finds a second publisher and an older namesake there yields
(``Seniority``), within a diagnostics period of the other's discovery.
"""

import os
import socket
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .qos import keep_last
from ..core.contract import DIAGNOSTICS_TOPIC

# This process, as its /diagnostics say it: a namesake's entries carry another.
INSTANCE = f'{socket.gethostname()}:{os.getpid()}'


class PeerConflict(RuntimeError):
    """Another node already publishes on a topic this node must be alone on."""


# How rmw names the node of an endpoint whose node is not known yet (rmw_dds_common's graph
# cache: _NODE_NAMESPACE_UNKNOWN_ and _NODE_NAME_UNKNOWN_).
UNNAMED = '_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_'


UNNAMED_SETTLE_S = 1.0  # how long an unnamed writer at start has to be named or gone


class SolePublisher:
    """
    Watch that ``node`` is the only publisher of ``topic``, or one of ``allowed + 1``.

    ``own`` is how many writers ``node`` itself has on the topic; ``allowed`` others may
    publish there (a controller watching its one plant).

    ``check()`` returns the others' names and logs an error when they change (a second
    publisher appears, or goes); ``status()`` is the /diagnostics entry.
    """

    def __init__(self, node, topic, own=1, allowed=0):
        self.node, self.topic, self.own, self.allowed = node, topic, own, allowed
        self.others = []
        self._unnamed_before = 0  # unnamed writers at the last check()

    def _other_publishers(self):
        infos = self.node.get_publishers_info_by_topic(self.topic)
        names = sorted(f'{info.node_namespace.rstrip("/")}/{info.node_name}' for info in infos)
        me = f'{self.node.get_namespace().rstrip("/")}/{self.node.get_name()}'
        for _ in range(self.own):  # this node's own writers; a namesake's remain listed
            if me in names:
                names.remove(me)
            elif UNNAMED in names:
                # The graph lists a writer before the node it belongs to is known, our own
                # included just after start: an unnamed one stands for ours. Another plant
                # gets its name a moment later, and check() reports it then.
                names.remove(UNNAMED)
        return names

    def check(self):
        """
        Return the other publishers' node names, logging when the set changes.

        An unnamed writer counts once it is still unnamed at the next check: one that is being
        discovered gets its name meanwhile, one whose participant is going away is gone (a
        plant started on a domain another run has just left saw the old writer for a
        moment); one that stays unnamed is no ROS node's (a bare DDS writer) and is reported.
        """
        others = self._other_publishers()
        unnamed = others.count(UNNAMED)
        lasting = min(unnamed, self._unnamed_before)
        self._unnamed_before = unnamed
        others = [name for name in others if name != UNNAMED] + [UNNAMED] * lasting
        if len(others) <= self.allowed:
            others = []
        if others != self.others:
            if others:
                self.node.get_logger().error(f'{self._describe(others)} on {self.topic} '
                                             f'({", ".join(others)})')
            else:
                self.node.get_logger().info(f'one publisher on {self.topic} again')
            self.others = others
        return others

    def _describe(self, others):
        if self.own:
            return f'{len(others)} other publisher(s), where this node must be the only one,'
        return f'{len(others)} publishers, where there must be one,'

    def refuse_if_taken(self, what, settle_s=UNNAMED_SETTLE_S):
        """
        Raise PeerConflict if another node already publishes on the topic.

        When the others are too many only with unnamed writers counted, the graph is looked
        at again for up to ``settle_s``: an arriving writer gets its node's name, one whose
        participant is leaving goes (a plant started on a domain another run had just left
        saw the old writer unnamed for a moment). One still unnamed then is refused.
        """
        others = self._other_publishers()
        deadline = time.monotonic() + settle_s
        while (len(others) > self.allowed and UNNAMED in others
               and time.monotonic() < deadline):
            time.sleep(0.02)  # rmw's discovery thread updates the graph meanwhile
            others = self._other_publishers()
        if len(others) > self.allowed:
            raise PeerConflict(f'{", ".join(others)} already publish(es) on {self.topic}: '
                               f'refusing to run two {what} against one')

    def status(self, name):
        """Return a DiagnosticStatus: ERROR while others publish on the topic."""
        status = DiagnosticStatus(name=name, hardware_id=self.topic)
        if self.others:
            status.level = DiagnosticStatus.ERROR
            status.message = f'{self._describe(self.others)} on {self.topic}'
        else:
            status.level = DiagnosticStatus.OK
            status.message = f'sole publisher on {self.topic}'
        status.values = [KeyValue(key='other_publishers', value=','.join(self.others))]
        return status


class Seniority:
    """
    The age of the other instances of this node, from their /diagnostics entries.

    ``status_names`` are the entries to read (``plant_simulator: loop``); ``age_key`` their
    value that grows while the node runs. An entry of ``seniors`` (the hardware driver's) is
    older than any age: a simulator never displaces a device. Only instances heard from in the
    last ``fresh_s`` count: one that has stopped is no rival.
    """

    def __init__(self, node, status_names, age_key, seniors=(), fresh_s=5.0):
        self.status_names, self.age_key, self.seniors = set(status_names), age_key, set(seniors)
        self.fresh_s = fresh_s
        self.ages = {}  # instance -> (latest age, monotonic time it was heard)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                 keep_last(50))

    def _on_diagnostics(self, array):
        for status in array.status:
            if status.name not in self.status_names | self.seniors:
                continue
            values = {item.key: item.value for item in status.values}
            instance = values.get('instance', status.name)
            if instance == INSTANCE:
                continue
            try:
                age = float(values.get(self.age_key, 'inf'))
            except ValueError:
                continue
            self.ages[instance] = (float('inf') if status.name in self.seniors else age,
                                   time.monotonic())

    def younger_than_another(self, own_age):
        """Return True if another instance, heard from lately, is older than ``own_age``."""
        recent = time.monotonic() - self.fresh_s
        return any(age > own_age for age, heard in self.ages.values() if heard >= recent)
