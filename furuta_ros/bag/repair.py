"""
Making a bag whole again after its recorder was killed (no summary, no footer, a cut chunk).

The file is read record by record up to the first incomplete one; every complete chunk's
messages, with the schemas and channels seen so far, are written into a new, complete file in
the same layout (summary, rosbag2 Metadata record, metadata.yaml). The original is kept beside
it as ``<file>.orig``.
"""

import os

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
import yaml

from .reader import custom_data_of, mcap_path
from .writer import BagWriter


def _records(path):
    """Yield the file's records, stopping quietly where the file stops making sense."""
    with open(path, 'rb') as stream:
        try:
            yield from StreamReader(stream).records
        except Exception:  # noqa: B902 - a cut file ends in any of mcap's or struct's errors
            return


def _scan(path):
    """Return the schemas, channels and custom data of a file: its small records, one pass."""
    schemas, channels, metadata = {}, {}, {}
    for record in _records(path):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Metadata):
            metadata.setdefault(record.name, []).append(dict(record.metadata))
    return schemas, channels, custom_data_of(metadata)


def repair(bag):
    """
    Rewrite a truncated bag; return (messages recovered, path of the repaired .mcap).

    Two passes over the file, both streamed: the first finds the schemas, channels and custom
    data, the second copies each message as it is read, so the memory held is a chunk's (the
    reader's and the writer's), whatever the size of the bag.

    :param bag: a bag directory or .mcap file written in rosbag2's layout.
    """
    source = mcap_path(bag)
    bag_dir = os.path.dirname(os.path.abspath(source))
    original = source + '.orig'
    os.replace(source, original)
    schemas, channels, custom = _scan(original)
    temporary = bag_dir + '.repairing'
    writer = BagWriter(temporary, file_name=os.path.basename(source), custom_data=custom)
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        profiles = yaml.safe_load(channel.metadata.get('offered_qos_profiles') or '[]') or []
        writer.add_topic(channel.topic, schema.name if schema else '', profiles,
                         channel.metadata.get('topic_type_hash', ''),
                         definition=schema.data.decode('utf-8') if schema else '')
    recovered = 0
    for record in _records(original):
        if isinstance(record, Message) and record.channel_id in channels:
            writer.write(channels[record.channel_id].topic, record.data, record.log_time,
                         record.publish_time)
            recovered += 1
    writer.close()
    repaired = os.path.join(bag_dir, os.path.basename(source))
    os.replace(os.path.join(temporary, writer.relative_file), repaired)
    os.replace(os.path.join(temporary, 'metadata.yaml'), os.path.join(bag_dir, 'metadata.yaml'))
    os.rmdir(temporary)
    return recovered, repaired
