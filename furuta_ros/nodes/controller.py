"""
controller: any core controller, answering each /joint_states with a command.

``controller_type`` selects dual_ann, sign, shl, moreno, sicard or lqr; every parameter of
``furuta_ros.core.controllers.PARAMETER_SPECS`` is declared (with its description; sizes and laws
read-only), validated at start, and gains can be changed while running with ``ros2 param set``.
Each valid state is passed to the core controller inside the subscription callback, and the
command is published from that callback: no timer stands between a state and its answer.

A state is rejected, with a throttled warning, and never reaches the adaptation laws when it
breaks the topic contract (non-finite values, missing joint names, lengths), when it is not
plausible (``plausible.*``: a pendulum angle not wrapped, a rate or an arm angle beyond what a
sensor can produce; core.plausibility), or when its stamp is ahead of this node's clock by more
than ``plausible.stamp_ahead_s`` or not newer than the last one accepted (a duplicate or a
reordered message; a stream whose stamps went back, a restarted plant, is followed again after
``plausible.restart_after`` states). A step whose torque or weights are not finite anyway
publishes 0 N m and resets the controller, with an error in the log (core.controllers.base).

The controller must be the only publisher of the command: at its first state it refuses to run
(exit 1) if another node publishes commands already, and while running it reports a second
publisher of the command or of /joint_states, in its log and on /diagnostics.

Publishes ``/effort_controller/commands`` (std_msgs/Float64MultiArray, ``data = [u]``) and
``~/internals`` (std_msgs/Float64MultiArray: ``data[0]`` the state's stamp in s, then the
controller's signals; ``layout.dim[0].label`` lists their names, comma-separated).
Services: ``~/reset`` (std_srvs/Trigger) restores the controller's initial state and forgets
the stream (the last stamp, the held references).

An arm reference on ``/arm_reference`` (sensor_msgs/JointState: ``arm_joint`` position q0_d,
velocity dq0_d, stamp = from when; the arm_reference node publishes one) is held until its
stamp and applied at the first state not earlier than it: ``dual_ann`` with ``arm_lambda > 0``
follows it; any other controller refuses it with a warning and runs on unchanged.

``mode: swingup`` wraps the balance controller in the swing-up supervisor
(furuta_ros.core.controllers.swingup: energy swing-up from hanging, the catch, swing-up again
after a fall; ``swingup.*`` parameters); ``~/swing_up`` (std_srvs/Trigger) then leaves the
balancer and pumps at once. ``mode: balance`` (the default) is the paper's: balance only.
``mode: excitation`` drives the arm about hanging by the test signal of ``excitation.*`` within
its limits, and ``mode: dither`` adds that signal to the balance controller's command
(furuta_ros.core.excitation; for system identification, docs/identification.md).
"""

from collections import deque
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from . import qos
from .peers import INSTANCE, PeerConflict, Seniority, SolePublisher
from .plant_simulator import PEER_CHECK_S
from .runtime import deserialized, Parameters, run_node, ThrottledWarnings, wait_for_acks
from ..core.cdr import Float64ArrayWriter, joint_state_fields, JointStateLayout
from ..core.contract import COMMAND_TOPIC, DIAGNOSTICS_TOPIC, InvalidMessage, JOINT_NAMES
from ..core.contract import ns_from_stamp, REFERENCE_TOPIC, state_from_joint_state, STATE_TOPIC
from ..core.controllers import ARM_ANGLE_MAX_RAD, spec_value, SWINGUP_SPECS, TORQUE_LIMIT_MAX_NM
from ..core.controllers import (
    CONTROLLER_TYPES, EXCITATION_SPECS, make_controller, make_dithered, make_excitation,
    make_swingup, PARAMETER_PREFIX, PARAMETER_SPECS)
from ..core.params import load_parameters, ParameterError, require_choice, require_float
from ..core.params import require_int
from ..core.plant import DEFAULT_PLANT_FILE, FRICTION_DEFAULTS, PlantParams
from ..core.plausibility import sampling_rate_bound, StampGate, StateBounds, TorqueBlockWatch


MODES = ('balance', 'swingup', 'excitation', 'dither')


