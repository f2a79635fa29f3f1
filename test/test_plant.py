"""Physics of the plant: invariants, an independent derivation, and ERRATA 1 and 3."""

import math

from furuta_ros.core.params import ParameterError
from furuta_ros.core.plant import (
    accelerations_sc, affine_form, coriolis_matrix, dynamics, energy, friction_torques,
    FrictionParams, FurutaPlant, gravity_vector, linearize_upright, mass_matrix, PlantParams,
    rk4_step)
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import sympy as sp

from .conftest import Q1_30

pytestmark = pytest.mark.unit

angles = st.floats(-math.pi, math.pi)
rates = st.floats(-20.0, 20.0)
torques = st.floats(-5.0, 5.0)


def test_energy_conserved_unforced_from_30_deg(any_plant):
    x, e0, worst = Q1_30, energy(any_plant, Q1_30), 0.0
    for _ in range(10000):  # 10 s at 1 kHz, one RK4 step per period
        x = rk4_step(any_plant, x, 0.0, 0.0, 1e-3)
        worst = max(worst, abs(energy(any_plant, x) - e0))
    assert worst < 1e-8
    assert abs(x[1]) > 1.0  # it really swung: the test is not of a pendulum at rest


def _work_run(p, step, seed=1, n=3000, dt=1e-3):
    """Apply random piecewise-constant torques; return (energy change, input work)."""
    rng = np.random.default_rng(seed)
    x = (0.1, 0.4, 0.5, -1.0)
    e0, work = energy(p, x), 0.0
    for _ in range(n):
        tau0, tau1 = rng.uniform(-0.5, 0.5, size=2)
        x_new = step(x, tau0, tau1, dt)
        # Torque constant over the step: its work is exactly tau * (angle change).
        work += tau0 * (x_new[0] - x[0]) + tau1 * (x_new[1] - x[1])
        x = x_new
    return energy(p, x) - e0, work


def test_energy_change_equals_input_work(any_plant):
    change, work = _work_run(any_plant, lambda x, a, b, dt: rk4_step(any_plant, x, a, b, dt))
    assert abs(work) > 0.01
    assert change == pytest.approx(work, abs=1e-8)


def _affine_step(p, printed_g1):
    """RK4 on the affine form (4)-(5); the pendulum torque enters through M^-1 like u."""
    def deriv(x, tau0, tau1):
        f0, f1, g0, g1 = affine_form(p, x[1], x[2], x[3], printed_g1=printed_g1)
        m_inv = np.linalg.inv(mass_matrix(p, x[1]))
        return np.array([x[2], x[3], f0 + g0 * tau0 + m_inv[0, 1] * tau1,
                         f1 + g1 * tau0 + m_inv[1, 1] * tau1])

    def step(x, tau0, tau1, dt):
        x = np.asarray(x, dtype=float)
        k1 = deriv(x, tau0, tau1)
        k2 = deriv(x + 0.5 * dt * k1, tau0, tau1)
        k3 = deriv(x + 0.5 * dt * k2, tau0, tau1)
        k4 = deriv(x + dt * k3, tau0, tau1)
        return tuple(x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))
    return step


def test_printed_g1_violates_the_power_balance(plant):
    """ERRATA 1: the affine form with the printed g1 is not a mechanical system."""
    change, work = _work_run(plant, _affine_step(plant, printed_g1=False), n=1000)
    assert change == pytest.approx(work, abs=1e-8)
    change, work = _work_run(plant, _affine_step(plant, printed_g1=True), n=1000)
    assert abs(change - work) > 1e-3


@settings(max_examples=50, deadline=None)
@given(angles, rates, rates)
def test_affine_form_with_correct_g1_is_the_inverse_of_m(q1, dq0, dq1):
    p = PlantParams.load()
    f0, f1, g0, g1 = affine_form(p, q1, dq0, dq1)
    m_inv = np.linalg.inv(mass_matrix(p, q1))
    assert [g0, g1] == pytest.approx(m_inv[:, 0].tolist(), rel=1e-12)
    u = 0.7
    a = accelerations_sc(p.k, math.sin(q1), math.cos(q1), dq0, dq1, u, 0.0)
    assert a == pytest.approx((f0 + g0 * u, f1 + g1 * u), rel=1e-12, abs=1e-12)


