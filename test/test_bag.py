"""Bags in rosbag2's MCAP layout: round trips, an independent reader and writer, bad bags."""

import os

from furuta_ros.bag import layout
from furuta_ros.bag.definitions import dependencies, full_text
from furuta_ros.bag.reader import BagError, BagReader
from furuta_ros.bag.writer import BagWriter, QueuedBagWriter
from mcap.reader import make_reader
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
import yaml

pytestmark = pytest.mark.unit

QOS = [layout.qos_profile(depth=2000)]
HASH = 'RIHS01_' + '0' * 64


def _state(k):
    msg = JointState(name=['arm_joint', 'pendulum_joint'], position=[0.001 * k, 0.5],
                     velocity=[1.0, -1.0 * k], effort=[0.1, 0.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    return msg


def _write(bag_dir, count=2500, writer_class=BagWriter):
    writer = writer_class(str(bag_dir))
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', QOS, HASH)
    writer.add_topic('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray', QOS, HASH)
    for k in range(count):
        writer.write('/joint_states', serialize_message(_state(k)), 10 ** 9 + k * 10 ** 6,
                     10 ** 9 + k * 10 ** 6 - 5)
        writer.write('/effort_controller/commands',
                     serialize_message(Float64MultiArray(data=[0.01 * k])),
                     10 ** 9 + k * 10 ** 6 + 300)
    writer.close()
    return writer


def test_schema_text_is_rosbag2s_concatenation():
    text = full_text('sensor_msgs/msg/JointState')
    parts = text.split('=' * 80 + '\n')
    assert parts[0].rstrip('\n').endswith('float64[] effort')
    assert parts[1].startswith('MSG: std_msgs/Header\n')
    assert parts[2].startswith('MSG: builtin_interfaces/Time\n')
    assert len(parts) == 3  # each dependency once
    assert dependencies('Header header\nfoo_msgs/Bar[3] bars\nuint8 X=1\n# std_msgs/Y y\n',
                        'std_msgs') == ['foo_msgs/Bar', 'std_msgs/Header']


@pytest.mark.parametrize('writer_class', [BagWriter, QueuedBagWriter])
def test_round_trip_through_our_reader(tmp_path, writer_class):
    bag = tmp_path / 'run'
    _write(bag, writer_class=writer_class)
    with BagReader(str(bag)) as reader:
        assert reader.header.profile == 'ros2'
        assert reader.topics == {'/joint_states': ('sensor_msgs/msg/JointState', 2500),
                                 '/effort_controller/commands':
                                     ('std_msgs/msg/Float64MultiArray', 2500)}
        states = list(reader.messages(['/joint_states']))
        assert len(states) == 2500
        # The chunk-scanning fast path and the mcap library agree, message for message.
        assert reader.payloads('/joint_states') == [m.data for m in states]
        matrix = reader.payload_matrix('/joint_states')
        assert [row.tobytes() for row in matrix] == [m.data for m in states]
        again = deserialize_message(states[1234].data, JointState)
        assert list(again.position) == [1.234, 0.5] and again.header.stamp.nanosec == 234000000
        assert states[7].log_time_ns == 10 ** 9 + 7 * 10 ** 6
        assert states[7].publish_time_ns == states[7].log_time_ns - 5
        # Two rosbag2 records, bare mappings, as rosbag2 writes them: at open and at close.
        opened, closed = [yaml.safe_load(record['serialized_metadata'])
                          for record in reader.metadata_records()['rosbag2']]
        assert opened['version'] == closed['version'] == 9
        assert (opened['message_count'], closed['message_count']) == (0, 5000)
        assert opened['starting_time']['nanoseconds_since_epoch'] == 2**63 - 1
        channel = next(c for c in reader.channels().values() if c.topic == '/joint_states')
        assert channel.message_encoding == 'cdr'
        assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] == 2000
        assert channel.metadata['topic_type_hash'] == HASH


def test_file_layout_matches_rosbag2s_defaults(tmp_path):
    bag = tmp_path / 'layout'
    _write(bag, count=8000)
    assert sorted(os.listdir(bag)) == ['layout_0.mcap', 'metadata.yaml']
    with open(bag / 'layout_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        schema = next(iter(summary.schemas.values()))
        assert schema.encoding == 'ros2msg'
        assert summary.statistics.message_count == 16000
        assert all(ci.compression == '' for ci in summary.chunk_indexes)  # no compression
        assert len(summary.chunk_indexes) > 1  # chunked (768 KiB)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['layout_0.mcap']
    assert info['duration']['nanoseconds'] == 7999 * 10 ** 6 + 300
    topic = info['topics_with_message_count'][0]
    assert topic['message_count'] == 8000
    assert topic['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'


def test_an_independent_reader_opens_our_bag(tmp_path):
    """The rosbags library (its own rosbag2 and MCAP parsers) reads what we wrote."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    bag = tmp_path / 'independent'
    _write(bag, count=300)
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        assert reader.message_count == 600
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types['/joint_states'] == 'sensor_msgs/msg/JointState'
        rows = [(c.topic, t, store.deserialize_cdr(raw, c.msgtype))
                for c, t, raw in reader.messages()]
    states = [m for topic, _, m in rows if topic == '/joint_states']
    assert states[100].position.tolist() == [0.1, 0.5]
    assert list(states[100].name) == ['arm_joint', 'pendulum_joint']


def test_our_reader_opens_a_bag_written_by_an_independent_writer(tmp_path):
    """A bag in rosbag2's layout written by rosbags, as `ros2 bag record -s mcap` would."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / 'theirs'
    joint_state = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    import numpy as np
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/joint_states', joint_state.__msgtype__,
                                           typestore=store)
        for k in range(50):
            msg = joint_state(header=header(stamp=stamp(sec=0, nanosec=k * 1000000),
                                            frame_id=''),
                              name=['arm_joint', 'pendulum_joint'],
                              position=np.array([0.0, 0.01 * k]),
                              velocity=np.array([0.0, 0.0]), effort=np.array([0.0, 0.0]))
            writer.write(connection, k * 1000000, store.serialize_cdr(msg, msg.__msgtype__))
    with BagReader(str(bag)) as reader:
        assert reader.topics['/joint_states'] == ('sensor_msgs/msg/JointState', 50)
        assert reader.payloads('/joint_states') == [m.data for m in reader.messages()]
        last = list(reader.messages())[-1]
        assert deserialize_message(last.data, JointState).position[1] == pytest.approx(0.49)


def test_bad_bags_give_clear_errors(tmp_path):
    with pytest.raises(BagError, match='no bag'):
        BagReader(str(tmp_path / 'missing'))
    (tmp_path / 'emptydir').mkdir()
    with pytest.raises(BagError, match='no .mcap'):
        BagReader(str(tmp_path / 'emptydir'))
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    with pytest.raises(BagError, match='empty'):
        BagReader(str(empty))
    bag = tmp_path / 'cut'
    _write(bag, count=3000)
    data = (bag / 'cut_0.mcap').read_bytes()
    truncated = tmp_path / 'truncated.mcap'
    truncated.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError, match='repair'):
        BagReader(str(truncated))
    with BagReader(str(bag)) as reader:
        with pytest.raises(BagError, match='no topic'):
            list(reader.messages(['/nope']))
    with pytest.raises(FileExistsError):
        BagWriter(str(bag))


KILLED_WRITER = """
import sys, time
from furuta_ros.bag.writer import BagWriter
from furuta_ros.bag import layout
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
writer = BagWriter(sys.argv[1], chunk_size=64 * 1024)
writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [layout.qos_profile()], 'h')
k = 0
while True:
    msg = JointState(name=['arm_joint', 'pendulum_joint'], position=[float(k), 0.0])
    writer.write('/joint_states', serialize_message(msg), k * 1000000)
    k += 1
    if k % 500 == 0:
        writer._stream.flush()
        print(k, flush=True)
"""


@pytest.mark.realtime
def test_a_hard_killed_bag_is_readable_after_repair(tmp_path):
    import signal
    import subprocess
    import sys
    bag = tmp_path / 'killed'
    writer = subprocess.Popen([sys.executable, '-c', KILLED_WRITER, str(bag)],
                              stdout=subprocess.PIPE, text=True)
    for line in writer.stdout:
        if int(line) >= 5000:
            break
    writer.send_signal(signal.SIGKILL)
    writer.wait()
    with pytest.raises(BagError, match='repair'):
        BagReader(str(bag))
    from furuta_ros.bag.repair import repair
    recovered, _, path = repair(str(bag))
    assert recovered >= 4000  # every complete chunk (64 KiB ~ 800 states)
    with BagReader(str(bag)) as reader:
        positions = [deserialize_message(m.data, JointState).position[0]
                     for m in reader.messages()]
    assert positions == [float(k) for k in range(recovered)]  # a prefix, nothing lost inside
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == recovered
    assert info['relative_file_paths'] == ['killed_0.mcap']
    assert os.path.exists(path + '.orig')


_CUT_BAG = """
import os, sys
from furuta_ros.bag.writer import BagWriter
writer = BagWriter(sys.argv[1])
writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
payload = bytes(range(256))  # about a JointState's size
for k in range(int(sys.argv[2])):
    writer.write('/joint_states', payload, k * 1000000)
writer._stream.flush()
os.truncate(writer.path, os.path.getsize(writer.path) - 1000)  # killed inside a chunk
os._exit(0)
"""
_REPAIR_PEAK = """
import resource, sys
from furuta_ros.bag.repair import repair
count, _, _ = repair(sys.argv[1])
print(count, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


@pytest.mark.package
def test_repair_streams_its_memory_is_a_chunks_not_the_files(tmp_path):
    """Peak RSS of a repair: an 8 MB and a 38 MB bag within 10 MB (it held every message)."""
    import subprocess
    import sys
    peaks = []
    for count in (30_000, 150_000):
        bag = str(tmp_path / f'cut{count}')
        subprocess.run([sys.executable, '-c', _CUT_BAG, bag, str(count)], check=True)
        out = subprocess.run([sys.executable, '-c', _REPAIR_PEAK, bag], check=True,
                             capture_output=True, text=True).stdout.split()
        assert int(out[0]) > count - 4000  # all but the cut chunk (768 KiB, ~2900 messages)
        peaks.append(int(out[1]) / 1024.0)  # ru_maxrss is in KiB on Linux
    assert peaks[1] - peaks[0] < 10.0, peaks


def test_vectorised_joint_state_decoding_equals_rclpys_deserializer():
    import numpy as np
    from furuta_ros.bag.cdr import decode_joint_states
    rng = np.random.default_rng(4)
    for frame_id, names in (('', ['arm_joint', 'pendulum_joint']),
                            ('base_link', ['pendulum_joint', 'arm_joint', 'wheel'])):
        messages = []
        for k in range(200):
            msg = JointState(name=names, position=rng.normal(size=len(names)).tolist(),
                             velocity=rng.normal(size=len(names)).tolist(),
                             effort=rng.normal(size=len(names)).tolist())
            msg.header.frame_id = frame_id
            msg.header.stamp.sec, msg.header.stamp.nanosec = k, 7 * k
            messages.append(msg)
        payloads = [serialize_message(m) for m in messages]
        stamps, decoded_names, position, velocity, effort = decode_joint_states(payloads)
        assert decoded_names == names
        for k in (0, 57, 199):
            again = deserialize_message(payloads[k], JointState)
            assert stamps[k] == again.header.stamp.sec * 10 ** 9 + again.header.stamp.nanosec
            assert position[k].tolist() == list(again.position)
            assert velocity[k].tolist() == list(again.velocity)
            assert effort[k].tolist() == list(again.effort)
    mixed = payloads[:2] + [serialize_message(JointState(name=['a'], position=[1.0]))]
    assert decode_joint_states(mixed) is None  # several layouts: the caller decodes one by one


def test_payload_matrix_declines_a_stream_of_several_sizes(tmp_path):
    writer = BagWriter(str(tmp_path / 'mixed'))
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    for k, names in enumerate((['a'], ['a', 'b'], ['a'])):
        writer.write('/joint_states', serialize_message(JointState(name=names)), k)
    writer.close()
    with BagReader(str(tmp_path / 'mixed')) as reader:
        assert reader.payload_matrix('/joint_states') is None
        assert len(reader.payloads('/joint_states')) == 3


GOLDEN = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), '..',
                      'shared', 'fixtures', 'rosbag2')
GOLDEN_WITH_RECORDS = [os.path.join(GOLDEN, 'rosbag2_cpp', 'test', 'rosbag2_cpp', 'bags', name)
                       for name in ('only_topics.mcap', 'only_services.mcap',
                                    'topics_and_services.mcap')]


@pytest.mark.usefixtures('golden_bags')
@pytest.mark.parametrize('golden', GOLDEN_WITH_RECORDS, ids=os.path.basename)
def test_our_rosbag2_records_have_the_form_of_rosbag2s_own(golden, tmp_path):
    """rosbag2's own bags: two bare-mapping records, at open and at close, in one key order."""
    with BagReader(golden) as reader:
        theirs = [yaml.safe_load(r['serialized_metadata'])
                  for r in reader.metadata_records()['rosbag2']]
        assert reader.custom_data() == {}  # theirs is `custom_data: ~`
    _write(tmp_path / 'ours', count=10)
    with BagReader(str(tmp_path / 'ours')) as reader:
        ours = [yaml.safe_load(r['serialized_metadata'])
                for r in reader.metadata_records()['rosbag2']]
    assert len(ours) == len(theirs) == 2
    for mine, their in zip(ours, theirs):
        assert list(mine) == list(their)  # the same keys, in rosbag2's order
        assert list(mine['files'][0]) == list(their['files'][0])
    assert ours[0]['starting_time'] == theirs[0]['starting_time']  # int64 max before messages
    assert ours[0]['message_count'] == theirs[0]['message_count'] == 0


def test_a_bag_of_the_earlier_wrapped_record_form_is_still_read(tmp_path):
    """Bags this package wrote before: the record under rosbag2_bagfile_information."""
    from mcap.writer import Writer
    path = tmp_path / 'old.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='furuta_ros')
        writer.add_metadata('furuta_ros', {'scenario': 'disturbed'})
        wrapped = layout.dump_metadata(layout.bag_metadata('old.mcap', [], 0, 0,
                                                           {'scenario': 'nominal'}))
        writer.add_metadata('rosbag2', {'serialized_metadata': wrapped})
        writer.finish()
    with BagReader(str(path)) as reader:
        assert reader.custom_data() == {'scenario': 'nominal'}


def test_custom_data_written_by_rosbags_labels_the_analysis(tmp_path):
    """A bag rosbags wrote, with --custom-data as ros2 bag record sets it: labels, offline run."""
    import numpy as np
    from furuta_ros.analysis.analyze import analyze
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    bag = tmp_path / 'from_rosbags'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                           typestore=store)
        for key, value in (('scenario', 'nominal'), ('controller', 'lqr'),
                           ('reading', 'pendulum_length'), ('mode', 'lockstep')):
            writer.set_custom_data(key, value)
        for k in range(2001):
            sec, nanosec = divmod(k * 10**6, 10**9)
            msg = types['sensor_msgs/msg/JointState'](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
                    frame_id=''),
                name=['arm_joint', 'pendulum_joint'], position=np.array([0.0, 0.01]),
                velocity=np.zeros(2), effort=np.zeros(2))
            writer.write(connection, 10**9 + k * 10**6,
                         store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    (row,) = analyze(str(bag), str(tmp_path / 'analysis'), figures=False)
    assert (row['scenario'], row['controller'], row['reading']) == (
        'nominal', 'lqr', 'pendulum_length')
    assert row['table'] == 'bag_lockstep' and row['max_deviation_from_offline_rad'] is not None


@pytest.fixture
def golden_bags():
    """Require ../shared/fixtures/rosbag2: a skip on a developer's machine, a failure in CI."""
    if not os.path.isdir(GOLDEN):
        from .ros2_tools import require
        require(f'the golden bags are not at {GOLDEN}')


def _bad_inputs(root):
    """Build the bad inputs of issue 12 under ``root``; return {case: (path, words)}."""
    import sqlite3
    import zstandard
    talker = os.path.join(GOLDEN, 'rosbag2_py', 'test', 'resources', 'mcap', 'talker',
                          'talker.mcap')
    good = open(talker, 'rb').read()
    cases = {}

    def bag_dir(name, files, metadata):
        os.makedirs(root / name)
        for file_name, data in files.items():
            (root / name / file_name).write_bytes(data)
        if metadata is not None:
            (root / name / 'metadata.yaml').write_text(metadata)
        return str(root / name)
    os.makedirs(root / 'sqlite')
    connection = sqlite3.connect(root / 'sqlite' / 'sqlite_0.db3')
    connection.execute('CREATE TABLE topics (id INTEGER)')
    connection.commit()
    connection.close()
    (root / 'sqlite' / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n'
        '  relative_file_paths: [sqlite_0.db3]\n')
    cases['sqlite3 bag'] = (str(root / 'sqlite'), 'sqlite3 bag')
    cases['sqlite3 file'] = (str(root / 'sqlite' / 'sqlite_0.db3'), 'sqlite3 bag file')
    compressed = zstandard.ZstdCompressor().compress(good)
    cases['file-compressed bag'] = (bag_dir('zstd', {'zstd_0.mcap.zstd': compressed}, (
        'rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n'
        '  compression_format: zstd\n  compression_mode: file\n'
        '  relative_file_paths: [zstd_0.mcap.zstd]\n')), 'compressed file by file')
    (root / 'bag.mcap.zstd').write_bytes(compressed)
    cases['.mcap.zstd file'] = (str(root / 'bag.mcap.zstd'), 'zstd-compressed')
    (root / 'text.mcap').write_text('hello, this is text\n')
    cases['text named .mcap'] = (str(root / 'text.mcap'), 'not an MCAP file')
    for size in (5, 20):
        (root / f'cut{size}.mcap').write_bytes(good[:size])
    cases['cut to 5 bytes'] = (str(root / 'cut5.mcap'), 'cut short')
    cases['cut to 20 bytes'] = (str(root / 'cut20.mcap'), 'truncated')
    cases['invalid YAML'] = (bag_dir('badyaml', {'talker.mcap': good}, 'a: [b\n'),
                             'not valid YAML')
    cases['a YAML list'] = (bag_dir('listyaml', {'talker.mcap': good}, '- 1\n- 2\n'),
                            'not rosbag2 bag metadata')
    return cases


@pytest.mark.usefixtures('golden_bags')
@pytest.mark.parametrize('command', [['bag', 'info'], ['analyze', '--no-figures']])
def test_every_bad_bag_is_one_line_and_exit_2(command, tmp_path, capsys):
    from furuta_ros.cli import main
    for case, (path, words) in _bad_inputs(tmp_path / 'inputs').items():
        extra = ['--out', str(tmp_path / 'out')] if command[0] == 'analyze' else []
        assert main(command + [path] + extra) == 2, case
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('error: ') and words in lines[0], (
            case, captured.err)


def test_a_corrupt_payload_in_a_varying_stream_is_one_line(tmp_path):
    """The message-by-message decoder (rclpy's) meets bytes it cannot read: a BagError."""
    from furuta_ros.analysis.bags import load_bag
    writer = BagWriter(str(tmp_path / 'corrupt'))
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', QOS, HASH)
    writer.write('/joint_states', serialize_message(_state(1)), 10**9)
    longer = _state(2)
    longer.name = ['arm_joint', 'pendulum_joint', 'extra']  # another size: per message
    longer.position, longer.velocity, longer.effort = [0.0] * 3, [0.0] * 3, [0.0] * 3
    writer.write('/joint_states', serialize_message(longer), 2 * 10**9)
    writer.write('/joint_states', b'\x00\x01\x00\x00' + b'\xff' * 40, 3 * 10**9)
    writer.close()
    with pytest.raises(BagError, match='cannot be decoded'):
        load_bag(str(tmp_path / 'corrupt'))


def _flip_one_state_bit(bag_dir):
    """Flip one bit of one JointState's position in the bag's second chunk; return its file."""
    path = bag_dir / f'{bag_dir.name}_0.mcap'
    with open(path, 'rb') as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda ci: ci.chunk_start_offset)
    data = bytearray(path.read_bytes())
    marker = data.index(b'pendulum_joint', chunks[1].chunk_start_offset)
    data[marker + 40] ^= 0x10  # inside the positions that follow the names
    path.write_bytes(bytes(data))
    return path


