"""
``furuta-ros run SCENARIO``: one scenario through the ROS 2 graph, and its outcome.

The graph: controller, disturbance_injector and plant_simulator, each its own process started
as ``ros2 run`` starts it, with the parameter files of ``config/``: the plant reading (and the
friction file), ``controller.yaml``, ``plant_simulator.yaml`` and ``scenario_<name>.yaml``.
"""

from dataclasses import dataclass
import json
import math
import os
import re
import signal
import sys
from typing import Optional

import numpy as np

from .compose import MODES, plant_of, QUBE, RUN_READINGS, scenario_file, sim_graph
from .graph import run_graph
from ..core.contract import COMMAND_TOPIC, INTERNALS_TOPIC, STATE_TOPIC
from ..core.metrics import FALL_LIMIT_RAD, run_outcome, swingup_metrics
from ..core.params import ParameterError
from ..core.plant import READINGS

__all__ = ['COMPOSED', 'failures', 'graph_nodes', 'main', 'MODES', 'outcome', 'QUBE',
           'run_scenario', 'RUN_READINGS']


# The nodes ``--compose`` (and make demo's lockstep runs) load into one container: the
# lockstep chain state -> command -> state on one thread, with no hand-off between processes.
COMPOSED = ('plant_simulator', 'controller', 'disturbance_injector')


@dataclass
class RunOutcome:
    """A graph run's result: what arrived, whether it balanced, the paper's metrics."""

    scenario: str
    controller: str
    mode: str
    reading: str
    states: int
    commands: int
    missing_periods: int
    fell: bool
    fall_time_s: float
    metrics: dict
    exit_codes: dict
    plant_summary: Optional[dict] = None
    graph: object = None
    controller_mode: str = 'balance'  # the controller node's mode (excitation: no balance)

    def row(self):
        """Return a JSON-ready dict (no arrays)."""
        return {'scenario': self.scenario, 'controller': self.controller, 'mode': self.mode,
                'reading': self.reading, 'states': self.states, 'commands': self.commands,
                'missing_periods': self.missing_periods, 'fell': self.fell,
                'fall_time_s': self.fall_time_s, **self.metrics,
                'exit_codes': self.exit_codes, 'plant_summary': self.plant_summary}


def graph_nodes(scenario, controller='dual_ann', mode='realtime', duration_s=None,
                reading=READINGS[0], friction=False, extra=None, record=None, motor=None,
                params_files=(), plant_file=None, supervised=True):
    """Return the NodeSpecs of one ``furuta-ros run`` (compose.sim_graph, supervised)."""
    return sim_graph(scenario, controller, mode, duration_s, reading, friction, motor,
                     params_files, record, extra=extra, supervised=supervised,
                     plant_file=plant_file)


def outcome(graph, scenario, controller, mode, reading, expected_states=None):
    """
    Summarise a GraphResult: fall, metrics (as the offline experiments compute them).

    ``missing_periods`` compares the states received with ``expected_states`` (duration times
    rate, plus the initial state); stamps cannot tell, since realtime stamps jitter.
    """
    t, state = graph.t, graph.state
    if len(t) and abs(state[0, 1]) > FALL_LIMIT_RAD:
        # A run from hanging (scenario swingup) is judged by the swing-up: a fall is never
        # getting (and staying) upright.
        metrics = swingup_metrics(t, state[:, 1], state[:, 3], graph.commands[:len(t)])
        fell, fall_time = not metrics['success'], None
    else:
        fell, fall_time, metrics = run_outcome(t, state[:, 0], state[:, 1], graph.commands)
        if not fell and graph.late_fall_ns is not None:  # after the states kept
            fell, fall_time = True, (graph.late_fall_ns - graph.stamps_ns[0]) * 1e-9
    states = max(graph.states_seen, len(t))
    return RunOutcome(
        scenario=scenario, controller=controller, mode=mode, reading=reading, states=states,
        commands=max(graph.commands_seen, len(graph.commands)),
        missing_periods=max(expected_states - states, 0) if expected_states else 0,
        fell=fell, fall_time_s=fall_time, metrics=metrics,
        exit_codes=graph.exit_codes, plant_summary=plant_summary(graph.logs), graph=graph)


