"""
The dual adaptive neural-network controller of the paper, eq. (34), and its ablations.

Errors (eq. 2, 45) with the set-points of the paper (q1_d = 0 upright, arm rate zero):
``e1 = -q1``, ``de1 = -dq1``, ``de0 = -dq0``, ``dde0 = -ddq0_hat``. Filtered error (10):
``r = de0 + de1 + lambda e1``; corrective error ``r_e = de1 + delta e1`` (32).
Regressor (45): ``x = [e1, de1, e1_delay, de0, dde0]``, where

- ``e1_delay`` is e1 delayed by ``e1_delay_s`` through a causal delay line (the paper does not
  give the delay); before the line has filled, the oldest sample is repeated;
- ``ddq0_hat`` is the arm acceleration estimated causally: backward difference of the measured
  arm rate through a first-order low-pass filter of time constant ``accel_filter_tau_s``.

Control law (34): ``u = s (W^T sigma(V^T x) + Kv r + B Z(alpha^T x_e))``. The paper prints
s = +1. With the correct g1 (ERRATA 1, 3) the input gain of (12) is G = g0 + g1 < 0 near
upright, so s = +1 is positive feedback; s = -1 (``sign_convention: corrected``) is the reading
under which (14)-(40) hold with the positive gain -G, the adaptation laws (25), (32) unchanged
(derivation in docs/errata.md, test in ``test/test_controllers.py``). ``printed`` keeps s = +1.

Two additions, not in the paper, off by default: ``arm_lambda`` = lambda0 > 0 adds the arm
error, so that the arm returns to ``arm_setpoint`` while the pendulum balances, and
``arm_rate_weight`` = rho weights de0: ``r = rho de0 + de1 + lambda e1 + lambda0 (q0_d - q0)``.
The zero dynamics on r = 0 are stable iff rho d < c and 0 < lambda0 < rho lambda (c = m1 l1 L0,
d = J1 + m1 l1^2; the polynomial is plant.surface_zero_dynamics). The paper's form (rho = 1,
lambda0 = 0) leaves a zero root, so the arm drifts, and needs c > d, which the QUBE-Servo 2
lacks (c / d = 0.988): there rho < 1 is what makes the law work at all (docs/model.md, "Arm
regulation" and "QUBE-Servo 2"; test/test_arm_regulation.py, test/test_qube_servo2.py).

Variants: ``corrective='tanh'`` is the paper's controller; ``'sign'`` replaces U_cor by
``sign_gain * sign(r)``, the controller U2 of eq. (48); ``'none'`` drops it (the SHL ablation).
"""

from collections import deque
import math

from .base import Controller
from .neural import CorrectiveNN, TwoLayerNN

SIGN_CONVENTIONS = {'corrected': -1.0, 'printed': 1.0}
N_INPUTS = 5


