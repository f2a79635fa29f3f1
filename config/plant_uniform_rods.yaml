# Furuta pendulum of the paper's Table 1, reading "uniform_rods".
#
# l1 = 0.25 m is the distance to the centre of gravity of a uniform rod pendulum of length
# 2*l1 = 0.5 m, so J1 = m1*(2*l1)^2/12 about its centre; the arm is a uniform rod about its end,
# I0 = m0*L0^2/3. Under this reading Moreno's published gains are not stabilising (docs/model.md).
/**:
  ros__parameters:
    plant:
      reading: uniform_rods
      arm_mass_kg: 0.99
      arm_length_m: 0.55
      arm_inertia_kgm2: 0.099825       # m0 * L0^2 / 3
      pendulum_mass_kg: 0.225
      pendulum_com_m: 0.25
      pendulum_inertia_kgm2: 0.0046875 # m1 * (2 * l1)^2 / 12
      gravity_mps2: 9.81
