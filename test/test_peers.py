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


def test_our_own_writer_listed_before_our_node_is_known_is_ours():
    """Just after start rmw may list our writer unnamed: that is not a second plant."""
    SolePublisher(Graph(UNNAMED), '/joint_states').refuse_if_taken('plants')
    SolePublisher(Graph('/plant_simulator'), '/joint_states').refuse_if_taken('plants')


def test_a_second_writer_is_refused_named_or_not():
    for graph in (Graph('/plant_simulator', UNNAMED), Graph(UNNAMED, UNNAMED),
                  Graph('/plant_simulator', '/rogue'), Graph(UNNAMED, '/rogue')):
        with pytest.raises(PeerConflict, match='already publish'):
            SolePublisher(graph, '/joint_states').refuse_if_taken('plants')
