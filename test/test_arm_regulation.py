"""
The arm-regulating filtered error: derivation of its zero dynamics, and the closed loop.

r = rho de0 + de1 + lambda e1 + lambda0 e0 (e = set-point - measurement, set-points 0; rho = 1
and lambda0 = 0 are the paper's form). A controller that holds r = 0 leaves the zero dynamics
of the output r; derived by hand (dual_ann module docstring) as
(c - rho d) s^3 + (c lambda - d lambda0) s^2 + e rho s + e lambda0.
"""

import math

from furuta_ros.core.controllers import load_controller
from furuta_ros.core.metrics import tracking_metrics
from furuta_ros.core.plant import linearize_upright, PlantParams, surface_zero_dynamics
from furuta_ros.core.simulate import ArmReference, Scenario, simulate
import numpy as np
import pytest
import sympy as sp

pytestmark = pytest.mark.unit

PLANT = PlantParams.load()
LAMBDA = 10.0  # the paper's lambda
PLANTS = ['plant_pendulum_length.yaml', 'plant_qube_servo2.yaml']


def derived_polynomial(lam, lam0, plant=PLANT, rho=1.0):
    """Coefficients (highest first) of the zero dynamics' characteristic polynomial."""
    _, _, c, d, e = plant.k
    return np.array([c - rho * d, c * lam - d * lam0, e * rho, e * lam0])


def test_the_zero_dynamics_follow_from_the_linearised_equations():
    """Sympy: eliminate the arm on r = 0 from the linearised eq. (1); get the polynomial."""
    t = sp.symbols('t')
    c, d, e, lam, lam0, rho, s = sp.symbols('c d e lambda lambda0 rho s', positive=True)
    q0, q1 = sp.Function('q0')(t), sp.Function('q1')(t)
    # r = 0 with e0 = -q0, e1 = -q1: rho dq0 = -lambda0 q0 - dq1 - lambda q1.
    dq0 = (-lam0 * q0 - q1.diff(t) - lam * q1) / rho
    ddq0 = dq0.diff(t).subs(q0.diff(t), dq0)
    # The pendulum's row of eq. (1), linearised upright: c ddq0 + d ddq1 = e q1.
    x0, x1, w = sp.symbols('x0 x1 w')
    ddq1 = sp.symbols('ddq1')
    row = (c * ddq0 + d * ddq1 - e * q1).subs(q1.diff(t, 2), ddq1)
    row = row.subs(q1.diff(t), w).subs({q0: x0, q1: x1})
    w_dot = sp.solve(row, ddq1)[0]
    x0_dot = dq0.subs(q1.diff(t), w).subs({q0: x0, q1: x1})
    jacobian = sp.Matrix([x0_dot, w, w_dot]).jacobian([x0, x1, w])
    polynomial = sp.expand((s * sp.eye(3) - jacobian).det() * (c - rho * d))
    expected = (c - rho * d) * s ** 3 + (c * lam - d * lam0) * s ** 2 + e * rho * s + e * lam0
    assert sp.simplify(polynomial - expected) == 0


@pytest.mark.parametrize('plant_file', PLANTS)
@pytest.mark.parametrize('rho, lam0', [(1.0, 0.0), (1.0, 2.0), (0.3, 0.0), (0.3, 2.5)])
def test_the_core_polynomial_is_the_derived_one(plant_file, rho, lam0):
    plant = PlantParams.load(plant_file)
    assert surface_zero_dynamics(plant, LAMBDA, lam0, rho) == pytest.approx(
        derived_polynomial(LAMBDA, lam0, plant, rho), rel=1e-12)


@pytest.mark.parametrize('plant_file', PLANTS)
@pytest.mark.parametrize('rho, lam0', [(1.0, 0.5), (1.0, 2.0), (1.0, 8.0), (1.0, 12.0),
                                       (0.3, 1.0), (0.3, 4.0)])
def test_the_derived_zeros_are_the_plants_transmission_zeros(plant_file, rho, lam0):
    """The zeros of r(s)/u(s) of the linearised plant are the derived polynomial's roots."""
    plant = PlantParams.load(plant_file)
    a, b = linearize_upright(plant)
    # r = -lambda0 q0 - lambda q1 - rho dq0 - dq1 (set-points 0).
    c_row = np.array([[-lam0, -LAMBDA, -rho, -1.0]])
    # SISO: numerator of C (sI - A)^-1 B = det(sI - A + B C) - det(sI - A).
    numerator = np.poly(a - b @ c_row) - np.poly(a)
    numerator = np.trim_zeros(numerator, 'f')
    zeros = np.sort_complex(np.roots(numerator))
    derived = np.sort_complex(np.roots(derived_polynomial(LAMBDA, lam0, plant, rho)))
    assert zeros == pytest.approx(derived, rel=1e-6, abs=1e-9)


