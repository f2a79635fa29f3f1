"""The robustness study: seeded, batched, with its report."""

import io
import json

from furuta_ros.analysis.robustness import CONTROLLERS, draw_conditions, run_robustness
from furuta_ros.core.controllers import CONTROLLER_TYPES
import numpy as np
import pytest

pytestmark = pytest.mark.unit

# One controller of each batched kind (the dual ANN family, a baseline, LQR), to keep it short.
SOME = ('sign', 'sicard', 'lqr')


def test_the_study_covers_every_controller():
    assert CONTROLLERS == CONTROLLER_TYPES


@pytest.mark.simulation
def test_the_study_is_seeded_and_writes_its_report(tmp_path):
    first = run_robustness(str(tmp_path / 'a'), runs=12, duration_s=2.0, figures=False,
                           stream=io.StringIO(), controllers=SOME)
    again = run_robustness(str(tmp_path / 'b'), runs=12, duration_s=2.0, figures=False,
                           stream=io.StringIO(), controllers=SOME)
    for name in first:  # the same draws give the same study (the times aside)
        first[name].pop('seconds')
        again[name].pop('seconds')
    assert first == again
    saved = json.loads((tmp_path / 'a' / 'results.json').read_text())
    assert set(saved['controllers']) == set(SOME)
    assert 0.0 <= saved['controllers']['lqr']['success_rate_without_torque_limit'] <= 1.0
    report = (tmp_path / 'a' / 'report.md').read_text()
    assert '| sicard | 12 |' in report and 'pulse 0.25-0.4' in report
    assert 'without the pulse' in report


def test_the_draws_cover_the_ranges_the_study_names():
    conditions = draw_conditions(2000, seed=0)
    assert set(np.unique(conditions.delays)) == {0, 1, 2, 3}
    assert 3.0 <= conditions.pulse_start_s.min() and conditions.pulse_start_s.max() <= 7.0
    assert 0.25 <= conditions.pulse_torque_nm.min() and conditions.pulse_torque_nm.max() <= 0.75


def identification_json(path, plant, relative_std=0.01):
    """Write an identification.json as furuta-ros identify does: estimates, std, correlation."""
    from furuta_ros.core.refine import PARAMETERS
    f = plant.friction
    values = list(plant.k) + [f.viscous_nms_per_rad[0], f.coulomb_dynamic_nm[0],
                              f.viscous_nms_per_rad[1], f.coulomb_dynamic_nm[1],
                              f.coulomb_static_nm[0], f.coulomb_static_nm[1]]
    correlation = np.eye(len(PARAMETERS))
    correlation[1, 4] = correlation[4, 1] = 0.9  # b and e move together
    rows = {n: {'value': v, 'std': relative_std * v} for n, v in zip(PARAMETERS, values)}
    path.write_text(json.dumps({
        'parameters': rows,
        'correlation': {'names': list(PARAMETERS), 'matrix': correlation.tolist()},
        'fit': {'stiction_velocity_radps': list(f.stiction_velocity_radps)}}))
    return str(path)


@pytest.mark.simulation
def test_plants_are_drawn_from_an_identifications_confidence_region(tmp_path):
    from furuta_ros.analysis.robustness import region_plants
    from furuta_ros.core.plant import PlantParams
    plant = PlantParams.load('plant_uniform_rods.yaml', 'friction_adams.yaml')
    region = identification_json(tmp_path / 'identification.json', plant)
    drawn = region_plants(region, 2000, 0, plant)
    k = np.array([p.k for p in drawn])
    assert np.mean(k, axis=0) == pytest.approx(plant.k, rel=2e-3)
    assert np.std(k, axis=0) / np.array(plant.k) == pytest.approx(0.01, rel=0.1)
    assert np.corrcoef(k[:, 1], k[:, 4])[0, 1] == pytest.approx(0.9, abs=0.03)
    dynamic = np.array([p.friction.coulomb_dynamic_nm[0] for p in drawn])
    assert np.mean(dynamic) == pytest.approx(plant.friction.coulomb_dynamic_nm[0], rel=2e-3)
    summary = run_robustness(str(tmp_path / 'out'), runs=16, duration_s=2.0, figures=False,
                             stream=io.StringIO(), controllers=('lqr',), region=region,
                             plant_files=('plant_uniform_rods.yaml', 'friction_adams.yaml'))
    assert summary['lqr']['success_rate'] == 1.0
    saved = json.loads((tmp_path / 'out' / 'results.json').read_text())
    assert saved['region'] == region and saved['plant_files'][0] == 'plant_uniform_rods.yaml'
    broken = tmp_path / 'broken.json'
    broken.write_text('{"parameters": {}}')
    with pytest.raises(ValueError, match='not an identification.json'):
        region_plants(str(broken), 10, 0, plant)


@pytest.mark.unit
def test_a_region_fitted_through_the_motor_draws_its_plant_parameters(tmp_path):
    """identification.json of a hardware bag: the motor's two constants come after the rest."""
    from furuta_ros.analysis.robustness import region_plants
    from furuta_ros.core.plant import PlantParams
    from furuta_ros.core.refine import MOTOR_PARAMETERS, PARAMETERS
    plant = PlantParams.load('plant_uniform_rods.yaml', 'friction_adams.yaml')
    path = tmp_path / 'identification.json'
    identification_json(path, plant)
    results = json.loads(path.read_text())
    matrix = np.eye(len(MOTOR_PARAMETERS))
    matrix[:len(PARAMETERS), :len(PARAMETERS)] = results['correlation']['matrix']
    matrix[4, 11] = matrix[11, 4] = 0.5  # e and the motor gain: left out of the draw
    results['correlation'] = {'names': list(MOTOR_PARAMETERS), 'matrix': matrix.tolist()}
    results['parameters'].update({'motor_gain': {'value': 0.18, 'std': 0.001},
                                  'back_emf_damping': {'value': 0.27, 'std': 0.001}})
    path.write_text(json.dumps(results))
    drawn = region_plants(str(path), 500, 0, plant)
    k = np.array([p.k for p in drawn])
    assert np.mean(k, axis=0) == pytest.approx(plant.k, rel=3e-3)
    assert np.corrcoef(k[:, 1], k[:, 4])[0, 1] == pytest.approx(0.9, abs=0.05)
