"""
A state observer for a Furuta pendulum measured by encoders and driven through a DC motor.

The Armandpl/furuta robot's arm encoder counts 400 per turn (15.7 mrad); its firmware's 5 ms
filter turns each count into a step of about 3 rad/s in the arm rate it reports. On that robot
the arm rate matters more than anywhere else: the back-EMF would stop the arm in
``tau_m = J R / (Kc Ke r^2)`` = 0.7 ms, so the driver's compensation ``Ke r w`` (the volts that
keep the torque the one asked for, furuta_ros.core.motor) turns each error of w into a torque
error of ``B = Kc Ke r^2 / R`` = 0.27 N m per rad/s, more than the pendulum's whole gravity
torque at 10 deg. The observer estimates the velocities instead of differentiating counts:

- it predicts with the model it is given (eq. (1) with friction, and the winding: the state is
  (q0, q1, dq0, dq1, i), or (q0, q1, dq0, dq1) without inductance), the duty the device applied
  held over the interval, as :meth:`Winding.drive` integrates it;
- it corrects with the measured angles by the steady-state Kalman gain of the model linearised
  about upright or hanging, the motor driven or coasting (the one of the current half and duty
  used), at the interval since the last answer (a grid of quarter octaves from half a period to
  RESTART_AFTER_PERIODS: the gain of 1 ms after 4 ms of prediction makes the estimation error
  grow at each answer, and a host whose loop runs at 250 Hz for a while would turn the estimate
  into a runaway and then NaN), with the encoders' quantisation as measurement noise (a count's
  width squared over 12) and, as process noise per period: a torque on the arm of
  ``torque_noise_nm`` (default: the arm's Coulomb friction, 8e-3 N m, whose upstream values
  disagree: 8e-3 and 0.1 in furuta/robot.py lines 118-119), a voltage of ``voltage_noise_v`` on
  the winding, and a torque on the pendulum: the hand's that holds it ``held_deg`` from
  upright, e sin(held_deg) (15 deg, the driver's default catch window: 6.65e-3 N m on the
  robot; without it a held pendulum the model sees falling is explained by the arm, whose rate
  estimate runs away; the driver also starts the observer again when its torque gate opens,
  when the hand lets go);
- the firmware's velocities are used once, to start (and restart after a gap).

The gains are computed once, at construction, with numpy only (a Riccati equation each). An
estimate that is not finite (a model pushed far outside its range) starts the observer again
from the measurement.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from .motor import MotorParams, Winding
from .plant import PlantParams

# An interval this many periods long restarts the observer from the measurement: the model
# alone is not trusted over a gap in the answers (a link fault, a stall of the host).
RESTART_AFTER_PERIODS = 100
# The prediction's RK4 step. The stiffest term of the robot's model is the arm's stiction
# (8e-3 N m over 0.01 rad/s on 6.6e-5 kg m^2 of arm with the pendulum's inertia reduced:
# 0.08 ms) and then the back-EMF (0.25 ms on that inertia): RK4 is stable for h |lambda| < 2.8.
SUBSTEP_S = 2.5e-4
# The intervals between answers that have a gain of their own: 2^(k / INTERVALS_PER_OCTAVE)
# periods, from half a period to RESTART_AFTER_PERIODS; an interval takes the nearest.
INTERVALS_PER_OCTAVE = 4
SHORTEST_INTERVAL = -INTERVALS_PER_OCTAVE  # k of half a period
LONGEST_INTERVAL = int(math.ceil(INTERVALS_PER_OCTAVE * math.log2(RESTART_AFTER_PERIODS)))


@dataclass(frozen=True)
class ObserverNoise:
    """The observer's process noise, N m and V: what its model does not know, per period."""

    torque_noise_nm: float = 8e-3
    voltage_noise_v: float = 0.1
    held_deg: float = 15.0  # a hand may hold the pendulum this far from upright

    def pendulum_torque_nm(self, plant: PlantParams) -> float:
        """Return the torque on the pendulum: the hand's at ``held_deg``, e sin(held_deg)."""
        return plant.k[4] * math.sin(math.radians(min(90.0, self.held_deg)))


