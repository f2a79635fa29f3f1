"""
Output-error refinement of the base parameters: simulated windows fitted to measured angles.

The linear start (core.identify.fit_linear) differentiates the measured angles twice, which a
coarse encoder (the robot's arm: 400 counts per revolution) turns into noise and the smoothing
into bias. This fit compares angles only: the record is cut into windows of ``window_s``; each
window is simulated by core.window_kernel (core.plant.rk4_step's RK4 and friction law,
rewritten over a run axis and equal to it to rounding, one run per window) from its own
initial state, under the recorded torques, and the parameters and the windows' initial
states are fitted by scipy.optimize.least_squares to the measured angles.
Each window's pendulum reading has an offset of its own fitted too: an encoder's zero is set
where the pendulum was at RESET (within a count of hanging at best, and a floor quantiser reads
half a count low), and a model that must hang the pendulum at the reading's zero turns that
offset into a bias of the parameters (the gravity term's, above all).
Windows, rather than one long simulation, because a swinging pendulum is chaotic: a long run
diverges from the record for any parameter error at all.

The parameters are fitted as (I0, b, c, J1, e) and the four friction coefficients, each >= 0,
so that every estimate is a physical plant (I0 = a - c^2 / b and J1 = d - b, core.identify).
The model's friction is core.plant's law, its static and dynamic Coulomb levels fitted and
the stiction speed given (``stiction_velocity_radps``: a plant's file, or a guess).

Intervals: the covariance from the Jacobian at the optimum, ``s^2 (J^T J)^-1`` with s^2 the
weighted residual variance, treats the residuals as independent; within a window they are
not (a quantised angle stays on one count). A block bootstrap over windows (a Gauss-Newton
step at the optimum for each resample of the windows) measures the scatter with that
correlation; the reported standard deviation is the larger of the two.
"""

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .identify import BASE_PARAMETERS, correlation_of, IdentificationError, physical
from .plant import FrictionParams, PlantParams
from .window_kernel import Kernel

# What the output error fits: the base parameters and each joint's static (stiction) level,
# which the linear start cannot see (it leaves out the rows inside the stiction region).
PARAMETERS = BASE_PARAMETERS + ('static_arm', 'static_pendulum')
COUNT = len(PARAMETERS)
# With the arm driven through its motor by volts (a driver's record), also the motor's gain
# g = r Kt / R (N m per volt) and its back-EMF damping beta = r^2 Kt Ke / R (N m s/rad).
MOTOR_PARAMETERS = PARAMETERS + ('motor_gain', 'back_emf_damping')
# Samples of each window compared with the record: every RESIDUAL_STRIDE-th (neighbours at
# 1 kHz carry nearly the same information, and the Jacobian stays small).
RESIDUAL_STRIDE = 5
# Steps between two evaluations of sin q1 and cos q1 in simulate_windows: in between, each
# step rotates them by its own angle (core.window_kernel.rotated), exact to rounding.
TRIG_EVERY = 32
# The evaluations of each fit but the last (core.refine.refine's window lengths).
EARLY_EVALUATIONS = 10
# The residual of a window whose simulation diverged (in units of the joint's scale).
DIVERGED = 1e6
# least_squares runs of each fit at most: a run that ends with its trust region shrunk to
# nothing (xtol) while the cost still falls starts again from where it stopped.
RUNS = 3
SETTLE_PASSES = 1  # refine: Gauss-Newton passes in the windows' states before each fit
MAX_SUBSTEPS = 64  # motor_substeps: RK4 substeps of one step at most
# The unit of a fit coordinate that starts at 0 (or near): this share of the largest inertia
# coordinate for an inertia, of e for a friction level.
UNIT_FLOOR = 1e-3


@dataclass(frozen=True)
class Segment:
    """
    A contiguous, evenly sampled stretch of a record.

    :param t_s: (N,) sample times; ``q``: (N, 2) angles; ``tau0``, ``tau1``: (N,) the torques
        applied over the period that ended at each sample (/joint_states' effort).
    :param source: where it came from (a bag and its time range), for the report.
    :param volts: (N,) the motor's volts over the same periods, if the record holds them (a
        driver's): then the arm's torque is the motor model's of them (:class:`MotorModel`).
    """

    t_s: np.ndarray
    q: np.ndarray
    tau0: np.ndarray
    tau1: np.ndarray
    source: str = ''
    volts: Optional[np.ndarray] = None

    @property
    def h_s(self) -> float:
        """Return the sampling period."""
        return float(np.median(np.diff(self.t_s)))

    @property
    def duration_s(self) -> float:
        """Return the time the segment spans."""
        return float(self.t_s[-1] - self.t_s[0])

    def evenly_sampled(self):
        """
        Return (t_s, q, tau0, tau1) on an even grid of the median period.

        For the linear start, whose filters need even samples (a driver's stamps jitter):
        the angles interpolated linearly, each grid sample's torque the one applied over the
        period it falls in (``effort[k]`` holds over (t[k - 1], t[k]]).
        """
        h = self.h_s
        if np.max(np.abs(np.diff(self.t_s) - h)) <= 1e-6 * h:
            return self.t_s, self.q, self.tau0, self.tau1
        t = self.t_s[0] + h * np.arange(int(np.floor(self.duration_s / h)) + 1)
        period = np.minimum(np.searchsorted(self.t_s, t, side='left'), len(self.t_s) - 1)
        q = np.column_stack([np.interp(t, self.t_s, self.q[:, j]) for j in (0, 1)])
        return t, q, self.tau0[period], self.tau1[period]


