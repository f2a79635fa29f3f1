"""
Controllers, and their construction from ROS 2 parameters.

``PARAMETER_SPECS`` is the one table of every controller parameter: name (under the controller
type's prefix, e.g. ``dual_ann.lambda``), type, range, default and meaning. The controller node
declares its parameters from it and the offline simulator validates parameter files with it.
"""

from dataclasses import dataclass
import math

from .base import Controller
from .baselines import Moreno, Sicard
from .dual_ann import DualANN
from .lqr import LQR
from ..params import load_parameters, ParameterError, require_choice, require_float
from ..params import require_int, section

CONTROLLER_TYPES = ('dual_ann', 'sign', 'shl', 'moreno', 'sicard', 'lqr')
# The upper bound of every gain whose law sets none: 1e4 times the largest default (f_w = 100
# is 1e2), and a product of it with a plausible rate (pi * 20 kHz, core.plausibility) stays
# below 1e11, far from overflow. Every parameter has a finite range (docs/robustness.md).
GAIN_MAX = 1e6
# The largest torque limit: 200 times the default 50 N m, above any motor of this size.
TORQUE_LIMIT_MAX_NM = 1e4
# The arm set-point's range: the plausible arm angle (core.plausibility.StateBounds).
ARM_ANGLE_MAX_RAD = 1e6
DEFAULT_CONTROLLER_FILE = 'controller.yaml'
NODE_NAME = 'controller'


@dataclass(frozen=True)
class Spec:
    """One controller parameter: ROS name, constructor keyword, kind, range, default, meaning."""

    name: str
    kwarg: str
    kind: str  # 'float', 'int', 'choice' or 'floats'
    low: float
    high: float
    default: object
    description: str
    choices: tuple = ()
    runtime: bool = False  # safe to change while running (a gain, not a size)
    open_low: bool = False  # low itself is refused (the law divides by it, or needs it > 0)
    open_high: bool = False


def _f(name, default, description, low=0.0, high=GAIN_MAX, kwarg=None, runtime=True,
       open_low=False, open_high=False):
    return Spec(name, kwarg or name, 'float', low, high, default, description, runtime=runtime,
                open_low=open_low, open_high=open_high)


def _positive(name, default, description, **kwargs):
    return _f(name, default, description, open_low=True, **kwargs)


_TORQUE_SCALE = _f('torque_scale', 1.0,
                   'multiplies every torque the law computes (not in the paper; 1 = as '
                   'designed; docs/model.md, QUBE-Servo 2)', 1e-6, 1e6, runtime=False)

_INIT = (
    Spec('init', 'init', 'choice', 0, 0, 'zero', 'initial weights: zero (as printed) or random',
         ('zero', 'random')),
    Spec('init_seed', 'init_seed', 'int', 0, 2 ** 31 - 1, 0, 'seed of the random weights'),
    _f('init_scale', 0.1, 'random weights are uniform in [-scale, scale]', high=10.0,
       runtime=False),
)

_DUAL_ANN = (
    Spec('hidden_neurons', 'hidden_neurons', 'int', 1, 1000, 7, 'H, SHL hidden neurons (4.2)'),
    _positive('lambda', 10.0, 'lambda of r (10), 1/s', kwarg='lam'),
    _positive('kv', 1.0, 'Kv of (18), N*m*s/rad'),
    _f('f_w', 100.0, 'Fw of (25)'),
    _f('f_v', 50.0, 'Fv of (25)'),
    _f('k', 1.0, 'e-modification gain k of (25)'),
    _f('f_b', 5.0, 'F_B of (32)'),
    _f('f_alpha', 2.0, 'F_alpha of (32)'),
    _f('k_alpha', 1.0, 'k_alpha of (32)'),
    _positive('delta', 2.0, 'delta of r_e (32), 1/s'),
    _positive('p', 0.02, 'p of alpha_bar (33), rad (not in the paper)'),
    _positive('eps', 0.01, 'epsilon of alpha_bar (33), rad (not in the paper)'),
    # At most 1 s: the delay line holds one sample per control period.
    _f('e1_delay_s', 0.01, 'delay of e1_delay in (45), s (not in the paper)', high=1.0,
       runtime=False),
    # At most 1 s too: a low-pass slower than that no longer estimates an acceleration.
    _f('accel_filter_tau_s', 0.005, 'low-pass time constant of the arm-acceleration estimate',
       high=1.0, runtime=False),
    _f('sign_gain', 1.0, 'gain of sign(r) in U2 (48), N*m'),
    Spec('sign_convention', 'sign_convention', 'choice', 0, 0, 'corrected',
         'output sign of (34): corrected (ERRATA 4) or printed', ('corrected', 'printed')),
    _f('arm_lambda', 0.0, 'lambda0: arm error in r (not in the paper; 0 = its form); stable '
                          'zero dynamics need 0 < lambda0 < lambda', kwarg='arm_lambda'),
    _f('arm_setpoint', 0.0, 'q0_d, the arm set-point with arm_lambda > 0, rad',
       -ARM_ANGLE_MAX_RAD, ARM_ANGLE_MAX_RAD),
    _f('arm_rate_weight', 1.0, 'rho: weight of de0 in r (not in the paper; 1 = its form); '
                               'stable zero dynamics need rho < c / d', 1e-9),
    _TORQUE_SCALE,
) + _INIT

