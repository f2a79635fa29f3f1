# Scenario "nominal" (the paper's Table 2): from q1 = 30 deg at rest, no disturbance, 10 s.
plant_simulator:
  ros__parameters:
    initial_positions_rad: [0.0, 0.5235987755982988]   # q0 = 0, q1 = 30 deg
    initial_velocities_radps: [0.0, 0.0]
    rate_hz: 1000.0
    duration_s: 10.0
disturbance_injector:
  ros__parameters:
    kind: none
