"""
hardware_driver: the Armandpl/furuta robot (or fake_device) behind the simulator's topic contract.

A lifecycle node (``ros2 lifecycle set /hardware_driver configure|activate|...``):

- configure: opens ``port`` (raw, 921600 baud) and, with ``reset_on_configure``, RESETs the
  device (encoders to zero: the pendulum must hang down then); the exchange loop starts, with
  zero duty;
- activate: /joint_states is published and the controller's torque reaches the motor;
- deactivate, cleanup, shutdown: zero duty (and the port closed for the last two).
``autostart`` configures and activates at start, for a run without a lifecycle manager.

The loop runs on absolute deadlines at ``rate_hz`` on the executor's thread: each cycle sends one
STEP packet (the torque through the motor model to a duty) and reads its answer, so the rate is
bounded by the link's round trip (measured and reported as ``rtt_*`` on /diagnostics). States go
out as the simulator's do (names, stamps at receipt, q1 = 0 upright, angles wrapped, SI units,
effort = the torque the duty gives). Between the controller and the motor sits
furuta_ros.hardware.safety.SafetySupervisor: command watchdog, saturation, arm soft limit,
revolution and runaway limits, stale encoders, e-stop (``~/estop``, latched), lost link; latched
faults hold zero torque until ``~/reset`` (std_srvs/Trigger). A failed port is reopened with
exponential backoff; the link fault it latched stays until ``~/reset``.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from . import qos
from .plant_simulator import COMMAND_TOPIC, STATE_TOPIC
from .runtime import declare, parameter_values, reject_undeclared, run_node, spin_until
from .runtime import ThrottledWarnings
from ..core.contract import InvalidMessage, JOINT_NAMES, torque_from_command
from ..core.params import load_parameters, ParameterError, require_float, require_int
from ..core.timing import LatencyHistogram, LoopStats
from ..hardware import protocol
from ..hardware.link import DeviceClient, LinkError, SerialLink
from ..hardware.motor import MotorParams
from ..hardware.safety import DriverLimits, SafetySupervisor, state_from_answer

MOTOR_FILE = 'motor_armandpl.yaml'
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class HardwareDriver(LifecycleNode):
    """The hardware driver node (see the module docstring)."""

    def __init__(self):
        super().__init__('hardware_driver')
        names = self._declare_parameters()
        reject_undeclared(self)
        values = parameter_values(self, names)
        self.limits = DriverLimits.from_parameters(values)
        self.motor = MotorParams.from_parameters(
            {k: v for k, v in values.items() if k.startswith('motor.')})
        self.port, self.baud = values['port'], require_int(values, 'baud', 1, 10 ** 7)
        self.period_ns = int(round(1e9 / require_float(values, 'rate_hz', 1.0, 10000.0)))
        self.answer_timeout_s = require_float(values, 'answer_timeout_s', 1e-4, 1.0)
        self.link_timeout_s = require_float(values, 'link_timeout_s', 1e-3, 60.0)
        backoff = values['reconnect_backoff_s']
        if len(backoff) != 2 or not 0.0 < backoff[0] <= backoff[1]:
            raise ParameterError('reconnect_backoff_s must be [first, longest], 0 < first <= '
                                 'longest')
        self.backoff_first_s, self.backoff_max_s = backoff
        self.reset_on_configure = values['reset_on_configure']
        self.autostart = values['autostart']
        self.supervisor = SafetySupervisor(self.limits)
        self.stats = LoopStats(self.period_ns * 1e-9)
        self.rtt = LatencyHistogram()
        self._warnings = ThrottledWarnings(self.get_logger())
        self.link = self.client = None
        self.lifecycle_state = 'unconfigured'
        self.active = False
        self.reconnects = 0
        self._backoff_s = self.backoff_first_s
        self._reconnect_at = None
        self._last_answer_s = None  # monotonic time of the newest valid answer
        self._command, self._command_ns = None, None
        self._state = None  # the newest measured (q0, q1, dq0, dq1)
        self.published = 0

        self.state_pub = self.create_lifecycle_publisher(JointState, STATE_TOPIC,
                                                         qos.STATE_PUBLISHER)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.SIGNALS)
        self.create_subscription(Float64MultiArray, COMMAND_TOPIC, self._on_command,
                                 qos.COMMAND_PLANT)
        self.create_service(Trigger, '~/estop', self._on_estop)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(require_float(values, 'stats_period_s', 0.01), self._publish_diagnostics)
        self._message = JointState(name=list(JOINT_NAMES))
        self.get_logger().info(
            f'port {self.port} at {self.baud} baud, {1e9 / self.period_ns:g} Hz, limit '
            f'{self.limits.max_torque_nm:g} N m (motor: {self.motor.stall_torque_nm:.2f} N m at '
            f'stall), watchdog {self.limits.command_timeout_s:g} s; '
            f'{"autostart" if self.autostart else "waiting for configure"}')

    def _declare_parameters(self):
        names = []

        def add(name, default, description):
            declare(self, name, default, description, read_only=True)
            names.append(name)

        add('port', '/dev/ttyACM0', 'serial port of the device (or the fake_device symlink)')
        add('baud', 921600, 'baud rate')
        add('rate_hz', 1000.0, 'exchange loop rate, Hz')
        add('answer_timeout_s', 0.005, 'wait this long for an answer, then flush and go on')
        add('link_timeout_s', 0.5, 'no valid answer for this long latches a link fault (the '
                                   "device's own watchdog stops the motor after 0.5 s)")
        add('reset_on_configure', True, 'RESET the device on configure (pendulum hanging!)')
        add('autostart', False, 'configure and activate at start')
        add('reconnect_backoff_s', [0.1, 2.0], '[first, longest] wait between reopen attempts')
        add('stats_period_s', 1.0, 'period of /diagnostics')
        defaults = DriverLimits()
        for name in DriverLimits.__dataclass_fields__:
            add(name, float(getattr(defaults, name)), 'safety limit or angle convention '
                                                      '(furuta_ros.hardware.safety)')
        for name, value in load_parameters([MOTOR_FILE], 'hardware_driver').items():
            add(name, value, f'motor parameter (default from {MOTOR_FILE})')
        return names

    # -- lifecycle --
    def on_configure(self, state):
        """Open the port and, if asked, RESET the device."""
        try:
            self._connect()
            if self.reset_on_configure:
                answer = self.client.exchange(protocol.pack_reset())
                if answer is None:
                    raise LinkError(f'no answer to RESET: {self.client.last_error}')
        except LinkError as error:
            self.get_logger().error(f'configure failed: {error}')
            self._disconnect()
            return FAILURE
        self.lifecycle_state = 'inactive'
        self.get_logger().info(f'configured: {self.port} open'
                               + (', device reset' if self.reset_on_configure else ''))
        return SUCCESS

    def on_activate(self, state):
        """Publish states and let the torque through."""
        self.active = True
        self.lifecycle_state = 'active'
        self.get_logger().info('active: torque enabled')
        return super().on_activate(state)

    def on_deactivate(self, state):
        """Zero torque; stop publishing."""
        self.active = False
        self.lifecycle_state = 'inactive'
        self._send_zero()
        self.get_logger().info('inactive: zero torque')
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        """Zero torque and close the port."""
        return self._release_port('unconfigured')

    def on_shutdown(self, state):
        """Zero torque and close the port."""
        return self._release_port('finalized')

    def on_error(self, state):
        """Zero torque and close the port: back to unconfigured."""
        return self._release_port('unconfigured')

    def _release_port(self, next_state):
        self.active = False
        self._send_zero()
        self._disconnect()
        self.lifecycle_state = next_state
        return SUCCESS

    # -- the port --
    def _connect(self):
        self.link = SerialLink(self.port, self.baud)
        self.client = DeviceClient(self.link, self.answer_timeout_s)
        self._last_answer_s = time.monotonic()

    def _disconnect(self):
        if self.link is not None:
            self.link.close()
        self.link = None
        self._reconnect_at = None

    def _send_zero(self):
        """Best effort: command zero duty once (the device's own watchdog is the backstop)."""
        if self.client is None:
            return
        try:
            self.client.exchange(protocol.pack_step(False, 0))
        except LinkError:
            pass

    def _lose_link(self, error):
        self.supervisor.latch('link', str(error))
        self._warnings.warn(f'link lost: {error}; reopening in {self._backoff_s:g} s')
        if self.link is not None:
            self.link.close()
        self.link = None
        self._reconnect_at = time.monotonic() + self._backoff_s
        self._backoff_s = min(2.0 * self._backoff_s, self.backoff_max_s)

    def _try_reconnect(self):
        if self._reconnect_at is None or time.monotonic() < self._reconnect_at:
            return
        previous = self.client
        try:
            self._connect()
        except LinkError as error:
            self._warnings.warn(f'reopen failed: {error}; next in {self._backoff_s:g} s')
            self._reconnect_at = time.monotonic() + self._backoff_s
            self._backoff_s = min(2.0 * self._backoff_s, self.backoff_max_s)
            return
        if previous is not None:  # keep the link counters over the whole run
            for name in ('exchanges', 'timeouts', 'short_answers', 'bad_answers'):
                setattr(self.client, name, getattr(previous, name))
        self.reconnects += 1
        self._backoff_s = self.backoff_first_s
        self._reconnect_at = None
        self.get_logger().warning(f'reconnected to {self.port}; torque stays off until ~/reset')

    # -- callbacks --
    def _on_command(self, msg):
        try:
            torque = torque_from_command(msg.data)
        except InvalidMessage as error:
            self._warnings.warn(f'command rejected: {error}')
            return
        self._command, self._command_ns = torque, time.monotonic_ns()

    def _on_estop(self, _request, response):
        self.supervisor.latch('estop', 'e-stop requested')
        self.get_logger().warning('e-stop: zero torque until ~/reset')
        response.success, response.message = True, 'e-stop latched: zero torque until ~/reset'
        return response

    def _on_reset(self, _request, response):
        if self.link is None:
            response.success = False
            response.message = 'the port is not open: nothing to reset yet'
            return response
        cleared = self.supervisor.reset()
        self._command, self._command_ns = None, None  # a fresh command is needed
        response.success = True
        response.message = ('cleared: ' + ', '.join(sorted(cleared))) if cleared else 'no fault'
        self.get_logger().info(response.message)
        return response

    # -- the loop --
    def drive(self, executor):
        """Run the exchange loop on the executor's thread (runtime.spin)."""
        next_autostart = time.monotonic()
        period = self.period_ns
        start = time.monotonic_ns()
        k, last_tick = 0, start
        while rclpy.ok(context=self.context) and self.lifecycle_state != 'finalized':
            k += 1
            deadline = start + k * period
            spin_until(lambda timeout_s: executor.spin_once(timeout_sec=timeout_s), deadline)
            now = time.monotonic_ns()
            if now - deadline > period:
                k = (now - start) // period  # a missed tick is not made up for
            if self.autostart and self.lifecycle_state == 'unconfigured' and (
                    time.monotonic() >= next_autostart):
                next_autostart = self._autostart()
            if self.link is None:
                self._try_reconnect()
                continue
            self._cycle(now, deadline, last_tick)
            last_tick = now

    def _autostart(self):
        """Configure and activate; return when to try again if the port is not there yet."""
        self.trigger_configure()
        if self.lifecycle_state == 'inactive':
            self.trigger_activate()
            self.autostart = False  # once: a later cleanup by the user stays a cleanup
        return time.monotonic() + self.backoff_max_s

    def _cycle(self, now_ns, deadline_ns, last_tick_ns):
        age = None if self._command_ns is None else (now_ns - self._command_ns) * 1e-9
        wanted = self.supervisor.torque(self._command if self.active else None, age,
                                        self._last_arm_angle())
        arm_speed = self._state[2] if self._state is not None else 0.0
        duty, applied = self.motor.duty_for(wanted, arm_speed) if wanted else (0.0, 0.0)
        negative, duty_u16 = protocol.duty_of(duty)
        sent = protocol.Command(protocol.STEP, negative=negative, duty=duty_u16)
        tic = time.monotonic()
        try:
            answer = self.client.exchange(protocol.pack_step(negative, duty_u16), sent)
        except LinkError as error:
            self._lose_link(error)
            return
        self.rtt.record(time.monotonic() - tic)
        self.stats.record((now_ns - last_tick_ns) * 1e-9, (now_ns - deadline_ns) * 1e-9,
                          answer is not None, age if age is not None else math.inf)
        if answer is None:
            self._warnings.warn(f'exchange failed: {self.client.last_error}')
            silent_s = time.monotonic() - self._last_answer_s
            if silent_s >= self.link_timeout_s:
                self.supervisor.latch('link', f'no valid answer for {silent_s * 1e3:.0f} ms: '
                                              f'{self.client.last_error}')
            return
        self._last_answer_s = time.monotonic()
        state = state_from_answer(answer, self.limits)
        self._state = state
        self.supervisor.observe(state, now_ns * 1e-9, applied)
        if self.active:
            self._publish_state(state, applied)

    def _last_arm_angle(self):
        return self._state[0] if self._state is not None else 0.0

    def _publish_state(self, state, applied):
        msg = self._message
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.position = [state[0], state[1]]
        msg.velocity = [state[2], state[3]]
        msg.effort = [applied, 0.0]
        tic = time.monotonic()
        self.state_pub.publish(msg)
        took = time.monotonic() - tic
        if took > 0.005:
            self._warnings.warn(f'publishing a state took {took * 1e3:.0f} ms')
        self.published += 1

    # -- diagnostics --
    def _publish_diagnostics(self):
        supervisor = self.supervisor
        status = DiagnosticStatus(name='hardware_driver: device', hardware_id=self.port)
        if supervisor.faults:
            status.level = DiagnosticStatus.ERROR
            status.message = 'fault: ' + '; '.join(f'{k}: {v}'
                                                   for k, v in sorted(supervisor.faults.items()))
        elif supervisor.warnings or not self.active:
            status.level = DiagnosticStatus.WARN
            status.message = self.lifecycle_state + ''.join(
                f'; {k}: {v}' for k, v in sorted(supervisor.warnings.items()))
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'active'
        summary = self.stats.summary()
        self.stats.window_reset()
        values = {'state': self.lifecycle_state, 'faults': ','.join(sorted(supervisor.faults)),
                  'warnings': ','.join(sorted(supervisor.warnings)),
                  'link': 'open' if self.link is not None else 'closed',
                  'reconnects': self.reconnects, 'published_states': self.published,
                  **{k: f'{v:.9g}' for k, v in summary.items()}, **self._link_figures()}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def _link_figures(self):
        figures = {}
        if self.client is not None:
            for name in ('exchanges', 'timeouts', 'short_answers', 'bad_answers'):
                figures[name] = getattr(self.client, name)
        for q in (50, 99):
            value = self.rtt.percentile(q)
            if value is not None:
                figures[f'rtt_p{q}_s'] = f'{value:.6f}'
        if self.rtt.count:
            figures['rtt_max_s'] = f'{self.rtt.max_s:.6f}'
        return figures

    def close(self):
        """Zero torque, close the port, report the run (runtime.run_node calls it)."""
        self.active = False
        self._send_zero()
        self._disconnect()
        figures = {'published_states': self.published, 'reconnects': self.reconnects,
                   **self._link_figures(), 'faults': ','.join(sorted(self.supervisor.faults))}
        self.get_logger().info('done: ' + ', '.join(f'{k}={v}' for k, v in figures.items()))


def main(args=None):
    """Run the hardware driver node."""
    return run_node(HardwareDriver, args)


if __name__ == '__main__':
    raise SystemExit(main())
