"""Batched runs equal the single-run simulator's, run for run."""

from dataclasses import replace
import math

from furuta_ros.core.batch import BatchConditions, BatchPlants, draw_plants, simulate_batch
from furuta_ros.core.controllers import load_controller
from furuta_ros.core.controllers.lqr import LQR
from furuta_ros.core.plant import FrictionParams, PlantParams, rk4_step
from furuta_ros.core.simulate import Scenario, simulate
import numpy as np
import pytest

pytestmark = pytest.mark.unit

NOMINAL = PlantParams.load()


def drawn_plants(count, seed=0):
    return draw_plants(NOMINAL, count, seed)


def assert_runs_equal(batch, plants, controller, x0, duration_s, scenario=None):
    """Each batched run equals ``simulate`` of its plant, in state and torque, to 1e-9."""
    for i, plant in enumerate(plants):
        own = scenario(i) if scenario else Scenario(
            duration_s=duration_s, initial_state=tuple(x0[i]), fall_limit_rad=math.inf)
        noise = batch['noise'][:, i, :] if scenario else None
        run = simulate(plant, controller, own, measurement_noise=noise)
        assert np.max(np.abs(batch['states'][:, i, :] - run.state)) < 1e-9, i
        assert np.max(np.abs(batch['u'][:, i] - run.u)) < 1e-9, i
        assert batch['peak_u'][i] == pytest.approx(np.max(np.abs(run.u)))


def test_one_batched_step_is_the_single_step_for_each_plant():
    plants = drawn_plants(16)
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 1.0, (16, 4))
    tau0, tau1 = rng.normal(0.0, 1.0, 16), rng.normal(0.0, 0.1, 16)
    batched = np.stack(rk4_step(BatchPlants.of(plants), tuple(x.T), tau0, tau1, 1e-3), axis=1)
    for i, plant in enumerate(plants):
        single = rk4_step(plant, tuple(x[i]), tau0[i], tau1[i], 1e-3)
        assert batched[i] == pytest.approx(single, rel=1e-12, abs=1e-15)


@pytest.mark.simulation
def test_batched_lqr_runs_equal_the_single_run_simulator():
    plants = drawn_plants(8, seed=2)
    rng = np.random.default_rng(3)
    x0 = np.column_stack((np.zeros(8), np.radians(rng.uniform(-30.0, 30.0, 8)),
                          np.zeros(8), np.zeros(8)))
    controller = LQR(1e-3, NOMINAL, max_torque_nm=4.0)
    batch = simulate_batch(BatchPlants.of(plants), controller, x0, 2000, 1e-3,
                           max_torque_nm=4.0, record=True)
    assert_runs_equal(batch, plants, controller, x0, 2.0)


def test_coulomb_friction_per_run_is_each_plants_own_step():
    """Per-run Coulomb levels and stiction speeds (the output-error fit's batches)."""
    rng = np.random.default_rng(4)
    plants = [replace(NOMINAL, friction=FrictionParams(
        tuple(rng.uniform(0.0, 0.02, 2)), tuple(static), tuple(dynamic),
        tuple(rng.uniform(0.02, 0.2, 2))))
        for static, dynamic in zip(rng.uniform(0.0, 0.01, (12, 2)),
                                   rng.uniform(0.0, 0.01, (12, 2)))]
    plants.append(NOMINAL)  # frictionless beside them
    # Velocities inside, at the edge of and beyond each joint's stiction region.
    x = np.column_stack((rng.normal(0.0, 1.0, 13), rng.normal(0.0, 1.0, 13),
                         rng.choice([0.0, 0.01, -0.05, 0.15, -2.0], 13),
                         rng.choice([0.0, -0.01, 0.08, -0.3, 1.5], 13)))
    tau0 = rng.normal(0.0, 1.0, 13)
    batched = np.stack(rk4_step(BatchPlants.of(plants), tuple(x.T), tau0, 0.0, 1e-3), axis=1)
    for i, plant in enumerate(plants):
        single = rk4_step(plant, tuple(x[i]), tau0[i], 0.0, 1e-3)
        assert batched[i] == pytest.approx(single, rel=1e-12, abs=1e-15), i


