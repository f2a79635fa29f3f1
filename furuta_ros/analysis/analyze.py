"""
``furuta-ros analyze``: bags into the metrics of the paper, CSV, figures and a report.

Each bag's /joint_states (furuta_ros.analysis.bags) through the core's metrics, beside the
same run simulated offline where the bag's metadata names it (furuta_ros.analysis.runs) and
the paper's number (furuta_ros.analysis.spec).
"""

import json
import os

import numpy as np

from .bags import find_bags, load_bag, run_metrics, write_csv
from .runs import execute
from .spec import DISTURBED, NOMINAL, PAPER, RunSpec
from .text import fmt


def offline_counterpart(run):
    """Simulate the bag's run offline when its metadata names it; None otherwise."""
    scenario = {'nominal': NOMINAL, 'disturbed': DISTURBED}.get(run.custom.get('scenario'))
    controller, reading = run.custom.get('controller'), run.custom.get('reading')
    if scenario is None or not controller or not reading:
        return None
    table = 'table2' if scenario is NOMINAL else 'table3'
    row, result = execute(RunSpec(table, scenario, reading, controller))
    return row, result


def analyze(path, out_dir, figures=True, skip_damaged=False):
    """
    Analyse every bag at ``path``; write report.md, results.json, CSV and figures.

    A bag with a damaged chunk is refused (BagError) unless ``skip_damaged``; then what was
    skipped is in each row (``skipped``) and in the report.
    """
    os.makedirs(out_dir, exist_ok=True)
    rows, sections, summary = [], [], []
    for bag in find_bags(path):
        run = load_bag(bag, skip_damaged)
        name = os.path.basename(os.path.normpath(bag))
        fell, fall_time, metrics = run_metrics(run)
        offline = offline_counterpart(run)
        table = 'table2' if run.custom.get('scenario') == 'nominal' else 'table3'
        row = {'table': f'bag_{run.custom.get("mode", "unknown")}', 'of_table': table,
               'scenario': run.custom.get('scenario'), 'reading': run.custom.get('reading'),
               'controller': run.custom.get('controller'), 'hidden_neurons': None,
               'init': None, **metrics, 'fell': fell, 'fall_time_s': fall_time,
               'bag': bag, 'messages': run.counts, 'skipped': run.skipped}
        deviation = None
        if offline is not None:
            _, result = offline
            n = min(len(result.t), len(run.t))
            deviation = float(np.max(np.abs(run.state[:n, :2] - result.state[:n, :2])))
        row['max_deviation_from_offline_rad'] = deviation
        rows.append(row)
        write_csv(run, os.path.join(out_dir, f'{name}.csv'))
        if figures:
            _figure(run, offline[1] if offline else None, os.path.join(out_dir, f'{name}.png'))
        paper = PAPER.get((table, run.custom.get('controller')), {})
        summary.append(_summary_line(name, row, offline[0] if offline else None, paper))
        sections.append(_section(name, run, row, offline[0] if offline else None, paper,
                                 figures))
    with open(os.path.join(out_dir, 'results.json'), 'w', encoding='utf-8') as handle:
        json.dump(rows, handle, indent=1, allow_nan=False, default=str)
    with open(os.path.join(out_dir, 'report.md'), 'w', encoding='utf-8') as handle:
        handle.write('# Bag analysis\n\nEach bag: metrics from its /joint_states (the metric '
                     'code of the core), the same run simulated offline where the bag names it, '
                     'and the number of the paper.\n\n' + '\n'.join(SUMMARY_HEAD + summary)
                     + '\n\n' + '\n'.join(sections))
    return rows


SUMMARY_METRICS = ('rms_e1_deg', 'settling_time_s', 'max_e1_5_10_deg')
SUMMARY_HEAD = [
    '| bag | scenario | controller | mode | outcome | '
    + ' | '.join(f'{metric}: bag / offline / paper' for metric in SUMMARY_METRICS) + ' |',
    '|---|---|---|---|---|' + '---|' * len(SUMMARY_METRICS)]


def _summary_line(name, row, offline_row, paper):
    """Return one bag's line of the side-by-side table: bag, offline and paper figures."""
    outcome = f'fell at {row["fall_time_s"]:.3f} s' if row['fell'] else 'balanced'
    cells = [' / '.join(fmt(source.get(metric)) if source else '-'
                        for source in (row, offline_row, paper))
             for metric in SUMMARY_METRICS]
    mode = row['table'].replace('bag_', '', 1)
    return (f'| {name} | {row["scenario"] or "-"} | {row["controller"] or "-"} | {mode} | '
            f'{outcome} | ' + ' | '.join(cells) + ' |')


def _section(name, run, row, offline_row, paper, figures):
    lines = [f'## {name}: {run.label()}', '',
             f'{len(run.t)} states over {run.t[-1]:.3f} s; messages: '
             + ', '.join(f'{t} {c}' for t, c in sorted(run.counts.items())), '']
    if run.skipped.get('chunks'):
        lines.append(f'**Damaged:** {run.skipped["chunks"]} chunk(s) failed their CRC and were '
                     f'skipped, with {run.skipped["messages"]} message(s).\n')
    if row['fell']:
        lines.append(f'The pendulum fell at {row["fall_time_s"]:.3f} s.\n')
    lines += ['| metric | bag | offline | paper |', '|---|---|---|---|']
    for metric in ('max_e1_5_10_deg', 'max_e1_2_10_deg', 'rms_e1_deg', 'settling_time_s',
                   'tv_u', 'int_u2', 'peak_u_nm', 'final_q0_deg'):
        offline = offline_row.get(metric) if offline_row else None
        lines.append(f'| {metric} | {fmt(row.get(metric))} | {fmt(offline)} | '
                     f'{fmt(paper.get(metric))} |')
    if row['max_deviation_from_offline_rad'] is not None:
        lines.append(f'\nLargest |q(bag) - q(offline)|: '
                     f'{fmt(row["max_deviation_from_offline_rad"])} rad.')
    if figures:
        lines.append(f'\n![{name}]({name}.png)')
    return '\n'.join(lines) + '\n'


def _figure(run, offline, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    axes[0].plot(run.t, np.degrees(run.state[:, 1]), label='bag', linewidth=1.0)
    axes[1].plot(run.t, run.u, label='bag', linewidth=1.0)
    if offline is not None:
        axes[0].plot(offline.t, np.degrees(offline.q1), '--', label='offline', linewidth=1.0)
        axes[1].plot(offline.t, offline.u, '--', label='offline', linewidth=1.0)
    for ax, label in zip(axes, ('q1 (deg)', 'u (N m)')):
        ax.set_xlabel('t (s)')
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(run.label(), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
