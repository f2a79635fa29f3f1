"""Identification of eq. (1): the linear start recovers a simulated plant's base parameters."""

import math

from furuta_ros.core import identify
from furuta_ros.core.plant import PlantParams, rk4_step
import numpy as np
import pytest

pytestmark = pytest.mark.unit

FREQUENCIES_HZ = (0.3, 0.7, 1.1, 1.7, 2.3, 3.1, 4.3)


def excite(plant, amplitude_nm, seconds=20.0, seed=0, start=(0.0, math.pi - 0.3)):
    """Drive the arm by a multisine from near hanging; return t, q (N, 2) and the effort."""
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, len(FREQUENCIES_HZ))
    h, n = 1e-3, int(round(seconds * 1e3))
    t = np.arange(n + 1) * h
    torque = amplitude_nm * 2.0 / len(FREQUENCIES_HZ) * np.sum(
        np.sin(2.0 * math.pi * np.outer(t, FREQUENCIES_HZ) + phases), axis=1)
    x = (start[0], start[1], 0.0, 0.0)
    q, effort = np.empty((n + 1, 2)), np.zeros(n + 1)
    for k in range(n + 1):
        q[k] = x[0], x[1]
        if k < n:
            x = rk4_step(plant, x, float(torque[k]), 0.0, h)
            effort[k + 1] = torque[k]  # /joint_states' effort: the period that ended there
    return t, q, effort


def truth(plant):
    f = plant.friction
    return np.array(list(plant.k) + [f.viscous_nms_per_rad[0], f.coulomb_dynamic_nm[0],
                                     f.viscous_nms_per_rad[1], f.coulomb_dynamic_nm[1]])


@pytest.mark.parametrize('files, amplitude_nm', [
    (('plant_pendulum_length.yaml', 'friction_adams.yaml'), 2.0),
    (('plant_uniform_rods.yaml', 'friction_adams.yaml'), 2.0),
    (('plant_armandpl.yaml',), 0.02)])
def test_the_base_parameters_of_a_simulated_plant_come_back(files, amplitude_nm):
    plant = PlantParams.load(*files)
    t, q, effort = excite(plant, amplitude_nm)
    assert np.ptp(q[:, 1]) > 1.5  # the pendulum swings far enough to show b
    fit = identify.fit_linear(t, q, effort)
    expected = truth(plant)
    base = slice(0, 5)
    assert fit.estimate[base] == pytest.approx(expected[base], rel=0.01)  # measured: 0.31 %
    for i in (5, 6, 7, 8):  # viscous and Coulomb friction of each joint
        if expected[i]:
            assert fit.estimate[i] == pytest.approx(expected[i], rel=0.1), i
    assert fit.correlation.shape == (9, 9)
    assert np.allclose(np.diag(fit.correlation), 1.0)


def test_the_physical_parameters_follow_from_the_base_ones():
    plant = PlantParams.load('plant_uniform_rods.yaml')
    base = dict(zip(identify.BASE_PARAMETERS, plant.k + (0.0,) * 4))
    physical = identify.physical(base, plant.gravity_mps2)
    for name, value in physical.items():
        assert value == pytest.approx(getattr(plant, name), rel=1e-12, abs=1e-15), name


def test_the_regressor_is_the_plants_inverse_dynamics():
    """Y(q, dq, ddq) theta equals the torques that give ddq, at random states."""
    from furuta_ros.core.plant import accelerations_sc, FrictionParams
    rng = np.random.default_rng(1)
    plant = PlantParams.load('plant_pendulum_length.yaml').with_friction(
        FrictionParams((0.01, 0.002), (0.0, 0.0), (0.0, 0.0)))
    q1, dq0, dq1, tau0, tau1 = rng.normal(0.0, 2.0, (5, 50))
    ddq0, ddq1 = accelerations_sc(plant.k, np.sin(q1), np.cos(q1), dq0, dq1,
                                  tau0 - 0.01 * dq0, tau1 - 0.002 * dq1)
    arm, pendulum = identify.regressor(q1, dq0, dq1, ddq0, ddq1)
    theta = np.array(list(plant.k) + [0.01, 0.0, 0.002, 0.0])
    assert arm @ theta == pytest.approx(tau0, abs=1e-12)
    assert pendulum @ theta == pytest.approx(tau1, abs=1e-12)


