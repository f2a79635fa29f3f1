"""
The Armandpl/furuta robot as eq. (1) sees it: its URDF reduced to the five lumped constants.

Upstream publishes the robot's rigid bodies in ``robot/hardware/v2/robot.urdf`` (commit
c360dc5 of github.com/Armandpl/furuta; the masses, centres of mass and inertia tensors of lines
30-33 and 47-50, the pendulum joint's origin and axis on lines 56-59). Eq. (1) knows a
Furuta pendulum through five numbers only, the base parameters of the motion
(core.plant.PlantParams.k):

- ``a`` = M11 at upright, ``b`` its sin^2 q1 part, ``c`` = M12 at upright, ``d`` = M22 and
  ``e`` = m1 g l1, the gravity torque's amplitude.

:func:`full_mass_matrix` computes M(q) of the two URDF bodies from their Jacobians, with no
use of eq. (1); :func:`lumped_constants` reads a..e off it. The pendulum's centre of mass is
57.2 mm from its axis and 47.5 mm out along the arm, but its product of inertia I_yz about the
centre (4.32e-5 kg m^2, the hub and the rod form an L) adds 35 % to c, and its own inertia
about the vertical adds to a and b: no physical (m1, l1, L0) gives eq. (1) these constants.
:func:`equivalent_parameters` returns the parameters that do, exactly (m1 = 31.5 g,
l1 = 83.1 mm, L0 = 64.0 mm): what ``config/plant_armandpl.yaml`` holds. The reduction is exact
up to the centre of mass's 0.04 mm off the pendulum's plane and the 1e-7 products of inertia:
M agrees to 3e-5 of its largest entry at every angle (test_armandpl.py).

Directions: in the URDF both joints turn about their +z axes, the pendulum hangs at alpha = 0
and a positive arm acceleration raises alpha near upright (alpha = pi): the device's pendulum
angle alpha, counted from hanging, is ``pi - q1`` (docs/hardware.md, "Directions").
"""

import math

import numpy as np

from ..core.plant import surface_zero_dynamics

GRAVITY_MPS2 = 9.81
# robot.urdf, link "arm" (lines 30-33): mass, centre of mass, inertia about it (link axes).
ARM_MASS_KG = 0.053299999999999979339
ARM_COM_M = (-0.012730712527184277066, 8.0648459397815786313e-05, 0.0056956449850268254381)
ARM_INERTIA = (8.550143844821094156e-06, 6.7935725380056207714e-08,
               -2.9080329526916306072e-07, 4.0401626057957139141e-05,
               3.8704860075728421344e-08, 3.9415181227059578367e-05)  # xx xy xz yy yz zz
# robot.urdf, link "pendulum" (lines 47-50).
PENDULUM_MASS_KG = 0.045800000000000000433
PENDULUM_COM_M = (-3.9121175585088163197e-05, -0.057178101805359336784, 0.04349266195473974056)
PENDULUM_INERTIA = (0.00011055395208433741816, 1.0796944809477561768e-07,
                    -8.9184870387859356917e-08, 4.256725432755160721e-05,
                    4.3210612137926957693e-05, 6.9795432247420085854e-05)
# robot.urdf, joint "arm" (the pendulum's, line 56): origin in the arm link, roll-pitch-yaw.
PENDULUM_JOINT_XYZ_M = (0.0039999999999999723277, 0.0, 0.0091499999999999914735)
PENDULUM_JOINT_RPY = (math.pi / 2.0, 0.0, math.pi / 2.0)
# furuta/robot.py (MotorDynamics, lines 114-115): gear ratio and the motor's rotor inertia,
# which the gearbox reflects onto the arm as r^2 J.
GEAR_RATIO = 6.25
MOTOR_INERTIA_KGM2 = 1.0e-8


