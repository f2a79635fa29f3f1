"""
``furuta-ros identify``: excitation bags into an identified plant, its intervals and a replay.

Each bag's /joint_states (furuta_ros.analysis.bags: angles, and in effort the torques applied
over each period) is cut into blocks; every fourth block is held out of the fit. On the rest,
the linear start (core.identify) and the output-error refinement (core.refine) give the base
parameters of eq. (1) and each joint's friction, with intervals. The held-out blocks are
replayed through the identified plant and through the nominal one, window by window from the
recorded states, and their errors compared.

Writes, into the output directory:

- ``plant_identified.yaml``: a parameter file in the form of ``config/plant_*.yaml``, for every
  node and the offline simulator (``furuta-ros run --plant``);
- ``identification.json``: estimates, intervals, correlation, fit statistics, the bags and
  segments used and held out, the replay's errors;
- ``report.md`` and its figures.
"""

from dataclasses import dataclass
import datetime
import json
import math
import os
import sys
from typing import Optional, Sequence

import numpy as np

from .bags import find_bags, load_bag
from ..bag.reader import BagError, BagReader
from ..core import refine
from ..core.contract import COMMAND_TOPIC, MOTOR_FIELDS, MOTOR_TOPIC
from ..core.identify import BASE_PARAMETERS, IdentificationError, physical
from ..core.motor import MotorParams
from ..core.params import config_path, ParameterError
from ..core.plant import check_step, DEFAULT_PLANT_FILE, FrictionParams, PlantParams

# Every HOLDOUT_EVERY-th block of BLOCK_S is held out of the fit, for the replay.
BLOCK_S = 5.0
HOLDOUT_EVERY = 4
# A record is split where its stamps jump by more than GAP_PERIODS median periods; pieces
# shorter than MIN_PIECE_S are left out.
GAP_PERIODS = 5
MIN_PIECE_S = 1.0
# The shortest record the fit takes: its windows need room, and a few seconds of excitation.
MIN_SECONDS = 8.0
# The replay's windows (each from the recorded state at its start).
REPLAY_WINDOW_S = 0.5
# The torque must move: below this RMS over the record, the arm row determines nothing.
MIN_TORQUE_RMS_NM = 1e-6
# A record whose commanded torque exceeds what was applied in this share of its samples was
# clipped: the applied torque there is the limit, and the law that asked for more is unseen.
MAX_CLIPPED_SHARE = 0.2
# A driver's record with its motor driven in fewer states shows no excitation (the driver's
# safety held zero torque: a latched fault, a closed gate).
MIN_DRIVEN_SHARE = 0.2
# What counts as clipped: the applied torque within 2 % of its largest, the command 10 % above.
CEILING_FRACTION = 0.98
CLIP_MARGIN = 1.1
# Replay errors within this fraction of each other are a tie: a plant identified as the
# nominal one replays it to the 7th digit, not better.
TIE = 0.01
# The firmware's micros() is a uint32 (hardware.protocol.STAMP_WRAP).
DEVICE_CLOCK_WRAP_S = 2 ** 32 * 1e-6
# A fit through the motor starts each friction level at least this fraction of e (N m).
MOTOR_START_FLOOR = 1e-3
# States at a record's end that may lack their MOTOR_TOPIC message (_motor_volts).
UNPAIRED_TAIL = 10
# The motor a driver's record is fitted through unless --motor names another.
MOTOR_FILE = 'motor_armandpl.yaml'
# Through the motor each joint's static Coulomb level is its dynamic one: a static level above
# the dynamic one falls off with speed, a negative damping that the winding's lag turns into a
# growing 34 Hz oscillation of the model's arm (docs/identification.md), where the fit then
# stalls. Upstream's robot model has none (furuta/robot.py line 119 lists f_s, unused).
STATIC_TIED = {'static_arm': 'coulomb_arm', 'static_pendulum': 'coulomb_pendulum'}
# Two-sided 95 % interval of a normal estimate.
Z95 = 1.959964


@dataclass
class Record:
    """One bag, as the fit sees it."""

    bag: str
    t_s: np.ndarray
    q: np.ndarray  # (N, 2), the pendulum angle unwrapped (the contract wraps it)
    velocity: np.ndarray  # (N, 2) as recorded
    tau0: np.ndarray
    tau1: np.ndarray
    custom: dict
    volts: Optional[np.ndarray] = None  # a driver's duty times supply, per state's period


