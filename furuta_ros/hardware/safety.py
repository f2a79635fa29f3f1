"""
The hardware driver's numerical side, without rclpy: answers to states, and the safety rules.

Device answers become the topic contract's state here, and the safety supervisor sits between
the controller's torque and the motor.

Every rule that zeroes the torque is here, so it is tested without a graph:

- a stale command (older than ``command_timeout_s``) -> zero, until a fresh one arrives;
- saturation at ``max_torque_nm``, then the motor's own limit at full duty;
- the arm soft limit: beyond ``arm_soft_limit_rad`` a torque that pushes further out is zeroed
  (a torque back towards the centre passes);
- latched faults, zero torque until ``reset()``: the revolution limit (|q0| beyond
  ``revolution_limit`` turns: the cable winds up), a runaway velocity of either joint, stale
  encoders (both positions unchanged for ``stale_encoder_s`` while at least ``stale_torque_nm``
  was commanded: a motor that pushes and nothing moves), a lost link, and the e-stop;
- the torque gate (``torque_gate``): with ``catch``, no torque until the pendulum is within
  ``catch_window_deg`` of upright, and none again once it is beyond ``release_deg``, so that a
  hand lifting the pendulum never meets a driven arm; ``catch_or_hanging`` also opens it, for
  the swing-up, when the pendulum hangs still within ``catch_window_deg`` of hanging, and then
  keeps it open; ``off`` passes every torque. Activation and ``reset()`` close it.
"""

from dataclasses import dataclass, fields
import math

from ..core.contract import wrap_angle
from ..core.params import ParameterError, require_float


# The largest value of each limit (docs/robustness.md): a torque limit no larger than the
# controller's largest, times within a minute, angles and rates a double and the 1 kHz stream
# carry (core.plausibility).
_HIGHEST = {'max_torque_nm': 1e4, 'command_timeout_s': 60.0, 'arm_soft_limit_rad': 1e6,
            'revolution_limit': 1e5, 'max_arm_velocity_radps': 1e4,
            'max_pendulum_velocity_radps': 1e4, 'stale_encoder_s': 60.0, 'stale_torque_nm': 1e4,
            'catch_window_deg': 180.0, 'release_deg': 180.0}
TORQUE_GATES = ('catch', 'catch_or_hanging', 'off')
# Hanging still: what a pendulum left to hang for a moment does (its swing from a 15 deg
# release is 0.8 rad/s at the bottom on upstream's robot).
HANGING_RATE_RADPS = 0.5


LIMIT_DESCRIPTIONS = {
    'max_torque_nm': 'torque limit of every command, N m',
    'command_timeout_s': 'a command older than this gives zero torque until a fresh one '
                         'arrives (watchdog), s',
    'arm_soft_limit_rad': 'beyond this |arm angle| a torque pushing further out is zeroed, rad',
    'revolution_limit': 'beyond this many turns of the arm a fault latches (the cable winds up)',
    'max_arm_velocity_radps': 'a faster arm latches a runaway fault, rad/s',
    'max_pendulum_velocity_radps': 'a faster pendulum latches a runaway fault, rad/s',
    'stale_encoder_s': 'both angles unchanged this long under stale_torque_nm or more latch a '
                       'stale-encoder fault, s',
    'stale_torque_nm': 'the torque from which frozen angles count as stale encoders, N m',
    'arm_sign': "the device's arm angle per our q0 (+1 or -1)",
    'pendulum_sign': "the device's pendulum angle per our q1 (+1 or -1; upstream's robot: -1)",
    'pendulum_offset_rad': "q1 of the device's pendulum zero, rad (upstream's robot: pi, hanging)",
    'catch_window_deg': 'the torque gate opens when |q1| comes within this of upright, deg',
    'release_deg': 'the torque gate closes when |q1| goes beyond this, deg',
    'torque_gate': 'catch (torque only once caught near upright), catch_or_hanging (also from '
                   'hanging still, for the swing-up) or off',
}


