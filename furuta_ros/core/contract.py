"""
The topic contract's content rules, as pure functions (no rclpy): what a message must hold.

docs/architecture.md, "Topic contract": ``/joint_states`` names ``[arm_joint,
pendulum_joint]`` (any order, others ignored), with position and velocity for every name, all
finite; the command is ``data = [u]``, one finite torque in N*m. Violations raise
InvalidMessage with a reason a person can act on; the nodes log it (throttled) and drop the
message, so it never reaches a controller.
"""

import math

ARM_JOINT = 'arm_joint'
PENDULUM_JOINT = 'pendulum_joint'
JOINT_NAMES = (ARM_JOINT, PENDULUM_JOINT)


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
