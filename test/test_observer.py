"""The driver's state observer and the joint integration of the winding with the plant."""

import dataclasses
import math

from furuta_ros.core.motor import MotorParams, Winding
from furuta_ros.core.observer import expm_small, linear_model, ObserverNoise
from furuta_ros.core.observer import RESTART_AFTER_PERIODS
from furuta_ros.core.observer import StateObserver, steady_kalman_gain
from furuta_ros.core.plant import PlantParams, rk4_step
from furuta_ros.hardware import protocol
from furuta_ros.hardware.emulator import FirmwareEmulator
from furuta_ros.hardware.safety import DriverLimits, state_from_answer
import numpy as np
import pytest
import scipy.linalg

pytestmark = pytest.mark.unit

ROBOT = PlantParams.load('plant_armandpl.yaml')
MOTOR = MotorParams.load('motor_armandpl.yaml')
RESOLUTION = (2.0 * math.pi / protocol.MOTOR_COUNTS, 2.0 * math.pi / protocol.PENDULUM_COUNTS)


def arm_rate_after_a_duty_step(h_s, joint=True, seconds=0.1, duty=0.3):
    """Return the arm rate every 1 ms after a duty step, pendulum hanging."""
    winding, state, rates = Winding(MOTOR), (0.0, math.pi, 0.0, 0.0), []
    per_ms = int(round(1e-3 / h_s))
    for k in range(int(round(seconds / h_s))):
        if joint:
            state, _ = winding.drive(ROBOT, state, duty, h_s)
        else:  # the arm speed held over the step while the current moves
            state = rk4_step(ROBOT, state, winding.step(duty, state[2], h_s), 0.0, h_s)
        if (k + 1) % per_ms == 0:
            rates.append(state[2])
    return np.array(rates)


def test_the_joint_step_converges_where_holding_the_arm_speed_does_not():
    reference = arm_rate_after_a_duty_step(1e-5)
    scale = np.max(np.abs(reference))
    assert np.max(np.abs(arm_rate_after_a_duty_step(5e-4) - reference)) < 0.01 * scale
    assert np.max(np.abs(arm_rate_after_a_duty_step(5e-4, joint=False) - reference)) > (
        0.1 * scale)


def test_the_arm_and_winding_ring_at_the_linear_model_s_fast_pole():
    """The step response's ringing: the frequency and decay of the 5-state model's fast pair."""
    poles = np.linalg.eigvals(linear_model(ROBOT.without_friction(), MOTOR, hanging=True)[0])
    fast = poles[np.argmax(np.abs(poles.imag))]
    winding, state, rates = Winding(MOTOR), (0.0, math.pi, 0.0, 0.0), []
    plant = ROBOT.without_friction()
    for _ in range(4000):  # 40 ms at 10 us
        state, _ = winding.drive(plant, state, 0.05, 1e-5)
        rates.append(state[2])
    ringing = np.array(rates) - np.polyval(np.polyfit(np.arange(4000), rates, 3),
                                           np.arange(4000))
    crossings = np.flatnonzero(np.diff(np.sign(ringing[200:])) != 0)
    half_period_s = np.median(np.diff(crossings)) * 1e-5
    assert math.pi / half_period_s == pytest.approx(abs(fast.imag), rel=0.03)
    assert fast.real < 0.0 and -fast.real / abs(fast) < 0.1  # lightly damped


def test_expm_and_the_riccati_recursion_agree_with_scipy():
    a, g = linear_model(ROBOT, MOTOR)
    ad = expm_small(a * 1e-3)
    assert ad == pytest.approx(scipy.linalg.expm(a * 1e-3), rel=1e-9, abs=1e-12)
    assert expm_small(a * 0.05) == pytest.approx(scipy.linalg.expm(a * 0.05), rel=1e-8,
                                                 abs=1e-10)
    c = np.zeros((2, 5))
    c[0, 0] = c[1, 1] = 1.0
    qd = g @ np.diag([8e-3 ** 2, 0.1 ** 2, 6.6e-3 ** 2]) @ g.T * 1e-6
    rd = np.diag([w ** 2 / 12.0 for w in RESOLUTION])
    p = scipy.linalg.solve_discrete_are(ad.T, c.T, qd, rd)
    expected = p @ c.T @ np.linalg.inv(c @ p @ c.T + rd)
    # P spans 14 decades: scipy's residual is 8e-12 of max |P|, the doubling's 1e-15.
    gain = steady_kalman_gain(ad, c, qd, rd)
    assert gain == pytest.approx(expected, rel=1e-4, abs=1e-9)
    # The steady state: the posterior covariance's prior again, one period on.
    prior = p
    posterior = (np.eye(5) - gain @ c) @ prior
    assert ad @ posterior @ ad.T + qd == pytest.approx(prior, rel=1e-6, abs=1e-12 * np.max(p))


