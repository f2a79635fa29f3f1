"""Parameter files: the ROS 2 layout, overrides, and clear errors; config consistent with code."""

import math
import os
import subprocess
import sys

from furuta_ros.core.controllers import CONTROLLER_TYPES, PARAMETER_PREFIX, PARAMETER_SPECS
from furuta_ros.core.controllers import SWINGUP_SPECS
from furuta_ros.core.params import config_dir, load_parameters, ParameterError
from furuta_ros.core.plant import plant_reading_file, PlantParams, READINGS
import pytest

pytestmark = pytest.mark.unit


def test_wildcard_and_node_sections_merge_with_later_files_winning(tmp_path):
    first = tmp_path / 'a.yaml'
    first.write_text('/**:\n  ros__parameters:\n    x: 1\n    g: {y: 2}\n'
                     'other:\n  ros__parameters:\n    z: 9\n')
    second = tmp_path / 'b.yaml'
    second.write_text('node:\n  ros__parameters:\n    x: 3\n')
    assert load_parameters([str(first), str(second)], 'node') == {'x': 3, 'g.y': 2}


def test_malformed_parameter_files_give_clear_errors(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('node:\n  x: 1\n')
    with pytest.raises(ParameterError, match='ros__parameters'):
        load_parameters([str(bad)], 'node')
    bad.write_text('- 1\n- 2\n')
    with pytest.raises(ParameterError, match='mapping'):
        load_parameters([str(bad)], 'node')
    with pytest.raises(FileNotFoundError, match='nope'):
        load_parameters(['nope.yaml'], 'node')


@pytest.mark.parametrize('reading', READINGS)
def test_readings_match_their_stated_formulas(reading):
    p = PlantParams.load(plant_reading_file(reading))
    assert p.reading == reading
    assert p.arm_inertia_kgm2 == pytest.approx(p.arm_mass_kg * p.arm_length_m ** 2 / 3)
    m1 = p.pendulum_mass_kg
    expected_j1 = {'point_mass': 0.0, 'uniform_rods': m1 * (2 * 0.25) ** 2 / 12,
                   'pendulum_length': m1 * 0.25 ** 2 / 12}[reading]
    assert p.pendulum_inertia_kgm2 == pytest.approx(expected_j1)
    assert (m1, p.arm_length_m) == (0.225, 0.55)


def test_controller_file_matches_the_parameter_specs():
    params = load_parameters(['controller.yaml'], 'controller')
    assert params['controller_type'] in CONTROLLER_TYPES
    for controller_type, specs in PARAMETER_SPECS.items():
        prefix = PARAMETER_PREFIX[controller_type]
        for spec in specs:
            value = params[f'{prefix}.{spec.name}']
            default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
            assert value == default, f'{prefix}.{spec.name}'
    for spec in SWINGUP_SPECS:
        assert params[f'swingup.{spec.name}'] == spec.default, spec.name
    assert params['mode'] == 'balance'  # the paper's behaviour unless asked otherwise
    assert math.isfinite(params['max_torque_nm'])


def test_config_dir_is_found_and_can_be_overridden(monkeypatch, tmp_path):
    assert os.path.isfile(os.path.join(config_dir(), 'controller.yaml'))
    monkeypatch.setenv('FURUTA_ROS_CONFIG_DIR', str(tmp_path))
    assert config_dir() == str(tmp_path)


def test_core_never_imports_rclpy():
    """The layering rule: the numerical core runs without ROS."""
    code = ('import sys, furuta_ros.core.plant, furuta_ros.core.controllers, '
            'furuta_ros.core.simulate, furuta_ros.core.metrics, furuta_ros.analysis.paper;'
            'print(sorted(m for m in sys.modules '
            'if m.split(".")[0] in ("rclpy", "rosidl_runtime_py")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == '[]'
