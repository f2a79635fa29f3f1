"""
The two networks of the paper: the SHL approximator (16)-(17), (25); the corrective (29), (32).

Symbols follow the paper. ``x`` (n,) is the regressor, ``V`` (n, H) the input weights V-hat,
``W`` (H,) the output weights W-hat, ``sigma`` the logistic function (46) with derivative (47),
``r`` the filtered error the law is driven by (eq. 10 for the dual ANN, y of eq. 42 for Moreno,
s of eq. 44 for Sicard).

Integration of the adaptation laws. The laws are ODEs in the weights with the signals held over
one control period (zero-order hold, as the controller sees them). Each law has the form
``dw/dt = F (drive - kappa * w)`` with kappa >= 0 (the e-modification leak ``k |r|``). It is
integrated exactly over the period: ``w += phi(F kappa dt) * dt * F (drive - kappa w)``, with
``phi(a) = (1 - exp(-a)) / a`` (phi -> 1 as a -> 0). To first order in dt this is forward Euler
at the controller rate; unlike Euler it keeps the bound the e-modification gives
(``|W| <= max(|W(0)|, 1/k)``) for any period and any finite input, so a large transient cannot
make the discrete weights diverge.
"""

import numpy as np

from ..arith import SCALAR


def initial_weights(n_inputs, n_hidden, init='zero', seed=0, scale=0.1):
    """
    Return (V, W) initial weights.

    :param init: ``'zero'`` (as printed: every hidden neuron then receives the same update
        forever, see docs/errata.md) or ``'random'``: uniform in [-scale, scale] from ``seed``.
    """
    if init == 'zero':
        return np.zeros((n_inputs, n_hidden)), np.zeros(n_hidden)
    if init == 'random':
        rng = np.random.default_rng(seed)
        v = rng.uniform(-scale, scale, size=(n_inputs, n_hidden))
        w = rng.uniform(-scale, scale, size=n_hidden)
        return v, w
    raise ValueError(f"init must be 'zero' or 'random', got {init!r}")


class TwoLayerNN:
    """
    ``f(x) = W^T sigma(V^T x)`` with the e-modification tuning law (25).

    ``dW = Fw (sigma r - k |r| W)``, ``dV = Fv (x r (W^T sigma')  - k |r| V)`` where
    ``sigma' = diag(sigma (1 - sigma))`` is the Jacobian (47). With k = 0 the same law is
    back-propagation of the output error r through the network (the Sicard baseline).

    ``ops`` (core.arith) holds the weights' form: SCALAR (one run, Python lists: at 5 x 7 list
    arithmetic is three times faster than numpy's per-call overhead, and the 1 kHz loop is what
    the speed target is about) or Runs (N runs, arrays with a run axis). ``v`` and ``w`` give
    numpy copies.
    """

    def __init__(self, n_inputs, n_hidden, f_w, f_v, k, init='zero', seed=0, scale=0.1):
        if n_inputs < 1 or n_hidden < 1:
            raise ValueError('a network needs at least one input and one hidden neuron')
        if f_w < 0.0 or f_v < 0.0 or k < 0.0:
            raise ValueError('adaptation gains must be >= 0')
        self.n_inputs, self.n_hidden = int(n_inputs), int(n_hidden)
        self.f_w, self.f_v, self.k = float(f_w), float(f_v), float(k)
        self._init = (init, seed, scale)
        self.reset()

    def reset(self, ops=SCALAR):
        """Restore the initial weights, for one run (SCALAR) or every run of a Runs."""
        self.ops = ops
        self._v, self._w = ops.weights(*initial_weights(self.n_inputs, self.n_hidden,
                                                        *self._init))
        self.sigma = None

    @property
    def v(self):
        """Input weights V-hat (n_inputs, n_hidden), (N, n_inputs, n_hidden) for runs (a copy)."""
        return np.swapaxes(np.array(self._v), -1, -2)

    @property
    def w(self):
        """Output weights W-hat as an (n_hidden,) array, (N, n_hidden) for runs (a copy)."""
        return np.array(self._w)

    def output(self, x):
        """Return ``W^T sigma(V^T x)`` for the regressor x and keep sigma for the update."""
        self.sigma, out = self.ops.forward(self._v, self._w, x)
        return out

    def adapt(self, x, r, dt_s):
        """Advance the weights one period under law (25), signals held (see module doc)."""
        ops = self.ops
        leak = self.k * abs(r)
        gain_v = ops.leak_factor(self.f_v * leak * dt_s) * dt_s * self.f_v
        gain_w = ops.leak_factor(self.f_w * leak * dt_s) * dt_s * self.f_w
        self._v, self._w = ops.update(self._v, self._w, x, self.sigma, 1.0 - gain_v * leak,
                                      gain_v * r, 1.0 - gain_w * leak, gain_w * r)

    def norms(self):
        """Return the Frobenius norms of W and V."""
        return self.ops.norms(self._v, self._w)


class CorrectiveNN:
    """
    The corrective network (29): ``U_cor = B Z(alpha^T x_e)`` with Z = tanh (26), law (32)-(33).

    ``dB = F_B Z r_e``; ``dalpha = F_alpha (x_e r_e B Z' + k_alpha |r_e| (alpha_bar - alpha))``
    with ``alpha_bar = [p / (|e1| + eps), 1]`` and ``Z' = 1 - Z^2``. Eq. (32) writes Z(alpha^T
    x_e) with the ideal alpha, unknown to the controller: the estimate alpha-hat is used, as in
    (29).
    """

    def __init__(self, f_b, f_alpha, k_alpha, p, eps, b0=0.0, alpha0=(0.0, 0.0)):
        self.f_b, self.f_alpha, self.k_alpha = float(f_b), float(f_alpha), float(k_alpha)
        self.p, self.eps = float(p), float(eps)
        self._initial = (float(b0), tuple(float(a) for a in alpha0))
        self.reset()

    def reset(self, ops=SCALAR):
        """Restore the initial B and alpha, for one run (SCALAR) or every run of a Runs."""
        self.ops = ops
        self.b = ops.full(self._initial[0])
        self.alpha = [ops.full(a) for a in self._initial[1]]
        self.z = ops.full(0.0)

    def output(self, e1, de1):
        """Return ``B tanh(alpha^T [e1, de1])`` and keep Z for the update."""
        self.z = self.ops.tanh(self.alpha[0] * e1 + self.alpha[1] * de1)
        return self.b * self.z

    def adapt(self, e1, de1, r_e, dt_s):
        """Advance B and alpha one period under law (32), signals held (see module doc)."""
        z = self.z
        drive = r_e * self.b * (1.0 - z * z)
        leak = self.k_alpha * abs(r_e)
        alpha_bar0 = self.p / (abs(e1) + self.eps)
        gain = self.ops.leak_factor(self.f_alpha * leak * dt_s) * dt_s * self.f_alpha
        a0, a1 = self.alpha
        self.alpha = [a0 + gain * (e1 * drive + leak * (alpha_bar0 - a0)),
                      a1 + gain * (de1 * drive + leak * (1.0 - a1))]
        self.b = self.b + dt_s * self.f_b * z * r_e
