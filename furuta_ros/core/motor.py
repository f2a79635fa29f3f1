"""
A DC motor behind a voltage-limited amplifier: command (duty or volts) <-> output torque.

``tau = r * Kc * (V - Ke * r * w) / R`` with V = duty * supply voltage, w the arm (output shaft)
speed, r the gear ratio, Kc and Ke the torque and back-EMF constants of the motor, R its
resistance: the steady state of the winding. A winding of inductance L reaches it with the
electrical time constant L / R (``L di/dt = V - R i - Ke r w``, ``tau = r Kc i``): 30 ms on the
Armandpl/furuta robot (0.24 H, 8 ohm), which its fake device simulates and the driver's
observer models (:class:`Winding`); the driver, which cannot see the current, commands the
steady state.

Two motors use it: the Armandpl/furuta robot's (``config/motor_armandpl.yaml``; the driver
inverts it to command a torque, the fake device applies it to the simulated arm), and the Quanser
QUBE-Servo 2's (``config/motor_qube_servo2.yaml``, r = 1, ``supply_v`` the courseware's 10 V
amplifier limit), which the offline simulator puts between the controller's torque command and
the arm when a scenario names a motor file (``Scenario.motor_files``).
"""

from dataclasses import dataclass
import math

from .params import load_parameters, require_float, section
from .plant import accelerations_sc, friction_torques, rk4_step

# The largest value of each motor parameter (docs/robustness.md): a bench supply, a winding, a
# gearbox and motor constants far beyond any motor that turns a pendulum's arm.
_HIGHEST = {'supply_v': 1e3, 'resistance_ohm': 1e6, 'gear_ratio': 1e4,
            'torque_constant_nm_per_a': 100.0, 'back_emf_constant_vs_per_rad': 100.0,
            'inductance_h': 10.0}
_LOWEST = {'inductance_h': 0.0}  # 0: the steady state at once; every other value > 0


@dataclass(frozen=True)
class MotorParams:
    """Motor and supply; defaults: the robot's (24 V, 8 ohm, gear 6.25, Kc = Ke = 0.235)."""

    supply_v: float = 24.0
    resistance_ohm: float = 8.0
    gear_ratio: float = 6.25
    torque_constant_nm_per_a: float = 0.235
    back_emf_constant_vs_per_rad: float = 0.235
    inductance_h: float = 0.0

    @classmethod
    def from_parameters(cls, params):
        """Build from the ``motor.*`` parameters (defaults for those absent)."""
        values = section(params, 'motor')
        defaults = cls()
        return cls(**{name: require_float(values, name, _LOWEST.get(name, 1e-9),
                                          _HIGHEST[name], default=getattr(defaults, name))
                      for name in cls.__dataclass_fields__})

    @property
    def electrical_time_constant_s(self):
        """Return L / R, s."""
        return self.inductance_h / self.resistance_ohm

    @property
    def stall_torque_nm(self):
        """Return the torque at full duty and standstill, N m."""
        return self.torque_at(1.0, 0.0)

    def torque_at(self, duty_fraction, arm_speed_radps):
        """Return the output torque for a signed duty fraction and an arm speed."""
        r = self.gear_ratio
        volts = duty_fraction * self.supply_v
        return r * self.torque_constant_nm_per_a * (
            volts - self.back_emf_constant_vs_per_rad * r * arm_speed_radps) / self.resistance_ohm

    def duty_for(self, torque_nm, arm_speed_radps):
        """
        Return (signed duty fraction in [-1, 1], torque that duty gives) for a wanted torque.

        The voltage adds the back-EMF at the measured speed, so the torque is the one asked for
        until the supply saturates; then the returned torque is what the motor really gives.
        """
        r = self.gear_ratio
        volts = (torque_nm * self.resistance_ohm / (r * self.torque_constant_nm_per_a)
                 + self.back_emf_constant_vs_per_rad * r * arm_speed_radps)
        duty = max(-1.0, min(1.0, volts / self.supply_v))
        return duty, self.torque_at(duty, arm_speed_radps)

    def torque_through_amplifier(self, torque_nm, measured_speed_radps, true_speed_radps):
        """
        Return the torque the arm gets when a driver asks for ``torque_nm``.

        The driver's volts use the speed it measured; the back-EMF is the one of the true speed.
        """
        duty, _ = self.duty_for(torque_nm, measured_speed_radps)
        return self.torque_at(duty, true_speed_radps)

    @classmethod
    def load(cls, *files):
        """Load from parameter files (names in ``config/`` or paths)."""
        return cls.from_parameters(load_parameters(files, 'plant_simulator'))