@dataclass(frozen=True)
class MotorModel:
    """
    The arm driven through a DC motor by volts: the torque it gets, for a driver's record.

    The winding's torque ``m = r Kt i`` follows ``tau_e dm/dt = g V - beta w - m`` with
    ``g = r Kt / R``, ``beta = r^2 Kt Ke / R``, w the arm's speed and ``tau_e = L / R``; with
    ``tau_e = 0`` it is the steady state ``g V - beta w`` (core.motor.MotorParams.torque_at).
    Zero volts coast: the robot's bridge leaves the motor open, no current and no back-EMF
    (core.motor.Winding). The back-EMF is the one of the simulated speed: a driver adds it at
    its own estimate of the speed, and with beta hundreds of times the arm's friction a lag
    of that estimate would pass for inertia. g and beta are fitted (MOTOR_PARAMETERS);
    ``tau_e`` is ``time_constant_s`` or, with ``inductance_h``, L / R of the fitted R =
    beta / g^2 (Ke = Kt): a winding's L is the motor file's (an LCR meter's), and its R is
    the one the fit finds, warm or cold.
    """

    time_constant_s: float = 0.0
    inductance_h: float = 0.0

    def time_constants(self, gain, damping):
        """Return tau_e at the motor's gain and back-EMF damping (arrays over runs)."""
        if self.inductance_h > 0.0:
            with np.errstate(all='ignore'):
                return self.inductance_h * gain * gain / np.maximum(damping, 1e-300)
        return self.time_constant_s

    @property
    def states(self) -> int:
        """Return the window's state count: 4, and the winding's torque if it has one."""
        return 5 if self.time_constant_s > 0.0 else 4


@dataclass
class Windows:
    """
    The windows of some segments, as arrays with the window axis last (a run axis).

    ``dt_s``: each step's period (steps, n), the record's own: a realtime record's stamps
    jitter about the nominal period ``h_s``, and each step is simulated over the period its
    torque was applied for. ``volts`` and ``motor``: the motor's input and model, for a
    record that holds volts (None otherwise); then ``x0`` has the winding's torque as a 5th
    row when the model has a winding.
    """

    h_s: float
    dt_s: np.ndarray
    x0: np.ndarray  # (4 or 5, n) initial states estimated from the record
    tau0: np.ndarray  # (steps, n) the torque of each period
    tau1: np.ndarray
    q: np.ndarray  # (steps + 1, 2, n) the measured angles
    volts: Optional[np.ndarray] = None
    motor: Optional[MotorModel] = field(default=None)

    @property
    def count(self) -> int:
        """Return the number of windows."""
        return self.x0.shape[1]

    def simulate(self, theta: np.ndarray, stiction_velocity_radps: Sequence[float],
                 x0: Optional[np.ndarray] = None, rates: bool = False):
        """Return :func:`simulate_windows` of these windows' inputs (from ``x0`` if given)."""
        return simulate_windows(theta, self.x0 if x0 is None else x0, self.tau0, self.tau1,
                                self.dt_s, stiction_velocity_radps, rates=rates,
                                volts=self.volts, motor=self.motor)

    def tiled(self, variants: int, x0: np.ndarray) -> 'Windows':
        """Return these windows ``variants`` times over (variant-major), from states ``x0``."""
        def tile(values):
            return None if values is None else np.tile(values, variants)
        return Windows(self.h_s, tile(self.dt_s), x0, tile(self.tau0), tile(self.tau1),
                       self.q, tile(self.volts), self.motor)

    def with_motor_start(self, gain: float, damping: float) -> 'Windows':
        """Return the windows with each winding's torque started at its steady state."""
        if self.motor is None or self.motor.states == 4:
            return self
        volts = self.volts[0]
        steady = np.where(volts != 0.0, gain * volts - damping * self.x0[2], 0.0)
        return Windows(self.h_s, self.dt_s, np.vstack([self.x0[:4], steady]), self.tau0,
                       self.tau1, self.q, self.volts, self.motor)


def cut_windows(segments: Sequence[Segment], window_s: float, smoothing: int = 21,
                motor: Optional[MotorModel] = None) -> Windows:
    """
    Cut the segments into windows of ``window_s`` (the remainder of each is left out).

    A window's initial state: its angles and rates at its first sample from a centred
    Savitzky-Golay fit of ``smoothing`` samples (a start for the fit, which refines it); a
    winding's torque starts at 0 (Windows.with_motor_start sets it). ``motor``: simulate the
    segments' volts through it (each segment must hold volts).
    """
    h = float(np.median(np.concatenate([np.diff(s.t_s) for s in segments])))
    steps = int(round(window_s / h))
    half = smoothing // 2
    x0, dt, tau0, tau1, q, volts = [], [], [], [], [], []
    for segment in segments:
        # A driver's loop on a busy host runs slower in some stretches (720 and 870 Hz in one
        # bag): each step keeps its own period, and each segment's filter its own rate.
        if not 0.5 * h <= segment.h_s <= 2.0 * h:
            raise IdentificationError(f'the records are sampled at different rates '
                                      f'({1.0 / segment.h_s:.4g} and {1.0 / h:.4g} Hz)')
        taps = np.linalg.pinv(np.vander(np.arange(-half, half + 1.0), 3, increasing=True))
        uneven = np.abs(np.diff(segment.t_s) - segment.h_s) > 1e-3 * segment.h_s
        if motor is not None and segment.volts is None:
            raise IdentificationError(f'{segment.source}: no motor volts recorded; the motor '
                                      'model needs them in every record')
        n = len(segment.t_s)
        for start in range(half, n - steps - 1, steps):
            around = slice(start - half, start + half + 1)
            position, rate = _local_quadratic(segment, around, start, taps,
                                              uneven[start - half:start + half].any())
            x0.append(np.r_[position, rate, [0.0] * (motor.states - 4 if motor else 0)])
            # The period from sample k to k + 1 applied the effort recorded at k + 1.
            period = slice(start + 1, start + steps + 1)
            tau0.append(segment.tau0[period])
            tau1.append(segment.tau1[period])
            if motor is not None:
                volts.append(segment.volts[period])
            q.append(segment.q[start:start + steps + 1])
            dt.append(np.diff(segment.t_s[start:start + steps + 1]))
    if not x0:
        raise IdentificationError(f'no window of {window_s:g} s fits in the records')
    return Windows(h, np.array(dt).T, np.array(x0).T, np.array(tau0).T, np.array(tau1).T,
                   np.moveaxis(np.array(q), 0, -1), np.array(volts).T if motor else None,
                   motor)