def test_a_savitzky_golay_derivative_is_exact_on_a_cubic():
    h = 1e-3
    t = np.arange(200) * h
    x = 2.0 - 3.0 * t + 5.0 * t ** 2 - 7.0 * t ** 3
    _, dx, ddx = identify.smoothed_derivatives(x, h, window=11)
    inner = t[5:-5]
    assert dx == pytest.approx(-3.0 + 10.0 * inner - 21.0 * inner ** 2, abs=1e-8)
    assert ddx == pytest.approx(10.0 - 42.0 * inner, abs=1e-5)


def test_data_that_determine_nothing_are_refused_with_the_reason():
    plant = PlantParams.load('plant_pendulum_length.yaml', 'friction_adams.yaml')
    t, q, effort = excite(plant, 2.0, seconds=1.0)
    with pytest.raises(identify.IdentificationError, match='at least'):
        identify.fit_linear(t[:30], q[:30], effort[:30])
    still = np.tile([0.0, math.pi], (len(t), 1))
    with pytest.raises(identify.IdentificationError, match='hardly move'):
        identify.fit_linear(t, still, np.zeros(len(t)))
    uneven = t.copy()
    uneven[100:] += 0.5e-3
    with pytest.raises(identify.IdentificationError, match='evenly'):
        identify.fit_linear(uneven, q, effort)
    with pytest.raises(identify.IdentificationError, match=r'\(N, 2\)'):
        identify.fit_linear(t, q[:, 0], effort)


def quantise(q, counts=(400, 20480)):
    """Return what the robot's encoders count (hardware/emulator.py): 400 and 20480 a turn."""
    steps = 2.0 * math.pi / np.asarray(counts, dtype=float)
    return np.floor(q / steps + 1e-9) * steps


@pytest.mark.simulation
def test_output_error_recovers_the_plant_through_the_robots_encoders():
    """Recover the plant through encoders as coarse as the robot's (the start cannot)."""
    from furuta_ros.core import refine
    from furuta_ros.core.excitation import ExcitationLaw, Signal
    from furuta_ros.core.simulate import Scenario, simulate
    files = ('plant_pendulum_length.yaml', 'friction_adams.yaml')
    plant = PlantParams.load(*files)
    law = ExcitationLaw(1e-3, Signal('multisine', 0.2, 5.0, 10.0), 2.0, 2.0 * math.pi, 2.5,
                        1.0, 0.2)
    result = simulate(plant, law, Scenario(duration_s=30.0, initial_state=(0.0, math.pi, 0, 0),
                                           fall_limit_rad=math.inf, plant_files=files))
    effort = np.r_[0.0, result.u[:-1]]
    segment = refine.Segment(result.t, quantise(result.state[:, :2]), effort,
                             np.zeros_like(effort))
    stiction = plant.friction.stiction_velocity_radps
    start, window, _ = refine.choose_start([segment], stiction_velocity_radps=stiction)
    assert window > 11  # the coarse arm encoder needs a long smoothing window
    fit = refine.refine([segment], start.estimate, stiction_velocity_radps=stiction)
    expected = truth(plant)
    assert fit.estimate[:5] == pytest.approx(expected[:5], rel=0.02)  # measured: 1.1 %
    for i in (5, 6, 7, 8):
        assert fit.estimate[i] == pytest.approx(expected[i], rel=0.1), i  # measured: 5.6 %
    assert np.all(fit.std > 0.0) and np.all(np.isfinite(fit.correlation))
    assert fit.rms_rad[0] < 2.0 * math.pi / 400  # within a count of the arm's encoder


