"""
Batched closed-loop runs: N plants at once, vectorised across runs in numpy.

Nothing here is a law. The plant's step is ``core.plant.rk4_step`` and the controllers are the
project's own (``core.controllers``): both are written in arithmetic over values that are floats
for one run and (N,) arrays here (core.arith), so each law and each of its options exists once.
``BatchPlants`` gives ``rk4_step`` per-run constants; ``Controller.reset(runs=N)`` gives a
controller N runs' state, every run from its initial one. A run's numbers equal the single-run
simulator's for the same plant (test/test_batch.py). LQR is designed on the nominal plant, as a
real one would be.
"""

from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

from . import disturbance
from .controllers.base import Controller
from .metrics import SETTLING_BAND
from .plant import FrictionParams, PlantParams, rk4_step
from .simulate import Measurement

DRAWN = ('arm_mass_kg', 'arm_length_m', 'arm_inertia_kgm2', 'pendulum_mass_kg',
         'pendulum_com_m', 'pendulum_inertia_kgm2')


def draw_plants(nominal: PlantParams, count: int, seed: int = 0, spread: float = 0.2,
                max_viscous: float = 0.01) -> list:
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
    N plants, as ``rk4_step`` takes them.

    ``k``: the lumped constants, 5 arrays (N,) as PlantParams.k; ``friction``: FrictionParams
    whose pairs hold (N,) arrays, one value per run.

    Build from PlantParams with :meth:`of`.
    """

    k: tuple
    friction: FrictionParams
    reading: str = field(default='batch')

    @classmethod
    def of(cls, plants: Sequence[PlantParams]) -> 'BatchPlants':
        """Stack PlantParams: constants and friction per run (None: frictionless)."""
        k = np.array([p.k for p in plants], dtype=float).T
        # viscous, static, dynamic, stiction speed; each (2 joints, N runs)
        table = np.zeros((4, 2, len(plants)))
        table[3] = FrictionParams.stiction_velocity_radps[0]
        for i, p in enumerate(plants):
            if p.friction is not None:
                f = p.friction
                table[:, :, i] = (f.viscous_nms_per_rad, f.coulomb_static_nm,
                                  f.coulomb_dynamic_nm, f.stiction_velocity_radps)
        if not np.any(table[1:3]):  # viscous only: plant._joint_friction's short path
            return cls(tuple(k), FrictionParams(viscous_nms_per_rad=tuple(table[0])))
        return cls(tuple(k), FrictionParams(*(tuple(row) for row in table)))

    @property
    def size(self) -> int:
        """Return N."""
        return self.k[0].shape[0]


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


def simulate_batch(plants: BatchPlants, controller: Controller, x0: np.ndarray, steps: int,
                   dt_s: float, max_torque_nm: float = np.inf, record: bool = False,
                   conditions: Optional[BatchConditions] = None) -> dict:
    """
    Run ``controller`` (any Controller with ``runs_supported``) on every plant, ``steps`` periods.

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
    x0 = np.array(x0, dtype=float)
    n = x0.shape[0]
    x = tuple(x0.T.copy())
    zeros = np.zeros(n)
    conditions = conditions or BatchConditions()
    delays = np.zeros(n, dtype=int) if conditions.delays is None else conditions.delays
    measurement = Measurement(x0.T, delays, conditions.noise_std, conditions.noise_seed)
    pulse = _pulse_windows(conditions, n)
    controller.reset(runs=n)
    peak_u, max_q1 = zeros.copy(), np.abs(x[1])
    states = np.empty((steps + 1, n, 4)) if record else None
    u_log = np.empty((steps + 1, n)) if record else None
    noise_log = np.zeros((steps + 1, n, 4)) if record else None
    period_ns = int(round(dt_s * 1e9))
    band = SETTLING_BAND * np.abs(x[1])
    sum_q1_sq, last_outside = zeros.copy(), np.full(n, -1)
    for k in range(steps + 1):
        q1 = x[1]
        sum_q1_sq += q1 * q1
        last_outside[np.abs(q1) > band] = k
        seen = measurement.seen(k, x)
        if record and measurement.last_noise is not None:
            noise_log[k] = measurement.last_noise
        u = np.clip(controller.step(k * dt_s, *seen), -max_torque_nm, max_torque_nm)
        if record:
            states[k], u_log[k] = np.stack(x, axis=1), u
        np.maximum(peak_u, np.abs(u), out=peak_u)
        np.maximum(max_q1, np.abs(q1), out=max_q1)
        if k < steps:
            tau1 = zeros if pulse is None else np.where(
                (pulse[0] <= k * period_ns) & (k * period_ns < pulse[1]), pulse[2], 0.0)
            x = rk4_step(plants, x, u, tau1, dt_s)
    settled = (last_outside < steps) & (band > 0.0)
    result = {'peak_u': peak_u, 'max_abs_q1': max_q1, 'final': np.stack(x, axis=1),
              'rms_e1': np.sqrt(sum_q1_sq / (steps + 1)),
              'settling_s': np.where(settled, (last_outside + 1) * dt_s, np.nan)}
    if record:
        result.update(states=states, u=u_log, noise=noise_log)
    return result


def _pulse_windows(conditions, n):
    """
    Return (start_ns, end_ns, torque) arrays of the runs' pulses, or None.

    Each run's pulse is the single run's, ``disturbance.pulse``: its two events, on and off, in
    the same integer nanoseconds.
    """
    if conditions.pulse_start_s is None:
        return None
    torque = np.broadcast_to(np.asarray(conditions.pulse_torque_nm, dtype=float), (n,))
    events = [disturbance.pulse(t, conditions.pulse_duration_s, 1.0) for t in
              conditions.pulse_start_s]
    start, end = (np.asarray([run[i].time_ns for run in events]) for i in (0, 1))
    return start, end, torque
