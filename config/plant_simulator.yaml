# plant_simulator defaults (what it runs with no parameter file): the paper's default scenario
# in realtime mode. The plant itself comes from a plant_*.yaml file (default reading built in).
plant_simulator:
  ros__parameters:
    mode: realtime              # realtime | lockstep
    rate_hz: 1000.0
    substeps: 1
    initial_positions_rad: [0.0, 0.5235987755982988]
    initial_velocities_radps: [0.0, 0.0]
    max_torque_nm: 50.0
    command_timeout_s: 0.05     # watchdog (realtime); lockstep waits this long, wall time
    duration_s: 0.0             # 0: run until shut down
    peer_timeout_s: 30.0
    wait_for_controller: true   # and once a controller publishes commands and reads states
    wait_for_subscribers: 1     # start once this many /joint_states subscribers are matched
    stats_period_s: 1.0
    publish_clock: false        # always on in lockstep
