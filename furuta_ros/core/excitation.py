"""
Excitation for system identification: test signals and the laws that apply them safely.

Three experiments (docs/identification.md), each a mode of the controller node so that it runs
through the normal graph on the simulator and on the hardware driver alike:

- ``excitation``: the pendulum hangs and the arm is driven by a multisine, chirp or PRBS torque
  (``ExcitationLaw``). Every signal lies in [-1, 1] and is scaled by ``amplitude_nm``, so the
  commanded torque never exceeds it (plus the optional arm centring). When the arm leaves
  ``arm_limit_rad`` or the pendulum swings further than ``swing_limit_rad`` from hanging, the
  signal pauses (only the centring acts) until both are back inside ``RESUME_FRACTION`` of
  their limits: the robot's cable and end stops see no more than the limits allow.
- free oscillation: the same law with ``signal: none`` and no centring applies 0 N m; the
  plant starts released from an angle (the simulator's initial state, a hand on the robot).
- ``dither``: a balance controller's command plus a small signal (``Dithered``), to validate a
  model in the operating region near upright.

The signal's time is the measurement's stamp less the first one seen: plant time, so that a
lockstep run through the graph and the offline simulator apply the same torques.
"""

from dataclasses import dataclass
import math

import numpy as np

from .contract import wrap_angle
from .controllers.base import Controller

SIGNALS = ('multisine', 'chirp', 'prbs', 'none')
# The pause ends once the arm and the pendulum are back inside this fraction of their limits:
# hysteresis, so that a trajectory grazing a limit does not switch the signal every period.
RESUME_FRACTION = 0.8
# PRBS of order 9: the feedback taps of x^9 + x^5 + 1, a maximal-length sequence of 511 bits.
PRBS_ORDER, PRBS_TAPS = 9, (9, 5)
# The multisine's peak is found on a grid this fine over one period; the margin covers the
# interpolation error of a grid step (a sine's peak moves at most (2 pi f h)^2 / 8 below).
PEAK_GRID_S = 1e-4


@dataclass(frozen=True)
class Signal:
    """
    A test signal of unit peak, a function of time.

    :param kind: multisine, chirp, prbs or none (always 0).
    :param f_min_hz, f_max_hz: the band. A multisine holds the harmonics of 1 / ``period_s``
        spaced logarithmically in it (``components`` of them, with Schroeder's phases, for a
        low crest factor); a chirp sweeps linearly from f_min to f_max over ``period_s`` and
        starts again; a PRBS holds each bit for 1 / f_max_hz.
    :param seed: shifts the PRBS sequence and the multisine's phases, so that repeated
        experiments are not identical.
    """

    kind: str = 'multisine'
    f_min_hz: float = 0.2
    f_max_hz: float = 5.0
    period_s: float = 20.0
    components: int = 12
    seed: int = 0

    def __post_init__(self):
        if self.kind not in SIGNALS:
            raise ValueError(f'signal {self.kind!r} is not one of {list(SIGNALS)}')
        if not 0.0 < self.f_min_hz < self.f_max_hz <= 1e3:
            raise ValueError('the band needs 0 < f_min_hz < f_max_hz <= 1000')
        if not 0.0 < self.period_s <= 3600.0 or not 1 <= self.components <= 200:
            raise ValueError('period_s in (0, 3600] and components in [1, 200]')
        object.__setattr__(self, '_table', self._build())

    def _build(self):
        if self.kind == 'multisine':
            harmonics = self.harmonics()
            # Schroeder's phases, shifted by the seed: phi_k = -pi k (k - 1) / K + seed.
            k = np.arange(1, len(harmonics) + 1)
            phases = -math.pi * k * (k - 1) / len(k) + 0.7 * self.seed * k
            grid = np.arange(0.0, self.period_s, PEAK_GRID_S)
            peak = max(float(np.max(np.abs(np.sin(
                2.0 * math.pi * np.outer(grid, harmonics) + phases).sum(axis=1)))), 1e-12)
            margin = 1.0 + (2.0 * math.pi * harmonics[-1] * PEAK_GRID_S) ** 2
            return harmonics, phases, peak * margin
        if self.kind == 'prbs':
            return _prbs_bits(self.seed)
        return None

    def harmonics(self) -> np.ndarray:
        """Return the multisine's frequencies, Hz: distinct harmonics of 1 / period_s."""
        base = 1.0 / self.period_s
        wanted = np.geomspace(max(self.f_min_hz, base), self.f_max_hz, self.components)
        return np.unique(np.maximum(np.round(wanted / base), 1.0)) * base

    def at(self, t_s: float) -> float:
        """Return the signal at ``t_s`` >= 0 (s from the start), in [-1, 1]."""
        if self.kind == 'none':
            return 0.0
        if self.kind == 'multisine':
            harmonics, phases, peak = self._table
            return float(np.sum(np.sin(2.0 * math.pi * harmonics * t_s + phases))) / peak
        if self.kind == 'chirp':
            tau = math.fmod(t_s, self.period_s)
            rate = (self.f_max_hz - self.f_min_hz) / self.period_s
            return math.sin(2.0 * math.pi * (self.f_min_hz * tau + 0.5 * rate * tau * tau))
        bits = self._table
        return bits[int(t_s * self.f_max_hz) % len(bits)]


def _prbs_bits(seed):
    """Return one period (511 values of +-1) of the order-9 maximal-length sequence."""
    size = 2 ** PRBS_ORDER - 1
    register = seed % size + 1  # any non-zero state: the seed picks where the period starts
    bits = []
    for _ in range(size):
        bits.append(1.0 if register & 1 else -1.0)
        feedback = ((register >> (PRBS_TAPS[0] - 1)) ^ (register >> (PRBS_TAPS[1] - 1))) & 1
        register = ((register << 1) | feedback) & size
    return tuple(bits)


