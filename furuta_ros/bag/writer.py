"""
Writing a rosbag2-layout MCAP bag from serialized CDR messages, on the caller's thread or not.

``BagWriter`` is the plain writer; ``QueuedBagWriter`` puts it on its own thread behind a queue,
because closing a chunk stalls for milliseconds and a 1 kHz receive path must not.
"""

import os
import queue
import threading
import time
from typing import Iterable, Optional

from mcap.writer import CompressionType, IndexType, Writer

from . import layout
from .definitions import full_text

LIBRARY = 'furuta_ros-0.1.0 (mcap-python)'
CHUNK_SIZE = 768 * 1024  # rosbag2_storage_mcap's default writer options


class BagWriter:
    """
    A bag directory: ``<name>_0.mcap`` (``_1``, ... when it splits), then ``metadata.yaml``.

    :param bag_dir: created; it must not exist yet (rosbag2 refuses to overwrite a bag too).
    :param file_name: the first .mcap file's name; rosbag2's ``<bag name>_0.mcap`` by default.
    :param max_file_bytes: start the next file once the current one holds this many bytes, as
        ``ros2 bag record --max-bag-size`` does (0: never; checked as chunks are written).
    :param max_file_duration_ns: start the next file once a message is this much later than the
        current file's first, as ``--max-bag-duration`` does (0: never).
    """

    def __init__(self, bag_dir: str, chunk_size: int = CHUNK_SIZE,
                 file_name: Optional[str] = None, custom_data: Optional[dict] = None,
                 max_file_bytes: int = 0, max_file_duration_ns: int = 0):
        if os.path.exists(bag_dir):
            raise FileExistsError(f'bag {bag_dir} exists already')
        os.makedirs(bag_dir)
        self.bag_dir = bag_dir
        self.chunk_size = chunk_size
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.max_file_bytes, self.max_file_duration_ns = max_file_bytes, max_file_duration_ns
        self._first_name = file_name
        self.files = []  # per file: its relative path, first and last log time, message count
        self.topics, self._topic_records, self._sequence = {}, {}, {}
        self.start_ns, self.end_ns = None, None
        self.closed = False
        self._open_next_file()

    def _open_next_file(self):
        index = len(self.files)
        self.relative_file = self._first_name if index == 0 and self._first_name else (
            f'{os.path.basename(os.path.normpath(self.bag_dir))}_{index}.mcap')
        self.path = os.path.join(self.bag_dir, self.relative_file)
        self._stream = open(self.path, 'wb')
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=CompressionType.NONE, index_types=IndexType.ALL,
                              use_chunking=True, use_statistics=True, use_summary_offsets=True)
        self._writer.start(profile=layout.PROFILE, library=LIBRARY)
        # At open, as rosbag2 does: the custom data survive a recorder that is killed.
        self._writer.add_metadata('rosbag2', {'serialized_metadata': layout.dump_record(
            layout.opening_metadata(self.relative_file, self.custom_data))})
        self.files.append({'path': self.relative_file, 'start_ns': None, 'end_ns': None,
                           'message_count': 0})
        self._schemas, self._channels = {}, {}
        for topic, record in self._topic_records.items():  # every file has every channel
            self._register(topic, *record)

    def add_topic(self, topic: str, type_name: str, qos_profiles=(), type_hash: str = '',
                  definition: Optional[str] = None, qos_text: Optional[str] = None) -> int:
        """
        Register a topic (a channel, and its type's schema once); return its channel id.

        Idempotent per topic.

        :param qos_text: the channel's ``offered_qos_profiles`` verbatim (a repair copies it),
            instead of dumping ``qos_profiles``.
        """
        if topic in self._channels:
            return self._channels[topic]
        text = definition if definition is not None else full_text(type_name)
        qos = qos_text if qos_text is not None else layout.dump_qos_profiles(qos_profiles)
        self._topic_records[topic] = (type_name, text, qos, type_hash)
        self._sequence[topic] = 0
        self.topics[topic] = {'name': topic, 'type': type_name,
                              'offered_qos_profiles': list(qos_profiles),
                              'type_hash': type_hash, 'message_count': 0}
        return self._register(topic, *self._topic_records[topic])

    def _register(self, topic, type_name, text, qos, type_hash):
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                type_name, layout.SCHEMA_ENCODING, text.encode('utf-8'))
        self._channels[topic] = self._writer.register_channel(
            topic, layout.MESSAGE_ENCODING, self._schemas[type_name],
            {'offered_qos_profiles': qos, 'topic_type_hash': type_hash})
        return self._channels[topic]

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None) -> None:
        """Write one serialized message; log time = receive time (rosbag2's recv_timestamp)."""
        self._add(topic, bytes(data), log_time_ns, publish_time_ns)

    def write_ordered(self, entries: Iterable[tuple]) -> None:
        """Write serialized messages of any topics in the order given: (topic, data, log, pub)."""
        for topic, data, log_time_ns, publish_time_ns in entries:
            self._add(topic, data, log_time_ns, publish_time_ns)

    def _add(self, topic, data, log_time_ns, publish_time_ns):
        current = self.files[-1]
        if (self.max_file_bytes or self.max_file_duration_ns) and current['message_count'] and (
                self._due_split(current, log_time_ns)):
            self._split()
            current = self.files[-1]
        self._sequence[topic] += 1
        self._writer.add_message(self._channels[topic], log_time_ns, data,
                                 log_time_ns if publish_time_ns is None else publish_time_ns,
                                 self._sequence[topic])
        self.topics[topic]['message_count'] += 1
        current['message_count'] += 1
        if current['start_ns'] is None or log_time_ns < current['start_ns']:
            current['start_ns'] = log_time_ns
        if current['end_ns'] is None or log_time_ns > current['end_ns']:
            current['end_ns'] = log_time_ns
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if self.end_ns is None or log_time_ns > self.end_ns:
            self.end_ns = log_time_ns

    def _due_split(self, current, log_time_ns):
        if self.max_file_bytes and self._stream.tell() >= self.max_file_bytes:
            return True
        return bool(self.max_file_duration_ns) and (
            log_time_ns - current['start_ns'] >= self.max_file_duration_ns)

    def _split(self):
        """Close the current file, as it would be closed at the end, and open the next."""
        self._finish_file()
        self._open_next_file()

    def _finish_file(self):
        self._writer.add_metadata('rosbag2',
                                  {'serialized_metadata': layout.dump_record(self.metadata())})
        self._writer.finish()
        self._stream.close()

    def metadata(self) -> dict:
        """Return the bag metadata as it stands."""
        return layout.bag_metadata(self.relative_file, list(self.topics.values()),
                                   self.start_ns or 0, self.end_ns or 0, self.custom_data,
                                   files=self.files)

    def close(self) -> None:
        """Write the rosbag2 Metadata record, the summary, and metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        self._finish_file()
        with open(os.path.join(self.bag_dir, 'metadata.yaml'), 'w', encoding='utf-8') as handle:
            handle.write(layout.dump_metadata(self.metadata()))


class QueuedBagWriter:
    """A BagWriter on its own thread: ``add_topic`` and ``write`` only enqueue."""

    def __init__(self, bag_dir, chunk_size=CHUNK_SIZE, custom_data=None, poll_period_s=0.05,
                 **split):
        self.bag = BagWriter(bag_dir, chunk_size, custom_data=custom_data, **split)
        self.poll_period_s = poll_period_s
        self._queue = queue.SimpleQueue()
        self.error = None
        self._thread = threading.Thread(target=self._drain, name='bag_writer', daemon=True)
        self._thread.start()

    def add_topic(self, *args, **kwargs) -> None:
        """Queue a topic registration (before its messages)."""
        self._queue.put(('topic', args, kwargs))

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None) -> None:
        """Queue one message."""
        self._queue.put(('message', (topic, data, log_time_ns, publish_time_ns), None))

    def write_ordered(self, entries: Iterable[tuple]) -> None:
        """Queue messages of any topics, (topic, data, log, publish time) each, in order."""
        self._queue.put(('ordered', (entries,), None))

    def _drain(self):
        # Polled, not woken per item: on the 2-vCPU machine a thread wake-up costs ~80 us;
        # waking the writer for each of the recorder's 600 hand-overs a second cost 4-5 % of a
        # core.
        while True:
            time.sleep(self.poll_period_s)
            while True:
                try:
                    kind, args, kwargs = self._queue.get_nowait()
                except queue.Empty:
                    break
                if kind == 'close':
                    return
                self._apply(kind, args, kwargs)

    def _apply(self, kind, args, kwargs):
        try:
            if kind == 'topic':
                self.bag.add_topic(*args, **kwargs)
            elif kind == 'ordered':
                self.bag.write_ordered(*args)
            else:
                self.bag.write(*args)
        except Exception as error:  # noqa: B902 - kept and raised by close()
            self.error = self.error or error

    def close(self) -> None:
        """Write what is queued, then close the bag; raise the first write error, if any."""
        self._queue.put(('close', None, None))
        self._thread.join()
        self.bag.close()
        if self.error is not None:
            raise self.error
