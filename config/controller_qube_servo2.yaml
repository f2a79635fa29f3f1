# Controller gains for the Quanser QUBE-Servo 2 (config/plant_qube_servo2.yaml behind
# config/motor_qube_servo2.yaml). Use after controller.yaml:
#   ros2 run furuta_ros controller --ros-args --params-file <share>/config/plant_qube_servo2.yaml \
#     --params-file <share>/config/controller.yaml \
#     --params-file <share>/config/controller_qube_servo2.yaml
# Every number is derived in furuta_ros/analysis/qube.py (docs/model.md, "QUBE-Servo 2");
# test/test_qube_servo2.py recomputes them and balances both readings of the arm inertia.
controller:
  ros__parameters:
    max_torque_nm: 0.05       # the stall torque at the courseware's 10 V: kt * 10 / Rm
    dual_ann:                 # also sign and shl
      arm_rate_weight: 0.2995 # rho* = (d_P / c_P)(c_Q / d_Q): the paper's rho = 1 needs c > d
      # s* = (|G_paper| / |G_QUBE|) (p_QUBE / p_paper), derived for the rod-end arm inertia
      # (Mr Lr^2 / 3): it balances both readings without chattering; the courseware reading's
      # own s* (0.00505) is too small for the heavier arm.
      torque_scale: 0.011
    moreno:
      arm_rate_weight: 0.2995 # the same surface; no derived torque_scale balances it (docs/model.md)
    lqr:
      r_weight: 400.0         # Bryson's rule with the QUBE's 0.05 N m (the paper's: 2 N m)
