# The open-hardware Furuta pendulum of Armandpl/furuta (github.com/Armandpl/furuta, commit
# c360dc5), as eq. (1) sees it. Use with config/motor_armandpl.yaml (its 24 V motor) and
# config/controller_armandpl.yaml (gains derived for it).
#
# Derived from upstream's robot/hardware/v2/robot.urdf by furuta_ros/analysis/armandpl.py
# (test_armandpl.py recomputes every number): the URDF's two bodies give eq. (1)'s lumped
# constants a = 1.9432e-4, b = 2.1772e-4, c = 1.6758e-4, d = 2.1953e-4 kg m^2 and
# e = 2.5690e-2 N m. The physical pendulum (URDF lines 47-50: 45.8 g, centre of mass 57.2 mm
# from its axis and 47.5 mm out along the arm, product of inertia I_yz = 4.32e-5 kg m^2) gives
# eq. (1) no such constants: the parameters below are the equivalent ones that do, exactly
# (l1 = b g / e, m1 = e / (g l1), L0 = c / (m1 l1), J1 = d - b, I0 = a - m1 L0^2). I0 holds
# the arm link (URDF lines 30-33: 4.805e-5 about the motor axis), the pendulum's own inertia
# about the vertical and the motor's rotor reflected through the 6.25:1 gearbox
# (furuta/robot.py lines 114-115: 6.25^2 * 1e-8).
#
# Friction: upstream's simulator (furuta/robot.py, PendulumDynamics lines 136 and 143-144)
# applies viscous 3e-4 N m s/rad and Coulomb 8e-3 N m on the arm (MotorDynamics f_v and f_c,
# lines 118 and 120, with the 0.01 rad/s stiction speed of line 121), viscous 2e-4 on the
# pendulum. Line 119 lists f_s = 0.1 N m as "Coulomb" but the simulator does not use it.
#
# Directions (docs/hardware.md, "Directions"): the device's pendulum angle from hanging is
# pi - q1, its arm angle is q0; hardware_driver's pendulum_sign -1 reads it.
/**:
  ros__parameters:
    plant:
      reading: armandpl
      arm_mass_kg: 0.0533
      arm_length_m: 0.06399309      # equivalent L0 (the pivot is 47.5 mm out)
      arm_inertia_kgm2: 6.532683e-5  # equivalent I0 about the motor axis
      pendulum_mass_kg: 0.03149835  # equivalent m1 (the pendulum weighs 45.8 g)
      pendulum_com_m: 0.08313951  # equivalent l1 (its centre of mass is 57.2 mm out)
      pendulum_inertia_kgm2: 1.808875e-6
      gravity_mps2: 9.81
    friction:
      enabled: true
      viscous_nms_per_rad: [3.0e-4, 2.0e-4]
      coulomb_static_nm: [8.0e-3, 0.0]
      coulomb_dynamic_nm: [8.0e-3, 0.0]
      stiction_velocity_radps: [0.01, 0.1]
