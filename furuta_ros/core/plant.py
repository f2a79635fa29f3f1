"""
Furuta pendulum dynamics, eq. (1) of the paper, and a fixed-step RK4 integrator.

Conventions (the one place they are written down; docs/architecture.md, "Conventions"):

- state ``x = (q0, q1, dq0, dq1)``: arm angle q0 (``arm_joint``), pendulum angle q1
  (``pendulum_joint``) with q1 = 0 upright, and their rates; rad and rad/s.
- torques ``(tau0, tau1)`` in N*m on the arm and pendulum joints. tau0 = motor torque u plus any
  arm disturbance, tau1 = pendulum disturbance (the pendulum has no actuator).
- positive q1 is the direction gravity pushes a pendulum tilted to q1 > 0 (``G_m1 = -m1 g l1
  sin q1``), and an arm acceleration ddq0 > 0 drives ddq1 < 0 near upright (``M12 > 0``).

The model is ``M(q) ddq + C(q, dq) dq + G_m(q) = U + U_friction`` with M, C, G_m exactly as
printed in eq. (1). The printed affine form (4)-(5) has a sign error in g1 (ERRATA 1), so
the plant solves the 2x2 system from M, C, G_m directly; :func:`affine_form` offers both g1 for
the tests that show the difference.
"""

from dataclasses import dataclass, field, replace
import math
from typing import Optional

import numpy as np

from .params import load_parameters, ParameterError, require_choice, require_float
from .params import require_pair, section

DEFAULT_PLANT_FILE = 'plant_pendulum_length.yaml'
READINGS = ('pendulum_length', 'point_mass', 'uniform_rods')
# The ``friction.*`` parameters a node declares: off unless a parameter file turns it on.
FRICTION_DEFAULTS = {'friction.enabled': False,
                     'friction.viscous_nms_per_rad': [0.0, 0.0],
                     'friction.coulomb_static_nm': [0.0, 0.0],
                     'friction.coulomb_dynamic_nm': [0.0, 0.0],
                     'friction.stiction_velocity_radps': [0.1, 0.1]}


@dataclass(frozen=True)
class FrictionParams:
    """
    Joint friction of both joints, ordered ``(arm, pendulum)``.

    The law (ADAMS-style, smooth so RK4 keeps its order): viscous ``-b*v`` plus a Coulomb torque
    that rises smoothly from 0 to the static level over ``|v| <= v_s`` (stiction), falls smoothly
    to the dynamic level for ``v_s < |v| < 1.5 v_s`` and stays there beyond.

    :param viscous_nms_per_rad: viscous coefficient b, N*m*s/rad.
    :param coulomb_static_nm: static (stiction) friction torque, N*m.
    :param coulomb_dynamic_nm: dynamic (sliding) friction torque, N*m.
    :param stiction_velocity_radps: stiction transition velocity v_s, rad/s.
    """

    viscous_nms_per_rad: tuple = (0.0, 0.0)
    coulomb_static_nm: tuple = (0.0, 0.0)
    coulomb_dynamic_nm: tuple = (0.0, 0.0)
    stiction_velocity_radps: tuple = (0.1, 0.1)

    @classmethod
    def from_parameters(cls, params):
        """
        Build from the ``friction.*`` parameters; return None when friction is disabled.

        The values are checked even then: a parameter a node declares has a finite range
        whether it is used or not (docs/robustness.md). 1e3 N*m (and N*m*s/rad, rad/s) is far
        above every friction of a bench-top pendulum (config/friction_adams.yaml: 1e-2).
        """
        values = section(params, 'friction')
        friction = cls(
            viscous_nms_per_rad=require_pair(values, 'viscous_nms_per_rad', 0.0, 1e3,
                                             default=cls.viscous_nms_per_rad),
            coulomb_static_nm=require_pair(values, 'coulomb_static_nm', 0.0, 1e3,
                                           default=cls.coulomb_static_nm),
            coulomb_dynamic_nm=require_pair(values, 'coulomb_dynamic_nm', 0.0, 1e3,
                                            default=cls.coulomb_dynamic_nm),
            stiction_velocity_radps=require_pair(values, 'stiction_velocity_radps', 1e-9, 1e3,
                                                 default=cls.stiction_velocity_radps),
        )
        return friction if values.get('enabled', False) else None


