"""
fake_device: the Armandpl/furuta firmware emulated on a pseudo-terminal.

The pseudo-terminal's slave is reachable through the symlink ``port`` (default
``/tmp/furuta_fake_device``): point the hardware driver's ``port`` at it as at ``/dev/ttyACM0``.
Packets and answers are the device's byte for byte (furuta_ros.hardware.protocol); the physics
is furuta_ros.hardware.emulator (our core plant in real time, the motor model, encoder
quantisation, the velocity filter, the 500 ms watchdog, RESET). By default it is upstream's
robot as built (config/plant_armandpl.yaml, config/motor_armandpl.yaml with its winding), its
pendulum hanging at rest; ``hold_until_torque`` holds a start pose by hand until the motor
first pushes.

Faults on request, with ``ros2 param set /fake_device fault <kind>`` at runtime:
``garbage`` (random bytes before the next ``fault_count`` answers), ``drop`` (no answer to the
next ``fault_count`` packets), ``truncate`` (only the first half of the next ``fault_count``
answers), ``frozen_encoder`` (the encoders stop counting until ``fault`` is ``none`` again),
``disconnect`` (the pseudo-terminal is closed and the symlink removed for ``disconnect_s``, then
a new one is made, as a replugged USB device reappears). One-shot faults set ``fault`` back to
``none`` when done.

``~/hold`` (std_srvs/Trigger) puts the pendulum back at its start pose, held until the motor
next pushes: the hand that sets the robot up again after a fall.

Ground truth for tests and plots: ``~/true_state`` (sensor_msgs/JointState, our convention, q1
not wrapped, the motor's real output torque in effort; BEST_EFFORT) every ``truth_period_s``
(10 ms), with or without packets.
"""

import math
import os
import random
import select
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from . import qos
from .runtime import Parameters, run_node, running
from ..core.contract import JOINT_NAMES
from ..core.controllers import ARM_ANGLE_MAX_RAD
from ..core.motor import MotorParams
from ..core.params import (load_parameters, ParameterError, require_choice, require_float,
                           require_int, require_pair)
from ..core.plant import PlantParams
from ..hardware import protocol
from ..hardware.emulator import (DeviceClock, FirmwareEmulator, PENDULUM_ZEROS,
                                 UPSTREAM_ENCODER_SIGNS)
from ..hardware.link import open_pty
from ..hardware.scheduling import set_cpu_affinity, set_realtime_priority

FAULTS = ('none', 'garbage', 'drop', 'truncate', 'frozen_encoder', 'disconnect')
PLANT_FILE = 'plant_armandpl.yaml'  # the robot it emulates: its plant and motor
MOTOR_FILE = 'motor_armandpl.yaml'
IDLE_TICK_S = 0.002  # the loop turns (and the physics advances) at least this often


