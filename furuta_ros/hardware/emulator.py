"""
An emulator of the Armandpl/furuta firmware around our core plant: packets in, answers out.

What it reproduces of the device (furuta_ros.hardware.protocol for the bytes):

- encoders: motor 400 counts per revolution, pendulum 20480, counted from the position at the
  last RESET (``pendulum_zero='reset'``) or, by default, from the hanging position
  (``pendulum_zero='hanging'``: the robot was reset with the pendulum hanging, as its procedure
  asks, and the pendulum was then brought to the start pose); upright is then +-pi;
- velocities: finite differences of the quantised positions through a first-order low-pass
  filter discretised with Tustin's rule, tau = 5 ms, updated at each answer;
- the watchdog: no valid packet for 500 ms turns the motor off;
- RESET: encoders to zero, motor off; STEP: the duty, held until the next packet; STEP_PID: the
  firmware's own position loop on the motor (a PD law here: the firmware's gains are not part of
  the facts we have, so its response is only indicative);
- the timestamp: microseconds since the emulator started, wrapping at 2^32 as a uint32 does.

Between packets the plant (furuta_ros.core.plant, any parameter file) is integrated in real
time with the duty applied through the motor model (furuta_ros.hardware.motor), the back-EMF
included. Device angles follow our directions (positive arm angle = positive q0; pendulum angle
from hanging = q1 + pi); the driver's ``arm_sign`` and ``pendulum_sign`` adapt to a robot that
counts the other way.
"""

import math

from . import protocol
from ..core.motor import MotorParams
from ..core.plant import rk4_step

MOTOR_COUNTS = 400
PENDULUM_COUNTS = 20480
VELOCITY_TAU_S = 0.005
WATCHDOG_S = 0.5
PENDULUM_ZEROS = ('hanging', 'reset')
PID_GAINS = (2.0, 0.05)  # STEP_PID's duty per rad and per rad/s (the fake's own choice)


class DeviceClock:
    """
    The emulated device's time: wall time, minus the time the emulator's own process stood still.

    The firmware runs on its own microcontroller, which never pauses; the emulator is a process
    its host can stop (this project's CI machine, a virtual machine, stops all its processes for
    30-100 ms a few times a second, docs/hardware.md). A real device would have gone on driving
    its motor through such a pause while nothing on the host ran; simulating that would test the
    host's scheduler, not the driver. So the clock advances by at most ``max_step_s`` between two
    readings (the fake_device's loop reads it at least every 2 ms while it runs), and the excess is
    counted in ``paused_s`` and ``pauses`` instead. A stall of the driver or the controller alone
    is still simulated in full: the emulator runs on and the motor keeps its last duty, as the
    real robot's would. ``max_step_s = 0`` is plain wall time.
    """

    def __init__(self, max_step_s, wall_s):
        if max_step_s < 0.0:
            raise ValueError('max_step_s must be >= 0')
        self.max_step_s = max_step_s
        self._wall_s = wall_s
        self.time_s = 0.0
        self.paused_s = 0.0
        self.pauses = 0

    def read(self, wall_s):
        """Return the device time at wall time ``wall_s`` (seconds since the first reading)."""
        step = max(0.0, wall_s - self._wall_s)
        self._wall_s = wall_s
        if self.max_step_s and step > self.max_step_s:
            self.paused_s += step - self.max_step_s
            self.pauses += 1
            step = self.max_step_s
        self.time_s += step
        return self.time_s


def quantise(angle, counts_per_revolution):
    """Return the angle an incremental encoder reports: whole counts, rad."""
    step = 2.0 * math.pi / counts_per_revolution
    return math.floor(angle / step + 1e-9) * step


class VelocityFilter:
    """Finite differences through 1 / (tau s + 1), Tustin: y_k = a y_k-1 + b (x_k + x_k-1)."""

    def __init__(self, tau_s=VELOCITY_TAU_S):
        self.tau_s = tau_s
        self.reset()

    def reset(self):
        """Forget the history: the next update only records its position."""
        self._position = None
        self._raw = 0.0
        self.value = 0.0

    def update(self, position, dt_s):
        """Take a new position ``dt_s`` after the last one; return the filtered velocity."""
        if self._position is None or dt_s <= 0.0:
            self._position = position
            return self.value
        raw = (position - self._position) / dt_s
        a = (2.0 * self.tau_s - dt_s) / (2.0 * self.tau_s + dt_s)
        b = dt_s / (2.0 * self.tau_s + dt_s)
        self.value = a * self.value + b * (raw + self._raw)
        self._position, self._raw = position, raw
        return self.value


