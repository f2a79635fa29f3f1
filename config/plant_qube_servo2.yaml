# Quanser QUBE-Servo 2 with its rotary pendulum module: Quanser's published values
# (qube2_rotpen_param.m of the courseware; QUBE-Servo 2 user manual, table of parameters).
#
#   rotary arm: Mr = 0.095 kg, Lr = 0.085 m (motor axis to pendulum pivot),
#               Jr = Mr Lr^2 / 12 = 5.7198e-5 kg m^2, which the courseware calls the inertia
#               "about pivot" and uses as such in its model; a uniform rod turning about its end
#               would have Mr Lr^2 / 3 = 2.2879e-4 (docs/model.md reports both).
#   pendulum:   Mp = 0.024 kg, Lp = 0.129 m (total), centre of gravity at Lp / 2 = 0.0645 m,
#               Jp = Mp Lp^2 / 12 = 3.3282e-5 kg m^2 about its centre.
#   damping:    Dr = 0.0015, Dp = 0.0005 N m s/rad (viscous, the courseware's "equivalent
#               viscous damping"); no Coulomb friction is published.
#
# The courseware's equations are eq. (1) exactly (M11 = Jr + Mp Lr^2 + Mp Lp^2/4 sin^2 alpha,
# M22 = Jp + Mp Lp^2/4, |M12| = Mp Lp Lr/2 cos alpha), with theta = q0 and alpha = -q1
# (core/courseware.py; test_qube_servo2.py checks it at random states). The motor is voltage-driven:
# use motor_qube_servo2.yaml with it (the 10 V amplifier limit makes 0.05 N m the stall torque).
/**:
  ros__parameters:
    plant:
      reading: qube_servo2
      arm_mass_kg: 0.095
      arm_length_m: 0.085
      arm_inertia_kgm2: 5.7198e-5       # Mr * Lr^2 / 12 (Quanser's value)
      pendulum_mass_kg: 0.024
      pendulum_com_m: 0.0645
      pendulum_inertia_kgm2: 3.3282e-5  # Mp * Lp^2 / 12 about the centre of gravity
      gravity_mps2: 9.81
    friction:
      enabled: true
      viscous_nms_per_rad: [0.0015, 0.0005]
      coulomb_static_nm: [0.0, 0.0]
      coulomb_dynamic_nm: [0.0, 0.0]
      stiction_velocity_radps: [0.1, 0.1]
