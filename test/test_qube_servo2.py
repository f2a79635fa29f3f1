"""
The Quanser QUBE-Servo 2: its parameters, the courseware's convention, its motor, its controllers.

The courseware's equations are written here in its own variables (theta, alpha: 0 upright, both
counter-clockwise; tau = kt (Vm - km theta') / Rm), independently of eq. (1), and compared with
this project's plant through the map of furuta_ros.core.courseware.
"""

from dataclasses import replace
import io
import math

from furuta_ros.analysis import qube as study
from furuta_ros.core.motor import MotorParams
from furuta_ros.core.params import load_parameters
from furuta_ros.core.plant import dynamics, PlantParams, surface_zero_dynamics
from furuta_ros.core.simulate import Scenario, simulate
import numpy as np
import pytest

from . import courseware

pytestmark = pytest.mark.unit

# Quanser's published values (qube2_rotpen_param.m), in the courseware's names.
RM, KT, KM = 8.4, 0.042, 0.042
MR, LR, MP, LP, DR, DP, G = 0.095, 0.085, 0.024, 0.129, 0.0015, 0.0005, 9.81
JR, JP = MR * LR ** 2 / 12.0, MP * LP ** 2 / 12.0
PLANT = PlantParams.load(study.PLANT_FILE)
MOTOR = MotorParams.load(study.MOTOR_FILE)
QUBE_FILES = ('controller.yaml', 'controller_qube_servo2.yaml')


def courseware_accelerations(theta_dot, alpha, alpha_dot, vm, jr=PLANT.arm_inertia_kgm2,
                             jp=PLANT.pendulum_inertia_kgm2):
    """
    Return (theta'', alpha'') of the courseware's nonlinear model, in its convention.

    The inertias default to the file's (JR and JP rounded to 5 digits), so that a comparison
    tests the equations, not the rounding.
    """
    tau = KT * (vm - KM * theta_dot) / RM
    s, c = math.sin(alpha), math.cos(alpha)
    mass = np.array([
        [jr + MP * LR ** 2 + 0.25 * MP * LP ** 2 * s * s, -0.5 * MP * LP * LR * c],
        [-0.5 * MP * LP * LR * c, jp + 0.25 * MP * LP ** 2]])
    rest = np.array([
        tau - DR * theta_dot - 0.5 * MP * LP ** 2 * s * c * theta_dot * alpha_dot
        - 0.5 * MP * LP * LR * s * alpha_dot ** 2,
        -DP * alpha_dot + 0.25 * MP * LP ** 2 * c * s * theta_dot ** 2
        + 0.5 * MP * LP * G * s])
    return np.linalg.solve(mass, rest)


def test_the_parameter_file_holds_the_published_values():
    a, b, c, d, e = PLANT.k
    assert PLANT.arm_inertia_kgm2 == pytest.approx(JR, rel=1e-4)
    assert PLANT.pendulum_inertia_kgm2 == pytest.approx(JP, rel=1e-4)
    assert PLANT.pendulum_com_m == pytest.approx(LP / 2.0)
    assert PLANT.friction.viscous_nms_per_rad == (DR, DP)
    assert (b, c, d, e) == pytest.approx(
        (MP * LP ** 2 / 4, MP * LP * LR / 2, JP + MP * LP ** 2 / 4, MP * G * LP / 2), rel=1e-4)
    assert MOTOR.stall_torque_nm == pytest.approx(KT * 10.0 / RM)  # 0.05 N m at 10 V


def test_the_courseware_model_is_eq1_under_the_sign_map():
    """At random states and voltages: the courseware's accelerations, mapped, are ours."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        theta, alpha = rng.uniform(-math.pi, math.pi, 2)
        theta_dot, alpha_dot = rng.uniform(-20.0, 20.0, 2)
        vm = rng.uniform(-10.0, 10.0)
        ours = courseware.from_courseware(theta, alpha, theta_dot, alpha_dot)
        tau = MOTOR.torque_at(vm / MOTOR.supply_v, ours[2])
        _, _, ddq0, ddq1 = dynamics(0.0, ours, (tau, 0.0), PLANT)
        theta_dd, alpha_dd = courseware_accelerations(theta_dot, alpha, alpha_dot, vm)
        assert (ddq0, ddq1) == pytest.approx((theta_dd, -alpha_dd), rel=1e-9, abs=1e-9)
    assert courseware.to_courseware(*courseware.from_courseware(1.0, 2.0, 3.0, 4.0)) == (
        1.0, 2.0, 3.0, 4.0)


def test_the_map_without_the_sign_change_is_wrong():
    """With q1 = +alpha instead, the pendulum's acceleration would be far off."""
    theta_dd, alpha_dd = courseware_accelerations(0.0, 0.2, 0.0, 5.0)
    tau = MOTOR.torque_at(0.5, 0.0)
    _, _, ddq0, ddq1 = dynamics(0.0, (0.0, 0.2, 0.0, 0.0), (tau, 0.0), PLANT)
    assert abs(ddq1 - alpha_dd) > 1.0


