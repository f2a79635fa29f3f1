"""
The paper's experiments (Tables 2-4, section 4.5) run offline, compared with the paper.

``run_paper(out_dir)`` runs every experiment for every reading of Table 1 and writes
``report.md``, ``results.json`` and the figures. Nothing here is tuned to the paper's numbers:
the runs use the parameter files in ``config/`` and the scenario choices documented below.
"""

from dataclasses import dataclass, replace
import json
import os
import shutil
import sys
import time
from typing import Optional

import numpy as np

from ..core.controllers import load_controller
from ..core.metrics import empty_metrics, paper_metrics
from ..core.plant import linearize_upright, plant_reading_file, PlantParams, READINGS
from ..core.simulate import Pulse, Scenario, simulate

FRICTION_FILE = 'friction_adams.yaml'
PAPER_CONTROLLERS = ('sicard', 'moreno', 'dual_ann')
EXTRA_CONTROLLERS = ('sign', 'shl', 'lqr')
NEURON_COUNTS = (3, 7, 11)
INITS = ('zero', 'random')
RANDOM_SEED = 1

# The paper does not say when its 0.5 N*m, 0.1 s pulse starts. 5 s: every controller that
# balances has settled by then (Table 2's settling times are below 1.3 s but Sicard's), and the
# 5-10 s window of Table 2 then measures the rejection, as the paper's Fig. 6 suggests.
DISTURBANCE = Pulse(start_s=5.0, duration_s=0.1, torque_nm=0.5, joint='pendulum_joint')
NOMINAL = Scenario(name='nominal')
DISTURBED = Scenario(name='disturbed', disturbances=(DISTURBANCE,))

# The paper's numbers (Tables 2-4), for the side-by-side comparison.
PAPER = {
    ('table2', 'sicard'): {'max_e1_5_10_deg': 3.9842, 'max_e1_2_10_deg': 10.7567,
                           'rms_e1_deg': 6.1463, 'settling_time_s': 11.019},
    ('table2', 'moreno'): {'max_e1_5_10_deg': 3.1010e-5, 'max_e1_2_10_deg': 0.0186,
                           'rms_e1_deg': 5.0352, 'settling_time_s': 1.214},
    ('table2', 'dual_ann'): {'max_e1_5_10_deg': 7.5377e-9, 'max_e1_2_10_deg': 0.0013,
                             'rms_e1_deg': 1.9126, 'settling_time_s': 0.485},
    ('table3', 'sicard'): {'rms_e1_deg': 10.3346},
    ('table3', 'moreno'): {'rms_e1_deg': 8.5528},
    ('table3', 'dual_ann'): {'rms_e1_deg': 3.8937},
    ('table4', 'friction'): {'max_e1_5_10_deg': 0.037, 'max_e1_2_10_deg': 0.2191,
                             'rms_e1_deg': 2.6178, 'settling_time_s': 0.38},
    ('table4', 'frictionless'): {'max_e1_5_10_deg': 7.5377e-9, 'max_e1_2_10_deg': 0.0013,
                                 'rms_e1_deg': 1.9126, 'settling_time_s': 0.485},
}


@dataclass(frozen=True)
class RunSpec:
    """One run of the experiment matrix."""

    table: str
    scenario: Scenario
    reading: str
    controller: str
    hidden_neurons: Optional[int] = None
    init: str = 'zero'
    friction: bool = False

    def label(self):
        """Return a one-line description for progress output."""
        extra = f' H={self.hidden_neurons} {self.init}' if self.hidden_neurons else ''
        wet = ' +friction' if self.friction else ''
        return f'{self.table} {self.scenario.name} {self.reading}{wet} {self.controller}{extra}'


def paper_matrix(readings=READINGS):
    """Return the RunSpecs of ``experiment paper`` for ``readings``."""
    specs = []
    for reading in readings:
        for controller in PAPER_CONTROLLERS + EXTRA_CONTROLLERS:
            specs.append(RunSpec('table2', NOMINAL, reading, controller))
        for controller in PAPER_CONTROLLERS + EXTRA_CONTROLLERS:
            specs.append(RunSpec('table3', DISTURBED, reading, controller))
        for scenario in (NOMINAL, DISTURBED):
            for friction in (False, True):
                specs.append(RunSpec('table4', scenario, reading, 'dual_ann', friction=friction))
        for init in INITS:
            for hidden in NEURON_COUNTS:
                specs.append(RunSpec('neurons', NOMINAL, reading, 'dual_ann', hidden, init))
    return specs