@dataclass(frozen=True)
class PlantParams:
    """
    Physical parameters of eq. (1), SI units.

    :param reading: which reading of Table 1 this is (docs/model.md, "Readings of Table 1").
    :param arm_mass_kg: m0 (enters only through I0).
    :param arm_length_m: L0, the arm's length from the motor axis to the pendulum pivot.
    :param arm_inertia_kgm2: I0, the arm's inertia about the motor axis.
    :param pendulum_mass_kg: m1.
    :param pendulum_com_m: l1, distance from the pivot to the pendulum's centre of gravity.
    :param pendulum_inertia_kgm2: J1, the pendulum's inertia about its centre of gravity.
    :param gravity_mps2: g.
    :param friction: joint friction, or None for the frictionless plant of the paper.
    """

    reading: str
    arm_mass_kg: float
    arm_length_m: float
    arm_inertia_kgm2: float
    pendulum_mass_kg: float
    pendulum_com_m: float
    pendulum_inertia_kgm2: float
    gravity_mps2: float = 9.81
    friction: Optional[FrictionParams] = None
    # Lumped constants of M, C, G: (a, b, c, d, e), see :meth:`constants`.
    k: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        """Validate and cache the lumped constants used by the 1 kHz dynamics."""
        for name in ('arm_length_m', 'pendulum_mass_kg', 'pendulum_com_m', 'gravity_mps2'):
            if not getattr(self, name) > 0.0:
                raise ParameterError(f'plant parameter {name} must be > 0')
        for name in ('arm_mass_kg', 'arm_inertia_kgm2', 'pendulum_inertia_kgm2'):
            if not getattr(self, name) >= 0.0:
                raise ParameterError(f'plant parameter {name} must be >= 0')
        m1, l1, length = self.pendulum_mass_kg, self.pendulum_com_m, self.arm_length_m
        constants = (
            self.arm_inertia_kgm2 + m1 * length * length,  # a: M11 at q1 = 0
            m1 * l1 * l1,  # b: M11 = a + b sin^2 q1
            m1 * l1 * length,  # c: M12 = c cos q1
            self.pendulum_inertia_kgm2 + m1 * l1 * l1,  # d: M22
            m1 * self.gravity_mps2 * l1,  # e: G_m1 = -e sin q1
        )
        object.__setattr__(self, 'k', constants)

    @classmethod
    def from_parameters(cls, params):
        """Build from a flat parameter dict holding ``plant.*`` (and optional ``friction.*``)."""
        values = section(params, 'plant')
        # Finite ranges (docs/robustness.md): 1e3 kg, 100 m, 1e3 kg m^2 and 100 m/s^2 are
        # orders of magnitude above any Furuta pendulum (the paper's: 1.2 kg, 0.5 m).
        return cls(
            reading=str(values.get('reading', 'custom')),
            arm_mass_kg=require_float(values, 'arm_mass_kg', 0.0, 1e3),
            arm_length_m=require_float(values, 'arm_length_m', 0.0, 100.0, inclusive=False),
            arm_inertia_kgm2=require_float(values, 'arm_inertia_kgm2', 0.0, 1e3),
            pendulum_mass_kg=require_float(values, 'pendulum_mass_kg', 0.0, 1e3,
                                           inclusive=False),
            pendulum_com_m=require_float(values, 'pendulum_com_m', 0.0, 100.0, inclusive=False),
            pendulum_inertia_kgm2=require_float(values, 'pendulum_inertia_kgm2', 0.0, 1e3),
            gravity_mps2=require_float(values, 'gravity_mps2', 0.0, 100.0, default=9.81,
                                       inclusive=False),
            friction=FrictionParams.from_parameters(params),
        )

    @classmethod
    def load(cls, *files, node_name='plant_simulator'):
        """Load from parameter files (names in ``config/`` or paths); default: the default."""
        return cls.from_parameters(load_parameters(files or (DEFAULT_PLANT_FILE,), node_name))

    def without_friction(self):
        """Return the same plant with friction removed."""
        return replace(self, friction=None)

    def with_friction(self, friction):
        """Return the same plant with ``friction`` (a FrictionParams)."""
        return replace(self, friction=friction)

    def upright_region_rad(self):
        """
        Return acos((J1 + m1 l1^2) / (m1 l1 L0)), the |q1| below which G = g0 + g1 < 0.

        The text after eq. (14) claims G > 0 there; with the correct g1 it is negative (ERRATA 3).
        None when the ratio is >= 1 (then G > 0 everywhere).
        """
        _, _, c, d, _ = self.k
        ratio = d / c
        return math.acos(ratio) if ratio < 1.0 else None


