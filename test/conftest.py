"""Shared fixtures (plant readings, the test's own domain, graph and peer) and the test tiers."""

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


TIERS = ('unit', 'simulation', 'graph', 'realtime', 'package')
# make test's two phases: ``shared``, the tests that may run beside another (pytest-xdist,
# one worker per core), then ``alone``, one at a time: the realtime tier and the tests
# marked ``alone`` (a realtime loop or a wall-clock bound in another tier).
PHASES = ('shared', 'alone')


def pytest_addoption(parser):
    """``--tier NAME`` (repeatable), ``--phase shared|alone``: run only those tests."""
    parser.addoption('--tier', action='append', choices=TIERS, default=[],
                     help='run only the tests of this tier (repeatable; default: all)')
    parser.addoption('--phase', choices=PHASES, default=None,
                     help='run only the tests that may share the CPU (shared) or the '
                          'others (alone); default: all')


def tier_of(item):
    """Return the test's tier: its closest tier marker (its own, else its module's)."""
    return next((mark.name for mark in item.iter_markers() if mark.name in TIERS), None)


def phase_of(item):
    """Return 'alone' for a realtime test or one marked alone, else 'shared'."""
    alone = tier_of(item) == 'realtime' or item.get_closest_marker('alone') is not None
    return 'alone' if alone else 'shared'


def pytest_collection_modifyitems(config, items):
    """Refuse a test without a tier; deselect the tiers and the phase not asked for."""
    untiered = [item.nodeid for item in items if tier_of(item) is None]
    if untiered:
        raise pytest.UsageError(f'{len(untiered)} test(s) without a tier marker '
                                f'({", ".join(TIERS)}): ' + ', '.join(untiered[:5]))
    tiers, phase = config.getoption('tier'), config.getoption('phase')
    kept = [item for item in items if (not tiers or tier_of(item) in tiers)
            and (phase is None or phase_of(item) == phase)]
    if len(kept) < len(items):
        config.hook.pytest_deselected(items=[item for item in items if item not in kept])
        items[:] = kept
