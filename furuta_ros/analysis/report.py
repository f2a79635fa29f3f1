"""
The Markdown report of ``experiment paper``: our numbers beside the paper's, and why.

Text from numbers only: the rows of the runs (furuta_ros.analysis.runs) and the evidence
(furuta_ros.analysis.evidence), every one computed in the run that writes the report; none is
copied from a previous run, and nothing here simulates.
"""

import math
import os

from .evidence import EIGEN_CONTROLLERS
from .spec import DISTURBANCE, EXTRA_CONTROLLERS, INITS, NEURON_COUNTS, PAPER
from .spec import PAPER_CONTROLLERS, select
from .text import fmt, NAMES
from ..core.contract import COMMAND_TOPIC, STATE_TOPIC
from ..core.plant import PlantParams

TABLE2_METRICS = (('max_e1_5_10_deg', 'Max abs(e1) (deg), 5 < t < 10'),
                  ('max_e1_2_10_deg', 'Max abs(e1) (deg), 2 < t < 10'),
                  ('rms_e1_deg', 'RMS e1 (deg)'),
                  ('settling_time_s', 'Settling time q1, 2 % (s)'))
EXTRA_METRICS = (('peak_u_nm', 'Peak abs(u) (N m)'), ('tv_u', 'Total variation of u (N m)'),
                 ('int_u2', 'Integral of u^2 (N^2 m^2 s)'), ('final_q0_deg', 'Final q0 (deg)'))


def _cell(rows, metric):
    if not rows:
        return '-'
    row = rows[0]
    if row['fell']:
        return f'fell at {row["fall_time_s"]:.2f} s'
    return fmt(row[metric])


def _paper(key, metric):
    value = PAPER.get(key, {}).get(metric)
    return '-' if value is None else fmt(value)


def _table2(rows, reading, table='table2', metrics=TABLE2_METRICS + EXTRA_METRICS):
    header = ['Metric']
    for name in PAPER_CONTROLLERS:
        header += [f'{NAMES[name]} paper', f'{NAMES[name]} ours']
    header += [f'{NAMES[name]} ours' for name in EXTRA_CONTROLLERS]
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for metric, label in metrics:
        cells = [label]
        for name in PAPER_CONTROLLERS:
            mine = select(rows, table=table, reading=reading, controller=name)
            cells += [_paper((table, name), metric), _cell(mine, metric)]
        for name in EXTRA_CONTROLLERS:
            cells.append(_cell(select(rows, table=table, reading=reading, controller=name),
                               metric))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _table4(rows, reading):
    lines = ['| Metric | scenario | friction: paper (ADAMS) | friction: ours | frictionless: '
             'paper | frictionless: ours |', '|---|---|---|---|---|---|']
    for scenario in ('nominal', 'disturbed'):
        for metric, label in TABLE2_METRICS + EXTRA_METRICS[:2]:
            wet = select(rows, table='table4', reading=reading, scenario=scenario, friction=True)
            dry = select(rows, table='table4', reading=reading, scenario=scenario,
                         friction=False)
            paper_wet = _paper(('table4', 'friction'), metric) if scenario == 'nominal' else '-'
            paper_dry = (_paper(('table4', 'frictionless'), metric) if scenario == 'nominal'
                         else '-')
            lines.append(f'| {label} | {scenario} | {paper_wet} | {_cell(wet, metric)} | '
                         f'{paper_dry} | {_cell(dry, metric)} |')
    return '\n'.join(lines)


