"""
``furuta-ros experiment robustness``: N closed-loop runs in one batch per controller.

Draws (seeded, the same for every controller): masses, lengths and inertias within +-20 % of
the nominal plant, viscous friction 0-0.01 N m s/rad per joint, a measurement delay of 0-3
periods, sensor noise (1 mrad on the angles, 0.01 rad/s on the rates), and the paper's pulse on
the pendulum with its start uniform in 3-7 s and its torque in 0.25-0.75 N m. Every run starts
at q1 = 30 deg, 10 s at 1 kHz, the motor limited to 4 N m. Reported per controller: success
rate (|q1| never beyond 90 deg) and the distributions of RMS e1, settling time and peak torque;
results.json, report.md and robustness.png.

What decides: the same draws run again without the pulse (plants, delay and noise only), and
with the pulse but no torque limit; both success rates are reported beside the full one.

``plant_files`` (``--plant``) replaces the nominal plant (an identified one: the model-based
laws are designed on it), and ``region`` (``--region identification.json``) draws the plants
from an identification's confidence region instead of +-20 % (core.refine.draw_from_region:
its estimates, standard deviations and correlation, the friction included).
"""

from dataclasses import replace
import json
import math
import os
import sys
import time

import numpy as np

from ..core import refine
from ..core.batch import BatchConditions, BatchPlants, draw_plants, simulate_batch
from ..core.controllers import CONTROLLER_TYPES, load_controller
from ..core.plant import PlantParams

CONTROLLERS = CONTROLLER_TYPES
PULSE_BINS_NM = ((0.25, 0.4), (0.4, 0.55), (0.55, 0.75))
NOISE_STD = (1e-3, 1e-3, 1e-2, 1e-2)


def draw_conditions(runs, seed):
    """Return the seeded BatchConditions of ``runs`` runs (delays, noise, pulses)."""
    rng = np.random.default_rng(seed + 1)
    return BatchConditions(delays=rng.integers(0, 4, runs), noise_std=NOISE_STD,
                           noise_seed=seed + 2, pulse_start_s=rng.uniform(3.0, 7.0, runs),
                           pulse_torque_nm=rng.uniform(0.25, 0.75, runs))


def _success_rate(result):
    # A run without a torque limit can blow up: its NaN angles count as fallen.
    with np.errstate(invalid='ignore'):
        return float(np.mean(result['max_abs_q1'] < math.pi / 2))


def controller_of(name, plant, max_torque_nm=4.0):
    """Return the controller ``name`` at 1 kHz, limited to 4 N m by default."""
    return load_controller(name, 1e-3, plant=plant, max_torque_nm=max_torque_nm)


def _distribution(values):
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    p5, p50, p95 = np.percentile(values, [5, 50, 95])
    return {'p5': float(p5), 'median': float(p50), 'p95': float(p95)}


def region_plants(path, runs, seed, nominal):
    """Return ``runs`` plants drawn from the confidence region of identification.json."""
    with open(path, encoding='utf-8') as handle:
        results = json.load(handle)
    names = list(refine.PARAMETERS)  # a fit through the motor has its constants too
    try:
        rows = [results['parameters'][name] for name in names]
        matrix = np.array(results['correlation']['matrix'], dtype=float)
        fitted = list(results['correlation']['names'])
        stiction = results['fit']['stiction_velocity_radps']
    except (KeyError, TypeError) as error:
        raise ValueError(f'{path}: not an identification.json of furuta-ros identify '
                         f'(no {error})') from None
    if matrix.shape != (len(fitted), len(fitted)) or not set(names) <= set(fitted):
        raise ValueError(f'{path}: its correlation is not over {len(fitted)} parameters '
                         f'including {names}')
    order = [fitted.index(name) for name in names]
    correlation = matrix[np.ix_(order, order)]
    return refine.draw_from_region([r['value'] for r in rows], [r['std'] for r in rows],
                                   correlation, runs, nominal, stiction, seed)


