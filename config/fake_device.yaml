# fake_device defaults: the Armandpl/furuta firmware emulated on a pseudo-terminal, with the
# paper's pendulum (default reading) 30 deg from upright, as the paper's experiments start.
fake_device:
  ros__parameters:
    port: /tmp/furuta_fake_device
    initial_positions_rad: [0.0, 0.5235987755982988]
    initial_velocities_radps: [0.0, 0.0]
    pendulum_zero: hanging      # RESET zeroes the pendulum encoder as if it hung down
    substep_s: 0.0005
    hold_until_torque: true     # the start pose is held until the motor first pushes
    fault: none                 # garbage | drop | truncate | frozen_encoder | disconnect
    fault_count: 3
    disconnect_s: 1.0
    seed: 0
    truth_period_s: 0.01       # ~/true_state rate (ground truth for tests and plots)
    max_step_s: 0.005          # longer gaps in the emulator's own loop are host pauses: not simulated
    cpu_affinity: -1           # pin to this core (the driver's exchange loop on it too: docs/hardware.md); -1 = any
    # The robot's winding (motor_armandpl.yaml: 0.24 H, a 30 ms electrical time constant) is
    # left out while this file's plant is the paper's: behind that lag the paper's LQR gains
    # lose the paper's pendulum through the driver (test_hardware_graph's end-to-end test fell
    # to 179 deg). inductance_h: 0.24 simulates it.
    motor:
      inductance_h: 0.0