@pytest.mark.simulation
def test_a_flipped_bit_is_refused_by_chunk_or_skipped_and_counted_when_asked(tmp_path, capsys):
    from furuta_ros.analysis.analyze import analyze
    from furuta_ros.cli import main
    bag = tmp_path / 'flipped'
    _write(bag, count=8000)  # several 768 KiB chunks
    _flip_one_state_bit(bag)
    with pytest.raises(BagError, match='fails its CRC'):
        analyze(str(bag), str(tmp_path / 'refused'), figures=False)
    with BagReader(str(bag)) as reader:  # the mcap library's path checks CRCs too
        with pytest.raises(BagError, match='corrupt data'):
            list(reader.messages(['/joint_states']))
    (row,) = analyze(str(bag), str(tmp_path / 'skipped'), figures=False, skip_damaged=True)
    assert row['skipped']['chunks'] == 1 and 0 < row['skipped']['messages'] < 16000
    report = (tmp_path / 'skipped' / 'report.md').read_text()
    assert 'failed their CRC' in report
    assert main(['analyze', str(bag), '--out', str(tmp_path / 'cli'), '--no-figures',
                 '--skip-damaged']) == 0
    assert 'skipped 1 damaged chunk(s)' in capsys.readouterr().err


def _killed_bag(bag_dir, count=8000, damaged=False):
    """Write a bag cut inside its last chunk (no summary); flip a bit in chunk 2 if damaged."""
    writer = _write(bag_dir, count=count)
    path = writer.path
    if damaged:
        _flip_one_state_bit(bag_dir)
    with open(path, 'rb') as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda ci: ci.chunk_start_offset)
    os.truncate(path, chunks[-1].chunk_start_offset + 100)  # inside the last chunk
    os.remove(bag_dir / 'metadata.yaml')
    return path, len(chunks)


