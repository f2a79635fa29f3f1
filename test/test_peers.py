"""SolePublisher on the graph as rmw reports it, endpoints named late included (no DDS)."""

from types import SimpleNamespace

from furuta_ros.nodes.peers import PeerConflict, SolePublisher, UNNAMED
import pytest

pytestmark = pytest.mark.unit


class Graph:
    """What get_publishers_info_by_topic returns for a node named /plant_simulator."""

    def __init__(self, *names):
        self.names = names

    def get_publishers_info_by_topic(self, _topic):
        return [SimpleNamespace(node_namespace=name.rsplit('/', 1)[0] or '/',
                                node_name=name.rsplit('/', 1)[1]) for name in self.names]

    def get_namespace(self):
        return '/'

    def get_name(self):
        return 'plant_simulator'

    def get_logger(self):
        return SimpleNamespace(error=lambda _line: None, info=lambda _line: None)


def test_our_own_writer_listed_before_our_node_is_known_is_ours():
    """Just after start rmw may list our writer unnamed: that is not a second plant."""
    SolePublisher(Graph(UNNAMED), '/joint_states').refuse_if_taken('plants')
    SolePublisher(Graph('/plant_simulator'), '/joint_states').refuse_if_taken('plants')


def test_a_second_writer_is_refused_named_or_not():
    for graph in (Graph('/plant_simulator', UNNAMED), Graph(UNNAMED, UNNAMED),
                  Graph('/plant_simulator', '/rogue'), Graph(UNNAMED, '/rogue')):
        with pytest.raises(PeerConflict, match='already publish'):
            SolePublisher(graph, '/joint_states').refuse_if_taken('plants', settle_s=0.05)


class Changing(Graph):
    """A graph whose writers change after ``after`` lookups (discovery catching up)."""

    def __init__(self, before, after_names, after=3):
        super().__init__(*before)
        self.later, self.after, self.lookups = after_names, after, 0

    def get_publishers_info_by_topic(self, topic):
        self.lookups += 1
        if self.lookups > self.after:
            self.names = self.later
        return super().get_publishers_info_by_topic(topic)


def test_an_unnamed_writer_that_leaves_is_no_second_plant():
    """The writer of a participant that is going away: listed unnamed, then gone."""
    graph = Changing(('/plant_simulator', UNNAMED), ('/plant_simulator',))
    SolePublisher(graph, '/joint_states').refuse_if_taken('plants')
    assert graph.lookups > 3


def test_an_unnamed_writer_that_gets_its_name_is_refused_by_it():
    graph = Changing(('/plant_simulator', UNNAMED), ('/plant_simulator', '/plant_simulator'))
    with pytest.raises(PeerConflict, match='/plant_simulator already publish'):
        SolePublisher(graph, '/joint_states').refuse_if_taken('plants')


def test_a_check_reports_an_unnamed_writer_that_stays_unnamed():
    sole = SolePublisher(Changing(('/plant_simulator', UNNAMED), ('/plant_simulator',), 1),
                         '/joint_states')
    assert sole.check() == [] and sole.check() == []  # gone before the next check
    lasting = SolePublisher(Graph('/plant_simulator', UNNAMED), '/joint_states')
    assert lasting.check() == [] and lasting.check() == [UNNAMED]
