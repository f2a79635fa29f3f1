"""
Batched closed-loop runs: N plants at once, vectorised across runs in numpy.

The maths is the single-run simulator's (furuta_ros.core.simulate), one array axis wider:
``accelerations_sc`` already works on arrays, so ``rk4_step_batch`` is ``rk4_step`` with
per-run constants and viscous friction, and a run's numbers equal the single-run simulator's
for the same plant (test/test_batch.py). Batched controllers: every one of the project's, LQR
(designed on the nominal plant, as a real one would be), the dual ANN with its variants sign and
shl, Moreno and Sicard; ``batched`` gives the batched form of a single-run controller.
"""

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from .metrics import SETTLING_BAND
from .plant import accelerations_sc, FrictionParams

DRAWN = ('arm_mass_kg', 'arm_length_m', 'arm_inertia_kgm2', 'pendulum_mass_kg',
         'pendulum_com_m', 'pendulum_inertia_kgm2')


def draw_plants(nominal, count, seed=0, spread=0.2, max_viscous=0.01):
    """
    Return ``count`` PlantParams drawn around ``nominal`` (seeded).

    Masses, lengths and inertias uniform within +-``spread``; viscous friction of each joint
    uniform in [0, ``max_viscous``] N m s/rad.
    """
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(count):
        scaled = {name: getattr(nominal, name) * rng.uniform(1.0 - spread, 1.0 + spread)
                  for name in DRAWN}
        friction = FrictionParams(viscous_nms_per_rad=tuple(rng.uniform(0.0, max_viscous, 2)))
        plants.append(replace(nominal, friction=friction, **scaled))
    return plants


@dataclass(frozen=True)
class BatchPlants:
    """
    N plants: lumped constants ``k`` (5, N) as PlantParams.k, viscous friction (2, N) N m s/rad.

    Build from PlantParams with :meth:`of`.
    """

    k: np.ndarray
    viscous: np.ndarray

    @classmethod
    def of(cls, plants):
        """Stack PlantParams (viscous friction only: Coulomb terms are not batched yet)."""
        k = np.array([p.k for p in plants], dtype=float).T
        viscous = np.zeros((2, len(plants)))
        for i, p in enumerate(plants):
            if p.friction is not None:
                f = p.friction
                if any(f.coulomb_static_nm) or any(f.coulomb_dynamic_nm):
                    raise ValueError('batched runs take viscous friction only')
                viscous[:, i] = f.viscous_nms_per_rad
        return cls(k, viscous)

    @property
    def size(self):
        """Return N."""
        return self.k.shape[1]


def _accelerations(plants, q1, v0, v1, tau0, tau1):
    b0, b1 = plants.viscous
    return accelerations_sc(plants.k, np.sin(q1), np.cos(q1), v0, v1, tau0 - b0 * v0,
                            tau1 - b1 * v1)


def rk4_step_batch(plants, x, tau0, tau1, h):
    """Advance every run's state ``x`` (N, 4) by ``h`` under constant torques; return (N, 4)."""
    q0, q1, v0, v1 = x.T
    a0, a1 = _accelerations(plants, q1, v0, v1, tau0, tau1)
    q1b, v0b, v1b = q1 + 0.5 * h * v1, v0 + 0.5 * h * a0, v1 + 0.5 * h * a1
    b0, b1 = _accelerations(plants, q1b, v0b, v1b, tau0, tau1)
    q1c, v0c, v1c = q1 + 0.5 * h * v1b, v0 + 0.5 * h * b0, v1 + 0.5 * h * b1
    c0, c1 = _accelerations(plants, q1c, v0c, v1c, tau0, tau1)
    q1d, v0d, v1d = q1 + h * v1c, v0 + h * c0, v1 + h * c1
    d0, d1 = _accelerations(plants, q1d, v0d, v1d, tau0, tau1)
    sixth = h / 6.0
    return np.stack((q0 + sixth * (v0 + 2.0 * (v0b + v0c) + v0d),
                     q1 + sixth * (v1 + 2.0 * (v1b + v1c) + v1d),
                     v0 + sixth * (a0 + 2.0 * (b0 + c0) + d0),
                     v1 + sixth * (a1 + 2.0 * (b1 + c1) + d1)), axis=1)


class BatchLQR:
    """u = -K x for every run, K from the nominal plant (``LQR.gain``); the single-run sum."""

    def __init__(self, gain):
        self.g = tuple(float(g) for g in gain)

    def reset(self, n):
        """Prepare for ``n`` runs (LQR has no state)."""

    def step(self, dt_s, x):
        """Return the torques (N,) for the states ``x`` (N, 4)."""
        g0, g1, g2, g3 = self.g
        return -(g0 * x[:, 0] + g1 * x[:, 1] + g2 * x[:, 2] + g3 * x[:, 3])