def _local_quadratic(segment, around, centre, taps, uneven):
    """
    Return the angles and rates at sample ``centre`` of a quadratic fit to the samples around.

    On an even grid that is the Savitzky-Golay filter (``taps``, the pseudo-inverse of the
    grid's Vandermonde matrix); across a long period (a busy driver's loop) the fit is on the
    samples' own times: the even filter would read a 5 ms period as 1 ms, a rate five times
    too steep beside it.
    """
    q = segment.q[around]
    if not uneven:
        coefficients = taps @ q
        return coefficients[0], coefficients[1] / segment.h_s
    offsets = (segment.t_s[around] - segment.t_s[centre]) / segment.h_s
    coefficients = np.linalg.pinv(np.vander(offsets, 3, increasing=True)) @ q
    return coefficients[0], coefficients[1] / segment.h_s


def base_from_coordinates(p: np.ndarray) -> np.ndarray:
    """Return the PARAMETERS (a, b, c, d, e, friction...) of fit coordinates ``p``."""
    inertia0, b, c, inertia1, e = p[:5]
    return np.concatenate(([inertia0 + c * c / b, b, c, inertia1 + b, e], p[5:]))


def coordinates_from_base(theta: np.ndarray, count: int = COUNT) -> np.ndarray:
    """
    Return the fit coordinates of PARAMETERS (clipped to the physical region).

    Nine values (the base parameters, as the linear start gives them) take each static level
    equal to the dynamic one; for MOTOR_PARAMETERS (``count``) nine or eleven are followed by
    the motor's two.
    """
    theta = np.asarray(theta, dtype=float)
    if count > COUNT:  # the motor's two come last
        return np.concatenate((coordinates_from_base(theta[:-2]), np.maximum(theta[-2:], 0.0)))
    if len(theta) == len(BASE_PARAMETERS):
        theta = np.concatenate((theta, theta[[6, 8]]))
    a, b, c, d, e = theta[:5]
    b = max(b, 1e-12)
    return np.concatenate(([max(a - c * c / b, 0.0), b, c, max(d - b, 0.0), e],
                           np.maximum(theta[5:], 0.0)))


def _map_jacobian(p):
    """Return d(PARAMETERS)/d(coordinates) at ``p``."""
    _, b, c, _, _ = p[:5]
    jac = np.eye(len(p))
    jac[0, 1] = -c * c / (b * b)
    jac[0, 2] = 2.0 * c / b
    jac[3, 1] = 1.0
    return jac


def simulate_windows(theta: np.ndarray, x0: np.ndarray, tau0: np.ndarray, tau1: np.ndarray,
                     dt_s, stiction_velocity_radps: Sequence[float], rates: bool = False,
                     volts: Optional[np.ndarray] = None, motor: Optional[MotorModel] = None):
    """
    Return the angles (steps + 1, 2, runs) of windows simulated under their torques.

    core.window_kernel's RK4, one run per column: the torques held each period with
    friction explicit (core.plant.rk4_step's step), or the arm driven by the volts through
    the motor with friction linearly implicit (Kernel.motor_step).

    :param theta: (count, runs) PARAMETERS (MOTOR_PARAMETERS with a motor) per run, or
        (count,) for all; ``x0``: (4, runs), or (5, runs) for a motor with a winding.
    :param dt_s: the period of each step: one for all, or (steps, runs) as Windows.dt_s.
    :param rates: also return the rates, (angles, rates).
    :param volts, motor: drive the arm by ``volts`` (steps, runs) through ``motor`` instead
        of by ``tau0``.
    """
    runs = x0.shape[1]
    theta = np.asarray(theta, dtype=float)
    theta = np.broadcast_to(theta.reshape(theta.shape[0], -1), (theta.shape[0], runs))
    kernel = Kernel(theta, stiction_velocity_radps)
    steps = tau0.shape[0]
    angles = np.empty((steps + 1, 2, runs))
    speeds = np.empty((steps + 1, 2, runs)) if rates else None
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), tau0.shape)
    # Each step's substeps for its longest period over the runs: a busy driver's record holds
    # a few periods of several ms among its 1 ms ones, and only those need more.
    substeps = motor_substeps(theta, np.max(dt, axis=1), motor) if motor is not None else None
    time_constants = motor.time_constants(theta[11], theta[12]) if motor is not None else None
    q, v = x0[0:2], x0[2:4]
    m = x0[4] if x0.shape[0] > 4 else 0.0
    trig = None
    for k in range(steps + 1):
        angles[k] = q
        if rates:
            speeds[k] = v
        if k == steps:
            break
        if k % TRIG_EVERY == 0:  # sin q1 and cos q1 afresh, the rotations' rounding gone
            trig = None
        if motor is None:
            q, v, trig = kernel.plant_step(q, v, tau0[k], tau1[k], dt[k], trig)
            continue
        for _ in range(substeps[k]):
            q, v, m, trig = kernel.motor_step(q, v, m, volts[k], tau1[k], dt[k] / substeps[k],
                                              theta[11], theta[12], time_constants, trig)
    return (angles, speeds) if rates else angles


