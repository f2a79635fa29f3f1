"""Controllers: closed-loop behaviour, ERRATA 4, symmetry of zero weights, robust maths."""

import math
import time

from furuta_ros.core.arith import leak_factor
from furuta_ros.core.controllers import CONTROLLER_TYPES, load_controller, make_controller
from furuta_ros.core.controllers.lqr import solve_care
from furuta_ros.core.controllers.neural import TwoLayerNN
from furuta_ros.core.params import ParameterError
from furuta_ros.core.plant import linearize_upright, plant_reading_file, PlantParams
from furuta_ros.core.simulate import Scenario, simulate
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

pytestmark = pytest.mark.unit

DT = 1e-3


def run(controller_type, plant, duration_s=10.0, **overrides):
    controller = load_controller(controller_type, DT, plant, **overrides)
    return simulate(plant, controller, Scenario(duration_s=duration_s))


@pytest.mark.parametrize('controller_type', CONTROLLER_TYPES)
def test_each_controller_balances_the_default_plant_from_30_deg(controller_type, plant):
    result = run(controller_type, plant)
    assert not result.fell
    # Sicard converges slowly (the paper's own max |e1| on 5-10 s is 4 deg): balanced means
    # bounded after 5 s and upright at the end.
    assert np.max(np.abs(result.q1[result.t > 5.0])) < math.radians(10.0)
    assert abs(result.q1[-1]) < math.radians(0.5)


# What the baselines do under the other readings, with the published gains (docs/model.md,
# Readings).
BASELINE_FACTS = {
    ('point_mass', 'moreno'): True, ('point_mass', 'sicard'): True,
    ('uniform_rods', 'moreno'): True, ('uniform_rods', 'sicard'): True,
}


@pytest.mark.parametrize('reading,controller_type', sorted(BASELINE_FACTS))
def test_baselines_fall_from_30_deg_under_the_other_readings(reading, controller_type):
    plant = PlantParams.load(plant_reading_file(reading))
    assert run(controller_type, plant).fell is BASELINE_FACTS[(reading, controller_type)]


@pytest.mark.parametrize('reading', ['pendulum_length', 'point_mass', 'uniform_rods'])
def test_dual_ann_balances_every_reading(reading):
    plant = PlantParams.load(plant_reading_file(reading))
    result = run('dual_ann', plant)
    assert not result.fell
    assert np.max(np.abs(result.q1[result.t > 5.0])) < math.radians(0.01)


@pytest.mark.parametrize('controller_type', ['dual_ann', 'sign', 'shl'])
def test_printed_sign_falls_and_corrected_sign_balances(controller_type, plant):
    """ERRATA 4: with the correct g1, u = +(34) pushes the pendulum over."""
    printed = run(controller_type, plant, duration_s=2.0, sign_convention='printed')
    assert printed.fell and printed.fall_time_s < 0.5
    # It falls the way it leans, pushed: the first torque has the sign that tips it further.
    assert printed.u[0] < 0.0 < plant.pendulum_com_m
    corrected = run(controller_type, plant, duration_s=2.0)
    assert not corrected.fell and corrected.u[0] > 0.0


def _columns_identical(v):
    return np.allclose(v, v[:, :1], rtol=0, atol=0)


def test_zero_initial_weights_keep_every_hidden_neuron_identical(plant):
    """As printed (W = V = 0), every neuron gets the same update forever: one neuron, H times."""
    for hidden in (3, 7, 11):
        controller = load_controller('dual_ann', DT, plant, hidden_neurons=hidden)
        simulate(plant, controller, Scenario(duration_s=2.0))
        v, w = controller.shl.v, controller.shl.w
        assert np.any(v != 0.0)
        assert _columns_identical(v) and np.all(w == w[0])
    random = load_controller('dual_ann', DT, plant, init='random', init_seed=3)
    simulate(plant, random, Scenario(duration_s=2.0))
    assert not _columns_identical(random.shl.v)


