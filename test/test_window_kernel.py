"""The fit's stacked-joint RK4 (core.window_kernel) against core.plant's law and step."""

from furuta_ros.core.batch import BatchPlants
from furuta_ros.core.plant import friction_torques, FrictionParams, PlantParams, rk4_step
from furuta_ros.core.window_kernel import Kernel
import numpy as np
import pytest

pytestmark = pytest.mark.unit

STICTION = (0.01, 0.02)


def drawn(runs, seed=0):
    """Return (theta (13, runs) of the fit's coordinates, the same plants as BatchPlants)."""
    rng = np.random.default_rng(seed)

    def uniform(low, high):
        return rng.uniform(low, high, runs)
    theta = np.array([uniform(4e-3, 6e-3), uniform(1.5e-3, 2.5e-3), uniform(0.8e-3, 1.2e-3),
                      uniform(4e-3, 4.5e-3), uniform(0.04, 0.06), uniform(1e-4, 4e-4),
                      uniform(2e-3, 3e-3), uniform(0.0, 2e-5), uniform(0.0, 1e-4),
                      uniform(2e-3, 4e-3), uniform(0.0, 2e-4), uniform(0.05, 0.15),
                      uniform(0.1, 0.3)])
    plants = BatchPlants(tuple(theta[:5]), FrictionParams(
        viscous_nms_per_rad=(theta[5], theta[7]), coulomb_static_nm=(theta[9], theta[10]),
        coulomb_dynamic_nm=(theta[6], theta[8]),
        stiction_velocity_radps=tuple(v * np.ones(runs) for v in STICTION)))
    return theta, plants


def test_the_kernels_friction_is_the_plants_law_and_its_slope_the_derivative():
    """Both joints at once, per-run levels: core.plant.friction_torques, and d/d(rate) of it."""
    friction = PlantParams.load('plant_pendulum_length.yaml', 'friction_adams.yaml').friction
    v = np.linspace(-0.4, 0.4, 20001)  # across both regions of both joints
    ones = np.ones_like(v)
    theta = np.zeros((11, len(v)))
    (theta[5], theta[7]), (theta[6], theta[8]) = (
        friction.viscous_nms_per_rad, friction.coulomb_dynamic_nm)
    theta[9], theta[10] = friction.coulomb_static_nm
    kernel = Kernel(theta * ones, friction.stiction_velocity_radps)
    rates = np.stack((v, -0.5 * v))
    coulomb, slope = kernel.coulomb(rates, slopes=True)
    torques = -kernel.viscous * rates - coulomb
    law = friction_torques(friction, v, -0.5 * v)
    h = 1e-7
    for joint in (0, 1):
        assert np.max(np.abs(torques[joint] - law[joint])) < 1e-17
        above = np.array(friction_torques(friction, v + h, -0.5 * v + h))[joint]
        below = np.array(friction_torques(friction, v - h, -0.5 * v - h))[joint]
        numeric = (above - below) / (2.0 * h)
        total = -kernel.viscous[joint] - slope[joint]
        assert total == pytest.approx(numeric, rel=1e-4, abs=1e-6 * np.max(np.abs(total)))


def test_the_kernels_plant_step_is_the_plants_rk4_step():
    """Per-run plants with Coulomb friction, rates on both sides of the stiction band."""
    runs = 400
    theta, plants = drawn(runs)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(4, runs)) * np.array([[0.5], [2.0], [0.5], [0.5]])
    x[2:, :100] = rng.uniform(-0.02, 0.02, (2, 100))  # inside the band
    tau0, tau1 = rng.normal(0.0, 0.01, runs), rng.normal(0.0, 1e-3, runs)
    expected = np.array(rk4_step(plants, tuple(x), tau0, tau1, 1e-3))
    q, v, (s, co) = Kernel(theta, STICTION).plant_step(x[:2], x[2:], tau0, tau1, 1e-3)
    assert np.vstack((q, v)) == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert s == pytest.approx(np.sin(q[1]), abs=1e-15)  # carried to the next step
    assert co == pytest.approx(np.cos(q[1]), abs=1e-15)


def test_without_friction_or_volts_the_motor_step_is_the_plant_step():
    """No volts: the motor coasts (no torque, no back-EMF), friction's implicit part is nil."""
    runs = 50
    theta, _ = drawn(runs, seed=2)
    theta[5:11] = 0.0
    rng = np.random.default_rng(3)
    x = rng.normal(size=(4, runs))
    tau1 = rng.normal(0.0, 1e-3, runs)
    kernel = Kernel(theta, STICTION)
    q, v, _ = kernel.plant_step(x[:2], x[2:], np.zeros(runs), tau1, 1e-3)
    q_m, v_m, _, _ = kernel.motor_step(x[:2], x[2:], 0.0, np.zeros(runs), tau1, 1e-3,
                                       theta[11], theta[12], 0.0)
    assert np.vstack((q_m, v_m)) == pytest.approx(np.vstack((q, v)), rel=1e-13, abs=1e-15)


def test_simulated_windows_follow_the_plants_rk4_over_hundreds_of_steps():
    """Sin and cos carried from step to step (refine.TRIG_EVERY): the plant's own RK4 still."""
    from furuta_ros.core.refine import simulate_windows, TRIG_EVERY
    runs, steps = 60, 10 * TRIG_EVERY + 7
    theta, plants = drawn(runs, seed=4)
    rng = np.random.default_rng(5)
    x = rng.normal(size=(4, runs)) * np.array([[0.5], [2.0], [2.0], [5.0]])
    tau0 = rng.normal(0.0, 0.02, (steps, runs))
    angles = simulate_windows(theta[:11], x, tau0, np.zeros((steps, runs)), 1e-3, STICTION)
    state = tuple(x)
    for k in range(steps):
        state = rk4_step(plants, state, tau0[k], 0.0, 1e-3)
    assert angles[-1] == pytest.approx(np.array(state[:2]), abs=1e-10)