def motor_substeps(theta: np.ndarray, h_s, motor: MotorModel) -> np.ndarray:
    """
    Return the RK4 substeps the arm's fastest mode through the motor needs at steps ``h_s``.

    The arm's inertia with the pendulum reacting is as low as a - c^2 / d. Without a winding
    the back-EMF damps it at beta / inertia: on the robot about 1400 to 2700 per s, at RK4's
    bound (2.78) at 1 ms; each substep keeps h rate <= 1. With a winding of time constant
    tau_e, arm and winding ring at sqrt(beta / (tau_e inertia)) (overdamped: the faster root
    of s^2 + s / tau_e + beta / (tau_e inertia)): on the robot 370 per s at a damping ratio of
    0.05. Each substep keeps h rate <= 1: one serves a driver's periods of 1 to 2.7 ms, more
    the longer ones of a loaded driver's loop (one RK4 step of 5 ms loses 17 % of that mode's
    amplitude, and at 8 ms it diverges).

    :param h_s: the step, or one per step (an array): then an array of substeps per step.
    """
    a, c, d, beta = theta[0], theta[2], theta[3], theta[12]
    with np.errstate(all='ignore'):
        inertia = np.maximum(a - c * c / d, 1e-12 * a)
        if motor.time_constant_s > 0.0:
            tau_e = motor.time_constants(theta[11], beta)
            half_trace = 0.5 / tau_e
            stiffness = beta / (tau_e * inertia)
            overdamped = half_trace + np.sqrt(np.maximum(half_trace ** 2 - stiffness, 0.0))
            rate = np.max(np.where(half_trace ** 2 >= stiffness, overdamped,
                                   np.sqrt(stiffness)))
        else:
            rate = np.max(beta / inertia)
    if not np.isfinite(rate):
        return np.full(np.shape(h_s), MAX_SUBSTEPS, dtype=int)
    return np.clip(np.ceil(np.asarray(h_s) * rate), 1, MAX_SUBSTEPS).astype(int)


@dataclass(frozen=True)
class OutputErrorFit:
    """
    The refined base parameters and their statistics.

    :param estimate: in ``names`` order (PARAMETERS, or MOTOR_PARAMETERS for a fit through
        the motor); ``covariance`` from the Jacobian;
        ``bootstrap_std`` from the block bootstrap; ``std`` the larger of the two.
    :param rms_rad: per joint, the RMS of the angle residual; ``windows``, ``window_s``.
    """

    estimate: np.ndarray
    covariance: np.ndarray
    bootstrap_std: np.ndarray
    rms_rad: tuple
    windows: int
    window_s: float
    iterations: int
    stiction_velocity_radps: tuple
    names: tuple = PARAMETERS
    fixed: tuple = ()  # the names held at their start (std 0)

    @property
    def jacobian_std(self) -> np.ndarray:
        """Return the standard deviations of the Jacobian's covariance."""
        return np.sqrt(np.diag(self.covariance))

    @property
    def std(self) -> np.ndarray:
        """Return the reported standard deviations: the larger of Jacobian and bootstrap."""
        return np.maximum(self.jacobian_std, self.bootstrap_std)

    @property
    def correlation(self) -> np.ndarray:
        """Return the estimates' correlation matrix (from the Jacobian)."""
        return correlation_of(self.covariance)

    def as_dict(self) -> dict:
        """Return {name: value} in ``names`` order."""
        return dict(zip(self.names, map(float, self.estimate)))