@pytest.mark.simulation
def test_repair_drops_a_damaged_chunk_keeps_the_true_original_and_can_run_twice(tmp_path):
    from furuta_ros.bag.repair import repair
    bag = tmp_path / 'killed'
    path, chunks = _killed_bag(bag, damaged=True)
    original = open(path, 'rb').read()
    recovered, dropped, repaired = repair(str(bag))
    assert dropped == 1 and repaired == path
    with BagReader(str(bag)) as reader:  # every CRC of the repaired file holds
        assert len(list(reader.messages())) == recovered
    assert open(path + '.orig', 'rb').read() == original
    # Again: it reads the true original, not its own output, and keeps the .orig as it was.
    again = repair(str(bag))
    assert again == (recovered, 1, path)
    assert open(path + '.orig', 'rb').read() == original
    assert sorted(os.listdir(bag)) == ['killed_0.mcap', 'killed_0.mcap.orig', 'metadata.yaml']


@pytest.mark.parametrize('make, words', [
    (lambda root: str(root / 'missing'), 'no bag at'),
    (lambda root: (root / 'empty').mkdir() or str(root / 'empty'), 'holds no .mcap'),
    (lambda root: (root / 'zero.mcap').write_bytes(b'') and str(root / 'zero.mcap')
     or str(root / 'zero.mcap'), 'is empty'),
    (lambda root: (root / 'text.mcap').write_text('hello\n') and str(root / 'text.mcap'),
     'not an MCAP file'),
    (lambda root: (root / 'header.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\x01' * 12)
     and str(root / 'header.mcap'), 'nothing to recover'),
])
def test_repair_refuses_what_it_cannot_repair_in_one_line_and_leaves_nothing(
        make, words, tmp_path, capsys):
    from furuta_ros.cli import main
    root = tmp_path / 'inputs'
    root.mkdir()
    path = make(root)
    before = sorted(os.listdir(root))
    assert main(['bag', 'repair', path]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], lines
    assert sorted(os.listdir(root)) == before  # no .orig, no stale workspace


