"""Start-up and runtime validation of controller parameters accept and refuse the same values."""

import math

from furuta_ros.core.controllers import (
    make_controller, make_swingup, PARAMETER_PREFIX, PARAMETER_SPECS, spec_value,
    SWINGUP_SPECS)
from furuta_ros.core.params import ParameterError
from furuta_ros.core.plant import PlantParams
import pytest

pytestmark = pytest.mark.unit

PLANT = PlantParams.load()


def _probes(spec):
    values = [spec.default, 0.0, -1.0, 1e-6, 0.5, 2.0, math.inf, -math.inf, math.nan, 1e300]
    for bound in (spec.low, spec.high):
        if math.isfinite(bound):
            values += [bound, bound - 1e-9, bound + 1e-9]
    return values


def _accepted(call):
    try:
        call()
    except (ParameterError, ValueError):
        return False
    return True


def _float_specs(specs):
    """Return the gains ``ros2 param set`` may change (the others are read-only)."""
    return [spec for spec in specs if spec.kind == 'float' and spec.runtime]


def _fixed_specs(specs):
    return [spec for spec in specs if spec.kind == 'float' and not spec.runtime]


@pytest.mark.parametrize('controller_type', sorted(set(PARAMETER_SPECS) - {'sign', 'shl'}))
def test_start_up_and_runtime_checks_agree_for_every_gain(controller_type):
    prefix = PARAMETER_PREFIX[controller_type]
    disagreements = []
    for spec in _float_specs(PARAMETER_SPECS[controller_type]):
        for value in _probes(spec):
            params = {f'{prefix}.{spec.name}': value}
            at_start = _accepted(lambda: make_controller(controller_type, params, 1e-3, PLANT))
            at_runtime = _accepted(lambda: spec_value(spec, value))
            if at_start != at_runtime:
                disagreements.append((spec.name, value, at_start, at_runtime))
    assert disagreements == []


def test_start_up_and_runtime_checks_agree_for_the_swing_up():
    balance = make_controller('lqr', {}, 1e-3, PLANT)
    disagreements = []
    for spec in _float_specs(SWINGUP_SPECS):
        for value in _probes(spec):
            params = {f'swingup.{spec.name}': value}
            at_start = _accepted(lambda: make_swingup(balance, params, PLANT))
            at_runtime = _accepted(lambda: spec_value(spec, value))
            if at_start != at_runtime:
                disagreements.append((spec.name, value, at_start, at_runtime))
    assert disagreements == []


def test_infinity_is_refused_like_nan():
    spec = next(s for s in PARAMETER_SPECS['dual_ann'] if s.name == 'f_w')
    for value in (math.inf, math.nan):
        with pytest.raises(ParameterError, match='not a finite number'):
            spec_value(spec, value)


def test_kv_zero_is_refused_at_start_and_at_runtime():
    spec = next(s for s in PARAMETER_SPECS['dual_ann'] if s.name == 'kv')
    with pytest.raises(ParameterError, match='kv'):
        make_controller('dual_ann', {'dual_ann.kv': 0.0}, 1e-3)
    with pytest.raises(ParameterError, match='kv'):
        spec_value(spec, 0.0)


@pytest.mark.parametrize('controller_type', sorted(set(PARAMETER_SPECS) - {'sign', 'shl'}))
def test_absurd_read_only_values_are_refused_in_one_line(controller_type):
    """A value no run can use is a ParameterError at start-up, never another exception."""
    prefix = PARAMETER_PREFIX[controller_type]
    for spec in _fixed_specs(PARAMETER_SPECS[controller_type]):
        for value in _probes(spec):
            try:
                make_controller(controller_type, {f'{prefix}.{spec.name}': value}, 1e-3, PLANT)
            except (ParameterError, ValueError) as error:
                assert '\n' not in str(error), (spec.name, value)
