# Excitation of the Armandpl/furuta robot for system identification (docs/identification.md):
# load after config/hardware_driver.yaml (hardware.launch.py params_file:=...), with the
# pendulum hanging still. A multisine of 0.08 N m over 0.5-4 Hz, about the pendulum's 1.7 Hz,
# swings upstream's pendulum about 1 rad and its arm about 1.6 rad (the emulated robot through
# fake_device and hardware_driver): the swing shows b, which enters the arm's inertia as
# b sin^2 q1 (0.04 N m over 0.2-5 Hz swung it 0.3 rad, and the fit through the motor left a
# 5 % and b 2.7 % low, the motor 20 % off and the arm's Coulomb level 62 % high). A PRBS of
# 0.1 N m in 20 ms bits added to it steps the volts: the steps ring the arm and the winding at
# their common mode (34 Hz), which fixes the motor's scale; the slow multisine alone leaves
# its gain, back-EMF and the arm's friction free to grow together (the motor 20 % off).
controller:
  ros__parameters:
    mode: excitation
    max_torque_nm: 0.15
    excitation:
      signal: multisine
      amplitude_nm: 0.08
      f_min_hz: 0.5
      f_max_hz: 4.0
      period_s: 10.0
      arm_limit_rad: 3.141592653589793   # half a turn each way, inside the driver's soft limit
      swing_limit_rad: 2.5
      arm_kp_nm_per_rad: 0.005
      arm_kd_nms_per_rad: 0.0005
      # 1 s of zero torque after each 3 s: zero duty leaves the bridge open, the motor coasts,
      # and the arm's own friction shows apart from the back-EMF damping (r^2 Kt Ke / R =
      # 0.27 N m s/rad, 900 times it), which acts whenever the arm is driven.
      drive_s: 3.0
      rest_s: 1.0
      steps_nm: 0.1
      steps_bit_s: 0.02
hardware_driver:
  ros__parameters:
    # The gate opens once the pendulum hangs still, and stays open (docs/hardware.md).
    torque_gate: catch_or_hanging