def test_repair_copies_corrupt_channel_metadata_verbatim(tmp_path):
    from furuta_ros.bag.repair import repair
    from mcap.writer import Writer
    path = tmp_path / 'odd.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream, use_chunking=False)  # records written as they come
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('std_msgs/msg/Float64MultiArray', 'ros2msg', b'')
        channel = writer.register_channel('/effort_controller/commands', 'cdr', schema,
                                          {'offered_qos_profiles': '- [unclosed'})
        writer.add_message(channel, 5, serialize_message(Float64MultiArray(data=[1.0])), 5)
        stream.flush()  # killed: no summary, no footer
        stream.write(b'\x00' * 3)
    recovered, dropped, _ = repair(str(path))
    assert (recovered, dropped) == (1, 0)
    with BagReader(str(path)) as reader:
        (channel,) = reader.channels().values()
        assert channel.metadata['offered_qos_profiles'] == '- [unclosed'
    assert not os.path.exists(tmp_path / 'metadata.yaml')  # a lone file: no metadata.yaml


def _golden_bags():
    """Return every bag of ../shared/fixtures/rosbag2: directories and lone .mcap files."""
    bags = []
    for root, dirs, files in os.walk(GOLDEN):
        dirs.sort()
        if 'metadata.yaml' in files or (files and all(f.endswith('.mcap') for f in files)
                                        and 'multiple_files' in root):
            bags.append(root)
            dirs[:] = []
        else:
            bags += [os.path.join(root, f) for f in sorted(files) if f.endswith('.mcap')]
    return bags