def plant_reading_file(reading):
    """Return the parameter file name of a Table 1 reading."""
    require_choice({'reading': reading}, 'reading', READINGS)
    return f'plant_{reading}.yaml'


def mass_matrix(p, q1):
    """Return M(q) of eq. (1) as a 2x2 array."""
    a, b, c, d, _ = p.k
    s, co = math.sin(q1), math.cos(q1)
    return np.array([[a + b * s * s, c * co], [c * co, d]])


def coriolis_matrix(p, q1, dq0, dq1):
    """Return C(q, dq) of eq. (1) as a 2x2 array."""
    _, b, c, _, _ = p.k
    half_b_s2 = 0.5 * b * math.sin(2.0 * q1)
    return np.array([
        [half_b_s2 * dq1, -c * math.sin(q1) * dq1 + half_b_s2 * dq0],
        [-half_b_s2 * dq0, 0.0],
    ])


def gravity_vector(p, q1):
    """Return G_m(q) of eq. (1)."""
    return np.array([0.0, -p.k[4] * math.sin(q1)])


def accelerations_sc(k, s, co, dq0, dq1, tau0, tau1):
    """
    Solve ``M ddq = U - C dq - G_m`` given sin q1 and cos q1.

    Plain arithmetic, so it works on floats (the 1 kHz path) and on numpy arrays of any shape
    (batched runs) alike.

    :param k: the lumped constants ``PlantParams.k``.
    :param s: sin q1; ``co``: cos q1.
    :return: (ddq0, ddq1) in rad/s^2.
    """
    a, b, c, d, e = k
    m11 = a + b * s * s
    m12 = c * co
    # U - C dq - G_m, with (C dq)_0 = b sin2q1 dq0 dq1 - c sin q1 dq1^2 and
    # (C dq)_1 = -b sin q1 cos q1 dq0^2 (sin 2q1 / 2 = s co).
    h0 = tau0 - 2.0 * b * s * co * dq0 * dq1 + c * s * dq1 * dq1
    h1 = tau1 + b * s * co * dq0 * dq0 + e * s
    det = m11 * d - m12 * m12
    return (d * h0 - m12 * h1) / det, (m11 * h1 - m12 * h0) / det


def _smooth_step(x, x0, h0, x1, h1):
    """ADAMS' cubic STEP: h0 at x <= x0, h1 at x >= x1, C1 in between."""
    if x <= x0:
        return h0
    if x >= x1:
        return h1
    s = (x - x0) / (x1 - x0)
    return h0 + (h1 - h0) * s * s * (3.0 - 2.0 * s)


