"""
The offline closed-loop simulator: the graph's maths without the graph.

Timing (the same as the plant simulator node in lockstep mode): at step k, t_k = k / rate, the
controller receives the state x_k and returns u_k; u_k and the disturbance d(t_k) are held over
[t_k, t_{k+1}) (zero-order hold) while RK4 integrates the plant with ``substeps`` substeps.
Samples k = 0 .. N are recorded (N = duration * rate), so the run ends with t = duration.
"""

from dataclasses import dataclass, field
import math
from typing import Optional

import numpy as np

from . import disturbance
from .contract import JOINT_NAMES
from .controllers.base import Controller
from .metrics import FALL_LIMIT_RAD
from .motor import MotorParams
from .plant import DEFAULT_PLANT_FILE, PlantParams, rk4_step

JOINTS = JOINT_NAMES


@dataclass(frozen=True)
class Pulse:
    """
    A rectangular torque pulse on one joint: ``torque_nm`` for start_s <= t < start_s + duration.

    The paper's disturbance (section 4.3) is 0.5 N*m on the pendulum joint for 0.1 s.
    """

    start_s: float
    duration_s: float
    torque_nm: float
    joint: str = 'pendulum_joint'

    def __post_init__(self):
        """Reject a pulse that names no joint or has a negative duration."""
        if self.joint not in JOINTS:
            raise ValueError(f'pulse joint must be one of {JOINTS}, got {self.joint!r}')
        if self.duration_s < 0.0:
            raise ValueError('pulse duration must be >= 0')

    def events(self):
        """Return the pulse as disturbance schedule events, as the graph carries it."""
        return disturbance.pulse(self.start_s, self.duration_s, self.torque_nm,
                                 JOINTS.index(self.joint))

    def torques(self, t_s):
        """Return the (arm, pendulum) torques at ``t_s``."""
        return disturbance.Schedule(self.events()).torques(disturbance.to_ns(t_s))


@dataclass(frozen=True)
class ArmReference:
    """
    An arm reference q0_d(t) (not in the paper's experiments; issue 6), and its rate.

    ``kind``: ``step`` (``amplitude_rad`` from ``start_s`` on) or ``sine`` (``amplitude_rad``
    sin(2 pi ``frequency_hz`` (t - start_s)) from ``start_s`` on); 0 before ``start_s``.
    """

    kind: str = 'sine'
    amplitude_rad: float = 0.5
    frequency_hz: float = 0.2
    start_s: float = 0.0

    def __post_init__(self):
        """Reject an unknown kind or a negative frequency."""
        if self.kind not in ('step', 'sine'):
            raise ValueError(f"arm reference kind must be 'step' or 'sine', got {self.kind!r}")
        if self.frequency_hz < 0.0:
            raise ValueError('frequency_hz must be >= 0')

    def at(self, t_s):
        """Return (q0_d, dq0_d) at ``t_s``."""
        if t_s < self.start_s:
            return 0.0, 0.0
        if self.kind == 'step':
            return self.amplitude_rad, 0.0
        omega = 2.0 * math.pi * self.frequency_hz
        phase = omega * (t_s - self.start_s)
        return self.amplitude_rad * math.sin(phase), self.amplitude_rad * omega * math.cos(phase)