class ControllerNode(Node):
    """The controller node (see the module docstring)."""

    def __init__(self, **node_options):
        super().__init__('controller', **node_options)
        self._specs = {}
        values = self._declare_parameters().values()
        self.controller_type = values['controller_type']
        if self.controller_type not in CONTROLLER_TYPES:
            raise ParameterError(f'controller_type {self.controller_type!r} is not one of '
                                 f'{list(CONTROLLER_TYPES)}')
        rate = require_float(values, 'rate_hz', 1.0, 20000.0)
        self.bounds = StateBounds(
            require_float(values, 'plausible.max_rate_radps', 1e-3,
                          round(sampling_rate_bound(20000.0), 3)),
            require_float(values, 'plausible.max_arm_angle_rad', 1e-3, ARM_ANGLE_MAX_RAD))
        self._blocked = TorqueBlockWatch(
            round(require_float(values, 'reset_after_blocked_s', 0.0, 60.0) * rate))
        self._blocked_resets = 0
        self._stamps = StampGate(require_float(values, 'plausible.stamp_ahead_s', 0.0, 60.0),
                                 require_int(values, 'plausible.restart_after', 1, 100000),
                                 require_float(values, 'plausible.max_stamp_gap_s', 1e-3, 3600.0))
        plant = PlantParams.from_parameters(values)
        # Every declared gain is checked, the other laws' too: a value set now and never used
        # is a mistake all the same (docs/robustness.md).
        for name, spec in self._specs.items():
            _checked(name, spec, values[name])
        self.controller = make_controller(self.controller_type, values, 1.0 / rate, plant)
        self.mode = require_choice(values, 'mode', MODES)
        if self.mode == 'swingup':
            self.controller = make_swingup(self.controller, values, plant)
        elif self.mode == 'dither':
            self.controller = make_dithered(self.controller, values)
        elif self.mode == 'excitation':
            self.controller = make_excitation(values, 1.0 / rate,
                                              self.controller.max_torque_nm)
        self._prefix = PARAMETER_PREFIX[self.controller_type]
        self._warnings = ThrottledWarnings(self.get_logger())
        self._recoveries = 0
        self._refused = False
        self.exit_code = 0
        self.executor_kind = values['executor']
        self.rejected = 0
        self._last_rejection = ''  # why the newest rejected state was, on /diagnostics
        self.published = 0  # commands, reported at the end to count a recording against
        self.published_internals = 0  # published while somebody reads them

        self.command_pub = self.create_publisher(Float64MultiArray, COMMAND_TOPIC,
                                                 qos.COMMAND_PUBLISHER)
        self.internals_pub = self.create_publisher(Float64MultiArray, '~/internals',
                                                   qos.SIGNALS)
        # Both written as CDR bytes (core.cdr): a message object's conversion costs more.
        self._torque = 0.0
        self._command = Float64ArrayWriter()
        signals = ('stamp_s',) + self.controller.signal_names
        self._internals = Float64ArrayWriter(((','.join(signals), len(signals), 1),))
        self._state_layout = JointStateLayout()
        self.create_subscription(JointState, STATE_TOPIC, self._on_state, qos.STATE_CONTROL,
                                 raw=True)
        self._references = deque()  # (stamp_ns, q0_d, dq0_d), waiting for their time
        self.create_subscription(JointState, REFERENCE_TOPIC, self._on_reference,
                                 qos.REFERENCE_CONTROL)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/swing_up', self._on_swing_up)
        self._sole_commander = SolePublisher(self, COMMAND_TOPIC)
        self._one_plant = SolePublisher(self, STATE_TOPIC, own=0, allowed=1)
        self._checked_peers = False
        self._seniority = Seniority(self, ('controller: law',), 'published')
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, qos.SIGNALS)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(PEER_CHECK_S, self._check_peers)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f'{self.controller_type} ({self.mode}) at {rate:g} Hz nominal, limit '
            f'{self.controller.max_torque_nm:g} N m, signals: '
            f'{", ".join(self.controller.signal_names)}')

    def _declare_parameters(self):
        parameters = Parameters(self)
        add = parameters.add

        add('controller_type', 'dual_ann', f'one of {", ".join(CONTROLLER_TYPES)}')
        add('mode', 'balance', 'balance (the paper: balance only), swingup (swing up from '
                               'hanging, catch with controller_type, again after a fall), '
                               'excitation (excitation.* about hanging, for identification) '
                               'or dither (controller_type plus the excitation signal)')
        rate = add('rate_hz', 1000.0, 'nominal control rate, Hz (the period when stamps give '
                                      'none)')
        add('max_torque_nm', 50.0, f'output saturation, N m, in (0, {TORQUE_LIMIT_MAX_NM:g}]',
            read_only=False)
        rate = rate if isinstance(rate, float) and 1.0 <= rate <= 20000.0 else 1000.0
        add('plausible.max_rate_radps', round(sampling_rate_bound(rate), 3),
            'a state with a faster joint is rejected: pi * rate_hz, the fastest rate an angle '
            'sampled at rate_hz can show (docs/robustness.md)')
        add('plausible.max_arm_angle_rad', ARM_ANGLE_MAX_RAD,
            'a state with a larger |arm angle| is rejected (docs/robustness.md)')
        add('plausible.stamp_ahead_s', 0.05,
            "a state stamped further ahead of this node's clock is rejected, s")
        add('plausible.max_stamp_gap_s', 1.0,
            'a state stamped further after the last accepted one is rejected, s')
        add('plausible.restart_after', 10,
            'this many consistent stamps refused as old or as a jump: the stream restarted')
        add('executor', 'events', 'events (rclpy.experimental.EventsExecutor) or single')
        add('reset_after_blocked_s', 0.1,
            'the plant applied none of the commanded torque this long (a driver holding zero '
            'torque): start the law afresh when torque flows again; 0: never')
        for controller_type in ('dual_ann', 'moreno', 'sicard', 'lqr'):
            prefix = PARAMETER_PREFIX[controller_type]
            for spec in PARAMETER_SPECS[controller_type]:
                name = f'{prefix}.{spec.name}'
                add(name, spec.default, spec.description, read_only=not spec.runtime)
                self._specs[name] = spec
        for prefix, specs in (('swingup', SWINGUP_SPECS), ('excitation', EXCITATION_SPECS)):
            for spec in specs:
                name = f'{prefix}.{spec.name}'
                add(name, spec.default, spec.description, read_only=not spec.runtime)
                self._specs[name] = spec
        for name, value in load_parameters([DEFAULT_PLANT_FILE], 'controller').items():
            add(name, value, 'plant model, used by lqr and the swing-up only')
        # A plant file may carry friction (QUBE-Servo 2), and run.py passes friction_adams.yaml
        # to every node: the model-based laws do not use it, but it must not be refused.
        for name, value in FRICTION_DEFAULTS.items():
            add(name, value, 'joint friction of the plant model (not used by the laws)')
        return parameters

    def _on_state(self, serialized):
        try:
            msg = self._state_fields(serialized)
            state = self.bounds.check(
                state_from_joint_state(msg.names, msg.position, msg.velocity))
        except InvalidMessage as error:
            self._reject(str(error))
            return
        stamp_ns = msg.stamp_ns
        reason = self._stamps.admit(stamp_ns, self._clock_ns())
        if reason is not None:
            self._reject(reason)
            return
        if self._stamps.restarted:
            self.get_logger().warning('the state stream went back or jumped (a restarted '
                                      f'plant?): following it from {stamp_ns * 1e-9:.6f} s')
        if not self._checked_peers and not self._check_sole_commander():
            return
        self._apply_references(stamp_ns)
        self._reset_after_a_block(msg.effort)
        stamp_s = stamp_ns * 1e-9
        self._torque = self.controller.step(stamp_s, *state)
        if self.controller.recoveries != self._recoveries:
            self._recoveries = self.controller.recoveries
            self._warnings.warn(self.controller.last_recovery, error=True)
        self.command_pub.publish(self._command((self._torque,)))
        # Nobody reads them in a bare run: asking costs 2.5 us, publishing 20 (two vCPUs).
        if self.internals_pub.get_subscription_count():
            self.internals_pub.publish(self._internals([stamp_s] + self.controller.signals))
            self.published_internals += 1
        self.published += 1

    def _state_fields(self, serialized):
        """Return the JointStateFields of a state read raw (other encodings: rclpy's reader)."""
        fields = self._state_layout.read(serialized)
        if fields is None:
            fields = joint_state_fields(deserialized(serialized, JointState, 'joint_states'))
        return fields

    def _reset_after_a_block(self, effort):
        blocked = self._blocked.observe(effort[0] if len(effort) else None,
                                        self._torque)
        if blocked is not None:
            self.controller.reset()
            self._blocked_resets += 1
            self.get_logger().warning(
                f'the plant applied none of the commanded torque for {blocked} states: '
                f'{self.controller_type} starts afresh now that torque flows again')

    def _clock_ns(self):
        """Return this node's clock in ns, or None under sim time before the first /clock."""
        clock = self.get_clock()
        if not clock.ros_time_is_active:
            # ROS time without /clock is the system clock: read it for 0.3 us, not 11.
            return time.time_ns()
        now = clock.now().nanoseconds
        return now if now > 0 else None

    def _check_sole_commander(self):
        """At the first state: refuse to run if another node publishes commands already."""
        self._checked_peers = True
        try:
            self._sole_commander.refuse_if_taken('controllers')
        except PeerConflict as error:
            self.get_logger().error(str(error))
            self._refused = True
            self.exit_code = 1
            return False
        return True

    def finished(self):
        """Return True once the node refused to run (runtime.spin stops then)."""
        return self._refused

    def _check_peers(self):
        others = self._sole_commander.check()
        self._one_plant.check()
        if (others and not self._refused
                and self._seniority.younger_than_another(self.published)):
            # Discovery showed the other only after this one's first state.
            self.get_logger().error(f'{", ".join(others)} commanded the plant before this '
                                    'controller: refusing to run two controllers against one')
            self._refused, self.exit_code = True, 1

    def _publish_diagnostics(self):
        law = DiagnosticStatus(name='controller: law', hardware_id=self.controller_type)
        law.level = DiagnosticStatus.WARN if self._recoveries else DiagnosticStatus.OK
        law.message = (self.controller.last_recovery if self._recoveries else 'running')
        law.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('instance', INSTANCE), ('published', self.published), ('rejected', self.rejected),
            ('last_rejection', self._last_rejection), ('recoveries', self._recoveries),
            ('resets_after_blocked_torque', self._blocked_resets))]
        array = DiagnosticArray(status=[law, self._sole_commander.status('controller: command'),
                                        self._one_plant.status('controller: states')])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def _on_reference(self, msg):
        names = list(msg.name)
        if JOINT_NAMES[0] not in names:
            self._warnings.warn(f'arm reference rejected: it must name {JOINT_NAMES[0]}')
            return
        index = names.index(JOINT_NAMES[0])
        position = list(msg.position)
        velocity = list(msg.velocity)
        q0_d = position[index] if index < len(position) else math.nan
        dq0_d = velocity[index] if index < len(velocity) else 0.0
        if not (math.isfinite(q0_d) and math.isfinite(dq0_d)):
            self._warnings.warn('arm reference rejected: a position and a finite velocity '
                                'are needed')
            return
        stamp_ns = ns_from_stamp(msg.header.stamp)
        if self._references and stamp_ns < self._references[-1][0]:
            self._warnings.warn('arm reference rejected: older than one already received')
            return
        self._references.append((stamp_ns, q0_d, dq0_d))

    def _apply_references(self, stamp_ns):
        """Apply the newest reference sample due at ``stamp_ns`` (held ones wait)."""
        due = None
        while self._references and self._references[0][0] <= stamp_ns:
            due = self._references.popleft()
        if due is None:
            return
        try:
            self.controller.set_arm_reference(due[1], due[2])
        except (ValueError, NotImplementedError) as error:
            self._warnings.warn(f'arm reference ignored: {error}')

    def close(self):
        """Report what this node published and rejected (runtime.run_node calls it)."""
        # The answer to the plant's last state may still be on its way to a recorder.
        wait_for_acks(self, [self.command_pub, self.internals_pub], timeout_s=2.0)
        self.get_logger().info(f'done: published={self.published} commands, '
                               f'{self.published_internals} internals, '
                               f'rejected={self.rejected} states')

    def _reject(self, reason):
        self.rejected += 1
        self._last_rejection = reason
        self._warnings.warn(f'joint_states rejected: {reason}')

    def _on_reset(self, _request, response):
        self.controller.reset()
        self._stamps.reset()
        self._references.clear()
        response.success = True
        response.message = (f'{self.controller_type} reset to its initial weights; the last '
                            'stamp and the held references forgotten')
        return response

    def _on_swing_up(self, _request, response):
        if self.mode != 'swingup':
            response.success = False
            response.message = 'mode is balance: start the controller with mode:=swingup'
            return response
        self.controller.request_swing_up()
        response.success = True
        response.message = 'swinging up'
        self.get_logger().info(response.message)
        return response

    def _on_set_parameters(self, parameters):
        updates = []
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            if name == 'max_torque_nm':
                try:
                    require_float({name: value}, name, 0.0, TORQUE_LIMIT_MAX_NM,
                                  inclusive=False)
                except ParameterError as error:
                    return SetParametersResult(successful=False, reason=str(error))
                updates.append(('max_torque_nm', value))
                continue
            spec = self._specs.get(name)
            if spec is None:
                continue
            try:
                _checked(name, spec, value)  # the check of start-up, for every law's gains
            except ParameterError as error:
                return SetParametersResult(successful=False, reason=str(error))
            prefixes = (self._prefix + '.',) + (('swingup.',) if self.mode == 'swingup' else ())
            if name.startswith(prefixes):
                updates.append((spec.kwarg, value))  # another law's: checked, unused
        for kwarg, value in updates:
            if kwarg == 'max_torque_nm':
                self.controller.max_torque_nm = float(value)
                if self.mode in ('swingup', 'dither'):
                    self.controller.balance.max_torque_nm = float(value)
            else:
                self.controller.set_gain(kwarg, value)
            self.get_logger().info(f'{kwarg} set to {value}')
        return SetParametersResult(successful=True)


def _checked(name, spec, value):
    """Return ``value`` checked by ``spec``; the error names the parameter in full."""
    try:
        return spec_value(spec, value)
    except ParameterError as error:
        raise ParameterError(f'{name}: {error}') from None


def main(args=None):
    """Run the controller node."""
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
