"""Shared fixtures: the plant readings and a short helper to run a closed loop."""

import math

from furuta_ros.core.plant import plant_reading_file, PlantParams, READINGS
import pytest

Q1_30 = (0.0, math.radians(30.0), 0.0, 0.0)


@pytest.fixture(params=READINGS)
def any_plant(request):
    """Each reading of Table 1 in turn."""
    return PlantParams.load(plant_reading_file(request.param))


@pytest.fixture
def plant():
    """Return the default reading."""
    return PlantParams.load()


@pytest.fixture
def domain():
    """Lease a test domain of its own for one test (graph_helpers.lease)."""
    from .graph_helpers import lease, next_domain
    with lease(next_domain()) as held:
        yield held.domain_id


@pytest.fixture
def graph(domain, tmp_path):
    """Start node processes on the test's domain; stop only them at its end."""
    from .graph_helpers import Graph
    started = Graph(domain, str(tmp_path))
    yield started
    started.stop()


@pytest.fixture
def peer(domain):
    """Return an in-test rclpy node on the test's domain."""
    from .graph_helpers import Peer
    node = Peer(domain)
    yield node
    node.close()