class _Problem:
    """
    The residual over the free parameters alone, the windows' initial states projected out.

    Variable projection (Golub and Pereyra; Kaufman's Jacobian): each window's initial state
    is a nuisance, 4 values (5 with a motor's winding) that only that window's rows see. For
    parameters ``p`` the residual is the one left after the best initial states, to first
    order: from a batch simulated at the current initial states with the Jacobian's variants,
    each window's Gauss-Newton step in its state (a small solve) is taken, and the residual
    and the parameters' Jacobian are projected onto the complement of the states' columns.
    The states move by that step for the next call, so that at convergence the projection is
    exact. least_squares then fits the free parameters, not 4 or 5 more per window.

    ``template``: all fit coordinates; ``free``: the indices fitted, the rest stay or, for
    ``ties`` (target, source), follow their source.
    """

    def __init__(self, windows, scale_rad, stiction, template, free, ties=(), offsets=True):
        self.ties = tuple(ties)
        self.w = windows
        # Each window's nuisances: its initial state and, with ``offsets``, the pendulum
        # encoder's offset (a last row, not simulated: an output's shift).
        self.offsets = int(bool(offsets))
        self.x0 = np.vstack([windows.x0, np.zeros((self.offsets, windows.count))])
        self.stiction = tuple(stiction)
        self.scale = np.asarray(scale_rad, dtype=float)
        self.template = np.asarray(template, dtype=float)
        self.free = np.asarray(free, dtype=int)
        self.rows = slice(RESIDUAL_STRIDE, None, RESIDUAL_STRIDE)
        self.measured = windows.q[self.rows]
        # Through a motor, a step in the parameters moves the windows' states far (the
        # back-EMF ties the arm's speed to the volts): one Gauss-Newton pass in the states
        # mispredicts the residual, and the fit stalls; two follow it.
        self.passes = 1 if windows.motor is None else 2
        self._cached = None
        self.best_cost = np.inf

    def full(self, p_free):
        """Return all coordinates with the free ones ``p_free``."""
        p = self.template.copy()
        p[self.free] = p_free
        return self._tie(p)

    def _tie(self, p):
        for target, source in self.ties:
            p[target] = p[source]
        return p

    def spread(self) -> np.ndarray:
        """Return d(all coordinates) / d(free ones): 0 rows for fixed, a tie its source's."""
        spread = np.zeros((len(self.template), len(self.free)))
        spread[self.free, np.arange(len(self.free))] = 1.0
        for target, source in self.ties:
            spread[target] = spread[source]
        return spread

    def residual(self, p):
        """
        Return the projected residual at ``p``; its Jacobian is computed on the way.

        The passes before the last simulate the states' variants alone: their step needs
        d r / d x0 only, and the parameters' variants are most of a batch.
        """
        x0 = self.x0
        for k in range(self.passes):
            jac_p, jac_x, r = self.jacobian(p, x0, parameters=k == self.passes - 1)
            if not (np.all(np.isfinite(r)) and np.all(np.isfinite(jac_p))
                    and np.all(np.isfinite(jac_x))):
                # A simulation that diverged: a residual larger than any, so that the step
                # is refused, and the initial states stay.
                self._cached = (p.copy(), np.zeros((r.size, len(p))))
                return np.full(r.size, DIVERGED)
            projected_r, projected_jac, step = _project(jac_p, jac_x, r, self.w.count)
            x0 = x0 + step
        cost = float(projected_r @ projected_r)
        if cost < self.best_cost:  # the states follow the best parameters seen so far
            self.best_cost = cost
            self.x0 = x0
        self._cached = (p.copy(), projected_jac)
        return projected_r

    def jac(self, p):
        """Return the projected Jacobian at ``p`` (from the residual's batch when there)."""
        if self._cached is None or not np.array_equal(self._cached[0], p):
            self.residual(p)
        return self._cached[1]

    def settle(self, p, passes=2):
        """Take the initial states to their optimum for ``p``; return the exact parts."""
        for _ in range(passes):
            jac_p, jac_x, r = self.jacobian(p, self.x0)
            self.x0 = self.x0 + _project(jac_p, jac_x, r, self.w.count)[2]
        return self.jacobian(p, self.x0)

    def settle_states(self, p, passes=SETTLE_PASSES, halvings=3):
        """
        Move each window's state towards its optimum for ``p`` where its own residual falls.

        Before a fit: least_squares takes the first evaluation's cost as its reference, and
        that cost is the residual predicted after one linear step in the states. From states
        cut from the record (a coarse encoder's differentiated velocities) over long windows
        the prediction can lie far below what any step reaches, and every step is refused.
        A Gauss-Newton step in a window's state is taken, halved up to ``halvings`` times,
        where it lowers that window's residual.
        """
        count = self.w.count
        for _ in range(passes):
            _, jac_x, r = self.jacobian(p, self.x0, parameters=False)
            if not (np.all(np.isfinite(r)) and np.all(np.isfinite(jac_x))):
                return
            step = _project(np.zeros((r.size, 0)), jac_x, r, count)[2]
            before = np.sum(r.reshape(-1, count) ** 2, axis=0)
            pending = np.ones(count, dtype=bool)
            for halving in range(halvings + 1):
                trial = self.x0 + step * (0.5 ** halving) * pending
                after = self.jacobian(p, trial, parameters=False, initial_states=False)[2]
                after = np.sum(after.reshape(-1, count) ** 2, axis=0)
                better = pending & np.isfinite(after) & (after < before)
                self.x0[:, better] = trial[:, better]
                pending &= ~better
                if not pending.any():
                    break

    def _residual(self, q):
        return ((q - self.measured) / self.scale[None, :, None]).ravel()

    def jacobian(self, p, x0, parameters=True, initial_states=True):
        """
        Return (d r / d p, d r / d x0 of each row's own window, r) by forward differences.

        One batch: 1 + free + states runs per window; without ``parameters`` or
        ``initial_states`` their variants are left out, and their derivative has no columns.
        A batch's cost is its steps' numpy overhead more than its runs, so the variants cost
        less than their count says.
        """
        n, nf = self.w.count, (len(p) if parameters else 0)
        nx = x0.shape[0] - self.offsets  # the simulated states
        ns = nx if initial_states else 0
        offset = x0[nx] if self.offsets else 0.0
        variants = 1 + nf + ns
        full = self.full(p)
        steps_p = 1e-6 * np.maximum(np.abs(full), 1e-3 * np.max(np.abs(full[:5])))
        steps_p[5:] = 1e-6 * np.maximum(np.abs(full[5:]), 1e-6)
        steps_p = steps_p[self.free][:nf]
        steps_x = np.array([1e-6, 1e-6, 1e-5, 1e-5, 1e-6][:nx])
        coordinates = np.repeat(full[:, None], variants, axis=1)
        for i, index in enumerate(self.free[:nf]):
            coordinates[index, 1 + i] += steps_p[i]
        self._tie(coordinates)
        states = np.repeat(x0[:nx, None, :], variants, axis=1)  # (nx, variants, n)
        for i in range(ns):
            states[i, 1 + nf + i] += steps_x[i]
        theta = np.stack([base_from_coordinates(c) for c in coordinates.T], axis=1)
        theta_runs = np.repeat(theta, n, axis=1)  # variant-major: run = variant * n + window
        batch = self.w.tiled(variants, states.reshape(nx, variants * n))
        q = batch.simulate(theta_runs, self.stiction)[self.rows]
        q = q.reshape(q.shape[0], 2, variants, n)
        q[:, 1] += offset  # the pendulum's encoder reads its angle shifted by the offset
        base = self._residual(q[:, :, 0])
        jac_p = np.stack([(self._residual(q[:, :, 1 + i]) - base) / steps_p[i]
                          for i in range(nf)], axis=1) if nf else np.zeros((base.size, 0))
        # Row r's derivative by its own window's initial state (the others do not move it).
        columns = [(self._residual(q[:, :, 1 + nf + i]) - base) / steps_x[i]
                   for i in range(ns)]
        if self.offsets and initial_states:  # d r / d offset: 1 / scale in the pendulum's rows
            shift = np.zeros((q.shape[0], 2, n))
            shift[:, 1] = 1.0 / self.scale[1]
            columns.append(shift.ravel())
        jac_x = np.stack(columns, axis=1) if columns else np.zeros((base.size, 0))
        return jac_p, jac_x, base


