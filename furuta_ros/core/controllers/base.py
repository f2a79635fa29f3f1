"""The interface every controller of the project implements."""

import math
from typing import Optional

import numpy as np

from ..arith import Runs, SCALAR


class Controller:
    """
    A discrete-time controller fed with what a controller node sees, and nothing else.

    ``step(t_s, q0, q1, dq0, dq1)`` takes the time stamp of a measurement and the measured joint
    positions and velocities (rad, rad/s; the conventions of :mod:`furuta_ros.core.plant`) and
    returns the arm torque in N*m. It never reads a clock, the true acceleration or the model
    (except LQR, whose design is model-based by definition). After each step ``signals`` holds
    the internal signals named by ``signal_names`` (for the controller-internals topic and the
    analysis), as a list of floats.

    Subclasses implement ``_reset()`` and ``_compute(dt_s, q0, q1, dq0, dq1) -> torque``, in
    arithmetic and ``self.ops`` (core.arith) only, so that one law serves one run and N runs at
    once: after ``reset(runs=N)`` the measurements, the torque and the signals are (N,) arrays
    (core.batch runs them so). A controller that cannot (``runs_supported = False``) refuses.

    The step is guarded: the e-modification bounds the weights for every finite input (the
    exact integration of :mod:`.neural`), but a product of finite inputs can still overflow. A
    step whose torque or signals (which hold the weight norms and every internal state) are not
    finite (or so large that their sum overflows) returns 0 N*m and resets the controller to
    its initial state; ``recoveries`` counts those steps and ``last_recovery`` says what was not
    finite, for the node to report. Over N runs, a run whose torque is not finite gets 0 N*m and
    ``recoveries`` counts those runs' steps; its state is not reset (a study counts it as a
    failed run).

    :param dt_s: the nominal control period; used when two stamps do not give a valid period.
    :param max_torque_nm: symmetric saturation of the output (``inf``: none).
    :param torque_scale: every torque the control law computes is multiplied by this before the
        saturation (1: the law as designed). A law tuned for one plant, run on a plant that needs
        torques ``torque_scale`` times as large (or small) for the same motion, then acts exactly
        as it did there: its weights, signals and gains keep their own units
        (docs/model.md, "QUBE-Servo 2").
    """

    name = 'controller'
    signal_names = ()
    # Constructor keyword -> attribute path of a gain that may change while running.
    tunable = {}
    runs_supported = True

    def __init__(self, dt_s, max_torque_nm=math.inf, torque_scale=1.0):
        if not dt_s > 0.0:
            raise ValueError('dt_s must be > 0')
        if not max_torque_nm > 0.0:
            raise ValueError('max_torque_nm must be > 0')
        if not 0.0 < torque_scale < math.inf:
            raise ValueError('torque_scale must be > 0 and finite')
        self.dt_s = float(dt_s)
        self.max_torque_nm = float(max_torque_nm)
        self.torque_scale = float(torque_scale)
        self.recoveries = 0
        self.last_recovery = None
        self.reset()

    def reset(self, runs: Optional[int] = None) -> None:
        """Restore the state the controller had when it was built, for one run or ``runs``."""
        if runs is not None and not self.runs_supported:
            raise TypeError(f'{type(self).__name__} runs one run at a time')
        self.ops = SCALAR if runs is None else Runs(runs)
        self.runs = runs
        self._last_t_s = None
        self.signals = [0.0] * len(self.signal_names)
        self._reset()

    def _period(self, t_s):
        # The measured period between stamps, falling back to the nominal one for the first
        # sample and for a gap no digital controller at this rate should integrate across.
        last, self._last_t_s = self._last_t_s, t_s
        if last is None:
            return self.dt_s
        dt = t_s - last
        return dt if 0.0 < dt < 10.0 * self.dt_s else self.dt_s

    def step(self, t_s: float, q0: float, q1: float, dq0: float, dq1: float) -> float:
        """Return the saturated arm torque in N*m for the measurement at ``t_s``."""
        torque = self.torque_scale * self._compute(self._period(t_s), q0, q1, dq0, dq1)
        if self.runs is not None:
            return self._step_runs(torque)
        # One sum for all: it is not finite if any term is not (or their sum overflows).
        if not math.isfinite(torque + sum(self.signals)):
            return self._recover(torque)
        limit = self.max_torque_nm
        if torque > limit:
            return limit
        if torque < -limit:
            return -limit
        return torque

    def _step_runs(self, torque):
        torque = np.broadcast_to(torque, (self.runs,))
        finite = np.isfinite(torque)
        if not finite.all():
            self.recoveries += int(np.count_nonzero(~finite))
            self.last_recovery = f'{self.name}: non-finite torque in some runs: 0 N*m there'
            torque = np.where(finite, torque, 0.0)
        return np.clip(torque, -self.max_torque_nm, self.max_torque_nm)

    def _recover(self, torque):
        bad = [name for name, value in zip(self.signal_names, self.signals)
               if not math.isfinite(value)]
        self.last_recovery = (f'{self.name}: non-finite '
                              f'{", ".join(bad) if bad else "torque"} (torque {torque}): '
                              f'reset to its initial state')
        self.recoveries += 1
        self.reset()
        return 0.0

    def set_gain(self, kwarg, value):
        """Change a gain while running (``ros2 param set``); sizes and laws stay fixed."""
        if kwarg not in self.tunable:
            raise KeyError(f'{self.name}: {kwarg!r} cannot change while running')
        *owners, attribute = self.tunable[kwarg].split('.')
        target = self
        for owner in owners:
            target = getattr(target, owner)
        setattr(target, attribute, float(value))

    def set_arm_reference(self, q0_d, dq0_d=0.0):
        """Follow an arm reference (rad, rad/s); only controllers that regulate the arm can."""
        raise NotImplementedError(f'{self.name} does not follow an arm reference')

    def signal_dict(self):
        """Return the latest internal signals as a dict."""
        return dict(zip(self.signal_names, self.signals))

    def _reset(self):
        raise NotImplementedError

    def _compute(self, dt_s, q0, q1, dq0, dq1):
        raise NotImplementedError