def _joint_friction(v, viscous, static, dynamic, v_s):
    if not isinstance(static, np.ndarray) and not (static or dynamic):
        return -viscous * v  # viscous only: also a run axis (core.batch) takes this path
    if isinstance(v, np.ndarray):
        return -viscous * v - _coulomb_runs(v, static, dynamic, v_s)
    speed = abs(v)
    if speed <= v_s:
        coulomb = _smooth_step(v, -v_s, -static, v_s, static)
    else:
        level = _smooth_step(speed, v_s, static, 1.5 * v_s, dynamic)
        coulomb = level if v > 0.0 else -level
    return -viscous * v - coulomb


def _coulomb_runs(v, static, dynamic, v_s):
    """
    Return the Coulomb term of ``_joint_friction`` for arrays (per-run coefficients or not).

    Branch-free, and equal to the scalar law (test_plant.py): each of its two steps is
    constant outside its own region, at sign(v) * static, so their sum less that constant is
    the law. Its own function because the scalar path, the 1 kHz plant, branches at half the
    cost. core.window_kernel has the same law on both joints stacked, with its slope.
    """
    # np.minimum and np.maximum, not np.clip: its dispatch costs more than the arithmetic on
    # a batch's few hundred runs, and this runs at every RK4 stage of a batch.
    inner = np.minimum(np.maximum((v + v_s) / (2.0 * v_s), 0.0), 1.0)
    outer = np.minimum(np.maximum((np.abs(v) - v_s) / (0.5 * v_s), 0.0), 1.0)
    sign = np.sign(v)
    return (static * (2.0 * inner * inner * (3.0 - 2.0 * inner) - 1.0)
            + sign * (dynamic - static) * outer * outer * (3.0 - 2.0 * outer))


def friction_torques(friction, dq0, dq1):
    """Return the friction torques (arm, pendulum) in N*m; (0, 0) when friction is None."""
    if friction is None:
        return 0.0, 0.0
    b, fs, fd, vs = (friction.viscous_nms_per_rad, friction.coulomb_static_nm,
                     friction.coulomb_dynamic_nm, friction.stiction_velocity_radps)
    return (_joint_friction(dq0, b[0], fs[0], fd[0], vs[0]),
            _joint_friction(dq1, b[1], fs[1], fd[1], vs[1]))


def dynamics(t, x, u, params):
    """
    Return dx/dt for state ``x = (q0, q1, dq0, dq1)`` and torques ``u = (tau0, tau1)``.

    The python-control ``updfcn(t, x, u, params)`` contract; ``t`` is unused (time invariant).
    """
    _, q1, dq0, dq1 = x
    f0, f1 = friction_torques(params.friction, dq0, dq1)
    ddq0, ddq1 = accelerations_sc(params.k, math.sin(q1), math.cos(q1), dq0, dq1,
                                  u[0] + f0, u[1] + f1)
    return (dq0, dq1, ddq0, ddq1)


def energy(p, x):
    """Return the mechanical energy ``T + V`` in J; V = m1 g l1 cos q1 (0 at q1 = 90 deg)."""
    a, b, c, d, e = p.k
    _, q1, dq0, dq1 = x
    s, co = math.sin(q1), math.cos(q1)
    kinetic = 0.5 * ((a + b * s * s) * dq0 * dq0 + 2.0 * c * co * dq0 * dq1 + d * dq1 * dq1)
    return kinetic + e * co