def plant_files(reading, friction=False):
    """Return the parameter files of a reading, with the ADAMS friction if asked."""
    return (plant_reading_file(reading),) + ((FRICTION_FILE,) if friction else ())


def load_plant(reading, friction=False):
    """Return the PlantParams of a reading, with the ADAMS friction if asked."""
    return PlantParams.load(*plant_files(reading, friction))


def execute(spec):
    """Run one RunSpec; return (row, SimResult)."""
    scenario = replace(spec.scenario, plant_files=plant_files(spec.reading, spec.friction))
    plant = scenario.plant()
    overrides = {}
    if spec.hidden_neurons:
        overrides['hidden_neurons'] = spec.hidden_neurons
    if spec.init != 'zero':
        overrides.update(init=spec.init, init_seed=RANDOM_SEED)
    controller = load_controller(spec.controller, spec.scenario.dt_s, plant, **overrides)
    result = simulate(plant, controller, scenario)
    metrics = empty_metrics() if result.fell else paper_metrics(
        result.t, result.q0, result.q1, result.u)
    hidden = getattr(getattr(controller, 'shl', None), 'n_hidden', None)
    hidden = hidden or getattr(getattr(controller, 'nn', None), 'n_hidden', None)
    row = {
        'table': spec.table, 'scenario': spec.scenario.name, 'reading': spec.reading,
        'controller': spec.controller, 'hidden_neurons': hidden,
        'init': spec.init if hidden else None, 'friction': spec.friction,
        **metrics, 'fell': result.fell, 'fall_time_s': result.fall_time_s,
    }
    return row, result


def linear_eigenvalues(plant, controller_type):
    """
    Return the closed-loop eigenvalues of the upright linearisation under the linear part.

    The linear part is the controller as it starts: its networks at their zero initial weights
    output nothing, so its first torque is linear in the state except for the sign terms (zero
    at the origin), which are switched off here. The gain is the central difference of that
    first output, so this uses the controllers' own code rather than a copy of their maths.
    """
    a_mat, b_mat = linearize_upright(plant)
    overrides = {'moreno': {'delta': 0.0}}.get(controller_type, {})
    base_type = 'dual_ann' if controller_type in ('sign', 'shl') else controller_type
    gain = np.zeros(4)
    h = 1e-6
    for i in range(4):
        x = np.zeros(4)
        x[i] = h
        plus = load_controller(base_type, 1e-3, plant, **overrides).step(0.0, *x)
        minus = load_controller(base_type, 1e-3, plant, **overrides).step(0.0, *(-x))
        gain[i] = (plus - minus) / (2.0 * h)
    return np.linalg.eigvals(a_mat + b_mat @ gain[None, :])


def decay_rate(t, q1, t_start=2.0, t_end=10.0):
    """Return the exponential decay rate (1/s) of |q1| fitted on its running maxima."""
    mask = (t > t_start) & (t < t_end)
    envelope = np.maximum.accumulate(np.abs(q1[mask])[::-1])[::-1]
    envelope = np.maximum(envelope, 1e-300)
    slope = np.polyfit(t[mask], np.log(envelope), 1)[0]
    return float(-slope)


GRAPH_SCENARIOS = (('table2', 'nominal'), ('table3', 'disturbed'))


class RecordingLost(RuntimeError):
    """A graph run's bag holds other than what its nodes published (the report is written)."""


