"""
The evidence of ``experiment paper``: the numbers its report explains the differences with.

Each is computed here, in the run that writes the report, by the core's simulator and
controllers (extra simulations where an explanation needs one); furuta_ros.analysis.report only
writes them into sentences.
"""

from dataclasses import replace

import numpy as np

from .spec import DISTURBANCE, DISTURBED, load_plant, NEURON_COUNTS, NOMINAL, PAPER_CONTROLLERS
from .spec import RANDOM_SEED, select
from ..core.controllers import load_controller
from ..core.plant import linearize_upright
from ..core.simulate import simulate

EIGEN_CONTROLLERS = ('dual_ann', 'moreno', 'sicard', 'lqr')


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


def survivable_pulse(plant, name, high=2.0, iterations=12):
    """Return the largest 0.1 s pendulum pulse (N m) after which the controller balances."""
    def survives(torque):
        scenario = replace(DISTURBED, disturbances=(replace(DISTURBANCE, torque_nm=torque),))
        return not simulate(plant, load_controller(name, 1e-3, plant), scenario).fell
    if not survives(0.0):
        return None
    low = 0.0
    if survives(high):
        return high
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if survives(mid) else (low, mid)
    return low


def printed_sign_fall(plant):
    """Return when the dual ANN with the printed sign of eq. (34) loses the pendulum (s)."""
    result = simulate(plant, load_controller('dual_ann', 1e-3, plant,
                                             sign_convention='printed'), NOMINAL)
    return result.fall_time_s


def column_spread(plant, init, duration_s=NOMINAL.duration_s):
    """Return (largest difference between two columns of V, largest |V|) after a run."""
    controller = load_controller('dual_ann', 1e-3, plant, init=init, init_seed=RANDOM_SEED)
    simulate(plant, controller, replace(NOMINAL, duration_s=duration_s))
    v = controller.shl.v
    return float(np.max(np.abs(v - v[:, :1]))), float(np.max(np.abs(v)))


def largest_relative_change(rows, reading):
    """Return the largest relative difference of a metric between zero and random init."""
    worst = 0.0
    for hidden in NEURON_COUNTS:
        zero = select(rows, table='neurons', reading=reading, hidden_neurons=hidden, init='zero')
        rand = select(rows, table='neurons', reading=reading, hidden_neurons=hidden,
                      init='random')
        if not zero or not rand or zero[0]['fell'] or rand[0]['fell']:
            continue
        for metric in ('max_e1_2_10_deg', 'rms_e1_deg', 'settling_time_s', 'peak_u_nm', 'tv_u'):
            a, b = zero[0][metric], rand[0][metric]
            if a and b:
                worst = max(worst, abs(a - b) / abs(a))
    return worst


def paper_evidence(rows, readings):
    """
    Return every number the report's "why" section needs, as a dict.

    ``eigen``: reading -> controller -> the largest real part of the closed-loop eigenvalues
    of the upright linearisation; ``decay_rate``: reading -> the dual ANN's decay rate of |q1|
    (1/s; None where it fell); ``kick_radps``: the pendulum rate the paper's pulse gives the
    pendulum alone; ``survivable_pulse_nm``: controller -> the largest pulse it survives;
    ``column_spread``: the SHL's V columns (zero init after the run, random at the start and
    after it); ``largest_relative_change``; ``printed_sign_fall_s``.
    """
    plant = load_plant(readings[0])
    rates = {}
    for reading in readings:
        result = simulate(load_plant(reading), load_controller('dual_ann', 1e-3,
                                                               load_plant(reading)), NOMINAL)
        rates[reading] = None if result.fell else decay_rate(result.t, result.q1)
    a, _, c, d, _ = plant.k
    return {
        'eigen': {reading: {name: float(max(linear_eigenvalues(load_plant(reading), name).real))
                            for name in EIGEN_CONTROLLERS} for reading in readings},
        'decay_rate': rates,
        'm22': d,
        'kick_radps': DISTURBANCE.torque_nm * DISTURBANCE.duration_s * a / (a * d - c * c),
        'survivable_pulse_nm': {name: survivable_pulse(plant, name)
                                for name in PAPER_CONTROLLERS + ('lqr',)},
        'column_spread': {'zero': column_spread(plant, 'zero'),
                          'random_start': column_spread(plant, 'random', duration_s=0.0),
                          'random': column_spread(plant, 'random')},
        'largest_relative_change': largest_relative_change(rows, readings[0]),
        'printed_sign_fall_s': printed_sign_fall(plant),
    }
