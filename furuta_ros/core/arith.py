"""
The elementary operations of the laws, for one run (floats) or for a run axis (numpy arrays).

Every control law (``core.controllers``) and the plant's step (``core.plant.rk4_step``, which
takes numpy's sin and cos for arrays) is written once, in plain arithmetic over values that are
floats for a single run and (N,) arrays for N runs at once (``core.batch``). Arithmetic,
``abs`` and comparisons with constants work on both; what does not (the laws' elementary
functions, the sign, the network's vector algebra) is here, twice: ``SCALAR`` on floats and
Python lists, the 1 kHz path, where a list of seven floats is three times faster than numpy's
per-call overhead; ``Runs(n)`` on arrays with a leading run axis. Neither holds a law: each
function is an elementary function or one step of the network's linear algebra (its forward
pass, its gradient step, its norms), whose gains come from the law; test/test_batch.py checks
that both give the same numbers run for run.

The network's weights are held as ``V`` by hidden neuron and ``W``: for ``SCALAR`` a list of H
lists of n floats and a list of H floats; for ``Runs`` arrays (N, H, n) and (N, H).
"""

import math
from operator import mul

import numpy as np

LOGIT_CLIP = 60.0  # exp(60) is finite; beyond it the logistic is 0 or 1 to double precision.


def sign(value: float) -> float:
    """Return -1, 0 or +1 as the sign function of eqs. (41) and (48) does; 0 at 0."""
    return 1.0 if value > 0.0 else (-1.0 if value < 0.0 else 0.0)


def leak_factor(a: float) -> float:
    """Return ``phi(a) = (1 - exp(-a)) / a`` for a >= 0 (1 at a = 0)."""
    if a < 1e-12:
        return 1.0
    return -math.expm1(-a) / a


class _Scalar:
    """One run: floats, and the network's weights as Python lists."""

    tanh = staticmethod(math.tanh)
    sign = staticmethod(sign)
    leak_factor = staticmethod(leak_factor)

    @staticmethod
    def full(value: float) -> float:
        """Return a per-run state variable that starts at ``value``."""
        return float(value)

    @staticmethod
    def weights(v: np.ndarray, w: np.ndarray):
        """Return the network's (V by hidden neuron, W) from V (n, H) and W (H,)."""
        return [list(map(float, column)) for column in v.T], list(map(float, w))

    @staticmethod
    def forward(v, w, x):
        """Return (sigma(V^T x), W^T sigma) for the regressor x, the logits clipped."""
        exp, clip = math.exp, LOGIT_CLIP
        sigma = []
        for column in v:  # a loop: faster than comprehensions at this size
            z = sum(map(mul, x, column))
            sigma.append(1.0 / (1.0 + exp(-(clip if z > clip else (-clip if z < -clip else z)))))
        return sigma, sum(map(mul, w, sigma))

    @staticmethod
    def update(v, w, x, sigma, keep_v, step_v, keep_w, step_w):
        """
        Return the weights after one step of their gradient form, ``(V', W')``.

        ``V'_j = keep_v V_j + step_v W_j sigma_j (1 - sigma_j) x`` (by hidden neuron j) and
        ``W' = keep_w W + step_w sigma``: the output error's gradient through the logistic
        layer; the law (controllers.neural) gives keep and step.
        """
        return ([[keep_v * vi + g * xi for vi, xi in zip(column, x)]
                 for column, g in zip(v, [step_v * wj * sj * (1.0 - sj)
                                          for wj, sj in zip(w, sigma)])],
                [keep_w * wj + step_w * sj for wj, sj in zip(w, sigma)])

    @staticmethod
    def norms(v, w):
        """Return (|W|, the Frobenius norm of V)."""
        hypot = math.hypot
        return hypot(*w), hypot(*[hypot(*column) for column in v])


SCALAR = _Scalar()


class Runs:
    """N runs: (N,) arrays, and the network's weights as (N, H, n) and (N, H) arrays."""

    tanh = staticmethod(np.tanh)
    sign = staticmethod(np.sign)

    def __init__(self, runs: int):
        if runs < 1:
            raise ValueError('a batch needs at least one run')
        self.runs = int(runs)

    @staticmethod
    def leak_factor(a: np.ndarray) -> np.ndarray:
        """Return ``leak_factor`` of each element."""
        small = a < 1e-12
        safe = np.where(small, 1.0, a)
        return np.where(small, 1.0, -np.expm1(-safe) / safe)

    def full(self, value: float) -> np.ndarray:
        """Return a per-run state variable that starts at ``value`` in every run."""
        return np.full(self.runs, float(value))

    def weights(self, v: np.ndarray, w: np.ndarray):
        """Return (V (N, H, n), W (N, H)), every run from V (n, H) and W (H,)."""
        return (np.tile(np.asarray(v, dtype=float).T, (self.runs, 1, 1)),
                np.tile(np.asarray(w, dtype=float), (self.runs, 1)))

    @staticmethod
    def forward(v, w, x):
        """Return (sigma(V^T x) (N, H), W^T sigma (N,)); x: n values, each (N,) or a constant."""
        x = np.stack(np.broadcast_arrays(*x), axis=1)
        z = np.clip(np.einsum('nhi,ni->nh', v, x), -LOGIT_CLIP, LOGIT_CLIP)
        sigma = 1.0 / (1.0 + np.exp(-z))
        return sigma, np.einsum('nh,nh->n', w, sigma)

    @staticmethod
    def update(v, w, x, sigma, keep_v, step_v, keep_w, step_w):
        """Return the weights after one step of their gradient form (SCALAR.update), per run."""
        x = np.stack(np.broadcast_arrays(*x), axis=1)
        g = np.asarray(step_v)[:, None] * w * sigma * (1.0 - sigma)
        return (np.asarray(keep_v)[:, None, None] * v + g[:, :, None] * x[:, None, :],
                np.asarray(keep_w)[:, None] * w + np.asarray(step_w)[:, None] * sigma)

    @staticmethod
    def norms(v, w):
        """Return (|W|, the Frobenius norm of V) of each run."""
        return np.sqrt(np.einsum('nh,nh->n', w, w)), np.sqrt(np.einsum('nhi,nhi->n', v, v))