def graph_runs(reading, modes, out_dir, stream, controllers=PAPER_CONTROLLERS + EXTRA_CONTROLLERS):
    """
    Run Tables 2 and 3 of ``reading`` through the ROS 2 graph (one process per node).

    :param modes: ``lockstep`` and/or ``realtime``.
    :return: rows (``table`` = graph_<mode>, the offline schema plus the graph's own fields).
    """
    from ..tools.run import lost_messages, published_counts, run_scenario
    from .bags import load_bag, run_metrics
    rows = []
    jobs = [(mode, table, scenario, controller) for mode in modes
            for table, scenario in GRAPH_SCENARIOS for controller in controllers]
    for index, (mode, table, scenario, controller) in enumerate(jobs, 1):
        tic = time.perf_counter()
        log_dir = os.path.join(out_dir, 'graph_logs', f'{mode}_{scenario}_{controller}')
        bag = os.path.join(out_dir, 'bags', f'{mode}_{scenario}_{controller}')
        shutil.rmtree(bag, ignore_errors=True)  # a previous demo's bag in this output dir
        run = run_scenario(scenario, controller, mode, reading=reading, log_dir=log_dir,
                           record=bag)
        # The table's numbers come from the bag, through the same analysis `furuta-ros
        # analyze` runs; the supervisor's own collection cross-checks the count.
        recorded = load_bag(bag)
        fell, fall_time, metrics = run_metrics(recorded)
        row = {'table': f'graph_{mode}', 'of_table': table, 'scenario': scenario,
               'reading': reading, 'controller': controller, 'hidden_neurons': None,
               'init': None, 'friction': False, **metrics, 'fell': fell,
               'fall_time_s': fall_time, 'bag': bag, 'bag_messages': recorded.counts,
               'published': published_counts(run.graph.logs),
               'states': run.states, 'commands': run.commands,
               'missing_periods': run.missing_periods,
               'exit_codes': {k: int(v) for k, v in run.exit_codes.items()},
               'max_deviation_from_offline_rad': _deviation(run, table, controller, reading),
               'served_fraction': run.plant_summary.get('served_fraction'),
               'latency_p50_s': run.plant_summary.get('latency_p50_s'),
               'loop_rate_hz': run.plant_summary.get('rate_hz')}
        row['lost'] = lost_messages(recorded.counts, row['published'])
        rows.append(row)
        outcome = f'fell at {row["fall_time_s"]:.3f} s' if row['fell'] else (
            f'rms {row["rms_e1_deg"]:.3f} deg')
        if row['lost'] or not row['published']:
            outcome += f' LOST {row["lost"] or "(no published counts)"}'
        stream.write(f'[graph {index:2d}/{len(jobs)}] {mode} {scenario} {reading} '
                     f'{controller:<10} {outcome:<20} {time.perf_counter() - tic:5.1f} s\n')
        stream.flush()
    return rows


def _deviation(run, table, controller, reading):
    """Return max |q(graph) - q(offline)| over the samples both have, rad."""
    scenario = NOMINAL if table == 'table2' else DISTURBED
    _, offline = execute(RunSpec(table, scenario, reading, controller))
    n = min(len(offline.t), len(run.graph.t))
    if n == 0:
        return None
    return float(np.max(np.abs(run.graph.state[:n, :2] - offline.state[:n, :2])))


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
        rows += graph_runs(readings[0], graph_modes, out_dir, stream)
    with open(os.path.join(out_dir, 'results.json'), 'w', encoding='utf-8') as handle:
        json.dump(rows, handle, indent=1, allow_nan=False)
    figure_files = []
    if figures:
        from .figures import paper_figures
        figure_files = paper_figures(kept, out_dir)
    from .report import write_report
    write_report(rows, kept, readings, figure_files, os.path.join(out_dir, 'report.md'))
    stream.write(f'{len(rows)} runs in {time.perf_counter() - started:.1f} s; wrote '
                 f'{out_dir}/report.md, results.json and {len(figure_files)} figures\n')
    lossy = [row['bag'] for row in rows if row['table'].startswith('graph_')
             and (row['lost'] or not row['published'])]
    if lossy:
        raise RecordingLost(f'{len(lossy)} graph run(s) recorded other than what the nodes '
                            f'published: {", ".join(lossy)} (report.md, "recorded")')
    return rows


def select(rows, **match):
    """Return the rows whose fields equal ``match``."""
    return [row for row in rows if all(row.get(k) == v for k, v in match.items())]


def result_for(kept, **match):
    """Return the kept SimResult whose RunSpec fields equal ``match`` (None if absent)."""
    for spec, result in kept.items():
        fields = {'table': spec.table, 'scenario': spec.scenario.name,
                  'controller': spec.controller, 'hidden_neurons': spec.hidden_neurons,
                  'init': spec.init, 'friction': spec.friction}
        if all(fields.get(k) == v for k, v in match.items()):
            return result
    return None


def fmt(value, digits=4):
    """Format a metric for a Markdown table ('fell' for None)."""
    if value is None:
        return '-'
    if value != 0.0 and (abs(value) < 1e-3 or abs(value) >= 1e4):
        return f'{value:.{digits - 1}e}'
    return f'{value:.{digits}g}'