class BatchTwoLayerNN:
    """
    TwoLayerNN (controllers.neural) for N runs: V (N, H, n) by hidden neuron, W (N, H).

    The same law (25) and order of operations, on arrays with a run axis.
    """

    def __init__(self, single):
        self.single = single

    def reset(self, n):
        """Start ``n`` runs from the single network's current (initial) weights."""
        self.v = np.tile(np.array(self.single._v, dtype=float), (n, 1, 1))
        self.w = np.tile(np.array(self.single._w, dtype=float), (n, 1))
        self.sigma = None

    def output(self, inputs):
        """Return ``W^T sigma(V^T x)`` (N,) for the inputs (N, n); keep sigma for adapt."""
        z = np.clip(np.einsum('nhi,ni->nh', self.v, inputs), -60.0, 60.0)
        self.sigma = 1.0 / (1.0 + np.exp(-z))
        return np.sum(self.w * self.sigma, axis=1)

    def adapt(self, inputs, r, dt_s):
        """Advance every run's weights one period (TwoLayerNN.adapt)."""
        shl, sigma = self.single, self.sigma
        leak = shl.k * np.abs(r)
        gain_v = _leak_factor(shl.f_v * leak * dt_s) * dt_s * shl.f_v
        gain_w = _leak_factor(shl.f_w * leak * dt_s) * dt_s * shl.f_w
        keep_v, keep_w = 1.0 - gain_v * leak, 1.0 - gain_w * leak
        g = (gain_v * r)[:, None] * self.w * sigma * (1.0 - sigma)  # (N, H)
        self.v = keep_v[:, None, None] * self.v + g[:, :, None] * inputs[:, None, :]
        self.w = keep_w[:, None] * self.w + (gain_w * r)[:, None] * sigma


def _regressor(q0, q1, dq0, dq1):
    """Return the baselines' regressor [e_a, e_p, de_a, de_p, 1] as (N, 5)."""
    return np.stack((-q0, -q1, -dq0, -dq1, np.ones_like(q0)), axis=1)


class BatchDualANN:
    """
    The dual ANN of eq. (34) and its variants sign (48) and shl for N runs, from a DualANN.

    The same laws and the same order of operations as furuta_ros.core.controllers.dual_ann and
    .neural, on arrays with a run axis: the network (BatchTwoLayerNN), B and alpha (N,) and
    (N, 2), the e1 delay line (D + 1, N), the arm-acceleration filter (N,). Every run starts
    from the DualANN's initial weights.
    """

    def __init__(self, single):
        self.single = single
        self.shl = BatchTwoLayerNN(single.shl)

    def reset(self, n):
        """Start ``n`` runs from the single controller's initial state."""
        c = self.single
        c.reset()
        self.shl.reset(n)
        self.b = np.full(n, c.cor.b)
        self.alpha = np.tile(np.array(c.cor.alpha, dtype=float), (n, 1))
        self.line = None
        self.filled = 0
        self.last_dq0 = None
        self.ddq0_hat = np.zeros(n)

    def _arm_acceleration(self, dt_s, dq0):
        if self.last_dq0 is None:
            self.last_dq0 = dq0.copy()
            return self.ddq0_hat
        raw = (dq0 - self.last_dq0) / dt_s
        self.last_dq0 = dq0.copy()
        tau = self.single.accel_filter_tau_s
        self.ddq0_hat = self.ddq0_hat + dt_s / (tau + dt_s) * (raw - self.ddq0_hat)
        return self.ddq0_hat

    def _delayed(self, e1):
        depth = self.single.delay_samples + 1
        if self.line is None:
            self.line = np.empty((depth, e1.size))
        # The deque of the single controller: its oldest sample, repeated until it has filled.
        self.line = np.roll(self.line, -1, axis=0)
        self.line[-1] = e1
        self.filled = min(self.filled + 1, depth)
        return self.line[depth - self.filled]

    def step(self, dt_s, x):
        """Return the torques (N,) for the states ``x`` (N, 4), and adapt every run."""
        c = self.single
        q0, q1, dq0, dq1 = x.T
        e1, de1, de0 = -q1, -dq1, c.arm_setpoint_rate - dq0
        dde0 = -self._arm_acceleration(dt_s, dq0)
        e1_delay = self._delayed(e1)
        r = c.arm_rate_weight * de0 + de1 + c.lam * e1 + c.arm_lambda * (c.arm_setpoint - q0)
        r_e = de1 + c.delta * e1
        inputs = np.stack((e1, de1, e1_delay, de0, dde0), axis=1)  # (N, 5)
        nn = self.shl.output(inputs)
        if c.corrective == 'tanh':
            zc = np.tanh(self.alpha[:, 0] * e1 + self.alpha[:, 1] * de1)
            u_cor = self.b * zc
        elif c.corrective == 'sign':
            u_cor = c.sign_gain * np.sign(r)
        else:
            u_cor = 0.0
        u = c.torque_scale * c.output_sign * ((nn + c.kv * r) + u_cor)
        self.shl.adapt(inputs, r, dt_s)
        if c.corrective == 'tanh':
            self._adapt_cor(c.cor, e1, de1, r_e, zc, dt_s)
        return u

    def _adapt_cor(self, cor, e1, de1, r_e, zc, dt_s):
        drive = r_e * self.b * (1.0 - zc * zc)
        leak = cor.k_alpha * np.abs(r_e)
        alpha_bar0 = cor.p / (np.abs(e1) + cor.eps)
        gain = _leak_factor(cor.f_alpha * leak * dt_s) * dt_s * cor.f_alpha
        a0, a1 = self.alpha[:, 0], self.alpha[:, 1]
        self.alpha = np.stack((a0 + gain * (e1 * drive + leak * (alpha_bar0 - a0)),
                               a1 + gain * (de1 * drive + leak * (1.0 - a1))), axis=1)
        self.b = self.b + dt_s * cor.f_b * zc * r_e