@pytest.mark.simulation
def test_the_intervals_cover_the_truth_at_their_level_through_the_robots_encoders():
    """
    Over repeated draws (plant, friction, phases), the 95 % intervals cover the truth.

    The angles quantised to the robot's 400 and 20480 counts a turn, by a floor (the pendulum's
    reading then half a count off its angle on average, which the fit's encoder offset takes
    up). Measured: 88 of 90 intervals over 10 draws of 15 s; 6 draws here, at least 85 % of
    54 (the expected 51 is 1.6 intervals from its binomial mean; 46 would be 3.3 below).
    """
    from dataclasses import replace
    from furuta_ros.core import refine
    from furuta_ros.core.batch import draw_plants
    from furuta_ros.core.excitation import ExcitationLaw, Signal
    from furuta_ros.core.plant import FrictionParams
    from furuta_ros.core.simulate import Scenario, simulate
    covered = []
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        viscous, coulomb = tuple(rng.uniform(0.002, 0.02, 2)), tuple(rng.uniform(0.001, 0.01, 2))
        plant = replace(draw_plants(PlantParams.load(), 1, 100 + seed)[0], friction=FrictionParams(
            viscous, coulomb, coulomb, (0.05, 0.05)))
        law = ExcitationLaw(1e-3, Signal('multisine', 0.2, 5.0, 10.0, 12, seed), 2.0,
                            2.0 * math.pi, 2.5, 1.0, 0.2)
        result = simulate(plant, law, Scenario(duration_s=15.0, initial_state=(0.0, math.pi, 0, 0),
                                               fall_limit_rad=math.inf))
        effort = np.r_[0.0, result.u[:-1]]
        segment = refine.Segment(result.t, quantise(result.state[:, :2]), effort,
                                 np.zeros_like(effort))
        start, _, _ = refine.choose_start([segment], stiction_velocity_radps=(0.05, 0.05))
        fit = refine.refine([segment], start.estimate, stiction_velocity_radps=(0.05, 0.05))
        covered.append(np.abs(fit.estimate[:9] - truth(plant)) < 1.959964 * fit.std[:9])
    assert np.mean(covered) >= 0.85, np.mean(covered, axis=0)


def test_segments_of_one_busy_loop_are_cut_and_rates_far_apart_refused():
    """A driver's loop at 720 and 870 Hz in one bag is one record; 1 kHz with 400 Hz is not."""
    from furuta_ros.core import refine

    def segment(rate_hz):
        t = np.arange(0.0, 1.5, 1.0 / rate_hz)  # sin t rises throughout: t = arcsin q0
        q = np.stack([np.sin(t), math.pi + 0.1 * np.cos(t)], axis=1)
        return refine.Segment(t, q, np.zeros_like(t), np.zeros_like(t))

    windows = refine.cut_windows([segment(720.0), segment(870.0)], 0.5)
    assert windows.count == 4
    start = np.arcsin(windows.x0[0])
    # each segment's filter at its own rate: d/dt sin t = cos t (20 % off at the other's)
    assert windows.x0[2] == pytest.approx(np.cos(start), abs=1e-4)
    with pytest.raises(identify.IdentificationError, match='different rates'):
        refine.cut_windows([segment(1000.0), segment(400.0)], 0.5)


def test_a_driver_record_its_safety_held_at_zero_duty_is_refused():
    """A bag whose driver latched a fault early: volts zero in 99 % of the states."""
    from types import SimpleNamespace
    from furuta_ros.analysis.identification import _check_excitation, Record
    t = np.arange(0.0, 20.0, 1e-3)
    q = np.stack([0.1 * np.sin(t), math.pi + 0.5 * np.sin(2.0 * t)], axis=1)
    volts = np.where(t < 0.2, 3.0, 0.0)
    record = Record('robot_excite', t, q, np.zeros_like(q), 0.02 * np.sign(volts),
                    np.zeros_like(t), {}, volts)
    with pytest.raises(identify.IdentificationError, match=r'driven in 1\.0 % .*no excitation'):
        _check_excitation(record, SimpleNamespace(counts={}))
    _check_excitation(Record('robot_excite', t, q, np.zeros_like(q), 0.02 * np.ones_like(t),
                             np.zeros_like(t), {}, np.where(t % 4.0 < 3.0, 3.0, 0.0)),
                      SimpleNamespace(counts={}))


