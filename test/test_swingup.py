"""Swing-up from hanging by energy control, and the catch by a balance controller."""

import math
import subprocess
import sys

from furuta_ros.core.controllers import load_controller
from furuta_ros.core.controllers.swingup import (EnergySwingUp, pendulum_energy, SwingUpCatch,
                                                 torque_for_arm_acceleration)
from furuta_ros.core.metrics import swingup_metrics
from furuta_ros.core.motor import MotorParams
from furuta_ros.core.plant import accelerations_sc, PlantParams, rk4_step
from furuta_ros.core.simulate import Pulse, Scenario, simulate
import numpy as np
import pytest

pytestmark = pytest.mark.unit

PLANT = PlantParams.load()
HANGING = (0.0, math.pi, 0.0, 0.0)
DT = 1e-3


def from_hanging(duration_s=15.0, disturbances=()):
    return Scenario(duration_s=duration_s, initial_state=HANGING, fall_limit_rad=math.inf,
                    disturbances=disturbances)


def swing_and_catch(balance='dual_ann', max_torque_nm=4.0):
    swing = EnergySwingUp(DT, PLANT)
    return SwingUpCatch(swing, load_controller(balance, DT, plant=PLANT),
                        max_torque_nm=max_torque_nm)


def test_the_energy_is_zero_upright_and_minus_2e_hanging():
    e = PLANT.k[4]
    assert pendulum_energy(PLANT, 0.0, 0.0) == 0.0
    assert pendulum_energy(PLANT, math.pi, 0.0) == pytest.approx(-2.0 * e)


@pytest.mark.parametrize('state', [(0.3, 2.0, 1.5, -3.0), (0.0, -1.0, -4.0, 6.0)])
def test_the_energy_rate_is_the_derived_one(state):
    """dE/dt = -c cos q1 dq1 ddq0 + b sin q1 cos q1 dq0^2 dq1 along the plant's motion."""
    _, b, c, _, _ = PLANT.k
    q0, q1, dq0, dq1 = state
    tau = 0.7
    h = 1e-6
    after = rk4_step(PLANT, state, tau, 0.0, h)
    before = rk4_step(PLANT, state, tau, 0.0, -h)
    rate = (pendulum_energy(PLANT, after[1], after[3])
            - pendulum_energy(PLANT, before[1], before[3])) / (2.0 * h)
    ddq0, _ = accelerations_sc(PLANT.k, math.sin(q1), math.cos(q1), dq0, dq1, tau, 0.0)
    s, co = math.sin(q1), math.cos(q1)
    derived = -c * co * dq1 * ddq0 + b * s * co * dq0 * dq0 * dq1
    assert rate == pytest.approx(derived, rel=1e-6)


def test_the_inverse_dynamics_give_the_arm_acceleration_asked_for():
    for q1, dq0, dq1, wanted in ((2.0, 1.0, -3.0, 12.0), (-0.5, -2.0, 4.0, -30.0)):
        tau = torque_for_arm_acceleration(PLANT, q1, dq0, dq1, wanted)
        got, _ = accelerations_sc(PLANT.k, math.sin(q1), math.cos(q1), dq0, dq1, tau, 0.0)
        assert got == pytest.approx(wanted, rel=1e-12)


def test_energy_control_pumps_the_pendulum_to_just_above_the_energy_of_upright():
    swing = EnergySwingUp(DT, PLANT)
    result = simulate(PLANT, swing, from_hanging(10.0))
    energy = result.signals['energy']
    swing_energy = 2.0 * PLANT.k[4]  # from hanging to upright
    assert energy[0] == pytest.approx(-swing_energy)
    assert swing.target_energy == pytest.approx(0.05 * swing_energy)
    error = np.abs(energy - swing.target_energy)
    reached = np.flatnonzero(error < 0.02 * swing_energy)
    assert reached.size and result.t[reached[0]] < 5.0
    assert np.all(error[reached[0]:] < 0.05 * swing_energy)  # and it stays there


@pytest.mark.parametrize('balance', ['dual_ann', 'lqr'])
def test_swing_up_and_catch_from_hanging_at_4_nm(balance):
    result = simulate(PLANT, swing_and_catch(balance), from_hanging())
    outcome = swingup_metrics(result.t, result.state[:, 1], result.state[:, 3], result.u)
    assert outcome['success'] and outcome['time_to_upright_s'] < 3.0
    assert outcome['peak_torque_nm'] == pytest.approx(4.0)
    assert result.signals['catches'][-1] == 1.0  # caught once, held


@pytest.mark.simulation
def test_a_weak_motor_needs_more_swings_and_too_weak_a_motor_never_gets_there():
    outcomes = {}
    for limit in (4.0, 1.0, 0.2):
        result = simulate(PLANT, swing_and_catch(max_torque_nm=limit), from_hanging())
        outcomes[limit] = swingup_metrics(result.t, result.state[:, 1], result.state[:, 3],
                                          result.u)
    assert outcomes[1.0]['success'] and outcomes[4.0]['success']
    assert outcomes[1.0]['swings'] > outcomes[4.0]['swings']
    assert outcomes[1.0]['time_to_upright_s'] > outcomes[4.0]['time_to_upright_s']
    assert not outcomes[0.2]['success']  # 15 s of pumping at 0.2 N m are not enough