def read_record(bag: str) -> Record:
    """Read a bag's state stream into a Record; IdentificationError for what it lacks."""
    run = load_bag(bag)
    if len(run.t) < 2:
        raise IdentificationError(f'{bag}: {len(run.t)} state(s): nothing to identify')
    volts, device_t, paired = _motor_volts(bag, run)
    kept = slice(0, paired)  # the states with their volts: all, or all but an unpaired tail
    q = run.state[kept, :2].copy()
    q[:, 1] = np.unwrap(q[:, 1])
    record = Record(bag, run.t[kept] if device_t is None else device_t, q,
                    run.state[kept, 2:].copy(), run.applied[kept, 0].copy(),
                    run.applied[kept, 1].copy(), run.custom, volts)
    _check_excitation(record, run)
    return record


def _motor_volts(bag, run):
    """
    Return (volts over each state's period, the device's times, the states they cover).

    From MOTOR_TOPIC; (None, None, all states) without it. Each message names its state by
    stamp (``data[0]``, s). The driver publishes a state and then its message, so a recorder
    stopped (Ctrl-C) between the two keeps the last state alone: up to UNPAIRED_TAIL states
    at the end without one are left out of the record. A state without one anywhere else (a
    message lost) makes the volts unknown there, and the record is refused: its volts are its
    input. The times are the device's clock at each measurement (``data[3]``), from the first
    state on, unwrapped: the host's stamps are the answers' arrivals, which the link's
    latency jitters by a fraction of a period, and through the motor the fit's torque is the
    small difference of the drive and the back-EMF, which a step's wrong length spoils.
    """
    if not run.counts.get(MOTOR_TOPIC):
        return None, None, len(run.t)
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray
    with BagReader(bag) as reader:
        rows = [deserialize_message(p, Float64MultiArray).data
                for p in reader.payloads(MOTOR_TOPIC)]
    rows = np.array([r for r in rows if len(r) == len(MOTOR_FIELDS)], dtype=float)
    if not len(rows):
        raise IdentificationError(f'{bag}: no {MOTOR_TOPIC} message holds the '
                                  f'{len(MOTOR_FIELDS)} fields {", ".join(MOTOR_FIELDS)}')
    rows = rows[np.argsort(rows[:, 0], kind='stable')]
    stamps_s = run.start_ns * 1e-9 + run.t
    index = np.searchsorted(rows[:, 0], stamps_s)
    lower, upper = (np.clip(index - 1, 0, len(rows) - 1), np.clip(index, 0, len(rows) - 1))
    nearest = np.where(np.abs(rows[lower, 0] - stamps_s) <= np.abs(rows[upper, 0] - stamps_s),
                       lower, upper)
    paired_states = np.abs(rows[nearest, 0] - stamps_s) <= 1e-6
    paired = len(stamps_s) - int(np.argmax(paired_states[::-1])) if paired_states.any() else 0
    unpaired = int(np.sum(~paired_states))
    if unpaired > len(stamps_s) - paired or len(stamps_s) - paired > UNPAIRED_TAIL:
        raise IdentificationError(
            f'{bag}: {unpaired} of {len(stamps_s)} states have no {MOTOR_TOPIC} message of '
            'their stamp: the volts are unknown there (record without loss)')
    rows = rows[nearest[:paired]]
    device_s = np.unwrap(rows[:, 3], period=DEVICE_CLOCK_WRAP_S)
    if np.any(np.diff(device_s) <= 0.0):
        raise IdentificationError(f'{bag}: the device clock of {MOTOR_TOPIC} does not advance '
                                  'from state to state')
    return rows[:, 1] * rows[:, 2], device_s - device_s[0], paired


def _check_excitation(record, run):
    """Refuse, in one line, a record that determines nothing or shows the limit only."""
    duration = record.t_s[-1] - record.t_s[0]
    if duration < MIN_SECONDS:
        raise IdentificationError(f'{record.bag}: {duration:.2f} s of states; identification '
                                  f'needs at least {MIN_SECONDS:g} s of excitation')
    rms = float(np.sqrt(np.mean(record.tau0 ** 2)))
    if rms < MIN_TORQUE_RMS_NM:
        raise IdentificationError(
            f'{record.bag}: the arm torque is zero throughout (RMS {rms:.2g} N m): without a '
            'known torque the motion fixes only ratios of the parameters, not their scale '
            '(record an excitation: mode excitation, docs/identification.md)')
    if record.volts is not None and np.mean(record.volts != 0.0) < MIN_DRIVEN_SHARE:
        raise IdentificationError(
            f'{record.bag}: the motor was driven in {100 * np.mean(record.volts != 0.0):.1f} % '
            'of the states: the driver held zero duty (its faults on /diagnostics, its torque '
            'gate), so the record shows no excitation')
    swing = float(np.ptp(record.q[:, 1]))
    if swing < 0.05:
        raise IdentificationError(
            f'{record.bag}: the pendulum moved {swing:.3g} rad in all: b, d and e are not '
            'seen (excite harder or longer)')
    clipped = _clipped_share(record, run)
    if clipped is not None and clipped > MAX_CLIPPED_SHARE:
        raise IdentificationError(
            f'{record.bag}: the command exceeded the applied torque in {100 * clipped:.0f} % '
            f'of the states (saturated): lower excitation.amplitude_nm below the torque limit')