class _BatchBaseline:
    """A baseline of section 4.1 for N runs: its network, and its law in ``_torque``."""

    def __init__(self, single):
        self.single = single
        self.nn = BatchTwoLayerNN(single.nn)

    def reset(self, n):
        """Start ``n`` runs from the single controller's initial weights."""
        self.single.reset()
        self.nn.reset(n)

    def step(self, dt_s, x):
        """Return the torques (N,) for the states ``x`` (N, 4), and adapt every run."""
        q0, q1, dq0, dq1 = x.T
        surface = self._surface(q0, q1, dq0, dq1)
        inputs = _regressor(q0, q1, dq0, dq1)
        u = self._torque(self.nn.output(inputs), surface)
        self.nn.adapt(inputs, surface, dt_s)
        return self.single.torque_scale * u


class BatchMoreno(_BatchBaseline):
    """Moreno-Valenzuela's law (41)-(42) for N runs, from a Moreno (baselines.py)."""

    def _surface(self, q0, q1, dq0, dq1):
        c = self.single
        return c.arm_rate_weight * (-dq0 - c.delta1 * q0) - dq1 - c.delta2 * q1

    def _torque(self, nn, y):
        c = self.single
        return -(nn + c.kp * y + c.delta * np.sign(y))


class BatchSicard(_BatchBaseline):
    """Chaoui and Sicard's law (43)-(44) for N runs, from a Sicard (baselines.py)."""

    def _surface(self, q0, q1, dq0, dq1):
        c = self.single
        return (1.0 - c.lam) * (-dq0 - c.psi1 * q0) + c.lam * (-dq1 - c.psi2 * q1)

    def _torque(self, nn, s):
        return -(nn + self.single.kd * s)


def batched(single):
    """Return the batched form of a single-run controller (LQR, DualANN, Moreno, Sicard)."""
    from .controllers import DualANN, LQR, Moreno, Sicard
    if isinstance(single, LQR):
        return BatchLQR(single.torque_scale * single.gain)
    for kind, batch in ((DualANN, BatchDualANN), (Moreno, BatchMoreno), (Sicard, BatchSicard)):
        if isinstance(single, kind):
            return batch(single)
    raise TypeError(f'no batched form of {type(single).__name__}')


def _leak_factor(a):
    """Return the single-run leak_factor on arrays: (1 - exp(-a)) / a, 1 below 1e-12."""
    small = a < 1e-12
    safe = np.where(small, 1.0, a)
    return np.where(small, 1.0, -np.expm1(-safe) / safe)


@dataclass(frozen=True)
class BatchConditions:
    """
    What differs between runs besides the plant: measurement delay, sensor noise, a pulse.

    :param delays: (N,) ints, periods of measurement delay of each run (the single-run
        Scenario.measurement_delay_steps).
    :param noise_std: (4,) standard deviations of the noise on (q0, q1, dq0, dq1), all runs;
        drawn each period for every run from one generator seeded ``noise_seed``.
    :param pulse_start_s, pulse_torque_nm: (N,) a pendulum pulse of ``pulse_duration_s`` per
        run (torque 0: none), timed in integer nanoseconds as the single-run schedule is.
    """

    delays: Optional[np.ndarray] = None
    noise_std: tuple = (0.0, 0.0, 0.0, 0.0)
    noise_seed: int = 0
    pulse_start_s: Optional[np.ndarray] = None
    pulse_torque_nm: Optional[np.ndarray] = None
    pulse_duration_s: float = 0.1


