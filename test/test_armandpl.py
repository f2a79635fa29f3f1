"""The Armandpl/furuta robot's model: its URDF reduced to eq. (1), directions, motor winding."""

import math

from furuta_ros.analysis import armandpl
from furuta_ros.core.motor import MotorParams, Winding
from furuta_ros.core.plant import accelerations_sc, gravity_vector, mass_matrix, PlantParams
import numpy as np
import pytest

pytestmark = pytest.mark.unit

PLANT_FILE = 'plant_armandpl.yaml'


@pytest.fixture(scope='module')
def plant():
    return PlantParams.load(PLANT_FILE)


def test_the_parameter_file_holds_the_equivalent_parameters_of_the_urdf(plant):
    derived = armandpl.equivalent_parameters()
    for name, value in derived.items():
        assert getattr(plant, name) == pytest.approx(value, rel=5e-5), name
    assert plant.k == pytest.approx(armandpl.lumped_constants(), rel=1e-4)


def test_eq1_with_those_parameters_is_the_urdf_mass_matrix_at_every_angle(plant):
    # Device angle alpha from hanging is pi - q1: dq1 = -dalpha flips M12.
    flip = np.diag([1.0, -1.0])
    for q1 in np.linspace(-math.pi, math.pi, 73):
        for theta in (0.0, 1.3):
            urdf = flip @ armandpl.full_mass_matrix(math.pi - q1, theta) @ flip
            ours = mass_matrix(plant, q1)
            assert np.abs(urdf - ours).max() < 3e-5 * np.abs(ours).max(), q1


def test_the_gravity_torque_is_the_urdf_pendulums_weight(plant):
    m, g = armandpl.PENDULUM_MASS_KG, armandpl.GRAVITY_MPS2
    for q1 in np.linspace(-3.0, 3.0, 25):
        # G_m1 = dV/dq1 with V = m g h; h by central differences of the URDF geometry.
        step = 1e-6
        dv = m * g * (armandpl.pendulum_com_height_m(math.pi - q1 - step)
                      - armandpl.pendulum_com_height_m(math.pi - q1 + step)) / (2 * step)
        assert gravity_vector(plant, q1)[1] == pytest.approx(dv, abs=1e-3 * plant.k[4])


def test_upright_is_unstable_and_hanging_stable_with_our_signs(plant):
    a, b, c, d, e = plant.k
    # Near upright a positive arm torque drives the pendulum to negative q1 (M12 > 0), and the
    # device's alpha = pi - q1 rises: upstream's convention, the URDF's geometry.
    _, ddq1 = accelerations_sc(plant.k, 0.0, 1.0, 0.0, 0.0, 1e-3, 0.0)
    assert ddq1 < 0.0
    _, ddq1 = accelerations_sc(plant.k, math.sin(0.01), math.cos(0.01), 0.0, 0.0, 0.0, 0.0)
    assert ddq1 > 0.0  # falls away from upright
    _, ddq1 = accelerations_sc(plant.k, math.sin(math.pi - 0.01), math.cos(math.pi - 0.01),
                               0.0, 0.0, 0.0, 0.0)
    assert ddq1 > 0.0  # back towards hanging (q1 = pi)
    # The URDF's pendulum is light: about 100 times the paper's plant's a.
    assert a == pytest.approx(1.943e-4, rel=1e-3) and e == pytest.approx(0.02569, rel=1e-3)


def test_the_winding_reaches_the_steady_torque_with_its_time_constant():
    motor = MotorParams.load('motor_armandpl.yaml')
    assert motor.inductance_h == 0.24
    assert motor.electrical_time_constant_s == pytest.approx(0.03)
    winding = Winding(motor)
    torques = [winding.step(0.5, 0.0, 0.0005) for _ in range(int(0.03 / 0.0005))]
    steady = motor.torque_at(0.5, 0.0)
    # After one time constant: 1 - 1/e of the steady torque (the mean over the last step).
    assert torques[-1] == pytest.approx(steady * (1.0 - math.exp(-1.0)), rel=1e-2)
    assert winding.current_a * motor.gear_ratio * motor.torque_constant_nm_per_a == (
        pytest.approx(steady * (1.0 - math.exp(-1.0)), rel=1e-9))
    # Without inductance, the steady state at once.
    static = Winding(MotorParams())
    assert static.step(0.5, 2.0, 0.0005) == MotorParams().torque_at(0.5, 2.0)


def test_the_winding_step_is_exact_for_any_step_size():
    motor = MotorParams.load('motor_armandpl.yaml')
    fine, coarse = Winding(motor), Winding(motor)
    impulse_fine = sum(fine.step(0.8, 1.0, 1e-5) * 1e-5 for _ in range(1000))
    impulse_coarse = coarse.step(0.8, 1.0, 1e-2) * 1e-2
    assert impulse_coarse == pytest.approx(impulse_fine, rel=1e-9)
    assert coarse.current_a == pytest.approx(fine.current_a, rel=1e-9)