@dataclass(frozen=True)
class Scenario:
    """
    One closed-loop experiment.

    :param initial_state: (q0, q1, dq0, dq1) in rad, rad/s; the paper's is q1 = 30 deg.
    :param disturbances: Pulse objects, summed.
    :param fall_limit_rad: |q1| beyond which the run stops and counts as fallen.
    :param plant_files: the plant's parameter files (names in ``config/`` or paths), applied in
        order: a reading of Table 1, optionally followed by ``friction_adams.yaml``.
    :param arm_reference: an ArmReference handed to the controller (``set_arm_reference``)
        before each step, or None (the paper's set-point, arm at rest).
    :param measurement_delay_steps: the controller sees the state of that many periods ago (the
        initial state until there is one that old); 0 in the paper.
    :param sensor_noise_std: standard deviations (q0, q1, dq0, dq1) of Gaussian noise added to
        what the controller sees, drawn from ``noise_seed``; zeros in the paper.
    :param motor_files: parameter files of a voltage-driven motor (``motor.*``), or () for the
        paper's ideal torque source. With a motor, each torque command becomes the volts a driver
        would send (adding the back-EMF at the measured arm speed), clipped to the supply, and
        the arm gets what those volts give at its true speed; ``SimResult.u`` is that torque.
    """

    name: str = 'nominal'
    duration_s: float = 10.0
    control_rate_hz: float = 1000.0
    substeps: int = 1
    initial_state: tuple = (0.0, math.radians(30.0), 0.0, 0.0)
    disturbances: tuple = ()
    fall_limit_rad: float = FALL_LIMIT_RAD
    plant_files: tuple = (DEFAULT_PLANT_FILE,)
    arm_reference: Optional[ArmReference] = None
    measurement_delay_steps: int = 0
    sensor_noise_std: tuple = (0.0, 0.0, 0.0, 0.0)
    noise_seed: int = 0
    motor_files: tuple = ()

    def measurement(self, noise=None) -> Optional['Measurement']:
        """Return the Measurement of its delay and noise, or None: the true state (the paper)."""
        if not self.measurement_delay_steps and not np.any(self.sensor_noise_std) and (
                noise is None):
            return None
        return Measurement(self.initial_state, self.measurement_delay_steps,
                           self.sensor_noise_std, self.noise_seed, noise)

    def plant(self):
        """Return the PlantParams loaded from ``plant_files``."""
        return PlantParams.load(*self.plant_files)

    def motor(self):
        """Return the MotorParams loaded from ``motor_files``, or None (an ideal torque source)."""
        return MotorParams.load(*self.motor_files) if self.motor_files else None

    @property
    def dt_s(self):
        """Return the control period."""
        return 1.0 / self.control_rate_hz

    @property
    def steps(self):
        """N, the number of control periods in the run."""
        return int(round(self.duration_s * self.control_rate_hz))

    def schedule(self):
        """
        Return the disturbances as one Schedule (overlapping pulses on a joint are not summed).

        Times are compared in integer nanoseconds, as the plant node compares ROS stamps, so a
        pulse starts and ends in the same control period offline and through the graph.
        """
        return disturbance.Schedule(e for pulse in self.disturbances for e in pulse.events())


class Measurement:
    """
    What the controller sees of the true state: delayed, with noise.

    The state ``delay`` periods old (the initial state until one that old exists), plus
    Gaussian noise. For one run ``x0`` is the 4 state values and ``delay`` an int; for N runs
    (core.batch) ``x0`` is (4, N) and ``delay`` an int or N ints. The noise, ``std`` per state
    component, is drawn each period from one generator seeded ``seed``: 4 normals for one run,
    (N, 4) for N runs; one run's stream equals a draw of (steps + 1, 4) at once. ``noise``
    ((steps + 1, 4) or (steps + 1, N, 4)) replaces the draw (another run's, to compare with).
    ``last_noise`` holds the latest noise as drawn.
    """

    def __init__(self, x0, delay=0, std=(0.0, 0.0, 0.0, 0.0), seed=0, noise=None):
        self.x0 = np.asarray(x0, dtype=float)
        self.delay = np.asarray(delay, dtype=int)
        if np.any(self.delay < 0):
            raise ValueError('a measurement delay is >= 0 periods')
        self.depth = int(self.delay.max()) + 1
        self.history = np.empty((self.depth,) + self.x0.shape)
        self._columns = np.arange(self.x0.size)
        self.std = np.asarray(std, dtype=float)
        self.noise = noise
        self.rng = np.random.default_rng(seed) if noise is None and np.any(self.std) else None
        self.last_noise = None

    def seen(self, k: int, x):
        """Return what the controller sees at period k of the true state x: a tuple of 4."""
        self.history[k % self.depth] = x
        old = k - self.delay
        rows = np.broadcast_to(old % self.depth, self.x0.shape).ravel()
        seen = np.where(old >= 0, self.history.reshape(self.depth, -1)[rows, self._columns]
                        .reshape(self.x0.shape), self.x0)
        if self.noise is not None:
            self.last_noise = self.noise[k]
        elif self.rng is not None:
            self.last_noise = self.rng.standard_normal(self.x0.shape[::-1]) * self.std
        if self.last_noise is not None:
            seen = seen + self.last_noise.T
        # One run's values as floats: the 1 kHz arithmetic is faster on them than on numpy's.
        return tuple(seen.tolist()) if seen.ndim == 1 else tuple(seen)


