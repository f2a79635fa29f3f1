# hardware_driver defaults, for the Armandpl/furuta robot (or fake_device at the same port).
# Motor parameters: motor_armandpl.yaml.
hardware_driver:
  ros__parameters:
    port: /dev/ttyACM0          # fake_device: /tmp/furuta_fake_device
    baud: 921600
    rate_hz: 1000.0             # exchange loop; the link's round trip bounds it
    answer_timeout_s: 0.005     # no full answer by then: flush, resend next cycle
    command_grace_s: 0.0005     # at a deadline, wait up to this long for the answer to the last state
    link_timeout_s: 0.5         # no valid answer this long -> 'link' fault (device watchdog)
    reset_on_configure: true    # RESET the device (encoders to zero: pendulum hanging!)
    self_test: false            # at configure: pulse the motor, refuse wrong signs (hardware/selftest.py)
    self_test_duty: 0.1         # the pulse: 0.1 of 24 V for 50 ms turns upstream's arm 0.08 rad
    self_test_pulse_s: 0.05
    autostart: false            # configure and activate at start, without a lifecycle manager
    reconnect_backoff_s: [0.1, 2.0]   # first and longest wait between reopen attempts
    stats_period_s: 1.0
    realtime_priority: 50       # SCHED_FIFO priority of the exchange process (as ros2_control's
                                # controller manager); refused -> a warning, normal scheduling
    cpu_affinity: -1            # pin the exchange process to this core; -1 = any
    max_torque_nm: 4.0
    command_timeout_s: 0.05     # stale command -> zero torque
    arm_soft_limit_rad: 6.283185307179586
    revolution_limit: 2.0       # |q0| beyond this many turns -> latched fault
    max_arm_velocity_radps: 40.0
    max_pendulum_velocity_radps: 60.0
    stale_encoder_s: 0.2        # positions frozen this long under torque -> latched fault
    stale_torque_nm: 0.05
    torque_gate: catch          # catch | catch_or_hanging (swing-up) | off (docs/hardware.md)
    catch_window_deg: 15.0      # no torque until the pendulum is this close to upright...
    release_deg: 45.0           # ...and none again once it is this far: a hand never meets the arm
    arm_sign: 1.0               # device direction -> ours (docs/hardware.md, "Directions"):
    pendulum_sign: -1.0         # upstream's robot counts the pendulum as pi - q1 from hanging
    pendulum_offset_rad: 3.141592653589793   # device angle of upright (zero = hanging)
