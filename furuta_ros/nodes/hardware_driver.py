"""
hardware_driver: the Armandpl/furuta robot (or fake_device) behind the simulator's topic contract.

A lifecycle node (``ros2 lifecycle set /hardware_driver configure|activate|...``):

- configure: opens ``port`` (raw, 921600 baud) and, with ``reset_on_configure``, RESETs the
  device (encoders to zero: the pendulum must hang down then); the exchange loop starts, with
  zero duty;
- activate: /joint_states is published and the controller's torque reaches the motor;
- deactivate, cleanup, shutdown: zero duty (and the port closed for the last two).
``autostart`` configures and activates at start, for a run without a lifecycle manager.

The serial exchange runs in a child process (furuta_ros.hardware.exchange), on absolute
deadlines at ``rate_hz``: each cycle sends one STEP packet (the torque through the motor model to
a duty) and reads its answer, so the rate is bounded by the link's round trip (``rtt_*`` on
/diagnostics). This node only passes messages: commands in (each with the time it received
them), states out as the simulator's are (names, stamps at measurement, q1 = 0 upright, angles
wrapped, SI units, effort = the torque the duty over the period that ended at the state gives,
as the simulator's), and with each state ``~/motor`` (std_msgs/Float64MultiArray, ``data =
[stamp_s, duty, supply_v, device_s]``: the state's stamp in s, the signed duty fraction over
that same period, the supply it is a fraction of, and the device's own clock at the measurement
in s, wrapping at 2^32 us as the firmware's micros() does; ``furuta-ros identify`` fits the motor
from them, on the device's clock: the stamps are the host's, at the answer's arrival).
Nothing this process does (a publish
blocked in the middleware, the interpreter lock) holds the motor's duty: the loop's command
watchdog sees the commands stop and zeroes the torque. Between the controller and the motor sits
furuta_ros.hardware.safety.SafetySupervisor: command watchdog, saturation, arm soft limit,
revolution and runaway limits, stale encoders, e-stop (``~/estop``, latched), lost link; latched
faults hold zero torque until ``~/reset`` (std_srvs/Trigger). A failed port is reopened with
exponential backoff; the link fault it latched stays until ``~/reset``. If this node dies, the
loop zeroes the torque and ends; if the loop dies, this node reports it and exits with code 1.
"""

import os
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from . import qos
from .peers import SolePublisher
from .runtime import command_torque, Parameters, run_node
from .runtime import ThrottledWarnings
from ..core.cdr import Float64ArrayWriter, JointStateLayout
from ..core.contract import COMMAND_TOPIC, DIAGNOSTICS_TOPIC
from ..core.contract import MOTOR_FIELDS, MOTOR_TOPIC, STATE_TOPIC
from ..core.motor import MotorParams
from ..core.observer import ObserverNoise
from ..core.params import load_parameters, ParameterError, require_choice, require_float
from ..core.params import require_int, require_pair
from ..core.plant import PlantParams
from ..hardware.exchange import ExchangeProcess, ExchangeSettings
from ..hardware.safety import DriverLimits
from ..hardware.selftest import SelfTestSettings

MOTOR_FILE = 'motor_armandpl.yaml'
PLANT_FILE = 'plant_armandpl.yaml'  # the observer's model
VELOCITY_ESTIMATES = ('observer', 'firmware')
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


def _self_test_settings(values):
    """Return the self-test's settings (checked whether it runs or not), None if off."""
    pulse = SelfTestSettings(
        duty=require_float(values, 'self_test_duty', 0.0, 0.5, inclusive=False),
        pulse_s=require_float(values, 'self_test_pulse_s', 0.005, 0.5))
    return pulse if values['self_test'] else None


def _observer_settings(values):
    """Return the observer's ExchangeSettings (its model and noise, checked either way)."""
    plant = PlantParams.from_parameters(
        {k: v for k, v in values.items() if k.startswith(('plant.', 'friction.'))})
    noise = ObserverNoise(
        torque_noise_nm=require_float(values, 'observer.torque_noise_nm', 0.0, 10.0,
                                      inclusive=False),
        voltage_noise_v=require_float(values, 'observer.voltage_noise_v', 0.0, 100.0))
    observer = require_choice(values, 'velocity_estimate', VELOCITY_ESTIMATES) == 'observer'
    return {'plant': plant if observer else None, 'observer_noise': noise}


