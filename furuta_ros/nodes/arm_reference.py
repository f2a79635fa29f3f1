"""
arm_reference: an arm reference q0_d(t) published on /arm_reference, timed on the node clock.

Not in the paper (issue 6: set-point steps and trajectory tracking). ``kind``: ``step``
(``amplitude_rad`` from ``start_s`` on), ``sine`` (``amplitude_rad`` sin(2 pi ``frequency_hz``
(t - start_s)) from ``start_s`` on) or ``none``; the same law as
furuta_ros.core.simulate.ArmReference, offline.

Message: sensor_msgs/JointState with ``name = [arm_joint]``, ``position = [q0_d]``,
``velocity = [dq0_d]`` and ``header.stamp`` = the time from which the sample applies; samples
come every 1 / ``rate_hz`` (the control period, so a lockstep run matches the offline one),
published ``lookahead_s`` ahead. Times are measured from the plant's time origin, as the
disturbance injector measures them (runtime.PlantTimeOrigin). The
controller (``dual_ann`` with ``arm_lambda > 0``) takes the newest sample not later than each
state; anyone else can publish on /arm_reference too (``ros2 topic pub`` a JointState).
"""

from rclpy.node import Node
from sensor_msgs.msg import JointState

from . import qos
from .runtime import Parameters, run_node, ScheduleAhead
from .runtime import stamp_from_ns
from ..core.contract import JOINT_NAMES, REFERENCE_TOPIC
from ..core.controllers import ARM_ANGLE_MAX_RAD
from ..core.disturbance import MAX_TIME_S
from ..core.params import ParameterError, require_choice, require_float
from ..core.simulate import ArmReference

KINDS = ('none', 'step', 'sine')


class ArmReferenceNode(Node):
    """The arm reference node (see the module docstring)."""

    def __init__(self, **node_options):
        super().__init__('arm_reference', **node_options)
        parameters = Parameters(self)
        parameters.add_all((
            ('kind', 'sine', f'one of {", ".join(KINDS)}'),
            ('amplitude_rad', 0.5, 'step size or sine amplitude, rad'),
            ('frequency_hz', 0.2, 'sine frequency, Hz'),
            ('start_s', 2.0, 'start, s after the plant time origin'),
            ('rate_hz', 1000.0, 'samples per second (the control rate)'),
            ('horizon_s', 3600.0, 'no samples after this, s')) + ScheduleAhead.PARAMETERS)
        values = parameters.values()
        self.kind = require_choice(values, 'kind', KINDS)
        # Finite ranges (docs/robustness.md): the plausible arm angle, a frequency the 1 kHz
        # loop can follow, and the same times as the disturbance injector's.
        amplitude = require_float(values, 'amplitude_rad', -ARM_ANGLE_MAX_RAD, ARM_ANGLE_MAX_RAD)
        try:
            self.reference = ArmReference(
                'step' if self.kind == 'none' else self.kind,
                0.0 if self.kind == 'none' else amplitude,
                require_float(values, 'frequency_hz', 0.0, 100.0),
                require_float(values, 'start_s', 0.0, MAX_TIME_S))
        except ValueError as error:
            raise ParameterError(str(error)) from error
        self.period_ns = int(round(1e9 / require_float(values, 'rate_hz', 1.0, 1e5)))
        self.horizon_ns = int(1e9 * require_float(values, 'horizon_s', 0.0, MAX_TIME_S))
        self._k = 0
        self.pub = self.create_publisher(JointState, REFERENCE_TOPIC, qos.REFERENCE)
        self.schedule = ScheduleAhead(self, values, self._publish_due)
        self._message = JointState(name=[JOINT_NAMES[0]])
        self.get_logger().info(f'{self.kind} arm reference, {1e9 / self.period_ns:g} samples/s, '
                               f'{self.schedule.lookahead_ns * 1e-9:g} s ahead')

    def _publish_due(self):
        # Not before a reader has matched. Both ends are TRANSIENT_LOCAL (qos.REFERENCE), so a
        # late reader gets the history, but only the last 5000 samples of it: waiting keeps a
        # slow-starting controller from missing the first ones.
        origin = self.schedule.origin_ns
        if origin is None or self.kind == 'none' or self.pub.get_subscription_count() == 0:
            return
        horizon = min(self.schedule.horizon_ns(), origin + self.horizon_ns)
        msg = self._message
        while origin + self._k * self.period_ns <= horizon:
            offset_ns = self._k * self.period_ns
            q0_d, dq0_d = self.reference.at(offset_ns * 1e-9)
            msg.header.stamp = stamp_from_ns(origin + offset_ns)
            msg.position = [q0_d]
            msg.velocity = [dq0_d]
            self.pub.publish(msg)
            self._k += 1


def main(args=None):
    """Run the arm reference node."""
    return run_node(ArmReferenceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