def test_the_array_friction_law_is_the_scalar_one():
    from furuta_ros.core.plant import friction_torques
    friction = PlantParams.load('plant_pendulum_length.yaml', 'friction_adams.yaml').friction
    v = np.linspace(-0.4, 0.4, 20001)  # across both regions of both joints
    arm, pendulum = friction_torques(friction, v, -0.5 * v)
    single = np.array([friction_torques(friction, float(s), float(-0.5 * s)) for s in v])
    assert np.max(np.abs(arm - single[:, 0])) < 1e-17
    assert np.max(np.abs(pendulum - single[:, 1])) < 1e-17


@pytest.mark.simulation
@pytest.mark.parametrize('init', ['zero', 'random'])
def test_batched_dual_ann_runs_equal_the_single_run_simulator(init):
    plants = drawn_plants(6, seed=4)
    rng = np.random.default_rng(5)
    x0 = np.column_stack((np.zeros(6), np.radians(rng.uniform(-30.0, 30.0, 6)),
                          np.zeros(6), np.zeros(6)))
    single = load_controller('dual_ann', 1e-3, max_torque_nm=4.0, init=init)
    batch = simulate_batch(BatchPlants.of(plants), single, x0, 2000, 1e-3,
                           max_torque_nm=4.0, record=True)
    assert_runs_equal(batch, plants, single, x0, 2.0)


@pytest.mark.simulation
@pytest.mark.parametrize('name, overrides', [
    ('sign', {}), ('shl', {'init': 'random'}), ('moreno', {}), ('moreno', {'init': 'random'}),
    ('sicard', {'init': 'random'}),
    # The QUBE-Servo 2's additions: the arm-rate weight and the torque scale.
    ('dual_ann', {'arm_rate_weight': 0.5, 'torque_scale': 0.8}),
    ('moreno', {'arm_rate_weight': 0.5, 'torque_scale': 1.5}), ('sicard', {'torque_scale': 2.0}),
    ('lqr', {'torque_scale': 0.9})])
def test_every_batched_controller_runs_as_the_single_one(name, overrides):
    plants = drawn_plants(4, seed=6)
    rng = np.random.default_rng(7)
    x0 = np.column_stack((np.zeros(4), np.radians(rng.uniform(-30.0, 30.0, 4)),
                          np.zeros(4), np.zeros(4)))
    single = load_controller(name, 1e-3, plant=NOMINAL, max_torque_nm=4.0, **overrides)
    batch = simulate_batch(BatchPlants.of(plants), single, x0, 2000, 1e-3,
                           max_torque_nm=4.0, record=True)
    assert_runs_equal(batch, plants, single, x0, 2.0)


def test_a_controller_that_takes_one_run_at_a_time_is_refused():
    from furuta_ros.core.controllers.swingup import EnergySwingUp
    with pytest.raises(TypeError, match='EnergySwingUp'):
        simulate_batch(BatchPlants.of(drawn_plants(2)), EnergySwingUp(1e-3, NOMINAL),
                       np.zeros((2, 4)), 10, 1e-3)


@pytest.mark.simulation
def test_delay_noise_and_pulses_are_the_single_runs_too():
    """Per-run delays of 0-3 periods, sensor noise, a pulse of its own: run for run equal."""
    from furuta_ros.core.simulate import Pulse
    plants = drawn_plants(4, seed=6)
    x0 = np.tile([0.0, math.radians(30.0), 0.0, 0.0], (4, 1))
    std = (1e-3, 1e-3, 1e-2, 1e-2)
    conditions = BatchConditions(delays=np.array([0, 1, 2, 3]), noise_std=std, noise_seed=7,
                                 pulse_start_s=np.array([0.5, 0.7, 1.0, 1.2]),
                                 pulse_torque_nm=np.array([0.5, -0.3, 0.0, 0.4]))
    single = load_controller('dual_ann', 1e-3, max_torque_nm=4.0)
    batch = simulate_batch(BatchPlants.of(plants), single, x0, 2000, 1e-3, 4.0,
                           record=True, conditions=conditions)

    def scenario(i):
        pulses = (Pulse(conditions.pulse_start_s[i], 0.1, conditions.pulse_torque_nm[i]),)
        return Scenario(duration_s=2.0, fall_limit_rad=math.inf, disturbances=pulses,
                        measurement_delay_steps=int(conditions.delays[i]),
                        sensor_noise_std=std)
    assert_runs_equal(batch, plants, single, x0, 2.0, scenario)
    assert np.any(batch['noise'])  # the noise was there


