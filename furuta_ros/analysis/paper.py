"""
``experiment paper``: the matrix run offline (and, if asked, through the graph), then written.

``run_paper(out_dir)`` runs every RunSpec of furuta_ros.analysis.spec for every reading of
Table 1 (furuta_ros.analysis.runs), computes the evidence (furuta_ros.analysis.evidence) and
writes ``results.json``, the figures (furuta_ros.analysis.figures) and ``report.md``
(furuta_ros.analysis.report).
"""

import json
import os
import sys
import time

from .evidence import paper_evidence
from .report import write_report
from .runs import execute, graph_runs, RecordingLost
from .spec import paper_matrix
from ..core.plant import READINGS

__all__ = ['RecordingLost', 'run_paper']


def run_paper(out_dir, readings=READINGS, figures=True, stream=sys.stdout, graph_modes=()):
    """
    Run the experiment matrix; write report.md, results.json and figures into ``out_dir``.

    :param graph_modes: also run Tables 2 and 3 of the first reading through the ROS 2 graph
        in these modes (``lockstep``, ``realtime``) and compare with the offline runs.
    :return: the list of result rows.
    """
    os.makedirs(out_dir, exist_ok=True)
    specs = paper_matrix(readings)
    rows, kept = [], {}
    started = time.perf_counter()
    for index, spec in enumerate(specs, 1):
        tic = time.perf_counter()
        row, result = execute(spec)
        rows.append(row)
        if spec.reading == readings[0]:
            kept[spec] = result
        outcome = f'fell at {row["fall_time_s"]:.3f} s' if row['fell'] else (
            f'rms {row["rms_e1_deg"]:.3f} deg')
        stream.write(f'[{index:3d}/{len(specs)}] {spec.label():<55} {outcome:<20} '
                     f'{time.perf_counter() - tic:5.2f} s\n')
        stream.flush()
    if graph_modes:
        rows += graph_runs(readings[0], graph_modes, out_dir, stream, offline=kept)
    with open(os.path.join(out_dir, 'results.json'), 'w', encoding='utf-8') as handle:
        json.dump(rows, handle, indent=1, allow_nan=False)
    figure_files = []
    if figures:
        from .figures import paper_figures  # matplotlib: on use
        figure_files = paper_figures(kept, out_dir)
    write_report(rows, paper_evidence(rows, readings), readings, figure_files,
                 os.path.join(out_dir, 'report.md'))
    stream.write(f'{len(rows)} runs in {time.perf_counter() - started:.1f} s; wrote '
                 f'{out_dir}/report.md, results.json and {len(figure_files)} figures\n')
    lossy = [row['bag'] for row in rows if row['table'].startswith('graph_')
             and (row['lost'] or not row['published'])]
    if lossy:
        raise RecordingLost(f'{len(lossy)} graph run(s) recorded other than what the nodes '
                            f'published: {", ".join(lossy)} (report.md, "recorded")')
    return rows
