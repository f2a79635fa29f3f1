# Scenario "dither" (system identification, docs/identification.md): balancing from 10 deg
# with a small multisine added to the controller's command, for 30 s: data from the
# operating region, to validate an identified plant where the controllers work.
plant_simulator:
  ros__parameters:
    initial_positions_rad: [0.0, 0.17453292519943295]   # q1 = 10 deg
    initial_velocities_radps: [0.0, 0.0]
    rate_hz: 1000.0
    duration_s: 30.0
controller:
  ros__parameters:
    mode: dither
    excitation:
      signal: multisine
      amplitude_nm: 0.3
      f_min_hz: 0.5
      f_max_hz: 8.0
      period_s: 10.0
disturbance_injector:
  ros__parameters:
    kind: none
