"""
The comparison controllers of section 4.1, reconstructed where the paper only sketches them.

Both baselines come from papers that number the joints 1 = arm, 2 = pendulum; (42) and (44) keep
those indices (the paper's own errors are e0, e1). Read so, their published gains give a
stabilising linear part on the default reading; read with 1 = pendulum they never do
(docs/model.md).
Errors are e = q_d - q with zero set-points: ``e_a = -q0``, ``e_p = -q1``.

Neither paper's adaptation law is printed here. The reconstruction, for both: a two-layer
network ``W^T sigma(V^T x)`` on ``x = [e_a, e_p, de_a, de_p, 1]`` (errors, rates and a bias
input, the usual Lewis regressor), tuned by the law (25) of the paper with the controller's own
filtered error in place of r:

- Moreno-Valenzuela et al. 2016, eqs. (41)-(42): ``tau = -(W^T sigma + kp y + delta sign(y))``,
  ``dW = N (sigma y - alpha |y| W)``, ``dV = R (x y W^T sigma' - alpha |y| V)``: the paper's
  alpha = 1, N = 1.05 and R = 8.53 are read as the e-modification gain and the output- and
  input-layer adaptation gains, the only roles three positive constants have in such a law.
- Chaoui and Sicard, eqs. (43)-(44): ``tau = -(tau_NN + kD s)``; "back-propagation minimising s"
  is gradient descent of s^2 / 2 through the network with s as the output error, which is the
  same law with no leak: ``dW = eta sigma s``, ``dV = eta x s W^T sigma'``. The learning rate
  eta is not given; eta = 1 (the unscaled gradient) is the default. (43) is printed with +;
  the sign is corrected as for (34) (ERRATA 4).

Both sliding variables weight the arm and pendulum rates alike (Sicard's lambda = 0.5), which on
the linearised plant needs c > d (eq. (1)'s constants; dual_ann.py, "Arm-rate weight"). For a
plant without it (the QUBE-Servo 2) Moreno gets ``arm_rate_weight`` (not in its paper, 1 by
default) on its arm terms, ``y = rho (de_a + Delta_1 e_a) + de_p + Delta_2 e_p``; Sicard's own
lambda sets the same ratio, rho = (1 - lambda) / lambda.
"""

import math

from .base import Controller
from .neural import TwoLayerNN


def _regressor(q0, q1, dq0, dq1):
    return (-q0, -q1, -dq0, -dq1, 1.0)


class Moreno(Controller):
    """Eqs. (41)-(42), paper's constants as defaults (see module docstring)."""

    name = 'moreno'
    tunable = {'kp': 'kp', 'delta': 'delta', 'delta1': 'delta1', 'delta2': 'delta2',
               'arm_rate_weight': 'arm_rate_weight', 'alpha': 'nn.k', 'n_gain': 'nn.f_w',
               'r_gain': 'nn.f_v'}
    signal_names = ('y', 'nn', 'u', 'w_norm', 'v_norm')

    def __init__(self, dt_s, hidden_neurons=10, kp=1.05, delta=0.035, delta1=3.0, delta2=8.0,
                 alpha=1.0, n_gain=1.05, r_gain=8.53, init='zero', init_seed=0, init_scale=0.1,
                 arm_rate_weight=1.0, max_torque_nm=math.inf, torque_scale=1.0):
        if kp <= 0.0 or delta < 0.0 or delta1 <= 0.0 or delta2 <= 0.0 or arm_rate_weight <= 0.0:
            raise ValueError('kp, delta1, delta2, arm_rate_weight must be > 0 and delta >= 0')
        self.kp, self.delta, self.delta1, self.delta2 = kp, delta, delta1, delta2
        self.arm_rate_weight = float(arm_rate_weight)
        self.nn = TwoLayerNN(5, hidden_neurons, n_gain, r_gain, alpha, init, init_seed,
                             init_scale)
        super().__init__(dt_s, max_torque_nm, torque_scale)

    def _reset(self):
        self.nn.reset(self.ops)

    def _compute(self, dt_s, q0, q1, dq0, dq1):
        y = self.arm_rate_weight * (-dq0 - self.delta1 * q0) - dq1 - self.delta2 * q1
        x = _regressor(q0, q1, dq0, dq1)
        nn = self.nn.output(x)
        u = -(nn + self.kp * y + self.delta * self.ops.sign(y))
        self.nn.adapt(x, y, dt_s)
        self.signals = [y, nn, u, *self.nn.norms()]
        return u


class Sicard(Controller):
    """Eqs. (43)-(44), paper's constants as defaults (see module docstring)."""

    name = 'sicard'
    tunable = {'lam': 'lam', 'psi1': 'psi1', 'psi2': 'psi2', 'kd': 'kd'}
    signal_names = ('s', 'nn', 'u', 'w_norm', 'v_norm')

    def __init__(self, dt_s, hidden_neurons=6, lam=0.5, psi1=20.0, psi2=30.0, kd=1.757,
                 learning_rate=1.0, init='zero', init_seed=0, init_scale=0.1,
                 max_torque_nm=math.inf, torque_scale=1.0):
        if not 0.0 < lam < 1.0:
            raise ValueError('lam must be in (0, 1)')
        if psi1 <= 0.0 or psi2 <= 0.0 or kd <= 0.0:
            raise ValueError('psi1, psi2, kd must be > 0')
        self.lam, self.psi1, self.psi2, self.kd = lam, psi1, psi2, kd
        self.nn = TwoLayerNN(5, hidden_neurons, learning_rate, learning_rate, 0.0, init,
                             init_seed, init_scale)
        super().__init__(dt_s, max_torque_nm, torque_scale)

    def _reset(self):
        self.nn.reset(self.ops)

    def _compute(self, dt_s, q0, q1, dq0, dq1):
        s = ((1.0 - self.lam) * (-dq0 - self.psi1 * q0)
             + self.lam * (-dq1 - self.psi2 * q1))
        x = _regressor(q0, q1, dq0, dq1)
        nn = self.nn.output(x)
        u = -(nn + self.kd * s)
        self.nn.adapt(x, s, dt_s)
        self.signals = [s, nn, u, *self.nn.norms()]
        return u
