"""Excitation signals and laws: bounded, deterministic, and within the robot's limits."""

import math

from furuta_ros.core.controllers import load_controller, make_dithered, make_excitation
from furuta_ros.core.excitation import Dithered, ExcitationLaw, PRBS_ORDER, Signal
from furuta_ros.core.params import ParameterError
from furuta_ros.core.plant import PlantParams
from furuta_ros.core.simulate import Scenario, simulate
import numpy as np
import pytest

pytestmark = pytest.mark.unit

HANGING = (0.0, math.pi, 0.0, 0.0)


def samples(signal, seconds=40.0, h=1e-3):
    return np.array([signal.at(t) for t in np.arange(0.0, seconds, h)])


@pytest.mark.parametrize('kind', ['multisine', 'chirp', 'prbs'])
def test_every_signal_has_unit_peak_at_most(kind):
    values = samples(Signal(kind, 0.2, 5.0, 10.0, 12, seed=3))
    assert np.max(np.abs(values)) <= 1.0
    assert np.max(np.abs(values)) > 0.7  # and uses its range


def test_the_multisine_is_periodic_in_its_harmonics():
    signal = Signal('multisine', 0.2, 5.0, 10.0, 12)
    harmonics = signal.harmonics()
    assert len(harmonics) == 12
    assert harmonics == pytest.approx(np.round(harmonics * 10.0) / 10.0)  # of 1 / 10 s
    assert harmonics[0] == pytest.approx(0.2) and harmonics[-1] == pytest.approx(5.0)
    t = np.arange(0.0, 10.0, 1e-3)
    assert [signal.at(x) for x in t] == pytest.approx([signal.at(x + 10.0) for x in t],
                                                      abs=1e-9)


def test_the_prbs_is_the_maximal_length_sequence():
    """One period of 2^9 - 1 bits with one more +1 than -1, each held 1 / f_max."""
    signal = Signal('prbs', 0.2, 10.0)
    bits = [signal.at((k + 0.5) / 10.0) for k in range(2 ** PRBS_ORDER - 1)]
    assert sorted(set(bits)) == [-1.0, 1.0]
    assert bits.count(1.0) == 2 ** (PRBS_ORDER - 1)
    again = [signal.at((k + 0.5 + 511) / 10.0) for k in range(511)]
    assert bits == again
    assert signal.at(0.05) == signal.at(0.09)  # held within a bit


def test_a_chirp_sweeps_its_band():
    signal = Signal('chirp', 1.0, 4.0, 20.0)
    values = samples(signal, 20.0)
    crossings = np.flatnonzero(np.diff(np.sign(values)) != 0) * 1e-3
    early = crossings[crossings < 2.0]
    late = crossings[crossings > 18.0]
    # Zero crossings come at twice the frequency: about 1 Hz at the start, 4 at the end.
    assert 1.8 / 2.0 * 2 <= len(early) <= 2.6 * 2
    assert np.median(np.diff(late)) == pytest.approx(1.0 / (2.0 * 3.85), rel=0.05)


def test_bad_signal_settings_are_refused():
    for kwargs in ({'kind': 'noise'}, {'f_min_hz': 5.0, 'f_max_hz': 1.0},
                   {'period_s': 0.0}, {'components': 0}):
        with pytest.raises(ValueError):
            Signal(**kwargs)


def run(law, plant_files=('plant_pendulum_length.yaml', 'friction_adams.yaml'), seconds=20.0,
        start=HANGING, substeps=1):
    scenario = Scenario(name='excite', duration_s=seconds, initial_state=start,
                        fall_limit_rad=math.inf, plant_files=plant_files, substeps=substeps)
    return simulate(scenario.plant(), law, scenario)


def test_the_torque_stays_within_the_amplitude_and_ramps_in():
    law = ExcitationLaw(1e-3, Signal('prbs', 0.2, 5.0), 1.5, ramp_s=1.0)
    result = run(law)
    assert np.max(np.abs(result.u)) <= 1.5 + 1e-12
    assert np.max(np.abs(result.u[result.t < 0.5])) <= 0.75 + 1e-12
    assert np.max(np.abs(result.u)) > 1.4


def test_the_signal_pauses_beyond_a_limit_and_resumes_inside_it():
    """A swing limit of 0.3 rad: paused beyond it, resumed once back inside 0.8 of it."""
    law = ExcitationLaw(1e-3, Signal('multisine', 0.2, 2.0, 10.0), 2.0, swing_limit_rad=0.3,
                        arm_kp_nm_per_rad=1.0, arm_kd_nms_per_rad=0.5, ramp_s=0.0)
    result = run(law)
    swing = np.abs(np.remainder(result.state[:, 1], 2.0 * math.pi) - math.pi)
    paused = result.signals['paused'] > 0.0
    assert law.pauses >= 2
    # The pause begins at the first state beyond the limit and ends inside 0.8 of it.
    began = np.flatnonzero(np.diff(paused.astype(int)) == 1) + 1
    ended = np.flatnonzero(np.diff(paused.astype(int)) == -1) + 1
    assert np.all(swing[began] > 0.3) and np.all(swing[began - 1] <= 0.3)
    assert np.all(swing[ended] < 0.24)
    assert np.all(result.signals['excitation_nm'][paused] == 0.0)
    # Paused, only the centring acts: the arm is brought back, the swing dies down.
    assert np.max(swing) < 0.6


def test_the_arm_limit_pauses_the_signal_and_the_centring_returns_the_arm():
    law = ExcitationLaw(1e-3, Signal('prbs', 0.1, 1.0), 2.0, arm_limit_rad=0.5,
                        arm_kp_nm_per_rad=2.0, arm_kd_nms_per_rad=1.0)
    result = run(law, seconds=30.0)
    assert law.pauses >= 1
    assert np.max(np.abs(result.state[:, 0])) < 1.0


