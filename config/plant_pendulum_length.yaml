# Furuta pendulum of the paper's Table 1, reading "pendulum_length" (the project's default).
#
# l1 = 25 cm of Table 1 is read as the pendulum's length: a uniform rod whose centre of gravity is
# at 0.125 m, J1 = m1*(0.25)^2/12 about its centre; the arm is a uniform rod about its end,
# I0 = m0*L0^2/3. Table 1 lists l0 = 55 cm, which the nomenclature calls the arm's total length,
# beside l1 = 25 cm: read alike, l1 is the pendulum's total length. It is the only reading under
# which all three controllers of Table 2 balance from 30 deg with their published gains, as the
# paper reports they do (docs/model.md, "Readings of Table 1").
/**:
  ros__parameters:
    plant:
      reading: pendulum_length
      arm_mass_kg: 0.99
      arm_length_m: 0.55
      arm_inertia_kgm2: 0.099825       # m0 * L0^2 / 3
      pendulum_mass_kg: 0.225
      pendulum_com_m: 0.125
      pendulum_inertia_kgm2: 0.001171875  # m1 * 0.25^2 / 12
      gravity_mps2: 9.81
