# Scenario "release" (system identification, docs/identification.md): a free oscillation. The
# pendulum is released at rest 1 rad from hanging and swings with no torque for 20 s: its
# decay shows the pendulum's friction, its period d / e. Alone it fixes ratios only (no
# torque, no scale): identify it together with an excitation bag.
plant_simulator:
  ros__parameters:
    initial_positions_rad: [0.0, 2.141592653589793]   # q1 = pi - 1: 1 rad from hanging
    initial_velocities_radps: [0.0, 0.0]
    rate_hz: 1000.0
    duration_s: 20.0
controller:
  ros__parameters:
    mode: excitation
    excitation:
      signal: none
disturbance_injector:
  ros__parameters:
    kind: none