def test_no_signal_and_no_centring_is_a_free_oscillation():
    law = ExcitationLaw(1e-3, Signal('none'), 1.0)
    result = run(law, seconds=5.0, start=(0.0, math.pi - 0.5, 0.0, 0.0))
    assert np.all(result.u == 0.0)
    assert np.max(result.state[:, 1]) > math.pi + 0.2  # it swings through hanging


def test_rests_give_exactly_zero_torque_centring_included():
    """drive_s of excitation, then rest_s of 0 N m: the motor coasts."""
    law = ExcitationLaw(1e-3, Signal('multisine', 0.2, 5.0, 10.0), 0.5, arm_kp_nm_per_rad=1.0,
                        arm_kd_nms_per_rad=0.1, ramp_s=0.0, rest_s=1.0, drive_s=2.0)
    result = run(law, seconds=9.0)
    resting = (result.t % 3.0) >= 2.0
    assert np.all(result.u[resting] == 0.0)
    assert np.mean(result.u[~resting] != 0.0) > 0.99
    assert np.mean(resting) == pytest.approx(1.0 / 3.0, abs=0.01)
    with pytest.raises(ValueError, match='rest_s'):
        ExcitationLaw(1e-3, Signal('multisine'), 0.5, rest_s=-1.0)


def test_steps_add_a_prbs_of_their_bits_to_the_signal_and_rest_with_it():
    """excitation.steps_nm: the robot's PRBS of 20 ms bits on the multisine, off in rests."""
    law = make_excitation({'excitation.signal': 'multisine', 'excitation.amplitude_nm': 0.08,
                           'excitation.ramp_s': 0.0, 'excitation.rest_s': 1.0,
                           'excitation.drive_s': 3.0, 'excitation.steps_nm': 0.1,
                           'excitation.steps_bit_s': 0.02}, 1e-3, 1.0)
    alone = make_excitation({'excitation.signal': 'multisine', 'excitation.amplitude_nm': 0.08,
                             'excitation.ramp_s': 0.0, 'excitation.rest_s': 1.0,
                             'excitation.drive_s': 3.0}, 1e-3, 1.0)
    t = np.arange(0.0, 8.0, 1e-3)
    added = np.array([law.step(x, *HANGING) - alone.step(x, *HANGING) for x in t])
    driving = (t % 4.0) < 3.0 - 1e-9
    assert np.all(added[~driving] == 0.0)
    assert np.abs(added[driving]) == pytest.approx(0.1)  # +-steps_nm
    changes = np.flatnonzero(np.abs(np.diff(added[driving][:2900])) > 0.1) + 1
    off = np.minimum(changes % 20, 20 - changes % 20)  # a float stamp may land a sample early
    assert np.all(off <= 1) and len(changes) > 30  # bits of 20 ms, both signs
    for bad in ({'excitation.steps_nm': -0.1}, {'excitation.steps_bit_s': 1e-4}):
        with pytest.raises(ParameterError):
            make_excitation(bad, 1e-3, 4.0)


def test_the_signal_follows_the_stamps_not_the_calls():
    """Plant time: two laws fed the same stamps agree, whatever the first stamp is."""
    a = ExcitationLaw(1e-3, Signal('multisine'), 1.0, ramp_s=0.0)
    b = ExcitationLaw(1e-3, Signal('multisine'), 1.0, ramp_s=0.0)
    first = [a.step(k * 1e-3, 0.0, math.pi, 0.0, 0.0) for k in range(100)]
    second = [b.step(7.0 + k * 1e-3, 0.0, math.pi, 0.0, 0.0) for k in range(100)]
    assert first == pytest.approx(second, abs=1e-12)
    assert first[50] == pytest.approx(Signal('multisine').at(0.05))


def test_dither_adds_to_the_balance_controllers_command():
    plant = PlantParams.load()
    signal = Signal('multisine', 0.5, 5.0, 10.0)
    alone = load_controller('lqr', 1e-3, plant)
    dithered = Dithered(load_controller('lqr', 1e-3, plant), signal, 0.2)
    state = (0.01, 0.05, 0.0, 0.1)
    for k in range(50):
        t = k * 1e-3
        assert dithered.step(t, *state) == pytest.approx(alone.step(t, *state)
                                                         + 0.2 * signal.at(t))
    assert dithered.signal_names[-1] == 'dither_nm'
    result = run(dithered, plant_files=('plant_pendulum_length.yaml',), seconds=5.0,
                 start=(0.0, 0.1, 0.0, 0.0))
    assert not result.fell and np.max(np.abs(result.state[:, 1])) < 0.2  # still balances


def test_the_parameters_build_the_laws_and_refuse_nonsense():
    law = make_excitation({'excitation.signal': 'chirp', 'excitation.amplitude_nm': 0.3}, 1e-3,
                          4.0)
    assert law.signal.kind == 'chirp' and law.amplitude_nm == 0.3 and law.max_torque_nm == 4.0
    balance = load_controller('lqr', 1e-3, PlantParams.load())
    assert make_dithered(balance, {}).balance is balance
    for bad in ({'excitation.signal': 'noise'}, {'excitation.amplitude_nm': -1.0},
                {'excitation.f_min_hz': 9.0}, {'excitation.swing_limit_rad': 4.0},
                {'excitation.typo': 1.0}):
        with pytest.raises(ParameterError):
            make_excitation(bad, 1e-3, 4.0)