class HardwareDriver(LifecycleNode):
    """The hardware driver node (see the module docstring)."""

    def __init__(self, **node_options):
        super().__init__('hardware_driver', **node_options)
        # rclpy 7.1's change_state service raises ("Transition is not registered") for a
        # transition the current state does not have, and the exception ends the process:
        # such a request is refused here, with its reason, and the node runs on.
        self._serve_change_state = self._service_change_state.callback
        self._service_change_state.callback = self._on_change_state
        values = self._declare_parameters().values()
        self.settings = self._settings(values)
        self.reset_on_configure = values['reset_on_configure']
        self.autostart = values['autostart']
        self._warnings = ThrottledWarnings(self.get_logger())
        self.lifecycle_state = 'unconfigured'
        self.exit_code = 0
        self._finished = threading.Event()
        self._status = {}
        self._published = 0  # the number of the newest state published
        self._last_stamp_ns = 0
        self.state_pub = self.create_lifecycle_publisher(JointState, STATE_TOPIC,
                                                         qos.STATE_PUBLISHER)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, qos.SIGNALS)
        self.motor_pub = self.create_lifecycle_publisher(Float64MultiArray, MOTOR_TOPIC,
                                                         qos.SIGNALS)
        # Both written as CDR bytes (core.cdr): a message object's conversion costs more.
        self._motor = Float64ArrayWriter(((','.join(MOTOR_FIELDS), len(MOTOR_FIELDS),
                                           len(MOTOR_FIELDS)),))
        self._state_layout = JointStateLayout()
        self.create_subscription(Float64MultiArray, COMMAND_TOPIC, self._on_command,
                                 qos.COMMAND_PLANT, raw=True)  # read in place
        self.create_service(Trigger, '~/estop', self._on_estop)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._sole_driver = SolePublisher(self, STATE_TOPIC)
        self.create_timer(self.settings.stats_period_s, self._publish_diagnostics)
        self.exchange = ExchangeProcess(self.settings, self._on_loop_message,
                                        self._on_loop_exit)
        if self.autostart:
            self._autostart_timer = self.create_timer(self.settings.backoff_s[1],
                                                      self._autostart)
            self._autostart()
        limits, motor = self.settings.limits, self.settings.motor
        self.get_logger().info(
            f'port {self.settings.port} at {self.settings.baud} baud, '
            f'{1.0 / self.settings.period_s:g} Hz, limit {limits.max_torque_nm:g} N m (motor: '
            f'{motor.stall_torque_nm:.2f} N m at stall), watchdog {limits.command_timeout_s:g} '
            f's; velocities: {self._velocity_source()}; exchange loop in process '
            f'{self.exchange.pid}; {"autostart" if self.autostart else "waiting for configure"}')

    def _velocity_source(self):
        plant = self.settings.plant
        if plant is None:
            return "the firmware's"
        return (f'observer on plant {plant.reading} (a = {plant.k[0]:.4g} kg m^2), winding '
                f'{self.settings.motor.inductance_h:g} H')

    def _declare_parameters(self):
        parameters = Parameters(self)
        add = parameters.add

        add('port', '/dev/ttyACM0', 'serial port of the device (or the fake_device symlink)')
        add('baud', 921600, 'baud rate')
        add('rate_hz', 1000.0, 'exchange loop rate, Hz')
        add('answer_timeout_s', 0.005, 'wait this long for an answer, then flush and go on')
        add('command_grace_s', 0.0005, 'at a deadline with no command yet for the newest '
                                       'state, wait up to this long for it (0: never)')
        add('link_timeout_s', 0.5, 'no valid answer for this long latches a link fault (the '
                                   "device's own watchdog stops the motor after 0.5 s)")
        add('reset_on_configure', True, 'RESET the device on configure (pendulum hanging!)')
        add('self_test', False, 'at configure, pulse the motor and refuse a wrong direction, a '
                                'pendulum off hanging or a slow link (hardware/selftest.py)')
        add('self_test_duty', SelfTestSettings.duty, "the self-test pulse's duty fraction")
        add('self_test_pulse_s', SelfTestSettings.pulse_s, "the self-test pulse's length, s")
        add('autostart', False, 'configure and activate at start')
        add('reconnect_backoff_s', [0.1, 2.0], '[first, longest] wait between reopen attempts')
        add('stats_period_s', 1.0, 'period of /diagnostics')
        add('realtime_priority', 50, 'SCHED_FIFO priority of the exchange loop (1-99; 0: normal '
                                     'scheduling; needs CAP_SYS_NICE or rtprio in limits.conf)')
        add('cpu_affinity', -1, 'pin the exchange loop to this CPU core (-1: any core)')
        defaults = DriverLimits()
        for name in DriverLimits.__dataclass_fields__:
            value = getattr(defaults, name)
            add(name, value if isinstance(value, str) else float(value),
                DriverLimits.description(name))
        for name, value in load_parameters([MOTOR_FILE], 'hardware_driver').items():
            add(name, value, f'motor parameter (default from {MOTOR_FILE})')
        add('velocity_estimate', 'observer', 'the velocities published: observer (from the '
                                             'angles, the duty and the plant.* model) or '
                                             "firmware (the device's 5 ms filter)")
        for name, value in load_parameters([PLANT_FILE], 'hardware_driver').items():
            add(name, value, f"the observer's model (default from {PLANT_FILE})")
        for name in ('torque_noise_nm', 'voltage_noise_v'):
            add(f'observer.{name}', getattr(ObserverNoise, name),
                "the observer's process noise per period (furuta_ros.core.observer)")
        return parameters

    @staticmethod
    def _settings(values):
        backoff = require_pair(values, 'reconnect_backoff_s', 1e-3, 60.0)
        if not backoff[0] <= backoff[1]:
            raise ParameterError('reconnect_backoff_s must be [first, longest], 0 < first <= '
                                 'longest')
        return ExchangeSettings(
            port=values['port'], baud=require_int(values, 'baud', 1, 10 ** 7),
            period_s=1.0 / require_float(values, 'rate_hz', 1.0, 10000.0),
            answer_timeout_s=require_float(values, 'answer_timeout_s', 1e-4, 1.0),
            link_timeout_s=require_float(values, 'link_timeout_s', 1e-3, 60.0),
            command_grace_s=require_float(values, 'command_grace_s', 0.0, 0.1),
            backoff_s=tuple(backoff),
            stats_period_s=require_float(values, 'stats_period_s', 0.01, 3600.0),
            realtime_priority=require_int(values, 'realtime_priority', 0, 99),
            cpu_affinity=require_int(values, 'cpu_affinity', -1, os.cpu_count() - 1),
            limits=DriverLimits.from_parameters(values),
            self_test=_self_test_settings(values),
            motor=MotorParams.from_parameters(
                {k: v for k, v in values.items() if k.startswith('motor.')}),
            **_observer_settings(values))

    # -- lifecycle --
    def _on_change_state(self, request, response):
        available = {(t[0], t[1]) for t in self._state_machine.available_transitions}
        wanted = request.transition
        if not any(wanted.id == tid if not wanted.label else wanted.label == label
                   for tid, label in available):
            current = self._state_machine.current_state[1]
            self.get_logger().warning(
                f'transition {wanted.label or wanted.id} refused: not available in state '
                f'{current} (available: {", ".join(sorted(label for _, label in available))})')
            response.success = False
            return response
        return self._serve_change_state(request, response)

    def _transition(self, request, *args, next_state):
        success, message = self.exchange.request(request, *args)
        if not success:
            self.get_logger().error(f'{request} failed: {message}')
            return FAILURE
        self.lifecycle_state = next_state
        self.get_logger().info(f'{next_state}: {message}')
        return SUCCESS

    def on_configure(self, state):
        """Open the port and, if asked, RESET the device."""
        return self._transition('configure', self.reset_on_configure, next_state='inactive')

    def on_activate(self, state):
        """Publish states and let the torque through."""
        result = self._transition('activate', next_state='active')
        return super().on_activate(state) if result == SUCCESS else result

    def on_deactivate(self, state):
        """Zero torque; stop publishing."""
        result = self._transition('deactivate', next_state='inactive')
        return super().on_deactivate(state) if result == SUCCESS else result

    def on_cleanup(self, state):
        """Zero torque and close the port."""
        return self._transition('release', next_state='unconfigured')

    def on_shutdown(self, state):
        """Zero torque and close the port."""
        return self._transition('release', next_state='finalized')

    def on_error(self, state):
        """Zero torque and close the port: back to unconfigured."""
        return self._transition('release', next_state='unconfigured')

    def _autostart(self):
        """Configure and activate; the timer tries again while the port is not there yet."""
        if self.lifecycle_state == 'unconfigured':
            self.trigger_configure()
        if self.lifecycle_state == 'inactive':
            self.trigger_activate()
        if self.lifecycle_state == 'active':  # once: a later cleanup by the user stays one
            self.destroy_timer(self._autostart_timer)

    # -- from the controller and the user --
    def _on_command(self, serialized):
        torque = command_torque(serialized, self._warnings)
        if torque is None:
            return
        self.exchange.send(('command', torque, time.monotonic_ns(), self._published))

    def _on_estop(self, _request, response):
        response.success, response.message = self.exchange.request('estop')
        self.get_logger().warning(f'e-stop: {response.message}')
        return response

    def _on_reset(self, _request, response):
        response.success, response.message = self.exchange.request('reset')
        self.get_logger().info(f'reset: {response.message}')
        return response

    # -- from the exchange loop (its reader thread) --
    def _on_loop_message(self, message):
        kind = message[0]
        if kind == 'state':
            self._publish_state(*message[1:])
        elif kind == 'status':
            self._status = message[1]
        elif kind == 'warn':
            self._warnings.warn(message[1])
        else:
            self.get_logger().info(message[1])

    def _publish_state(self, number, stamp_ns, q0, q1, dq0, dq1, applied, duty, device_us):
        stamp_ns = max(stamp_ns, self._last_stamp_ns + 1)  # strictly newer, whatever the clock
        self._last_stamp_ns = stamp_ns
        tic = time.monotonic()
        self.state_pub.publish(self._state_layout.write(stamp_ns, (q0, q1), (dq0, dq1),
                                                        (applied, 0.0)))
        self.motor_pub.publish(self._motor((stamp_ns * 1e-9, duty, self.settings.motor.supply_v,
                                            device_us * 1e-6)))
        self._published = number
        took = time.monotonic() - tic
        if took > 0.005:
            self._warnings.warn(f'publishing a state took {took * 1e3:.0f} ms')

    def _on_loop_exit(self, exitcode):
        self.get_logger().error(f'the exchange process ended (exit code {exitcode}): no link to '
                                'the device (its own watchdog stops the motor); exiting')
        self.exit_code = 1
        self._finished.set()

    def finished(self):
        """Return True once the node should end (runtime.spin asks)."""
        return self._finished.is_set()

    # -- diagnostics --
    def _publish_diagnostics(self):
        figures = dict(self._status)
        faults, warnings = figures.pop('faults', {}), figures.pop('warnings', {})
        status = DiagnosticStatus(name='hardware_driver: device', hardware_id=self.settings.port)
        if faults:
            status.level = DiagnosticStatus.ERROR
            status.message = 'fault: ' + '; '.join(f'{k}: {v}' for k, v in sorted(faults.items()))
        elif warnings or self.lifecycle_state != 'active':
            status.level = DiagnosticStatus.WARN
            status.message = self.lifecycle_state + ''.join(
                f'; {k}: {v}' for k, v in sorted(warnings.items()))
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'active'
        values = {'state': self.lifecycle_state, 'faults': ','.join(sorted(faults)),
                  'warnings': ','.join(sorted(warnings)), **figures}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self._sole_driver.check()
        array = DiagnosticArray(
            status=[status, self._sole_driver.status('hardware_driver: states')])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def close(self):
        """Stop the exchange loop (zero torque, port closed), report the run (run_node)."""
        self.exchange.stop()
        figures = dict(self._status)
        faults = figures.pop('faults', {})
        figures.pop('warnings', None)
        keys = ('published_states', 'reconnects', 'exchanges', 'timeouts', 'short_answers',
                'bad_answers', 'rtt_p50_s', 'rtt_p99_s', 'rtt_max_s', 'loop_delay_p50_s',
                'loop_delay_p99_s', 'loop_delay_max_s')
        line = ', '.join(f'{k}={figures[k]}' for k in keys if k in figures)
        self.get_logger().info(f'done: {line}, faults={",".join(sorted(faults))}')


def main(args=None):
    """Run the hardware driver node."""
    return run_node(HardwareDriver, args)


if __name__ == '__main__':
    raise SystemExit(main())
