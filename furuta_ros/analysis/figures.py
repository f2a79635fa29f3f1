"""PNG figures like the paper's Figs. 4-11, 13 and 14, from simulation results."""

import os

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from .spec import PAPER_CONTROLLERS, result_for  # noqa: E402

LABELS = {'dual_ann': 'new (dual ANN)', 'moreno': 'Moreno', 'sicard': 'Sicard',
          'sign': 'U2, sign(r) (48)', 'shl': 'SHL, no U_cor', 'lqr': 'LQR'}


def _plot(ax, result, values, label, **style):
    ax.plot(result.t, values, label=label, linewidth=1.0, **style)


def _finish(fig, axes, path, title):
    for ax in np.atleast_1d(axes).ravel():
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc='best')
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _comparison(results, path, title, signal, ylabel, zoom_s=None):
    """One panel of ``signal`` for several runs, and a zoom on the first ``zoom_s`` s."""
    fig, axes = plt.subplots(1, 2 if zoom_s else 1, figsize=(11 if zoom_s else 7, 3.6),
                             squeeze=False)
    for label, result in results:
        if result is None:
            continue
        values = signal(result)
        _plot(axes[0, 0], result, values, label)
        if zoom_s:
            keep = result.t <= zoom_s
            axes[0, 1].plot(result.t[keep], values[keep], label=label, linewidth=1.0)
    for ax in axes[0]:
        ax.set_xlabel('t (s)')
        ax.set_ylabel(ylabel)
    if zoom_s:
        axes[0, 1].set_title(f'first {zoom_s:g} s', fontsize=9)
    return _finish(fig, axes, path, title)


def _q1_deg(result):
    return np.degrees(result.q1)


def _dq0_deg(result):
    return np.degrees(result.state[:, 2])


def _u(result):
    return result.u


def paper_figures(kept, out_dir):
    """
    Write the figures for the kept results of one reading; return their paths.

    :param kept: RunSpec -> SimResult, as collected by ``run_paper``.
    """
    out = []

    def runs(table, names, **extra):
        return [(LABELS[name], result_for(kept, table=table, controller=name, **extra))
                for name in names]

    nominal = runs('table2', PAPER_CONTROLLERS)
    disturbed = runs('table3', PAPER_CONTROLLERS)
    path = os.path.join
    out.append(_comparison(nominal, path(out_dir, 'fig04_pendulum_angle.png'),
                           'Fig. 4: pendulum angle from 30 deg', _q1_deg, 'q1 (deg)', 1.0))
    out.append(_comparison(nominal, path(out_dir, 'fig05a_control_input.png'),
                           'Fig. 5a: control input', _u, 'u (N m)', 1.0))
    out.append(_comparison(nominal, path(out_dir, 'fig05b_arm_velocity.png'),
                           'Fig. 5b: arm angular velocity', _dq0_deg, 'dq0 (deg/s)', 1.0))
    out.append(_comparison(disturbed, path(out_dir, 'fig06_pendulum_disturbance.png'),
                           'Fig. 6: pendulum angle, 0.5 N m for 0.1 s at 5 s', _q1_deg,
                           'q1 (deg)'))
    out.append(_comparison(disturbed, path(out_dir, 'fig07_arm_velocity_disturbance.png'),
                           'Fig. 7: arm velocity with the disturbance', _dq0_deg,
                           'dq0 (deg/s)'))
    variants = runs('table2', ('dual_ann', 'sign', 'shl'))
    out.append(_comparison(variants, path(out_dir, 'fig08_oscillation_angle.png'),
                           'Fig. 8: oscillation compensation, pendulum angle', _q1_deg,
                           'q1 (deg)', 2.0))
    out.append(_comparison(variants, path(out_dir, 'fig09_oscillation_input.png'),
                           'Fig. 9: oscillation compensation, control input', _u, 'u (N m)',
                           2.0))
    neurons = [(f'H = {h}, {init} init',
                result_for(kept, table='neurons', hidden_neurons=h, init=init))
               for init in ('zero', 'random') for h in (3, 7, 11)]
    out.append(_comparison(neurons, path(out_dir, 'fig10_neurons_angle.png'),
                           'Fig. 10: hidden neurons, pendulum angle', _q1_deg, 'q1 (deg)', 1.0))
    out.append(_comparison(neurons, path(out_dir, 'fig11_neurons_input.png'),
                           'Fig. 11: hidden neurons, control input', _u, 'u (N m)', 1.0))
    for scenario, number in (('nominal', '13'), ('disturbed', '14')):
        wet = [(f'{"with" if friction else "without"} ADAMS friction',
                result_for(kept, table='table4', scenario=scenario, friction=friction))
               for friction in (False, True)]
        out.append(_comparison(wet, path(out_dir, f'fig{number}_friction_{scenario}.png'),
                               f'Fig. {number}: friction model vs frictionless ({scenario})',
                               _q1_deg, 'q1 (deg)', 1.0))
    out.append(_internals(result_for(kept, table='table2', controller='dual_ann'),
                          path(out_dir, 'internals_dual_ann.png')))
    return [p for p in out if p]


def _internals(result, path):
    """Plot the dual ANN's internal signals: what a person tuning it looks at."""
    if result is None:
        return None
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    sig = result.signals
    panels = ((axes[0, 0], ('r', 'r_e'), 'filtered errors'),
              (axes[0, 1], ('u_star', 'u_cor', 'nn'), 'U*, U_cor, SHL output (N m)'),
              (axes[1, 0], ('w_norm', 'v_norm'), 'weight norms'),
              (axes[1, 1], ('b', 'alpha1', 'alpha2'), 'corrective network B, alpha'))
    for ax, names, title in panels:
        for name in names:
            ax.plot(result.t, sig[name], label=name, linewidth=1.0)
        ax.set_title(title, fontsize=9)
    for ax in axes[1]:
        ax.set_xlabel('t (s)')
    return _finish(fig, axes, path, 'dual ANN internal signals, nominal run')
