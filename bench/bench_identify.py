"""
Identification of 60 s of 1 kHz data (issue 15: under 30 s), against its own simulation.

``python bench/bench_identify.py [--seconds 60]``: for the paper's plant with ADAMS friction
and for upstream's robot (simulated with 8 RK4 substeps, its 0.01 rad/s stiction needs them),
a multisine excitation from hanging, the angles quantised to the robot's 400 and 20480 counts
per turn; times the linear start and the output-error fit (core.refine, 200 bootstrap
resamples) and, as the baseline run in the same script, one offline simulation of the same
seconds (core.simulate). Prints the times, their ratio and the estimates' errors; writes
bench/results/identify.json.
"""

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from furuta_ros.core import refine  # noqa: E402
from furuta_ros.core.excitation import ExcitationLaw, Signal  # noqa: E402
from furuta_ros.core.plant import PlantParams  # noqa: E402
from furuta_ros.core.simulate import Scenario, simulate  # noqa: E402
import numpy as np  # noqa: E402
from provenance import write_results  # noqa: E402

# name -> (plant files, amplitude N m, centring kp, kd, substeps, the model's stiction speed)
CASES = {
    'paper_adams': (('plant_pendulum_length.yaml', 'friction_adams.yaml'), 2.0, 1.0, 0.2, 1,
                    None),
    'armandpl': (('plant_armandpl.yaml',), 0.04, 0.005, 0.0005, 8, 0.06),
}
COUNTS = (400, 20480)
TARGET_S = 30.0


def record(files, amplitude, kp, kd, substeps, seconds):
    """Return (the plant, a quantised excitation Segment, the simulation's time in s)."""
    plant = PlantParams.load(*files)
    law = ExcitationLaw(1e-3, Signal('multisine', 0.2, 5.0, 10.0), amplitude, 2.0 * math.pi,
                        2.5, kp, kd)
    scenario = Scenario(duration_s=seconds, initial_state=(0.0, math.pi, 0.0, 0.0),
                        fall_limit_rad=math.inf, plant_files=files, substeps=substeps)
    tic = time.perf_counter()
    result = simulate(plant, law, scenario)
    simulate_s = time.perf_counter() - tic
    steps = 2.0 * math.pi / np.asarray(COUNTS, dtype=float)
    q = np.floor(result.state[:, :2] / steps + 1e-9) * steps
    effort = np.r_[0.0, result.u[:-1]]
    return plant, refine.Segment(result.t, q, effort, np.zeros_like(effort)), simulate_s


def truth(plant):
    f = plant.friction
    return np.array(list(plant.k) + [f.viscous_nms_per_rad[0], f.coulomb_dynamic_nm[0],
                                     f.viscous_nms_per_rad[1], f.coulomb_dynamic_nm[1]])


def main():
    """Run the benchmark; print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--seconds', type=float, default=60.0)
    args = parser.parse_args()
    figures = {}
    for name, (files, amplitude, kp, kd, substeps, speed) in CASES.items():
        plant, segment, simulate_s = record(files, amplitude, kp, kd, substeps, args.seconds)
        speeds = (speed, speed) if speed else plant.friction.stiction_velocity_radps
        tic = time.perf_counter()
        start, window, _ = refine.choose_start([segment], stiction_velocity_radps=speeds)
        fit = refine.refine([segment], start.estimate, stiction_velocity_radps=speeds)
        identify_s = time.perf_counter() - tic
        expected = truth(plant)
        error = np.abs(fit.estimate[:9] - expected) / np.where(expected == 0.0, 1.0, expected)
        figures[name] = {
            'seconds_of_data': args.seconds, 'identify_s': identify_s,
            'simulate_s': simulate_s, 'identify_over_simulate': identify_s / simulate_s,
            'meets_target': identify_s < TARGET_S, 'evaluations': fit.iterations,
            'start_window': window,
            'max_error_base_percent': float(100.0 * np.max(error[:5])),
            'max_error_friction_percent': float(100.0 * np.max(error[5:])),
        }
        print(name, json.dumps(figures[name]), flush=True)
    write_results('identify', 'make bench-identify', figures)


if __name__ == '__main__':
    main()