def _clipped_share(record, run):
    """Return the share of states whose applied torque fell short of the command, or None."""
    if not run.counts.get(COMMAND_TOPIC):
        return None
    with BagReader(record.bag) as reader:
        commands = np.array([_command_value(p) for p in reader.payloads(COMMAND_TOPIC)])
    applied = np.abs(record.tau0[1:])
    n = min(len(commands), len(applied))
    if n == 0:
        return None
    wanted, applied = np.abs(commands[:n]), applied[:n]
    # Clipped: the applied torque at its ceiling while the command asked for clearly more. A
    # driver's torque is its motor model's at the measured speed, and a realtime command may
    # pair with the state before or after: both differ from the command by a few per cent.
    at_ceiling = applied >= CEILING_FRACTION * np.max(applied)
    return float(np.mean(at_ceiling & (wanted > CLIP_MARGIN * applied + 1e-9)))


def _command_value(payload):
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray
    data = deserialize_message(payload, Float64MultiArray).data
    return float(data[0]) if len(data) else 0.0


def segments_of(record: Record):
    """
    Return (fit segments, held-out segments) of a record.

    The record is split at gaps of more than GAP_PERIODS median periods (lost states, a
    stall: a realtime record's stamps jitter, which the fit follows, but a gap is not
    simulated), stretches shorter than MIN_PIECE_S are left out, the rest is cut into blocks
    of about BLOCK_S, and every HOLDOUT_EVERY-th block is held out.
    """
    h = float(np.median(np.diff(record.t_s)))
    breaks = np.flatnonzero(np.diff(record.t_s) > GAP_PERIODS * h) + 1
    blocks = []
    for piece in np.split(np.arange(len(record.t_s)), breaks):
        duration = record.t_s[piece[-1]] - record.t_s[piece[0]]
        if duration < MIN_PIECE_S:
            continue
        blocks += np.array_split(piece, max(int(round(duration / BLOCK_S)), 1))
    if len(blocks) < 2:
        raise IdentificationError(f'{record.bag}: no two stretches of {MIN_PIECE_S:g} s '
                                  f'without a gap of {GAP_PERIODS} periods: nothing to fit '
                                  'and hold out')
    held_out = {k for k in range(len(blocks)) if k % HOLDOUT_EVERY == HOLDOUT_EVERY - 1}
    held_out = held_out or {len(blocks) - 1}  # fewer than HOLDOUT_EVERY blocks: the last
    fit, held = [], []
    for k, block in enumerate(blocks):
        segment = refine.Segment(record.t_s[block], record.q[block], record.tau0[block],
                                 record.tau1[block], f'{record.bag} [{record.t_s[block[0]]:.3f}, '
                                 f'{record.t_s[block[-1]]:.3f}] s',
                                 None if record.volts is None else record.volts[block])
        (held if k in held_out else fit).append(segment)
    return fit, held


def nominal_plant(records: Sequence[Record], files: Sequence[str] = ()) -> tuple:
    """Return (files, PlantParams) of the nominal plant: given, or named by the bags."""
    if not files:
        custom = records[0].custom
        reading = custom.get('reading')
        files = [f'plant_{reading}.yaml'] if reading else [DEFAULT_PLANT_FILE]
        # The driver's motor topic marks a robot's bag whoever recorded it (``ros2 run
        # furuta_ros recorder`` beside hardware.launch.py writes no mode).
        if custom.get('mode') == 'hardware' or records[0].volts is not None:
            files = ['plant_armandpl.yaml']
        if custom.get('friction') == 'true':
            files.append('friction_adams.yaml')
    files = [config_path(f) for f in files]
    return files, PlantParams.load(*files)


