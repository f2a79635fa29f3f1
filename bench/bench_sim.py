"""
Speed of the offline simulator: one 10 s closed-loop run, and the whole `experiment paper`.

Run with ``make bench`` (or ``.venv/bin/python bench/bench_sim.py``). Wall times on a shared
machine are noisy, so each figure is the best of several repeats and is also given as a ratio:
against real time (the issue's target: a 10 s run at least 50 times faster than real time) and
against an open-loop plant-only run of the same length in the same process (the floor any
closed loop pays for RK4 at 1 kHz).
"""

import argparse
import io
import math
import sys
import tempfile
import time

from furuta_ros.analysis.paper import run_paper
from furuta_ros.core.controllers import load_controller
from furuta_ros.core.plant import PlantParams, rk4_step
from furuta_ros.core.simulate import Scenario, simulate
from provenance import write_results

TARGET_REALTIME_FACTOR = 50.0


def best_of(repeats, function):
    """Return the smallest wall time of ``repeats`` calls of ``function``."""
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        function()
        times.append(time.perf_counter() - tic)
    return min(times)


def plant_only(plant, scenario):
    """Run the open-loop baseline: the same number of RK4 steps, no controller, no logging."""
    x = scenario.initial_state
    for _ in range(scenario.steps):
        x = rk4_step(plant, x, 0.0, 0.0, scenario.dt_s, scenario.substeps)
    return x


def main():
    """Measure and print; write bench/results/latest.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--skip-paper', action='store_true', help='only the single run')
    args = parser.parse_args()
    plant = PlantParams.load()
    scenario = Scenario()
    results = {'python': sys.version.split()[0]}
    baseline = best_of(args.repeats, lambda: plant_only(plant, scenario))
    for name in ('dual_ann', 'moreno', 'sicard', 'lqr'):
        controller = load_controller(name, scenario.dt_s, plant)
        wall = best_of(args.repeats, lambda: simulate(plant, controller, scenario))
        results[name] = {'wall_s': wall, 'realtime_factor': scenario.duration_s / wall,
                         'vs_plant_only': wall / baseline}
        print(f'{name:>9}: 10 s closed loop at 1 kHz in {wall * 1e3:7.1f} ms = '
              f'{scenario.duration_s / wall:6.1f} x real time, {wall / baseline:4.1f} x the '
              f'plant-only run ({baseline * 1e3:.1f} ms)')
    results['plant_only_wall_s'] = baseline
    factor = results['dual_ann']['realtime_factor']
    verdict = 'meets' if factor >= TARGET_REALTIME_FACTOR else 'MISSES'
    print(f'dual_ann {verdict} the target of {TARGET_REALTIME_FACTOR:g} x real time')
    if not args.skip_paper:
        with tempfile.TemporaryDirectory() as out:
            tic = time.perf_counter()
            run_paper(out, stream=io.StringIO())
            results['experiment_paper_wall_s'] = time.perf_counter() - tic
        print(f'experiment paper (66 runs, report, figures): '
              f'{results["experiment_paper_wall_s"]:.1f} s')
    write_results('latest', 'make bench', results)
    return 0 if math.isfinite(factor) else 1


if __name__ == '__main__':
    sys.exit(main())
