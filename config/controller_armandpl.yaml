# Controller gains for the Armandpl/furuta robot (config/plant_armandpl.yaml behind its 24 V
# motor, config/motor_armandpl.yaml, through hardware_driver). hardware.launch.py loads this
# file after controller.yaml. Derivations: docs/hardware.md, "Gains for the robot";
# test/test_hardware.py recomputes them and runs them on the emulated robot.
controller:
  ros__parameters:
    controller_type: lqr
    # A release at the torque gate's edge (15 deg) is held with 0.5 N m; LQR's own u_max
    # (0.186 N m, below) is not enough for it.
    max_torque_nm: 0.5
    lqr:
      # Bryson's rule with the paper's torque margin over gravity: u_max = 2 N m * e_robot /
      # e_paper = 0.186 N m (analysis/armandpl.py lqr_r_weight). The stall torque's r (0.05)
      # spends the driver's whole 4 N m on a catch this r makes with 0.5.
      r_weight: 28.84
    dual_ann:
      # The QUBE-Servo 2's derivation (analysis/qube.py derived_gains) on this plant, and the
      # arm's weight whose zero dynamics decay fastest (analysis/armandpl.py
      # dual_ann_arm_lambda: without it the arm drifts past its soft limit). Behind the
      # robot's motor they need the driver's observer (velocity_estimate: observer) and a
      # release within 10 deg: the arm's friction loses it from 14.9 (docs/hardware.md).
      arm_rate_weight: 0.2313
      torque_scale: 0.00494
      arm_lambda: 0.2554
    swingup:
      # analysis/armandpl.py swingup_gains: the energy loop's gain large enough for the
      # pendulum's friction, the arm acceleration with the paper's centrifugal share, an arm
      # loop at a quarter of the swing's frequency, the motor's back-EMF damping as the arm
      # rate servo (docs/hardware.md, "Gains for the robot").
      k_energy: 20101.6
      max_arm_acceleration: 86.446
      arm_kp: 7.3139
      arm_kd: 5.4088
      arm_rate_servo: 0.26965
