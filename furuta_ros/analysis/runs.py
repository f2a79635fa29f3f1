"""Running ``experiment paper``: one RunSpec offline, Tables 2 and 3 through the ROS 2 graph."""

from dataclasses import replace
import os
import shutil
import time

import numpy as np

from .bags import load_bag, run_metrics
from .spec import DISTURBED, GRAPH_SCENARIOS, NOMINAL, plant_files, RANDOM_SEED, RunSpec
from .spec import EXTRA_CONTROLLERS, PAPER_CONTROLLERS
from ..core.contract import COMMAND_TOPIC, STATE_TOPIC
from ..core.controllers import load_controller
from ..core.metrics import empty_metrics, paper_metrics
from ..core.simulate import simulate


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


class RecordingLost(RuntimeError):
    """A graph run's bag holds other than what its nodes published (the report is written)."""


def graph_runs(reading, modes, out_dir, stream, controllers=PAPER_CONTROLLERS + EXTRA_CONTROLLERS,
               offline=None):
    """
    Run Tables 2 and 3 of ``reading`` through the ROS 2 graph (one process per node).

    The processes start once for all the runs (tools/session.py).

    :param modes: ``lockstep`` and/or ``realtime``.
    :param offline: {RunSpec: SimResult} of the offline runs already made (the rest are run).
    :return: rows (``table`` = graph_<mode>, the offline schema plus the graph's own fields).
    """
    from ..tools.session import GraphSession, sessions_available  # rclpy: on use
    jobs = [(mode, table, scenario, controller) for mode in modes
            for table, scenario in GRAPH_SCENARIOS for controller in controllers]
    offline = offline if offline is not None else {}
    why_not = sessions_available()
    if why_not is not None:
        stream.write(f'graph runs: one set of processes per run ({why_not})\n')
        return [_graph_run(None, job, index, len(jobs), reading, out_dir, stream, offline)
                for index, job in enumerate(jobs, 1)]
    # One graph for all the runs: the nodes' processes start once (tools/session.py).
    with GraphSession(log_dir=os.path.join(out_dir, 'graph_logs', 'containers')) as session:
        return [_graph_run(session, job, index, len(jobs), reading, out_dir, stream, offline)
                for index, job in enumerate(jobs, 1)]


def _graph_run(session, job, index, count, reading, out_dir, stream, offline):
    """Run one of graph_runs' jobs in ``session``; return its row."""
    from ..tools.run import COMPOSED, lost_messages, published_counts, run_scenario
    mode, table, scenario, controller = job
    tic = time.perf_counter()
    log_dir = os.path.join(out_dir, 'graph_logs', f'{mode}_{scenario}_{controller}')
    bag = os.path.join(out_dir, 'bags', f'{mode}_{scenario}_{controller}')
    shutil.rmtree(bag, ignore_errors=True)  # a previous demo's bag in this output dir
    # Lockstep has no timing to keep: its chain runs in one container, the recorder apart.
    # The bag is the run's record: the supervisor takes no stream (two cores, five readers).
    run = run_scenario(scenario, controller, mode, reading=reading, log_dir=log_dir,
                       record=bag, session=session, collect=False,
                       together=COMPOSED if mode == 'lockstep' and session else ())
    # The table's numbers come from the bag, through the same analysis `furuta-ros
    # analyze` runs; the nodes' own counts (``published``) check it.
    recorded = load_bag(bag)
    fell, fall_time, metrics = run_metrics(recorded)
    expected = run.states + run.missing_periods  # the plant's periods, plus its first state
    states = recorded.counts.get(STATE_TOPIC, 0)
    row = {'table': f'graph_{mode}', 'of_table': table, 'scenario': scenario,
           'reading': reading, 'controller': controller, 'hidden_neurons': None,
           'init': None, 'friction': False, **metrics, 'fell': fell,
           'fall_time_s': fall_time, 'bag': bag, 'bag_messages': recorded.counts,
           'published': published_counts(run.graph.logs),
           'states': states, 'commands': recorded.counts.get(COMMAND_TOPIC, 0),
           'missing_periods': max(expected - states, 0),
           'exit_codes': {k: int(v) for k, v in run.exit_codes.items()},
           'max_deviation_from_offline_rad': _deviation(recorded.state, table, controller,
                                                        reading, offline),
           'served_fraction': run.plant_summary.get('served_fraction'),
           'latency_p50_s': run.plant_summary.get('latency_p50_s'),
           'loop_rate_hz': run.plant_summary.get('rate_hz')}
    row['lost'] = lost_messages(recorded.counts, row['published'])
    outcome = f'fell at {row["fall_time_s"]:.3f} s' if row['fell'] else (
        f'rms {row["rms_e1_deg"]:.3f} deg')
    if row['lost'] or not row['published']:
        outcome += f' LOST {row["lost"] or "(no published counts)"}'
    stream.write(f'[graph {index:2d}/{count}] {mode} {scenario} {reading} '
                 f'{controller:<10} {outcome:<20} {time.perf_counter() - tic:5.1f} s\n')
    stream.flush()
    return row


def _deviation(state, table, controller, reading, offline_runs):
    """Return max |q(graph) - q(offline)| over the samples both have, rad."""
    spec = RunSpec(table, NOMINAL if table == 'table2' else DISTURBED, reading, controller)
    if spec not in offline_runs:
        offline_runs[spec] = execute(spec)[1]
    offline = offline_runs[spec]
    n = min(len(offline.t), len(state))
    if n == 0:
        return None
    return float(np.max(np.abs(state[:n, :2] - offline.state[:n, :2])))