def test_the_replays_initial_states_are_fitted_to_each_window():
    """refine.fitted_states: from a rate read 20 % wrong, each window's state comes back."""
    from furuta_ros.core import refine
    from furuta_ros.core.excitation import ExcitationLaw, Signal
    from furuta_ros.core.simulate import Scenario, simulate
    plant = PlantParams.load()
    law = ExcitationLaw(1e-3, Signal('multisine', 0.2, 5.0, 10.0), 2.0, 2.0 * math.pi, 2.5,
                        1.0, 0.2)
    result = simulate(plant, law, Scenario(duration_s=6.0, initial_state=(0.0, math.pi, 0, 0),
                                           fall_limit_rad=math.inf))
    effort = np.r_[0.0, result.u[:-1]]
    segment = refine.Segment(result.t, result.state[:, :2], effort, np.zeros_like(effort))
    windows = refine.cut_windows([segment], 0.5)
    theta = np.r_[plant.k, np.zeros(6)]
    exact = windows.x0.copy()
    read = exact.copy()
    read[2:] *= 1.2  # the rates a filter misreads
    misread = refine.Windows(windows.h_s, windows.dt_s, read, windows.tau0, windows.tau1,
                             windows.q, None, None)
    fitted = refine.fitted_states(misread, theta, (0.05, 0.05))
    assert np.max(np.abs(fitted[2:] - exact[2:])) < 0.01 * np.max(np.abs(exact[2:] - read[2:]))
    error = misread.simulate(theta, (0.05, 0.05), x0=fitted) - windows.q
    assert np.max(np.abs(error)) < 1e-6


@pytest.mark.simulation
@pytest.mark.parametrize('files', [('plant_point_mass.yaml',),
                                   ('plant_uniform_rods.yaml', 'friction_adams.yaml'),
                                   ('plant_qube_servo2.yaml',)])
def test_every_plant_of_config_comes_back_through_the_robots_encoders(files):
    """
    The other readings and the QUBE-Servo 2, excited in proportion to their gravity torque.

    Measured: base parameters within 0.1 %, friction within 7.6 % (uniform rods with ADAMS
    friction); a frictionless plant's friction comes back below 1e-4 N m (s/rad).
    """
    from furuta_ros.core import refine
    from furuta_ros.core.excitation import ExcitationLaw, Signal
    from furuta_ros.core.simulate import Scenario, simulate
    plant, paper = PlantParams.load(*files), PlantParams.load()
    scale_e, scale_a = plant.k[4] / paper.k[4], plant.k[0] / paper.k[0]
    law = ExcitationLaw(1e-3, Signal('multisine', 0.2, 5.0, 10.0), 2.0 * scale_e, 2.0 * math.pi,
                        2.5, 1.0 * scale_e, 0.2 * scale_a)
    result = simulate(plant, law, Scenario(duration_s=30.0, initial_state=(0.0, math.pi, 0, 0),
                                           fall_limit_rad=math.inf, plant_files=files))
    effort = np.r_[0.0, result.u[:-1]]
    segment = refine.Segment(result.t, quantise(result.state[:, :2]), effort,
                             np.zeros_like(effort))
    stiction = plant.friction.stiction_velocity_radps if plant.friction else (0.05, 0.05)
    start, _, _ = refine.choose_start([segment], stiction_velocity_radps=stiction)
    fit = refine.refine([segment], start.estimate, stiction_velocity_radps=stiction)
    assert fit.estimate[:5] == pytest.approx(plant.k, rel=0.02)
    if plant.friction is None:
        assert np.all(fit.estimate[5:9] < 1e-4)
    else:  # a level the plant does not have (the QUBE's pendulum Coulomb) within 1e-5
        assert fit.estimate[5:9] == pytest.approx(truth(plant)[5:], rel=0.1, abs=1e-5)


