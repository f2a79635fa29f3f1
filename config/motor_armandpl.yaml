# The motor of the open-hardware Furuta pendulum of Armandpl/furuta (its robot's published
# values): output torque = r * Kc * (V - Ke * r * w) / R, V = duty * supply, w = arm speed.
# Read by hardware_driver (torque -> duty) and fake_device (duty -> torque).
/**:
  ros__parameters:
    motor:
      supply_v: 24.0
      resistance_ohm: 8.0
      gear_ratio: 6.25
      torque_constant_nm_per_a: 0.235
      back_emf_constant_vs_per_rad: 0.235
      inductance_h: 0.24        # furuta/robot.py line 122: L / R = 30 ms (fake_device simulates it)
