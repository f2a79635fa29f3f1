"""Each metric against a signal whose answer is known analytically."""

import math

from furuta_ros.core.metrics import (
    arm_drift_rate, empty_metrics, integral_square, max_abs_in_window, METRIC_FIELDS,
    paper_metrics, peak_abs, rms, settling_time, total_variation)
import numpy as np
import pytest

pytestmark = pytest.mark.unit

DT = 1e-3
T = np.arange(10001) * DT  # 0 .. 10 s


def test_max_in_open_window_of_a_decaying_exponential():
    tau, amp = 0.8, 0.5
    y = -amp * np.exp(-T / tau)
    # Monotone decay: the maximum of |y| over (5, 10) is at the first sample after 5 s.
    assert max_abs_in_window(T, y, 5.0, 10.0) == pytest.approx(amp * math.exp(-5.001 / tau))
    assert max_abs_in_window(T, y, 2.0, 10.0) == pytest.approx(amp * math.exp(-2.001 / tau))
    assert max_abs_in_window(T, y, 11.0, 12.0) is None


def test_rms_of_a_sine_and_of_a_constant():
    assert rms(3.0 * np.sin(2 * math.pi * T[:-1])) == pytest.approx(3.0 / math.sqrt(2), rel=1e-9)
    assert rms(np.full(7, -2.0)) == pytest.approx(2.0)


def test_settling_time_of_an_exponential_is_tau_ln_50():
    tau = 0.4
    y = math.radians(30.0) * np.exp(-T / tau)
    # |y| <= 2 % of y0 from t = tau ln(50) on; the first sample inside the band after it.
    expected = math.ceil(tau * math.log(50.0) / DT) * DT
    assert settling_time(T, y) == pytest.approx(expected, abs=1.5 * DT)


def test_settling_time_counts_a_late_excursion_and_unsettled_signals():
    y = np.exp(-T / 0.1)
    y[6000] = 0.5  # leaves the band at 6.0 s and comes back at once
    assert settling_time(T, y) == pytest.approx(6.001)
    assert settling_time(T, np.cos(T)) is None  # never stays in the band
    assert settling_time(T, np.zeros_like(T)) is None  # no initial deviation: undefined
    assert settling_time(T, np.r_[1.0, np.full(T.size - 1, 0.01)]) == pytest.approx(DT)


def test_total_variation_of_a_sine_is_four_amplitudes_per_period():
    amp = 1.5
    u = amp * np.sin(2 * math.pi * 0.5 * T)  # 5 periods in 10 s
    assert total_variation(u) == pytest.approx(5 * 4 * amp, rel=1e-6)
    assert total_variation(np.r_[0.0, 1.0, -1.0, 0.0]) == pytest.approx(4.0)


def test_integral_of_u_squared_is_exact_for_a_held_signal():
    u = 2.0 * np.sin(2 * math.pi * T)
    assert integral_square(T, u) == pytest.approx(4.0 * 10.0 / 2.0, rel=1e-9)
    # Zero-order hold: a held step of 3 N*m for 2 s is 18, whatever the last sample says.
    t = np.array([0.0, 1.0, 2.0])
    assert integral_square(t, np.array([3.0, 3.0, 99.0])) == pytest.approx(18.0)


def test_peak_and_drift():
    assert peak_abs(np.array([0.1, -4.0, 3.0])) == 4.0
    assert arm_drift_rate(T, 0.2 + 0.05 * T) == pytest.approx(0.05)


def test_paper_metrics_of_a_synthetic_run_in_degrees():
    q1 = math.radians(30.0) * np.exp(-T / 0.5)
    q0 = np.full_like(T, math.radians(12.0))
    u = np.sin(T)
    m = paper_metrics(T, q0, q1, u)
    assert m['rms_e1_deg'] == pytest.approx(math.degrees(rms(q1)))
    assert m['max_e1_5_10_deg'] == pytest.approx(30.0 * math.exp(-5.001 / 0.5))
    assert m['final_q0_deg'] == pytest.approx(12.0)
    assert m['arm_drift_deg_s'] == pytest.approx(0.0)
    assert set(METRIC_FIELDS) <= set(m)
    assert all(v is None for v in empty_metrics().values())
