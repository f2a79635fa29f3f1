# Furuta pendulum of the paper's Table 1, reading "point_mass".
#
# Table 1 gives m0, l0 (= L0), m1, l1 but no arm inertia I0 and no pendulum inertia J1.
# This reading takes l1 as the paper's own nomenclature defines it (distance from the pivot to the
# pendulum's centre of gravity) and J1 = 0, a point-mass pendulum: eq. (1) is the exact Lagrangian
# of this body (for J1 > 0 it omits the J1*sin(q1)^2 term a real rod adds to M11). The arm is a
# uniform rod of mass m0 and length L0 turning about its end: I0 = m0*L0^2/3.
# The baselines' linear parts are stabilising here, but Moreno and Sicard do not catch the
# pendulum from 30 deg (docs/model.md, "Readings of Table 1").
/**:
  ros__parameters:
    plant:
      reading: point_mass
      arm_mass_kg: 0.99
      arm_length_m: 0.55
      arm_inertia_kgm2: 0.099825       # m0 * L0^2 / 3
      pendulum_mass_kg: 0.225
      pendulum_com_m: 0.25
      pendulum_inertia_kgm2: 0.0       # J1 about the centre of gravity
      gravity_mps2: 9.81