def model_stiction(nominal: PlantParams, start: np.ndarray, h_s: float,
                   given: Optional[Sequence[float]] = None, implicit: bool = False) -> tuple:
    """
    Return the model's stiction speeds: given, else the nominal plant's, made RK4-stable.

    The smooth Coulomb law rises by 1.5 static / v_s N m per rad/s: a v_s that small makes the
    model stiffer than an RK4 step of the record resolves (core.plant.check_step), and its
    windows diverge. Each joint's v_s is raised until the start's plant is stable at h_s.
    ``implicit``: the model takes friction linearly implicit (the fit through the motor,
    window_kernel.Kernel.motor_step), stable at any v_s: the nominal's as they are.
    """
    if given is not None:
        return tuple(float(v) for v in given)
    if implicit and nominal.friction is not None:
        return tuple(float(v) for v in nominal.friction.stiction_velocity_radps)
    friction = nominal.friction
    speeds = np.array(friction.stiction_velocity_radps if friction else (0.05, 0.05), float)
    theta = refine.base_from_coordinates(refine.coordinates_from_base(start))
    for _ in range(60):
        plant = refine.plant_of(theta, nominal, speeds)
        try:
            check_step(plant, h_s / 0.8)  # a margin below the stability bound
            break
        except ParameterError:  # too stiff
            speeds = speeds * 1.25
    return tuple(float(v) for v in speeds)


def motor_constants(motor: MotorParams) -> tuple:
    """Return (g, beta) of a motor: N m per volt, N m s per rad (refine.MotorModel)."""
    r, kt = motor.gear_ratio, motor.torque_constant_nm_per_a
    return (r * kt / motor.resistance_ohm,
            r * r * kt * motor.back_emf_constant_vs_per_rad / motor.resistance_ohm)


def motor_model(motor: MotorParams) -> refine.MotorModel:
    """Return the fit's model of ``motor``: its winding's L, with L / R at the fitted R."""
    return refine.MotorModel(motor.electrical_time_constant_s, motor.inductance_h)


def replay(plant: PlantParams, segments, window_s: float = REPLAY_WINDOW_S,
           motor: Optional[tuple] = None) -> dict:
    """
    Return the RMS error per state of ``plant`` replaying the segments' recorded input.

    Window by window, each from its initial state fitted for this plant (refine.fitted_states:
    the parameters held), as the fit does; angles against the record, rates against the
    record's smoothed derivative.
    ``motor``: (MotorModel, g, beta) to replay a driver's volts through, instead of the
    recorded torques.
    """
    windows = refine.cut_windows(segments, window_s, motor=motor[0] if motor else None)
    f = plant.friction or FrictionParams()
    theta = np.array(list(plant.k) + [f.viscous_nms_per_rad[0], f.coulomb_dynamic_nm[0],
                                      f.viscous_nms_per_rad[1], f.coulomb_dynamic_nm[1],
                                      f.coulomb_static_nm[0], f.coulomb_static_nm[1]]
                     + (list(motor[1:]) if motor else []))
    if motor:
        windows = windows.with_motor_start(*motor[1:])
    x0 = refine.fitted_states(windows, theta, f.stiction_velocity_radps)
    q, dq = windows.simulate(theta, f.stiction_velocity_radps, x0=x0, rates=True)
    measured_rate = np.gradient(windows.q, windows.h_s, axis=0)
    with np.errstate(all='ignore'):
        errors = [q[:, 0] - windows.q[:, 0], q[:, 1] - windows.q[:, 1],
                  dq[:, 0] - measured_rate[:, 0], dq[:, 1] - measured_rate[:, 1]]
        rms = [float(np.sqrt(np.mean(e * e))) for e in errors]
    names = ('q0_rad', 'q1_rad', 'dq0_radps', 'dq1_radps')
    return {'windows': windows.count, 'window_s': window_s,
            **{name: (value if math.isfinite(value) else None)
               for name, value in zip(names, rms)}}, (windows, q)


