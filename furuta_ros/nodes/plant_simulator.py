"""
plant_simulator: the core plant stepped on its own clock, publishing /joint_states.

Two modes (parameter ``mode``):

- ``realtime``: a dedicated loop on absolute deadlines (start + k * period, never "sleep one
  period from now", which drifts), not an rclpy timer; it spins the executor while it waits.
  At tick k it integrates the period that ended, under the newest command (zero-order hold: a
  command that arrived within the period is applied over that whole period, the usual zero-delay
  idealisation; one that missed the tick waits for the next) and the disturbance in force at
  the start of the period, then publishes state k.
- ``lockstep``: publishes /clock = k * period and state k, then waits for the command answering
  state k before it integrates period k. The graph then computes exactly what the offline
  simulator computes, as fast as DDS allows.

Both: command watchdog (no fresh command for ``command_timeout_s``: zero torque, logged once),
torque saturation (a command beyond ``max_torque_nm`` and a disturbance beyond
``max_disturbance_nm`` are clamped, with a throttled warning), ``~/reset`` (std_srvs/Trigger)
back to the initial state, disturbances from /disturbance (sensor_msgs/JointState events, see
furuta_ros.core.disturbance), loop statistics on /diagnostics (diagnostic_msgs/DiagnosticArray)
every ``stats_period_s``. ``effort`` of each state holds the torques applied on each joint over
the period that ended at it.

The plant refuses to start when another node publishes /joint_states already (two plants
against one controller), and reports a second publisher of the states or the command while it
runs, in its log and on /diagnostics. A state that is not finite after a step (it cannot be,
with the torques clamped and the step checked against the plant's fastest mode, core.plant
``check_step``) is never published: the plant logs an error and resets. A rate beyond the
plausible ``pi * rate_hz`` (core.plausibility) is reported. ``use_sim_time``
cannot change while it runs.

A voltage-driven motor (``motor.enabled`` and ``motor.*``, e.g. config/motor_qube_servo2.yaml):
the saturated command becomes the volts a driver would send at the arm's speed, clipped to the
supply, and the arm gets what they give (core.motor, as ``Scenario.motor_files`` offline).
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from . import qos
from .peers import INSTANCE, PeerConflict, Seniority, SolePublisher
from .runtime import command_torque, Parameters, run_node
from .runtime import running, spin_until, ThrottledWarnings, wait_for_acks
from ..core import disturbance
from ..core.cdr import clock_message, JointStateLayout
from ..core.contract import CLOCK_TOPIC, COMMAND_TOPIC, DIAGNOSTICS_TOPIC, DISTURBANCE_TOPIC
from ..core.contract import InvalidMessage, joint_torques, ns_from_stamp
from ..core.contract import STATE_TOPIC, wrap_angle
from ..core.controllers import ARM_ANGLE_MAX_RAD, TORQUE_LIMIT_MAX_NM
from ..core.motor import MotorParams
from ..core.params import load_parameters, require_choice, require_float
from ..core.params import require_int, require_pair
from ..core.plant import DEFAULT_PLANT_FILE, FRICTION_DEFAULTS, FurutaPlant, PlantParams
from ..core.plausibility import sampling_rate_bound
from ..core.timing import LatencyHistogram, LoopStats

MODES = ('realtime', 'lockstep')
READERS_STEADY_S = 0.3  # the graph's readers must all be matched and unchanged this long
PEER_CHECK_S = 0.5  # how often the graph is asked for a second publisher (200 us a lookup)


class PlantSimulator(Node):
    """The plant simulator node (see the module docstring)."""

    def __init__(self, **node_options):
        super().__init__('plant_simulator', **node_options)
        values = self._declare_parameters().values()
        self.params = PlantParams.from_parameters(values)
        self.mode = require_choice(values, 'mode', MODES)
        rate = require_float(values, 'rate_hz', 1.0, 20000.0)
        self.period_ns = int(round(1e9 / rate))
        self.max_torque_nm = require_float(values, 'max_torque_nm', 0.0, TORQUE_LIMIT_MAX_NM,
                                           inclusive=False)
        self.max_disturbance_nm = require_float(values, 'max_disturbance_nm', 0.0,
                                                TORQUE_LIMIT_MAX_NM)
        self.command_timeout_ns = int(1e9 * require_float(values, 'command_timeout_s', 1e-4,
                                                          60.0))
        self.duration_ns = int(1e9 * require_float(values, 'duration_s', 0.0, 1e7))
        self.peer_timeout_s = require_float(values, 'peer_timeout_s', 0.0, 3600.0)
        self.wait_for_subscribers = require_int(values, 'wait_for_subscribers', 0, 1000)
        self.wait_for_controller = bool(values['wait_for_controller'])
        stats_period = require_float(values, 'stats_period_s', 0.01, 3600.0)
        # The start must be a state the plant's own stream could carry (core.plausibility).
        positions = require_pair(values, 'initial_positions_rad', -ARM_ANGLE_MAX_RAD,
                                 ARM_ANGLE_MAX_RAD)
        velocities = require_pair(values, 'initial_velocities_radps',
                                  -sampling_rate_bound(rate), sampling_rate_bound(rate))
        self._rate_bound = sampling_rate_bound(rate)
        self.plant = FurutaPlant(self.params, self.period_ns * 1e-9,
                                 require_int(values, 'substeps', 1, 1000),
                                 (positions[0], positions[1], velocities[0], velocities[1]))
        self.publish_clock = values['publish_clock'] or self.mode == 'lockstep'
        motor = MotorParams.from_parameters(values)  # checked even when off
        self.motor = motor if values['motor.enabled'] else None

        self._command = 0.0
        self._command_seq = 0
        self._command_ns = None  # monotonic arrival time of the newest command
        self._reset_requested = False
        self._stop = False
        self._done = False
        self.schedule = disturbance.Schedule()
        self.stats = LoopStats(self.period_ns * 1e-9)
        self.latency = LatencyHistogram()
        self._published_ns = None  # monotonic time of the newest state, until answered
        self._served_total = 0
        self._published_states = 0  # reported at the end, to count a recording against
        self.executor_kind = values['executor']
        self._watchdog_tripped = False
        self._warnings = ThrottledWarnings(self.get_logger())
        self._last_step_ns = None  # start of the newest period integrated, plant time
        self.exit_code = 0

        self.state_pub = self.create_publisher(
            JointState, STATE_TOPIC,
            qos.STATE_PUBLISHER_LOCKSTEP if self.mode == 'lockstep' else qos.STATE_PUBLISHER)
        self.clock_pub = (self.create_publisher(Clock, CLOCK_TOPIC, qos.CLOCK)
                          if self.publish_clock else None)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, qos.SIGNALS)
        self.command_sub = self.create_subscription(
            Float64MultiArray, COMMAND_TOPIC, self._on_command,
            qos.keep_last(require_int(values, 'command_queue_depth', 1, 10000)), raw=True)
        self.create_subscription(JointState, DISTURBANCE_TOPIC, self._on_disturbance,
                                 qos.DISTURBANCE_PLANT)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._sole_plant = SolePublisher(self, STATE_TOPIC)
        self._seniority = Seniority(self, ('plant_simulator: loop',), 'run_periods',
                                    seniors=('hardware_driver: device',))
        self._yield_reason = None
        self._one_controller = SolePublisher(self, COMMAND_TOPIC, own=0, allowed=1)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(stats_period, self._publish_stats)
        self.create_timer(PEER_CHECK_S, self._check_peers)
        self._state_layout = JointStateLayout()  # states written as CDR bytes (core.cdr)
        self.get_logger().info(
            f'{self.mode} at {1e9 / self.period_ns:g} Hz, reading {self.params.reading}, '
            f'friction {"on" if self.params.friction else "off"}, start q = '
            f'[{positions[0]:.4f}, {positions[1]:.4f}] rad, watchdog '
            f'{self.command_timeout_ns * 1e-9:g} s, limit {self.max_torque_nm:g} N m'
            + ('' if self.motor is None else
               f', motor {self.motor.supply_v:g} V (stall {self.motor.stall_torque_nm:.3g} N m)'))

    # -- parameters ---------------------------------------------------------------------------
    def _declare_parameters(self):
        plant_defaults = load_parameters([DEFAULT_PLANT_FILE], 'plant_simulator')
        parameters = Parameters(self)
        add = parameters.add

        add('mode', 'realtime', 'realtime (wall clock, zero-order hold) or lockstep (sim time)')
        add('rate_hz', 1000.0, 'plant loop and /joint_states rate, Hz')
        add('substeps', 1, 'RK4 substeps per period')
        add('initial_positions_rad', [0.0, math.radians(30.0)], '[q0, q1] at start and reset')
        add('initial_velocities_radps', [0.0, 0.0], '[dq0, dq1] at start and reset')
        add('max_torque_nm', 50.0, 'arm torque saturation, N m')
        add('max_disturbance_nm', 50.0,
            "a disturbance torque beyond this is clamped, N m: the arm's own limit by "
            'default, the largest torque the integrator step is checked for (docs/robustness.md)')
        add('command_timeout_s', 0.05,
            'watchdog: zero torque when no command is fresher than this; in lockstep, how long '
            'to wait for the command of a state (wall time)')
        add('command_queue_depth', qos.COMMAND_PLANT.depth,
            'depth of the command reader; 1: the newest command wins (docs/robustness.md, '
            'bench/bench_flood.py)')
        add('duration_s', 0.0, 'stop after this much plant time; 0 runs until shut down')
        add('peer_timeout_s', 30.0, 'wait at most this long for the peers before starting')
        add('wait_for_controller', True,
            'also wait (peer_timeout_s at most) for a publisher of commands before starting')
        add('wait_for_subscribers', 1,
            'start once this many /joint_states subscribers are matched (lockstep also waits '
            'for a command publisher); 0 starts at once')
        add('stats_period_s', 1.0, 'period of the loop statistics on /diagnostics')
        add('publish_clock', False, 'publish /clock (always on in lockstep)')
        add('executor', 'events', 'events (rclpy.experimental.EventsExecutor) or single')
        for name, value in plant_defaults.items():
            add(name, value, f'plant parameter (default from {DEFAULT_PLANT_FILE})')
        for name, value in FRICTION_DEFAULTS.items():
            add(name, value, 'joint friction (config/friction_adams.yaml)')
        add('motor.enabled', False, 'put a voltage-driven motor between command and arm')
        for name, value in vars(MotorParams()).items():
            add(f'motor.{name}', value, 'the motor, with motor.enabled (config/motor_*.yaml)')
        return parameters

    # -- callbacks ------------------------------------------------------------------------------
    def _on_command(self, serialized):
        torque = command_torque(serialized, self._warnings)
        if torque is None:
            return
        if abs(torque) > self.max_torque_nm:
            self._warnings.warn(f'command {torque:.6g} N m beyond the limit '
                                f'{self.max_torque_nm:g} N m: clamped')
        now = time.monotonic_ns()
        self._command = torque
        self._command_seq += 1
        self._command_ns = now
        if self._published_ns is not None:
            # The round trip: this state's publication to its command's arrival.
            self.latency.record((now - self._published_ns) * 1e-9)
            self._published_ns = None

    def _on_disturbance(self, msg):
        try:
            torques = joint_torques(msg.name, msg.effort)
        except InvalidMessage as error:
            self._warnings.warn(f'disturbance rejected: {error}')
            return
        time_ns = ns_from_stamp(msg.header.stamp)
        if self._last_step_ns is not None and time_ns < self._last_step_ns:
            # Applied from now on; in lockstep the run is no longer the offline one.
            self._warnings.warn(f'disturbance event late by '
                                f'{(self._last_step_ns - time_ns) * 1e-9:.3f} s')
        limit = self.max_disturbance_nm
        for joint, torque in torques.items():
            if abs(torque) > limit:
                self._warnings.warn(f'disturbance {torque:.6g} N m beyond the limit {limit:g} '
                                    'N m (max_disturbance_nm): clamped')
                torque = math.copysign(limit, torque)
            self.schedule.add(disturbance.Event(time_ns, joint, torque))

    def _on_reset(self, _request, response):
        self._reset_requested = True
        response.success = True
        response.message = 'plant returns to its initial state at the next period'
        return response

    def _on_set_parameters(self, parameters):
        for parameter in parameters:
            if parameter.name == 'use_sim_time':
                return SetParametersResult(
                    successful=False, reason='use_sim_time cannot change while the plant runs: '
                    'its stamps would change clock mid-stream (restart it with the new value)')
        return SetParametersResult(successful=True)

    def _check_peers(self):
        others = self._sole_plant.check()
        self._one_controller.check()
        if others and self._seniority.younger_than_another(self.stats.total_cycles):
            # Both run: discovery showed the other only after this one had started.
            self._yield_reason = (f'{", ".join(others)} published on {STATE_TOPIC} before '
                                  'this plant: refusing to run two plants against one')

    def _publish_stats(self):
        summary = self.stats.summary()
        self.stats.window_reset()
        age = self._command_age_s()
        status = DiagnosticStatus(name='plant_simulator: loop', hardware_id='simulator')
        status.level = DiagnosticStatus.OK if not self._watchdog_tripped else DiagnosticStatus.WARN
        status.message = 'watchdog: zero torque' if self._watchdog_tripped else 'running'
        run = {f'run_{k}': v for k, v in self.run_summary().items()}
        values = {'mode': self.mode, 'instance': INSTANCE,
                  **{k: f'{v:.9g}' for k, v in {**summary, **run}.items()},
                  'command_age_s': f'{age:.6f}' if age is not None else 'none'}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status, self._sole_plant.status('plant_simulator: states'),
                                        self._one_controller.status('plant_simulator: command')])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    # -- the loop -------------------------------------------------------------------------------
    def _command_age_s(self):
        if self._command_ns is None:
            return None
        return (time.monotonic_ns() - self._command_ns) * 1e-9

    def _applied_torque(self, now_ns):
        """Return the saturated command, or zero if the watchdog has tripped."""
        fresh = (self._command_ns is not None
                 and now_ns - self._command_ns <= self.command_timeout_ns)
        if not fresh and not self._watchdog_tripped:
            self._watchdog_tripped = True
            self.get_logger().warning('no fresh command: applying zero torque')
        elif fresh and self._watchdog_tripped:
            self._watchdog_tripped = False
            self.get_logger().info('commands resumed')
        if not fresh:
            return 0.0
        return max(-self.max_torque_nm, min(self.max_torque_nm, self._command))

    def _publish_state(self, stamp_ns, effort):
        q0, q1, dq0, dq1 = self.plant.state
        if self.clock_pub is not None:
            self.clock_pub.publish(clock_message(stamp_ns))
        # The pendulum angle is wrapped to [-pi, pi); the arm turns without limit.
        serialized = self._state_layout.write(stamp_ns, (q0, wrap_angle(q1)), (dq0, dq1), effort)
        self._published_ns = time.monotonic_ns()
        self.state_pub.publish(serialized)
        self._published_states += 1

    def _step(self, tau_arm, time_ns):
        self._last_step_ns = time_ns
        d_arm, d_pendulum = self.schedule.torques(time_ns, forget_past=True)
        if self._reset_requested:
            self._reset_requested = False
            self.plant.reset()
            self.get_logger().info('plant reset to its initial state')
        if self.motor is not None:
            speed = self.plant.state[2]
            tau_arm = self.motor.torque_through_amplifier(tau_arm, speed, speed)
        state = self.plant.step(tau_arm + d_arm, d_pendulum)
        if not all(math.isfinite(v) for v in state):
            self.get_logger().error(f'non-finite state after a step {state}: plant reset to '
                                    'its initial state')
            self.plant.reset()
        elif max(abs(state[2]), abs(state[3])) > self._rate_bound:
            self._warnings.warn(f'a joint turns faster than pi * rate_hz ({state[2]:.6g}, '
                                f'{state[3]:.6g} rad/s): the controller rejects these states')
        return (tau_arm + d_arm, d_pendulum)

    def drive(self, executor):
        """
        Run the loop on the executor's thread (called by runtime.spin), in either mode.

        One thread does everything: between deadlines it spins the executor, which returns as
        soon as a command (or a service call) is in. No second thread competes for the GIL, so a
        command is handled when it arrives, not when the interpreter next switches threads.
        """
        def spin_once(timeout_s):
            executor.spin_once(timeout_sec=max(timeout_s, 0.0))

        try:
            if self.mode == 'lockstep':
                self._run_lockstep(spin_once)
            else:
                self._run_realtime(spin_once)
            if self._yield_reason is not None:
                raise PeerConflict(self._yield_reason)
            wall = time.monotonic() - self._loop_started
            # The recorder must get the last states and the last clocks too: a RELIABLE writer
            # that exits takes with it whatever its readers have not acknowledged.
            wait_for_acks(self, [self.state_pub] + (
                [self.clock_pub] if self.clock_pub is not None else []))
            self.get_logger().info('done: ' + ', '.join(
                f'{k}={v:.9g}' for k, v in self.run_summary(wall).items()))
        except PeerConflict as error:
            self.get_logger().error(str(error))
            self.exit_code = 1
        except Exception as error:  # noqa: B902 - a dead loop must be visible, not silent
            self.get_logger().error(f'plant loop stopped: {error!r}')
            self.exit_code = 1
        finally:
            self._done = True

    def _running(self):
        return not self._stop and self._yield_reason is None and running(self)

    def _run_realtime(self, spin_once):
        # Any subscriber (a viewer, a recorder) could satisfy wait_for_subscribers before the
        # controller's reader has matched: by default the plant also waits for a controller.
        self._wait_for_peers(spin_once, need_controller=self.wait_for_controller)
        self._loop_started = time.monotonic()
        period = self.period_ns
        clock = self.get_clock()
        start = time.monotonic_ns()
        stamp_ns = clock.now().nanoseconds
        self._publish_state(stamp_ns, (0.0, 0.0))
        k, last_tick, seq_published = 0, start, 0
        while self._running():
            k += 1
            deadline = start + k * period
            spin_until(spin_once, deadline)
            now = time.monotonic_ns()
            served = self._command_seq > seq_published
            tau = self._applied_torque(now)
            effort = self._step(tau, stamp_ns)
            stamp_ns = clock.now().nanoseconds
            seq_published = self._command_seq
            age = self._command_age_s()
            self.stats.record((now - last_tick) * 1e-9, (now - deadline) * 1e-9, served,
                              age if age is not None else math.inf)
            self._served_total += served
            last_tick = now
            self._publish_state(stamp_ns, effort)
            if self.duration_ns and k * period >= self.duration_ns:
                break

    def _wait_for_peers(self, spin_once, need_controller):
        """Wait (``peer_timeout_s`` at most) for the subscribers and, if asked, a controller."""
        deadline = time.monotonic() + self.peer_timeout_s
        while self._running() and time.monotonic() < deadline:
            self._sole_plant.refuse_if_taken('plants')
            controller_ready = not need_controller or (
                # Matched, not just seen: a command sent before our reader has matched its
                # writer is lost, and in lockstep that costs a period of zero torque.
                self.command_sub.get_publisher_count() > 0
                and self._controller_reads_states())
            if (self.state_pub.get_subscription_count() >= self.wait_for_subscribers
                    and controller_ready):
                if self.wait_for_subscribers or need_controller:
                    self._wait_for_known_readers(spin_once, time.monotonic() + 3.0)
                    end = time.monotonic() + 0.2  # let discovery complete on both sides
                    while time.monotonic() < end:
                        spin_once(0.02)
                self._sole_plant.refuse_if_taken('plants')
                return True
            spin_once(0.01)
        self.get_logger().warning(
            f'started without its peers: {self.count_subscribers(STATE_TOPIC)} subscribers, '
            f'{self.count_publishers(COMMAND_TOPIC)} command publishers')
        return False

    def _wait_for_known_readers(self, spin_once, deadline):
        """
        Wait until every reader the graph shows on our topics has matched our writers.

        A node's readers match one by one: a recorder's /joint_states reader can be counted
        while its /clock reader is still unmatched, and a reliable volatile writer sends
        nothing to a reader it has not matched (that lost a recorder the first 267 clocks of a
        lockstep run). A reader whose QoS can never match would hold us forever: hence the
        deadline.
        """
        writers = [(self.state_pub, STATE_TOPIC)]
        if self.clock_pub is not None:
            writers.append((self.clock_pub, CLOCK_TOPIC))
        # Endpoints are discovered one by one too: all matched must also hold still for a while.
        last_counts, steady_since = None, time.monotonic()
        while self._running() and time.monotonic() < deadline:
            counts = [(writer.get_subscription_count(), self.count_subscribers(topic))
                      for writer, topic in writers]
            if counts != last_counts:
                last_counts, steady_since = counts, time.monotonic()
            matched = all(have >= known for have, known in counts)
            if matched and time.monotonic() - steady_since >= READERS_STEADY_S:
                return True
            spin_once(0.01)
        return False

    def _controller_reads_states(self):
        """Return True once a node named controller subscribes to /joint_states."""
        return any(info.node_name == 'controller'
                   for info in self.get_subscriptions_info_by_topic(STATE_TOPIC))

    def _run_lockstep(self, spin_once):
        self._wait_for_peers(spin_once, need_controller=True)
        self._loop_started = time.monotonic()
        period, timeout_ns = self.period_ns, self.command_timeout_ns
        k, effort = 0, (0.0, 0.0)
        while self._running():
            time_ns = k * period
            seq = self._command_seq
            self._publish_state(time_ns, effort)
            if self.duration_ns and time_ns >= self.duration_ns:
                break
            tic = time.monotonic_ns()
            # While the watchdog has tripped, wait one period only: the run goes on at about
            # real time until a controller answers again.
            wait_until = tic + (period if self._watchdog_tripped else timeout_ns)
            while self._command_seq == seq:
                left = wait_until - time.monotonic_ns()
                if left <= 0:
                    break
                spin_once(min(left * 1e-9, 0.05))
                # Asked only while still waiting: the question costs 4 us (rclpy.ok's lock).
                if self._command_seq == seq and not self._running():
                    break
            served = self._command_seq > seq
            if served:
                tau = max(-self.max_torque_nm, min(self.max_torque_nm, self._command))
                if self._watchdog_tripped:
                    self._watchdog_tripped = False
                    self.get_logger().info('commands resumed')
            else:
                tau = self._applied_torque(math.inf)
            effort = self._step(tau, time_ns)
            now = time.monotonic_ns()
            self.stats.record((now - tic) * 1e-9, 0.0, served, (now - tic) * 1e-9)
            self._served_total += served
            k += 1

    def run_summary(self, wall_s=None):
        """Return run-wide figures: periods, rate, overruns, served fraction, latency."""
        steps = self.stats.total_cycles
        summary = {'periods': float(steps), 'published_states': float(self._published_states),
                   'overruns': float(self.stats.total_overruns),
                   'served_fraction': self._served_total / steps if steps else 0.0}
        if wall_s:
            summary['wall_s'] = wall_s
            summary['rate_hz'] = steps / wall_s
        for q in (50, 99):
            value = self.latency.percentile(q)
            if value is not None:
                summary[f'latency_p{q}_s'] = value
        if self.latency.count:
            summary['latency_max_s'] = self.latency.max_s
        return summary

    def finished(self):
        """Return True once the loop has ended (duration reached or failure)."""
        return self._done

    def close(self):
        """Stop the loop (node shutdown)."""
        self._stop = True


def main(args=None):
    """Run the plant_simulator node."""
    return run_node(PlantSimulator, args)


if __name__ == '__main__':
    raise SystemExit(main())
