"""
Plausibility of what a node receives: states a sensor can produce, stamps a stream can carry.

The topic contract (core.contract) refuses what is malformed: non-finite values, wrong names.
This module refuses what is well formed but cannot be true, so that one absurd message (a rogue
publisher's q1 = 1e308, a stamp an hour ahead) never reaches an adaptive law. Every bound is a
node parameter; its default and the reason for it are in docs/robustness.md:

- the pendulum angle is wrapped to [-pi, pi) by every publisher of the contract;
- a rate is below ``pi * rate_hz``: a joint turning more than half a revolution per sample
  cannot be measured by sampling its angle (the driver's rates are encoder differences over one
  period). The paper's plant, its pendulum falling from upright and the arm driven at the 50 N m
  limit for 3 s, reaches 876 rad/s, under a third of the bound at 1 kHz;
- the arm angle is below ``max_arm_angle_rad``: the arm turns freely, but beyond 1e6 rad (160,000
  revolutions) a double no longer holds it to 1e-10 rad, and no run gets there;
- a stamp is not more than ``ahead_tolerance_s`` ahead of the receiver's clock, newer than the
  last one accepted, and not more than ``max_gap_s`` after it: the clock check cannot see a
  sim-time stream (its stamps are far behind a wall clock), the gap check can. A stream that
  went back or jumped (a restarted plant, a replayed bag) is followed again after
  ``restart_after`` consecutive stamps that are consistent among themselves.
"""

from dataclasses import dataclass
import math

from .contract import InvalidMessage

# A wrapped angle is in [-pi, pi); the slack covers a publisher's own rounding of pi.
_WRAP_SLACK = 1e-9


def sampling_rate_bound(rate_hz: float) -> float:
    """Return ``pi * rate_hz``, the fastest rate an angle sampled at ``rate_hz`` can show."""
    return math.pi * rate_hz


@dataclass(frozen=True)
class StateBounds:
    """Bounds of a plausible state (q0, q1, dq0, dq1); see the module docstring."""

    max_rate_radps: float
    max_arm_angle_rad: float = 1e6

    def __post_init__(self):
        """Refuse bounds that would accept anything (or nothing)."""
        for name in ('max_rate_radps', 'max_arm_angle_rad'):
            value = getattr(self, name)
            if not 0.0 < value < math.inf:
                raise ValueError(f'{name} must be > 0 and finite, got {value}')

    def check(self, state):
        """Return ``state`` if plausible, else raise InvalidMessage saying which value fails."""
        q0, q1, dq0, dq1 = state
        if abs(q1) > math.pi + _WRAP_SLACK:
            raise InvalidMessage(f'pendulum angle {q1:.6g} rad is not wrapped to [-pi, pi)')
        if abs(q0) > self.max_arm_angle_rad:
            raise InvalidMessage(f'arm angle {q0:.6g} rad beyond the plausible '
                                 f'{self.max_arm_angle_rad:g} rad')
        for joint, rate in (('arm', dq0), ('pendulum', dq1)):
            if abs(rate) > self.max_rate_radps:
                raise InvalidMessage(f'{joint} rate {rate:.6g} rad/s beyond the plausible '
                                     f'{self.max_rate_radps:g} rad/s')
        return state


class StampGate:
    """
    Accept the stamps of one stream: not ahead of the receiver's clock, newer than the last.

    :param ahead_tolerance_s: how far ahead of the receiver's clock a stamp may be.
    :param restart_after: this many consecutive stamps refused as old or as a jump, each newer
        than the one before and within ``max_gap_s`` of it, are a stream that restarted; the
        gate follows it from the last one.
    :param max_gap_s: the longest step from one accepted stamp to the next.
    """

    def __init__(self, ahead_tolerance_s: float, restart_after: int = 10,
                 max_gap_s: float = 1.0):
        if not 0.0 <= ahead_tolerance_s < math.inf:
            raise ValueError('ahead_tolerance_s must be >= 0 and finite')
        if restart_after < 1:
            raise ValueError('restart_after must be >= 1')
        if not 0.0 < max_gap_s < math.inf:
            raise ValueError('max_gap_s must be > 0 and finite')
        self.ahead_tolerance_ns = int(ahead_tolerance_s * 1e9)
        self.restart_after = int(restart_after)
        self.max_gap_ns = int(max_gap_s * 1e9)
        self.reset()

    def reset(self):
        """Forget the stream: the next stamp not ahead of the clock is accepted."""
        self.last_ns = None
        self._old_run = []

    def admit(self, stamp_ns: int, now_ns=None):
        """
        Return None if ``stamp_ns`` is accepted, else the reason it is not.

        :param now_ns: the receiver's clock, or None when it has no time yet (sim time before
            the first /clock): then only the order is checked.
        :return: None, or a reason; ``restarted`` is set when this stamp restarted the stream.
        """
        self.restarted = False
        if now_ns is not None and stamp_ns - now_ns > self.ahead_tolerance_ns:
            return (f'stamp {stamp_ns * 1e-9:.6f} s is {(stamp_ns - now_ns) * 1e-9:.6g} s ahead '
                    f"of this node's clock (tolerance {self.ahead_tolerance_ns * 1e-9:g} s)")
        last = self.last_ns
        if last is not None and not 0 < stamp_ns - last <= self.max_gap_ns:
            run = self._old_run
            if run and not 0 < stamp_ns - run[-1] <= self.max_gap_ns:
                run.clear()
            run.append(stamp_ns)
            if len(run) < self.restart_after:
                if stamp_ns <= last:
                    return f'stamp {stamp_ns} ns is not newer than {last} ns'
                return (f'stamp {stamp_ns * 1e-9:.6f} s is {(stamp_ns - last) * 1e-9:.6g} s after '
                        f'the last one (at most {self.max_gap_ns * 1e-9:g} s)')
            self.restarted = True
        self._old_run = []
        self.last_ns = stamp_ns
        return None


class TorqueBlockWatch:
    """
    Notice that the plant applies none of the commanded torque, and the moment it applies again.

    The topic contract's effort is the torque actually applied. A driver that holds zero
    torque (a latched fault, an e-stop, the soft limit) keeps publishing states, and an
    adaptive law keeps learning from a pendulum it does not drive: after a link fault and
    ``~/reset`` the dual ANN, trained on the fallen pendulum meanwhile, ran the arm to 6.8 rad.
    :meth:`observe` returns the length of a block of at least ``min_blocked`` states once
    torque flows again, for the controller to start afresh.
    """

    def __init__(self, min_blocked: int):
        self.min_blocked = min_blocked
        self.blocked = 0

    def observe(self, applied, commanded: float):
        """
        Take a state's applied arm torque (None if it has none) and the last command sent.

        Return the number of blocked states when a block of at least ``min_blocked`` has just
        ended, else None.
        """
        if self.min_blocked <= 0 or applied is None:
            return None
        if applied == 0.0:
            if commanded != 0.0:
                self.blocked += 1
            return None
        blocked, self.blocked = self.blocked, 0
        return blocked if blocked >= self.min_blocked else None