def test_random_initialisation_is_deterministic_under_a_seed(plant):
    a = run('dual_ann', plant, duration_s=1.0, init='random', init_seed=5)
    b = run('dual_ann', plant, duration_s=1.0, init='random', init_seed=5)
    c = run('dual_ann', plant, duration_s=1.0, init='random', init_seed=6)
    assert np.array_equal(a.u, b.u)
    assert not np.array_equal(a.u, c.u)


@pytest.mark.parametrize('controller_type', CONTROLLER_TYPES)
def test_reset_restores_the_initial_state(controller_type, plant):
    controller = load_controller(controller_type, DT, plant)
    fresh = [controller.step(k * DT, 0.0, 0.3, 0.1, -0.2) for k in range(3)]
    for k in range(500):
        controller.step(k * DT, 0.1 * math.sin(k), 0.2, 0.3, -0.1)
    controller.reset()
    again = [controller.step(k * DT, 0.0, 0.3, 0.1, -0.2) for k in range(3)]
    assert again == fresh


@pytest.mark.parametrize('controller_type', CONTROLLER_TYPES)
def test_same_inputs_give_bit_identical_outputs(controller_type, plant):
    a, b = (run(controller_type, plant, duration_s=1.0) for _ in range(2))
    assert np.array_equal(a.u, b.u) and np.array_equal(a.state, b.state)


finite = st.floats(-1e6, 1e6, allow_nan=False)


@pytest.mark.simulation
@settings(max_examples=60, deadline=None)
@given(st.sampled_from(CONTROLLER_TYPES), st.lists(st.tuples(finite, finite, finite, finite),
                                                   min_size=1, max_size=40))
def test_outputs_are_finite_for_any_finite_input(controller_type, samples):
    plant = PlantParams.load()
    controller = load_controller(controller_type, DT, plant, max_torque_nm=math.inf)
    for k, sample in enumerate(samples):
        u = controller.step(k * DT, *sample)
        assert math.isfinite(u)
        assert all(math.isfinite(s) for s in controller.signals)


@pytest.mark.parametrize('controller_type', CONTROLLER_TYPES)
def test_saturation_is_respected(controller_type, plant):
    controller = load_controller(controller_type, DT, plant, max_torque_nm=0.5)
    outputs = [controller.step(k * DT, 0.5, 1.0, 3.0, -4.0) for k in range(50)]
    assert max(abs(u) for u in outputs) == pytest.approx(0.5)


@pytest.mark.simulation
def test_weights_stay_bounded_over_a_long_disturbed_run(plant):
    """e-modification: over 60 s of noise-driven motion |W| stays below its bound 1/k."""
    controller = load_controller('dual_ann', DT, plant)
    rng = np.random.default_rng(0)
    x = np.zeros(4)
    for k in range(60000):
        x = 0.999 * x + rng.normal(0.0, [0.0, 0.01, 0.05, 0.05])
        controller.step(k * DT, *x)
        assert np.all(np.abs(controller.shl.w) <= 1.0 + 1e-12)
    assert np.all(np.isfinite(controller.shl.v))


def test_leak_factor_integrates_the_leak_exactly():
    assert leak_factor(0.0) == 1.0
    assert leak_factor(1e-14) == 1.0
    for a in (1e-6, 1e-4):  # the series, where (1 - exp(-a)) / a loses digits
        assert leak_factor(a) == pytest.approx(1.0 - a / 2.0 + a * a / 6.0, rel=1e-12)
    for a in (0.1, 1.0, 50.0):
        assert leak_factor(a) == pytest.approx((1.0 - math.exp(-a)) / a, rel=1e-12)