def test_each_gain_keeps_its_own_estimation_error_decaying():
    """
    Each gain's error dynamics decay about its own model; the upright gain's grow hanging.

    The error dynamics are (I - K C) A_d; four gains, upright or hanging, driven or coasting.
    """
    plant = ROBOT.without_friction()
    observer = StateObserver(plant, MOTOR, 1e-3, RESOLUTION)

    def radius(gain, hanging, coasting):
        ad = expm_small(linear_model(plant, MOTOR, hanging, coasting)[0] * 1e-3)
        n = ad.shape[0]
        c = np.eye(2, n)
        k = np.array(gain)[:n]
        return max(abs(np.linalg.eigvals((np.eye(n) - k @ c) @ ad)))

    for hanging in (False, True):
        for coasting in (False, True):
            assert radius(observer.gains[hanging][coasting], hanging, coasting) < 1.0
    assert radius(observer.gains[False][False], True, False) > 1.0


def test_a_pendulum_held_by_hand_leaves_the_estimate_near_rest():
    """
    The hand is the pendulum's process noise: e sin(15 deg), at the catch window's edge.

    Without it the model's falling pendulum is explained by the arm: the arm rate estimate
    runs away while the encoders stand still.
    """
    def held_estimate(noise):
        device = FirmwareEmulator(ROBOT, MOTOR, (0.0, math.radians(8.0), 0.0, 0.0), held=True)
        answer = device.handle(protocol.Command(protocol.RESET), 0.0)
        observer = StateObserver(ROBOT, MOTOR, 1e-3, RESOLUTION, noise)
        estimate = observer.update(state_from_answer(answer, DriverLimits()), 0.0, -1.0)
        for k in range(1, 2001):
            answer = device.handle(protocol.Command(protocol.STEP), k * 1e-3)
            estimate = observer.update(state_from_answer(answer, DriverLimits()), 0.0, 1e-3)
        return estimate

    assert ObserverNoise().pendulum_torque_nm(ROBOT) == pytest.approx(6.65e-3, rel=1e-3)
    assert max(abs(v) for v in held_estimate(ObserverNoise())[2:]) < 0.1
    assert abs(held_estimate(ObserverNoise(held_deg=0.0))[2]) > 10.0


def run_emulated(observer_plant=ROBOT, device_plant=ROBOT, device_motor=MOTOR, seconds=3.0,
                 intervals_s=None):
    """
    Drive a hanging robot by a multisine duty; return the RMS velocity errors (4 of them).

    ``intervals_s``: the time from each packet to the next (one per packet), 1 ms if None.
    """
    device = FirmwareEmulator(device_plant, device_motor, (0.0, math.pi, 0.0, 0.0))
    answer = device.handle(protocol.Command(protocol.RESET), 0.0)
    observer = StateObserver(observer_plant, MOTOR, 1e-3, RESOLUTION)
    limits, duty, last_stamp, errors = DriverLimits(), 0.0, None, []
    if intervals_s is None:
        intervals_s = np.full(int(seconds * 1000), 1e-3)
    times = np.cumsum(intervals_s)
    for k, t in enumerate(times[times <= seconds], start=1):
        measured = state_from_answer(answer, limits)
        elapsed = -1.0 if last_stamp is None else (
            (answer.timestamp_us - last_stamp) % protocol.STAMP_WRAP) * 1e-6
        estimate = observer.update(measured, duty, elapsed)
        last_stamp = answer.timestamp_us
        if t > 0.2:
            errors.append([estimate[2] - device.state[2], measured[2] - device.state[2],
                           estimate[3] - device.state[3], measured[3] - device.state[3]])
        wanted = 0.08 * sum(math.sin(2.0 * math.pi * f * t + phase)
                            for f, phase in ((1.3, 0.0), (4.1, 1.0), (11.7, 2.0)))
        sent = protocol.duty_of(wanted)
        duty = protocol.fraction_of(*sent)
        answer = device.handle(protocol.Command(protocol.STEP, *sent), t)
    return np.sqrt(np.mean(np.square(errors), axis=0))


def test_the_observer_s_arm_rate_beats_the_firmware_s_on_the_emulated_robot():
    """Measured: 0.15 rad/s against the firmware's 0.88 (arm), 0.10 against 0.30 (pendulum)."""
    arm, arm_firmware, pendulum, pendulum_firmware = run_emulated()
    assert arm < arm_firmware / 5.0 and pendulum < pendulum_firmware / 2.0


def test_the_observer_beats_the_firmware_with_a_model_30_percent_off():
    """Arm inertia 30 % over the model's, Kc and Ke 10 % under: 0.34 against 0.90 rad/s."""
    device_plant = dataclasses.replace(ROBOT, arm_inertia_kgm2=1.3 * ROBOT.arm_inertia_kgm2)
    device_motor = dataclasses.replace(MOTOR, torque_constant_nm_per_a=0.9 * 0.235,
                                       back_emf_constant_vs_per_rad=0.9 * 0.235)
    arm, arm_firmware, _, _ = run_emulated(device_plant=device_plant, device_motor=device_motor)
    assert arm < arm_firmware / 2.0