def test_g_is_negative_exactly_inside_the_stated_region(any_plant):
    """ERRATA 3: G = g0 + g1 < 0 for |q1| < acos((J1 + m1 l1^2) / (m1 l1 L0))."""
    edge = any_plant.upright_region_rad()
    assert edge is not None
    for q1 in np.linspace(-edge, edge, 41)[1:-1]:
        _, _, g0, g1 = affine_form(any_plant, q1, 0.0, 0.0)
        assert g0 + g1 < 0.0
    for q1 in (edge + 0.05, -edge - 0.05, math.pi):
        _, _, g0, g1 = affine_form(any_plant, q1, 0.0, 0.0)
        assert g0 + g1 > 0.0


def _lagrangian_model():
    """Equations of motion from the kinematics of the arm and the pendulum's centre of mass."""
    t = sp.symbols('t')
    i0, j1, m1, l1, big_l0, g = sp.symbols('I0 J1 m1 l1 L0 g', positive=True)
    q0, q1 = sp.Function('q0')(t), sp.Function('q1')(t)
    com = sp.Matrix([big_l0 * sp.cos(q0) - l1 * sp.sin(q1) * sp.sin(q0),
                     big_l0 * sp.sin(q0) + l1 * sp.sin(q1) * sp.cos(q0),
                     l1 * sp.cos(q1)])
    vel = com.diff(t)
    # The paper's model: the pendulum's own inertia J1 acts about the pivot axis only.
    kinetic = (i0 * q0.diff(t) ** 2 + m1 * vel.dot(vel) + j1 * q1.diff(t) ** 2) / 2
    lagrangian = kinetic - m1 * g * com[2]
    eqs = [sp.diff(lagrangian.diff(q.diff(t)), t) - lagrangian.diff(q) for q in (q0, q1)]
    x = sp.symbols('x0:4')
    a = sp.symbols('a0:2')
    subs = {q0.diff(t, 2): a[0], q1.diff(t, 2): a[1], q0.diff(t): x[2], q1.diff(t): x[3]}
    eqs = [sp.simplify(e.subs(subs).subs({q0: x[0], q1: x[1]})) for e in eqs]
    params = (i0, j1, m1, l1, big_l0, g)
    return sp.lambdify((params, x, a), eqs, 'math')


@pytest.mark.simulation
def test_dynamics_agree_with_an_independent_lagrangian_derivation(any_plant):
    eom = _lagrangian_model()
    p = any_plant
    values = (p.arm_inertia_kgm2, p.pendulum_inertia_kgm2, p.pendulum_mass_kg,
              p.pendulum_com_m, p.arm_length_m, p.gravity_mps2)
    rng = np.random.default_rng(7)
    for _ in range(50):
        x = rng.uniform([-3, -3, -8, -8], [3, 3, 8, 8])
        tau = rng.uniform(-2, 2, size=2)
        acc = dynamics(0.0, x, tau, p)[2:]
        # The Lagrangian residual with our accelerations must equal the applied torques.
        assert eom(values, x, acc) == pytest.approx(tau.tolist(), abs=1e-10)


@settings(max_examples=50, deadline=None)
@given(angles, rates, rates, rates, rates)
def test_mdot_minus_2c_is_skew_symmetric(q1, dq0, dq1, w0, w1):
    """Passivity of eq. (1): w^T (dM/dt - 2 C) w = 0 for every w, i.e. C is Christoffel's."""
    p = PlantParams.load()
    h = 1e-6
    m_dot = (mass_matrix(p, q1 + h * dq1) - mass_matrix(p, q1 - h * dq1)) / (2 * h)
    w = np.array([w0, w1])
    residual = w @ (m_dot - 2 * coriolis_matrix(p, q1, dq0, dq1)) @ w
    assert abs(residual) < 1e-6 * (1 + w @ w) * (1 + abs(dq0) + abs(dq1))


def test_upright_and_hanging_are_equilibria(any_plant):
    for q1 in (0.0, math.pi):
        assert dynamics(0.0, (0.3, q1, 0.0, 0.0), (0.0, 0.0), any_plant)[2:] == pytest.approx(
            (0.0, 0.0), abs=1e-12)
    assert gravity_vector(any_plant, 0.2)[1] < 0.0  # gravity pushes a tilted pendulum further