class Winding:
    """
    The current of a motor's winding, ``L di/dt = V - R i - Ke r w``.

    :meth:`drive` integrates the current with the plant it turns, one RK4 over the state
    (q0, q1, dq0, dq1, i): the back-EMF couples the two faster than a step. On the robot the
    back-EMF alone would stop the arm in J R / (Kc Ke r^2) = 0.7 ms, and with the winding's
    30 ms the arm and the current ring at the fast pole of observer.linear_model, 367 rad/s
    (58 Hz) with a damping ratio of 0.05 (the pendulum's inertia, reduced at that frequency,
    leaves a - c^2 / d of the arm's; test_observer.py checks the ringing against the pole);
    holding w over a step instead (:meth:`step`) takes several times too little damping out
    of that resonance at a 0.5 ms step. :meth:`step` is exact while the
    arm is still (a hand holds it). With L = 0 the torque is the steady state's
    (MotorParams.torque_at). Zero duty coasts: the robot's DRV8871 bridge (upstream's
    robot/hardware/README.md, line 11) leaves the motor open with both inputs low, so no
    current and no back-EMF braking.
    """

    def __init__(self, motor: MotorParams):
        self.motor = motor
        self.current_a = 0.0

    def reset(self):
        """No current (the motor switched off long enough ago)."""
        self.current_a = 0.0

    def step(self, duty_fraction: float, arm_speed_radps: float, h_s: float) -> float:
        """Advance the current by ``h_s``; return the mean output torque over the step."""
        if duty_fraction == 0.0:
            self.current_a = 0.0
            return 0.0
        m = self.motor
        r, kc = m.gear_ratio, m.torque_constant_nm_per_a
        steady = (duty_fraction * m.supply_v
                  - m.back_emf_constant_vs_per_rad * r * arm_speed_radps) / m.resistance_ohm
        if m.inductance_h <= 0.0 or h_s <= 0.0:
            self.current_a = steady
            return r * kc * steady
        ratio = h_s / m.electrical_time_constant_s
        decay = math.exp(-ratio)
        mean = steady + (self.current_a - steady) * (1.0 - decay) / ratio
        self.current_a = steady + (self.current_a - steady) * decay
        return r * kc * mean

    def drive(self, plant, state: tuple, duty_fraction: float, h_s: float) -> tuple:
        """
        Advance ``state`` of ``plant`` and the current together by ``h_s`` under a held duty.

        One RK4 step of the 5-state system, written out on floats as plant.rk4_step is (the
        fake device runs it 2000 times a second, the driver's observer 4000).

        :return: (the new state, the mean output torque over the step).
        """
        if duty_fraction == 0.0:
            self.current_a = 0.0
            return rk4_step(plant, state, 0.0, 0.0, h_s), 0.0
        m = self.motor
        gain = m.gear_ratio * m.torque_constant_nm_per_a
        volts = duty_fraction * m.supply_v
        ke_r = m.back_emf_constant_vs_per_rad * m.gear_ratio
        resistance, inductance = m.resistance_ohm, m.inductance_h
        k, friction = plant.k, plant.friction
        sin, cos = math.sin, math.cos

        def slope(q1, v0, v1, current):
            if inductance > 0.0:
                di = (volts - resistance * current - ke_r * v0) / inductance
            else:
                current, di = (volts - ke_r * v0) / resistance, 0.0
            torque = gain * current
            f0, f1 = friction_torques(friction, v0, v1)
            a0, a1 = accelerations_sc(k, sin(q1), cos(q1), v0, v1, torque + f0, f1)
            return a0, a1, di, torque

        q0, q1, v0, v1 = state
        i = self.current_a
        a0, a1, ia, ta = slope(q1, v0, v1, i)
        half = 0.5 * h_s
        v0b, v1b = v0 + half * a0, v1 + half * a1
        b0, b1, ib, tb = slope(q1 + half * v1, v0b, v1b, i + half * ia)
        v0c, v1c = v0 + half * b0, v1 + half * b1
        c0, c1, ic, tc = slope(q1 + half * v1b, v0c, v1c, i + half * ib)
        v0d, v1d = v0 + h_s * c0, v1 + h_s * c1
        d0, d1, id_, td = slope(q1 + h_s * v1c, v0d, v1d, i + h_s * ic)
        sixth = h_s / 6.0
        new_state = (q0 + sixth * (v0 + 2.0 * (v0b + v0c) + v0d),
                     q1 + sixth * (v1 + 2.0 * (v1b + v1c) + v1d),
                     v0 + sixth * (a0 + 2.0 * (b0 + c0) + d0),
                     v1 + sixth * (a1 + 2.0 * (b1 + c1) + d1))
        if inductance > 0.0:
            self.current_a = i + sixth * (ia + 2.0 * (ib + ic) + id_)
        else:
            self.current_a = (volts - ke_r * new_state[2]) / resistance
        return new_state, (ta + 2.0 * (tb + tc) + td) / 6.0