def test_each_interval_between_answers_has_a_gain_that_keeps_the_error_decaying():
    """
    (I - K C) A(dt) for 200 intervals from half a period to the restart's gap, each model.

    K is the gain the observer takes for dt (the grid's nearest). One period's gain alone
    makes the error grow from 4 periods on, hanging with the motor driven: a host whose
    loop runs at 250 Hz for a while (the answers 4 ms apart) turned the estimate into a
    runaway and then NaN.
    """
    plant = ROBOT.without_friction()
    observer = StateObserver(plant, MOTOR, 1e-3, RESOLUTION)

    def radius(gain, dt, hanging, coasting):
        ad = expm_small(linear_model(plant, MOTOR, hanging, coasting)[0] * dt)
        n = ad.shape[0]
        return max(abs(np.linalg.eigvals((np.eye(n) - np.array(gain)[:n] @ np.eye(2, n)) @ ad)))

    for dt in np.geomspace(0.5e-3, RESTART_AFTER_PERIODS * 1e-3, 200):
        gains = observer.gains_by_interval[observer.interval_index(dt)]
        for hanging in (False, True):
            for coasting in (False, True):
                assert radius(gains[hanging][coasting], dt, hanging, coasting) < 1.0, dt
    assert radius(observer.gains[True][False], 4e-3, True, False) > 1.0


@pytest.mark.parametrize('interval_ms', [2.0, 4.0, 8.0, 12.0, 'jittered'])
def test_the_observer_follows_the_robot_when_its_answers_come_late(interval_ms):
    """
    Answers 2 to 12 ms apart, or 1 to 12 ms at random: the estimate stays near the robot's.

    Measured (arm RMS, rad/s): 0.18 at 2 ms (the firmware's filter 0.87), 0.39 at 4 ms, 1.1 at
    8 ms, 1.6 at 12 ms: with 8 ms to predict over, the model's own errors count more than
    the firmware's 5 ms filter. The driver's runaway fault is at 40 rad/s.
    """
    if interval_ms == 'jittered':
        intervals = np.random.default_rng(7).uniform(1e-3, 12e-3, 1000)
    else:
        intervals = np.full(1000, interval_ms * 1e-3)
    arm, arm_firmware, pendulum, _ = run_emulated(intervals_s=intervals)
    assert np.isfinite([arm, pendulum]).all()
    assert arm < 2.0 and pendulum < 2.0, (arm, pendulum)
    if interval_ms == 2.0:
        assert arm < arm_firmware / 3.0


def test_an_estimate_that_overflows_starts_the_observer_again_from_the_measurement():
    observer = StateObserver(ROBOT, MOTOR, 1e-3, RESOLUTION)
    observer.update((0.0, math.pi, 0.0, 0.0), 0.0, -1.0)
    absurd = (1e308, math.pi, 0.5, 0.0)  # an innovation that the gain takes to inf
    assert observer.update(absurd, 0.0, 1e-3) == absurd
    after = observer.update((1e308, math.pi, 0.0, 0.0), 0.0, 1e-3)
    assert np.isfinite(after).all()


def test_the_observer_starts_from_the_measurement_and_again_after_a_gap():
    observer = StateObserver(ROBOT, MOTOR, 1e-3, RESOLUTION)
    assert observer.update((0.1, 0.2, 1.5, -2.0), 0.0, -1.0) == (0.1, 0.2, 1.5, -2.0)
    moved = observer.update((0.1, 0.2, 1.5, -2.0), 0.1, 1e-3)
    assert moved != (0.1, 0.2, 1.5, -2.0)
    assert observer.update((0.1, 0.2, 0.0, 0.0), 0.1, 0.0) == moved  # the same answer again
    assert observer.update((0.3, 0.4, 0.5, 0.6), 0.1, 0.2) == (0.3, 0.4, 0.5, 0.6)  # 200 ms gap
    observer.reset()
    assert observer.update((0.0, 0.0, 0.7, 0.8), 0.0, 1e-3) == (0.0, 0.0, 0.7, 0.8)


def test_the_observer_s_noise_is_a_parameter_with_the_friction_as_its_default():
    assert ObserverNoise().torque_noise_nm == ROBOT.friction.coulomb_dynamic_nm[0]
    quiet = StateObserver(ROBOT, MOTOR, 1e-3, RESOLUTION, ObserverNoise(1e-4, 1e-3, 0.1))
    default = StateObserver(ROBOT, MOTOR, 1e-3, RESOLUTION)
    # Less process noise: the model is trusted more, the angles corrected less.
    assert abs(quiet.gains[0][0][2][1]) < abs(default.gains[0][0][2][1])
