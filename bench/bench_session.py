"""
Graph runs through fresh processes against runs through one graph of containers.

The same lockstep runs (scenario nominal, dual_ann, recorded: the four nodes of a ``make demo``
run) three ways, taking turns: each through processes of its own (``furuta-ros run``), each
loaded into the containers of one session (``furuta-ros run A B ...``, tools/session.py), and
the same with plant, controller and injector in one container (``--compose``). It prints the
wall time of a run from the first node's start to the bag's close (and the steps per second
of its loop), and the ratios against fresh processes; each figure is the median of
``--repeats`` runs.

Run: ``make bench-session`` (``.venv/bin/python bench/bench_session.py [--seconds S]
[--repeats R]``).
"""

import argparse
import os
import shutil
import sys
import tempfile
import time

from furuta_ros.tools.run import COMPOSED, run_scenario
from furuta_ros.tools.session import GraphSession
import numpy as np
from provenance import write_results

HERE = os.path.dirname(os.path.abspath(__file__))
CASES = ('fresh processes', 'one session', 'one session, composed')


def _one(work, case, index, seconds, session):
    bag = os.path.join(work, f'bag_{index}')
    shutil.rmtree(bag, ignore_errors=True)
    tic = time.perf_counter()
    run = run_scenario('nominal', 'dual_ann', 'lockstep', duration_s=seconds, record=bag,
                       session=None if case == CASES[0] else session,
                       together=COMPOSED if case == CASES[2] else ())
    wall = time.perf_counter() - tic
    if run.states != int(round(seconds * 1000)) + 1 or any(run.exit_codes.values()):
        raise RuntimeError(f'{case}: {run.states} states, exit codes {run.exit_codes}')
    return {'wall_s': wall, 'steps_per_s': run.plant_summary.get('rate_hz')}


def main():
    """Measure, print and write bench/results/session.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    work = tempfile.mkdtemp(prefix='bench_session_')
    figures = {case: [] for case in CASES}
    try:
        with GraphSession(log_dir=os.path.join(work, 'containers')) as session:
            _one(work, CASES[1], 0, 0.5, session)  # the containers start: not a run's cost
            _one(work, CASES[2], 0, 0.5, session)
            index = 1
            for _ in range(args.repeats):
                for case in CASES:
                    figures[case].append(_one(work, case, index, args.seconds, session))
                    index += 1
    finally:
        shutil.rmtree(work, ignore_errors=True)
    median = {case: {key: float(np.median([run[key] for run in runs]))
                     for key in ('wall_s', 'steps_per_s')} for case, runs in figures.items()}
    base = median[CASES[0]]['wall_s']
    print(f'lockstep nominal dual_ann, {args.seconds:g} s of plant time, recorded; medians of '
          f'{args.repeats}:')
    for case in CASES:
        wall = median[case]['wall_s']
        print(f'{case:<24} {wall:6.2f} s a run ({base / wall:.2f} x faster), loop '
              f'{median[case]["steps_per_s"]:6.0f} steps/s')
    write_results('session', 'make bench-session', {
        'seconds': args.seconds, 'repeats': args.repeats, 'runs': figures, 'median': median})
    return 0


if __name__ == '__main__':
    sys.exit(main())