def _neuron_table(rows, reading):
    lines = ['| H | init | Max abs(e1), 2-10 s (deg) | RMS e1 (deg) | settling (s) | '
             'peak abs(u) (N m) | TV of u (N m) |', '|---|---|---|---|---|---|---|']
    for init in INITS:
        for hidden in NEURON_COUNTS:
            row = select(rows, table='neurons', reading=reading, hidden_neurons=hidden,
                         init=init)
            cells = [_cell(row, m) for m in ('max_e1_2_10_deg', 'rms_e1_deg',
                                             'settling_time_s', 'peak_u_nm', 'tv_u')]
            lines.append(f'| {hidden} | {init} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _other_readings(rows, readings):
    lines = ['| reading | controller | Table 2: RMS e1 (deg) | Table 2: settling (s) | '
             'Table 3: RMS e1 (deg) | Table 3: Max abs(e1), 5-10 s (deg) |',
             '|---|---|---|---|---|---|']
    for reading in readings:
        for name in PAPER_CONTROLLERS + EXTRA_CONTROLLERS:
            nominal = select(rows, table='table2', reading=reading, controller=name)
            disturbed = select(rows, table='table3', reading=reading, controller=name)
            lines.append(f'| {reading} | {NAMES[name]} | {_cell(nominal, "rms_e1_deg")} | '
                         f'{_cell(nominal, "settling_time_s")} | '
                         f'{_cell(disturbed, "rms_e1_deg")} | '
                         f'{_cell(disturbed, "max_e1_5_10_deg")} |')
    return '\n'.join(lines)


def _eigen_table(eigen):
    lines = ['| reading | ' + ' | '.join(NAMES[n] for n in EIGEN_CONTROLLERS) + ' |',
             '|---|' + '---|' * len(EIGEN_CONTROLLERS)]
    for reading, worst in eigen.items():
        cells = [f'{worst[name]:+.3f}' + (' (unstable)' if worst[name] > 1e-9 else '')
                 for name in EIGEN_CONTROLLERS]
        lines.append(f'| {reading} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _pulse_conclusion(rows, reading):
    fallen = [NAMES[n] for n in PAPER_CONTROLLERS
              if select(rows, table='table3', reading=reading, controller=n)
              and select(rows, table='table3', reading=reading, controller=n)[0]['fell']]
    if not fallen:
        return "Every controller of Table 3 survives the paper's pulse."
    return (f'{" and ".join(fallen)} cannot catch the paper\'s pulse on this plant, so Table 3 '
            'reports them as fallen where the paper gives RMS values: the pulse is larger than '
            'what their feedback gains can absorb.')


def _reading_conclusion(falls, readings):
    default, others = readings[0], readings[1:]
    if not falls[default] and all(falls[r] for r in others):
        return ('Only under the default reading do all three controllers of Table 2 balance, as '
                'the paper reports they do, so the comparison tables use it; the other '
                'readings are listed further down. Where a baseline is linearly stable and '
                'still falls, 30 deg lies outside its region of attraction.')
    return ('The readings do not single out one plant on which all three controllers of '
            'Table 2 balance; the comparison tables use the default reading.')


def _evidence(rows, evidence, readings):
    reading = readings[0]
    paragraphs = []

    # 1. Readings and the baselines.
    falls = {r: [NAMES[n] for n in PAPER_CONTROLLERS
                 if select(rows, table='table2', reading=r, controller=n)
                 and select(rows, table='table2', reading=r, controller=n)[0]['fell']]
             for r in readings}
    fall_text = '; '.join(f'{r}: {", ".join(v) if v else "none"}' for r, v in falls.items())
    paragraphs.append(
        '**Which reading of Table 1.** The paper gives no I0 or J1 and does not say what l1 '
        'is (docs/model.md, "Readings of Table 1"). The controllers that fall from 30 deg with '
        'their '
        f'published gains, by reading: {fall_text}. The largest real part of the closed-loop '
        "eigenvalues of the upright linearisation under each controller's linear part (its "
        'networks at their zero initial weights):\n\n' + _eigen_table(evidence['eigen'])
        + '\n\n'
        + _reading_conclusion(falls, readings))

    # 2. Convergence speed of the dual ANN.
    paper_rate = math.log(PAPER[('table2', 'dual_ann')]['max_e1_2_10_deg']
                          / PAPER[('table2', 'dual_ann')]['max_e1_5_10_deg']) / 3.0
    rates = [f'{r} {rate:.2f}/s' for r, rate in evidence['decay_rate'].items()
             if rate is not None]
    paragraphs.append(
        "**The dual ANN converges more slowly than printed.** The paper's two maxima of "
        f'Table 2 (0.0013 deg after 2 s, 7.5e-9 deg after 5 s) imply that |e1| decays at '
        f'{paper_rate:.2f}/s between 2 and 5 s. Our runs decay at (log-linear fit of the '
        f'running maximum of |q1| on 2-10 s): {", ".join(rates)}. The maxima after 2 and 5 s '
        'follow from that rate and from the size of the error at 2 s, so they differ from the '
        'paper by orders of magnitude while the transient (RMS, settling) differs by tens of '
        'per cent. The rate is a property of the closed loop, which depends on the I0 and J1 '
        'the paper does not give; no gain was changed to approach the printed numbers. The '
        'settling time is measured with the band stated in '
        '`furuta_ros.core.metrics.settling_time` (2 % of the initial 30 deg, +-0.6 deg).')

    # 3. The disturbance.
    d, kick, survive = evidence['m22'], evidence['kick_radps'], evidence['survivable_pulse_nm']
    survive_text = ', '.join(
        f'{NAMES[n]} {"none" if v is None else f"{v:.3f} N m"}' for n, v in survive.items())
    paragraphs.append(
        "**The 0.5 N m pulse.** On the default reading the pendulum joint's inertia is small "
        f'(M22 = {d:.5f} kg m^2): 0.5 N m for 0.1 s, with the arm free, would give the '
        f'pendulum {kick:.2f} rad/s by itself. The largest pulse of 0.1 s (started at '
        f'{DISTURBANCE.start_s:g} s) after which each controller still balances, by '
        f'bisection: {survive_text}. ' + _pulse_conclusion(rows, reading))

    # 4. Oscillation compensation (Figs. 8-9).
    tv = {n: select(rows, table='table2', reading=reading, controller=n) for n in
          ('dual_ann', 'sign', 'shl')}
    if all(v and not v[0]['fell'] for v in tv.values()):
        paragraphs.append(
            '**Oscillation compensation (section 4.4).** Total variation of u over 10 s: '
            f'dual ANN {fmt(tv["dual_ann"][0]["tv_u"])} N m, U2 with sign(r) '
            f'{fmt(tv["sign"][0]["tv_u"])} N m (chattering at every sample), SHL without '
            f'U_cor {fmt(tv["shl"][0]["tv_u"])} N m; max |e1| on 5-10 s: '
            f'{fmt(tv["dual_ann"][0]["max_e1_5_10_deg"])}, '
            f'{fmt(tv["sign"][0]["max_e1_5_10_deg"])} and '
            f'{fmt(tv["shl"][0]["max_e1_5_10_deg"])} deg. The paper\'s qualitative claim (the '
            'tanh corrective network removes the chattering of sign(r) at a comparable error) '
            'holds; see the other readings for a case where U_cor also removes a sustained '
            'oscillation that the SHL alone leaves.')

    # 5. Hidden neurons.
    spread_zero, _ = evidence['column_spread']['zero']
    spread_start = evidence['column_spread']['random_start'][0]
    spread_random, size_random = evidence['column_spread']['random']
    change = evidence['largest_relative_change']
    paragraphs.append(
        '**Hidden neurons (section 4.5).** With W = V = 0 every hidden neuron receives the '
        'same update forever: after the 10 s run the largest difference between two columns '
        f'of V is {spread_zero:.1e}. The network is then one neuron whose output is multiplied '
        'by H, so 3, 7 and 11 neurons differ only in that gain (larger H: larger peak torque '
        'and total variation). Seeded random initial weights (uniform in +-0.1) start with '
        f'columns {spread_start:.3g} apart, but the e-modification leak k |r| V forgets the '
        f'initial weights: after 10 s the columns are {spread_random:.2g} apart (largest weight '
        f'{size_random:.3g}), so the symmetric solution attracts the random one and the metrics '
        f'of the two initialisations differ by at most {100 * change:.2g} % (relative, over '
        'the rows of the table). The study measures the output gain H, not the approximation '
        'power of H neurons.')

    # 6. Friction.
    wet = select(rows, table='table4', reading=reading, scenario='nominal', friction=True)
    dry = select(rows, table='table4', reading=reading, scenario='nominal', friction=False)
    if wet and dry and not wet[0]['fell'] and not dry[0]['fell']:
        paragraphs.append(
            '**Friction (Table 4).** With the ADAMS friction as this project reads it '
            '(`config/friction_adams.yaml`), RMS e1 is '
            f'{fmt(wet[0]["rms_e1_deg"])} deg against {fmt(dry[0]["rms_e1_deg"])} deg '
            'frictionless (paper: 2.6178 vs 1.9126), and the settling time '
            f'{fmt(wet[0]["settling_time_s"])} s against {fmt(dry[0]["settling_time_s"])} s. '
            'Viscous friction damps the residual motion, so our max |e1| after 5 s is smaller '
            "with friction; the paper's larger ADAMS value (0.037 deg) suggests stiction "
            "holding the pendulum off upright, which the paper's unstated units make "
            'impossible to reproduce exactly.')

    # 7. Arm angle.
    lqr = select(rows, table='table2', reading=reading, controller='lqr')
    new = select(rows, table='table2', reading=reading, controller='dual_ann')
    if lqr and new and not new[0]['fell']:
        paragraphs.append(
            '**The arm angle is not regulated.** r of eq. (10) contains the arm rate but not '
            f'the arm angle: the dual ANN ends with q0 = {fmt(new[0]["final_q0_deg"])} deg '
            'and arm rate near zero, whereas LQR, which weighs q0, returns it to '
            f'{fmt(lqr[0]["final_q0_deg"])} deg. After the disturbance the arm travels further '
            '(Table 3, final q0).')

    # 8. ERRATA 4.
    fall = evidence['printed_sign_fall_s']
    paragraphs.append(
        '**The printed sign (ERRATA 4).** Eq. (34) with the printed sign, u = +(W^T sigma + '
        'Kv r + B Z), on the plant built from M, C, G: the pendulum falls at '
        f'{"t = %.3f s" % fall if fall is not None else "(it did not fall)"}. All runs above '
        'use the corrected sign.')
    return '\n\n'.join(paragraphs)


def _graph_section(rows):
    graph = [row for row in rows if row['table'].startswith('graph_')]
    if not graph:
        return ''
    lines = ['## Through the ROS 2 graph', '',
             'Tables 2 and 3 again, each run as four processes (plant_simulator, controller, '
             'disturbance_injector, recorder) over DDS; the numbers are the analysis of each '
             'recorded bag (`bags/<mode>_<scenario>_<controller>`, rosbag2 MCAP layout, '
             'open them in Foxglove or replay them). '
             '"deviation" is the largest |q(graph) - q(offline)| over the run. In lockstep the '
             'graph computes what the offline simulator computes; in realtime a command that '
             'misses its 1 ms tick is applied one period late (zero-order hold), so the runs '
             'differ by the timing of this machine.', '',
             '| mode | scenario | controller | RMS e1 graph (deg) | RMS e1 offline (deg) | '
             'deviation (rad) | states / commands | states published / recorded | '
             'commands published / recorded | served in time | '
             'loop rate (Hz) |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for row in graph:
        offline = select(rows, table=row['of_table'], reading=row['reading'],
                         controller=row['controller'])
        served = row.get('served_fraction')
        rate = row.get('loop_rate_hz')
        lines.append(
            f'| {row["table"][6:]} | {row["scenario"]} | {NAMES[row["controller"]]} | '
            f'{_cell([row], "rms_e1_deg")} | {_cell(offline, "rms_e1_deg")} | '
            f'{fmt(row["max_deviation_from_offline_rad"])} | {row["states"]} / '
            f'{row["commands"]} | {_published_recorded(row, STATE_TOPIC)} | '
            f'{_published_recorded(row, COMMAND_TOPIC)} | '
            f'{"-" if served is None else f"{100 * served:.1f} %"} | '
            f'{"-" if rate is None else f"{rate:.0f}"} |')
    return '\n'.join(lines) + '\n\n'


def _published_recorded(row, topic):
    """Return 'published / recorded' of one topic of a graph run, marked where they differ."""
    published = row.get('published', {}).get(topic)
    recorded = row['bag_messages'].get(topic, 0)
    cell = f'{"-" if published is None else published} / {recorded}'
    return cell if published == recorded else f'{cell} **lost**'


def write_report(rows, evidence, readings, figure_files, path):
    """Write the Markdown report to ``path`` (``evidence``: evidence.paper_evidence)."""
    reading = readings[0]
    plant = PlantParams.load(f'plant_{reading}.yaml')
    figures = '\n'.join(f'![{os.path.basename(f)}]({os.path.basename(f)})'
                        for f in figure_files)
    text = f"""# The paper's experiments, reproduced offline

Generated by `furuta-ros experiment paper`. Plant: eq. (1) built from M, C, G (ERRATA 1), RK4 at
1 kHz with zero-order hold; controller at 1 kHz; from q1 = 30 deg at rest, 10 s. Reading of
Table 1 in the comparison tables: **{reading}** (I0 = {plant.arm_inertia_kgm2:.6g} kg m^2,
l1 = {plant.pendulum_com_m:g} m, J1 = {plant.pendulum_inertia_kgm2:.6g} kg m^2).
Sign of (34): corrected (ERRATA 4). Disturbance: {DISTURBANCE.torque_nm:g} N m on the pendulum
joint for {DISTURBANCE.duration_s:g} s from t = {DISTURBANCE.start_s:g} s. A run whose |q1| exceeds
90 deg is reported as fallen, with the time, not as numbers. "paper" columns are the paper's
Tables 2-4; "ours" are this run's. Nothing was tuned to approach the paper's numbers.

## Table 2: from 30 deg, no disturbance

{_table2(rows, reading)}

## Table 3: with the 0.5 N m, 0.1 s pulse on the pendulum

{_table2(rows, reading, 'table3', (('rms_e1_deg', 'RMS e1 (deg)'),
                                   ('max_e1_5_10_deg', 'Max abs(e1) (deg), 5 < t < 10'),
                                   ('settling_time_s', 'Settling time (s)'))
                                  + EXTRA_METRICS)}

## Table 4: dual ANN, frictionless vs the ADAMS friction model

{_table4(rows, reading)}

## Section 4.5: hidden neurons, zero and seeded random initial weights

{_neuron_table(rows, reading)}

## Every reading

{_other_readings(rows, readings)}

{_graph_section(rows)}## Why our numbers differ from the paper's

{_evidence(rows, evidence, readings)}

## Figures ({reading})

{figures}
"""
    with open(path, 'w', encoding='utf-8') as handle:
        handle.write(text)
