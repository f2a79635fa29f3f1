"""
Swing-up from hanging by energy control, and the supervisor that hands over to a balancer.

Energy control (Astrom and Furuta, "Swinging up a pendulum by energy control", Automatica
36, 2000), derived here for eq. (1) in this project's conventions (q1 = 0 upright):

- the pendulum's own energy, zero upright at rest and ``-2 e`` hanging at rest::

      E = 1/2 d dq1^2 + e (cos q1 - 1),      d = J1 + m1 l1^2,  e = m1 g l1

- the second row of eq. (1) with no torque on the pendulum,
  ``c cos q1 ddq0 + d ddq1 = b sin q1 cos q1 dq0^2 + e sin q1``, gives::

      dE/dt = d dq1 ddq1 - e sin q1 dq1 = -c cos q1 dq1 ddq0 + b sin q1 cos q1 dq0^2 dq1

  so the arm's acceleration is the input that pumps energy (the last term, centrifugal, is
  small while the arm turns slowly and is left to the feedback);
- the law: ``ddq0* = sat_amax(k_E (E - E0) sign(dq1 cos q1))`` makes ``d(E - E0)/dt =
  -c k_E (E - E0) |dq1 cos q1|`` (unsaturated): the energy goes to E0 and stays there. With
  E0 = 0 exactly the pendulum would creep up the homoclinic orbit and reach upright only in
  infinite time, so E0 is a little above it (``energy_margin`` of the swing's 2 e, 5 %): it
  arrives with a little speed, for the catch. At rest (``dq1 cos q1 = 0``) the sign is taken
  as +1, so the pendulum is kicked off;
- the torque that gives ``ddq0*`` comes from the inverse dynamics of eq. (1) (the pendulum's
  reaction included), then the saturation. This is model-based, as LQR is: it needs the plant.

An optional arm term ``- arm_kp q0 - arm_kd dq0`` in ``ddq0*`` keeps the arm from wandering
(0 by default: Astrom and Furuta's law as published).

Behind a voltage-driven motor (the hardware driver turns a torque into a duty with the
back-EMF of the arm rate it measured, ``V = Ke r dq0_m + tau R / (Kc r)``) the arm is a rate
source, not a torque source: its back-EMF damps it in ``a R / (Kc Ke r^2)``, less than a
control period on upstream's robot (0.7 ms), so a torque asked for over one period is spent
before the period ends. ``arm_rate_servo`` (B, N m s/rad; 0 by default: a torque source)
then integrates ``ddq0*`` into an arm rate reference w and asks for
``tau_ff + B (w - dq0)``: with B the motor's own ``Kc Ke r^2 / R`` the driver's voltage is
``Ke r w + tau_ff R / (Kc r)``, in which the measured rate cancels (its 400-count
quantisation and its age no longer enter) and the motor's back-EMF makes the arm follow w.

``SwingUpCatch`` runs the swing-up until the pendulum enters the catch region (|q1| below
``catch_rad`` with an energy within ``catch_energy`` of the swing's 2 e of upright's: slow
enough to hold; a pendulum that only passes through after a fall is not caught), then the
balance controller (any Controller: dual_ann, lqr, ...), reset at the hand-over so that it
starts as it would from that state, and fed the arm angle relative to
where the arm was at the catch (the swing-up leaves the arm anywhere, turns away; a balancer
that regulates q0, as LQR does, would otherwise spend the catch's torque on winding it back);
it goes back to swing-up when |q1| exceeds ``release_rad`` (> ``catch_rad``: hysteresis, so
noise at the border cannot chatter).
"""

import math

from .base import Controller
from ..contract import wrap_angle
from ..plant import accelerations_sc, friction_torques


def pendulum_energy(plant, q1, dq1):
    """Return E = 1/2 d dq1^2 + e (cos q1 - 1): 0 upright at rest, -2 e hanging at rest (J)."""
    _, _, _, d, e = plant.k
    return 0.5 * d * dq1 * dq1 + e * (math.cos(q1) - 1.0)


def torque_for_arm_acceleration(plant, q1, dq0, dq1, ddq0):
    """
    Return the arm torque that gives the arm acceleration ``ddq0`` (eq. (1) and the friction).

    The plant's friction (None: the paper's frictionless plant) is the model's at the measured
    rates, the arm's taken at least at its stiction velocity in the direction of ``ddq0``: an
    arm at rest needs its static friction overcome before it accelerates at all (on upstream's
    robot 8 mN m, the torque of 120 rad/s^2 at hanging).
    """
    k = plant.k
    s, co = math.sin(q1), math.cos(q1)
    friction = plant.friction
    f0 = f1 = 0.0
    if friction is not None:
        v_s = friction.stiction_velocity_radps[0]
        onset = dq0 if abs(dq0) > v_s else math.copysign(v_s, ddq0)
        f0, _ = friction_torques(friction, onset, 0.0)
        _, f1 = friction_torques(friction, 0.0, dq1)
    # ddq is affine in tau0: evaluate at 0 and 1 N m and solve (the pendulum's friction in).
    at_zero = accelerations_sc(k, s, co, dq0, dq1, f0, f1)[0]
    per_nm = accelerations_sc(k, s, co, dq0, dq1, 1.0 + f0, f1)[0] - at_zero
    return (ddq0 - at_zero) / per_nm