def rk4_step(p, x, tau0, tau1, dt_s, substeps=1):
    """
    Advance ``x`` by ``dt_s`` under constant torques (zero-order hold), RK4 with ``substeps``.

    Plain arithmetic: ``x``, the torques and ``p.k`` may be floats (one run) or (N,) arrays of
    N runs (core.batch.BatchPlants: per-run constants and viscous friction).

    :return: the new state tuple (q0, q1, dq0, dq1).
    """
    k = p.k
    friction = p.friction
    sin, cos = (np.sin, np.cos) if isinstance(x[1], np.ndarray) else (math.sin, math.cos)
    h = dt_s / substeps
    q0, q1, v0, v1 = x
    for _ in range(substeps):
        if friction is None:
            f0 = f1 = 0.0
            t0, t1 = tau0, tau1
        else:
            f0, f1 = friction_torques(friction, v0, v1)
            t0, t1 = tau0 + f0, tau1 + f1
        a0, a1 = accelerations_sc(k, sin(q1), cos(q1), v0, v1, t0, t1)
        q1b, v0b, v1b = q1 + 0.5 * h * v1, v0 + 0.5 * h * a0, v1 + 0.5 * h * a1
        if friction is not None:
            f0, f1 = friction_torques(friction, v0b, v1b)
            t0, t1 = tau0 + f0, tau1 + f1
        b0, b1 = accelerations_sc(k, sin(q1b), cos(q1b), v0b, v1b, t0, t1)
        q1c, v0c, v1c = q1 + 0.5 * h * v1b, v0 + 0.5 * h * b0, v1 + 0.5 * h * b1
        if friction is not None:
            f0, f1 = friction_torques(friction, v0c, v1c)
            t0, t1 = tau0 + f0, tau1 + f1
        c0, c1 = accelerations_sc(k, sin(q1c), cos(q1c), v0c, v1c, t0, t1)
        q1d, v0d, v1d = q1 + h * v1c, v0 + h * c0, v1 + h * c1
        if friction is not None:
            f0, f1 = friction_torques(friction, v0d, v1d)
            t0, t1 = tau0 + f0, tau1 + f1
        d0, d1 = accelerations_sc(k, sin(q1d), cos(q1d), v0d, v1d, t0, t1)
        sixth = h / 6.0
        # Not +=: on arrays that would write into the caller's state.
        q0 = q0 + sixth * (v0 + 2.0 * (v0b + v0c) + v0d)
        q1 = q1 + sixth * (v1 + 2.0 * (v1b + v1c) + v1d)
        v0 = v0 + sixth * (a0 + 2.0 * (b0 + c0) + d0)
        v1 = v1 + sixth * (a1 + 2.0 * (b1 + c1) + d1)
    return (q0, q1, v0, v1)


def affine_form(p, q1, dq0, dq1, printed_g1=False):
    """
    Return (f0, f1, g0, g1) of eq. (4)-(5): ``ddq0 = f0 + g0 u``, ``ddq1 = f1 + g1 u``.

    ``printed_g1=True`` uses the paper's ``g1 = +M21/det M``; the inverse of M gives
    ``g1 = -M21/det M`` (ERRATA 1). Frictionless, no disturbance.
    """
    a, b, c, d, _ = p.k
    s, co = math.sin(q1), math.cos(q1)
    f0, f1 = accelerations_sc(p.k, s, co, dq0, dq1, 0.0, 0.0)
    m11, m21 = a + b * s * s, c * co
    det = m11 * d - m21 * m21
    g1 = m21 / det if printed_g1 else -m21 / det
    return f0, f1, d / det, g1


def linearize_upright(p):
    """
    Return (A, B) of ``dx = A x + B u`` about the upright equilibrium x = 0 (frictionless).

    Derived from eq. (1): ``M(0) ddq = [u, m1 g l1 q1]``.
    """
    a, _, c, d, e = p.k
    m_inv = np.linalg.inv(np.array([[a, c], [c, d]]))
    a_mat = np.zeros((4, 4))
    a_mat[0:2, 2:4] = np.eye(2)
    a_mat[2:4, 1] = m_inv[:, 1] * e
    b_mat = np.zeros((4, 1))
    b_mat[2:4, 0] = m_inv[:, 0]
    return a_mat, b_mat