@dataclass
class SimResult:
    """
    Time series of one run; arrays have one row per recorded sample.

    :param t: (N+1,) s. ``state``: (N+1, 4) [q0, q1, dq0, dq1]. ``u``: (N+1,) N*m, the arm
        torque commanded at each sample. ``disturbance``: (N+1, 2) N*m [arm, pendulum].
    :param signals: controller internal signal name -> (N+1,) array.
    :param fell: True if |q1| exceeded the fall limit; the arrays then end at that sample.
    """

    scenario: Scenario
    controller: str
    reading: str
    t: np.ndarray
    state: np.ndarray
    u: np.ndarray
    disturbance: np.ndarray
    signals: dict = field(default_factory=dict)
    fell: bool = False
    fall_time_s: Optional[float] = None
    q0_d: Optional[np.ndarray] = None  # the arm reference at each sample (zeros without one)

    @property
    def q0(self):
        """Arm angle, rad."""
        return self.state[:, 0]

    @property
    def q1(self):
        """Pendulum angle, rad (0 upright)."""
        return self.state[:, 1]

    @property
    def e1(self):
        """Pendulum error e1 = q1_d - q1 = -q1 (eq. 2), rad."""
        return -self.state[:, 1]


def simulate(plant: PlantParams, controller: Controller, scenario: Scenario,
             measurement_noise=None) -> SimResult:
    """
    Run ``controller`` against ``plant`` (PlantParams) for ``scenario``; return a SimResult.

    The controller is reset first, so a controller object can be reused across runs. Pass
    ``scenario.plant()`` as ``plant`` to use the scenario's parameter files; a plant built in
    code (a parameter study) can be passed instead. ``measurement_noise`` ((steps + 1, 4))
    replaces the scenario's own draw (a batched run's noise, to compare with it; Measurement).
    """
    n = scenario.steps
    dt = scenario.dt_s
    substeps = scenario.substeps
    limit = scenario.fall_limit_rad
    names = controller.signal_names
    t = np.arange(n + 1) * dt
    state = np.empty((n + 1, 4))
    u_log = np.empty(n + 1)
    dist = np.empty((n + 1, 2))
    sig = np.empty((n + 1, len(names)))
    controller.reset()
    x = tuple(float(v) for v in scenario.initial_state)
    fell_at = None
    schedule = scenario.schedule() if scenario.disturbances else None
    period_ns = disturbance.to_ns(dt)
    d = (0.0, 0.0)
    reference = scenario.arm_reference
    q0_d = np.zeros(n + 1)
    measurement = scenario.measurement(measurement_noise)
    motor = scenario.motor()
    for k in range(n + 1):
        t_k = k * dt
        if reference is not None:
            q0_d[k], rate = reference.at(t_k)
            controller.set_arm_reference(q0_d[k], rate)
        seen = x if measurement is None else measurement.seen(k, x)
        u = controller.step(t_k, *seen)
        if motor is not None:
            u = motor.torque_through_amplifier(u, seen[2], x[2])
        if schedule is not None:
            d = schedule.torques(k * period_ns)
        state[k] = x
        u_log[k] = u
        dist[k] = d
        sig[k] = controller.signals
        if abs(x[1]) > limit or not math.isfinite(x[1]):
            fell_at = k
            break
        if k < n:
            x = rk4_step(plant, x, u + d[0], d[1], dt, substeps)
    end = n + 1 if fell_at is None else fell_at + 1
    return SimResult(
        scenario=scenario, controller=controller.name, reading=plant.reading,
        t=t[:end], state=state[:end], u=u_log[:end], disturbance=dist[:end],
        signals={name: sig[:end, i] for i, name in enumerate(names)}, q0_d=q0_d[:end],
        fell=fell_at is not None, fall_time_s=None if fell_at is None else float(t[fell_at]))
