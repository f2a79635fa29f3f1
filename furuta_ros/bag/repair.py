"""
Making a bag whole again after its recorder was killed (no summary, no footer, a cut chunk).

The file is read record by record up to the first incomplete one. Every complete chunk whose
CRC holds (or that has none) gives its messages, with the schemas and channels seen so far, to
a new, complete file in the same layout (summary, rosbag2 Metadata records, metadata.yaml for a
one-file bag directory). A chunk whose CRC fails is dropped and counted, never re-signed. The
new file is written beside the old one and renamed over it; the original is kept once as
``<file>.orig`` (a hard link made before the rename) and never overwritten, so a second repair
reads the true original again.
"""

import os
import shutil
import struct
import tempfile

from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk, StreamReader
import yaml

from .layout import parse_metadata
from .reader import BagError, check_magic, custom_data_of, mcap_path
from .writer import BagWriter


def _records(path, dropped):
    """
    Yield the file's records, chunks broken up, stopping quietly where the file stops.

    A chunk whose CRC fails, or that cannot be read, is left out whole and counted in
    ``dropped['chunks']``.
    """
    with open(path, 'rb') as stream:
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                if not isinstance(record, Chunk):
                    yield record
                    continue
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:  # noqa: B902 - CRC, decompression or struct errors alike
                    dropped['chunks'] += 1
                    continue
                yield from inner
        except Exception:  # noqa: B902 - a cut file ends in any of mcap's or struct's errors
            return


def _scan(path):
    """Return the schemas, channels and custom data of a file: its small records, one pass."""
    schemas, channels, metadata = {}, {}, {}
    for record in _records(path, {'chunks': 0}):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Metadata):
            metadata.setdefault(record.name, []).append(dict(record.metadata))
    return schemas, channels, custom_data_of(metadata)


def _profiles(text):
    """Return a channel's offered QoS profiles as a list for metadata.yaml ([] if unreadable)."""
    try:
        profiles = yaml.safe_load(text or '[]')
    except yaml.YAMLError:
        return []
    return profiles if isinstance(profiles, list) else []


def _definition(schema):
    try:
        return schema.data.decode('utf-8')
    except UnicodeDecodeError:
        return ''


def repair(bag):
    """
    Rewrite a truncated bag; return (messages recovered, damaged chunks dropped, .mcap path).

    Two passes over the file, both streamed: the first finds the schemas, channels and custom
    data, the second copies each message as it is read, so the memory held is a chunk's (the
    reader's and the writer's), whatever the size of the bag.

    :param bag: a bag directory or .mcap file written in rosbag2's layout.
    :raises BagError: no bag there, not an MCAP file, or nothing in it to recover.
    """
    source = mcap_path(bag)
    original = source + '.orig'
    read_from = original if os.path.isfile(original) else source  # the true original
    check_magic(read_from)
    schemas, channels, custom = _scan(read_from)
    if not channels:
        raise BagError(f'{read_from}: no complete channel record, nothing to recover')
    bag_dir = os.path.dirname(os.path.abspath(source))
    workspace = tempfile.mkdtemp(prefix='.repair-', dir=bag_dir)
    try:
        recovered, dropped, repaired = _rewrite(read_from, schemas, channels, custom,
                                                os.path.join(workspace, 'bag'),
                                                os.path.basename(source))
        if not os.path.exists(original):
            _keep(source, original)
        os.replace(repaired, source)
        if _one_file_bag_directory(bag, source):
            os.replace(os.path.join(workspace, 'bag', 'metadata.yaml'),
                       os.path.join(bag_dir, 'metadata.yaml'))
    finally:
        shutil.rmtree(workspace, ignore_errors=True)
    return recovered, dropped, source


def _rewrite(read_from, schemas, channels, custom, bag_dir, file_name):
    """Copy every message of intact chunks into a new bag; return (count, dropped, file)."""
    writer = BagWriter(bag_dir, file_name=file_name, custom_data=custom)
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        qos_text = channel.metadata.get('offered_qos_profiles', '')
        writer.add_topic(channel.topic, schema.name if schema else '', _profiles(qos_text),
                         channel.metadata.get('topic_type_hash', ''),
                         definition=_definition(schema) if schema else '', qos_text=qos_text)
    recovered, dropped = 0, {'chunks': 0}
    for record in _records(read_from, dropped):
        if isinstance(record, Message) and record.channel_id in channels:
            writer.write(channels[record.channel_id].topic, record.data, record.log_time,
                         record.publish_time)
            recovered += 1
    writer.close()
    return recovered, dropped['chunks'], writer.path


def _keep(source, original):
    """Keep the original under its new name without moving it (a hard link, else a copy)."""
    try:
        os.link(source, original)
    except OSError:
        shutil.copy2(source, original)


def _one_file_bag_directory(bag, source):
    """Return True if ``bag`` is a directory whose metadata lists ``source`` alone (or none)."""
    if not os.path.isdir(bag):
        return False
    path = os.path.join(bag, 'metadata.yaml')
    if not os.path.isfile(path):
        return True
    try:
        with open(path, encoding='utf-8') as handle:
            files = parse_metadata(handle.read(), path).get('relative_file_paths') or []
    except (ValueError, UnicodeDecodeError, struct.error):
        return True  # unreadable metadata.yaml: the repaired one replaces it
    return [os.path.basename(f) for f in files] in ([], [os.path.basename(source)])
