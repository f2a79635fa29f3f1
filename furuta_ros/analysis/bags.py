"""
Bags, ours or ``ros2 bag record -s mcap``'s, read as runs: the time series and its metrics.

Each bag's /joint_states gives the time series (stamps, positions, velocities, and in effort the
torques applied over each period); the metrics are the core's (furuta_ros.core.metrics).
``furuta-ros analyze`` (furuta_ros.analysis.analyze) turns them into tables, beside the same
run simulated offline when the bag's custom_data names its scenario, controller and reading
(``furuta-ros run`` records them).
"""

import csv
from dataclasses import dataclass, field
import os

import numpy as np

from ..bag.cdr import decode_joint_states
from ..bag.reader import BagError, BagReader
from ..core.contract import ARM_JOINT, InvalidMessage, PENDULUM_JOINT, state_from_joint_state
from ..core.contract import ns_from_stamp, STATE_TOPIC, TOPIC_TYPES
from ..core.metrics import run_outcome

STATE_TYPE = TOPIC_TYPES[STATE_TOPIC]


@dataclass
class BagRun:
    """One bag's run: time series and what its metadata says about it."""

    bag: str
    t: np.ndarray
    state: np.ndarray
    applied: np.ndarray
    custom: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    skipped: dict = field(default_factory=dict)  # damaged chunks left out, and their messages
    start_ns: int = 0  # the first state's stamp: ``t`` counts from it

    @property
    def u(self):
        """Return the arm torque applied from each sample on (state k holds period k - 1's)."""
        if len(self.applied) < 2:
            return np.zeros(len(self.applied))
        return np.r_[self.applied[1:, 0], self.applied[-1, 0]]

    def label(self):
        """Return 'scenario / controller / mode', or the bag name."""
        parts = [self.custom.get(k) for k in ('scenario', 'controller', 'mode')]
        return ' / '.join(p for p in parts if p) or os.path.basename(self.bag)


def _decode_each(bag, payloads):
    """Decode message by message (streams whose layout varies); rclpy's deserializer."""
    from rclpy._rclpy_pybind11 import RMWError
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    stamps, states, applied = [], [], []
    for data in payloads:
        try:
            msg = deserialize_message(data, JointState)
        except RMWError:
            raise BagError(f'{bag}: a {STATE_TOPIC} message of {len(data)} bytes cannot be '
                           'decoded (corrupt data)') from None
        try:
            states.append(state_from_joint_state(msg.name, msg.position, msg.velocity))
        except InvalidMessage as error:
            raise BagError(f'{bag}: a {STATE_TOPIC} message breaks the contract: '
                           f'{error}') from None
        stamps.append(ns_from_stamp(msg.header.stamp))
        effort = list(msg.effort)
        applied.append(effort[:2] if len(effort) >= 2 else [0.0, 0.0])
    return np.array(stamps, dtype=np.int64), np.array(states), np.array(applied, dtype=float)


def _decode_all(bag, payloads):
    """Decode a stream of one layout at once (furuta_ros.bag.cdr); None if it has several."""
    decoded = decode_joint_states(payloads)
    if decoded is None:
        return None
    stamps, names, position, velocity, effort = decoded
    if position.shape[1] != len(names) or velocity.shape[1] != len(names):
        return None  # the contract's per-message check reports it
    try:
        arm, pendulum = names.index(ARM_JOINT), names.index(PENDULUM_JOINT)
    except ValueError:
        return None
    state = np.column_stack([position[:, arm], position[:, pendulum], velocity[:, arm],
                             velocity[:, pendulum]])
    if not np.all(np.isfinite(state)):
        return None
    applied = (np.column_stack([effort[:, arm], effort[:, pendulum]])
               if effort.shape[1] == len(names) else np.zeros((len(stamps), 2)))
    return stamps, state, applied


def load_bag(bag, skip_damaged=False):
    """
    Read a bag's /joint_states into a BagRun; BagError for what a bag must have.

    :param skip_damaged: leave out chunks whose CRC fails (counted in ``BagRun.skipped``)
        instead of refusing the bag.
    """
    with BagReader(bag, skip_damaged=skip_damaged) as reader:
        if STATE_TOPIC not in reader.topics:
            raise BagError(f'{bag} has no {STATE_TOPIC} (topics: {sorted(reader.topics)})')
        type_name = reader.topics[STATE_TOPIC][0]
        if type_name != STATE_TYPE:
            raise BagError(f'{bag}: {STATE_TOPIC} is {type_name!r}, not {STATE_TYPE}')
        # File order (the run is sorted by stamp below), straight out of the chunks: as one
        # byte matrix where the stream has one message size, else message by message.
        matrix = reader.payload_matrix(STATE_TOPIC)
        decoded = _decode_all(bag, matrix) if matrix is not None and len(matrix) else None
        if decoded is None:
            payloads = reader.payloads(STATE_TOPIC)
            if not payloads:
                raise BagError(f'{bag}: {STATE_TOPIC} holds no messages')
            decoded = _decode_all(bag, payloads) or _decode_each(bag, payloads)
        stamps, state, applied = decoded
        if len(stamps) > 1 and stamps.min() == stamps.max():
            raise BagError(f'{bag}: its {len(stamps)} {STATE_TOPIC} messages all have the stamp '
                           f'{stamps[0] * 1e-9:.9f} s: no time axis to analyse')
        order = np.argsort(stamps, kind='stable')
        stamps, state, applied = stamps[order], state[order], applied[order]
        return BagRun(bag=bag, t=(stamps - stamps[0]) * 1e-9, state=state, applied=applied,
                      custom=reader.custom_data(),
                      counts={t: c for t, (_, c) in reader.topics.items()},
                      skipped=dict(reader.skipped), start_ns=int(stamps[0]))


def run_metrics(run):
    """Return (fell, fall time, metrics) of a BagRun, as the offline experiments define them."""
    return run_outcome(run.t, run.state[:, 0], run.state[:, 1], run.u)


def find_bags(path):
    """Return the bag directories (or .mcap files) at or under ``path``."""
    if os.path.isfile(path) or os.path.isfile(os.path.join(path, 'metadata.yaml')):
        return [path]
    if not os.path.isdir(path):
        raise BagError(f'no bag at {path}')
    if any(f.endswith('.mcap') for f in os.listdir(path)):
        return [path]
    found = []
    for root, dirs, files in os.walk(path):
        dirs.sort()
        if 'metadata.yaml' in files or any(f.endswith('.mcap') for f in files):
            found.append(root)
            dirs[:] = []
    if not found:
        raise BagError(f'no bag under {path}')
    return found


def write_csv(run, path):
    """Write a run's time series as CSV (SI units)."""
    with open(path, 'w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['t_s', 'q0_rad', 'q1_rad', 'dq0_radps', 'dq1_radps', 'u_nm',
                         'arm_torque_applied_nm', 'pendulum_torque_applied_nm'])
        for row in zip(run.t, *run.state.T, run.u, *run.applied.T):
            writer.writerow([f'{v:.9g}' for v in row])