def fitted_states(windows: Windows, theta: np.ndarray,
                  stiction_velocity_radps: Sequence[float], passes: int = 3) -> np.ndarray:
    """
    Return each window's initial state fitted to its record for ``theta``, held.

    The validation's counterpart of the fit's nuisance states: a model replayed from the
    state a smoothing filter reads at a window's start carries that reading's error (the
    rate's, through a coarse encoder and after a step of the volts) for the whole window.
    Gauss-Newton in the states alone; a window keeps a step only where its own misfit falls.
    """
    theta = np.asarray(theta, dtype=float)
    p = coordinates_from_base(theta, len(theta))
    problem = _Problem(windows, _joint_scales(windows, p, stiction_velocity_radps),
                       stiction_velocity_radps, p, free=[], offsets=False)
    x0 = windows.x0.copy()
    for _ in range(passes):
        _, jac_x, r = problem.jacobian(np.zeros(0), x0)
        trial = x0 + _project(np.zeros((r.size, 1)), jac_x, r, windows.count)[2]
        after = problem.jacobian(np.zeros(0), trial)[2]
        with np.errstate(all='ignore'):
            better = (np.sum(_by_window(after[:, None], windows.count) ** 2, axis=(1, 2))
                      < np.sum(_by_window(r[:, None], windows.count) ** 2, axis=(1, 2)))
        x0 = np.where(better[None, :], trial, x0)
    return x0


def _by_window(matrix, windows):
    """Return (windows, rows of one window, columns) of a (rows, columns) matrix."""
    rows = matrix.shape[0] // windows  # not -1: a matrix of no columns has no size to divide
    return matrix.reshape(rows, windows, matrix.shape[-1]).transpose(1, 0, 2)


def _project(jac_p, jac_x, r, windows):
    """
    Return (P r, P J_p, the states' Gauss-Newton step (states, windows)).

    P removes, window by window, what that window's initial state can explain.
    """
    jx = _by_window(jac_x, windows)  # (n, m, states)
    jp = _by_window(jac_p, windows)
    nx = jx.shape[-1]
    rw = r.reshape(-1, windows).T  # (n, m)
    normal = np.einsum('wri,wrj->wij', jx, jx)
    # A little Levenberg-Marquardt damping: a window whose state the record hardly
    # determines (a joint at rest in its stiction) takes a small step, not a wild one.
    normal = normal + (1e-3 * np.einsum('wii->wi', normal)[:, :, None] + 1e-12) * np.eye(nx)
    step = -np.linalg.solve(normal, np.einsum('wri,wr->wi', jx, rw)[:, :, None])[:, :, 0]
    along = np.linalg.solve(normal, np.einsum('wri,wrj->wij', jx, jp))  # (n, states, free)
    projected_r = rw + np.einsum('wri,wi->wr', jx, step)
    projected_jac = jp - np.einsum('wri,wij->wrj', jx, along)
    return (projected_r.T.ravel(),
            projected_jac.transpose(1, 0, 2).reshape(r.size, jp.shape[-1]), step.T)


