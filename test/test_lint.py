"""The ament linters of a ROS 2 Jazzy package (what `colcon test` runs): flake8 and pep257."""

import os
import subprocess
import sys

from ament_pep257.main import main as pep257_main
import pytest

pytestmark = pytest.mark.package

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = [os.path.join(ROOT, p) for p in ('furuta_ros', 'test', 'bench', 'launch', 'setup.py')]
AMENT_FLAKE8 = os.path.join(os.path.dirname(sys.executable), 'ament_flake8')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # ament_flake8 runs in its own process, as colcon test runs it: flake8 forks a pool of
    # checkers, and a fork of this process, which other tests leave with DDS threads (rclpy
    # nodes in-process), can deadlock on a lock one of those threads held.
    result = subprocess.run([AMENT_FLAKE8, *PATHS], cwd=ROOT, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = pep257_main(argv=PATHS[:1] + PATHS[2:])
    assert rc == 0, 'Found code style errors / warnings'