def failures(result):
    """
    Return what went wrong with the run itself, as lines: each node that failed, no states.

    A node failed when it exited other than 0 (or -2, the SIGINT that ended it): the line
    gives its exit code and its last log line. A run is reported balanced only without any.
    """
    lines = []
    for name, code in result.exit_codes.items():
        if code in (0, -signal.SIGINT):
            continue
        log = [line for line in result.graph.logs.get(name, '').splitlines() if line.strip()]
        lines.append(f'{name} exited {code}: {log[-1] if log else "(no output)"}')
    if not result.states and not result.graph.interrupted:
        lines.append('no state arrived from the plant')
    return lines


def plant_summary(logs):
    """Return the plant's run summary (its 'done:' log line) as a dict of floats."""
    lines = [line for line in logs.get('plant_simulator', '').splitlines() if 'done:' in line]
    if not lines:
        return {}
    return {k: float(v) for k, v in re.findall(r'(\w+)=([-+.\deE]+|inf|nan)', lines[-1])}


def published_counts(logs):
    """
    Return what the nodes say they published, by topic, from their final ``done:`` lines.

    The plant counts its states, the controller its commands (one per answered state) and its
    internals (as many, while somebody reads them): the numbers a lossless recording must hold.
    """
    counts = {}
    plant = plant_summary(logs)
    if 'published_states' in plant:
        counts[STATE_TOPIC] = int(plant['published_states'])
    match = re.search(r'\[controller\]: done: published=(\d+) commands, (\d+) internals',
                      logs.get('controller', ''))
    if match:
        counts[COMMAND_TOPIC] = int(match.group(1))
        counts[INTERNALS_TOPIC] = int(match.group(2))
    return counts


def lost_messages(recorded, published):
    """Return {topic: (recorded, published)} for every topic recorded short of published."""
    return {topic: (recorded.get(topic, 0), count) for topic, count in published.items()
            if recorded.get(topic, 0) != count}


def run_scenario(scenario, controller='dual_ann', mode='realtime', duration_s=None,
                 reading=READINGS[0], friction=False, extra=None, stream=None, log_dir=None,
                 domain_id=None, record=None, motor=None, params_files=(), plant_file=None,
                 session=None, together=(), collect=True):
    """
    Run one scenario through the graph (recorded into ``record`` if given).

    :param session: a tools/session.py GraphSession to run it in (nodes loaded into its
        containers); None starts a process per node, stopped at the end.
    :param together: with a session, the nodes loaded into one container (COMPOSED).
    :param collect: False keeps the supervisor off the streams (a run whose bag is its
        record: the outcome then has no states of its own).
    """
    nodes = graph_nodes(scenario, controller, mode, duration_s, reading, friction, extra,
                        record, motor, params_files, plant_file, supervised=collect)
    plant = plant_of(nodes).parameters()
    duration = plant.get('duration_s', 10.0)
    # duration 0 runs until Ctrl-C: no deadline then.
    timeout = 60.0 + duration * (20.0 if mode == 'lockstep' else 2.0) if duration else math.inf
    if session is None:
        graph = run_graph(nodes, timeout_s=timeout, stream=stream, log_dir=log_dir,
                          domain_id=domain_id, collect=collect)
    else:
        graph = session.run(nodes, timeout_s=timeout, log_dir=log_dir, together=together,
                            collect=collect)
        if stream is not None:
            for name, code in graph.exit_codes.items():
                if code != 0:
                    stream.write(f'{name} exited with {code}; its log:\n'
                                 f'{graph.logs[name][-2000:]}\n')
    rate = plant.get('rate_hz', 1000.0)
    expected = int(round(duration * rate)) + 1 if duration else None
    result = outcome(graph, scenario, controller, mode, reading, expected)
    controller_node = next(spec for spec in nodes if spec.name == 'controller')
    result.controller_mode = controller_node.parameters().get('mode', 'balance')
    return result


