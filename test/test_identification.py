"""`furuta-ros identify`: bags of a plant it has not seen into that plant, or a clear refusal."""

from dataclasses import replace
import json
import math

from furuta_ros.analysis.identification import identify
from furuta_ros.bag.writer import BagWriter
from furuta_ros.cli import main as cli_main
from furuta_ros.core.batch import draw_plants
from furuta_ros.core.excitation import ExcitationLaw, Signal
from furuta_ros.core.identify import IdentificationError
from furuta_ros.core.plant import FrictionParams, PlantParams
from furuta_ros.core.simulate import Scenario, simulate
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.simulation

HANGING = (0.0, math.pi, 0.0, 0.0)


def unseen_plant(seed=5):
    """Return a plant drawn +-20 % about the paper's, with friction: no config file has it."""
    plant = draw_plants(PlantParams.load(), 1, seed)[0]
    return replace(plant, friction=FrictionParams((0.01, 0.004), (0.004, 0.0008),
                                                  (0.004, 0.0008), (0.05, 0.05)))


def excitation_run(plant, seconds=40.0, amplitude_nm=2.0, signal='multisine', max_torque=4.0):
    law = ExcitationLaw(1e-3, Signal(signal, 0.2, 5.0, 10.0), amplitude_nm, 2.0 * math.pi,
                        2.5, 1.0, 0.2, max_torque_nm=max_torque)
    return simulate(plant, law, Scenario(duration_s=seconds, initial_state=HANGING,
                                         fall_limit_rad=math.inf))


def write_bag(path, t, state, effort, commands=None, custom=None, motor=None):
    """
    Write /joint_states as the plant node publishes it (wrapped q1), and the commands.

    ``motor``: each state's /hardware_driver/motor data (stamp, duty, supply, device time),
    or None for a state without one, as hardware_driver publishes them after each state.
    """
    writer = BagWriter(str(path), custom_data=custom or {})
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    if commands is not None:
        writer.add_topic('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray')
    if motor is not None:
        writer.add_topic('/hardware_driver/motor', 'std_msgs/msg/Float64MultiArray')
    for k, stamp in enumerate(t):
        ns = int(round(stamp * 1e9))
        msg = JointState(name=['arm_joint', 'pendulum_joint'])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10 ** 9)
        q1 = math.remainder(state[k, 1], 2.0 * math.pi)
        msg.position = [float(state[k, 0]), q1]
        msg.velocity = [float(state[k, 2]), float(state[k, 3])]
        msg.effort = [float(effort[k]), 0.0]
        writer.write('/joint_states', serialize_message(msg), ns)
        if commands is not None and k < len(commands):
            writer.write('/effort_controller/commands',
                         serialize_message(Float64MultiArray(data=[float(commands[k])])), ns + 1)
        if motor is not None and motor[k] is not None:
            writer.write('/hardware_driver/motor', serialize_message(
                Float64MultiArray(data=[float(v) for v in motor[k]])), ns + 2)
    writer.close()
    return str(path)


def effort_of(result):
    return np.r_[0.0, result.u[:-1]]  # /joint_states' effort: the period that ended there


def truth(plant):
    f = plant.friction
    return np.array(list(plant.k) + [f.viscous_nms_per_rad[0], f.coulomb_dynamic_nm[0],
                                     f.viscous_nms_per_rad[1], f.coulomb_dynamic_nm[1]])