def _tensor(xx, xy, xz, yy, yz, zz):
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _rotation_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_rpy(roll, pitch, yaw):
    """Return URDF's fixed-axis roll, pitch, yaw rotation: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return _rotation_z(yaw) @ ry @ rx


def _pendulum_pose(theta, alpha):
    """Return (rotation of the pendulum link, its joint's axis, pivot), all in the base frame."""
    arm = _rotation_z(theta)
    joint = arm @ _rotation_rpy(*PENDULUM_JOINT_RPY)
    return joint @ _rotation_z(alpha), joint[:, 2], arm @ np.array(PENDULUM_JOINT_XYZ_M)


def full_mass_matrix(alpha, theta=0.0):
    """
    Return M of the URDF's two bodies at device angles (theta, alpha), from their Jacobians.

    ``M = sum over bodies of m Jv^T Jv + Jw^T I Jw`` in the base frame, the motor's reflected
    rotor inertia added to the arm joint. Independent of eq. (1).
    """
    z = np.array([0.0, 0.0, 1.0])
    arm = _rotation_z(theta)
    arm_com = arm @ np.array(ARM_COM_M)
    jv = np.column_stack([np.cross(z, arm_com), np.zeros(3)])
    jw = np.column_stack([z, np.zeros(3)])
    mass = ARM_MASS_KG * jv.T @ jv + jw.T @ (arm @ _tensor(*ARM_INERTIA) @ arm.T) @ jw
    rotation, axis, pivot = _pendulum_pose(theta, alpha)
    com = pivot + rotation @ np.array(PENDULUM_COM_M)
    jv = np.column_stack([np.cross(z, com), np.cross(axis, com - pivot)])
    jw = np.column_stack([z, axis])
    inertia = rotation @ _tensor(*PENDULUM_INERTIA) @ rotation.T
    mass = mass + PENDULUM_MASS_KG * jv.T @ jv + jw.T @ inertia @ jw
    mass[0, 0] += GEAR_RATIO ** 2 * MOTOR_INERTIA_KGM2
    return mass


def pendulum_com_height_m(alpha):
    """Return the height of the pendulum's centre of mass above its pivot, m."""
    rotation, _, _ = _pendulum_pose(0.0, alpha)
    return float((rotation @ np.array(PENDULUM_COM_M))[2])


def lumped_constants():
    """
    Return eq. (1)'s (a, b, c, d, e) of the robot, in our convention (q1 = pi - alpha).

    ``M12`` changes sign with the pendulum's direction: the device's M12 at upright is
    negative, ours is its opposite.
    """
    upright = full_mass_matrix(math.pi)
    level = full_mass_matrix(math.pi / 2.0)
    a = upright[0, 0]
    b = level[0, 0] - a
    c = -upright[0, 1]
    d = upright[1, 1]
    e = PENDULUM_MASS_KG * GRAVITY_MPS2 * (
        pendulum_com_height_m(math.pi) - pendulum_com_height_m(0.0)) / 2.0
    return float(a), float(b), float(c), float(d), float(e)


def equivalent_parameters():
    """
    Return the plant parameters whose eq. (1) has exactly the robot's lumped constants.

    From ``b = m1 l1^2``, ``e = m1 g l1``, ``c = m1 l1 L0``, ``d = J1 + m1 l1^2`` and
    ``a = I0 + m1 L0^2``: l1 = b g / e, m1 = e / (g l1), L0 = c / (m1 l1), J1 = d - b,
    I0 = a - m1 L0^2.
    """
    a, b, c, d, e = lumped_constants()
    l1 = b * GRAVITY_MPS2 / e
    m1 = e / (GRAVITY_MPS2 * l1)
    length = c / (m1 * l1)
    return {'arm_mass_kg': ARM_MASS_KG, 'arm_length_m': length,
            'arm_inertia_kgm2': a - m1 * length ** 2, 'pendulum_mass_kg': m1,
            'pendulum_com_m': l1, 'pendulum_inertia_kgm2': d - b,
            'gravity_mps2': GRAVITY_MPS2}


def lqr_r_weight(paper, robot, paper_torque_nm=2.0):
    """
    Return the LQR's r for the robot: Bryson's rule with the paper's torque margin over gravity.

    The paper's r = 1 / (2 N m)^2 allows 2 N m, 7.2 times its pendulum's gravity torque
    amplitude e = m1 g l1. The same margin on the robot is u_max = 2 e_robot / e_paper
    (0.186 N m), so r = 1 / u_max^2 (28.8). Bryson's rule with the motor's 4.4 N m stall
    torque instead (r = 0.05), as the QUBE-Servo 2's stall torque was used, gives gains that
    spend the driver's whole 4 N m on a catch this r makes with 0.5 (test_hardware.py).
    """
    u_max = paper_torque_nm * robot.k[4] / paper.k[4]
    return 1.0 / u_max ** 2


def swingup_gains(paper, robot, motor, paper_k_energy=50.0, paper_max_arm_acceleration=50.0,
                  energy_margin=0.05):
    """
    Return the energy swing-up's gains for the robot (the ``swingup.*`` names), derived.

    With ``(a, b, c, d, e) = plant.k``, the pendulum's swing frequency ``w = sqrt(e / d)`` and
    the law of core.controllers.swingup:

    - ``k_energy``: the law's energy loop, ``dE/dt = -c k (E - E0) |dq1 cos q1|``, has the
      dimensionless gain ``c k`` (0.77 on the paper's plant), and friction on the pendulum,
      ``-b1 dq1^2``, leaves E short of E0 by ``b1 2 w / (c k)`` (the ratio of the integrals of
      ``dq1^2`` and ``|dq1 cos q1|`` over the orbit through upright is 2 w). The gain is the
      larger of the paper's ``c k`` and the one that keeps that shortfall to half the energy
      margin: ``k = 2 b1 w / (c margin e)``, 20100 on the robot (the paper's plant has no
      friction; its ``c k`` alone gives 4614, with which the robot's pendulum stops short);
    - ``max_arm_acceleration``: the law neglects the centrifugal ``b sin q1 cos q1 dq0^2``;
      the arm reaches about ``a_max pi / (2 w)`` in a half swing, so that term is
      ``(b / e) (a_max / w)^2`` of gravity's, 0.54 on the paper's plant; the same share on the
      robot gives 86.4 rad/s^2 (the paper's n = a_max L0 / g of 2.8 would ask 430 rad/s^2, an
      arm at 60 rad/s and a share of 13.4);
    - ``arm_kp``, ``arm_kd``: an arm loop critically damped at a quarter of the swing's
      frequency, ``(w / 4)^2`` and ``w / 2``, slow beside the swing it must not undo; the
      paper's plant (no friction, a heavy arm) needs none;
    - ``arm_rate_servo``: the motor's back-EMF damping ``Kc Ke r^2 / R`` (the module docstring
      of core.controllers.swingup).
    """
    _, b_p, c_p, d_p, e_p = paper.k
    _, b_r, c_r, d_r, e_r = robot.k
    w_p, w_r = math.sqrt(e_p / d_p), math.sqrt(e_r / d_r)
    b1 = robot.friction.viscous_nms_per_rad[1] if robot.friction is not None else 0.0
    k_energy = max(paper_k_energy * c_p / c_r, 2.0 * b1 * w_r / (c_r * energy_margin * e_r))
    centrifugal_share = (b_p / e_p) * (paper_max_arm_acceleration / w_p) ** 2
    max_arm_acceleration = w_r * math.sqrt(centrifugal_share * e_r / b_r)
    arm_rate = w_r / 4.0
    r = motor.gear_ratio
    servo = (motor.torque_constant_nm_per_a * motor.back_emf_constant_vs_per_rad * r * r
             / motor.resistance_ohm)
    return {'k_energy': k_energy, 'max_arm_acceleration': max_arm_acceleration,
            'energy_margin': energy_margin, 'arm_kp': arm_rate ** 2, 'arm_kd': 2.0 * arm_rate,
            'arm_rate_servo': servo}


def dual_ann_arm_lambda(robot, lam=10.0, rho=1.0):
    """
    Return lambda0, the arm's weight in the dual ANN's filtered error, for the robot.

    On r = 0 the linearised plant leaves zero dynamics with the characteristic polynomial
    (c - rho d) s^3 + (c lambda - d lambda0) s^2 + e rho s + e lambda0 (docs/model.md, "Arm
    regulation"); by Routh-Hurwitz they are stable for 0 < lambda0 < rho lambda. lambda0 = 0
    leaves a root at 0: the arm drifts, about 1 rad/s on the emulated robot, past its soft
    limit in 6 s. The value returned is the one whose slowest root decays fastest, found on a
    grid of 1e-4 of rho lambda: the arm comes back as fast as the pendulum's zero dynamics
    allow.
    """
    def slowest_decay(lam0):
        return -max(np.roots(surface_zero_dynamics(robot, lam, lam0, rho)).real)

    grid = np.linspace(0.0, rho * lam, 10001)[1:-1]
    return float(max(grid, key=slowest_decay))