def main(args):
    """Handle ``furuta-ros run``; return the exit code."""
    if args.duration is not None and not 0.0 <= args.duration <= 1e7:
        raise ParameterError(f'--duration {args.duration:g}: seconds of plant time in '
                             '[0, 1e7] (0 runs until Ctrl-C)')
    if args.record and os.path.exists(args.record):
        raise ParameterError(f'--record {args.record}: exists already (a bag is never '
                             'overwritten)')
    scenarios = list(args.scenario)
    if len(scenarios) == 1 and not args.compose:
        result = _run_one(args, scenarios[0], args.out, args.record)
        return _exit_code(result)
    from .session import GraphSession, sessions_available
    why_not = sessions_available()
    if why_not is not None and args.compose:
        raise ParameterError(f'--compose needs component containers: {why_not}')
    for scenario in scenarios:
        scenario_file(scenario)  # an unknown one is refused before anything starts
    if args.record:
        os.makedirs(args.record)  # the directory of the runs' bags
    if why_not is not None:
        print(f'one set of processes per run: {why_not}', file=sys.stderr)
        return _run_each(args, scenarios, None)
    with GraphSession(log_dir=os.path.join(args.out, 'containers') if args.out else None) as (
            session):
        return _run_each(args, scenarios, session)


def _run_each(args, scenarios, session):
    """Run the scenarios in turn (in ``session``, or each through its own processes)."""
    codes = []
    for index, scenario in enumerate(scenarios, 1):
        name = f'{index}_{os.path.splitext(os.path.basename(scenario))[0]}'
        out = os.path.join(args.out, name) if args.out else None
        record = os.path.join(args.record, name) if args.record else None
        result = _run_one(args, scenario, out, record, session,
                          COMPOSED if args.compose else ())
        codes.append(_exit_code(result))
        if result.graph.interrupted:
            break
    return next((code for code in codes if code), 0)


def _exit_code(result):
    if result.graph.interrupted and not failures(result):
        return 130
    return 1 if failures(result) else 0


def _run_one(args, scenario, out, record, session=None, together=()):
    """Run ``scenario`` with the arguments of ``furuta-ros run``; print and write its outcome."""
    result = run_scenario(scenario, args.controller, args.mode, args.duration,
                          args.reading, args.friction, stream=sys.stderr, log_dir=out,
                          record=record, motor=args.motor,
                          params_files=tuple(args.params_file), plant_file=args.plant,
                          session=session, together=together)
    row = result.row()
    failed = failures(result)
    if failed:
        status = 'FAILED (' + '; '.join(failed) + ')'
    elif result.controller_mode == 'excitation':
        status = 'excited (an identification run: furuta-ros identify takes its bag)'
    elif 'time_to_upright_s' in row:
        upright = row['time_to_upright_s']
        status = 'not upright' if result.fell else f'upright at {upright:.3f} s'
    else:
        status = f'FELL at {result.fall_time_s:.3f} s' if result.fell else 'balanced'
    print(f'{scenario} / {args.controller} / {args.mode}: {status}; {result.states} '
          f'states, {result.commands} commands, {result.missing_periods} missing periods')
    for key in ('max_e1_5_10_deg', 'max_e1_2_10_deg', 'rms_e1_deg', 'settling_time_s',
                'peak_u_nm', 'final_q0_deg', 'time_to_upright_s', 'swings', 'peak_torque_nm'):
        if key not in row:
            continue
        value = row.get(key)
        print(f'  {key:<18} {"-" if value is None else f"{value:.6g}"}')
    print(f'  exit codes: {row["exit_codes"]}')
    if out:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, 'run.json'), 'w', encoding='utf-8') as handle:
            json.dump(row, handle, indent=1)
        graph = result.graph
        np.savez(os.path.join(out, 'states.npz'), stamps_ns=graph.stamps_ns,
                 state=graph.state, effort=graph.effort, commands=graph.commands)
        print(f'  wrote {out}/run.json, states.npz and the node logs')
    return result
