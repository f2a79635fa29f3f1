"""
System identification of eq. (1) from measured motion: the linear least-squares start.

What the motion determines. Eq. (1) depends on the masses, lengths and inertias only through
the lumped constants ``k = (a, b, c, d, e)`` of ``PlantParams.k``::

    a = I0 + m1 L0^2,  b = m1 l1^2,  c = m1 l1 L0,  d = J1 + m1 l1^2,  e = m1 g l1

and it is linear in them and in the joints' friction. With the arm torque tau0 measured and
the pendulum's tau1 known (0, or a recorded disturbance), the inverse dynamics::

    tau0 = a ddq0 + b (s^2 ddq0 + 2 s co dq0 dq1) + c (co ddq1 - s dq1^2)
           + fv0 dq0 + fc0 sgn dq0
    tau1 = b (-s co dq0^2) + c co ddq0 + d ddq1 - e s + fv1 dq1 + fc1 sgn dq1

(s = sin q1, co = cos q1; the signs are ``plant.accelerations_sc``'s) are one linear system
``Y theta = tau`` in ``theta = (a, b, c, d, e, fv0, fc0, fv1, fc1)``: these nine are the base
parameters, identifiable together when the excitation is rich enough. Only the arm row carries
a measured torque, and it fixes the scale of the pendulum row's parameters; ``b`` is seen only
through the terms in sin q1, so a pendulum that only swings a little about hanging determines
it poorly (its interval says so). Given g, the base parameters give back m1 = e^2 / (g^2 b),
l1 = b g / e, L0 = c g / e, J1 = d - b and I0 = a - m1 L0^2; the arm's mass m0 enters eq. (1)
only through I0 and is not identifiable.

Friction is the viscous and Coulomb (dynamic) law of ``plant.friction_torques`` beyond the
stiction region: samples of a joint's row with that joint slower than ``coulomb_speed`` are
left out, where the smooth stiction law is neither viscous nor Coulomb.

Derivatives: the measured angles are smoothed and differentiated by a centred (zero-phase)
Savitzky-Golay filter, and the torques pass through the same smoothing, so both sides of the
regression see the same filter.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

BASE_PARAMETERS = ('a', 'b', 'c', 'd', 'e', 'viscous_arm', 'coulomb_arm', 'viscous_pendulum',
                   'coulomb_pendulum')


# The largest departure of a sampling interval from the median one, as a fraction of it.
MAX_JITTER = 0.25


class IdentificationError(ValueError):
    """The data do not determine the parameters (too short, no excitation): one line why."""


def savitzky_golay(window: int, order: int, derivative: int, h_s: float) -> np.ndarray:
    """
    Return the centred filter of ``window`` (odd) samples fitting a polynomial of ``order``.

    Convolved with a signal sampled every ``h_s`` (``np.convolve(x, taps[::-1], 'same')``
    order: the taps apply from the oldest sample to the newest), it gives the signal's
    ``derivative``-th derivative at the window's centre.
    """
    if window % 2 == 0 or window <= order or derivative > order:
        raise ValueError('the window is odd and longer than the order, which is >= derivative')
    half = window // 2
    offsets = np.arange(-half, half + 1, dtype=float)
    vandermonde = offsets[:, None] ** np.arange(order + 1)[None, :]
    taps = np.linalg.pinv(vandermonde)[derivative] * math.factorial(derivative)
    return taps / h_s ** derivative


def _apply(taps, signal):
    """Return the filtered signal on the samples whose whole window lies inside the record."""
    return np.convolve(signal, taps[::-1], mode='valid')


def smoothed_derivatives(q: np.ndarray, h_s: float, window: int = 11, order: int = 3):
    """
    Return (q, dq, ddq) of the angles ``q`` (N,) smoothed and differentiated, zero-phase.

    The first and last ``window // 2`` samples are dropped (their window would leave the
    record): the results have N - window + 1 samples, aligned with ``q[window // 2:]``.
    """
    return tuple(_apply(savitzky_golay(window, order, r, h_s), q) for r in (0, 1, 2))


def regressor(q1, dq0, dq1, ddq0, ddq1):
    """Return the rows (Y0, Y1), each (N, 9), of the arm and pendulum inverse dynamics."""
    s, co = np.sin(q1), np.cos(q1)
    zero = np.zeros_like(q1)
    arm = np.stack((ddq0, s * s * ddq0 + 2.0 * s * co * dq0 * dq1, co * ddq1 - s * dq1 * dq1,
                    zero, zero, dq0, np.sign(dq0), zero, zero), axis=1)
    pendulum = np.stack((zero, -s * co * dq0 * dq0, co * ddq0, ddq1, -s, zero, zero, dq1,
                         np.sign(dq1)), axis=1)
    return arm, pendulum


@dataclass(frozen=True)
class LinearFit:
    """
    The least-squares estimate of the base parameters, with its statistics.

    :param estimate: (9,) in BASE_PARAMETERS order.
    :param covariance: (9, 9), the residual variance times (Y^T Y)^-1 (rows weighted by the
        inverse of each joint's residual variance).
    :param rows: the regression's rows used; ``rms_residual_nm``: per joint.

    The covariance counts the residuals' scatter, not the smoothing's bias. On noise-free
    simulated data the bias is the larger: up to 0.3 % of the base parameters against standard
    deviations of 0.001-0.03 % (test_identify.py), so these are a start for an output-error
    fit, not intervals to report.
    """

    estimate: np.ndarray
    covariance: np.ndarray
    rows: int
    rms_residual_nm: tuple

    @property
    def std(self) -> np.ndarray:
        """Return the estimates' standard deviations."""
        return np.sqrt(np.diag(self.covariance))

    @property
    def correlation(self) -> np.ndarray:
        """Return the estimates' correlation matrix."""
        return correlation_of(self.covariance)

    def as_dict(self) -> dict:
        """Return {name: value} in BASE_PARAMETERS order."""
        return dict(zip(BASE_PARAMETERS, map(float, self.estimate)))


def correlation_of(covariance: np.ndarray) -> np.ndarray:
    """Return the correlation matrix of a covariance (a parameter of zero variance: 0s)."""
    std = np.sqrt(np.diag(covariance))
    std = np.where(std > 0.0, std, 1.0)
    return covariance / np.outer(std, std)


def fit_linear(t_s: np.ndarray, q: np.ndarray, tau0: np.ndarray,
               tau1: Optional[np.ndarray] = None, window: int = 11,
               coulomb_speed: Sequence[float] = (0.15, 0.15)) -> LinearFit:
    """
    Fit the base parameters to angles ``q`` (N, 2) and torques sampled at the times ``t_s``.

    :param tau0: the arm torque applied over the period that ended at each sample (N,), as
        /joint_states carries it in ``effort``; ``tau1`` the pendulum's (None: 0). The torque
        at a sample is taken as the mean of the periods before and after it, and smoothed by
        the filter the angles are differentiated with.
    :param window: the Savitzky-Golay window in samples (11 at 1 kHz: +-5 ms; a longer one
        biases the estimates on a fast plant: 41 gives 4-8 % on upstream's robot).
    :param coulomb_speed: per joint, rows of a joint slower than this are left out, rad/s.
    :raises IdentificationError: too few samples, or motion that leaves parameters undetermined.
    """
    return fit_linear_records([(t_s, q, tau0, tau1)], window, coulomb_speed)


def fit_linear_records(records, window: int = 11,
                       coulomb_speed: Sequence[float] = (0.15, 0.15)) -> LinearFit:
    """Fit the base parameters to several records (t_s, q, tau0, tau1) at once (fit_linear)."""
    parts = [_rows(*record, window) for record in records]
    rows = [np.vstack([part[0][j] for part in parts]) for j in (0, 1)]
    torques = [np.concatenate([part[1][j] for part in parts]) for j in (0, 1)]
    speeds = [np.concatenate([part[2][j] for part in parts]) for j in (0, 1)]
    kept = [np.abs(speeds[j]) > coulomb_speed[j] for j in (0, 1)]
    # Each joint's rows weighted by its residual's scale, estimated from an unweighted fit.
    y = [rows[j][kept[j]] for j in (0, 1)]
    b = [torques[j][kept[j]] for j in (0, 1)]
    if min(len(b[0]), len(b[1])) < 2 * len(BASE_PARAMETERS):
        raise IdentificationError('the joints hardly move: no rows beyond the Coulomb speed')
    theta = _solve(np.vstack(y), np.concatenate(b))
    residual = [b[j] - y[j] @ theta for j in (0, 1)]
    scale = [max(float(np.sqrt(np.mean(r * r))), 1e-12) for r in residual]
    weighted = np.vstack([y[j] / scale[j] for j in (0, 1)])
    theta = _solve(weighted, np.concatenate([b[j] / scale[j] for j in (0, 1)]))
    residual = [b[j] - y[j] @ theta for j in (0, 1)]
    dof = len(weighted) - len(BASE_PARAMETERS)
    sigma2 = sum(float(np.sum((residual[j] / scale[j]) ** 2)) for j in (0, 1)) / dof
    covariance = sigma2 * np.linalg.inv(weighted.T @ weighted)
    return LinearFit(theta, covariance, len(weighted),
                     tuple(float(np.sqrt(np.mean(r * r))) for r in residual))


def _rows(t_s, q, tau0, tau1, window):
    """Return one record's regressor rows, smoothed torques and rates, per joint."""
    t_s, q = np.asarray(t_s, dtype=float), np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or len(t_s) != len(q):
        raise IdentificationError('q must be (N, 2) with one time per sample')
    if len(t_s) < 4 * window:
        raise IdentificationError(f'{len(t_s)} samples: identification needs at least '
                                  f'{4 * window}')
    h = float(np.median(np.diff(t_s)))
    # A realtime record's stamps jitter by a few per cent (the filter takes them as even: a
    # start, which the output-error fit, stepping by the stamps, refines); more is a gap.
    if not h > 0.0 or np.max(np.abs(np.diff(t_s) - h)) > MAX_JITTER * h:
        raise IdentificationError('the samples are not evenly spaced in time (a gap: split '
                                  'the record there)')
    smooth = savitzky_golay(window, 3, 0, h)
    q = q[:-1]  # the last sample has no period after it
    (_, d0, dd0), (q1, d1, dd1) = (smoothed_derivatives(q[:, j], h, window) for j in (0, 1))
    torques = tuple(_apply(smooth, _at_samples(tau)) for tau in (
        tau0, np.zeros(len(t_s)) if tau1 is None else tau1))
    return regressor(q1, d0, d1, dd0, dd1), torques, (d0, d1)


def _at_samples(effort):
    """Return the torque at each sample but the last: the mean of the periods around it."""
    effort = np.asarray(effort, dtype=float)
    return 0.5 * (effort[:-1] + effort[1:])


def _solve(y, b):
    """Return the least-squares solution, refusing a rank-deficient regressor."""
    # Columns scaled to unit norm, so that the rank test compares like with like.
    norms = np.linalg.norm(y, axis=0)
    if np.any(norms == 0.0):
        missing = [BASE_PARAMETERS[i] for i in np.flatnonzero(norms == 0.0)]
        raise IdentificationError(f'the motion does not excite {", ".join(missing)}')
    scaled = y / norms
    singular = np.linalg.svd(scaled, compute_uv=False)
    if singular[-1] < 1e-8 * singular[0]:
        raise IdentificationError(f'the motion does not separate the parameters (condition '
                                  f'{singular[0] / singular[-1]:.3g})')
    return np.linalg.lstsq(scaled, b, rcond=None)[0] / norms


def physical(base: dict, gravity_mps2: float = 9.81) -> dict:
    """Return the masses, lengths and inertias that the base parameters determine (not m0)."""
    a, b, c, d, e = (base[name] for name in BASE_PARAMETERS[:5])
    g = gravity_mps2
    m1 = e * e / (g * g * b)
    length = c * g / e
    return {'pendulum_mass_kg': m1, 'pendulum_com_m': b * g / e, 'arm_length_m': length,
            'pendulum_inertia_kgm2': d - b, 'arm_inertia_kgm2': a - m1 * length * length}