@dataclass(frozen=True)
class DriverLimits:
    """The supervisor's limits and the device's angle conventions (hardware_driver.yaml)."""

    max_torque_nm: float = 4.0
    command_timeout_s: float = 0.05
    arm_soft_limit_rad: float = 2.0 * math.pi
    revolution_limit: float = 2.0
    max_arm_velocity_radps: float = 40.0
    max_pendulum_velocity_radps: float = 60.0
    stale_encoder_s: float = 0.2
    stale_torque_nm: float = 0.05
    # Upstream's robot (docs/hardware.md, "Directions"): the arm counts as q0, the pendulum
    # from hanging as pi - q1.
    arm_sign: float = 1.0
    pendulum_sign: float = -1.0
    pendulum_offset_rad: float = math.pi
    catch_window_deg: float = 15.0
    release_deg: float = 45.0
    torque_gate: str = 'catch'

    @staticmethod
    def description(name: str) -> str:
        """Return what the parameter ``name`` (a field) means, for its declaration."""
        return LIMIT_DESCRIPTIONS[name]

    @classmethod
    def from_parameters(cls, values):
        """Build from a flat parameter dict; every limit positive and finite, signs +-1."""
        defaults = cls()
        kwargs = {}
        for field in fields(cls):
            name = field.name
            if name in ('arm_sign', 'pendulum_sign'):
                value = require_float(values, name, default=getattr(defaults, name))
                if value not in (-1.0, 1.0):
                    raise ParameterError(f'{name} must be 1 or -1, got {value}')
            elif name == 'torque_gate':
                value = str(values.get(name, defaults.torque_gate))
                if value not in TORQUE_GATES:
                    raise ParameterError(f'torque_gate must be one of {", ".join(TORQUE_GATES)}, '
                                         f'got {value!r}')
            elif name == 'pendulum_offset_rad':
                value = require_float(values, name, -2.0 * math.pi, 2.0 * math.pi,
                                      default=getattr(defaults, name))
            else:
                value = require_float(values, name, 0.0, _HIGHEST[name],
                                      default=getattr(defaults, name), inclusive=False)
            kwargs[name] = value
        if kwargs['release_deg'] < kwargs['catch_window_deg']:
            raise ParameterError('release_deg must be >= catch_window_deg')
        return cls(**kwargs)


def state_from_answer(answer, limits):
    """
    Return (q0, q1, dq0, dq1) of the topic contract from a device answer.

    The device counts the pendulum from where it was at RESET (hanging, so upright is +-pi):
    q1 = wrap(sign * angle - offset), with offset pi (upstream's robot: sign -1, so
    q1 = wrap(-alpha - pi) for alpha = pi - q1); the arm is not wrapped (it turns freely).
    """
    return (limits.arm_sign * answer.motor_position,
            wrap_angle(limits.pendulum_sign * answer.pendulum_position
                       - limits.pendulum_offset_rad),
            limits.arm_sign * answer.motor_velocity,
            limits.pendulum_sign * answer.pendulum_velocity)