def test_identify_returns_an_unseen_plant_and_beats_the_nominal_on_held_out_data(tmp_path):
    plant = unseen_plant()
    result = excitation_run(plant)
    bag = write_bag(tmp_path / 'bag', result.t, result.state, effort_of(result),
                    custom={'reading': 'pendulum_length'})
    out = tmp_path / 'out'
    assert cli_main(['identify', bag, '--out', str(out), '--bootstrap', '50']) == 0
    results = json.loads((out / 'identification.json').read_text())
    names = list(results['parameters'])
    estimate = np.array([results['parameters'][n]['value'] for n in names[:9]])
    expected = truth(plant)
    assert estimate[:5] == pytest.approx(expected[:5], rel=0.02)
    assert estimate[5:] == pytest.approx(expected[5:], rel=0.1)
    assert results['validation']['verdict'] == 'better than nominal'
    assert results['nominal_files'] == ['plant_pendulum_length.yaml']
    held = results['validation']
    assert held['identified']['q1_rad'] < held['nominal']['q1_rad']
    assert results['held_out_segments'] and results['fit_segments']
    assert not set(results['held_out_segments']) & set(results['fit_segments'])
    # The plant file loads as every node and the offline simulator load a plant.
    loaded = PlantParams.load(str(out / 'plant_identified.yaml'))
    assert loaded.k == pytest.approx(plant.k, rel=0.02)
    assert loaded.friction.viscous_nms_per_rad == pytest.approx(
        plant.friction.viscous_nms_per_rad, rel=0.1)
    for name in names:
        low, high = results['parameters'][name]['interval_95']
        assert low <= results['parameters'][name]['value'] <= high
    assert (out / 'report.md').read_text().count('|') > 50
    assert (out / 'replay.png').stat().st_size > 10000


def test_bad_bags_say_what_is_not_identifiable(tmp_path):
    plant = unseen_plant()
    result = excitation_run(plant, seconds=12.0)
    t, state, effort = result.t, result.state, effort_of(result)
    short = write_bag(tmp_path / 'short', t[:3000], state[:3000], effort[:3000])
    with pytest.raises(IdentificationError, match=r'3\.00 s of states.*at least 8 s'):
        identify([short], str(tmp_path / 'out'))
    still = write_bag(tmp_path / 'still', t, state, np.zeros_like(effort))
    with pytest.raises(IdentificationError, match='zero throughout.*ratios'):
        identify([still], str(tmp_path / 'out'))
    hanging = np.tile(HANGING, (len(t), 1))
    unmoved = write_bag(tmp_path / 'unmoved', t, hanging, effort)
    with pytest.raises(IdentificationError, match='pendulum moved 0 rad'):
        identify([unmoved], str(tmp_path / 'out'))
    # Saturated: the law asked for 2 N m, the limit applied 0.5.
    clipped = excitation_run(plant, seconds=12.0, max_torque=0.5)
    wanted = clipped.signals['excitation_nm'] - 1.0 * clipped.state[:, 0] - 0.2 * clipped.state[
        :, 2]
    saturated = write_bag(tmp_path / 'saturated', clipped.t, clipped.state, effort_of(clipped),
                          commands=wanted)
    with pytest.raises(IdentificationError, match='saturated'):
        identify([saturated], str(tmp_path / 'out'))
    assert cli_main(['identify', short, '--out', str(tmp_path / 'out')]) == 2


def test_a_last_state_without_its_motor_message_is_left_out_and_one_lost_earlier_refused(
        tmp_path):
    """
    The driver publishes a state, then its motor message: a recorder stopped between the two.

    The record ends one state earlier; a motor message lost in the middle leaves that
    period's volts unknown, and the bag is refused with the count.
    """
    from furuta_ros.analysis.identification import read_record
    result = excitation_run(unseen_plant(), seconds=10.0)
    t, state, effort = result.t, result.state, effort_of(result)
    duty = np.clip(effort / 4.0, -1.0, 1.0)
    rows = [(stamp, d, 12.0, 1000.0 + stamp) for stamp, d in zip(t, duty)]
    cut = write_bag(tmp_path / 'cut', t, state, effort, motor=rows[:-1] + [None])
    record = read_record(cut)
    assert len(record.t_s) == len(record.volts) == len(t) - 1
    assert record.volts == pytest.approx(12.0 * duty[:-1])
    assert record.t_s == pytest.approx(t[:-1] - t[0], abs=1e-6)  # the device's clock
    lost = write_bag(tmp_path / 'lost', t, state, effort,
                     motor=rows[:5000] + [None] + rows[5001:])
    with pytest.raises(IdentificationError, match=r'1 of 10001 states have no .*motor message'):
        read_record(lost)