@pytest.mark.usefixtures('golden_bags')
def test_every_golden_bag_is_read_whole_and_refused_by_analyze_in_one_line(tmp_path, capsys):
    """Counts per topic: rosbag2's own metadata.yaml where it wrote one, else every message."""
    from furuta_ros.cli import main
    bags = _golden_bags()
    assert len(bags) == 8, bags  # 5 directories (one split in 5, one in 3), 3 lone files
    for bag in bags:
        with BagReader(bag) as reader:
            counts = {topic: count for topic, (_, count) in reader.topics.items()}
            iterated = {}
            for message in reader.messages():
                iterated[message.topic] = iterated.get(message.topic, 0) + 1
            assert {t: c for t, c in counts.items() if c} == iterated, bag
            if reader.directory_metadata:
                theirs = {t['topic_metadata']['name']: t['message_count']
                          for t in reader.directory_metadata['topics_with_message_count']}
                assert counts == theirs, bag
        assert main(['analyze', bag, '--out', str(tmp_path / 'out'), '--no-figures']) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and 'has no /joint_states' in lines[0], (bag, lines)


@pytest.mark.simulation
def test_a_split_bag_is_analysed_whole(tmp_path):
    """Two files listed in metadata.yaml, as rosbag2 splits a recording: every state."""
    from furuta_ros.analysis.bags import load_bag
    split = tmp_path / 'split'
    split.mkdir()
    files = []
    for part, ks in enumerate((range(0, 5000), range(5000, 10001))):
        writer = BagWriter(str(tmp_path / f'part{part}'), file_name=f'split_{part}.mcap')
        writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', QOS, HASH)
        for k in ks:
            writer.write('/joint_states', serialize_message(_state(k)), 10**9 + k * 10**6)
        writer.close()
        os.replace(writer.path, split / writer.relative_file)
        files.append(writer.relative_file)
    metadata = layout.bag_metadata(files[0], [], 0, 0)
    metadata['relative_file_paths'] = files
    (split / 'metadata.yaml').write_text(layout.dump_metadata(metadata))
    run = load_bag(str(split))
    assert len(run.t) == 10001 and run.counts['/joint_states'] == 10001
    assert run.state[-1, 0] == pytest.approx(10.0)  # the last state of the second file
    with BagReader(str(split)) as reader:
        stamps = [m.log_time_ns for m in reader.messages(['/joint_states'])]
    assert len(stamps) == 10001 and stamps == sorted(stamps)
    os.remove(split / files[1])
    with pytest.raises(BagError, match='1 of them missing'):
        BagReader(str(split))