def refine(segments: Sequence[Segment], start: np.ndarray,
           window_s: Sequence[float] = (0.1, 0.25, 0.5),
           stiction_velocity_radps: Sequence[float] = (0.05, 0.05), bootstrap: int = 200,
           seed: int = 0, max_iterations: int = 25, motor: Optional[MotorModel] = None,
           fixed: Sequence[str] = (), tied: Optional[dict] = None) -> OutputErrorFit:
    """
    Refine ``start`` (the 9 base parameters, or all PARAMETERS) by output error in windows.

    :param window_s: the window lengths of successive fits, each from the last one's estimate:
        short windows are nearly linear in the parameters, so they converge from a poor start
        (a coarse encoder's linear fit); long ones see the slow terms (friction) better. The
        statistics are the last fit's.
    :param bootstrap: resamples of the block bootstrap (0: none, the Jacobian's only).
    :param motor: drive the arm by the segments' volts through this model; ``start`` then
        ends with the motor's gain and back-EMF damping (MOTOR_PARAMETERS).
    :param fixed: names of parameters held at their start: volts and motion alone fix the
        parameters only up to a common scale (every torque times s moves nothing), so a
        motor fit needs one, such as ``e`` (m1 g l1, weighed and measured).
    :param tied: {target: source} names: the target follows its source (a static Coulomb
        level equal to the dynamic one).
    """
    names = MOTOR_PARAMETERS if motor is not None else PARAMETERS
    estimate = np.asarray(start, dtype=float)
    extra = len(names) - COUNT  # a motor's start ends with its two
    if len(estimate) not in (len(BASE_PARAMETERS) + extra, len(names)):
        raise ValueError(f'start has {len(estimate)} values; {names} need {len(names)}')
    tied = dict(tied or {})
    unknown = (set(fixed) | set(tied) | set(tied.values())) - set(names)
    if unknown:
        raise ValueError(f'cannot fix or tie {sorted(unknown)}: not among {names}')
    ties = [(names.index(target), names.index(source)) for target, source in tied.items()]
    free = [i for i, name in enumerate(names) if name not in fixed and name not in tied]
    evaluations = 0
    for length in window_s:
        windows = cut_windows(segments, length, motor=motor)
        if windows.count < 3:
            raise IdentificationError(f'{windows.count} windows of {length:g} s: the '
                                      'output-error fit needs at least 3')
        p0 = coordinates_from_base(estimate, len(names))
        if motor is not None:
            windows = windows.with_motor_start(p0[11], p0[12])
        problem = _Problem(windows, _joint_scales(windows, p0, stiction_velocity_radps),
                           stiction_velocity_radps, p0, free, ties)
        lower = np.zeros(len(names))
        lower[[1, 4]] = 1e-12  # b and e divide
        if motor is not None:
            lower[11] = 1e-12  # R = beta / g^2
        lower = lower[free]
        last = length == window_s[-1]
        # The earlier fits only bring the estimate near: loose tolerances, few evaluations.
        tolerance = 1e-8 if last else 1e-4
        problem.settle_states(np.maximum(p0[free], lower))
        p_free, runs = _minimise(problem, np.maximum(p0[free], lower), lower,
                                 max_iterations if last else EARLY_EVALUATIONS, tolerance)
        evaluations += runs
        estimate = base_from_coordinates(problem.full(p_free))
    jac_p, jac_x, residual = problem.settle(p_free)
    return _statistics(problem, p_free, jac_p, jac_x, residual, window_s[-1], evaluations,
                       bootstrap, seed, names, tuple(fixed))


def _units(p):
    """Return each fit coordinate's unit: its start, or a floor for one that starts at 0."""
    floor = np.full(len(p), UNIT_FLOOR * abs(p[4]))
    floor[:4] = UNIT_FLOOR * np.max(np.abs(p[:4]))
    floor[COUNT:] = 0.0  # the motor's two start from its file
    return np.maximum(np.abs(p), np.maximum(floor, 1e-300))


def _minimise(problem, x, lower, evaluations, tolerance):
    """
    Return (the free coordinates least_squares ends at, its evaluations) from ``x``.

    In units of each coordinate's start: xtol compares a step with the whole vector, so in
    raw units an inertia's (1e-4 kg m^2) change of 10 % passed for converged beside a
    motor's 0.27 N m s/rad. The windows' states follow the best parameters, so the cost
    least_squares sees moves between its calls, and a step the moved states refuse shrinks
    its trust region: a run ended so (xtol) while the cost fell is run again from its end.
    """
    from scipy.optimize import least_squares
    unit = _units(problem.full(x))[problem.free]
    u, cost, used = x / unit, np.inf, 0
    for _ in range(RUNS):
        result = least_squares(lambda v: problem.residual(v * unit), u,
                               jac=lambda v: problem.jac(v * unit) * unit,
                               bounds=(lower / unit, np.inf), x_scale=1.0,
                               max_nfev=evaluations, xtol=tolerance, ftol=tolerance)
        used += result.nfev
        fell = result.cost < cost * (1.0 - tolerance)
        u, cost = result.x, min(cost, result.cost)
        if result.status != 3 or not fell:
            break
    return u * unit, used


def _joint_scales(windows, p, stiction_velocity_radps):
    """
    Return each joint's residual scale at coordinates ``p``: the weights of the fit.

    The joints' angles differ in scale and resolution (the robot's arm encoder is 50 times
    coarser than its pendulum's), so each is weighted by its own misfit.
    """
    error = windows.simulate(base_from_coordinates(p)[:, None], stiction_velocity_radps) \
        - windows.q
    with np.errstate(all='ignore'):
        scale = np.sqrt(np.mean(error ** 2, axis=(0, 2)))
    if not np.all(np.isfinite(scale)):
        scale = np.std(windows.q, axis=(0, 2))
    return np.maximum(scale, 1e-9)


def _window_blocks(jac_p, jac_x, residual, windows):
    """
    Return each window's reduced normal matrix (n, free, free) and gradient (n, free).

    Its initial state eliminated (Schur complement): ``S_w = A_w - B_w C_w^-1 B_w^T`` and
    ``s_w = g_w - B_w C_w^-1 h_w`` with A, B, C the blocks of J_w^T J_w and g, h of J_w^T r_w.
    Weighting a window by c multiplies both by c, so a resample of the windows is a weighted
    sum of these.
    """
    jp, jx = _by_window(jac_p, windows), _by_window(jac_x, windows)
    r = residual.reshape(-1, windows).T
    a = np.einsum('wri,wrj->wij', jp, jp)
    b = np.einsum('wri,wrj->wij', jp, jx)
    c = np.einsum('wri,wrj->wij', jx, jx)
    # A state no row sees (a winding's torque in a window that starts coasting) is no
    # unknown: a unit diagonal keeps the block invertible and its column out.
    unseen = np.einsum('wii->wi', c) == 0.0
    c = c + np.eye(c.shape[-1])[None] * unseen[:, None, :]
    g = np.einsum('wri,wr->wi', jp, r)
    h = np.einsum('wri,wr->wi', jx, r)
    c_inv_bt = np.linalg.solve(c, b.transpose(0, 2, 1))
    c_inv_h = np.linalg.solve(c, h[:, :, None])[:, :, 0]
    return a - b @ c_inv_bt, g - np.einsum('wij,wj->wi', b, c_inv_h)


