"""
The output-error fit's batched RK4: many windows' runs at once, both joints stacked.

core.refine simulates thousands of runs (windows times the Jacobian's variants) over hundreds
of steps, and a step's cost is numpy's per-call overhead more than its arithmetic: at a
thousand runs an array operation costs about as much to dispatch as to compute. So the joints
share arrays here: the rates are one (2, runs) array, and the friction law of both joints is
one pass over it with its constants (divisions, differences) taken once per batch, not at
every RK4 stage. The law is core.plant's (``_coulomb_runs``: each step's cubic, constant
outside its region) and the equations of motion are eq. (1) as core.plant.accelerations_sc;
test/test_identify.py checks both against core.plant to rounding.

Two steps:

- :meth:`Kernel.plant_step`: the torques held, friction explicit at each stage, as
  core.plant.rk4_step;
- :meth:`Kernel.motor_step`: the arm driven by held volts through the motor (core.refine's
  MotorModel), friction linearly implicit at each stage (a robot's sharp Coulomb law).
"""

from typing import Sequence

import numpy as np


def rotated(s: np.ndarray, co: np.ndarray, delta: np.ndarray):
    """
    Return sin and cos of ``q + delta`` from those of ``q``, for small ``delta``.

    An RK4 stage's angle is the step's start plus h times a rate: within a step |delta| is
    a few hundredths of a radian, and Taylor's series of sin delta and cos delta to the 9th
    and 10th power is exact to rounding to |delta| = 0.1 (the first term left out is below
    3e-15 there, 3e-10 at 1 rad). A numpy sin or cos costs as much as eight multiplications,
    and this takes three of the step's four pairs, and the next step's.
    """
    d2 = delta * delta
    sin_d = delta * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (
        -1.0 / 5040.0 + d2 * (1.0 / 362880.0)))))
    cos_d = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (
        1.0 / 40320.0 - d2 * (1.0 / 3628800.0)))))
    return s * cos_d + co * sin_d, co * cos_d - s * sin_d