def test_a_stream_whose_stamps_are_all_equal_is_refused(tmp_path):
    from furuta_ros.analysis.bags import load_bag
    writer = BagWriter(str(tmp_path / 'unstamped'))
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', QOS, HASH)
    for k in range(100):
        msg = _state(k)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 0
        writer.write('/joint_states', serialize_message(msg), 10**9 + k * 10**6)
    writer.close()
    with pytest.raises(BagError, match='all have the stamp 0.000000000 s'):
        load_bag(str(tmp_path / 'unstamped'))


def test_the_writer_keeps_the_order_it_is_given_across_topics(tmp_path):
    writer = BagWriter(str(tmp_path / 'ordered'))
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', QOS, HASH)
    writer.add_topic('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray', QOS, HASH)
    entries = []
    for k in range(3000):
        entries.append(('/joint_states', serialize_message(_state(k)), 2 * k, None))
        entries.append(('/effort_controller/commands',
                        serialize_message(Float64MultiArray(data=[0.0])), 2 * k + 1, 2 * k))
    writer.write_ordered(entries)
    writer.close()
    with BagReader(str(tmp_path / 'ordered')) as reader:
        in_file = [(m.topic, m.log_time_ns) for m in reader.messages(log_time_order=False)]
        assert reader.topics['/joint_states'][1] == 3000
    assert in_file == [(topic, log) for topic, _, log, _ in entries]