@pytest.mark.parametrize('encoder, upright', [(math.pi, 0.0), (-math.pi + 0.1, 0.1),
                                              (math.pi + 0.1, 0.1), (3 * math.pi - 0.2, -0.2)])
def test_alpha_up_from_the_encoder(encoder, upright):
    assert courseware.alpha_up_from_encoder(encoder) == pytest.approx(upright, abs=1e-12)


def test_the_amplifier_clips_the_volts_and_keeps_the_back_emf():
    # Within the supply the driver's volts give exactly the torque asked for.
    assert MOTOR.torque_through_amplifier(0.02, 5.0, 5.0) == pytest.approx(0.02)
    # Beyond it: 10 V minus the back-EMF at the true speed.
    assert MOTOR.torque_through_amplifier(1.0, 5.0, 5.0) == pytest.approx(
        KT * (10.0 - KM * 5.0) / RM)
    assert MOTOR.torque_through_amplifier(-1.0, -5.0, 5.0) == pytest.approx(
        KT * (-10.0 - KM * 5.0) / RM)


def test_the_simulator_applies_the_motor():
    """A command far beyond the stall torque: the arm gets what 10 V give at its speed."""
    scenario = Scenario(duration_s=0.2, initial_state=(0.0, 0.0, 0.0, 0.0),
                        plant_files=(study.PLANT_FILE,), motor_files=(study.MOTOR_FILE,))

    class Push:
        name, signal_names, signals = 'push', (), []

        def reset(self):
            pass

        def step(self, t_s, q0, q1, dq0, dq1):
            return 1.0

    result = simulate(PLANT, Push(), scenario)
    assert result.u == pytest.approx(KT * (10.0 - KM * result.state[:, 2]) / RM)
    assert result.state[-1, 2] > 1.0  # and it turns the arm


def test_the_paper_surfaces_have_unstable_zero_dynamics_on_the_qube():
    """On the QUBE c < d: every rate-balanced surface (rho = 1) has a root far right."""
    _, _, c, d, _ = PLANT.k
    assert c / d == pytest.approx(0.988, abs=1e-3)
    for rho, lam, lam0 in ((1.0, 10.0, 0.0), (1.0, 8.0, 3.0), (1.0, 30.0, 20.0)):
        assert np.max(np.roots(surface_zero_dynamics(PLANT, lam, lam0, rho)).real) > 400.0


@pytest.mark.parametrize('rho', [0.2995, 0.9])
def test_a_weight_below_c_over_d_makes_them_stable(rho):
    for lam, lam0 in ((10.0, 0.0), (8.0, 3.0 * rho), (30.0, 20.0 * rho)):
        roots = np.roots(surface_zero_dynamics(PLANT, lam, lam0, rho))
        assert np.all(roots.real <= 1e-9)
    # Routh-Hurwitz: lambda0 beyond rho lambda is unstable again.
    assert np.max(np.roots(surface_zero_dynamics(PLANT, 10.0, 10.5 * rho, rho)).real) > 0.0


def test_the_config_file_holds_the_derived_gains():
    paper = PlantParams.load()
    derived = {name: study.derived_gains(paper, plant, MOTOR.stall_torque_nm)
               for name, plant in study.readings(PLANT).items()}
    params = load_parameters(QUBE_FILES, 'controller')
    assert params['dual_ann.arm_rate_weight'] == pytest.approx(derived['rod_end']['rho'],
                                                               rel=1e-3)
    assert params['moreno.arm_rate_weight'] == params['dual_ann.arm_rate_weight']
    assert params['dual_ann.torque_scale'] == pytest.approx(
        derived['rod_end']['torque_scale'], rel=2e-2)
    assert params['lqr.r_weight'] == pytest.approx(derived['courseware']['lqr_r_weight'])
    assert params['max_torque_nm'] == pytest.approx(MOTOR.stall_torque_nm)
    # rho* does not depend on the arm inertia; s* does.
    assert derived['rod_end']['rho'] == derived['courseware']['rho']
    assert derived['courseware']['torque_scale'] == pytest.approx(0.00505, rel=1e-2)