def test_a_run_whose_torque_is_not_finite_gets_zero_and_the_others_go_on():
    controller = load_controller('dual_ann', 1e-3, max_torque_nm=4.0)
    controller.reset(runs=3)
    q1 = np.array([0.1, np.nan, -0.1])
    torque = controller.step(0.0, np.zeros(3), q1, np.zeros(3), np.zeros(3))
    assert torque[1] == 0.0 and np.all(np.isfinite(torque))
    assert torque[0] == pytest.approx(-torque[2]) and torque[0] != 0.0
    assert controller.recoveries == 1


def test_one_run_is_the_scalar_path_and_n_runs_the_array_path():
    controller = load_controller('moreno', 1e-3)
    controller.reset()
    assert isinstance(controller.step(0.0, 0.0, 0.1, 0.0, 0.0), float)
    controller.reset(runs=2)
    assert controller.step(0.0, np.zeros(2), np.full(2, 0.1), np.zeros(2), np.zeros(2)).shape \
        == (2,)


def test_a_scenario_draws_its_noise_from_its_seed():
    def noise(seed):
        scenario = Scenario(duration_s=0.01, sensor_noise_std=(0.0, 0.01, 0.0, 0.0),
                            noise_seed=seed)
        measurement = scenario.measurement()
        return [measurement.seen(k, (0.0, 0.0, 0.0, 0.0))[1] for k in range(scenario.steps)]
    assert noise(3) == noise(3) and noise(3) != noise(4)
    assert Scenario().measurement() is None


def test_one_runs_noise_is_the_first_of_one_draw_per_run():
    """Drawn period by period, one run's noise is the stream of (steps + 1, 4) drawn at once."""
    from furuta_ros.core.simulate import Measurement
    std = np.array([1e-3, 2e-3, 3e-3, 4e-3])
    measurement = Measurement((0.0, 0.0, 0.0, 0.0), 0, std, seed=5)
    drawn = [measurement.seen(k, (0.0, 0.0, 0.0, 0.0)) for k in range(50)]
    assert np.array_equal(drawn, np.random.default_rng(5).normal(0.0, 1.0, (50, 4)) * std)


def test_a_delay_shows_the_initial_state_until_a_state_that_old_exists():
    from furuta_ros.core.simulate import Measurement
    one = Measurement((9.0, 9.0, 9.0, 9.0), 2)
    assert [one.seen(k, (k, 0.0, 0.0, 0.0))[0] for k in range(5)] == [9.0, 9.0, 0.0, 1.0, 2.0]
    runs = Measurement(np.full((4, 3), 9.0), np.array([0, 1, 3]))
    seen = [runs.seen(k, np.full((4, 3), float(k)))[0] for k in range(5)]
    assert np.array_equal(np.array(seen).T, [[0, 1, 2, 3, 4], [9, 0, 1, 2, 3], [9, 9, 9, 0, 1]])
    with pytest.raises(ValueError, match='>= 0'):
        Measurement((0.0, 0.0, 0.0, 0.0), -1)


@pytest.mark.simulation
def test_the_batched_metrics_are_the_single_runs():
    from furuta_ros.core.metrics import paper_metrics
    plants = drawn_plants(3, seed=8)
    x0 = np.tile([0.0, math.radians(30.0), 0.0, 0.0], (3, 1))
    controller = LQR(1e-3, NOMINAL, max_torque_nm=4.0)
    batch = simulate_batch(BatchPlants.of(plants), controller, x0, 5000, 1e-3, 4.0)
    for i, plant in enumerate(plants):
        run = simulate(plant, controller, Scenario(duration_s=5.0))
        metrics = paper_metrics(run.t, run.q0, run.q1, run.u)
        assert math.degrees(batch['rms_e1'][i]) == pytest.approx(metrics['rms_e1_deg'])
        assert batch['settling_s'][i] == pytest.approx(metrics['settling_time_s'])