@pytest.mark.parametrize('limit', [{'max_file_bytes': 200_000},
                                   {'max_file_duration_ns': 2 * 10**9}])
def test_a_bag_split_by_size_or_duration_is_read_whole(limit, tmp_path):
    """As ros2 bag record --max-bag-size / --max-bag-duration: files _0, _1, ... in order."""
    from furuta_ros.analysis.bags import load_bag
    bag = tmp_path / 'split'
    writer = BagWriter(str(bag), chunk_size=64 * 1024, **limit)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', QOS, HASH)
    for k in range(8001):
        writer.write('/joint_states', serialize_message(_state(k)), 10**9 + k * 10**6)
    writer.close()
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    names = info['relative_file_paths']
    assert len(names) > 2 and names == [f'split_{i}.mcap' for i in range(len(names))]
    assert sorted(os.listdir(bag)) == sorted(names + ['metadata.yaml'])
    assert sum(f['message_count'] for f in info['files']) == info['message_count'] == 8001
    if 'max_file_duration_ns' in limit:
        assert all(f['duration']['nanoseconds'] < 2 * 10**9 for f in info['files'])
    else:
        sizes = [os.path.getsize(bag / name) for name in names]
        assert all(size < 200_000 + 2 * 64 * 1024 for size in sizes)
    run = load_bag(str(bag))
    assert len(run.t) == 8001 and run.t[-1] == pytest.approx(8.0)
    for name in names:  # each file stands alone too, as rosbag2's do
        with BagReader(str(bag / name)) as reader:
            assert reader.topics['/joint_states'][1] > 0


def test_a_split_recording_killed_in_its_last_file_is_repaired_by_that_file(tmp_path):
    from furuta_ros.bag.repair import repair
    bag = tmp_path / 'killed_split'
    writer = BagWriter(str(bag), chunk_size=64 * 1024, max_file_duration_ns=2 * 10**9)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', QOS, HASH)
    for k in range(7001):
        writer.write('/joint_states', serialize_message(_state(k)), 10**9 + k * 10**6)
    writer.close()
    last = writer.path
    os.truncate(last, os.path.getsize(last) // 2)  # killed inside its last file
    os.remove(bag / 'metadata.yaml')  # written at close only
    with pytest.raises(BagError, match=f'furuta-ros bag repair {last}'):
        BagReader(str(bag))
    recovered, _, _ = repair(last)
    assert 0 < recovered < 1001
    with BagReader(str(bag)) as reader:
        assert len(reader.files) == 4
        assert reader.topics['/joint_states'][1] == 6000 + recovered
