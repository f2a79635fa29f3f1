"""
Reading MCAP bags (ours, or ``ros2 bag record -s mcap``'s) through the ``mcap`` library.

Yields serialized CDR messages with their topic, type and times; decoding is the caller's.
"""

from dataclasses import dataclass
import os

from mcap.exceptions import McapError
from mcap.reader import make_reader
import yaml


class BagError(ValueError):
    """A bag that cannot be read: missing, empty, truncated, or without what was asked for."""


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: serialized CDR bytes and its log (receive) and publish times."""

    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


def mcap_path(bag):
    """Return the .mcap file of a bag directory (or the path itself if it is a file)."""
    if os.path.isfile(bag):
        return bag
    if not os.path.isdir(bag):
        raise BagError(f'no bag at {bag}')
    metadata = os.path.join(bag, 'metadata.yaml')
    if os.path.isfile(metadata):
        with open(metadata, encoding='utf-8') as handle:
            info = (yaml.safe_load(handle) or {}).get('rosbag2_bagfile_information', {})
        files = info.get('relative_file_paths') or []
        if files and os.path.isfile(os.path.join(bag, files[0])):
            return os.path.join(bag, files[0])
    found = sorted(f for f in os.listdir(bag) if f.endswith('.mcap'))
    if not found:
        raise BagError(f'{bag} holds no .mcap file')
    return os.path.join(bag, found[0])


class BagReader:
    """Read a bag directory or .mcap file; ``topics`` maps topic -> (type, message count)."""

    def __init__(self, bag):
        self.path = mcap_path(bag)
        if os.path.getsize(self.path) == 0:
            raise BagError(f'{self.path} is empty')
        self._stream = open(self.path, 'rb')
        self._reader = make_reader(self._stream)
        try:
            self.header = self._reader.get_header()
            self.summary = self._reader.get_summary()
        except (McapError, EOFError, ValueError) as error:
            self.close()
            raise BagError(f'{self.path} is truncated or not MCAP ({error}); '
                           f'try `furuta-ros bag repair`') from None
        if self.summary is None:
            self.close()
            raise BagError(f'{self.path} has no summary (a recording that was killed?); '
                           f'try `furuta-ros bag repair`')
        counts = self.summary.statistics.channel_message_counts if (
            self.summary.statistics) else {}
        self.topics = {}
        for channel_id, channel in self.summary.channels.items():
            schema = self.summary.schemas.get(channel.schema_id)
            self.topics[channel.topic] = (schema.name if schema else '',
                                          counts.get(channel_id, 0))

    def metadata_records(self):
        """Return {name: metadata dict} of the file's Metadata records."""
        return {record.name: dict(record.metadata) for record in self._reader.iter_metadata()}

    def channels(self):
        """Return the summary's channels by id."""
        return self.summary.channels

    def messages(self, topics=None, log_time_order=True):
        """Yield BagMessages (in log-time order, or file order), optionally only of topics."""
        wanted = set(topics) if topics else None
        if wanted:
            missing = sorted(wanted - set(self.topics))
            if missing:
                raise BagError(f'{self.path} has no topic {missing}; it has '
                               f'{sorted(self.topics)}')
        try:
            for schema, channel, message in self._reader.iter_messages(
                    topics=list(wanted) if wanted else None, log_time_order=log_time_order):
                yield BagMessage(channel.topic, schema.name if schema else '', message.data,
                                 message.log_time, message.publish_time)
        except (McapError, EOFError) as error:
            raise BagError(f'{self.path}: {error}') from None

    def close(self):
        """Close the file."""
        self._stream.close()

    def __enter__(self):
        """Use as a context manager."""
        return self

    def __exit__(self, *_):
        """Close on leaving the block."""
        self.close()