def test_adaptation_matches_euler_for_small_steps_and_the_exact_decay_for_large():
    """Law (25) discretised: Euler to first order; exact for the pure leak."""
    net = TwoLayerNN(2, 3, f_w=2.0, f_v=1.0, k=0.5, init='random', seed=1)
    w0, v0, x, r, dt = net.w, net.v, (0.3, -0.2), 0.4, 1e-6
    net.output(x)
    sigma = np.array(net.sigma)
    net.adapt(x, r, dt)
    euler_w = w0 + dt * 2.0 * (sigma * r - 0.5 * abs(r) * w0)
    euler_v = v0 + dt * 1.0 * (np.outer(x, w0 * sigma * (1 - sigma) * r) - 0.5 * abs(r) * v0)
    assert net.w == pytest.approx(euler_w, rel=1e-9)
    assert net.v == pytest.approx(euler_v, rel=1e-9)
    # Zero input: sigma = 1/2 and V's drive vanishes, so V decays as exp(-Fv k |r| t).
    net.reset()
    v_start = net.v
    net.output((0.0, 0.0))
    net.adapt((0.0, 0.0), 3.0, 2.0)
    assert net.v == pytest.approx(v_start * math.exp(-1.0 * 0.5 * 3.0 * 2.0), rel=1e-12)


def test_controller_reads_no_clock(plant, monkeypatch):
    def forbidden(*_):
        raise AssertionError('a controller read the clock')
    controllers = [load_controller(c, DT, plant) for c in CONTROLLER_TYPES]
    for name in ('time', 'monotonic', 'perf_counter', 'time_ns', 'monotonic_ns'):
        monkeypatch.setattr(time, name, forbidden)
    for controller in controllers:
        controller.reset()
        for k in range(10):
            controller.step(k * DT, 0.0, 0.2, 0.0, 0.0)


def test_step_uses_the_stamp_period_and_falls_back_to_the_nominal_one(plant):
    a = load_controller('dual_ann', DT, plant)
    b = load_controller('dual_ann', DT, plant)
    for k in range(20):
        a.step(k * DT, 0.0, 0.2, 0.0, 0.0)
        b.step(123.0 + k * DT, 0.0, 0.2, 0.0, 0.0)  # another epoch, the same periods
    assert a.signals == pytest.approx(b.signals, rel=1e-6)


def test_lqr_solves_the_riccati_equation(plant):
    import scipy.linalg
    a, b = linearize_upright(plant)
    q, r = np.diag([4.0, 400.0, 1.0, 0.25]), np.array([[0.25]])
    p = solve_care(a, b, q, r)
    assert p == pytest.approx(scipy.linalg.solve_continuous_are(a, b, q, r), rel=1e-8)
    controller = load_controller('lqr', DT, plant)
    closed = a - b @ controller.gain[None, :]
    assert np.all(np.linalg.eigvals(closed).real < 0.0)


def test_invalid_controller_parameters_are_rejected(plant):
    with pytest.raises(ParameterError, match='controller_type'):
        make_controller('pid', {}, DT)
    with pytest.raises(ParameterError, match='dual_ann.*lamda'):
        make_controller('dual_ann', {'dual_ann.lamda': 1.0}, DT)
    with pytest.raises(ParameterError, match='hidden_neurons'):
        make_controller('dual_ann', {'dual_ann.hidden_neurons': 0}, DT)
    with pytest.raises(ParameterError, match='lambda'):
        make_controller('dual_ann', {'dual_ann.lambda': float('nan')}, DT)
    with pytest.raises(ParameterError, match='init'):
        make_controller('moreno', {'moreno.init': 'gaussian'}, DT)
    with pytest.raises(ParameterError, match='plant'):
        make_controller('lqr', {}, DT)


@pytest.mark.parametrize('controller_type', CONTROLLER_TYPES)
def test_every_runtime_parameter_is_tunable_and_only_those(controller_type, plant):
    from furuta_ros.core.controllers import PARAMETER_SPECS
    controller = load_controller(controller_type, DT, plant)
    for spec in PARAMETER_SPECS[controller_type]:
        if spec.runtime:
            controller.set_gain(spec.kwarg, 0.5)
        else:
            with pytest.raises(KeyError):
                controller.set_gain(spec.kwarg, 0.5)


def test_a_tuned_gain_changes_the_output(plant):
    controller = load_controller('dual_ann', DT, plant)
    before = controller.step(0.0, 0.0, 0.2, 0.0, 0.0)
    controller.reset()
    controller.set_gain('kv', 2.0)
    assert controller.step(0.0, 0.0, 0.2, 0.0, 0.0) == pytest.approx(2.0 * before)