# The robot's Coulomb law (config/plant_armandpl.yaml: upstream's 0.01 rad/s on the arm): the
# fit through the motor takes friction linearly implicit (core.window_kernel), stable at it.
MOTOR_FIT_STICTION = (0.01, 0.1)


def test_the_fits_motor_step_follows_the_robots_sharp_friction_at_the_records_step():
    """
    The fit's motor step at 1 ms against Winding.drive at 20 us, upstream's 0.01 rad/s.

    Explicit RK4 at 1 ms diverges on that law (h * rate about 20 on the arm); the fit's step
    takes friction linearly implicit. Driven 0.15 s by 3 V, then coasting (zero duty): the
    arm stops and is held by its Coulomb level; the two integrations agree to a small
    fraction of the arm encoder's count (2 pi / 400 rad).
    """
    from furuta_ros.analysis.identification import motor_constants, motor_model
    from furuta_ros.core import refine
    from furuta_ros.core.motor import MotorParams, Winding
    plant, motor = PlantParams.load('plant_armandpl.yaml'), MotorParams.load('motor_armandpl.yaml')
    f = plant.friction
    assert f.stiction_velocity_radps[0] == 0.01
    theta = np.r_[plant.k, f.viscous_nms_per_rad[0], f.coulomb_dynamic_nm[0],
                  f.viscous_nms_per_rad[1], f.coulomb_dynamic_nm[1], f.coulomb_static_nm,
                  motor_constants(motor)]
    steps, fine = 400, 50
    volts = np.where(np.arange(steps) < 150, 3.0, 0.0)
    q = refine.simulate_windows(theta, np.array([[0.0], [math.pi], [0.0], [0.0], [0.0]]),
                                np.zeros((steps, 1)), np.zeros((steps, 1)), 1e-3,
                                f.stiction_velocity_radps, rates=True,
                                volts=volts[:, None], motor=motor_model(motor))
    winding, x = Winding(motor), (0.0, math.pi, 0.0, 0.0)
    reference = [x]
    for v in volts:
        for _ in range(fine):
            x, _ = winding.drive(plant, x, v / motor.supply_v, 1e-3 / fine)
        reference.append(x)
    reference = np.array(reference)
    angles, rates = q[0][:, :, 0], q[1][:, :, 0]
    assert np.max(np.abs(reference[150:, 2])) > 1.0  # it moved, and then coasted
    # Held, it creeps inside the law's band as the pendulum's reaction pushes it (3 mrad/s)
    creep = rates[300:, 0]
    assert np.max(np.abs(creep)) < 0.5 * f.stiction_velocity_radps[0]
    assert creep == pytest.approx(reference[300:, 2], abs=1e-4)
    count = 2.0 * math.pi / 400
    assert np.max(np.abs(angles[:, 0] - reference[:, 0])) < 0.02 * count  # 0.006 measured
    assert np.max(np.abs(angles[:, 1] - reference[:, 1])) < 0.02 * count