def surface_zero_dynamics(p, lam, arm_lambda=0.0, arm_rate_weight=1.0):
    """
    Return the characteristic polynomial (highest power first) of a surface's zero dynamics.

    The surface is ``r = rho de0 + de1 + lambda e1 + lambda0 e0`` (the dual ANN's filtered error;
    Moreno's and Sicard's sliding variables are of the same form, scaled). A controller that
    holds r = 0 leaves the linearised plant moving on it with the polynomial
    ``(c - rho d) s^3 + (c lambda - d lambda0) s^2 + e rho s + e lambda0`` (dual_ann module
    docstring; derived again in test_arm_regulation.py). Routh-Hurwitz: stable iff
    ``rho d < c`` and ``0 < lambda0 < rho lambda``; lambda0 = 0 leaves a root at 0 (arm drift).
    """
    _, _, c, d, e = p.k
    rho = arm_rate_weight
    return np.array([c - rho * d, c * lam - d * arm_lambda, e * rho, e * arm_lambda])


# RK4 is stable on the real axis for h * lambda < 2.785 and on the imaginary axis for
# h * lambda < 2.828; a step past 2.5 times the fastest mode's rate is refused.
RK4_STABLE_STEP = 2.5


def fastest_mode_radps(p):
    """
    Return the rate (1/s) of the plant's fastest linear mode: the step size RK4 must resolve.

    The larger of the upright linearisation's eigenvalues (gravity: the fall's rate) and of
    ``M(0)^-1 diag(slope)``, the friction's stiffness, whose slope per joint is the viscous
    coefficient plus the steepest rise of the smooth Coulomb law (1.5 static / v_s).
    """
    a, _, c, d, _ = p.k
    a_mat, _ = linearize_upright(p)
    rate = float(np.abs(np.linalg.eigvals(a_mat)).max())
    if p.friction is not None:
        f = p.friction
        slopes = [f.viscous_nms_per_rad[i] + 1.5 * f.coulomb_static_nm[i]
                  / f.stiction_velocity_radps[i] for i in (0, 1)]
        m_inv = np.linalg.inv(np.array([[a, c], [c, d]]))
        rate = max(rate, float(np.abs(np.linalg.eigvals(m_inv @ np.diag(slopes))).max()))
    return rate


def check_step(p, step_s):
    """Raise ParameterError if RK4 steps of ``step_s`` diverge on the plant ``p``."""
    rate = fastest_mode_radps(p)
    if step_s * rate > RK4_STABLE_STEP:
        raise ParameterError(
            f'an RK4 step of {step_s:.6g} s diverges on this plant (fastest mode {rate:.4g} '
            f'1/s, h * rate = {step_s * rate:.3g} > {RK4_STABLE_STEP}): rate_hz * substeps '
            f'must be at least {rate / RK4_STABLE_STEP:.4g} Hz')


class FurutaPlant:
    """
    A stateful plant: the object a simulator node steps.

    :param params: PlantParams.
    :param dt_s: step length (the control period, zero-order hold).
    :param substeps: RK4 substeps per step.
    :param initial_state: (q0, q1, dq0, dq1).
    """

    def __init__(self, params, dt_s, substeps=1, initial_state=(0.0, 0.0, 0.0, 0.0)):
        if not dt_s > 0.0:
            raise ParameterError('dt_s must be > 0')
        if substeps < 1:
            raise ParameterError('substeps must be >= 1')
        check_step(params, dt_s / substeps)
        self.params = params
        self.dt_s = float(dt_s)
        self.substeps = int(substeps)
        self.initial_state = tuple(float(v) for v in initial_state)
        self.reset()

    def reset(self, initial_state=None):
        """Return to the initial state (or a new one) at time 0."""
        if initial_state is not None:
            self.initial_state = tuple(float(v) for v in initial_state)
        self.state = self.initial_state
        self.time_s = 0.0
        self.steps = 0

    def step(self, tau_arm_nm, tau_pendulum_nm=0.0):
        """Advance one period under constant joint torques; return the new state."""
        self.state = rk4_step(self.params, self.state, tau_arm_nm, tau_pendulum_nm,
                              self.dt_s, self.substeps)
        self.steps += 1
        self.time_s = self.steps * self.dt_s
        return self.state
