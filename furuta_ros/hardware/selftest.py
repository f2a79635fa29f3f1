"""
The configure self-test: what upstream's ``tests/interactive_robot_selftest.py`` asks a person.

Upstream (github.com/Armandpl/furuta, ``tests/interactive_robot_selftest.py``) checks a robot
with four questions: the control rate (``robot.step(0)`` 10000 times, above 100 Hz, line 22),
the motor stopping, its direction (duty 0.35 for 0.5 s must turn the arm counter-clockwise,
line 46: "swap motor wires") and the pendulum's zero (within 15 deg of hanging after a fall,
line 59). Here the encoders answer what the person was asked, in 0.4 s, with the pendulum
hanging still:

- the round trip: answers per second over the test, above ``min_rate_hz`` (100);
- the zero: the pendulum within ``hanging_deg`` (15) of hanging and still;
- the directions, from one short low-duty pulse (``duty``, 0.1 for ``pulse_s``, 50 ms: the
  arm turns 5 counts, 0.08 rad, on upstream's robot): the arm must turn the way a positive
  duty drives it, and the pendulum, hanging, must swing the way eq. (1) has it, ``d ddq1 =
  c ddq0`` at q1 = pi: ahead, in our q1. A wrong ``arm_sign`` (or swapped motor wires)
  turns the arm backwards; a wrong ``pendulum_sign`` swings the pendulum backwards.

No numpy, no rclpy: it runs in the exchange process with the port open, before any torque
of the controller's.
"""

from dataclasses import dataclass
import math
import time

from . import protocol
from .protocol import MOTOR_COUNTS
from .safety import HANGING_RATE_RADPS, state_from_answer

# Less than two counts of the robot's arm encoder is no motion.
ARM_MOVED_RAD = 2.0 * 2.0 * math.pi / MOTOR_COUNTS
PENDULUM_SWUNG_RAD = math.radians(0.5)


@dataclass(frozen=True)
class SelfTestSettings:
    """The pulse and the thresholds (the driver's ``self_test_*`` parameters)."""

    duty: float = 0.1
    pulse_s: float = 0.05
    observe_before_s: float = 0.05
    observe_after_s: float = 0.3
    hanging_deg: float = 15.0
    min_rate_hz: float = 100.0


class SelfTestError(Exception):
    """The robot failed the self-test: the message says what and which parameter to check."""


def run_self_test(exchange, limits, settings=SelfTestSettings(), period_s=0.001,
                  clock=time.monotonic):
    """
    Run the test through ``exchange(negative, duty_u16)`` (an answer or None); return a summary.

    Raise SelfTestError on the first failed check. The duty is zero again when it returns or
    raises.
    """
    samples = []  # (time s, state) of every answer
    start = clock()

    def hold(duty_fraction, seconds):
        negative, duty = protocol.duty_of(duty_fraction)
        until = clock() + seconds
        next_at = clock()
        while clock() < until:
            answer = exchange(negative, duty)
            if answer is not None:
                samples.append((clock(), state_from_answer(answer, limits)))
            next_at += period_s
            pause = next_at - clock()
            if pause > 0.0:
                time.sleep(pause)

    try:
        hold(0.0, settings.observe_before_s)
        _check_hanging(samples, settings)
        before = samples[-1][1]
        pulse_from = len(samples)
        hold(settings.duty, settings.pulse_s)
        pulse_end = samples[-1][1] if len(samples) > pulse_from else before
    finally:
        hold(0.0, settings.observe_after_s)
    rate_hz = len(samples) / max(clock() - start, 1e-9)
    if rate_hz < settings.min_rate_hz:
        raise SelfTestError(f'self-test: {rate_hz:.0f} answers/s, below '
                            f'{settings.min_rate_hz:g}: the link or the host is too slow')
    arm = pulse_end[0] - before[0]
    swing = math.remainder(pulse_end[1] - before[1], 2.0 * math.pi)
    _check_directions(arm, swing, settings)
    return (f'self-test passed: {rate_hz:.0f} answers/s, duty {settings.duty:g} for '
            f'{settings.pulse_s * 1e3:.0f} ms turned the arm {arm:+.3f} rad and swung the '
            f'pendulum {math.degrees(swing):+.1f} deg')


def _check_hanging(samples, settings):
    if not samples:
        raise SelfTestError('self-test: no answer from the device')
    _, q1, _, dq1 = samples[-1][1]
    off = math.degrees(abs(math.remainder(q1 - math.pi, 2.0 * math.pi)))
    if off > settings.hanging_deg:
        raise SelfTestError(f'self-test: the pendulum reads {off:.1f} deg from hanging (more '
                            f'than {settings.hanging_deg:g}): let it hang still before '
                            'configure, or check pendulum_offset_rad')
    if abs(dq1) > HANGING_RATE_RADPS:
        raise SelfTestError(f'self-test: the pendulum swings at {dq1:.2f} rad/s: let it hang '
                            'still before configure')


def _check_directions(arm, swing, settings):
    if abs(arm) < ARM_MOVED_RAD:
        raise SelfTestError(f'self-test: duty {settings.duty:g} for {settings.pulse_s:g} s '
                            f'turned the arm {arm:+.4f} rad only: a motor, a bridge or a '
                            'supply is off (or raise self_test_duty)')
    if arm < 0.0:
        raise SelfTestError(f'self-test: a positive duty turned the arm {arm:+.3f} rad: '
                            'arm_sign is reversed (or the motor wires are swapped)')
    if abs(swing) < PENDULUM_SWUNG_RAD:
        raise SelfTestError(f'self-test: the pendulum did not swing ({math.degrees(swing):+.2f}'
                            ' deg): check its encoder')
    if swing < 0.0:
        raise SelfTestError(f"self-test: the arm's push swung the pendulum "
                            f'{math.degrees(swing):+.1f} deg, backwards: pendulum_sign is '
                            'reversed')