_MORENO = (
    Spec('hidden_neurons', 'hidden_neurons', 'int', 1, 1000, 10, 'L, hidden neurons'),
    _positive('kp', 1.05, 'kp of (41)'),
    _f('delta', 0.035, 'delta of sign(y) in (41), N*m'),
    _positive('delta1', 3.0, 'Delta_1 of (42) (arm), 1/s'),
    _positive('delta2', 8.0, 'Delta_2 of (42) (pendulum), 1/s'),
    _f('alpha', 1.0, 'alpha, e-modification gain'),
    _f('n_gain', 1.05, 'N, output-layer adaptation gain'),
    _f('r_gain', 8.53, 'R, input-layer adaptation gain'),
    _f('arm_rate_weight', 1.0, 'rho: weight of the arm terms in y (not in the paper; 1 = its '
                               'form)', 1e-9),
    _TORQUE_SCALE,
) + _INIT

_SICARD = (
    Spec('hidden_neurons', 'hidden_neurons', 'int', 1, 1000, 6, 'hidden neurons'),
    _f('lambda', 0.5, 'lambda of s (44)', 0.0, 1.0, kwarg='lam', open_low=True, open_high=True),
    _positive('psi1', 20.0, 'psi_1 of (44) (arm), 1/s'),
    _positive('psi2', 30.0, 'psi_2 of (44) (pendulum), 1/s'),
    _positive('kd', 1.757, 'kD of (43)'),
    _f('learning_rate', 1.0, 'back-propagation learning rate (not in the paper)',
       runtime=False),
    _TORQUE_SCALE,
) + _INIT

_LQR = (
    Spec('q_diag', 'q_diag', 'floats', 0.0, GAIN_MAX, (4.0, 400.0, 1.0, 0.25),
         'diagonal of Q for [q0, q1, dq0, dq1]', runtime=False),
    _positive('r_weight', 0.25, 'R, weight of u^2', runtime=False),
)

# The swing-up supervisor's parameters (``mode: swingup``), under the prefix ``swingup``.
SWINGUP_SPECS = (
    _positive('k_energy', 50.0, 'energy gain k_E of the swing-up law, rad/s^2 per J'),
    _positive('max_arm_acceleration', 50.0, 'bound of the arm acceleration it asks for, rad/s^2'),
    _f('energy_margin', 0.05, 'energy target above upright, fraction of the swing', 0.0, 1.0,
       runtime=False, open_high=True),
    _f('arm_kp', 0.0, 'arm centring while swinging, rad/s^2 per rad'),
    _f('arm_kd', 0.0, 'arm damping while swinging, rad/s^2 per rad/s'),
    _f('arm_rate_servo', 0.0, 'behind a voltage-driven motor: its back-EMF damping Kc Ke r^2 / R, '
       'N m s/rad (0: a torque source)'),
    _positive('catch_deg', 20.0, 'catch region: |q1| below this (deg) ...', high=180.0,
              runtime=False),
    _positive('catch_energy', 0.1, '... with |E| below this fraction of the swing', runtime=False),
    _positive('release_deg', 45.0, 'swing up again beyond this |q1| (deg)', high=180.0,
              runtime=False),
)

