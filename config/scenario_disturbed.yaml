# Scenario "disturbed" (the paper's Table 3): as nominal, plus 0.5 N m on the pendulum joint for
# 0.1 s from t = 5 s (the paper does not give the start; docs/errata.md).
plant_simulator:
  ros__parameters:
    initial_positions_rad: [0.0, 0.5235987755982988]
    initial_velocities_radps: [0.0, 0.0]
    rate_hz: 1000.0
    duration_s: 10.0
disturbance_injector:
  ros__parameters:
    kind: pulse
    joint: pendulum_joint
    start_s: 5.0
    duration_s: 0.1
    torque_nm: 0.5
