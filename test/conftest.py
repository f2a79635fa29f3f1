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