class FirmwareEmulator:
    """
    The device: ``handle(command, now_s)`` advances the plant to ``now_s`` and answers.

    :param plant: PlantParams of the simulated pendulum.
    :param initial_state: (q0, q1, dq0, dq1) in our convention (q1 = 0 upright).
    :param substep_s: the integration step between packets (RK4, duty held over each).
    """

    def __init__(self, plant, motor=None, initial_state=(0.0, 0.0, 0.0, 0.0), now_s=0.0,
                 pendulum_zero='hanging', substep_s=0.0005, watchdog_s=WATCHDOG_S, held=False):
        if pendulum_zero not in PENDULUM_ZEROS:
            raise ValueError(f'pendulum_zero must be one of {PENDULUM_ZEROS}')
        self.plant = plant
        self.motor = motor or MotorParams()
        self.pendulum_zero = pendulum_zero
        self.substep_s = substep_s
        self.watchdog_s = watchdog_s
        self.state = tuple(float(v) for v in initial_state)
        self.time_s = now_s
        self._boot_s = now_s
        self.duty = 0.0  # signed fraction
        self._pid = None  # (position, velocity) while STEP_PID holds
        self.last_packet_s = None
        self.watchdog_trips = 0
        self.frozen = False  # a fault: the encoders stop counting
        self._frozen_answer = None
        self._arm_zero = 0.0
        self._pendulum_zero = 0.0
        self._filters = (VelocityFilter(), VelocityFilter())
        self._last_answer_s = None
        # A hand holds the pendulum at its start pose until the motor first pushes (the first
        # STEP with a duty, or a STEP_PID): how a run from 30 deg starts on the real robot.
        self.held = held

    # The physics -------------------------------------------------------------------------

    def _duty_at(self, t_s):
        """Return the duty in force at ``t_s``: zero once the watchdog has tripped."""
        if self.last_packet_s is None or t_s - self.last_packet_s >= self.watchdog_s:
            return 0.0
        return self.duty

    def motor_torque(self, duty, arm_speed):
        """Return the motor's output torque at a duty fraction and an arm speed."""
        return self.motor.torque_at(duty, arm_speed) if duty else 0.0

    def advance(self, now_s):
        """Integrate the plant from its time to ``now_s`` with the duty held (and watchdog)."""
        if self.held:
            self.time_s = max(self.time_s, now_s)
            return
        while self.time_s < now_s - 1e-12:
            h = min(self.substep_s, now_s - self.time_s)
            duty = self._duty_at(self.time_s)
            if duty == 0.0 and self.duty != 0.0 and self.last_packet_s is not None:
                self.duty, self._pid = 0.0, None  # the motor is off until the next packet
                self.watchdog_trips += 1
            if self._pid is not None:
                duty = self._pid_duty()
            tau = self.motor_torque(duty, self.state[2])
            self.state = rk4_step(self.plant, self.state, tau, 0.0, h)
            self.time_s += h

    def place(self, state):
        """Put the pendulum at ``state`` by hand and hold it there until the next duty."""
        self.state = tuple(float(v) for v in state)
        self.held = True
        for velocity_filter in self._filters:  # a hand moves it, it does not teleport
            velocity_filter.reset()
        self._frozen_answer = None

    def _pid_duty(self):
        position, velocity = self._pid
        kp, kd = PID_GAINS
        q0, _, dq0, _ = self.state
        return max(-1.0, min(1.0, kp * (position - (q0 - self._arm_zero))
                             + kd * (velocity - dq0)))

    # The firmware ------------------------------------------------------------------------

    def handle(self, command, now_s):
        """Advance to ``now_s``, apply one valid packet, return the Answer."""
        self.advance(now_s)
        self.last_packet_s = now_s
        if command.kind == protocol.RESET:
            self._reset_encoders()
            self.duty, self._pid = 0.0, None
        elif command.kind == protocol.STEP:
            self.duty, self._pid = protocol.fraction_of(command.negative, command.duty), None
            self.held = self.held and command.duty == 0
        elif command.kind == protocol.STEP_PID:
            self.held = False
            self._pid = (command.position, command.velocity)
            self.duty = self._pid_duty()
        return self.measure(now_s)

    def _reset_encoders(self):
        q0, q1, _, _ = self.state
        self._arm_zero = q0
        self._pendulum_zero = 0.0 if self.pendulum_zero == 'hanging' else q1 + math.pi
        for velocity_filter in self._filters:
            velocity_filter.reset()
        self._frozen_answer = None

    def measure(self, now_s):
        """Return the Answer the firmware sends at ``now_s``: quantised, filtered."""
        if self.frozen and self._frozen_answer is not None:
            answer = self._frozen_answer
        else:
            q0, q1, _, _ = self.state
            motor = quantise(q0 - self._arm_zero, MOTOR_COUNTS)
            pendulum = quantise(q1 + math.pi - self._pendulum_zero, PENDULUM_COUNTS)
            dt = now_s - self._last_answer_s if self._last_answer_s is not None else 0.0
            velocities = (self._filters[0].update(motor, dt),
                          self._filters[1].update(pendulum, dt))
            answer = protocol.Answer(motor, pendulum, velocities[0], velocities[1], 0, False, 0)
            self._frozen_answer = answer
        self._last_answer_s = now_s
        negative, duty = protocol.duty_of(self.duty)
        stamp = int((now_s - self._boot_s) * 1e6) & 0xFFFFFFFF
        return protocol.Answer(answer.motor_position, answer.pendulum_position,
                               answer.motor_velocity, answer.pendulum_velocity, stamp, negative,
                               duty)