class FakeDevice(Node):
    """The fake device node (see the module docstring)."""

    def __init__(self, **node_options):
        super().__init__('fake_device', **node_options)
        values = self._declare_parameters().values()
        self.port = values['port']
        if not self.port:
            raise ParameterError('port must be a path for the symlink')
        require_choice(values, 'pendulum_zero', PENDULUM_ZEROS)
        params = {name: value for name, value in values.items()
                  if name.startswith(('plant.', 'friction.', 'motor.'))}
        plant = PlantParams.from_parameters(params)
        motor = MotorParams.from_parameters(params)
        # The bounds of the simulator's start and of every time (docs/robustness.md).
        state = (require_pair(values, 'initial_positions_rad', -ARM_ANGLE_MAX_RAD,
                              ARM_ANGLE_MAX_RAD)
                 + require_pair(values, 'initial_velocities_radps', -100.0, 100.0))
        self.disconnect_s = require_float(values, 'disconnect_s', 1e-3, 60.0)
        self.fault_count = require_int(values, 'fault_count', 1, 10 ** 6)
        self.truth_period_s = require_float(values, 'truth_period_s', 0.0, 10.0)
        require_int(values, 'seed', 0, 2 ** 31 - 1)
        self._pin(require_int(values, 'cpu_affinity', -1, os.cpu_count() - 1))
        self._priority = require_int(values, 'realtime_priority', 0, 99)
        self._next_truth_s = 0.0
        self.clock = DeviceClock(require_float(values, 'max_step_s', 0.0, 1.0), time.monotonic())
        signs = require_pair(values, 'encoder_signs', -1.0, 1.0)
        if any(sign not in (-1.0, 1.0) for sign in signs):
            raise ParameterError(f'encoder_signs must be 1 or -1 each, got {list(signs)}')
        self.device = FirmwareEmulator(plant, motor, state, now_s=0.0,
                                       pendulum_zero=values['pendulum_zero'],
                                       substep_s=require_float(values, 'substep_s', 1e-6, 0.01),
                                       held=values['hold_until_torque'], encoder_signs=signs)
        self.parser = protocol.PacketParser()
        self._random = random.Random(values['seed'])
        self._fault, self._fault_left = 'none', 0
        self._reconnect_at = None
        self.master = self.slave = None
        self._open()
        self.truth_pub = self.create_publisher(JointState, '~/true_state', qos.TRUTH)
        self._truth = JointState(name=list(JOINT_NAMES))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._initial_state = state
        self.create_service(Trigger, '~/hold', self._on_hold)
        self.get_logger().info(f'firmware emulator on {self.port} -> {self.slave_path}; plant '
                               f'{plant.reading}, start q = [{state[0]:.4f}, {state[1]:.4f}] rad, '
                               f'pendulum encoder zero: {values["pendulum_zero"]}')

    def _pin(self, cpu):
        if cpu >= 0:
            done, cpus = set_cpu_affinity(cpu)
            (self.get_logger().info if done else self.get_logger().warning)(
                f'emulator pinned to cpu {cpus}')

    def _prioritise(self):
        # From the loop, not the constructor: the middleware's threads, started with the node,
        # keep normal scheduling, and a process that only builds the node (a container, a
        # test) keeps its own. Only the thread that answers packets runs ahead of the host.
        done, scheduling = set_realtime_priority(self._priority)
        if self._priority > 0:
            (self.get_logger().info if done else self.get_logger().warning)(
                f'emulator loop: {scheduling}')

    def _declare_parameters(self):
        parameters = Parameters(self)
        add = parameters.add

        add('port', '/tmp/furuta_fake_device', 'symlink to the pseudo-terminal (the driver opens '
                                               'it as a serial port)')
        add('initial_positions_rad', [0.0, math.pi],
            '[q0, q1] at start, our convention (q1 = 0 upright)')
        add('initial_velocities_radps', [0.0, 0.0], '[dq0, dq1] at start')
        add('pendulum_zero', 'hanging', 'where RESET zeroes the pendulum encoder: hanging (the '
                                        "robot's procedure) or reset (where it is)")
        add('encoder_signs', list(UPSTREAM_ENCODER_SIGNS),
            "the device's [arm, pendulum] angle per ours: upstream's robot counts the pendulum "
            'as pi - q1 from hanging ([1, -1]; docs/hardware.md, "Directions")')
        add('substep_s', 0.0005, 'integration step between packets and period of the '
                                 "emulated firmware's loop passes, s")
        add('hold_until_torque', False, 'hold the pendulum at its start pose until the '
                                        'first packet with a duty (a hand letting go as the '
                                        'motor engages)')
        add('fault', 'none', f'inject a fault: one of {", ".join(FAULTS)}', read_only=False)
        add('fault_count', 3, 'answers a garbage, drop or truncate fault affects',
            read_only=False)
        add('disconnect_s', 1.0, 'how long a disconnect lasts, s')
        add('seed', 0, 'seed of the garbage bytes')
        add('truth_period_s', 0.01, 'publish ~/true_state at most this often, s')
        add('max_step_s', 0.005,
            "the physics advances at most this much between two turns of the emulator's loop "
            '(which turns at least every 2 ms): a longer interval is the host pausing the '
            'emulator, not simulated; 0 = wall time (furuta_ros.hardware.emulator.DeviceClock)')
        add('cpu_affinity', -1, "pin the emulator to this CPU core; the driver's "
                                'cpu_affinity on the same core stops both together (-1: any)')
        add('realtime_priority', 45, "SCHED_FIFO priority of the emulator's loop, below the "
                                     "driver's exchange loop (50): a microcontroller answers "
                                     "whatever the host's load (0: normal scheduling)")
        for name, value in load_parameters([PLANT_FILE], 'fake_device').items():
            add(name, value, f'plant parameter (default from {PLANT_FILE})')
        for name, value in load_parameters([MOTOR_FILE], 'fake_device').items():
            add(name, value, f'motor parameter (default from {MOTOR_FILE})')
        return parameters

    # -- the pseudo-terminal --
    def _open(self):
        self.master, self.slave, self.slave_path = open_pty(self.port)
        os.set_blocking(self.master, False)

    def _close(self):
        for fd in (self.master, self.slave):
            if fd is not None:
                os.close(fd)
        self.master = self.slave = None
        if os.path.islink(self.port):
            os.unlink(self.port)

    # -- faults --
    def _on_set_parameters(self, parameters):
        for parameter in parameters:
            if parameter.name == 'fault':
                if parameter.value not in FAULTS:
                    return SetParametersResult(successful=False,
                                               reason=f'fault must be one of {FAULTS}')
                self._start_fault(parameter.value)
            elif parameter.name == 'fault_count':
                if not isinstance(parameter.value, int) or not 1 <= parameter.value <= 10 ** 6:
                    return SetParametersResult(successful=False,
                                               reason='fault_count must be an integer in '
                                                      '[1, 1000000]')
                self.fault_count = parameter.value
        return SetParametersResult(successful=True)

    def _start_fault(self, kind):
        self._fault, self._fault_left = kind, self.fault_count
        self.device.frozen = kind == 'frozen_encoder'
        if kind == 'disconnect' and self.master is not None:
            self._close()
            self._reconnect_at = time.monotonic() + self.disconnect_s
        if kind != 'none':
            self.get_logger().warning(f'fault injected: {kind}')

    def _on_hold(self, _request, response):
        self.device.place(self._initial_state)
        response.success = True
        response.message = 'pendulum placed at its start pose and held until the next duty'
        self.get_logger().info(response.message)
        return response

    def _end_fault(self):
        self._fault = 'none'
        # Reported through the parameter, so `ros2 param get` shows the fault is over.
        self.set_parameters([Parameter('fault', value='none')])

    def _send(self, answer_bytes):
        fault = self._fault
        if fault in ('garbage', 'drop', 'truncate'):
            self._fault_left -= 1
            if fault == 'garbage':
                noise = bytes(self._random.randrange(256) for _ in range(5))
                answer_bytes = noise + answer_bytes
            elif fault == 'drop':
                answer_bytes = b''
            else:
                answer_bytes = answer_bytes[:protocol.ANSWER_SIZE // 2]
            if self._fault_left <= 0:
                self._end_fault()
        if answer_bytes:
            try:
                os.write(self.master, answer_bytes)
            except BlockingIOError:
                pass  # nobody reads: the host is gone; the bytes are lost as on a real link

    # -- the loop --
    def now_s(self):
        """Return the device's time: seconds since the node started, less its pauses."""
        return self.clock.read(time.monotonic())

    def drive(self, executor):
        """Answer packets as they come; advance the physics when idle (runtime.spin)."""
        self._prioritise()
        while running(self):
            if self.master is None:
                self._wait_disconnected()
            else:
                self._serve_once()
            executor.spin_once(timeout_sec=0.0)

    def _wait_disconnected(self):
        time.sleep(IDLE_TICK_S)
        self.device.advance(self.now_s())
        self._publish_truth()
        if time.monotonic() >= self._reconnect_at:
            self._open()
            self._end_fault()
            self.get_logger().info(f'reconnected: {self.port} -> {self.slave_path}')

    def _serve_once(self):
        ready, _, _ = select.select([self.master], [], [], IDLE_TICK_S)
        if not ready:
            self.device.advance(self.now_s())
            self._publish_truth()  # the plant goes on without packets: so does its truth
            return
        try:
            data = os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            return
        for command in self.parser.feed(data):
            now = self.now_s()
            answer = self.device.handle(command, now)
            self._send(protocol.pack_answer(answer))
            self._publish_truth()

    def _publish_truth(self):
        now = time.monotonic()
        if now < self._next_truth_s:
            return
        self._next_truth_s = now + self.truth_period_s
        q0, q1, dq0, dq1 = self.device.state
        msg = self._truth
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.position = [q0, q1]
        msg.velocity = [dq0, dq1]
        msg.effort = [self.device.torque_nm, 0.0]
        self.truth_pub.publish(msg)

    def close(self):
        """Remove the symlink and close the pseudo-terminal (runtime.run_node calls it)."""
        self._close()
        clock = self.clock
        self.get_logger().info(f'done: device time {clock.time_s:.3f} s, {clock.pauses} pauses '
                               f'of the emulator not simulated ({clock.paused_s:.3f} s), '
                               f'{self.device.watchdog_trips} watchdog trips')


def main(args=None):
    """Run the fake device node."""
    return run_node(FakeDevice, args)


if __name__ == '__main__':
    raise SystemExit(main())
