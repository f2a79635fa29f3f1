# Scenario "excitation" (system identification, docs/identification.md): the pendulum hangs at
# rest and the arm is driven by a 0.2-5 Hz multisine for 60 s, for `furuta-ros identify`.
# The amplitude suits the plants of Table 1 (their arm needs about 2 N m to swing the
# pendulum 1-2 rad); config/excitation_armandpl.yaml has the robot's.
plant_simulator:
  ros__parameters:
    initial_positions_rad: [0.0, 3.141592653589793]   # q1 = pi: hanging
    initial_velocities_radps: [0.0, 0.0]
    rate_hz: 1000.0
    duration_s: 60.0
controller:
  ros__parameters:
    mode: excitation
    max_torque_nm: 4.0
    excitation:
      signal: multisine
      amplitude_nm: 2.0
      f_min_hz: 0.2
      f_max_hz: 5.0
      period_s: 10.0
      components: 12
      arm_limit_rad: 6.283185307179586   # one turn each way, as the robot's soft limit
      swing_limit_rad: 2.5               # never over the top
      arm_kp_nm_per_rad: 1.0             # keeps the arm near its start
      arm_kd_nms_per_rad: 0.2
      ramp_s: 1.0
disturbance_injector:
  ros__parameters:
    kind: none
