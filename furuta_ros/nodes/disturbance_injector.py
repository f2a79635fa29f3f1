"""
disturbance_injector: disturbance scenarios published on /disturbance, timed on the node clock.

Scenarios (parameter ``kind``): ``pulse`` (the paper's: ``torque_nm`` 0.5 N m on
``pendulum_joint`` for ``duration_s`` 0.1 s from ``start_s``), ``step``, ``periodic`` (a pulse
every ``period_s``), ``noise`` (seeded Gaussian, ``std_nm``, each sample held ``hold_s``) and
``none``. Times are measured from the plant's time origin (runtime.PlantTimeOrigin: 0 under
``use_sim_time``, else the stamp of the first /joint_states this node sees).

Message: sensor_msgs/JointState with ``header.stamp`` = the time from which the torque applies,
``name`` = the joint(s), ``effort`` = the torque(s) in N m, held until the joint's next message.
Each event is published ``lookahead_s`` of node-clock time before it applies (a timer on the
node clock, so under ``use_sim_time`` it follows the simulation), so the plant has it in hand
when its period starts; the plant echoes what it applied in /joint_states effort.
"""

from rclpy.node import Node
from sensor_msgs.msg import JointState

from . import qos
from .runtime import Parameters, run_node, ScheduleAhead
from .runtime import stamp_from_ns, wait_for_acks
from ..core import disturbance
from ..core.contract import DISTURBANCE_TOPIC, JOINT_NAMES


class DisturbanceInjector(Node):
    """The disturbance injector node (see the module docstring)."""

    def __init__(self, **node_options):
        super().__init__('disturbance_injector', **node_options)
        parameters = Parameters(self)
        parameters.add_all((
            ('kind', 'pulse', f'one of {", ".join(disturbance.KINDS)}'),
            ('joint', 'pendulum_joint', 'arm_joint or pendulum_joint'),
            ('start_s', 5.0, 'start, s after the plant time origin'),
            ('torque_nm', 0.5, 'torque of pulse, step and periodic, N m'),
            ('duration_s', 0.1, 'pulse length, s'),
            ('period_s', 1.0, 'periodic: time between pulse starts, s'),
            ('std_nm', 0.05, 'noise: standard deviation, N m'),
            ('hold_s', 0.01, 'noise: each sample is held this long, s'),
            ('seed', 0, 'noise: random seed'),
            ('horizon_s', 3600.0, 'periodic and noise end here, s')) + ScheduleAhead.PARAMETERS)
        values = parameters.values()
        # Generated as they fall due, not all at start: an hour of 1 ms noise is 3.6 million.
        self._events = disturbance.iter_events_from_parameters(values, values['horizon_s'])
        self._pending = next(self._events, None)
        self.published = 0
        self.pub = self.create_publisher(JointState, DISTURBANCE_TOPIC, qos.DISTURBANCE)
        self.schedule = ScheduleAhead(self, values, self._publish_due)
        self.get_logger().info(f'{values["kind"]} on {values["joint"]}: published '
                               f'{self.schedule.lookahead_ns * 1e-9:g} s ahead')

    def _publish_due(self):
        origin = self.schedule.origin_ns
        if origin is None:
            return
        horizon = self.schedule.horizon_ns()
        while (event := self._pending) is not None:
            time_ns = origin + event.time_ns
            if time_ns > horizon:
                break
            msg = JointState(name=[JOINT_NAMES[event.joint]], effort=[event.torque_nm])
            msg.header.stamp = stamp_from_ns(time_ns)
            self.pub.publish(msg)
            self.published += 1
            self._pending = next(self._events, None)

    def close(self):
        """Wait until the readers have the events published (runtime.run_node calls it)."""
        wait_for_acks(self, [self.pub], timeout_s=2.0)


def main(args=None):
    """Run the disturbance_injector node."""
    return run_node(DisturbanceInjector, args)


if __name__ == '__main__':
    raise SystemExit(main())
