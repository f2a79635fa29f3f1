"""
Message definitions as rosbag2_storage_mcap stores them in a ``ros2msg`` schema.

The text is the root type's .msg file verbatim, then each dependency once, in the order of
rosbag2's ``MessageDefinitionCache::get_full_text``: a depth-first walk over each definition's
dependencies, taken in sorted order, each one introduced by a line of 80 ``=`` and
``MSG: <package>/<Type>`` as the field names it (``std_msgs/Header``).
"""

import os
import re
import sys

DELIMITER = '=' * 80 + '\n'
PRIMITIVES = frozenset(('bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                        'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'))
# rosbag2's regexes, ported as they are.
TYPENAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')


class DefinitionNotFound(LookupError):
    """No .msg file for a type on this machine's share directories."""


def share_directories():
    """Return the directories that may hold ``<package>/msg/<Type>.msg``."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)  # PyPI ROS wheels install share/ here without setting the path
    return [os.path.join(prefix, 'share') for prefix in prefixes]


def msg_text(type_name):
    """Return the .msg text of ``pkg/msg/Type`` or ``pkg/Type``."""
    match = TYPENAME.match(type_name)
    if not match:
        raise DefinitionNotFound(f'type name {type_name!r} is not package/[msg/]Type')
    package, namespace, name = match.group(1), (match.group(2) or 'msg/')[:-1], match.group(3)
    for share in share_directories():
        path = os.path.join(share, package, namespace, name + '.msg')
        if os.path.isfile(path):
            with open(path, encoding='utf-8') as handle:
                return handle.read()
    raise DefinitionNotFound(f'no {package}/{namespace}/{name}.msg under '
                             f'{share_directories()}')


def dependencies(text, package):
    """Return the sorted non-primitive field types of a .msg text (``pkg/Type``)."""
    found = set()
    for match in FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


def full_text(type_name, lookup=msg_text):
    """Return the ``ros2msg`` schema text of ``type_name``, e.g. sensor_msgs/msg/JointState."""
    seen = set()

    def walk(name, depth):
        if depth <= 0:
            raise RecursionError(f'definition of {type_name} nests more than 50 deep')
        text = lookup(name)
        result = text
        for dependency in dependencies(text, name.split('/')[0]):
            if dependency not in seen:
                seen.add(dependency)
                nested = walk(dependency, depth - 1)
                result += '\n' + DELIMITER + 'MSG: ' + dependency + '\n' + nested
        return result
    return walk(type_name, 50)
