# Joint friction of the paper's "ADAMS" model (section 5), as this project reads it.
#
# The paper gives static/dynamic Coulomb coefficients 0.5 / 0.3, a stiction transition velocity of
# 0.1 mm/s and a damping coefficient of 0.2, without units or friction law. ADAMS/View's default
# units are mm, kg, N, s, deg and its revolute-joint friction torque is mu * F_reaction * R_pin:
#   viscous: 0.2 N*mm*s/deg = 0.2e-3 * 180/pi N*m*s/rad = 0.011459 N*m*s/rad;
#   Coulomb: mu * (load carried by the joint) * R_pin with R_pin = 1 mm (ADAMS' default radius):
#     arm joint carries (m0 + m1) g = 11.919 N -> static 5.960e-3, dynamic 3.576e-3 N*m;
#     pendulum joint carries m1 g = 2.207 N   -> static 1.104e-3, dynamic 0.662e-3 N*m;
#   stiction transition: 0.1 mm/s at R_pin = 1 mm -> 0.1 rad/s; full dynamic friction is reached
#   at 1.5 times that speed (ADAMS' friction transition velocity).
# Order of every list: [arm_joint, pendulum_joint].
/**:
  ros__parameters:
    friction:
      enabled: true
      viscous_nms_per_rad: [0.011459, 0.011459]
      coulomb_static_nm: [0.005960, 0.001104]
      coulomb_dynamic_nm: [0.003576, 0.000662]
      stiction_velocity_radps: [0.1, 0.1]