# The excitation's parameters (``mode: excitation`` and ``mode: dither``), under the prefix
# ``excitation`` (furuta_ros.core.excitation; docs/identification.md).
EXCITATION_SPECS = (
    Spec('signal', 'signal', 'choice', 0, 0, 'multisine', 'test signal: multisine, chirp, prbs '
         'or none (0 N m: a free oscillation)', ('multisine', 'chirp', 'prbs', 'none')),
    _f('amplitude_nm', 0.1, 'peak of the signal, N m (the torque stays within it, plus the '
       'arm centring)', high=TORQUE_LIMIT_MAX_NM, runtime=False),
    _positive('f_min_hz', 0.2, 'lowest frequency of the signal, Hz', high=1e3, runtime=False),
    _positive('f_max_hz', 5.0, 'highest frequency, Hz (a PRBS holds each bit 1 / f_max_hz)',
              high=1e3, runtime=False),
    _positive('period_s', 20.0, "the multisine's period (its harmonics are of 1 / period_s), "
              "the chirp's sweep, s", high=3600.0, runtime=False),
    Spec('components', 'components', 'int', 1, 200, 12, 'sines of the multisine'),
    Spec('seed', 'seed', 'int', 0, 2 ** 31 - 1, 0, "shifts the PRBS and the multisine's phases"),
    _positive('arm_limit_rad', math.pi, 'beyond this |arm angle| the signal pauses, rad',
              high=ARM_ANGLE_MAX_RAD, runtime=False),
    _positive('swing_limit_rad', 2.0, 'beyond this swing from hanging the signal pauses, rad',
              high=math.pi, runtime=False),
    _f('arm_kp_nm_per_rad', 0.0, 'arm centring while exciting, N m per rad (0: none)',
       runtime=False),
    _f('arm_kd_nms_per_rad', 0.0, 'arm damping while exciting, N m s per rad (0: none)',
       runtime=False),
    _f('ramp_s', 1.0, 'the amplitude rises linearly over this time, s', high=60.0,
       runtime=False),
    _f('rest_s', 0.0, 'after each drive_s of excitation, this long of zero torque (the motor '
       "coasts: the arm's own friction shows apart from the back-EMF), s (0: none)",
       high=3600.0, runtime=False),
    _positive('drive_s', 3.0, 'the excitation between rests, s', high=3600.0, runtime=False),
    _f('steps_nm', 0.0, 'peak of a PRBS added to the signal, N m (0: none): its steps of '
       "the volts fix the motor's scale (docs/identification.md)", high=TORQUE_LIMIT_MAX_NM,
       runtime=False),
    _f('steps_bit_s', 0.02, "how long each of the added PRBS's bits holds, s", low=1e-3,
       high=60.0, runtime=False),
)

PARAMETER_SPECS = {
    'dual_ann': _DUAL_ANN, 'sign': _DUAL_ANN, 'shl': _DUAL_ANN,
    'moreno': _MORENO, 'sicard': _SICARD, 'lqr': _LQR,
}
# sign and shl are dual_ann with another corrective term: they share its parameters.
PARAMETER_PREFIX = {'dual_ann': 'dual_ann', 'sign': 'dual_ann', 'shl': 'dual_ann',
                    'moreno': 'moreno', 'sicard': 'sicard', 'lqr': 'lqr'}
_CORRECTIVE = {'dual_ann': 'tanh', 'sign': 'sign', 'shl': 'none'}


def spec_value(spec, value):
    """
    Return ``value`` checked against ``spec``, or raise ParameterError.

    The one check of a controller parameter: at start-up (``controller_kwargs``) and for
    ``ros2 param set`` (the controller node) alike, so both accept and refuse the same values.
    """
    if spec.kind == 'float':
        number = require_float({spec.name: value}, spec.name, spec.low, spec.high)
        if (spec.open_low and number == spec.low) or (spec.open_high and number == spec.high):
            raise ParameterError(f'parameter {spec.name!r} = {number} outside '
                                 f'{"(" if spec.open_low else "["}{spec.low}, {spec.high}'
                                 f'{")" if spec.open_high or spec.high == math.inf else "]"}')
        return number
    return _value(spec, {spec.name: value})


def _value(spec, values):
    if spec.kind == 'float':
        return spec_value(spec, values.get(spec.name, spec.default))
    if spec.kind == 'int':
        return require_int(values, spec.name, spec.low, spec.high, spec.default)
    if spec.kind == 'choice':
        return require_choice(values, spec.name, spec.choices, spec.default)
    raw = values.get(spec.name, spec.default)
    if not isinstance(raw, (list, tuple)):
        raise ParameterError(f'parameter {spec.name!r} must be a list of numbers')
    return tuple(require_float({spec.name: v}, spec.name, spec.low, spec.high) for v in raw)


def controller_kwargs(controller_type, params):
    """Return validated constructor keywords for ``controller_type`` from flat parameters."""
    require_choice({'controller_type': controller_type}, 'controller_type', CONTROLLER_TYPES)
    values = section(params, PARAMETER_PREFIX[controller_type])
    known = {spec.name for spec in PARAMETER_SPECS[controller_type]}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ParameterError(f'unknown {controller_type} parameters: {unknown}')
    kwargs = {spec.kwarg: _value(spec, values) for spec in PARAMETER_SPECS[controller_type]}
    if controller_type in _CORRECTIVE:
        kwargs['corrective'] = _CORRECTIVE[controller_type]
    return kwargs


