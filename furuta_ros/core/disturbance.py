"""
Disturbance scenarios as schedules of events, shared by the injector node and the plant.

A schedule is a list of events ``(time_ns, joint, torque_nm)``: from ``time_ns`` on, the
torque on ``joint`` (0 arm, 1 pendulum) is ``torque_nm``, held until the joint's next event
(zero-order hold). Times are integer nanoseconds, the resolution of a ROS stamp, so the plant,
the injector and the offline simulator agree on which control period an event starts in.
"""

import bisect
from dataclasses import dataclass
import math

import numpy as np

from .contract import JOINT_NAMES
from .params import ParameterError, require_choice, require_float, require_int

KINDS = ('none', 'pulse', 'step', 'periodic', 'noise')
# The largest disturbance torque a schedule may hold: the controllers' and the plant's largest
# torque limit (the plant clamps what exceeds its own max_disturbance_nm).
TORQUE_MAX_NM = 1e4


def to_ns(t_s):
    """Return seconds as integer nanoseconds (nearest)."""
    return int(round(t_s * 1e9))


@dataclass(frozen=True, order=True)
class Event:
    """From ``time_ns`` on, ``joint`` carries ``torque_nm``."""

    time_ns: int
    joint: int
    torque_nm: float


def pulse(start_s, duration_s, torque_nm, joint=1):
    """Return the two events of a rectangular pulse; the paper's is 0.5 N*m for 0.1 s."""
    return [Event(to_ns(start_s), joint, torque_nm),
            Event(to_ns(start_s + duration_s), joint, 0.0)]


def step(start_s, torque_nm, joint=1):
    """Return the event of a step that stays on."""
    return [Event(to_ns(start_s), joint, torque_nm)]


# The shortest hold and period of a disturbance: the plant applies an event at the start of a
# control period (zero-order hold), so at the default 1 kHz a shorter one is not a different
# disturbance, and the plant's disturbance reader (1000 deep) holds a second of events at this
# rate. Events are generated as the injector needs them, so a long horizon costs no memory.
MIN_HOLD_S = 1e-3
# The longest horizon and the latest start: 1e6 s (11.6 days) of plant time.
MAX_TIME_S = 1e6


def periodic(start_s, period_s, duration_s, torque_nm, end_s, joint=1):
    """Yield a train of pulses of ``duration_s`` every ``period_s`` until ``end_s``."""
    if period_s <= duration_s:
        raise ParameterError('periodic disturbance: period_s must exceed duration_s')
    return _periodic(start_s, period_s, duration_s, torque_nm, end_s, joint)


def _periodic(start_s, period_s, duration_s, torque_nm, end_s, joint):
    k = 0
    while (t := start_s + k * period_s) < end_s:
        yield from pulse(t, duration_s, torque_nm, joint)
        k += 1


def noise(start_s, end_s, hold_s, std_nm, seed, joint=1):
    """Yield seeded Gaussian torque noise, each sample held for ``hold_s``, then zero."""
    count = max(int(math.ceil((end_s - start_s) / hold_s)), 0)
    rng = np.random.default_rng(seed)
    for first in range(0, count, 1000):
        # Drawn 1000 at a time: the same values as one draw of ``count`` (numpy's Generator
        # is sequential), without holding them all.
        values = rng.normal(0.0, std_nm, size=min(1000, count - first))
        for i, value in enumerate(values, first):
            yield Event(to_ns(start_s + i * hold_s), joint, float(value))
    if count:
        yield Event(to_ns(start_s + count * hold_s), joint, 0.0)


def iter_events_from_parameters(values, horizon_s):
    """
    Yield a schedule's events in time order from the injector's parameters.

    ``kind`` (none, pulse, step, periodic, noise), ``joint`` (arm_joint or pendulum_joint),
    ``start_s``, ``torque_nm``, ``duration_s`` (pulse, periodic), ``period_s`` (periodic),
    ``std_nm``, ``hold_s``, ``seed`` (noise); ``horizon_s`` ends the periodic and noise ones.
    Every value is checked first (ParameterError), so a mistake shows before any event.
    """
    # Every value is checked, the other kinds' too: one set and never used is a mistake.
    kind = require_choice(values, 'kind', KINDS, 'pulse')
    joint = JOINT_NAMES.index(require_choice(values, 'joint', JOINT_NAMES, 'pendulum_joint'))
    start = require_float(values, 'start_s', 0.0, MAX_TIME_S, default=5.0)
    horizon_s = require_float({'horizon_s': horizon_s}, 'horizon_s', 0.0, MAX_TIME_S)
    hold = require_float(values, 'hold_s', MIN_HOLD_S, MAX_TIME_S, default=0.01)
    std = require_float(values, 'std_nm', 0.0, TORQUE_MAX_NM, default=0.05)
    seed = require_int(values, 'seed', 0, 2 ** 31 - 1, 0)
    torque = require_float(values, 'torque_nm', -TORQUE_MAX_NM, TORQUE_MAX_NM, default=0.5)
    duration = require_float(values, 'duration_s', 0.0, MAX_TIME_S, default=0.1)
    period = require_float(values, 'period_s', MIN_HOLD_S, MAX_TIME_S, default=1.0)
    if kind == 'none':
        return iter(())
    if kind == 'noise':
        return noise(start, horizon_s, hold, std, seed, joint)
    if kind == 'step':
        return iter(step(start, torque, joint))
    if kind == 'pulse':
        return iter(pulse(start, duration, torque, joint))
    return periodic(start, period, duration, torque, horizon_s, joint)


def events_from_parameters(values, horizon_s):
    """Return the list of :func:`iter_events_from_parameters` (offline use, short horizons)."""
    return list(iter_events_from_parameters(values, horizon_s))


_FORGET_BATCH = 1024  # past events are dropped in batches: a list's head costs O(n) to cut


class Schedule:
    """
    The plant's side: events received so far, and the torques in force at a time.

    Events may arrive out of order and more than once (a re-sent schedule): they are kept
    sorted, duplicates ignored.
    """

    def __init__(self, events=()):
        self._times = ([], [])
        self._torques = ([], [])
        for event in events:
            self.add(event)

    def add(self, event):
        """Insert an event; return False if it was already known."""
        times, torques = self._times[event.joint], self._torques[event.joint]
        index = bisect.bisect_left(times, event.time_ns)
        if index < len(times) and times[index] == event.time_ns:
            if torques[index] == event.torque_nm:
                return False
            torques[index] = event.torque_nm
            return True
        times.insert(index, event.time_ns)
        torques.insert(index, event.torque_nm)
        return True

    def torques(self, time_ns, forget_past=False):
        """
        Return the (arm, pendulum) torques in force at ``time_ns``.

        :param forget_past: drop the events before the one in force (a plant whose time only
            goes forward), so that an hour of 1 kHz noise does not pile up in memory.
        """
        out = [0.0, 0.0]
        for joint in (0, 1):
            times = self._times[joint]
            index = bisect.bisect_right(times, time_ns) - 1
            if index >= 0:
                out[joint] = self._torques[joint][index]
            if forget_past and index >= _FORGET_BATCH:
                del times[:index]
                del self._torques[joint][:index]
        return tuple(out)

    def __len__(self):
        """Return the number of events held."""
        return len(self._times[0]) + len(self._times[1])
