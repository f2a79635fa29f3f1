"""The offline closed-loop simulator: timing, zero-order hold, disturbances, falls."""

import math

from furuta_ros.core.controllers.base import Controller
from furuta_ros.core.plant import rk4_step
from furuta_ros.core.simulate import Pulse, Scenario, simulate
import numpy as np
import pytest

pytestmark = pytest.mark.unit


class Recorder(Controller):
    """A controller that logs what it is given and returns a fixed torque schedule."""

    name = 'recorder'
    signal_names = ('k',)

    def _reset(self):
        self.seen = []

    def _compute(self, dt_s, q0, q1, dq0, dq1):
        self.seen.append((q0, q1, dq0, dq1))
        self.signals = [float(len(self.seen))]
        return 0.01 * len(self.seen)


def test_timing_and_zero_order_hold(plant):
    scenario = Scenario(duration_s=0.05, initial_state=(0.0, 0.1, 0.0, 0.0), substeps=2)
    controller = Recorder(scenario.dt_s)
    result = simulate(plant, controller, scenario)
    assert result.t.shape == (51,) and result.t[-1] == pytest.approx(0.05)
    assert result.u[3] == pytest.approx(0.04)
    # The controller saw exactly the recorded states; each step held u_k for one period.
    assert np.array_equal(np.array(controller.seen), result.state)
    x = scenario.initial_state
    for k in range(50):
        x = rk4_step(plant, x, result.u[k], 0.0, scenario.dt_s, 2)
    assert result.state[-1] == pytest.approx(x, abs=0.0)
    assert result.signals['k'][-1] == 51.0


def test_pulse_is_applied_for_its_duration_on_its_joint(plant):
    pulse = Pulse(start_s=0.02, duration_s=0.01, torque_nm=0.5)
    scenario = Scenario(duration_s=0.05, disturbances=(pulse,))
    result = simulate(plant, Recorder(scenario.dt_s), scenario)
    on = result.disturbance[:, 1] != 0.0
    assert np.count_nonzero(on) == 10
    assert result.t[on][0] == pytest.approx(0.02) and np.all(result.disturbance[:, 0] == 0.0)
    assert Pulse(0.0, 1.0, 2.0, 'arm_joint').torques(0.5) == (2.0, 0.0)
    with pytest.raises(ValueError):
        Pulse(0.0, 1.0, 2.0, 'elbow')


def test_a_fall_stops_the_run_and_is_reported(plant):
    class Push(Recorder):

        def _compute(self, *args):
            super()._compute(*args)
            return -3.0
    scenario = Scenario(duration_s=5.0)
    result = simulate(plant, Push(scenario.dt_s), scenario)
    assert result.fell
    assert abs(result.q1[-1]) > math.pi / 2 and np.all(np.abs(result.q1[:-1]) <= math.pi / 2)
    assert result.fall_time_s == pytest.approx(result.t[-1])


def test_a_scenario_names_its_parameter_files(plant):
    assert Scenario().plant() == plant
    wet = Scenario(plant_files=('plant_point_mass.yaml', 'friction_adams.yaml')).plant()
    assert wet.reading == 'point_mass' and wet.friction is not None
