"""
An emulator of the Armandpl/furuta firmware around our core plant: packets in, answers out.

What it reproduces of the device, as upstream's ``robot/firmware/firmware.ino`` (commit c360dc5)
has it (furuta_ros.hardware.protocol for the bytes):

- the loop: every pass (one per integration substep here; the microcontroller passes faster)
  reads both encoders and updates the velocity estimates, unless the watchdog holds the motor
  off, when the pass returns before reading them (lines 137-141), so the state freezes. A packet
  is answered, before the pass that follows it, with what the previous pass stored (lines
  128-134): after a RESET the answer still carries the old positions, and the next pass sees
  the encoders jump to zero, which spikes the velocity estimates (line 151);
- encoders: motor 400 counts per revolution, pendulum 20480, counted from the position at the
  last RESET (``pendulum_zero='reset'``) or, by default, from the hanging position
  (``pendulum_zero='hanging'``: the robot was reset with the pendulum hanging, as its procedure
  asks); upright is then +-pi. Directions: ``encoder_signs`` gives the device's arm and
  pendulum angle per ours; the default (1, -1) is upstream's robot (its URDF, simulator and
  balancing law; docs/hardware.md, "Directions"): arm angle q0, pendulum angle pi - q1;
- velocities: the firmware's discrete filter of the position (line 151-152),
  ``v = (2 (p - p_prev) / dt - (1 - 2 tau / dt) v_prev) / (1 + 2 tau / dt)``, tau = 5 ms;
- the watchdog: no valid packet for 500 ms turns the motor off;
- RESET: encoders to zero, motor off; STEP: the duty, held until the next packet; STEP_PID: the
  firmware's position loop on the motor with its gains (lines 49-51 and 160-162);
- the timestamp: microseconds of the pass that stored the state, wrapping as a uint32 does.

Between packets the plant (furuta_ros.core.plant, any parameter file) is integrated in real
time with the duty applied through the motor model (furuta_ros.core.motor: the back-EMF and,
with ``inductance_h``, the winding's current).
"""

import math

from . import protocol
from .protocol import MOTOR_COUNTS, PENDULUM_COUNTS
from ..core.motor import MotorParams, Winding

__all__ = ['DeviceClock', 'FirmwareEmulator', 'MOTOR_COUNTS', 'PENDULUM_COUNTS', 'quantise',
           'VelocityFilter']
VELOCITY_TAU_S = 0.005
WATCHDOG_S = 0.5
PENDULUM_ZEROS = ('hanging', 'reset')
UPSTREAM_ENCODER_SIGNS = (1.0, -1.0)  # device angle per ours: arm, pendulum
# firmware.ino lines 49-51: STEP_PID's feed-forward per rad/s (1.5 / MOTOR_MAX_VEL), and its
# duty per rad and per rad/s of error.
PID_GAINS = (1.5 / 150.0, 5.0, 0.02)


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
    """
    The firmware's velocity estimate (firmware.ino line 151): Tustin's rule on tau s / (tau s + 1).

    ``v = (2 (p - p_prev) + (2 tau - dt) v_prev) / (dt + 2 tau)`` at each loop pass.
    """

    def __init__(self, tau_s=VELOCITY_TAU_S):
        self.tau_s = tau_s
        self.reset()

    def reset(self):
        """Forget the history: the next update only records its position."""
        self._position = None
        self.value = 0.0

    def update(self, position, dt_s):
        """Take a new position ``dt_s`` after the last one; return the filtered velocity."""
        if self._position is None or dt_s <= 0.0:
            self._position = position
            return self.value
        two_tau = 2.0 * self.tau_s
        self.value = (2.0 * (position - self._position) + (two_tau - dt_s) * self.value) / (
            dt_s + two_tau)
        self._position = position
        return self.value