def test_the_fits_motor_step_follows_the_winding_over_a_busy_drivers_long_periods():
    """
    Periods of 1 ms with some of 3 to 8 ms among them, as a driver's loop on a loaded host.

    Through the robot's 30 ms winding the arm rings at about 370 rad/s, lightly damped: one
    RK4 step of 5 ms damps that mode 17 % (8 ms diverges), and a fit would bend the motor's
    constants to match. The fit's step takes substeps where a period is long. Against
    Winding.drive at 10 us under a square wave of volts: within a tenth of the arm encoder's
    count.
    """
    from furuta_ros.analysis.identification import motor_constants, motor_model
    from furuta_ros.core import refine
    from furuta_ros.core.motor import MotorParams, Winding
    plant, motor = PlantParams.load('plant_armandpl.yaml'), MotorParams.load('motor_armandpl.yaml')
    f = plant.friction
    theta = np.r_[plant.k, f.viscous_nms_per_rad[0], f.coulomb_dynamic_nm[0],
                  f.viscous_nms_per_rad[1], f.coulomb_dynamic_nm[1], f.coulomb_static_nm,
                  motor_constants(motor)]
    rng = np.random.default_rng(0)
    periods = np.where(rng.random(400) < 0.1, rng.uniform(3e-3, 8e-3, 400), 1e-3)
    t = np.r_[0.0, np.cumsum(periods)]
    volts = np.where(np.sin(2.0 * math.pi * 4.0 * t[1:]) > 0.0, 3.0, -3.0)
    assert np.max(periods) > 7e-3
    q = refine.simulate_windows(theta, np.array([[0.0], [math.pi], [0.0], [0.0], [0.0]]),
                                np.zeros((400, 1)), np.zeros((400, 1)), periods[:, None],
                                f.stiction_velocity_radps, volts=volts[:, None],
                                motor=motor_model(motor))[:, :, 0]
    winding, x = Winding(motor), (0.0, math.pi, 0.0, 0.0)
    reference = [x]
    for v, h in zip(volts, periods):
        fine = int(round(h / 1e-5))
        for _ in range(fine):
            x, _ = winding.drive(plant, x, v / motor.supply_v, h / fine)
        reference.append(x)
    reference = np.array(reference)
    assert np.ptp(reference[:, 0]) > 0.2  # it swung
    count = 2.0 * math.pi / 400
    # Measured 0.021 and 0.018 counts; one RK4 step a period: 0.83 and 0.64.
    assert np.max(np.abs(q[:, 0] - reference[:, 0])) < 0.1 * count
    assert np.max(np.abs(q[:, 1] - reference[:, 1])) < 0.1 * count


def test_a_windows_initial_rates_are_read_on_the_samples_own_times():
    """
    A window's initial state from a record with long periods: the quadratic on real times.

    Angles of a 1 Hz sine (rates up to 1.9 rad/s) sampled at 1 ms with one period in ten of
    4 ms: the Savitzky-Golay filter of an even grid reads each long period as 1 ms, and the
    rates came out up to 1.8 rad/s wrong. A quadratic on the samples' own times: 0.003 rad/s
    (0.0008 on an even grid, the quadratic's own error over 21 samples).
    """
    from furuta_ros.core import refine
    rng = np.random.default_rng(1)
    periods = np.where(rng.random(3000) < 0.1, 4e-3, 1e-3)
    t = np.r_[0.0, np.cumsum(periods)]
    q = np.column_stack([0.3 * np.sin(2.0 * math.pi * t), 0.2 * np.cos(2.0 * math.pi * t)])
    segment = refine.Segment(t, q, np.zeros(len(t)), np.zeros(len(t)))
    windows = refine.cut_windows([segment], 0.1)
    starts = 10 + 100 * np.arange(windows.count)  # cut_windows: from its filter's half
    rates = np.column_stack([0.6 * math.pi * np.cos(2.0 * math.pi * t[starts]),
                             -0.4 * math.pi * np.sin(2.0 * math.pi * t[starts])]).T
    assert windows.count > 20
    assert np.max(np.abs(windows.x0[2:4] - rates)) < 0.01


def drive_by_volts(plant, motor, law, seconds, substep_s=5e-4):
    """
    Run the robot as fake_device does, driven by a driver's duty; return what a bag holds.

    The law's torque becomes a duty as the driver's (MotorParams.duty_for at a filtered speed
    of the quantised arm angle); the winding (core.motor.Winding) turns the plant in substeps
    of ``substep_s``. Returns t, the quantised angles, the volts and the efforts, each value
    of the period that ended at its sample (/joint_states' convention).
    """
    from furuta_ros.core.motor import Winding
    winding = Winding(motor)
    steps = int(round(seconds * 1e3))
    x, speed, previous = (0.0, math.pi, 0.0, 0.0), 0.0, None
    q = np.empty((steps + 1, 2))
    duty, effort = np.zeros(steps + 1), np.zeros(steps + 1)
    for k in range(steps + 1):
        q[k] = quantise(np.array(x[:2]))
        if previous is not None:
            speed = 0.8 * speed + 0.2 * (q[k, 0] - previous) * 1e3
        previous = q[k, 0]
        if k == steps:
            break
        torque = law.step(k * 1e-3, q[k, 0], q[k, 1], speed, 0.0)
        if torque:
            duty[k + 1], effort[k + 1] = motor.duty_for(torque, speed)
        for _ in range(int(round(1e-3 / substep_s))):
            x, _ = winding.drive(plant, x, duty[k + 1], substep_s)
    return np.arange(steps + 1) * 1e-3, q, duty * motor.supply_v, effort