class EnergySwingUp(Controller):
    """Astrom-Furuta energy control of the pendulum through the arm (module docstring)."""

    name = 'swingup'
    runs_supported = False  # its branches and its model's friction take one run
    signal_names = ('energy', 'arm_acceleration', 'u')
    tunable = {'k_energy': 'k_energy', 'max_arm_acceleration': 'max_arm_acceleration',
               'arm_kp': 'arm_kp', 'arm_kd': 'arm_kd', 'arm_rate_servo': 'arm_rate_servo'}

    def __init__(self, dt_s, plant, k_energy=50.0, max_arm_acceleration=50.0,
                 energy_margin=0.05, arm_kp=0.0, arm_kd=0.0, max_torque_nm=math.inf,
                 arm_rate_servo=0.0):
        if not (k_energy > 0.0 and max_arm_acceleration > 0.0 and arm_kp >= 0.0
                and arm_kd >= 0.0 and arm_rate_servo >= 0.0 and 0.0 <= energy_margin < 1.0):
            raise ValueError('k_energy and max_arm_acceleration must be > 0, arm gains and '
                             'arm_rate_servo >= 0, 0 <= energy_margin < 1')
        self.plant = plant
        self.target_energy = energy_margin * 2.0 * plant.k[4]
        self.k_energy, self.max_arm_acceleration = float(k_energy), float(max_arm_acceleration)
        self.arm_kp, self.arm_kd = float(arm_kp), float(arm_kd)
        self.arm_rate_servo = float(arm_rate_servo)
        super().__init__(dt_s, max_torque_nm)

    def _reset(self):
        self.rate_reference = None  # taken from the measured arm rate at the first step

    def _compute(self, dt_s, q0, q1, dq0, dq1):
        energy = pendulum_energy(self.plant, q1, dq1)
        direction = dq1 * math.cos(q1)
        pump = self.k_energy * (energy - self.target_energy) * (1.0 if direction >= 0.0 else -1.0)
        limit = self.max_arm_acceleration
        wanted = max(-limit, min(limit, pump)) - self.arm_kp * q0 - self.arm_kd * dq0
        torque = torque_for_arm_acceleration(self.plant, q1, dq0, dq1, wanted)
        if self.arm_rate_servo > 0.0:
            torque += self._rate_servo_torque(dt_s, dq0, wanted, torque)
        self.signals = [energy, wanted, torque]
        return torque

    def _rate_servo_torque(self, dt_s, dq0, wanted, feedforward):
        """Return B (w - dq0), w the integral of the wanted acceleration (module docstring)."""
        if self.rate_reference is None:
            self.rate_reference = dq0
        self.rate_reference += wanted * dt_s
        # Anti-windup: w stays within what the torque limit can make the arm follow.
        span = max(self.max_torque_nm - abs(feedforward), 0.0) / self.arm_rate_servo
        self.rate_reference = max(dq0 - span, min(dq0 + span, self.rate_reference))
        return self.arm_rate_servo * (self.rate_reference - dq0)


class SwingUpCatch(Controller):
    """Swing up, catch with a balance controller, swing up again after a fall (hysteresis)."""

    name = 'swingup_catch'
    runs_supported = False

    def __init__(self, swing, balance, catch_rad=math.radians(20.0),
                 release_rad=math.radians(45.0), catch_energy=0.1, max_torque_nm=math.inf):
        if not 0.0 < catch_rad < release_rad <= math.pi or not catch_energy > 0.0:
            raise ValueError('need 0 < catch_rad < release_rad <= pi and catch_energy > 0')
        self.swing, self.balance = swing, balance
        self.catch_rad, self.release_rad = float(catch_rad), float(release_rad)
        self.catch_energy_j = catch_energy * 2.0 * swing.plant.k[4]
        self.signal_names = ('balancing', 'catches') + tuple(swing.signal_names)
        super().__init__(swing.dt_s, max_torque_nm)

    def set_gain(self, kwarg, value):
        """Change a gain of the swing-up or, failing that, of the balance controller."""
        owner = self.swing if kwarg in self.swing.tunable else self.balance
        owner.set_gain(kwarg, value)

    def request_swing_up(self):
        """Leave the balancer now and pump from wherever the pendulum is."""
        self.balancing = False
        self.swing.reset()

    def _reset(self):
        self.swing.reset()
        self.balance.reset()
        self.balancing = False
        self.catches = 0
        self.arm_origin = 0.0

    def step(self, t_s, q0, q1, dq0, dq1):
        """Return the torque of whichever controller is in charge at ``t_s`` (saturated)."""
        error = abs(wrap_angle(q1))
        if not self.balancing and error < self.catch_rad and (
                abs(pendulum_energy(self.swing.plant, q1, dq1)) < self.catch_energy_j):
            self.balancing = True
            self.catches += 1
            self.balance.reset()  # it starts from this state, as from any initial condition
            self.arm_origin = q0
        elif self.balancing and error > self.release_rad:
            self.request_swing_up()
        inner = self.balance if self.balancing else self.swing
        recoveries = inner.recoveries
        if self.balancing:  # q1 near 0 whichever way round the pendulum came up
            torque = self.balance.step(t_s, q0 - self.arm_origin, wrap_angle(q1), dq0, dq1)
        else:
            torque = self.swing.step(t_s, q0, q1, dq0, dq1)
        if inner.recoveries != recoveries:  # the guard of Controller.step reset it
            self.recoveries += 1
            self.last_recovery = inner.last_recovery
        self.signals = [float(self.balancing), float(self.catches)] + (
            [0.0] * len(self.swing.signal_names) if self.balancing else list(self.swing.signals))
        limit = self.max_torque_nm
        return max(-limit, min(limit, torque))
