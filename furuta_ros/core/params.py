"""
ROS 2 parameter files: the single source of plant parameters and gains.

The files in ``config/`` are ordinary ROS 2 parameter files (``node: ros__parameters: ...``) so a
node started with ``--params-file`` reads exactly what the offline simulator reads here. Nested
mappings are flattened to the dotted names rclpy uses (``plant.arm_mass_kg``). ``/**`` applies to
every node; later files override earlier ones, as two ``--params-file`` arguments of a node do.
"""

import math
import os
import sys

import yaml

PACKAGE = 'furuta_ros'
WILDCARD = '/**'


class ParameterError(ValueError):
    """A parameter is missing, of the wrong type or out of its range."""


def config_dir():
    """
    Return the directory holding the package's parameter files.

    Looked up in order: ``$FURUTA_ROS_CONFIG_DIR``; the ament share directory of an installed
    package; the source tree (editable install); ``<prefix>/share/furuta_ros/config`` of a wheel.
    """
    override = os.environ.get('FURUTA_ROS_CONFIG_DIR')
    if override:
        return override
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(os.path.join(get_package_share_directory(PACKAGE), 'config'))
    except Exception:  # noqa: B902 - not installed through ament, or ament missing
        pass
    here = os.path.dirname(os.path.abspath(__file__))
    candidates.append(os.path.normpath(os.path.join(here, '..', '..', 'config')))
    candidates.append(os.path.join(sys.prefix, 'share', PACKAGE, 'config'))
    for candidate in candidates:
        if os.path.isdir(candidate):
            return candidate
    raise FileNotFoundError('no furuta_ros config directory among: ' + ', '.join(candidates))


def config_path(name):
    """Return the path of a parameter file: an existing path, or a name in ``config_dir()``."""
    if os.path.isfile(name):
        return name
    candidate = os.path.join(config_dir(), name if name.endswith('.yaml') else name + '.yaml')
    if not os.path.isfile(candidate):
        raise FileNotFoundError(f'parameter file {name!r} not found (looked at {candidate})')
    return candidate


def _flatten(mapping, prefix=''):
    flat = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def read_yaml(path):
    """Return a YAML file's document ({} if empty), or raise ParameterError in one line."""
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream) or {}
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(error, 'problem', None) or 'unreadable'
        raise ParameterError(f'{path}: not valid YAML: {problem}{where}') from None
    except UnicodeDecodeError:
        raise ParameterError(f'{path}: not a text file') from None


def split_parameters(path, node_name):
    """
    Return (the ``/**`` parameters, the node's own) of one parameter file, read once.

    :param path: a parameter file path or a name in ``config/``.
    :param node_name: the node's name; its section is keyed ``name`` or ``/name``.
    """
    path = config_path(path)
    document = read_yaml(path)
    if not isinstance(document, dict):
        raise ParameterError(f'{path}: a parameter file is a mapping of node names')
    return (_section(document, path, WILDCARD),
            {**_section(document, path, node_name), **_section(document, path, '/' + node_name)})


def _section(document, path, node):
    section = document.get(node)
    if section is None:
        return {}
    if not isinstance(section, dict) or 'ros__parameters' not in section:
        raise ParameterError(f'{path}: {node!r} has no ros__parameters mapping')
    return _flatten(section['ros__parameters'] or {})


def load_parameters(files, node_name):
    """
    Read the parameters a node named ``node_name`` would receive from ``files``.

    :param files: parameter file paths or names in ``config/``, applied in order.
    :param node_name: the node's name (``plant_simulator``); ``/**`` entries apply to all.
    :return: dict of dotted parameter name -> value.
    """
    params = {}
    for name in files:
        shared, own = split_parameters(name, node_name)
        params.update(shared)
        params.update(own)
    return params


def section(params, prefix):
    """Return the parameters under ``prefix.`` with the prefix removed."""
    head = prefix + '.'
    return {key[len(head):]: value for key, value in params.items() if key.startswith(head)}


def require_float(values, name, low=-math.inf, high=math.inf, default=None, inclusive=True):
    """
    Return ``values[name]`` as a finite float in [low, high], or raise ParameterError.

    Infinity is refused like NaN, whatever the bounds: no parameter means "forever" or "no
    limit" by it (0 does, where a parameter has that meaning), and every node converts some of
    its values to integer nanoseconds or sizes, which an infinity breaks.
    """
    if name not in values:
        if default is None:
            raise ParameterError(f'missing parameter {name!r}')
        return float(default)
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'parameter {name!r} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f'parameter {name!r} = {value} is not a finite number')
    inside = low <= value <= high if inclusive else low < value < high
    if not inside:
        raise ParameterError(f'parameter {name!r} = {value} outside [{low}, {high}]')
    return value


def require_int(values, name, low, high, default=None):
    """Return ``values[name]`` as an int in [low, high], or raise ParameterError."""
    if name not in values:
        if default is None:
            raise ParameterError(f'missing parameter {name!r}')
        return int(default)
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(f'parameter {name!r} must be an integer, got {value!r}')
    if not low <= value <= high:
        raise ParameterError(f'parameter {name!r} = {value} outside [{low}, {high}]')
    return value


def require_choice(values, name, choices, default=None):
    """Return ``values[name]`` if it is one of ``choices``, or raise ParameterError."""
    value = values.get(name, default)
    if value is None:
        raise ParameterError(f'missing parameter {name!r}')
    if value not in choices:
        raise ParameterError(f'parameter {name!r} = {value!r} not one of {sorted(choices)}')
    return value


def require_pair(values, name, low=-math.inf, high=math.inf, default=None):
    """Return ``values[name]`` as a (arm, pendulum) tuple of floats in [low, high]."""
    if name not in values:
        if default is None:
            raise ParameterError(f'missing parameter {name!r}')
        return tuple(float(v) for v in default)
    value = values[name]
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ParameterError(f'parameter {name!r} must be [arm, pendulum], got {value!r}')
    return tuple(require_float({name: v}, name, low, high) for v in value)