class ExcitationLaw(Controller):
    """
    The arm driven by ``amplitude_nm * signal(t)`` about hanging, within its limits.

    :param arm_kp_nm_per_rad, arm_kd_nms_per_rad: a PD term that keeps the arm near its start
        (0, 0: none; the arm is free and only the limits hold it). It adds to the signal.
    :param ramp_s: the signal's amplitude rises linearly over this time (no step at the start).
    :param rest_s, drive_s: after each ``drive_s`` of excitation, ``rest_s`` of exactly zero
        torque, centring included: the motor coasts (zero duty leaves the robot's bridge
        open), so the record shows the arm's own friction apart from the motor's back-EMF,
        which damps the arm whenever it is driven.
    :param steps, steps_nm: a second signal (a PRBS of short bits) added at ``steps_nm``
        peak: steps of the motor's volts ring the arm and the winding at their common mode,
        which fixes the motor's scale a slow signal leaves open (docs/identification.md).
    """

    name = 'excitation'
    signal_names = ('excitation_nm', 'paused', 'pauses')
    runs_supported = False

    def __init__(self, dt_s, signal, amplitude_nm, arm_limit_rad=math.pi,
                 swing_limit_rad=2.0, arm_kp_nm_per_rad=0.0, arm_kd_nms_per_rad=0.0,
                 ramp_s=1.0, max_torque_nm=math.inf, rest_s=0.0, drive_s=3.0, steps=None,
                 steps_nm=0.0):
        if not (0.0 <= amplitude_nm < math.inf and 0.0 <= steps_nm < math.inf):
            raise ValueError('amplitude_nm and steps_nm must be >= 0 and finite')
        self.steps, self.steps_nm = steps, float(steps_nm) if steps is not None else 0.0
        if not (arm_limit_rad > 0.0 and 0.0 < swing_limit_rad <= math.pi and ramp_s >= 0.0):
            raise ValueError('need arm_limit_rad > 0, 0 < swing_limit_rad <= pi, ramp_s >= 0')
        self.signal = signal
        self.amplitude_nm = float(amplitude_nm)
        self.arm_limit_rad, self.swing_limit_rad = float(arm_limit_rad), float(swing_limit_rad)
        self.arm_kp, self.arm_kd = float(arm_kp_nm_per_rad), float(arm_kd_nms_per_rad)
        self.ramp_s = float(ramp_s)
        if not (0.0 <= rest_s < math.inf and 0.0 < drive_s < math.inf):
            raise ValueError('need rest_s >= 0 and drive_s > 0, both finite')
        self.rest_s, self.drive_s = float(rest_s), float(drive_s)
        super().__init__(dt_s, max_torque_nm)

    def _reset(self):
        self._start_s = None
        self.paused = False
        self.pauses = 0

    def _compute(self, dt_s, q0, q1, dq0, dq1):
        t_s = self._last_t_s
        if self._start_s is None:
            self._start_s = t_s
        elapsed = t_s - self._start_s
        arm = abs(q0)
        swing = abs(wrap_angle(q1 - math.pi))
        if not self.paused and (arm > self.arm_limit_rad or swing > self.swing_limit_rad):
            self.paused = True
            self.pauses += 1
        elif self.paused and (arm < RESUME_FRACTION * self.arm_limit_rad
                              and swing < RESUME_FRACTION * self.swing_limit_rad):
            self.paused = False
        if self.rest_s and elapsed % (self.drive_s + self.rest_s) >= self.drive_s:
            self.signals = [0.0, float(self.paused), float(self.pauses)]
            return 0.0  # resting: the motor coasts
        ramp = 1.0 if elapsed >= self.ramp_s else max(elapsed, 0.0) / self.ramp_s
        excitation = 0.0 if self.paused else ramp * (
            self.amplitude_nm * self.signal.at(elapsed)
            + (self.steps_nm * self.steps.at(elapsed) if self.steps_nm else 0.0))
        self.signals = [excitation, float(self.paused), float(self.pauses)]
        return excitation - self.arm_kp * q0 - self.arm_kd * dq0


class Dithered(Controller):
    """A balance controller's command plus ``amplitude_nm * signal(t)`` (validation upright)."""

    name = 'dithered'
    runs_supported = False

    def __init__(self, balance, signal, amplitude_nm):
        if not 0.0 <= amplitude_nm < math.inf:
            raise ValueError('amplitude_nm must be >= 0 and finite')
        self.balance, self.signal = balance, signal
        self.amplitude_nm = float(amplitude_nm)
        self.signal_names = tuple(balance.signal_names) + ('dither_nm',)
        super().__init__(balance.dt_s, balance.max_torque_nm)

    def set_gain(self, kwarg, value):
        """Change a gain of the balance controller."""
        self.balance.set_gain(kwarg, value)

    def _reset(self):
        self.balance.reset()
        self._start_s = None

    def step(self, t_s, q0, q1, dq0, dq1):
        """Return the balance controller's torque plus the dither, saturated."""
        if self._start_s is None:
            self._start_s = t_s
        recoveries = self.balance.recoveries
        torque = self.balance.step(t_s, q0, q1, dq0, dq1)
        if self.balance.recoveries != recoveries:
            self.recoveries += 1
            self.last_recovery = self.balance.last_recovery
        dither = self.amplitude_nm * self.signal.at(t_s - self._start_s)
        self.signals = list(self.balance.signals) + [dither]
        limit = self.max_torque_nm
        return max(-limit, min(limit, torque + dither))
