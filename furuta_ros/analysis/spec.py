"""
The specification of ``experiment paper``: the run matrix, its scenarios, the paper's numbers.

Tables 2-4 and section 4.5, for every reading of Table 1 (docs/model.md, "Readings of Table
1"). Nothing here runs anything (furuta_ros.analysis.runs does) or writes text
(furuta_ros.analysis.report does); nothing is tuned to the paper's numbers: the runs use the
parameter files in ``config/`` and the scenario choices documented below.
"""

from dataclasses import dataclass
from typing import Optional

from ..core.plant import plant_reading_file, PlantParams, READINGS
from ..core.simulate import Pulse, Scenario

FRICTION_FILE = 'friction_adams.yaml'
PAPER_CONTROLLERS = ('sicard', 'moreno', 'dual_ann')
EXTRA_CONTROLLERS = ('sign', 'shl', 'lqr')
NEURON_COUNTS = (3, 7, 11)
INITS = ('zero', 'random')
RANDOM_SEED = 1

# The paper does not say when its 0.5 N*m, 0.1 s pulse starts. 5 s: every controller that
# balances has settled by then (Table 2's settling times are below 1.3 s but Sicard's), and the
# 5-10 s window of Table 2 then measures the rejection, as the paper's Fig. 6 suggests.
DISTURBANCE = Pulse(start_s=5.0, duration_s=0.1, torque_nm=0.5, joint='pendulum_joint')
NOMINAL = Scenario(name='nominal')
DISTURBED = Scenario(name='disturbed', disturbances=(DISTURBANCE,))

# The paper's numbers (Tables 2-4), for the side-by-side comparison.
PAPER = {
    ('table2', 'sicard'): {'max_e1_5_10_deg': 3.9842, 'max_e1_2_10_deg': 10.7567,
                           'rms_e1_deg': 6.1463, 'settling_time_s': 11.019},
    ('table2', 'moreno'): {'max_e1_5_10_deg': 3.1010e-5, 'max_e1_2_10_deg': 0.0186,
                           'rms_e1_deg': 5.0352, 'settling_time_s': 1.214},
    ('table2', 'dual_ann'): {'max_e1_5_10_deg': 7.5377e-9, 'max_e1_2_10_deg': 0.0013,
                             'rms_e1_deg': 1.9126, 'settling_time_s': 0.485},
    ('table3', 'sicard'): {'rms_e1_deg': 10.3346},
    ('table3', 'moreno'): {'rms_e1_deg': 8.5528},
    ('table3', 'dual_ann'): {'rms_e1_deg': 3.8937},
    ('table4', 'friction'): {'max_e1_5_10_deg': 0.037, 'max_e1_2_10_deg': 0.2191,
                             'rms_e1_deg': 2.6178, 'settling_time_s': 0.38},
    ('table4', 'frictionless'): {'max_e1_5_10_deg': 7.5377e-9, 'max_e1_2_10_deg': 0.0013,
                                 'rms_e1_deg': 1.9126, 'settling_time_s': 0.485},
}


@dataclass(frozen=True)
class RunSpec:
    """One run of the experiment matrix."""

    table: str
    scenario: Scenario
    reading: str
    controller: str
    hidden_neurons: Optional[int] = None
    init: str = 'zero'
    friction: bool = False

    def label(self):
        """Return a one-line description for progress output."""
        extra = f' H={self.hidden_neurons} {self.init}' if self.hidden_neurons else ''
        wet = ' +friction' if self.friction else ''
        return f'{self.table} {self.scenario.name} {self.reading}{wet} {self.controller}{extra}'


def paper_matrix(readings=READINGS):
    """Return the RunSpecs of ``experiment paper`` for ``readings``."""
    specs = []
    for reading in readings:
        for controller in PAPER_CONTROLLERS + EXTRA_CONTROLLERS:
            specs.append(RunSpec('table2', NOMINAL, reading, controller))
        for controller in PAPER_CONTROLLERS + EXTRA_CONTROLLERS:
            specs.append(RunSpec('table3', DISTURBED, reading, controller))
        for scenario in (NOMINAL, DISTURBED):
            for friction in (False, True):
                specs.append(RunSpec('table4', scenario, reading, 'dual_ann', friction=friction))
        for init in INITS:
            for hidden in NEURON_COUNTS:
                specs.append(RunSpec('neurons', NOMINAL, reading, 'dual_ann', hidden, init))
    return specs


def plant_files(reading, friction=False):
    """Return the parameter files of a reading, with the ADAMS friction if asked."""
    return (plant_reading_file(reading),) + ((FRICTION_FILE,) if friction else ())


def load_plant(reading, friction=False):
    """Return the PlantParams of a reading, with the ADAMS friction if asked."""
    return PlantParams.load(*plant_files(reading, friction))


GRAPH_SCENARIOS = (('table2', 'nominal'), ('table3', 'disturbed'))


def select(rows, **match):
    """Return the rows whose fields equal ``match``."""
    return [row for row in rows if all(row.get(k) == v for k, v in match.items())]


def result_for(kept, **match):
    """Return the kept SimResult whose RunSpec fields equal ``match`` (None if absent)."""
    for spec, result in kept.items():
        fields = {'table': spec.table, 'scenario': spec.scenario.name,
                  'controller': spec.controller, 'hidden_neurons': spec.hidden_neurons,
                  'init': spec.init, 'friction': spec.friction}
        if all(fields.get(k) == v for k, v in match.items()):
            return result
    return None