def identify(bags: Sequence[str], out_dir: str, nominal_files: Sequence[str] = (),
             stiction: Optional[Sequence[float]] = None, bootstrap: int = 200, seed: int = 0,
             figures: bool = True, motor_files: Sequence[str] = ()) -> dict:
    """
    Identify the plant of the bags at ``bags``; write the files; return the results.

    Bags with a driver's motor topic are fitted through the motor (``motor_files``, default
    MOTOR_FILE): the volts are the input, e is held at the nominal plant's as the scale, and
    the motor's gain and back-EMF give its Kt and R (``motor_identified.yaml``).
    """
    paths = [bag for path in bags for bag in find_bags(path)]
    records = [read_record(bag) for bag in paths]
    through_motor = _through_motor(records)
    fit_segments, held_segments = [], []
    for record in records:
        fit, held = segments_of(record)
        fit_segments += fit
        held_segments += held
    files, nominal = nominal_plant(records, nominal_files)
    h = fit_segments[0].h_s
    start = smoothing = motor = None
    if through_motor:
        motor_files = [config_path(f) for f in (motor_files or [MOTOR_FILE])]
        motor = MotorParams.load(*motor_files)
        model, g, beta = motor_model(motor), *motor_constants(motor)
        begin = _motor_start(nominal)
        speeds = model_stiction(nominal, np.array(begin), h, stiction, implicit=True)
        fit = refine.refine(fit_segments, begin + [g, beta], stiction_velocity_radps=speeds,
                            bootstrap=bootstrap, seed=seed, motor=model, fixed=('e',),
                            tied=STATIC_TIED)
        replayed = {'identified': (model, *fit.estimate[11:13]), 'nominal': (model, g, beta)}
    else:
        start, smoothing, _ = refine.choose_start(fit_segments, stiction_velocity_radps=(
            nominal.friction.stiction_velocity_radps if nominal.friction else (0.05, 0.05)))
        speeds = model_stiction(nominal, start.estimate, h, stiction)
        fit = refine.refine(fit_segments, start.estimate, stiction_velocity_radps=speeds,
                            bootstrap=bootstrap, seed=seed)
        replayed = {'identified': None, 'nominal': None}
    identified = refine.plant_of(fit.estimate, nominal, speeds)
    validation = {'identified': replay(identified, held_segments,
                                       motor=replayed['identified'])[0],
                  'nominal': replay(nominal, held_segments, motor=replayed['nominal'])[0]}
    results = _results(paths, records, fit_segments, held_segments, files, nominal, start,
                       smoothing, fit, identified, validation)
    os.makedirs(out_dir, exist_ok=True)
    if motor is not None:
        results['motor'] = _motor_results(fit, motor, motor_files, nominal)
        write_motor_file(results['motor'], results,
                         os.path.join(out_dir, 'motor_identified.yaml'))
    write_plant_file(identified, results, os.path.join(out_dir, 'plant_identified.yaml'))
    with open(os.path.join(out_dir, 'identification.json'), 'w', encoding='utf-8') as handle:
        json.dump(results, handle, indent=1)
    figure_files = (_figures(identified, nominal, held_segments, out_dir, replayed)
                    if figures else [])
    _write_report(results, figure_files, os.path.join(out_dir, 'report.md'))
    return results


def _through_motor(records):
    """Return whether the records hold a driver's volts (all of them, or none)."""
    holding = [r.volts is not None for r in records]
    if any(holding) and not all(holding):
        raise IdentificationError("some bags hold the motor's volts and some do not: identify "
                                  'the hardware bags and the simulator bags apart')
    return all(holding)


def _motor_start(nominal):
    """
    Return the start of a fit through the motor: the nominal plant, friction included.

    The linear start regresses the driver's efforts, the torques it asked for with the
    back-EMF of its own speed estimate: their error passes for arm inertia and friction
    (several times a, 20 times the arm's viscous friction on the emulated robot), and the
    output error from there ends in another minimum. Volts and motion fix the parameters
    only up to a common scale (every torque, the motor's included, times s moves nothing):
    e = m1 g l1, weighed and measured, sets it, and the fit holds it.
    """
    f = nominal.friction or FrictionParams()
    friction = np.array([f.viscous_nms_per_rad[0], f.coulomb_dynamic_nm[0],
                         f.viscous_nms_per_rad[1], f.coulomb_dynamic_nm[1],
                         f.coulomb_static_nm[0], f.coulomb_static_nm[1]])
    # Off the bound: a level that starts at exactly 0 held the whole fit at its start (the
    # trust region's steps shrank to nothing on the emulated robot).
    floor = MOTOR_START_FLOOR * nominal.k[4]
    return list(nominal.k) + list(np.maximum(friction, floor))