@pytest.mark.simulation
def test_the_fit_through_the_motor_recovers_the_plant_and_the_motor():
    """
    The robot driven by volts (a driver's record): plant and motor come back through encoders.

    Upstream's robot drawn +-10 %, its motor not the nominal (R +10 %, Kt = Ke -7 %, the
    winding's 30 ms); an excitation with rests (the motor coasts 1 s in 4) and steps (a PRBS
    of 20 ms bits, as config/excitation_armandpl.yaml). e is held at the truth (the pendulum
    weighed): the rest is fixed only up to that scale. The Coulomb law is the robot's
    (MOTOR_FIT_STICTION), in the truth and in the fit.
    """
    from dataclasses import replace
    from furuta_ros.analysis.identification import STATIC_TIED
    from furuta_ros.core import refine
    from furuta_ros.core.batch import draw_plants
    from furuta_ros.core.excitation import ExcitationLaw, Signal
    from furuta_ros.core.motor import MotorParams
    from furuta_ros.core.plant import FrictionParams
    nominal = PlantParams.load('plant_armandpl.yaml')
    plant = replace(draw_plants(nominal.without_friction(), 1, seed=3, spread=0.1)[0],
                    friction=FrictionParams((3e-4, 2e-4), (8e-3, 0.0), (8e-3, 0.0),
                                            MOTOR_FIT_STICTION))
    motor = MotorParams.load('motor_armandpl.yaml')
    robot = replace(motor, resistance_ohm=8.8, torque_constant_nm_per_a=0.235 * 0.93,
                    back_emf_constant_vs_per_rad=0.235 * 0.93, inductance_h=0.264)
    law = ExcitationLaw(1e-3, Signal('multisine', 0.2, 5.0, 10.0, 40), 0.2, 2.0 * math.pi,
                        2.5, 0.005, 0.0005, rest_s=1.0, drive_s=3.0,
                        steps=Signal('prbs', 25.0, 50.0, seed=1), steps_nm=0.1)
    t, q, volts, effort = drive_by_volts(plant, robot, law, 30.0)
    assert np.mean(volts == 0.0) > 0.2  # the rests coast
    q[:, 1] = np.unwrap(q[:, 1])
    segments = [refine.Segment(t[i:i + 5000], q[i:i + 5000], effort[i:i + 5000],
                               np.zeros(5000), volts=volts[i:i + 5000])
                for i in range(0, 30000, 5000)]
    gain = motor.gear_ratio * motor.torque_constant_nm_per_a / motor.resistance_ohm
    damping = gain * motor.gear_ratio * motor.back_emf_constant_vs_per_rad
    start = list(nominal.k[:4]) + [plant.k[4], 1e-3, 5e-3, 1e-4, 1e-4, 5e-3, 1e-4, gain,
                                   damping]
    fit = refine.refine(segments, start, stiction_velocity_radps=MOTOR_FIT_STICTION,
                        bootstrap=0,
                        motor=refine.MotorModel(motor.electrical_time_constant_s, 0.264),
                        fixed=('e',), tied=STATIC_TIED)
    assert fit.names == refine.MOTOR_PARAMETERS and fit.std[4] == 0.0
    assert fit.estimate[:5] == pytest.approx(plant.k, rel=0.02)
    assert fit.estimate[[5, 6, 7]] == pytest.approx([3e-4, 8e-3, 2e-4], rel=0.1)
    r, kt = robot.gear_ratio, robot.torque_constant_nm_per_a
    assert fit.estimate[11:] == pytest.approx([r * kt / 8.8, r * r * kt * kt / 8.8], rel=0.02)