def make_controller(controller_type, params, dt_s, plant=None, **overrides):
    """
    Build a controller from flat ROS parameters (the ``controller`` node's), with overrides.

    :param controller_type: one of CONTROLLER_TYPES.
    :param params: dict of dotted parameter names (``dual_ann.lambda``...), may be empty.
    :param dt_s: the control period.
    :param plant: PlantParams, required by ``lqr`` only.
    :param overrides: constructor keywords that win over the parameters.
    """
    kwargs = controller_kwargs(controller_type, params)
    kwargs.update(overrides)
    max_torque = require_float(params, 'max_torque_nm', 0.0, TORQUE_LIMIT_MAX_NM,
                               default=TORQUE_LIMIT_MAX_NM, inclusive=False)
    kwargs.setdefault('max_torque_nm', max_torque)
    if controller_type in _CORRECTIVE:
        controller = DualANN(dt_s, **kwargs)
        controller.name = controller_type
        return controller
    if controller_type == 'moreno':
        return Moreno(dt_s, **kwargs)
    if controller_type == 'sicard':
        return Sicard(dt_s, **kwargs)
    if plant is None:
        raise ParameterError('lqr is model-based: it needs the plant parameters')
    return LQR(dt_s, plant, **kwargs)


def make_swingup(balance, params, plant):
    """
    Wrap the balance controller ``balance`` in swing-up and catch (``swingup.*`` parameters).

    The swing-up is model-based (energy, inverse dynamics): it needs the plant parameters.
    """
    from .swingup import EnergySwingUp, SwingUpCatch
    values = section(params, 'swingup')
    unknown = sorted(set(values) - {spec.name for spec in SWINGUP_SPECS})
    if unknown:
        raise ParameterError(f'unknown swingup parameters: {unknown}')
    v = {spec.name: _value(spec, values) for spec in SWINGUP_SPECS}
    swing = EnergySwingUp(balance.dt_s, plant, v['k_energy'], v['max_arm_acceleration'],
                          v['energy_margin'], v['arm_kp'], v['arm_kd'],
                          max_torque_nm=balance.max_torque_nm,
                          arm_rate_servo=v['arm_rate_servo'])
    try:
        return SwingUpCatch(swing, balance, math.radians(v['catch_deg']),
                            math.radians(v['release_deg']), v['catch_energy'],
                            max_torque_nm=balance.max_torque_nm)
    except ValueError as error:
        raise ParameterError(f'swingup: {error}') from error


def _excitation_values(params):
    values = section(params, 'excitation')
    unknown = sorted(set(values) - {spec.name for spec in EXCITATION_SPECS})
    if unknown:
        raise ParameterError(f'unknown excitation parameters: {unknown}')
    return {spec.name: _value(spec, values) for spec in EXCITATION_SPECS}


def _signal(v):
    from ..excitation import Signal
    try:
        return Signal(v['signal'], v['f_min_hz'], v['f_max_hz'], v['period_s'], v['components'],
                      v['seed'])
    except ValueError as error:
        raise ParameterError(f'excitation: {error}') from error


def make_excitation(params, dt_s, max_torque_nm):
    """Return the excitation law of ``excitation.*`` (``mode: excitation``)."""
    from ..excitation import ExcitationLaw
    v = _excitation_values(params)
    return ExcitationLaw(dt_s, _signal(v), v['amplitude_nm'], v['arm_limit_rad'],
                         v['swing_limit_rad'], v['arm_kp_nm_per_rad'], v['arm_kd_nms_per_rad'],
                         v['ramp_s'], max_torque_nm=max_torque_nm, rest_s=v['rest_s'],
                         drive_s=v['drive_s'], steps=_steps(v), steps_nm=v['steps_nm'])


def _steps(v):
    """Return the added PRBS of ``excitation.steps_*`` (its own seed: not the signal's bits)."""
    from ..excitation import Signal
    return Signal('prbs', 0.5 / v['steps_bit_s'], 1.0 / v['steps_bit_s'],
                  seed=v['seed'] + 1) if v['steps_nm'] else None


def make_dithered(balance, params):
    """Return ``balance`` with the signal of ``excitation.*`` added (``mode: dither``)."""
    from ..excitation import Dithered
    v = _excitation_values(params)
    return Dithered(balance, _signal(v), v['amplitude_nm'])


def load_controller(controller_type, dt_s, plant=None, files=(DEFAULT_CONTROLLER_FILE,),
                    **overrides):
    """Build a controller from parameter files (names in ``config/`` or paths)."""
    return make_controller(controller_type, load_parameters(files, NODE_NAME), dt_s, plant,
                           **overrides)


__all__ = ['CONTROLLER_TYPES', 'Controller', 'DualANN', 'EXCITATION_SPECS', 'LQR', 'Moreno',
           'PARAMETER_SPECS', 'Sicard', 'SWINGUP_SPECS', 'controller_kwargs', 'load_controller',
           'make_controller', 'make_dithered', 'make_excitation', 'make_swingup']