def _motor_results(fit, motor, motor_files, nominal):
    """
    Return the motor's identified constants: g, beta with their std, and Kt, R, L.

    With Ke = Kt (SI units), ``beta / g = r Kt`` and ``R = beta / g^2``; the winding's L is
    the motor file's (held, not fitted: the model's L / R follows the fitted R). Their std by
    the delta method from g and beta's covariance.
    """
    names = list(fit.names)
    i, j = names.index('motor_gain'), names.index('back_emf_damping')
    g, beta = float(fit.estimate[i]), float(fit.estimate[j])
    cov = fit.covariance[np.ix_([i, j], [i, j])]
    scale = np.diag([max(fit.std[i] / max(fit.jacobian_std[i], 1e-300), 1.0),
                     max(fit.std[j] / max(fit.jacobian_std[j], 1e-300), 1.0)])
    cov = scale @ cov @ scale  # the reported (larger) std's
    r = motor.gear_ratio
    kt, resistance = beta / (g * r), beta / (g * g)
    grad_kt = np.array([-beta / (g * g * r), 1.0 / (g * r)])
    grad_r = np.array([-2.0 * beta / g ** 3, 1.0 / (g * g)])

    def std(grad):
        return float(np.sqrt(max(grad @ cov @ grad, 0.0)))
    return {
        'gain_nm_per_v': {'value': g, 'std': float(np.sqrt(cov[0, 0]))},
        'back_emf_damping_nms_per_rad': {'value': beta, 'std': float(np.sqrt(cov[1, 1]))},
        'torque_constant_nm_per_a': {'value': kt, 'std': std(grad_kt)},
        'resistance_ohm': {'value': resistance, 'std': std(grad_r)},
        'inductance_h': motor.inductance_h,
        'gear_ratio': r, 'supply_v': motor.supply_v,
        'nominal_files': [os.path.basename(f) for f in motor_files],
        'nominal': {'gain_nm_per_v': motor_constants(motor)[0],
                    'back_emf_damping_nms_per_rad': motor_constants(motor)[1],
                    'torque_constant_nm_per_a': motor.torque_constant_nm_per_a,
                    'resistance_ohm': motor.resistance_ohm},
        'anchor': {'parameter': 'e', 'value': float(nominal.k[4]),
                   'why': 'volts fix the motion only up to a common scale of every torque: '
                          "e = m1 g l1 is held at the nominal plant's"},
    }


def write_motor_file(motor: dict, results: dict, path: str) -> None:
    """Write the identified motor as a parameter file in the form of config/motor_*.yaml."""
    kt = motor['torque_constant_nm_per_a']['value']
    _write_parameter_file(path, results, [
        'Kt and R from the fitted gain r Kt / R and back-EMF damping r^2 Kt Ke / R with',
        "Ke = Kt (SI units); the scale from e held at the nominal plant's; L keeps the",
        "nominal L / R (not fitted); gear ratio and supply are the nominal's ("
        + ', '.join(motor['nominal_files']) + ').'], {'motor': {
            'supply_v': motor['supply_v'],
            'resistance_ohm': motor['resistance_ohm']['value'],
            'gear_ratio': motor['gear_ratio'],
            'torque_constant_nm_per_a': kt, 'back_emf_constant_vs_per_rad': kt,
            'inductance_h': motor['inductance_h']}})


def _write_parameter_file(path, results, notes, sections):
    """
    Write a ``/**`` parameter file: a header naming the bags and ``notes``, then ``sections``.

    ``sections``: {section: {name: value}}; floats to 9 digits, pairs as [x, y]. A float
    keeps its point (0.0, 24.0): YAML reads 0 as an integer, which a double parameter refuses.
    """
    def text(value):
        if isinstance(value, (tuple, list)):
            return '[' + ', '.join(text(v) for v in value) + ']'
        if isinstance(value, bool):
            return str(value).lower()
        if not isinstance(value, float):
            return str(value)
        digits = f'{value:.9g}'
        return digits if any(c in digits for c in '.en') else digits + '.0'
    lines = [f'# Identified by furuta-ros identify on {results["created"]} from:',
             *[f'#   {bag}' for bag in results['bags']], *[f'# {note}' for note in notes],
             '/**:', '  ros__parameters:']
    for section, values in sections.items():
        lines.append(f'    {section}:')
        lines += [f'      {name}: {text(value)}' for name, value in values.items()]
    with open(path, 'w', encoding='utf-8') as handle:
        handle.write('\n'.join(lines) + '\n')


def _verdict(validation):
    """Return whether the identified model replays the held-out data better than nominal."""
    def score(row):
        values = [row[k] for k in ('q0_rad', 'q1_rad')]
        return math.inf if None in values else sum(values)
    identified, nominal = score(validation['identified']), score(validation['nominal'])
    if identified < (1.0 - TIE) * nominal:
        return 'better than nominal'
    if identified <= (1.0 + TIE) * nominal:
        return f'as good as nominal (within {100 * TIE:g} %)'
    return 'WORSE than nominal'


