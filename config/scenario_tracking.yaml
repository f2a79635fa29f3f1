# Scenario "tracking" (beyond the paper, issue 6): from q1 = 30 deg, the arm follows a sine.
plant_simulator:
  ros__parameters:
    initial_positions_rad: [0.0, 0.5235987755982988]
    initial_velocities_radps: [0.0, 0.0]
    rate_hz: 1000.0
    duration_s: 10.0
controller:
  ros__parameters:
    dual_ann:
      arm_lambda: 3.0           # 0 < lambda0 < lambda: stable zero dynamics (docs/model.md)
arm_reference:
  ros__parameters:
    kind: sine
    amplitude_rad: 0.5
    frequency_hz: 0.2
    start_s: 2.0
disturbance_injector:
  ros__parameters:
    kind: none
