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

from .reader import mcap_path
from .writer import BagWriter


def _records(path):
    """Yield the file's records, stopping quietly where the file stops making sense."""
    with open(path, 'rb') as stream:
        try:
            yield from StreamReader(stream).records
        except Exception:  # noqa: B902 - a cut file ends in any of mcap's or struct's errors
            return


def _custom_data(record):
    text = record.metadata.get('serialized_metadata', '')
    info = (yaml.safe_load(text) or {}).get('rosbag2_bagfile_information', {})
    return info.get('custom_data') or {}


def repair(bag):
    """
    Rewrite a truncated bag; return (messages recovered, path of the repaired .mcap).

    :param bag: a bag directory or .mcap file written in rosbag2's layout.
    """
    source = mcap_path(bag)
    bag_dir = os.path.dirname(os.path.abspath(source))
    original = source + '.orig'
    os.replace(source, original)
    schemas, channels, messages, custom = {}, {}, [], {}
    for record in _records(original):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            messages.append(record)
        elif isinstance(record, Metadata) and record.name == 'furuta_ros':
            custom = dict(record.metadata)
        elif isinstance(record, Metadata) and record.name == 'rosbag2':
            custom = _custom_data(record)
    temporary = bag_dir + '.repairing'
    writer = BagWriter(temporary, file_name=os.path.basename(source), custom_data=custom)
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        profiles = yaml.safe_load(channel.metadata.get('offered_qos_profiles') or '[]') or []
        writer.add_topic(channel.topic, schema.name if schema else '', profiles,
                         channel.metadata.get('topic_type_hash', ''),
                         definition=schema.data.decode('utf-8') if schema else '')
    for message in messages:
        channel = channels.get(message.channel_id)
        if channel is not None:
            writer.write(channel.topic, message.data, message.log_time, message.publish_time)
    writer.close()
    repaired = os.path.join(bag_dir, os.path.basename(source))
    os.replace(os.path.join(temporary, writer.relative_file), repaired)
    os.replace(os.path.join(temporary, 'metadata.yaml'), os.path.join(bag_dir, 'metadata.yaml'))
    os.rmdir(temporary)
    return len(messages), repaired