class DualANN(Controller):
    """
    Eq. (34) with laws (25), (32), (33); see the module docstring for every reading.

    :param hidden_neurons: H of the SHL network (paper: 7).
    :param lam: lambda of (10), 1/s (paper: 10). ``kv``: Kv of (18), N*m*s/rad (paper: 1).
    :param f_w, f_v, k: adaptive gains and e-modification gain of (25) (paper: 100, 50, 1).
    :param f_b, f_alpha, k_alpha: gains of (32) (paper: 5, 2, 1). ``delta``: of r_e (paper: 2).
    :param p, eps: the constants of (33) (not given by the paper).
    :param e1_delay_s: the delay of e1_delay in (45) (not given by the paper).
    :param accel_filter_tau_s: the arm-acceleration estimate's low-pass time constant.
    :param corrective: ``'tanh'`` (34), ``'sign'`` (48) or ``'none'``.
    :param sign_gain: the gain of sign(r) in (48) (paper: 1).
    :param sign_convention: ``'corrected'`` (default) or ``'printed'``.
    :param init, init_seed, init_scale: SHL initial weights (``'zero'`` as printed, or
        ``'random'``).
    """

    name = 'dual_ann'
    tunable = {'lam': 'lam', 'kv': 'kv', 'delta': 'delta', 'sign_gain': 'sign_gain',
               'arm_lambda': 'arm_lambda', 'arm_setpoint': 'arm_setpoint',
               'arm_rate_weight': 'arm_rate_weight',
               'f_w': 'shl.f_w', 'f_v': 'shl.f_v', 'k': 'shl.k', 'f_b': 'cor.f_b',
               'f_alpha': 'cor.f_alpha', 'k_alpha': 'cor.k_alpha', 'p': 'cor.p', 'eps': 'cor.eps'}
    signal_names = ('e1', 'de1', 'e1_delay', 'de0', 'dde0', 'r', 'r_e', 'nn', 'u_star',
                    'u_cor', 'u', 'w_norm', 'v_norm', 'b', 'alpha1', 'alpha2')

    def __init__(self, dt_s, hidden_neurons=7, lam=10.0, kv=1.0, f_w=100.0, f_v=50.0, k=1.0,
                 f_b=5.0, f_alpha=2.0, k_alpha=1.0, delta=2.0, p=0.02, eps=0.01,
                 e1_delay_s=0.01, accel_filter_tau_s=0.005, corrective='tanh', sign_gain=1.0,
                 sign_convention='corrected', init='zero', init_seed=0, init_scale=0.1,
                 arm_lambda=0.0, arm_setpoint=0.0, arm_rate_weight=1.0, max_torque_nm=math.inf,
                 torque_scale=1.0):
        if corrective not in ('tanh', 'sign', 'none'):
            raise ValueError(f"corrective must be 'tanh', 'sign' or 'none', got {corrective!r}")
        if sign_convention not in SIGN_CONVENTIONS:
            raise ValueError(f'sign_convention must be one of {sorted(SIGN_CONVENTIONS)}')
        for label, value in (('lam', lam), ('kv', kv), ('delta', delta), ('p', p),
                             ('eps', eps), ('arm_rate_weight', arm_rate_weight)):
            if not value > 0.0:
                raise ValueError(f'{label} must be > 0')
        if e1_delay_s < 0.0 or accel_filter_tau_s < 0.0:
            raise ValueError('e1_delay_s and accel_filter_tau_s must be >= 0')
        if arm_lambda < 0.0:
            raise ValueError('arm_lambda must be >= 0')
        self.lam, self.kv, self.delta = float(lam), float(kv), float(delta)
        self.arm_lambda, self.arm_setpoint = float(arm_lambda), float(arm_setpoint)
        self.arm_setpoint_rate = 0.0
        self.arm_rate_weight = float(arm_rate_weight)
        self.corrective, self.sign_gain = corrective, float(sign_gain)
        self.sign_convention = sign_convention
        self.output_sign = SIGN_CONVENTIONS[sign_convention]
        self.delay_samples = int(round(e1_delay_s / dt_s))
        self.accel_filter_tau_s = float(accel_filter_tau_s)
        self.shl = TwoLayerNN(N_INPUTS, hidden_neurons, f_w, f_v, k, init, init_seed, init_scale)
        self.cor = CorrectiveNN(f_b, f_alpha, k_alpha, p, eps)
        super().__init__(dt_s, max_torque_nm, torque_scale)

    def _reset(self):
        self.shl.reset(self.ops)
        self.cor.reset(self.ops)
        self._e1_line = deque(maxlen=self.delay_samples + 1)
        self._last_dq0 = None
        self._ddq0_hat = self.ops.full(0.0)

    def _arm_acceleration(self, dt_s, dq0):
        last, self._last_dq0 = self._last_dq0, dq0
        if last is None:
            return self._ddq0_hat
        raw = (dq0 - last) / dt_s
        self._ddq0_hat = (self._ddq0_hat
                          + dt_s / (self.accel_filter_tau_s + dt_s) * (raw - self._ddq0_hat))
        return self._ddq0_hat

    def set_arm_reference(self, q0_d, dq0_d=0.0):
        """Follow q0_d(t) with its rate: e0 = q0_d - q0, de0 = dq0_d - dq0 (needs arm_lambda)."""
        if not self.arm_lambda > 0.0:
            raise ValueError('an arm reference needs arm_lambda > 0 (r as printed has no '
                             'arm error in it)')
        self.arm_setpoint, self.arm_setpoint_rate = float(q0_d), float(dq0_d)

    def _compute(self, dt_s, q0, q1, dq0, dq1):
        e1, de1, de0 = -q1, -dq1, self.arm_setpoint_rate - dq0
        dde0 = -self._arm_acceleration(dt_s, dq0)
        line = self._e1_line
        line.append(e1)
        e1_delay = line[0]
        r = (self.arm_rate_weight * de0 + de1 + self.lam * e1
             + self.arm_lambda * (self.arm_setpoint - q0))
        r_e = de1 + self.delta * e1
        x = (e1, de1, e1_delay, de0, dde0)
        nn = self.shl.output(x)
        u_star = nn + self.kv * r
        if self.corrective == 'tanh':
            u_cor = self.cor.output(e1, de1)
        elif self.corrective == 'sign':
            u_cor = self.sign_gain * self.ops.sign(r)
        else:
            u_cor = 0.0
        u = self.output_sign * (u_star + u_cor)
        self.shl.adapt(x, r, dt_s)
        if self.corrective == 'tanh':
            self.cor.adapt(e1, de1, r_e, dt_s)
        w_norm, v_norm = self.shl.norms()
        cor = self.cor
        self.signals = [e1, de1, e1_delay, de0, dde0, r, r_e, nn, u_star, u_cor, u,
                        w_norm, v_norm, cor.b, cor.alpha[0], cor.alpha[1]]
        return u
