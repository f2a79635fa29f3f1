"""`furuta-ros experiment paper` end to end, as a user runs it: files, schema, honesty rules."""

import json
import os
import subprocess
import sys

import pytest

# One xdist worker for the module: its module-scoped fixture is built once.
pytestmark = [pytest.mark.package, pytest.mark.xdist_group('experiments')]

ROW_KEYS = {'table', 'scenario', 'reading', 'controller', 'hidden_neurons', 'init',
            'max_e1_5_10_deg', 'max_e1_2_10_deg', 'rms_e1_deg', 'settling_time_s', 'tv_u',
            'int_u2', 'peak_u_nm', 'final_q0_deg'}
METRICS = ROW_KEYS - {'table', 'scenario', 'reading', 'controller', 'hidden_neurons', 'init'}


def furuta_ros(*args, **kwargs):
    return subprocess.run([sys.executable, '-m', 'furuta_ros.cli', *args], capture_output=True,
                          text=True, timeout=600, **kwargs)


def test_help_lists_the_subcommands():
    out = furuta_ros('--help')
    assert out.returncode == 0 and 'experiment' in out.stdout
    out = furuta_ros('experiment', '--help')
    assert out.returncode == 0 and '--out' in out.stdout


def test_unknown_reading_is_a_clear_error(tmp_path):
    out = furuta_ros('experiment', 'paper', '--readings', 'steel_rods', '--out', str(tmp_path))
    assert out.returncode != 0 and 'steel_rods' in out.stderr


@pytest.fixture(scope='module')
def paper_run(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp('paper')
    run = furuta_ros('experiment', 'paper', '--readings', 'pendulum_length', 'uniform_rods',
                     '--out', str(out_dir))
    assert run.returncode == 0, run.stderr
    return out_dir, run.stdout


def test_progress_is_shown_per_run(paper_run):
    _, stdout = paper_run
    assert '[  1/44]' in stdout and '[ 44/44]' in stdout and 'report.md' in stdout


def test_results_follow_the_row_schema_and_fallen_runs_have_no_numbers(paper_run):
    out_dir, _ = paper_run
    with open(os.path.join(out_dir, 'results.json'), encoding='utf-8') as handle:
        rows = json.load(handle)
    assert len(rows) == 44
    for row in rows:
        assert ROW_KEYS <= set(row)
        if row['fell']:
            assert all(row[m] is None for m in METRICS)
            assert row['fall_time_s'] > 0.0
        else:
            assert all(row[m] is not None for m in METRICS - {'settling_time_s'})
    tables = {row['table'] for row in rows}
    assert tables == {'table2', 'table3', 'table4', 'neurons'}
    # The facts the report explains: under uniform_rods Moreno falls from 30 deg.
    fell = {(r['reading'], r['controller']) for r in rows if r['table'] == 'table2' and r['fell']}
    assert ('uniform_rods', 'moreno') in fell
    assert not {c for reading, c in fell if reading == 'pendulum_length'}


def test_report_puts_the_paper_beside_ours_and_explains_differences(paper_run):
    out_dir, _ = paper_run
    with open(os.path.join(out_dir, 'report.md'), encoding='utf-8') as handle:
        report = handle.read()
    for heading in ('## Table 2', '## Table 3', '## Table 4', '## Section 4.5',
                    '## Why our numbers differ'):
        assert heading in report
    assert '7.538e-09' in report  # the paper's Table 2 value, beside ours
    assert 'fell at' in report
    for figure in ('fig04_pendulum_angle.png', 'fig06_pendulum_disturbance.png',
                   'fig10_neurons_angle.png', 'fig13_friction_nominal.png'):
        path = os.path.join(out_dir, figure)
        with open(path, 'rb') as handle:
            assert handle.read(8) == b'\x89PNG\r\n\x1a\n'
        assert f'({figure})' in report