def write_plant(plant, path):
    """Write ``plant`` as a /** parameter file, as config/plant_*.yaml are."""
    f = plant.friction
    pair = (lambda values: f'[{values[0]!r}, {values[1]!r}]')
    path.write_text('\n'.join([
        '/**:', '  ros__parameters:', '    plant:', '      reading: drawn',
        *[f'      {name}: {getattr(plant, name)!r}' for name in (
            'arm_mass_kg', 'arm_length_m', 'arm_inertia_kgm2', 'pendulum_mass_kg',
            'pendulum_com_m', 'pendulum_inertia_kgm2', 'gravity_mps2')],
        '    friction:', '      enabled: true',
        f'      viscous_nms_per_rad: {pair(f.viscous_nms_per_rad)}',
        f'      coulomb_static_nm: {pair(f.coulomb_static_nm)}',
        f'      coulomb_dynamic_nm: {pair(f.coulomb_dynamic_nm)}',
        f'      stiction_velocity_radps: {pair(f.stiction_velocity_radps)}']) + '\n')
    return str(path)


@pytest.mark.graph
def test_an_excitation_recorded_through_the_graph_identifies_its_plant(tmp_path):
    """The issue's done-when: the scenario through the nodes, recorded, identified, replayed."""
    from furuta_ros.tools.run import run_scenario
    from .graph_helpers import next_domain
    plant = unseen_plant(seed=11)
    plant_file = write_plant(plant, tmp_path / 'plant_drawn.yaml')
    bag = tmp_path / 'excitation'
    run = run_scenario('excitation', mode='lockstep', duration_s=20.0, domain_id=next_domain(),
                       record=str(bag), plant_file=plant_file)
    assert run.states == 20001 and set(run.exit_codes.values()) == {0}, run.exit_codes
    assert run.controller_mode == 'excitation'  # reported as excited, not judged as a balance
    results = identify([str(bag)], str(tmp_path / 'out'), bootstrap=50, figures=False)
    estimate = np.array([results['parameters'][n]['value'] for n in list(results['parameters'])
                         [:9]])
    expected = truth(plant)
    assert estimate[:5] == pytest.approx(expected[:5], rel=0.02)
    assert estimate[5:] == pytest.approx(expected[5:], rel=0.1)
    # The bag names the run's reading (pendulum_length): the nominal, not the drawn plant.
    assert results['nominal_files'] == ['plant_pendulum_length.yaml']
    assert results['validation']['verdict'] == 'better than nominal'
    # And the identified plant runs through the graph in its turn.
    again = run_scenario('nominal', mode='lockstep', duration_s=2.0, domain_id=next_domain(),
                         plant_file=str(tmp_path / 'out' / 'plant_identified.yaml'))
    assert not again.fell and set(again.exit_codes.values()) == {0}


def test_the_replay_verdict_calls_a_tie_a_tie():
    from furuta_ros.analysis.identification import _verdict
    row = (lambda q0, q1: {'q0_rad': q0, 'q1_rad': q1})
    assert _verdict({'identified': row(1.0, 1.0), 'nominal': row(2.0, 2.0)}) == (
        'better than nominal')
    assert _verdict({'identified': row(1.0000001, 1.0), 'nominal': row(1.0, 1.0)}).startswith(
        'as good as nominal')
    assert _verdict({'identified': row(2.0, 2.0), 'nominal': row(1.0, 1.0)}) == (
        'WORSE than nominal')
    assert _verdict({'identified': row(None, 1.0), 'nominal': row(1.0, 1.0)}) == (
        'WORSE than nominal')  # a replay that diverged