def _statistics(problem, p_free, jac_p, jac_x, residual, window_s, iterations, bootstrap,
                seed, names, fixed):
    n, nx = problem.w.count, problem.x0.shape[0]
    nf = len(p_free)
    dof = max(residual.size - nf - nx * n, 1)
    sigma2 = float(residual @ residual) / dof
    normal, gradient = _window_blocks(jac_p, jac_x, residual, n)
    p = problem.full(p_free)
    mapping = _map_jacobian(p) @ problem.spread()  # a fixed coordinate has no spread
    covariance = mapping @ (sigma2 * np.linalg.pinv(normal.sum(axis=0))) @ mapping.T
    boot_std = np.zeros(len(p))
    if bootstrap > 1:
        rng = np.random.default_rng(seed)
        weights = np.stack([np.bincount(rng.integers(0, n, n), minlength=n)
                            for _ in range(bootstrap)]).astype(float)
        # One Gauss-Newton step from the optimum on each resample: its shift of the estimate.
        shifts = np.stack([-np.linalg.lstsq(np.tensordot(c, normal, 1), c @ gradient,
                                            rcond=None)[0] for c in weights])
        boot_std = np.std(shifts @ mapping.T, axis=0, ddof=1)
    r = residual.reshape(-1, 2, n) * problem.scale[None, :, None]
    rms = tuple(float(np.sqrt(np.mean(r[:, j] ** 2))) for j in (0, 1))
    return OutputErrorFit(base_from_coordinates(p), covariance, boot_std, rms, n, window_s,
                          iterations, problem.stiction, tuple(names), fixed)


# The Savitzky-Golay windows (samples) the linear start is tried with: from +-5 ms, right for a
# fine encoder at 1 kHz, to +-160 ms for a coarse one, whose second differences are noise.
START_WINDOWS = (11, 21, 41, 81, 161, 321)


def choose_start(segments: Sequence[Segment], window_s: float = 0.5,
                 stiction_velocity_radps: Sequence[float] = (0.05, 0.05),
                 smoothing_windows: Sequence[int] = START_WINDOWS):
    """
    Return (LinearFit, its window, the RMS residual per joint) of the best linear start.

    Each smoothing window gives a linear fit; the one whose simulated windows follow the
    record best (the output error of the refinement, with the record's initial states) is
    the start. A coarse encoder needs a long window, a fast plant a short one; the record
    tells which.
    """
    from .identify import fit_linear_records
    windows = cut_windows(segments, window_s)
    records = [s.evenly_sampled() for s in segments]
    best, errors = None, []
    for smoothing in smoothing_windows:
        try:
            fit = fit_linear_records(records, smoothing)
        except IdentificationError as error:
            errors.append(str(error))
            continue
        theta = base_from_coordinates(coordinates_from_base(fit.estimate))
        if theta[1] <= 1e-12 or theta[4] <= 1e-12:
            continue
        q = simulate_windows(theta[:, None], windows.x0, windows.tau0, windows.tau1,
                             windows.dt_s, stiction_velocity_radps)
        with np.errstate(all='ignore'):
            error = q - windows.q
            rms = np.sqrt(np.mean(error * error, axis=(0, 2)) / np.mean(
                (windows.q - windows.q.mean(axis=0)) ** 2, axis=(0, 2)))
        score = float(np.sum(rms)) if np.all(np.isfinite(rms)) else np.inf
        if best is None or score < best[0]:
            best = (score, fit, smoothing)
    if best is None or not np.isfinite(best[0]):
        raise IdentificationError(errors[0] if errors else 'no linear start simulates the '
                                                           'record: the data are not a motion '
                                                           'of eq. (1)')
    return best[1], best[2], best[0]


def plant_of(theta: np.ndarray, nominal: PlantParams,
             stiction_velocity_radps: Sequence[float]) -> PlantParams:
    """
    Return the PlantParams of PARAMETERS ``theta``: its physical parameters and friction.

    The arm's mass and g are the nominal plant's (eq. (1) does not determine m0).
    """
    theta = np.asarray(theta, dtype=float)
    base = dict(zip(BASE_PARAMETERS, map(float, theta[:9])))
    values = physical(base, nominal.gravity_mps2)
    friction = FrictionParams(
        (float(theta[5]), float(theta[7])), (float(theta[9]), float(theta[10])),
        (float(theta[6]), float(theta[8])), tuple(float(v) for v in stiction_velocity_radps))
    return PlantParams(reading='identified', arm_mass_kg=nominal.arm_mass_kg,
                       gravity_mps2=nominal.gravity_mps2, friction=friction,
                       **{k: max(v, 0.0) for k, v in values.items()})


def draw_from_region(estimate: np.ndarray, std: np.ndarray, correlation: np.ndarray,
                     count: int, nominal: PlantParams, stiction_velocity_radps: Sequence[float],
                     seed: int = 0) -> list:
    """
    Return ``count`` plants drawn from an identification's confidence region (seeded).

    Normal with the estimates as mean and covariance ``std std^T * correlation``; each draw is
    taken to the physical region (the fit's coordinates clipped at 0) before it becomes a
    plant.
    """
    std = np.asarray(std, dtype=float)
    covariance = np.outer(std, std) * np.asarray(correlation, dtype=float)
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(np.asarray(estimate, dtype=float), covariance, count,
                                    method='eigh')
    return [plant_of(base_from_coordinates(coordinates_from_base(theta)), nominal,
                     stiction_velocity_radps) for theta in draws]