def test_after_a_fall_it_swings_up_and_catches_again():
    # Caught within 3 s (above); a 2 N m push on the pendulum for 0.2 s at 5 s knocks it over.
    knock = (Pulse(5.0, 0.2, 2.0),)
    result = simulate(PLANT, swing_and_catch(), from_hanging(20.0, knock))
    balancing = result.signals['balancing']
    t = result.t
    assert balancing[t.searchsorted(4.9)] == 1.0 and balancing[t.searchsorted(5.6)] == 0.0
    assert result.signals['catches'][-1] == 2.0
    outcome = swingup_metrics(t, result.state[:, 1], result.state[:, 3], result.u)
    assert outcome['success'] and outcome['time_to_upright_s'] > 5.0


def test_the_catch_region_has_hysteresis():
    with pytest.raises(ValueError):
        SwingUpCatch(EnergySwingUp(DT, PLANT), load_controller('lqr', DT, plant=PLANT),
                     catch_rad=0.5, release_rad=0.4)
    controller = swing_and_catch('lqr')
    controller.step(0.0, 0.0, math.radians(19.0), 0.0, 0.0)
    assert controller.balancing
    controller.step(0.001, 0.0, math.radians(30.0), 0.0, 0.0)  # between catch and release
    assert controller.balancing
    controller.step(0.002, 0.0, math.radians(46.0), 0.0, 0.0)
    assert not controller.balancing


def test_swingup_metrics_by_known_answers():
    t = np.arange(0.0, 5.0, 0.5)
    q1 = np.array([3.1, 2.0, -2.5, 1.0, 0.05, 0.01, 0.0, 0.02, -0.01, 0.0])
    dq1 = np.array([0.0, -1.0, 1.0, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    figures = swingup_metrics(t, q1, dq1, [0.0, -2.0, 1.0, 0.0, 0, 0, 0, 0, 0, 0])
    assert figures['time_to_upright_s'] == 2.0  # from q1 = 0.05 rad on, within 5 deg
    assert figures['swings'] == 3 and figures['success'] and figures['peak_torque_nm'] == 2.0
    never = swingup_metrics(t, np.full(10, 3.0), np.zeros(10), np.zeros(10))
    assert never['time_to_upright_s'] is None and not never['success']


def test_the_swingup_experiment_writes_its_report(tmp_path):
    import io
    import json
    from furuta_ros.analysis.swingup import run_swingup
    rows = run_swingup(str(tmp_path), limits=(0.2, 4.0), balancers=('lqr',), duration_s=6.0,
                       figures=False, stream=io.StringIO())
    assert [row['success'] for row in rows] == [False, True]
    saved = json.loads((tmp_path / 'results.json').read_text())
    assert saved['runs'] == rows
    report = (tmp_path / 'report.md').read_text()
    assert '| lqr | 4 | yes |' in report and '| lqr | 0.2 | no | - |' in report


@pytest.mark.package
def test_the_experiment_runs_from_the_command_line(tmp_path):
    """``furuta-ros experiment swingup`` (the path make demo takes for every experiment)."""
    out = subprocess.run([sys.executable, '-m', 'furuta_ros.cli', 'experiment', 'swingup',
                          '--out', str(tmp_path), '--no-figures'],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert f'wrote {tmp_path}/report.md, results.json' in out.stdout
    assert (tmp_path / 'results.json').exists() and (tmp_path / 'report.md').exists()


def test_the_rate_servo_leaves_the_measured_arm_rate_out_of_the_driver_s_voltage():
    """
    tau_ff + B (w - dq0) through the driver's conversion, B the motor's back-EMF damping.

    Two arm rates measured for the same reference w give the same duty, whatever the
    quantisation or the age of the measurement; and w stays within what the limit can make
    the arm follow (anti-windup).
    """
    motor = MotorParams.load('motor_armandpl.yaml')
    servo = (motor.torque_constant_nm_per_a * motor.back_emf_constant_vs_per_rad
             * motor.gear_ratio ** 2 / motor.resistance_ohm)
    duties = []
    for measured in (0.3, 2.7):
        swing = EnergySwingUp(DT, PLANT, arm_rate_servo=servo)
        swing.reset()
        swing.rate_reference = 1.0
        torque = swing.step(0.0, 0.0, math.pi, measured, 0.0)
        assert swing.rate_reference == pytest.approx(1.0 + swing.signals[1] * DT)
        duties.append(motor.duty_for(torque, measured)[0])
    assert duties[0] == pytest.approx(duties[1], rel=1e-9)
    swing = EnergySwingUp(DT, PLANT, arm_rate_servo=servo, max_torque_nm=0.5)
    for _ in range(200):
        swing.step(0.0, 0.0, math.pi, 0.0, 0.0)  # the arm does not follow: held
        assert abs(swing.rate_reference) <= 0.5 / servo + 1e-12
    with pytest.raises(ValueError):
        EnergySwingUp(DT, PLANT, arm_rate_servo=-1.0)


def test_the_inverse_dynamics_overcome_the_arm_s_stiction_from_rest():
    """With friction in the model, the torque asked of an arm at rest includes its stiction."""
    robot = PlantParams.load('plant_armandpl.yaml')
    static = robot.friction.coulomb_static_nm[0]
    frictionless = torque_for_arm_acceleration(robot.without_friction(), math.pi, 0.0, 0.0,
                                               50.0)
    for ddq0 in (50.0, -50.0):
        with_friction = torque_for_arm_acceleration(robot, math.pi, 0.0, 0.0, ddq0)
        assert abs(with_friction) == pytest.approx(abs(frictionless) + static, rel=0.05)
        assert math.copysign(1.0, with_friction) == math.copysign(1.0, ddq0)
