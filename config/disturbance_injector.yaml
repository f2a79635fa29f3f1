# disturbance_injector defaults: the paper's pulse (0.5 N m, 0.1 s, pendulum joint) at 5 s.
disturbance_injector:
  ros__parameters:
    kind: pulse                 # none | pulse | step | periodic | noise
    joint: pendulum_joint
    start_s: 5.0
    torque_nm: 0.5
    duration_s: 0.1
    period_s: 1.0
    std_nm: 0.05
    hold_s: 0.01
    seed: 0
    horizon_s: 3600.0
    lookahead_s: 1.0
    publish_period_s: 0.05
