"""The package as a ROS 2 install sees it: colcon build, ros2 run layout, ament index, launch."""

import os
import shutil
import subprocess
import sys

import pytest

from .ros2_tools import require

# One xdist worker for the module: its module-scoped fixture is built once.
pytestmark = [pytest.mark.package, pytest.mark.xdist_group('package_layout')]

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXECUTABLES = ('plant_simulator', 'controller', 'disturbance_injector', 'recorder', 'replayer',
               'hardware_driver', 'fake_device', 'arm_reference', 'container', 'furuta-ros')


def _colcon():
    found = shutil.which('colcon') or os.path.join(os.path.dirname(sys.executable), 'colcon')
    return found if os.path.exists(found) else None


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    colcon = _colcon()
    assert colcon, 'colcon is a test dependency (requirements-test.txt)'
    work = tmp_path_factory.mktemp('colcon')
    source = work / 'src' / 'furuta_ros'
    ignore = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', 'out',
                                    '__pycache__', '*.egg-info')
    shutil.copytree(ROOT, source, ignore=ignore)
    out = subprocess.run([colcon, 'build', '--base-paths', str(work / 'src'), '--build-base',
                          str(work / 'build'), '--install-base', str(work / 'install')],
                         cwd=work, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    return work / 'install' / 'furuta_ros'


def test_colcon_installs_what_ros2_run_and_ros2_launch_need(install):
    for name in EXECUTABLES:
        assert os.access(install / 'lib' / 'furuta_ros' / name, os.X_OK), name
    assert (install / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'furuta_ros').is_file()
    share = install / 'share' / 'furuta_ros'
    assert (share / 'package.xml').is_file()
    assert (share / 'launch' / 'sim.launch.py').is_file()
    assert (share / 'launch' / 'hardware.launch.py').is_file()
    for name in ('controller.yaml', 'plant_pendulum_length.yaml', 'scenario_nominal.yaml'):
        assert (share / 'config' / name).is_file()
    site = next((install / 'lib').glob('python3*/site-packages'))
    assert (site / 'furuta_ros' / 'py.typed').is_file()  # PEP 561: the hints are the API's


def _installed_env(install):
    site = next((install / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install), PYTHONPATH=str(site),
               ROS_DOMAIN_ID='7', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return env


def test_ament_index_finds_the_package_and_its_config(install):
    code = ('from ament_index_python.packages import get_package_share_directory as g;'
            'from furuta_ros.core.params import config_dir;'
            'import furuta_ros; print(g("furuta_ros")); print(config_dir());'
            'print(furuta_ros.__file__)')
    out = subprocess.run([sys.executable, '-c', code], env=_installed_env(install),
                         capture_output=True, text=True, timeout=60, cwd='/')
    assert out.returncode == 0, out.stderr
    share, config, module = out.stdout.split()
    assert share == str(install / 'share' / 'furuta_ros')
    assert config == str(install / 'share' / 'furuta_ros' / 'config')
    assert module.startswith(str(install))


def test_installed_executable_runs_from_lib(install):
    """The installed controller starts and validates its parameters (exit 2, clear error)."""
    exe = install / 'lib' / 'furuta_ros' / 'controller'
    out = subprocess.run([str(exe), '--ros-args', '-p', 'controller_type:=pid'],
                         env=_installed_env(install), capture_output=True, text=True,
                         timeout=60, cwd='/')
    assert out.returncode == 2 and 'pid' in out.stdout + out.stderr


def test_rosdep_resolves_every_key_of_package_xml():
    """Real rosdep, offline, against a copy of ros/rosdistro (../shared/tools/rosdep-check)."""
    check = os.path.join(ROOT, '..', 'shared', 'tools', 'rosdep-check', 'run')
    if not os.path.isfile(check):
        require('../shared/tools/rosdep-check is not beside the project')
    env = dict(os.environ, PATH=os.path.dirname(sys.executable) + os.pathsep
               + os.environ.get('PATH', ''))
    out = subprocess.run(['bash', check, ROOT], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'Cannot locate rosdep definition' not in out.stdout + out.stderr
    assert 'pip3 install -U mcap-ros2-support' in out.stdout  # the key that brings mcap