def run_on_qube(name, plant, files=QUBE_FILES):
    """Return the SimResult of ``name`` (gains from ``files``) on ``plant``, from 30 deg."""
    return study.qube_run(plant, name, {}, files=files)[0]


def test_the_printed_dual_ann_falls_on_the_qube():
    result = run_on_qube('dual_ann', PLANT, files=('controller.yaml',))
    assert result.fell and result.fall_time_s < 0.5


@pytest.mark.parametrize('reading', ['courseware', 'rod_end'])
@pytest.mark.parametrize('name', ['dual_ann', 'shl'])
def test_the_qube_gains_balance_both_readings(name, reading):
    plant = study.readings(PLANT)[reading]
    result = run_on_qube(name, plant)
    assert not result.fell
    late = result.t >= 5.0
    assert np.max(np.abs(np.degrees(result.q1[late]))) < 0.5
    assert np.max(np.abs(result.u)) <= MOTOR.stall_torque_nm * 1.1  # 10 V, back-EMF aside
    tv = np.sum(np.abs(np.diff(result.u)))
    assert tv < 10.0, 'chattering at the voltage limit'


def test_lqr_with_the_qube_weight_balances_without_chattering():
    result = run_on_qube('lqr', PLANT)
    assert not result.fell
    assert np.sum(np.abs(np.diff(result.u))) < 1.0
    printed = run_on_qube('lqr', PLANT, files=('controller.yaml',))
    assert not printed.fell  # the paper's weights balance too, at the limit, chattering
    assert np.sum(np.abs(np.diff(printed.u))) > 100.0


@pytest.mark.simulation
def test_the_study_reports_every_form(tmp_path):
    results = study.run_qube(str(tmp_path), controllers=('dual_ann', 'sicard'),
                             scales=(0.011,), figures=False, stream=io.StringIO())
    forms = {(r['reading'], r['controller'], r['form']): r for r in results['runs']}
    assert forms[('courseware', 'dual_ann', 'printed')]['fell']
    assert forms[('courseware', 'dual_ann', 'printed')]['zero_dynamics']['max_real'] > 400.0
    assert forms[('courseware', 'dual_ann', 'surface + scale')]['balanced']
    assert forms[('rod_end', 'dual_ann', 'surface + scale')]['balanced']
    assert not forms[('courseware', 'sicard', 'surface')]['balanced']
    report = (tmp_path / 'report.md').read_text()
    assert '| courseware | dual_ann | printed | fell at' in report
    assert (tmp_path / 'results.json').exists()


def test_rod_end_reading_is_four_times_the_arm_inertia():
    rod = study.readings(PLANT)['rod_end']
    assert rod.arm_inertia_kgm2 == pytest.approx(MR * LR ** 2 / 3.0, rel=1e-4)
    assert rod == replace(PLANT, arm_inertia_kgm2=rod.arm_inertia_kgm2)


def linear_part_is_stable(plant, rho, scale, kv=1.0, lam=10.0):
    """
    Return whether u = s Kv r (the dual ANN at zero weights) stabilises the linearisation.

    Up to the arm's angle: r has none in it (lambda0 = 0), so one eigenvalue stays at 0.
    """
    from furuta_ros.core.plant import linearize_upright
    a, b = linearize_upright(plant)
    # The corrected sign: u = -s Kv r, r = -(rho dq0 + dq1 + lambda q1).
    gain = scale * kv * np.array([[0.0, lam, rho, 1.0]])
    return np.max(np.linalg.eigvals(a + b @ gain).real) < 1e-9


def test_no_scale_of_the_printed_linear_part_stabilises_the_qube():
    scales = np.logspace(-6, 1, 141)
    assert not any(linear_part_is_stable(PLANT, 1.0, s) for s in scales)
    assert any(linear_part_is_stable(PLANT, 0.2995, s) for s in scales)
    # On the paper's plant the printed one is stable as it is.
    assert linear_part_is_stable(PlantParams.load(), 1.0, 1.0)
