"""
Batched closed-loop runs against the single-run simulator, over the same draws (issue 6).

``python bench/bench_batch.py [--runs 1000] [--single 50]``: for LQR (designed on the nominal
plant) and the dual ANN, both at 4 N m, ``--runs`` plants drawn within +-20 % of the nominal,
10 s at 1 kHz from 30 deg, in one batch; then ``--single`` of the same draws through
``simulate`` one by one. Prints both times and the ratio per run; writes
bench/results/batch.json.
"""

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from furuta_ros.core.batch import BatchPlants  # noqa: E402
from furuta_ros.core.batch import draw_plants, simulate_batch  # noqa: E402
from furuta_ros.core.controllers import load_controller  # noqa: E402
from furuta_ros.core.plant import PlantParams  # noqa: E402
from furuta_ros.core.simulate import Scenario, simulate  # noqa: E402
import numpy as np  # noqa: E402
from provenance import write_results  # noqa: E402


def main():
    """Run the benchmark; print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--runs', type=int, default=1000)
    parser.add_argument('--single', type=int, default=50)
    args = parser.parse_args()
    nominal = PlantParams.load()
    plants = draw_plants(nominal, args.runs, seed=0)
    x0 = np.tile([0.0, math.radians(30.0), 0.0, 0.0], (args.runs, 1))
    figures = {}
    for name in ('lqr', 'dual_ann'):
        single = load_controller(name, 1e-3, plant=nominal, max_torque_nm=4.0)
        tic = time.perf_counter()
        batch = simulate_batch(BatchPlants.of(plants), single, x0, 10000, 1e-3, 4.0)
        batch_s = time.perf_counter() - tic
        tic = time.perf_counter()
        for plant in plants[:args.single]:
            simulate(plant, single, Scenario(duration_s=10.0, fall_limit_rad=math.inf))
        single_s = time.perf_counter() - tic
        per_batch, per_single = batch_s / args.runs, single_s / args.single
        figures[name] = {'runs': args.runs, 'batch_s': batch_s, 'single_runs': args.single,
                         'single_s': single_s, 'speedup_per_run': per_single / per_batch,
                         'balanced': int(np.count_nonzero(batch['max_abs_q1'] < math.pi / 2))}
    print(json.dumps(figures, indent=2))
    write_results('batch', 'make bench-batch', figures)


if __name__ == '__main__':
    main()