def expm_small(a: np.ndarray) -> np.ndarray:
    """Return exp(a) by scaling and squaring a Taylor series (exact for ``a`` of small norm)."""
    norm = np.linalg.norm(a, ord=1)
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0)
    scaled = a / (2 ** squarings)
    result = term = np.eye(a.shape[0])
    for k in range(1, 20):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def linear_model(plant: PlantParams, motor: MotorParams, hanging: bool = False,
                 coasting: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (A, G) of the plant and motor linearised upright (or hanging), ``dx = A x + G n``.

    The state is (q0, q1, dq0, dq1, i) with a winding, (q0, q1, dq0, dq1) without or while
    the motor coasts (zero duty: the bridge is open, no current, no back-EMF braking); ``n``
    is the process noise: a torque on the arm and a voltage on the winding. About q1 = 0 or pi,
    eq. (1) is ``M ddq = [u - b0 dq0, +-e dq1_angle - b1 dq1]`` with ``M = [[a, +-c], [+-c, d]]``
    (the viscous friction of the parameter file, if any).
    """
    a_, _, c_, d_, e_ = plant.k
    sign = -1.0 if hanging else 1.0
    m_inv = np.linalg.inv(np.array([[a_, sign * c_], [sign * c_, d_]]))
    viscous = plant.friction.viscous_nms_per_rad if plant.friction else (0.0, 0.0)
    a4 = np.zeros((4, 4))
    a4[0:2, 2:4] = np.eye(2)
    a4[2:4, 1] = m_inv[:, 1] * e_ * sign
    a4[2:4, 2:4] = -m_inv @ np.diag(viscous)
    b4 = np.zeros((4, 1))
    b4[2:4, 0] = m_inv[:, 0]
    on_pendulum = np.zeros((4, 1))
    on_pendulum[2:4, 0] = m_inv[:, 1]
    r, kc, ke = motor.gear_ratio, motor.torque_constant_nm_per_a, (
        motor.back_emf_constant_vs_per_rad)
    resistance, inductance = motor.resistance_ohm, motor.inductance_h
    if coasting:
        return a4, np.hstack([b4, np.zeros((4, 1)), on_pendulum])
    if inductance <= 0.0:
        a = a4 - (r * kc * ke * r / resistance) * b4 @ np.array([[0.0, 0.0, 1.0, 0.0]])
        g = np.hstack([b4, b4 * r * kc / resistance, on_pendulum])
        return a, g
    a = np.zeros((5, 5))
    a[:4, :4] = a4
    a[:4, 4] = b4[:, 0] * r * kc
    a[4, 2] = -ke * r / inductance
    a[4, 4] = -resistance / inductance
    g = np.zeros((5, 3))
    g[:4, 0] = b4[:, 0]
    g[4, 1] = 1.0 / inductance
    g[:4, 2] = on_pendulum[:, 0]
    return a, g


def steady_kalman_gain(ad: np.ndarray, c: np.ndarray, qd: np.ndarray, rd: np.ndarray,
                       iterations: int = 64) -> np.ndarray:
    """
    Return K of the steady-state filter ``x+ = x- + K (y - C x-)``.

    The prior covariance P solves ``P = A P (I + C^T R^-1 C P)^-1 A^T + Q``, the filter's
    discrete Riccati equation, by the structured doubling algorithm (E. K.-W. Chu et al.,
    Linear Algebra Appl. 396, 2005): quadratic convergence, tens of iterations;
    K = P C^T (C P C^T + R)^-1.
    """
    n = ad.shape[0]
    a, g, h = ad.T.copy(), c.T @ np.linalg.solve(rd, c), qd.copy()
    for _ in range(iterations):
        w = np.eye(n) + g @ h
        v_a, v_g = np.linalg.solve(w, a), np.linalg.solve(w, g)
        a, g, h_next = a @ v_a, g + a @ v_g @ a.T, h + a.T @ h @ v_a
        done = np.max(np.abs(h_next - h)) <= 1e-14 * np.max(np.abs(h_next))
        h = 0.5 * (h_next + h_next.T)
        if done:
            break
    else:
        raise ValueError("the observer's Riccati equation did not converge")
    return h @ c.T @ np.linalg.inv(c @ h @ c.T + rd)


def interval_grid(period_s: float) -> Tuple[float, ...]:
    """Return the intervals that have a gain of their own (StateObserver.gains_by_interval)."""
    return tuple(period_s * 2.0 ** (k / INTERVALS_PER_OCTAVE)
                 for k in range(SHORTEST_INTERVAL, LONGEST_INTERVAL + 1))


def _gain(plant, motor, interval_s, resolution_rad, noise, hanging, coasting):
    """Return the steady-state Kalman gain of one linear model, as tuples of floats."""
    a, g = linear_model(plant, motor, hanging, coasting)
    n = a.shape[0]
    c = np.zeros((2, n))
    c[0, 0] = c[1, 1] = 1.0
    spread = g @ np.diag([noise.torque_noise_nm ** 2, noise.voltage_noise_v ** 2,
                          noise.pendulum_torque_nm(plant) ** 2]) @ g.T
    rd = np.diag([width ** 2 / 12.0 for width in resolution_rad])
    # The noise is a torque (a voltage) the model does not know, held over the interval.
    gain = steady_kalman_gain(expm_small(a * interval_s), c, spread * interval_s ** 2, rd)
    return tuple(tuple(float(v) for v in row) for row in gain)


class StateObserver:
    """
    Velocities of a Furuta pendulum from quantised angles and the applied duty.

    :param plant: the model the observer predicts with.
    :param motor: the motor behind the duty (with ``inductance_h``, the current is a state).
    :param period_s: the nominal interval between measurements (``gains``'s).
    :param resolution_rad: one count of the (arm, pendulum) encoders.
    """

    def __init__(self, plant: PlantParams, motor: MotorParams, period_s: float,
                 resolution_rad: Sequence[float], noise: ObserverNoise = ObserverNoise()):
        self.plant, self.motor, self.period_s = plant, motor, period_s
        self.substep_s = min(period_s, SUBSTEP_S)
        self.winding = Winding(motor)
        # A gain for each half and for the motor driven or coasting: the upright and the
        # hanging pendulum are different systems (an unstable pair of poles against an
        # oscillating one), and so are the arm braked by the back-EMF in 0.7 ms and the arm
        # free of it; the gain of one does not keep the estimation error of another from
        # growing. Indexed [interval][hanging][coasting], the intervals interval_grid's.
        self.gains_by_interval = tuple(
            tuple(tuple(_gain(plant, motor, interval_s, resolution_rad, noise, hanging,
                              coasting) for coasting in (False, True))
                  for hanging in (False, True))
            for interval_s in interval_grid(period_s))
        self.gains = self.gains_by_interval[-SHORTEST_INTERVAL]  # those of one period
        self.state: Optional[Tuple[float, ...]] = None

    def reset(self):
        """Forget the estimate: the next measurement starts the observer again."""
        self.state = None

    def update(self, measured: Sequence[float], duty_fraction: float,
               elapsed_s: float) -> Tuple[float, float, float, float]:
        """
        Return the estimate (q0, q1, dq0, dq1) after ``elapsed_s`` under ``duty_fraction``.

        ``measured`` is (q0, q1, dq0, dq1) as the device reports it; its velocities start the
        observer (the first call, and after a gap of RESTART_AFTER_PERIODS periods or a
        negative one).
        """
        q0, q1 = measured[0], measured[1]
        if self.state is None or not 0.0 <= elapsed_s <= RESTART_AFTER_PERIODS * self.period_s:
            self.winding.reset()
            self.state = (q0, q1, measured[2], measured[3])
            return tuple(measured[:4])
        if elapsed_s == 0.0:  # the same measurement again: nothing new to correct with
            return self.state
        self._predict(duty_fraction, elapsed_s)
        innovation = (q0 - self.state[0], math.remainder(q1 - self.state[1], 2.0 * math.pi))
        gains = self.gains_by_interval[self.interval_index(elapsed_s)]
        gain = gains[math.cos(self.state[1]) < 0.0][duty_fraction == 0.0]
        corrected = [v + k0 * innovation[0] + k1 * innovation[1]
                     for v, (k0, k1) in zip(self.state + (self.winding.current_a,), gain)]
        if not all(math.isfinite(v) for v in corrected):
            self.state = None
            return self.update(measured, duty_fraction, -1.0)
        if len(corrected) == 5:
            self.winding.current_a = corrected[4]
        corrected[1] = math.remainder(corrected[1], 2.0 * math.pi)
        self.state = tuple(corrected[:4])
        return self.state

    def interval_index(self, elapsed_s: float) -> int:
        """Return the index in gains_by_interval of the grid's interval nearest ``elapsed_s``."""
        k = round(INTERVALS_PER_OCTAVE * math.log2(max(elapsed_s, 1e-12) / self.period_s))
        return min(max(k, SHORTEST_INTERVAL), LONGEST_INTERVAL) - SHORTEST_INTERVAL

    def _predict(self, duty_fraction, elapsed_s):
        steps = max(1, int(math.ceil(elapsed_s / self.substep_s - 1e-9)))
        h = elapsed_s / steps
        state = self.state
        for _ in range(steps):
            state, _ = self.winding.drive(self.plant, state, duty_fraction, h)
        self.state = state
