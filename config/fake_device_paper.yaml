# fake_device with the paper's pendulum (default reading) held at the paper's start, 30 deg
# from upright, until the motor first pushes; its motor without the winding: behind the
# robot's 30 ms lag the paper's LQR gains lose the paper's pendulum through the driver (it
# fell to 179 deg). Use after fake_device.yaml, with a driver whose catch window takes 30 deg:
#   fake_device --ros-args --params-file config/fake_device.yaml \
#     --params-file config/plant_pendulum_length.yaml --params-file config/fake_device_paper.yaml
#   hardware_driver ... -p catch_window_deg:=35.0
fake_device:
  ros__parameters:
    initial_positions_rad: [0.0, 0.5235987755982988]
    hold_until_torque: true
    motor:
      inductance_h: 0.0
