"""
The rosbag2 bag directory in Jazzy's MCAP layout: the ``.mcap`` file and ``metadata.yaml``.

Read from rosbag2's source (rosbag2_storage_mcap/src/mcap_storage.cpp, rosbag2_storage qos.cpp
and yaml.hpp): header profile ``ros2``; one schema per type, encoding ``ros2msg``; channels with
message encoding ``cdr`` and metadata ``offered_qos_profiles`` (YAML of the offered profiles,
policies as strings since metadata version 9) and ``topic_type_hash``; a Metadata record named
``rosbag2`` whose ``serialized_metadata`` is the bag metadata as a bare YAML mapping (``version:
...``, as rosbag2 writes it at open and again at close: the bags of rosbag2's own tests in
../shared/fixtures/rosbag2 hold two such records); ``metadata.yaml`` with the same content under
``rosbag2_bagfile_information``, version 9.
"""

import yaml

METADATA_VERSION = 9
STORAGE_ID = 'mcap'
ROS_DISTRO = 'jazzy'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
PROFILE = 'ros2'
DURATION_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
TIME_MAX_NS = 2**63 - 1  # rosbag2's starting time before the first message
HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', None, 'manual_by_topic', 'unknown',
              'best_available')


def qos_profile(history='keep_last', depth=10, reliability='reliable', durability='volatile',
                deadline=None, lifespan=None, liveliness='automatic',
                liveliness_lease_duration=None, avoid_ros_namespace_conventions=False):
    """Return one offered QoS profile as rosbag2 (metadata version 9) serialises it."""
    for value, allowed in ((history, HISTORY), (reliability, RELIABILITY),
                           (durability, DURABILITY), (liveliness, LIVELINESS)):
        if value not in allowed:
            raise ValueError(f'QoS policy {value!r} not one of {[a for a in allowed if a]}')
    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': dict(deadline or DURATION_INFINITE),
            'lifespan': dict(lifespan or DURATION_INFINITE), 'liveliness': liveliness,
            'liveliness_lease_duration': dict(liveliness_lease_duration or DURATION_INFINITE),
            'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions)}


def dump_qos_profiles(profiles):
    """Return the ``offered_qos_profiles`` string of a channel (a YAML sequence)."""
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False) if (
        profiles) else ''


def bag_metadata(relative_file, topics, start_ns, end_ns, custom_data=None, files=None):
    """
    Return the bag metadata (the dict under ``rosbag2_bagfile_information``).

    :param topics: list of dicts with name, type, offered_qos_profiles (list), type_hash and
        message_count.
    :param files: of a split bag, per file: path, start_ns, end_ns, message_count (else the one
        ``relative_file`` holds everything).
    """
    count = sum(t['message_count'] for t in topics)
    duration = max(end_ns - start_ns, 0) if count else 0
    start = start_ns if count else 0
    if files is None:
        files = [{'path': relative_file, 'start_ns': start, 'end_ns': start + duration,
                  'message_count': count}]
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t['name'], 'type': t['type'],
                'serialization_format': MESSAGE_ENCODING,
                'offered_qos_profiles': list(t['offered_qos_profiles']),
                'type_description_hash': t['type_hash'],
            },
            'message_count': t['message_count'],
        } for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f['path'] for f in files],
        'files': [{'path': f['path'],
                   'starting_time': {'nanoseconds_since_epoch': f['start_ns'] or 0},
                   'duration': {'nanoseconds': (f['end_ns'] or 0) - (f['start_ns'] or 0)},
                   'message_count': f['message_count']} for f in files],
        'custom_data': dict(custom_data or {}),
        'ros_distro': ROS_DISTRO,
    }


def opening_metadata(relative_file, custom_data=None):
    """Return the metadata of a bag just opened, as rosbag2 records it before any message."""
    metadata = bag_metadata(relative_file, [], 0, 0, custom_data)
    metadata['starting_time'] = {'nanoseconds_since_epoch': TIME_MAX_NS}
    metadata['files'][0]['starting_time'] = {'nanoseconds_since_epoch': TIME_MAX_NS}
    return metadata


def dump_record(metadata):
    """Return the ``serialized_metadata`` of the ``rosbag2`` Metadata record: the bare mapping."""
    return yaml.safe_dump(metadata, sort_keys=False, default_flow_style=False)


class MetadataError(ValueError):
    """Bag metadata that is not a rosbag2 metadata mapping."""


def parse_metadata(text, source):
    """
    Return the bag metadata in ``text``: metadata.yaml's form or the Metadata record's.

    The record's form is the bare mapping; the form under ``rosbag2_bagfile_information`` is
    metadata.yaml's, and the record's in bags this package wrote before it followed rosbag2.

    :raises MetadataError: text that is not YAML, or not a mapping with a ``version``.
    """
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark is not None else ''
        raise MetadataError(f'{source} is not valid YAML{where}') from None
    if isinstance(document, dict) and isinstance(
            document.get('rosbag2_bagfile_information'), dict):
        document = document['rosbag2_bagfile_information']
    if not isinstance(document, dict) or 'version' not in document:
        raise MetadataError(f'{source} is not rosbag2 bag metadata (no version mapping)')
    return document


def dump_metadata(metadata):
    """Return metadata.yaml's text."""
    return yaml.safe_dump({'rosbag2_bagfile_information': metadata}, sort_keys=False,
                          default_flow_style=False)
