"""
The topic contract (no rclpy): every topic's name, type and QoS roles, and the content rules.

docs/architecture.md, "Topic contract": ``/joint_states`` names ``[arm_joint,
pendulum_joint]`` (any order, others ignored), with position and velocity for every name, all
finite; the command is ``data = [u]``, one finite torque in N*m. Violations raise
InvalidMessage with a reason a person can act on; the nodes log it (throttled) and drop the
message, so it never reaches a controller.

The names are the only spelling of the topics in the package: nodes, the recorder, the tools,
the analysis and the launch files import them from here. Each topic's QoS roles are the
profile names of ``furuta_ros.nodes.qos`` (where each profile's depth has its reason).
"""

from dataclasses import dataclass
import math

ARM_JOINT = 'arm_joint'
PENDULUM_JOINT = 'pendulum_joint'
JOINT_NAMES = (ARM_JOINT, PENDULUM_JOINT)

STATE_TOPIC = '/joint_states'
COMMAND_TOPIC = '/effort_controller/commands'
DISTURBANCE_TOPIC = '/disturbance'
INTERNALS_TOPIC = '/controller/internals'  # the controller's ``~/internals``
REFERENCE_TOPIC = '/arm_reference'
DIAGNOSTICS_TOPIC = '/diagnostics'
CLOCK_TOPIC = '/clock'
TRUE_STATE_TOPIC = '/fake_device/true_state'  # the fake device's ``~/true_state``
# The hardware driver's ``~/motor``, one per published state: its stamp, the duty over the
# period that ended at it, the supply, the device's clock at its measurement
# (furuta_ros.nodes.hardware_driver).
MOTOR_TOPIC = '/hardware_driver/motor'
MOTOR_FIELDS = ('stamp_s', 'duty', 'supply_v', 'device_s')


@dataclass(frozen=True)
class Topic:
    """One topic of the contract: who writes it, with which QoS profiles, who reads it."""

    name: str
    type_name: str
    publishers: tuple
    publisher_qos: tuple
    subscribers: tuple
    subscriber_qos: tuple


TOPICS = (
    Topic(STATE_TOPIC, 'sensor_msgs/msg/JointState', ('plant_simulator', 'hardware_driver'),
          ('STATE_PUBLISHER', 'STATE_PUBLISHER_LOCKSTEP'),
          ('controller', 'disturbance_injector', 'arm_reference', 'recorder'),
          ('STATE_CONTROL', 'STATE_PEEK', 'RECORD')),
    Topic(COMMAND_TOPIC, 'std_msgs/msg/Float64MultiArray', ('controller',),
          ('COMMAND_PUBLISHER',), ('plant_simulator', 'hardware_driver', 'recorder'),
          ('COMMAND_PLANT', 'RECORD')),
    Topic(DISTURBANCE_TOPIC, 'sensor_msgs/msg/JointState', ('disturbance_injector',),
          ('DISTURBANCE',), ('plant_simulator', 'recorder'), ('DISTURBANCE_PLANT', 'RECORD')),
    Topic(INTERNALS_TOPIC, 'std_msgs/msg/Float64MultiArray', ('controller',), ('SIGNALS',),
          ('recorder',), ('RECORD',)),
    Topic(REFERENCE_TOPIC, 'sensor_msgs/msg/JointState', ('arm_reference',), ('REFERENCE',),
          ('controller',), ('REFERENCE_CONTROL',)),
    Topic(DIAGNOSTICS_TOPIC, 'diagnostic_msgs/msg/DiagnosticArray',
          ('plant_simulator', 'controller', 'hardware_driver'), ('SIGNALS',), ('recorder',),
          ('RECORD',)),
    Topic(CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock', ('plant_simulator', 'replayer'),
          ('CLOCK', 'REPLAY'), ('every node under use_sim_time', 'recorder'), ('RECORD',)),
    Topic(TRUE_STATE_TOPIC, 'sensor_msgs/msg/JointState', ('fake_device',), ('TRUTH',),
          ('tests',), ('TRUTH',)),
    Topic(MOTOR_TOPIC, 'std_msgs/msg/Float64MultiArray', ('hardware_driver',), ('SIGNALS',),
          ('recorder',), ('RECORD',)),
)
TOPIC_TYPES = {topic.name: topic.type_name for topic in TOPICS}
# What the recorder records by default, and the order in which ``furuta-ros run`` checks a
# run's bag against what the nodes published.
RECORDED_TOPICS = (STATE_TOPIC, COMMAND_TOPIC, DISTURBANCE_TOPIC, INTERNALS_TOPIC,
                   DIAGNOSTICS_TOPIC, CLOCK_TOPIC, MOTOR_TOPIC)


NS_PER_S = 1_000_000_000


def ns_of(sec: int, nanosec: int) -> int:
    """Return the integer nanoseconds of a ROS time's (sec, nanosec)."""
    return sec * NS_PER_S + nanosec


def ns_from_stamp(stamp) -> int:
    """Return the integer nanoseconds of a builtin_interfaces/Time (anything with sec, nanosec)."""
    return ns_of(stamp.sec, stamp.nanosec)


def sec_nanosec(ns: int) -> tuple:
    """Return (sec, nanosec) of integer nanoseconds, as builtin_interfaces/Time holds them."""
    return divmod(ns, NS_PER_S)


class InvalidMessage(ValueError):
    """A message breaks the topic contract."""


def _finite(values, what):
    for value in values:
        if not math.isfinite(value):
            raise InvalidMessage(f'{what} holds a non-finite value ({value})')


def state_from_joint_state(names, position, velocity):
    """
    Return (q0, q1, dq0, dq1) from the fields of a sensor_msgs/JointState.

    :raises InvalidMessage: missing joint names, lengths that do not match the names,
        non-finite values.
    """
    names = list(names)
    if not names:
        raise InvalidMessage('joint_states has no joint names')
    if len(position) != len(names) or len(velocity) != len(names):
        raise InvalidMessage(f'joint_states has {len(names)} names but {len(position)} '
                             f'positions and {len(velocity)} velocities')
    try:
        arm, pendulum = names.index(ARM_JOINT), names.index(PENDULUM_JOINT)
    except ValueError:
        raise InvalidMessage(f'joint_states must name {ARM_JOINT} and {PENDULUM_JOINT}, '
                             f'got {names}') from None
    state = (float(position[arm]), float(position[pendulum]), float(velocity[arm]),
             float(velocity[pendulum]))
    _finite(state, 'joint_states')
    return state


def torque_from_command(data):
    """
    Return the arm torque of a std_msgs/Float64MultiArray command ``data``.

    :raises InvalidMessage: a length other than 1, or a non-finite value.
    """
    if len(data) != 1:
        raise InvalidMessage(f'command must be data = [u] (one torque), got {len(data)} values')
    torque = float(data[0])
    _finite((torque,), 'command')
    return torque


def joint_torques(names, effort):
    """
    Return {joint index: torque} from a /disturbance JointState (effort per named joint).

    :raises InvalidMessage: unknown joint names, a length mismatch, non-finite torques.
    """
    names = list(names)
    if not names or len(effort) != len(names):
        raise InvalidMessage(f'disturbance needs one effort per joint name, got {len(names)} '
                             f'names and {len(effort)} efforts')
    torques = {}
    for name, torque in zip(names, effort):
        if name not in JOINT_NAMES:
            raise InvalidMessage(f'disturbance names unknown joint {name!r}')
        _finite((torque,), 'disturbance')
        torques[JOINT_NAMES.index(name)] = float(torque)
    return torques


def wrap_angle(angle):
    """Return ``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