class SafetySupervisor:
    """Faults, the e-stop, and the torque that may reach the motor (see the module docstring)."""

    LATCHED = ('estop', 'revolution_limit', 'runaway', 'stale_encoder', 'link')

    def __init__(self, limits):
        self.limits = limits
        self.faults = {}  # name -> message, latched until reset()
        self.unreported = []  # (name, message) of each fault latched since take_unreported()
        self.warnings = {}  # name -> message, as long as it holds
        self._positions = None
        self._unchanged_since = None
        self._pushing_since = None
        self.gate = None  # None (closed), 'upright' or 'hanging': where it opened

    @property
    def tripped(self):
        """Return True while a latched fault holds the torque at zero."""
        return bool(self.faults)

    def latch(self, name, message):
        """Latch a fault (the first message of each kind is kept)."""
        if name not in self.faults:
            self.faults[name] = message
            self.unreported.append((name, message))

    def take_unreported(self):
        """Return the faults latched since the last call, in order, and forget them."""
        taken, self.unreported = self.unreported, []
        return taken

    def reset(self):
        """Clear the latched faults and the e-stop; return what was cleared."""
        cleared = dict(self.faults)
        self.faults.clear()
        self._unchanged_since = self._pushing_since = None
        self.close_gate()
        return cleared

    def close_gate(self):
        """No torque until the pendulum next enters the window (torque_gate)."""
        self.gate = None

    def _update_gate(self, q1, dq1):
        limits = self.limits
        from_upright = abs(math.degrees(q1))
        if self.gate == 'upright' and from_upright > limits.release_deg:
            self.gate = None
        if self.gate is not None:
            return
        if from_upright <= limits.catch_window_deg:
            self.gate = 'upright'
        elif (limits.torque_gate == 'catch_or_hanging' and abs(dq1) <= HANGING_RATE_RADPS
              and 180.0 - from_upright <= limits.catch_window_deg):
            self.gate = 'hanging'

    def observe(self, state, now_s, last_torque_nm):
        """Check a new measured state (contract units) for the latched faults."""
        q0, q1, dq0, dq1 = state
        limits = self.limits
        self._update_gate(q1, dq1)
        if abs(q0) > 2.0 * math.pi * limits.revolution_limit:
            self.latch('revolution_limit', f'arm at {q0:.2f} rad, beyond '
                                           f'{limits.revolution_limit:g} turns')
        if abs(dq0) > limits.max_arm_velocity_radps:
            self.latch('runaway', f'arm at {dq0:.1f} rad/s')
        if abs(dq1) > limits.max_pendulum_velocity_radps:
            self.latch('runaway', f'pendulum at {dq1:.1f} rad/s')
        self._check_stale((q0, q1), now_s, last_torque_nm)

    def _check_stale(self, positions, now_s, torque_nm):
        if positions != self._positions:
            self._positions, self._unchanged_since = positions, now_s
        if abs(torque_nm) >= self.limits.stale_torque_nm:
            if self._pushing_since is None:
                self._pushing_since = now_s
        else:
            self._pushing_since = None
        if self._pushing_since is None or self._unchanged_since is None:
            return
        frozen_for = now_s - max(self._unchanged_since, self._pushing_since)
        if frozen_for >= self.limits.stale_encoder_s:
            self.latch('stale_encoder', f'encoders frozen for {frozen_for * 1e3:.0f} ms under '
                                        f'{abs(torque_nm):.2f} N m')

    def torque(self, wanted_nm, command_age_s, arm_angle_rad):
        """Return the torque allowed through (before the motor's own limit), N m."""
        for name in ('stale_command', 'arm_soft_limit', 'torque_gate'):
            self.warnings.pop(name, None)
        if self.faults:
            return 0.0
        if self.gate is None and self.limits.torque_gate != 'off' and wanted_nm:
            self.warnings['torque_gate'] = (
                f'no torque until the pendulum is within {self.limits.catch_window_deg:g} deg '
                'of upright' + (' or hangs still' if self.limits.torque_gate == 'catch_or_hanging'
                                else ''))
            return 0.0
        if wanted_nm is None or command_age_s is None or (
                command_age_s > self.limits.command_timeout_s):
            if wanted_nm is not None:
                self.warnings['stale_command'] = f'last command {command_age_s * 1e3:.0f} ms old'
            return 0.0
        limit = self.limits.max_torque_nm
        torque = max(-limit, min(limit, wanted_nm))
        if abs(arm_angle_rad) > self.limits.arm_soft_limit_rad and (
                torque * arm_angle_rad > 0.0):
            self.warnings['arm_soft_limit'] = f'arm at {arm_angle_rad:.2f} rad: outward torque cut'
            return 0.0
        return torque