def simulate_batch(plants, controller, x0, steps, dt_s, max_torque_nm=np.inf, record=False,
                   conditions=None):
    """
    Run a batched controller (BatchLQR, BatchDualANN) on every plant for ``steps`` periods.

    Zero-order hold and sampling as furuta_ros.core.simulate.simulate (no fall limit: a run
    that falls goes on, and its ``max_abs_q1`` says so), under ``conditions`` (BatchConditions;
    none: the paper's, no delay, no noise, no pulse).

    :param x0: (N, 4) initial states.
    :return: dict of per-run arrays: ``peak_u``, ``max_abs_q1``, ``final`` (N, 4),
        ``rms_e1`` (rad, over the run) and ``settling_s`` (the 2 % settling time of q1 as
        furuta_ros.core.metrics.settling_time computes it; NaN if not settled); and
        ``states`` (steps + 1, N, 4), ``u`` (steps + 1, N), ``noise`` (steps + 1, N, 4) if
        ``record``.
    """
    x = np.array(x0, dtype=float)
    n = x.shape[0]
    zeros = np.zeros(n)
    conditions = conditions or BatchConditions()
    delays = np.zeros(n, dtype=int) if conditions.delays is None else np.asarray(
        conditions.delays, dtype=int)
    depth = int(delays.max()) + 1
    history = np.empty((depth, n, 4))
    std = np.asarray(conditions.noise_std, dtype=float)
    rng = np.random.default_rng(conditions.noise_seed) if np.any(std) else None
    pulse = _pulse_windows(conditions, n)
    controller.reset(n)
    peak_u, max_q1 = zeros.copy(), np.abs(x[:, 1])
    states = np.empty((steps + 1, n, 4)) if record else None
    u_log = np.empty((steps + 1, n)) if record else None
    noise_log = np.zeros((steps + 1, n, 4)) if record else None
    runs = np.arange(n)
    period_ns = int(round(dt_s * 1e9))
    band = SETTLING_BAND * np.abs(x[:, 1])
    sum_q1_sq, last_outside = zeros.copy(), np.full(n, -1)
    for k in range(steps + 1):
        history[k % depth] = x
        sum_q1_sq += x[:, 1] * x[:, 1]
        last_outside[np.abs(x[:, 1]) > band] = k
        old = k - delays
        seen = np.where((old >= 0)[:, None], history[old % depth, runs], x0)
        if rng is not None:
            noise = rng.normal(0.0, 1.0, (n, 4)) * std
            seen = seen + noise
            if record:
                noise_log[k] = noise
        u = np.clip(controller.step(dt_s, seen), -max_torque_nm, max_torque_nm)
        if record:
            states[k], u_log[k] = x, u
        np.maximum(peak_u, np.abs(u), out=peak_u)
        np.maximum(max_q1, np.abs(x[:, 1]), out=max_q1)
        if k < steps:
            tau1 = zeros if pulse is None else np.where(
                (pulse[0] <= k * period_ns) & (k * period_ns < pulse[1]), pulse[2], 0.0)
            x = rk4_step_batch(plants, x, u, tau1, dt_s)
    settled = (last_outside < steps) & (band > 0.0)
    result = {'peak_u': peak_u, 'max_abs_q1': max_q1, 'final': x,
              'rms_e1': np.sqrt(sum_q1_sq / (steps + 1)),
              'settling_s': np.where(settled, (last_outside + 1) * dt_s, np.nan)}
    if record:
        result.update(states=states, u=u_log, noise=noise_log)
    return result


def _pulse_windows(conditions, n):
    """Return (start_ns, end_ns, torque) arrays of the runs' pulses, or None."""
    if conditions.pulse_start_s is None:
        return None
    start = np.asarray([int(round(t * 1e9)) for t in conditions.pulse_start_s])
    end = np.asarray([int(round((t + conditions.pulse_duration_s) * 1e9))
                      for t in conditions.pulse_start_s])
    torque = np.broadcast_to(np.asarray(conditions.pulse_torque_nm, dtype=float), (n,))
    return start, end, torque


def simulate_lqr_batch(plants, gain, x0, steps, dt_s, max_torque_nm=np.inf, record=False):
    """Run u = -K x (K: the nominal plant's LQR gain) on every plant: simulate_batch."""
    return simulate_batch(plants, BatchLQR(gain), x0, steps, dt_s, max_torque_nm, record)
