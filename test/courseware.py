"""
The Quanser QUBE-Servo 2 courseware's conventions, converted to this project's.

The courseware (Quanser's rotary pendulum workbook and its ``qube2_rotpen_param.m``) names the
arm angle theta (counter-clockwise positive, and a positive motor voltage turns the arm that way)
and the pendulum angle alpha (0 upright, counter-clockwise positive), and writes

    (Jr + Mp Lr^2 + Mp Lp^2/4 sin^2 a) th'' - (Mp Lp Lr/2 cos a) a'' + ...       = tau - Dr th'
    -(Mp Lp Lr/2 cos a) th'' + (Jp + Mp Lp^2/4) a'' - ... - Mp g Lp/2 sin a       = -Dp a'
    tau = kt (Vm - km th') / Rm

Its coupling term M12 is negative where eq. (1)'s is positive: an arm acceleration swings its
pendulum towards +alpha, ours towards -q1. Substituting alpha = -q1 changes the sign of the
coupling term alone in the arm's equation, and of every term but the coupling in the pendulum's;
that equation times -1 and the arm's are eq. (1) exactly. So the map is ``q0 = theta``,
``q1 = -alpha`` (rates alike), with the torque and the voltage unchanged. test_qube_servo2.py
checks it: the courseware's equations, solved in its convention and mapped, give this plant's
accelerations at random states.

On the hardware the pendulum encoder reads 0 hanging down at start-up; the courseware balances on
``alpha_up = mod(alpha_enc, 2 pi) - pi``.
"""

import math


def from_courseware(theta, alpha, theta_dot, alpha_dot):
    """Return our state (q0, q1, dq0, dq1) for the courseware's (theta, alpha, rates)."""
    return (theta, -alpha, theta_dot, -alpha_dot)


def to_courseware(q0, q1, dq0, dq1):
    """Return the courseware's (theta, alpha, theta_dot, alpha_dot) for our state."""
    return (q0, -q1, dq0, -dq1)


def alpha_up_from_encoder(alpha_encoder_rad):
    """Return the courseware's upright-zero alpha from a pendulum encoder zeroed hanging down."""
    return math.fmod(math.fmod(alpha_encoder_rad, 2.0 * math.pi) + 2.0 * math.pi,
                     2.0 * math.pi) - math.pi