def _results(paths, records, fit_segments, held_segments, files, nominal, start, smoothing,
             fit, identified, validation):
    names = fit.names
    std = fit.std
    estimates = {name: {'value': float(v), 'std': float(s), 'jacobian_std': float(j),
                        'bootstrap_std': float(b),
                        'interval_95': [float(v - Z95 * s), float(v + Z95 * s)]}
                 for name, v, s, j, b in zip(names, fit.estimate, std, fit.jacobian_std,
                                             fit.bootstrap_std)}
    return {
        'created': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
        'bags': paths,
        'fit_segments': [s.source for s in fit_segments],
        'held_out_segments': [s.source for s in held_segments],
        'samples': int(sum(len(r.t_s) for r in records)),
        'nominal_files': [os.path.basename(f) for f in files],
        'parameters': estimates,
        'physical': {k: float(v) for k, v in physical(
            fit.as_dict(), nominal.gravity_mps2).items()},
        'correlation': {'names': list(names),
                        'matrix': np.round(fit.correlation, 4).tolist()},
        # Through the motor the fit starts from the nominal plant (_motor_start): None.
        'linear_start': None if start is None else {
            'smoothing_window': smoothing,
            'estimate': dict(zip(BASE_PARAMETERS, map(float, start.estimate)))},
        'fit': {'windows': fit.windows, 'window_s': fit.window_s,
                'evaluations': fit.iterations, 'rms_rad': list(fit.rms_rad),
                'stiction_velocity_radps': list(fit.stiction_velocity_radps)},
        'validation': {**validation, 'verdict': _verdict(validation)},
        'identified_plant': _plant_dict(identified),
        'nominal_plant': _plant_dict(nominal),
    }


def _plant_dict(plant):
    fields = ('arm_mass_kg', 'arm_length_m', 'arm_inertia_kgm2', 'pendulum_mass_kg',
              'pendulum_com_m', 'pendulum_inertia_kgm2', 'gravity_mps2')
    return {'k': list(plant.k), **{f: getattr(plant, f) for f in fields}}


def write_plant_file(plant: PlantParams, results: dict, path: str) -> None:
    """Write ``plant`` as a parameter file in the form of config/plant_*.yaml."""
    f = plant.friction
    _write_parameter_file(path, results, [
        'Base parameters a, b, c, d, e of eq. (1) and friction: identification.json (with',
        'their intervals). The arm mass enters eq. (1) only through I0 and is not',
        "identifiable: it is the nominal plant's (" + ', '.join(results['nominal_files']) + ').',
        "The stiction speeds are the model's, not identified."], {
        'plant': {'reading': 'identified',
                  **{name: float(getattr(plant, name)) for name in (
                      'arm_mass_kg', 'arm_length_m', 'arm_inertia_kgm2', 'pendulum_mass_kg',
                      'pendulum_com_m', 'pendulum_inertia_kgm2', 'gravity_mps2')}},
        'friction': {'enabled': True,
                     **{name: tuple(float(v) for v in getattr(f, name)) for name in (
                         'viscous_nms_per_rad', 'coulomb_static_nm', 'coulomb_dynamic_nm',
                         'stiction_velocity_radps')}}})


def _figures(identified, nominal, held_segments, out_dir, replayed):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    _, (windows, q_id) = replay(identified, held_segments, motor=replayed['identified'])
    _, (_, q_nom) = replay(nominal, held_segments, motor=replayed['nominal'])
    shown = min(windows.count, 6)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    t = np.arange(windows.q.shape[0]) * windows.h_s
    for j, (ax, label) in enumerate(zip(axes, ('q0 (rad)', 'q1 (rad)'))):
        for w in range(shown):
            offset = w * (t[-1] + 0.05)
            ax.plot(t + offset, windows.q[:, j, w], 'k', lw=1.5,
                    label='measured' if w == 0 else None)
            ax.plot(t + offset, q_id[:, j, w], 'C0', lw=1, label='identified' if w == 0 else None)
            ax.plot(t + offset, q_nom[:, j, w], 'C3--', lw=1,
                    label='nominal' if w == 0 else None)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='best')
    axes[-1].set_xlabel(f'held-out windows of {REPLAY_WINDOW_S:g} s, side by side (s)')
    fig.suptitle('Replay of held-out data: measured, identified and nominal plant')
    fig.tight_layout()
    path = os.path.join(out_dir, 'replay.png')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return ['replay.png']


