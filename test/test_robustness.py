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