def test_linearisation_matches_finite_differences(any_plant):
    a_mat, b_mat = linearize_upright(any_plant)
    h = 1e-6
    for i in range(4):
        dx = np.zeros(4)
        dx[i] = h
        column = (np.array(dynamics(0, dx, (0, 0), any_plant))
                  - np.array(dynamics(0, -dx, (0, 0), any_plant))) / (2 * h)
        assert column == pytest.approx(a_mat[:, i], abs=1e-6)
    column = (np.array(dynamics(0, np.zeros(4), (h, 0), any_plant))
              - np.array(dynamics(0, np.zeros(4), (-h, 0), any_plant))) / (2 * h)
    assert column == pytest.approx(b_mat[:, 0], abs=1e-6)


def _friction_plant():
    return PlantParams.load('plant_pendulum_length.yaml', 'friction_adams.yaml')


def test_friction_is_off_by_default_and_loads_from_its_file():
    assert PlantParams.load().friction is None
    friction = _friction_plant().friction
    assert friction.viscous_nms_per_rad == (0.011459, 0.011459)
    assert friction.coulomb_static_nm[1] > friction.coulomb_dynamic_nm[1] > 0.0


@pytest.mark.simulation
def test_friction_work_balances_the_energy_loss():
    """dE/dt = u dq0 + sum(friction torque * rate): integrate both with one RK4 in the test."""
    p = _friction_plant()

    def deriv(z, u):
        x = z[:4]
        f = dynamics(0.0, x, (u, 0.0), p)
        f0, f1 = friction_torques(p.friction, x[2], x[3])
        return np.array([*f, u * x[2] + f0 * x[2] + f1 * x[3]])

    z = np.array([*Q1_30, 0.0])
    e0, dt = energy(p, Q1_30), 2.5e-4
    for k in range(20000):
        u = 0.3 * math.sin(2.0 * k * dt)
        k1 = deriv(z, u)
        k2 = deriv(z + 0.5 * dt * k1, u)
        k3 = deriv(z + 0.5 * dt * k2, u)
        k4 = deriv(z + dt * k3, u)
        z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert energy(p, z[:4]) - e0 == pytest.approx(z[4], abs=1e-7)


def test_friction_only_dissipates():
    p = _friction_plant()
    x, last = Q1_30, energy(p, Q1_30)
    for _ in range(5000):
        x = rk4_step(p, x, 0.0, 0.0, 1e-3)
        now = energy(p, x)
        assert now <= last + 1e-12
        last = now
    assert energy(p, Q1_30) - last > 0.05


def test_stiction_holds_a_slow_joint_below_breakaway():
    """A torque below the static level cannot keep the arm turning: it comes to rest."""
    friction = FrictionParams(coulomb_static_nm=(0.01, 0.0), coulomb_dynamic_nm=(0.006, 0.0),
                              stiction_velocity_radps=(0.1, 0.1))
    p = PlantParams.load().with_friction(friction)
    x = (0.0, math.pi, 0.3, 0.0)  # hanging pendulum, arm turning
    for _ in range(20000):
        x = rk4_step(p, x, 0.002, 0.0, 1e-3)
    assert abs(x[2]) < 0.1  # inside the stiction band, held by stiction


def test_plant_object_steps_and_resets():
    plant = FurutaPlant(PlantParams.load(), 1e-3, initial_state=Q1_30)
    for _ in range(10):
        plant.step(0.1)
    assert plant.time_s == pytest.approx(0.01)
    assert plant.state != Q1_30
    plant.reset()
    assert plant.state == Q1_30 and plant.time_s == 0.0


@pytest.mark.parametrize('field', ['arm_length_m', 'pendulum_mass_kg', 'pendulum_com_m'])
def test_invalid_plant_parameters_are_rejected(field):
    values = {'plant.arm_mass_kg': 1.0, 'plant.arm_length_m': 0.5,
              'plant.arm_inertia_kgm2': 0.1, 'plant.pendulum_mass_kg': 0.2,
              'plant.pendulum_com_m': 0.1, 'plant.pendulum_inertia_kgm2': 0.0}
    PlantParams.from_parameters(values)
    for bad in (0.0, -1.0, float('nan'), 'x'):
        with pytest.raises(ParameterError, match=field):
            PlantParams.from_parameters({**values, 'plant.' + field: bad})
    del values['plant.' + field]
    with pytest.raises(ParameterError, match='missing'):
        PlantParams.from_parameters(values)