def _write_report(results, figure_files, path):
    p = results['parameters']
    lines = ['# System identification', '',
             f'Bags: {", ".join(results["bags"])} ({results["samples"]} states); '
             f'{len(results["fit_segments"])} segments fitted, '
             f'{len(results["held_out_segments"])} held out. Nominal plant: '
             f'{", ".join(results["nominal_files"])}.', '',
             '## Estimates', '',
             '| parameter | value | std (reported) | Jacobian std | bootstrap std | '
             '95 % interval |', '|---|---|---|---|---|---|']
    for name, row in p.items():
        low, high = row['interval_95']
        lines.append(f'| {name} | {row["value"]:.6g} | {row["std"]:.3g} | '
                     f'{row["jacobian_std"]:.3g} | {row["bootstrap_std"]:.3g} | '
                     f'[{low:.6g}, {high:.6g}] |')
    fit, linear = results['fit'], results['linear_start']
    begun = ('the nominal plant and motor' if linear is None else
             f'the linear start, smoothing window {linear["smoothing_window"]} samples')
    lines += ['', f'Output error over {fit["windows"]} windows of {fit["window_s"]:g} s '
                  f'({fit["evaluations"]} evaluations); RMS angle residual '
                  f'{fit["rms_rad"][0]:.3g} rad (arm), {fit["rms_rad"][1]:.3g} rad '
                  f'(pendulum). Started from {begun}. Model stiction '
                  f'speeds (not identified): {fit["stiction_velocity_radps"]} rad/s.', '',
              '## Physical parameters', '',
              '| parameter | value |', '|---|---|']
    lines += [f'| {k} | {v:.6g} |' for k, v in results['physical'].items()]
    lines += ['', 'The arm mass enters eq. (1) only through I0: not identifiable.', '']
    if 'motor' in results:
        lines += _motor_report(results['motor'])
    lines += [
              '## Replay of held-out data', '',
              '| plant | windows | q0 RMSE (rad) | q1 RMSE (rad) | dq0 RMSE (rad/s) | '
              'dq1 RMSE (rad/s) |', '|---|---|---|---|---|---|']
    for name in ('identified', 'nominal'):
        row = results['validation'][name]
        cells = ' | '.join('-' if row[k] is None else f'{row[k]:.4g}'
                           for k in ('q0_rad', 'q1_rad', 'dq0_radps', 'dq1_radps'))
        lines.append(f'| {name} | {row["windows"]} | {cells} |')
    lines += ['', f'The identified plant replays the held-out data '
                  f'**{results["validation"]["verdict"]}**.', '']
    lines += [f'![{name}]({name})' for name in figure_files]
    with open(path, 'w', encoding='utf-8') as handle:
        handle.write('\n'.join(lines) + '\n')


def _motor_report(motor):
    """Return the report's lines on the motor identified through a driver's volts."""
    rows = (('gain r Kt / R (N m/V)', 'gain_nm_per_v'),
            ('back-EMF damping r^2 Kt Ke / R (N m s/rad)', 'back_emf_damping_nms_per_rad'),
            ('torque constant Kt = Ke (N m/A)', 'torque_constant_nm_per_a'),
            ('resistance R (ohm)', 'resistance_ohm'))
    lines = ['## Motor', '',
             'Fitted through the volts the driver recorded (duty times supply), with the '
             "back-EMF of the simulated speed; e is held at the nominal plant's "
             f'({motor["anchor"]["value"]:.6g} N m) as the scale. L / R is held from '
             f'{", ".join(motor["nominal_files"])}.', '',
             '| constant | value | std | nominal |', '|---|---|---|---|']
    for label, key in rows:
        lines.append(f'| {label} | {motor[key]["value"]:.6g} | {motor[key]["std"]:.3g} | '
                     f'{motor["nominal"][key]:.6g} |')
    return lines + ['']


def main(args) -> int:
    """Handle ``furuta-ros identify``; return the exit code."""
    try:
        results = identify(args.bag, args.out, args.nominal or (), args.stiction_velocity,
                           args.bootstrap, args.seed, figures=not args.no_figures,
                           motor_files=getattr(args, 'motor', None) or ())
    except (IdentificationError, BagError, FileNotFoundError, ParameterError) as error:
        print(f'furuta-ros identify: error: {error}', file=sys.stderr)
        return 2
    verdict = results['validation']['verdict']
    motor = ', motor_identified.yaml' if 'motor' in results else ''
    print(f'identified from {len(results["bags"])} bag(s): wrote {args.out}/'
          f'plant_identified.yaml{motor}, identification.json, report.md; replay of held-out '
          f'data: {verdict}')
    return 0


__all__ = ['identify', 'main', 'read_record', 'replay', 'segments_of', 'write_plant_file']