class Kernel:
    """
    Per-run plants of the fit's coordinates, stepped on stacked joint arrays.

    :param theta: (11 or 13, runs) core.refine PARAMETERS (MOTOR_PARAMETERS with a motor):
        a, b, c, d, e, then viscous and dynamic Coulomb of the arm and of the pendulum, the
        static levels of the arm and the pendulum (and the motor's gain and damping).
    :param stiction_velocity_radps: each joint's stiction speed v_s > 0.
    """

    def __init__(self, theta: np.ndarray, stiction_velocity_radps: Sequence[float]):
        self.a, self.b, self.c, self.d, self.e = theta[:5]
        self.twice_b = 2.0 * self.b
        self.viscous = np.stack((theta[5], theta[7]))
        dynamic = np.stack((theta[6], theta[8]))
        static = np.stack((theta[9], theta[10]))
        v_s = np.asarray(stiction_velocity_radps, dtype=float).reshape(2, 1)
        self.level = np.maximum(static, dynamic)
        # core.plant's two steps, in w = (v / 2 v_s) within +-1/2 and outer = (|v| - v_s) /
        # (v_s / 2) within [0, 1]: the stiction step static (2 P(w + 1/2) - 1) is
        # static w (3 - 4 w^2), its slope (6 static / v_s) (1/4 - w^2), with P(x) = x^2 (3 - 2x)
        # the cubic of each step; the outer step is (dynamic - static) sign(v) P(outer).
        self.half_per_v_s = 0.5 / v_s
        self.outer_gain = 2.0 / v_s
        self.three_static, self.four_static = 3.0 * static, 4.0 * static
        self.rise = dynamic - static
        self.inner_slope_at_0 = 1.5 * static / v_s
        self.inner_slope_gain = 6.0 * static / v_s
        self.outer_slope = 12.0 * (dynamic - static) / v_s

    def coulomb(self, v: np.ndarray, slopes: bool = False):
        """
        Return the Coulomb torque opposed to (2, runs) rates ``v`` (plant._coulomb_runs).

        ``slopes``: return (it, d it / d v).
        """
        w = np.minimum(np.maximum(v * self.half_per_v_s, -0.5), 0.5)
        w2 = w * w
        outer = np.minimum(np.maximum(np.abs(v) * self.outer_gain - 2.0, 0.0), 1.0)
        term = (w * (self.three_static - self.four_static * w2)
                + np.sign(v) * self.rise * (outer * outer * (3.0 - 2.0 * outer)))
        if not slopes:
            return term
        return term, (self.inner_slope_at_0 - self.inner_slope_gain * w2
                      + self.outer_slope * (outer * (1.0 - outer)))

    def _inverse_mass(self, s, co):
        """Return M(q)^-1 as (M^-1_00, M^-1_01, M^-1_11), given sin q1 and cos q1."""
        m11, m12 = self.a + self.b * (s * s), self.c * co
        per_det = 1.0 / (m11 * self.d - m12 * m12)
        return self.d * per_det, -m12 * per_det, m11 * per_det

    def _accelerations(self, s, co, inverse, v, tau0, tau1):
        """Return M^-1 (U - C dq - G_m) as (2, runs), given the torques with friction."""
        v0, v1 = v
        s_co = s * co
        h0 = tau0 - self.twice_b * s_co * v0 * v1 + self.c * s * v1 * v1
        h1 = tau1 + self.b * s_co * v0 * v0 + self.e * s
        return _applied(inverse, h0, h1)

    def plant_slope(self, s, co, v, tau0, tau1):
        """Return the accelerations (2, runs) under held torques, friction explicit."""
        inverse = self._inverse_mass(s, co)
        friction = -self.viscous * v - self.coulomb(v)
        return self._accelerations(s, co, inverse, v, tau0 + friction[0], tau1 + friction[1])

    def plant_step(self, q, v, tau0, tau1, h_s, trig=None):
        """
        Advance angles ``q`` and rates ``v`` (each (2, runs)) by ``h_s``: RK4, held torques.

        ``trig``: (sin q1, cos q1) if known (the last step's), else computed. Returns the new
        (q, v, trig).
        """
        half = 0.5 * h_s
        s, co = (np.sin(q[1]), np.cos(q[1])) if trig is None else trig
        a = self.plant_slope(s, co, v, tau0, tau1)
        vb = v + half * a
        b = self.plant_slope(*rotated(s, co, half * v[1]), vb, tau0, tau1)
        vc = v + half * b
        c = self.plant_slope(*rotated(s, co, half * vb[1]), vc, tau0, tau1)
        vd = v + h_s * c
        d = self.plant_slope(*rotated(s, co, h_s * vc[1]), vd, tau0, tau1)
        sixth = h_s / 6.0
        moved = sixth * (v + 2.0 * (vb + vc) + vd)
        return q + moved, v + sixth * (a + 2.0 * (b + c) + d), rotated(s, co, moved[1])

    def implicit_slope(self, s, co, v, tau0, tau1, h_s):
        """
        Return the accelerations with each joint's friction taken linearly implicit over h_s.

        A robot's Coulomb law is sharp: upstream's rises over 0.01 rad/s, a slope of 1.5
        static / v_s, which on the robot's arm is a rate of about 19 per ms against explicit
        RK4's bound h * rate < 2.78. Evaluated at the rate a step of h_s would reach
        (Rosenbrock's linearised implicit Euler), friction has slope f' / (1 - h f' / m): it
        holds a joint at rest against less than its level, as the robot's does, and the step
        stays stable at any v_s. ``m`` is the joint's inertia with the other joint reacting
        (the inverse mass matrix's diagonal); the corrected Coulomb part stays within its
        level. Only the damping part of the slope counts: a rise (static above dynamic) does
        not stiffen the step.
        """
        inverse = self._inverse_mass(s, co)
        coulomb, rise = self.coulomb(v, slopes=True)
        friction = -self.viscous * v - coulomb
        explicit = self._accelerations(s, co, inverse, v, tau0 + friction[0],
                                       tau1 + friction[1])
        slope = np.minimum(-self.viscous - rise, 0.0)
        diagonal = np.empty_like(v)
        diagonal[0], diagonal[1] = inverse[0], inverse[2]
        change = slope * h_s * explicit / (1.0 - h_s * slope * diagonal)
        # The Coulomb part with the change, within its level, less what was applied.
        correction = np.minimum(np.maximum(change - coulomb, -self.level), self.level) + coulomb
        return explicit + _applied(inverse, correction[0], correction[1])

    def motor_step(self, q, v, m, volts, tau1, h_s, gain, damping, time_constant_s,
                   trig=None):
        """
        Advance (q, v, m) by ``h_s`` under held volts through the motor: one RK4 step.

        ``q``, ``v``: (2, runs); ``m``: the winding's torque (runs,) when ``time_constant_s``
        (one, or one per run) > 0, else ignored. Zero volts coast: no torque, no back-EMF.
        ``trig`` as for plant_step. Returns the new (q, v, m, trig).
        """
        driven = volts != 0.0
        drive = gain * volts  # zero where the volts are
        damping = damping * driven
        winding = bool(np.all(np.asarray(time_constant_s) > 0.0))
        m = m * driven if winding else 0.0

        def slope(s, co, rates, torque):
            if winding:
                rate_of_m = (drive - damping * rates[0] - torque) / time_constant_s
            else:
                torque, rate_of_m = drive - damping * rates[0], 0.0
            return self.implicit_slope(s, co, rates, torque, tau1, h_s), rate_of_m

        half = 0.5 * h_s
        s, co = (np.sin(q[1]), np.cos(q[1])) if trig is None else trig
        a, am = slope(s, co, v, m)
        vb, mb = v + half * a, m + half * am
        b, bm = slope(*rotated(s, co, half * v[1]), vb, mb)
        vc, mc = v + half * b, m + half * bm
        c, cm = slope(*rotated(s, co, half * vb[1]), vc, mc)
        vd, md = v + h_s * c, m + h_s * cm
        d, dm = slope(*rotated(s, co, h_s * vc[1]), vd, md)
        sixth = h_s / 6.0
        m_new = m + sixth * (am + 2.0 * (bm + cm) + dm) if winding else m
        moved = sixth * (v + 2.0 * (vb + vc) + vd)
        return (q + moved, v + sixth * (a + 2.0 * (b + c) + d), m_new,
                rotated(s, co, moved[1]))


def _applied(inverse, u0, u1):
    """Return M^-1 (u0, u1) as (2, runs), M^-1 as Kernel._inverse_mass gives it."""
    i00, i01, i11 = inverse
    out = np.empty((2,) + np.shape(u0))
    np.add(i00 * u0, i01 * u1, out=out[0])
    np.add(i01 * u0, i11 * u1, out=out[1])
    return out