def run_robustness(out_dir, runs=1000, seed=0, duration_s=10.0, controllers=CONTROLLERS,
                   figures=True, stream=sys.stdout, plant_files=(), region=None):
    """Run the study; write results.json, report.md (and robustness.png); return the summary."""
    os.makedirs(out_dir, exist_ok=True)
    nominal = PlantParams.load(*plant_files)
    drawn = (region_plants(region, runs, seed, nominal) if region
             else draw_plants(nominal, runs, seed))
    plants = BatchPlants.of(drawn)
    conditions = draw_conditions(runs, seed)
    x0 = np.tile([0.0, math.radians(30.0), 0.0, 0.0], (runs, 1))
    steps = int(round(duration_s * 1000))
    summary, raw = {}, {}
    for name in controllers:
        controller = controller_of(name, nominal)
        tic = time.perf_counter()
        result = simulate_batch(plants, controller, x0, steps, 1e-3, 4.0, conditions=conditions)
        took = time.perf_counter() - tic
        success = result['max_abs_q1'] < math.pi / 2
        raw[name] = result
        without_pulse = replace(conditions, pulse_start_s=None, pulse_torque_nm=None)
        unlimited = controller_of(name, nominal, max_torque_nm=math.inf)
        # Without a limit an unstable run grows until it overflows: fallen, not a fault.
        with np.errstate(over='ignore', invalid='ignore'):
            unlimited_result = simulate_batch(plants, unlimited, x0, steps, 1e-3, math.inf,
                                              conditions=conditions)
        summary[name] = {
            'runs': runs, 'success_rate': float(np.mean(success)), 'seconds': took,
            'success_rate_without_pulse': _success_rate(simulate_batch(
                plants, controller, x0, steps, 1e-3, 4.0, conditions=without_pulse)),
            'success_rate_without_torque_limit': _success_rate(unlimited_result),
            'rms_e1_deg': _distribution(np.degrees(result['rms_e1'][success])),
            'settling_time_s': _distribution(result['settling_s'][success]),
            'peak_torque_nm': _distribution(result['peak_u'][success]),
            'success_by_pulse': {f'{low:g}-{high:g}': float(np.mean(success[
                (conditions.pulse_torque_nm >= low) & (conditions.pulse_torque_nm < high)]))
                for low, high in PULSE_BINS_NM},
            'success_by_delay': {str(d): float(np.mean(success[conditions.delays == d]))
                                 for d in range(4)},
        }
        print(f'robustness, {name:<8}: {np.count_nonzero(success)} of {runs} balanced '
              f'({took:.1f} s)', file=stream, flush=True)
    with open(os.path.join(out_dir, 'results.json'), 'w') as handle:
        json.dump({'seed': seed, 'duration_s': duration_s, 'controllers': summary,
                   'plant_files': list(plant_files), 'region': region}, handle, indent=2)
    with open(os.path.join(out_dir, 'report.md'), 'w') as handle:
        handle.write(report(summary, seed))
    if figures:
        _figure(raw, conditions.pulse_torque_nm, os.path.join(out_dir, 'robustness.png'))
    return summary


def _cell(distribution, digits=2):
    if distribution is None:
        return '-'
    return (f'{distribution["median"]:.{digits}f} '
            f'({distribution["p5"]:.{digits}f}-{distribution["p95"]:.{digits}f})')


def report(summary, seed):
    """Return the markdown report: one row per controller, median (5th-95th percentile)."""
    lines = ['# Robustness: batched Monte Carlo runs', '',
             f'Seed {seed}; draws in furuta_ros/analysis/robustness.py. Distributions over the '
             'runs that balanced: median (5th-95th percentile). The same draws again without '
             'the pulse, and with it but without the 4 N m limit.', '',
             '| controller | runs | balanced | without the pulse | without the limit | '
             'RMS e1 (deg) | settling (s) | peak torque (N m) |',
             '|---|---|---|---|---|---|---|---|']
    for name, row in summary.items():
        lines.append(f'| {name} | {row["runs"]} | {100 * row["success_rate"]:.1f} % | '
                     f'{100 * row["success_rate_without_pulse"]:.1f} % | '
                     f'{100 * row["success_rate_without_torque_limit"]:.1f} % | '
                     f'{_cell(row["rms_e1_deg"])} | {_cell(row["settling_time_s"])} | '
                     f'{_cell(row["peak_torque_nm"])} |')
    lines += ['', 'Balanced, by the pulse on the pendulum (N m) and by the measurement delay '
              '(periods):', '',
              '| controller | ' + ' | '.join(f'pulse {b}' for b in next(iter(
                  summary.values()))['success_by_pulse']) + ' | delay 0 | 1 | 2 | 3 |',
              '|---|---|---|---|---|---|---|---|']
    for name, row in summary.items():
        cells = list(row['success_by_pulse'].values()) + list(row['success_by_delay'].values())
        lines.append(f'| {name} | ' + ' | '.join(f'{100 * v:.0f} %' for v in cells) + ' |')
    return '\n'.join(lines) + '\n'


def _figure(raw, pulse_torque_nm, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    # Every run saturates at the 4 N m limit somewhere, so a peak-torque histogram says
    # nothing; what decides is the pulse: success against its torque, in bins of 0.05 N m.
    edges = np.arange(0.25, 0.7501, 0.05)
    centres = 0.5 * (edges[:-1] + edges[1:])
    which = np.digitize(pulse_torque_nm, edges[1:-1])
    for name, result in raw.items():
        ok = result['max_abs_q1'] < math.pi / 2
        axes[0].hist(np.degrees(result['rms_e1'][ok]), bins=40, alpha=0.5, label=name)
        rate = [100.0 * np.mean(ok[which == i]) for i in range(centres.size)]
        axes[1].plot(centres, rate, marker='o', lw=1.0, label=name)
    axes[0].set_xlabel('RMS e1 of the balanced runs (deg)')
    axes[0].set_ylabel('runs')
    axes[1].set_xlabel('pulse on the pendulum (N m)')
    axes[1].set_ylabel('balanced (%)')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