class FirmwareEmulator:
    """
    The device: ``handle(command, now_s)`` advances the plant to ``now_s`` and answers.

    :param plant: PlantParams of the simulated pendulum.
    :param motor: MotorParams (with ``inductance_h``, the winding's current is simulated).
    :param initial_state: (q0, q1, dq0, dq1) in our convention (q1 = 0 upright).
    :param substep_s: the integration step between packets (RK4, duty held over each), and
        the period of the emulated firmware's loop passes.
    :param encoder_signs: the device's (arm, pendulum) angle per ours.
    :param held: a hand holds the pendulum at its start pose until the motor first pushes.
    """

    def __init__(self, plant, motor=None, initial_state=(0.0, 0.0, 0.0, 0.0), now_s=0.0,
                 pendulum_zero='hanging', substep_s=0.0005, watchdog_s=WATCHDOG_S, held=False,
                 encoder_signs=UPSTREAM_ENCODER_SIGNS):
        if pendulum_zero not in PENDULUM_ZEROS:
            raise ValueError(f'pendulum_zero must be one of {PENDULUM_ZEROS}')
        if any(sign not in (1.0, -1.0) for sign in encoder_signs):
            raise ValueError('encoder_signs must be +1 or -1 each')
        self.plant = plant
        self.motor = motor or MotorParams()
        self.winding = Winding(self.motor)
        self.pendulum_zero = pendulum_zero
        self.encoder_signs = tuple(float(sign) for sign in encoder_signs)
        self.substep_s = substep_s
        self.watchdog_s = watchdog_s
        self.state = tuple(float(v) for v in initial_state)
        self.time_s = now_s
        self._boot_s = now_s
        self.duty = 0.0  # signed fraction
        self.torque_nm = 0.0  # the motor's output torque over the last substep
        self._pid = None  # (position, velocity) while STEP_PID holds
        self.last_packet_s = None
        self.watchdog_trips = 0
        self.frozen = False  # a fault: the encoders stop counting
        self._frozen_counts = None
        self._zero = (0.0, 0.0)  # device angles at the last RESET (hanging: 0 for the pendulum)
        self._filters = (VelocityFilter(), VelocityFilter())
        self._stored = None  # what the last loop pass stored: positions, velocities, stamp
        self._last_pass_s = None
        self._echo = (False, 0)  # the motorDirection and motorCommand an answer ends with
        self.held = held
        self._loop_pass(now_s)

    # The physics -------------------------------------------------------------------------

    def _duty_at(self, t_s):
        """Return the duty in force at ``t_s``: zero once the watchdog has tripped."""
        if self.last_packet_s is None or t_s - self.last_packet_s >= self.watchdog_s:
            return 0.0
        return self.duty

    def _watchdog_holds(self, t_s):
        return self.last_packet_s is not None and t_s - self.last_packet_s > self.watchdog_s

    def advance(self, now_s):
        """Integrate the plant from its time to ``now_s`` with the duty held (and watchdog)."""
        while self.time_s < now_s - 1e-12:
            h = min(self.substep_s, now_s - self.time_s)
            duty = self._duty_at(self.time_s)
            if duty == 0.0 and self.duty != 0.0 and self.last_packet_s is not None:
                self.duty, self._pid = 0.0, None  # the motor is off until the next packet
                self.watchdog_trips += 1
            if self._pid is not None:
                duty = self._pid_duty()
            if self.held:
                self.torque_nm = self.winding.step(duty, 0.0, h)
            else:
                self.state, self.torque_nm = self.winding.drive(self.plant, self.state, duty, h)
            self.time_s += h
            self._loop_pass(self.time_s)

    def place(self, state):
        """Put the pendulum at ``state`` by hand and hold it there until the next duty."""
        self.state = tuple(float(v) for v in state)
        self.held = True
        # A hand takes far longer than the filter's 5 ms to move it: at rest, not teleported.
        for velocity_filter in self._filters:
            velocity_filter.reset()
        self._frozen_counts = None
        self._loop_pass(self.time_s)

    def _pid_duty(self):
        position, velocity = self._pid
        feed_forward, kp, kv = PID_GAINS
        motor, _, motor_velocity, _, _ = self._stored
        return max(-1.0, min(1.0, feed_forward * velocity + kp * (position - motor)
                             + kv * (velocity - motor_velocity)))

    # The firmware ------------------------------------------------------------------------

    def device_angles(self):
        """Return the (arm, pendulum) angles the encoders would count now, unquantised."""
        q0, q1, _, _ = self.state
        arm_sign, pendulum_sign = self.encoder_signs
        # From hanging (q1 = pi): the pendulum's device angle is pendulum_sign (q1 - pi).
        return arm_sign * q0 - self._zero[0], pendulum_sign * (q1 - math.pi) - self._zero[1]

    def _counts(self):
        if self.frozen and self._frozen_counts is not None:
            return self._frozen_counts
        arm, pendulum = self.device_angles()
        counts = quantise(arm, MOTOR_COUNTS), quantise(pendulum, PENDULUM_COUNTS)
        self._frozen_counts = counts
        return counts

    def _loop_pass(self, t_s):
        """One pass of the firmware's loop at ``t_s``: skipped while the watchdog holds."""
        if self._watchdog_holds(t_s):
            return
        dt = t_s - self._last_pass_s if self._last_pass_s is not None else 0.0
        motor, pendulum = self._counts()
        velocities = (self._filters[0].update(motor, dt), self._filters[1].update(pendulum, dt))
        stamp = int((t_s - self._boot_s) * 1e6) & 0xFFFFFFFF
        self._stored = (motor, pendulum, velocities[0], velocities[1], stamp)
        self._last_pass_s = t_s

    def handle(self, command, now_s):
        """Advance to ``now_s``, apply one valid packet, return the Answer."""
        self.advance(now_s)
        self.last_packet_s = now_s
        if command.kind == protocol.RESET:
            self._reset_encoders()
            self.duty, self._pid = 0.0, None
        elif command.kind == protocol.STEP:
            self.duty, self._pid = protocol.fraction_of(command.negative, command.duty), None
            self._echo = (command.negative, command.duty)
            self.held = self.held and command.duty == 0
        elif command.kind == protocol.STEP_PID:
            self.held = False
            self._pid = (command.position, command.velocity)
            self.duty = self._pid_duty()
        return self.measure()

    def _reset_encoders(self):
        """Zero the encoders (firmware.ino lines 54-61); the stored state keeps the old values."""
        q0, q1, _, _ = self.state
        arm_sign, pendulum_sign = self.encoder_signs
        # The robot's procedure resets it hanging: then the count is the angle from hanging.
        self._zero = (arm_sign * q0,
                      pendulum_sign * (q1 - math.pi) if self.pendulum_zero == 'reset' else 0.0)
        self._frozen_counts = None
        self._echo = (self._echo[0], 0)  # motorCommand = 0; motorDirection is left as it was

    def measure(self):
        """Return the Answer to a packet: what the last loop pass stored, and the command."""
        motor, pendulum, motor_velocity, pendulum_velocity, stamp = self._stored
        if self._pid is not None:
            self._echo = protocol.duty_of(self._pid_duty())
        return protocol.Answer(motor, pendulum, motor_velocity, pendulum_velocity, stamp,
                               *self._echo)
