# fake_device defaults: the Armandpl/furuta firmware emulated on a pseudo-terminal, with
# upstream's robot as built (the node's plant and motor defaults: config/plant_armandpl.yaml,
# config/motor_armandpl.yaml with the winding's 0.24 H), its pendulum hanging at rest.
fake_device:
  ros__parameters:
    port: /tmp/furuta_fake_device
    initial_positions_rad: [0.0, 3.141592653589793]
    initial_velocities_radps: [0.0, 0.0]
    pendulum_zero: hanging      # RESET zeroes the pendulum encoder as if it hung down
    substep_s: 0.0005
    hold_until_torque: false    # true: a hand holds the start pose until the motor first pushes
    fault: none                 # garbage | drop | truncate | frozen_encoder | disconnect
    fault_count: 3
    disconnect_s: 1.0
    seed: 0
    truth_period_s: 0.01       # ~/true_state rate (ground truth for tests and plots)
    max_step_s: 0.005          # longer gaps in the emulator's own loop are host pauses: not simulated
    cpu_affinity: -1           # pin to this core (the driver's exchange loop on it too: docs/hardware.md); -1 = any
    realtime_priority: 45      # SCHED_FIFO of its loop, below the driver's 50 (a device's answers ignore host load); 0 = normal