def test_routh_hurwitz_stable_exactly_below_lambda():
    """For this plant c > d; then 0 < lambda0 < lambda is the stability condition."""
    _, _, c, d, _ = PLANT.k
    assert c > d
    for lam0 in (0.1, 1.0, 5.0, 9.9):
        assert np.all(np.roots(derived_polynomial(LAMBDA, lam0)).real < 0.0), lam0
    for lam0 in (10.1, 15.0, 30.0):
        assert np.any(np.roots(derived_polynomial(LAMBDA, lam0)).real > 0.0), lam0
    # lambda0 = 0, the paper's form: a root at zero, the arm drifts.
    assert np.min(np.abs(np.roots(derived_polynomial(LAMBDA, 0.0)))) == pytest.approx(0.0)


def run(arm_lambda, seconds=15.0):
    controller = load_controller('dual_ann', 1e-3, plant=PLANT, arm_lambda=arm_lambda)
    return simulate(PLANT, controller, Scenario(
        duration_s=seconds, initial_state=(0.5, math.radians(30.0), 0.0, 0.0)))


@pytest.mark.simulation
def test_the_arm_returns_to_its_set_point_with_arm_regulation_only():
    paper, regulated = run(0.0), run(2.0)
    assert not paper.fell and not regulated.fell
    assert abs(paper.state[-1, 0]) > 0.5  # the paper's form leaves the arm where it went
    assert abs(regulated.state[-1, 0]) < 0.01  # lambda0 = 2 brings it back to 0
    assert abs(regulated.state[-1, 1]) < math.radians(0.5)  # while the pendulum balances


def test_lambda0_above_lambda_loses_the_pendulum():
    assert run(15.0, 5.0).fell


def test_the_arm_set_point_can_change_while_running():
    controller = load_controller('dual_ann', 1e-3, plant=PLANT, arm_lambda=2.0)
    controller.set_gain('arm_setpoint', 1.0)
    result = simulate(PLANT, controller, Scenario(duration_s=15.0))
    assert result.state[-1, 0] == pytest.approx(1.0, abs=0.01)


def test_the_default_is_the_papers_form():
    assert load_controller('dual_ann', 1e-3).arm_lambda == 0.0


def test_the_arm_reference_gives_its_value_and_rate():
    step = ArmReference('step', 1.0, start_s=3.0)
    assert step.at(2.9) == (0.0, 0.0) and step.at(3.0) == (1.0, 0.0)
    sine = ArmReference('sine', 0.5, 0.25, start_s=1.0)
    assert sine.at(2.0) == pytest.approx((0.5, 0.0), abs=1e-12)  # a quarter period in
    assert sine.at(1.0) == pytest.approx((0.0, 0.5 * 2.0 * math.pi * 0.25))
    with pytest.raises(ValueError):
        ArmReference('square')


def track(arm_lambda, reference):
    controller = load_controller('dual_ann', 1e-3, plant=PLANT, arm_lambda=arm_lambda)
    result = simulate(PLANT, controller, Scenario(duration_s=15.0, arm_reference=reference))
    assert not result.fell
    pendulum_deg = math.degrees(np.max(np.abs(result.q1[result.t >= 5.0])))
    return tracking_metrics(result.t, result.q0, result.q0_d, 5.0), pendulum_deg


def test_a_set_point_step_of_the_arm_is_followed():
    figures, pendulum_deg = track(1.0, ArmReference('step', 1.0, start_s=3.0))
    assert figures['rms_e0_deg'] < 2.0 and pendulum_deg < 2.0


def test_a_slow_sine_of_the_arm_is_tracked_while_the_pendulum_balances():
    # 0.5 rad (28.6 deg) at 0.2 Hz: followed with a lag, the pendulum within a few degrees.
    figures, pendulum_deg = track(3.0, ArmReference('sine', 0.5, 0.2, start_s=2.0))
    assert figures['rms_e0_deg'] < 10.0 and pendulum_deg < 5.0


def test_the_papers_form_cannot_follow_a_reference():
    with pytest.raises(ValueError, match='arm_lambda'):
        load_controller('dual_ann', 1e-3).set_arm_reference(1.0)
    with pytest.raises(NotImplementedError):
        load_controller('lqr', 1e-3, plant=PLANT).set_arm_reference(1.0)
